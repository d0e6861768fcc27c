//! Sliding-window reductions for bounded temporal operators with finite-trace clipping.
//!
//! `out[u] = ⊕ c[u+a ..= min(u+b, len-1)]`, the empty window giving the identity. A handful of
//! outputs is reduced directly; otherwise the van Herk/Gil–Werman scheme computes every window with three combinations per sample, whatever
//! the window length: block-wise prefix and suffix reductions over blocks of the window's
//! length, then one combination of a suffix and a prefix per output. It needs only
//! associativity (no inverse, no idempotence), so the same code serves the hard `max`/`min`
//! and the Boltzmann sums of [`crate::smooth`].

use rayon::prelude::*;

use crate::smooth::SoftMax;

/// An associative reduction with an identity element.
pub trait Reduction: Sync {
    /// The running state.
    type State: Copy + Send + Sync;
    /// The state of the empty window.
    fn identity(&self) -> Self::State;
    /// The state of one sample.
    fn lift(&self, v: f64) -> Self::State;
    /// The state of the concatenation of two adjacent windows.
    fn combine(&self, a: Self::State, b: Self::State) -> Self::State;
    /// The window's value.
    fn finish(&self, s: Self::State) -> f64;
}

/// Hard maximum (`F`); the empty window is `-inf`.
pub struct Max;
/// Hard minimum (`G`); the empty window is `+inf`.
pub struct Min;
/// Sign-preserving soft maximum `smax_sp_β` (`F`, smooth).
pub struct SoftMaxReduction(pub f64);
/// Sign-preserving soft minimum `smin_sp_β = -smax_sp_β(-·)` (`G`, smooth).
pub struct SoftMinReduction(pub f64);

impl Reduction for Max {
    type State = f64;
    #[inline]
    fn identity(&self) -> f64 {
        f64::NEG_INFINITY
    }
    #[inline]
    fn lift(&self, v: f64) -> f64 {
        v
    }
    #[inline]
    fn combine(&self, a: f64, b: f64) -> f64 {
        if a >= b {
            a
        } else {
            b
        }
    }
    #[inline]
    fn finish(&self, s: f64) -> f64 {
        s
    }
}

impl Reduction for Min {
    type State = f64;
    #[inline]
    fn identity(&self) -> f64 {
        f64::INFINITY
    }
    #[inline]
    fn lift(&self, v: f64) -> f64 {
        v
    }
    #[inline]
    fn combine(&self, a: f64, b: f64) -> f64 {
        if a <= b {
            a
        } else {
            b
        }
    }
    #[inline]
    fn finish(&self, s: f64) -> f64 {
        s
    }
}

impl Reduction for SoftMaxReduction {
    type State = SoftMax;
    #[inline]
    fn identity(&self) -> SoftMax {
        SoftMax::EMPTY
    }
    #[inline]
    fn lift(&self, v: f64) -> SoftMax {
        SoftMax::single(v)
    }
    #[inline]
    fn combine(&self, a: SoftMax, b: SoftMax) -> SoftMax {
        a.merge(b, self.0)
    }
    #[inline]
    fn finish(&self, s: SoftMax) -> f64 {
        s.value()
    }
}

impl Reduction for SoftMinReduction {
    type State = SoftMax;
    #[inline]
    fn identity(&self) -> SoftMax {
        SoftMax::EMPTY
    }
    #[inline]
    fn lift(&self, v: f64) -> SoftMax {
        SoftMax::single(-v)
    }
    #[inline]
    fn combine(&self, a: SoftMax, b: SoftMax) -> SoftMax {
        a.merge(b, self.0)
    }
    #[inline]
    fn finish(&self, s: SoftMax) -> f64 {
        -s.value()
    }
}

/// Blocks scanned together by [`sliding`].
const LANES: usize = 4;

/// Below this many samples a window pass runs on one thread even when parallelism is allowed.
const PARALLEL_MIN: usize = 1 << 15;

/// Reusable buffers for [`sliding`]; `parallel` lets long passes use the thread pool.
pub struct Scratch<S> {
    prefix: Vec<S>,
    suffix: Vec<S>,
    parallel: bool,
}

impl<S> Default for Scratch<S> {
    fn default() -> Self {
        Scratch {
            prefix: Vec::new(),
            suffix: Vec::new(),
            parallel: false,
        }
    }
}

impl<S> Scratch<S> {
    /// Buffers whose long passes split their blocks over the current rayon pool.
    pub fn parallel() -> Self {
        Scratch {
            parallel: true,
            ..Scratch::default()
        }
    }
}

/// Runs `job` over the zipped chunks, on the pool when `par` is set.
fn for_blocks<A: Send, B: Send>(
    par: bool,
    a: &mut [A],
    b: &mut [B],
    w: usize,
    job: impl Fn(usize, &mut [A], &mut [B]) + Sync,
) {
    if par {
        a.par_chunks_mut(w)
            .zip(b.par_chunks_mut(w))
            .enumerate()
            .for_each(|(k, (x, y))| job(k, x, y));
    } else {
        a.chunks_mut(w)
            .zip(b.chunks_mut(w))
            .enumerate()
            .for_each(|(k, (x, y))| job(k, x, y));
    }
}

/// Runs `job` over the chunks of `out`, on the pool when `par` is set.
fn for_outputs<T: Send>(par: bool, out: &mut [T], w: usize, job: impl Fn(usize, &mut [T]) + Sync) {
    if par {
        out.par_chunks_mut(w).enumerate().for_each(|(k, ob)| job(k, ob));
    } else {
        out.chunks_mut(w).enumerate().for_each(|(k, ob)| job(k, ob));
    }
}

/// Writes `out[u] = finish(⊕ c[u+a ..= min(u+b, c.len()-1)])` for `u in 0..out.len()`.
///
/// Requires `a <= b`. Positions past the end of `c` are clipped away (finite-trace semantics).
pub fn sliding<R: Reduction>(r: &R, c: &[f64], a: usize, b: usize, out: &mut [f64], scratch: &mut Scratch<R::State>) {
    let n = out.len();
    let len = c.len();
    if a >= len || n == 0 {
        let e = r.finish(r.identity());
        out.iter_mut().for_each(|o| *o = e);
        return;
    }
    let w = b.saturating_sub(a).saturating_add(1).min(len);
    let tail = &c[a..];
    let y = |j: usize| -> R::State {
        if j < tail.len() {
            r.lift(tail[j])
        } else {
            r.identity()
        }
    };
    if n.saturating_mul(w) <= 3 * (n + w) {
        for (u, o) in out.iter_mut().enumerate() {
            let mut acc = y(u);
            for j in u + 1..u + w {
                acc = r.combine(acc, y(j));
            }
            *o = r.finish(acc);
        }
        return;
    }
    let m = n + w - 1;
    let par = scratch.parallel && m >= PARALLEL_MIN;
    let Scratch { prefix, suffix, .. } = scratch;
    prefix.resize(m, r.identity());
    suffix.resize(m, r.identity());
    // Block-wise scans are chains of dependent combinations; LANES neighbouring blocks are
    // scanned together so that their chains overlap in the pipeline.
    for_blocks(par, prefix, suffix, w * LANES, |k, pre, suf| {
        let bs = k * w * LANES;
        let len = pre.len();
        let mut acc = [r.identity(); LANES];
        for j in 0..w {
            for (l, a) in acc.iter_mut().enumerate() {
                let idx = l * w + j;
                if idx < len {
                    *a = r.combine(*a, y(bs + idx));
                    pre[idx] = *a;
                }
            }
        }
        let mut acc = [r.identity(); LANES];
        for j in (0..w).rev() {
            for (l, a) in acc.iter_mut().enumerate() {
                let idx = l * w + j;
                if idx < len {
                    *a = r.combine(y(bs + idx), *a);
                    suf[idx] = *a;
                }
            }
        }
    });
    let (prefix, suffix) = (&*prefix, &*suffix);
    for_outputs(par, out, w, |k, ob| {
        let base = k * w;
        ob[0] = r.finish(suffix[base]);
        for (i, o) in ob.iter_mut().enumerate().skip(1) {
            let u = base + i;
            *o = r.finish(r.combine(suffix[u], prefix[u + w - 1]));
        }
    });
}

/// Reusable buffers for [`sliding_soft`]; `parallel` lets long passes use the thread pool.
#[derive(Default)]
pub struct SoftScratch {
    hard: Scratch<f64>,
    y: Vec<f64>,
    top: Vec<f64>,
    refs: Vec<f64>,
    weights: Vec<[f64; 4]>,
    prefix: Vec<[f64; 4]>,
    suffix: Vec<[f64; 4]>,
    parallel: bool,
}

impl SoftScratch {
    /// Buffers whose long passes split their blocks over the current rayon pool.
    pub fn parallel() -> Self {
        SoftScratch {
            hard: Scratch::parallel(),
            parallel: true,
            ..SoftScratch::default()
        }
    }
}

/// Above this `β·(reference − window max)` the block-referenced sums could lose the window's
/// largest weight to underflow; such windows are recomputed exactly.
const MAX_SHIFT: f64 = 300.0;

#[inline]
fn weight(beta: f64, v: f64, r: f64) -> [f64; 4] {
    if v.is_infinite() || r == f64::NEG_INFINITY {
        return [0.0; 4];
    }
    let e = (beta * (v - r)).exp();
    if e == 0.0 {
        [0.0; 4]
    } else if v > 0.0 {
        [e, e * v, e, e * v]
    } else {
        [e, e * v, 0.0, 0.0]
    }
}

#[inline]
fn add4(x: [f64; 4], y: [f64; 4]) -> [f64; 4] {
    [x[0] + y[0], x[1] + y[1], x[2] + y[2], x[3] + y[3]]
}

/// The smooth temporal reduction over every window: `smax_sp_β` of
/// `c[u+a ..= min(u+b, c.len()-1)]` (`negate = false`, `F`), or `smin_sp_β` of it
/// (`negate = true`, `G`, computed as `-smax_sp_β(-·)`).
///
/// The result equals [`sliding`] with [`SoftMaxReduction`]/[`SoftMinReduction`] up to rounding,
/// at one exponential per sample instead of several: each block of the window's length takes
/// its maximum as a fixed reference, so the block-wise prefix and suffix sums need no rescaling,
/// and a window joins one suffix and one prefix with a scale computed once per pair of blocks.
/// The hard window maximum (itself a [`sliding`] of [`Max`]) selects the positive or the full
/// set (Sec. 4.5). A window whose maximum lies more than `MAX_SHIFT / β` under its reference is
/// recomputed exactly.
pub fn sliding_soft(beta: f64, negate: bool, c: &[f64], a: usize, b: usize, out: &mut [f64], s: &mut SoftScratch) {
    let n = out.len();
    let sign = if negate { -1.0 } else { 1.0 };
    let len = c.len();
    if a >= len || n == 0 {
        out.iter_mut().for_each(|o| *o = sign * f64::NEG_INFINITY);
        return;
    }
    let w = b.saturating_sub(a).saturating_add(1).min(len);
    let m = n + w - 1;
    let par = s.parallel && m >= PARALLEL_MIN;
    let SoftScratch {
        hard,
        y,
        top,
        refs,
        weights,
        prefix,
        suffix,
        ..
    } = s;
    y.clear();
    y.extend(c[a..].iter().take(m).map(|&v| sign * v));
    y.resize(m, f64::NEG_INFINITY);
    top.resize(n, 0.0);
    sliding(&Max, y, 0, w - 1, top, hard);
    let y = &*y;
    refs.clear();
    refs.extend(
        y.chunks(w)
            .map(|block| block.iter().copied().fold(f64::NEG_INFINITY, f64::max)),
    );
    let refs = &*refs;
    weights.resize(m, [0.0; 4]);
    prefix.resize(m, [0.0; 4]);
    suffix.resize(m, [0.0; 4]);
    for_blocks(par, weights, prefix, w, |k, wts, pre| {
        let block = &y[k * w..k * w + wts.len()];
        for (q, &v) in wts.iter_mut().zip(block) {
            *q = weight(beta, v, refs[k]);
        }
        let mut acc = [0.0; 4];
        for (p, &q) in pre.iter_mut().zip(wts.iter()) {
            acc = add4(acc, q);
            *p = acc;
        }
    });
    let weights = &*weights;
    for_outputs(par, suffix, w, |k, suf| {
        let wts = &weights[k * w..k * w + suf.len()];
        let mut acc = [0.0; 4];
        for (p, &q) in suf.iter_mut().zip(wts).rev() {
            acc = add4(acc, q);
            *p = acc;
        }
    });
    let (prefix, suffix, top) = (&*prefix, &*suffix, &*top);
    let exact = |u: usize| -> f64 {
        y[u..u + w]
            .iter()
            .fold(SoftMax::EMPTY, |acc, &v| acc.merge(SoftMax::single(v), beta))
            .value()
    };
    for_outputs(par, out, w, |k, ob| {
        let (r0, r1) = (refs[k], refs.get(k + 1).copied().unwrap_or(f64::NEG_INFINITY));
        let (s0, s1) = if r0 >= r1 {
            (
                1.0,
                if r1 == f64::NEG_INFINITY {
                    0.0
                } else {
                    (beta * (r1 - r0)).exp()
                },
            )
        } else {
            (
                if r0 == f64::NEG_INFINITY {
                    0.0
                } else {
                    (beta * (r0 - r1)).exp()
                },
                1.0,
            )
        };
        for (i, o) in ob.iter_mut().enumerate() {
            let u = k * w + i;
            let hmax = top[u];
            let v = if hmax.is_infinite() || hmax == 0.0 {
                hmax
            } else {
                let (sums, r) = if i == 0 {
                    (suffix[u], r0)
                } else {
                    let (x, z) = (suffix[u], prefix[u + w - 1]);
                    (
                        [
                            x[0] * s0 + z[0] * s1,
                            x[1] * s0 + z[1] * s1,
                            x[2] * s0 + z[2] * s1,
                            x[3] * s0 + z[3] * s1,
                        ],
                        r0.max(r1),
                    )
                };
                let shift = beta * (r - hmax);
                if shift.is_nan() || shift > MAX_SHIFT {
                    exact(u)
                } else if hmax > 0.0 {
                    let v = sums[3] / sums[2];
                    if v > 0.0 {
                        v
                    } else {
                        f64::from_bits(1)
                    }
                } else {
                    let v = sums[1] / sums[0];
                    if v < 0.0 {
                        v
                    } else {
                        -f64::from_bits(1)
                    }
                }
            };
            *o = sign * v;
        }
    });
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn naive<R: Reduction>(r: &R, c: &[f64], a: usize, b: usize, n: usize) -> Vec<f64> {
        (0..n)
            .map(|u| {
                let lo = u + a;
                let hi = (u + b).min(c.len().saturating_sub(1));
                let mut s = r.identity();
                if lo < c.len() {
                    for &v in &c[lo..=hi] {
                        s = r.combine(s, r.lift(v));
                    }
                }
                r.finish(s)
            })
            .collect()
    }

    fn check<R: Reduction>(r: &R, c: &[f64], a: usize, b: usize, n: usize, tol: f64) {
        let mut out = vec![f64::NAN; n];
        sliding(r, c, a, b, &mut out, &mut Scratch::default());
        let want = naive(r, c, a, b, n);
        for (u, (x, y)) in out.iter().zip(&want).enumerate() {
            let ok = x == y || (x - y).abs() <= tol * (1.0 + y.abs());
            assert!(ok, "u={u} a={a} b={b} n={n}: {x} vs {y}");
            assert_eq!(x.signum(), y.signum());
        }
    }

    proptest! {
        #[test]
        fn hard_windows_match_naive(c in prop::collection::vec(-10.0f64..10.0, 0..60), a in 0usize..8, extra in 0usize..20, n in 0usize..70) {
            check(&Max, &c, a, a + extra, n, 0.0);
            check(&Min, &c, a, a + extra, n, 0.0);
        }

        #[test]
        fn soft_windows_match_naive(c in prop::collection::vec(-3.0f64..3.0, 0..40), a in 0usize..5, extra in 0usize..12, n in 0usize..45, beta in 0.1f64..20.0) {
            check(&SoftMaxReduction(beta), &c, a, a + extra, n, 1e-9);
            check(&SoftMinReduction(beta), &c, a, a + extra, n, 1e-9);
        }

        #[test]
        fn soft_keeps_the_sign_of_hard(c in prop::collection::vec(prop_oneof![Just(0.0f64), -5.0f64..5.0], 1..40), a in 0usize..4, extra in 0usize..10, beta in 0.1f64..100.0) {
            let n = c.len();
            let (mut h, mut s) = (vec![0.0; n], vec![0.0; n]);
            sliding(&Max, &c, a, a + extra, &mut h, &mut Scratch::default());
            sliding(&SoftMaxReduction(beta), &c, a, a + extra, &mut s, &mut Scratch::default());
            for (x, y) in h.iter().zip(&s) {
                prop_assert_eq!(*x >= 0.0, *y >= 0.0);
            }
            sliding(&Min, &c, a, a + extra, &mut h, &mut Scratch::default());
            sliding(&SoftMinReduction(beta), &c, a, a + extra, &mut s, &mut Scratch::default());
            for (x, y) in h.iter().zip(&s) {
                prop_assert_eq!(*x >= 0.0, *y >= 0.0);
            }
        }
    }

    proptest! {
        #[test]
        fn fast_soft_matches_exact(c in prop::collection::vec(prop_oneof![Just(0.0f64), Just(f64::INFINITY), Just(f64::NEG_INFINITY), -3.0f64..3.0, -1e6f64..1e6], 0..50), a in 0usize..5, extra in 0usize..14, n in 0usize..55, beta in prop_oneof![0.1f64..20.0, Just(100.0)]) {
            for negate in [false, true] {
                let mut fast = vec![f64::NAN; n];
                sliding_soft(beta, negate, &c, a, a + extra, &mut fast, &mut SoftScratch::default());
                let mut slow = vec![f64::NAN; n];
                if negate {
                    sliding(&SoftMinReduction(beta), &c, a, a + extra, &mut slow, &mut Scratch::default());
                } else {
                    sliding(&SoftMaxReduction(beta), &c, a, a + extra, &mut slow, &mut Scratch::default());
                }
                for (u, (x, y)) in fast.iter().zip(&slow).enumerate() {
                    prop_assert!(x == y || (x - y).abs() <= 1e-9 * (1.0 + y.abs()), "u={} {} vs {}", u, x, y);
                }
            }
        }
    }

    #[test]
    fn huge_windows_and_clipping() {
        let c = [1.0, 5.0, -2.0, 3.0];
        check(&Max, &c, 0, u32::MAX as usize, 6, 0.0);
        check(&Min, &c, 2, 1000, 6, 0.0);
        check(&Max, &c, 9, 12, 3, 0.0);
    }
}
