//! Sliding-window reductions for bounded temporal operators with finite-trace clipping.
//!
//! `out[u] = ⊕ c[u+a ..= min(u+b, len-1)]`, the empty window giving the identity. The van
//! Herk/Gil–Werman scheme computes every window with three combinations per sample, whatever
//! the window length: block-wise prefix and suffix reductions over blocks of the window's
//! length, then one combination of a suffix and a prefix per output. It needs only
//! associativity (no inverse, no idempotence), so the same code serves the hard `max`/`min`
//! and the Boltzmann sums of [`crate::smooth`].

use crate::smooth::SoftMax;

/// An associative reduction with an identity element.
pub trait Reduction {
    /// The running state.
    type State: Copy;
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

/// Reusable buffers for [`sliding`].
pub struct Scratch<S> {
    prefix: Vec<S>,
    suffix: Vec<S>,
}

impl<S> Default for Scratch<S> {
    fn default() -> Self {
        Scratch {
            prefix: Vec::new(),
            suffix: Vec::new(),
        }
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
        match tail.get(j) {
            Some(&v) => r.lift(v),
            None => r.identity(),
        }
    };
    if w == 1 {
        for (u, o) in out.iter_mut().enumerate() {
            *o = r.finish(y(u));
        }
        return;
    }
    let m = n + w - 1;
    let Scratch { prefix, suffix } = scratch;
    prefix.clear();
    prefix.resize(m, r.identity());
    suffix.clear();
    suffix.resize(m, r.identity());
    for j in 0..m {
        let v = y(j);
        prefix[j] = if j % w == 0 { v } else { r.combine(prefix[j - 1], v) };
    }
    let mut block_end = m;
    while block_end > 0 {
        let block_start = (block_end - 1) / w * w;
        let mut acc = y(block_end - 1);
        suffix[block_end - 1] = acc;
        for j in (block_start..block_end - 1).rev() {
            acc = r.combine(y(j), acc);
            suffix[j] = acc;
        }
        block_end = block_start;
    }
    for (u, o) in out.iter_mut().enumerate() {
        let s = if u % w == 0 {
            suffix[u]
        } else {
            r.combine(suffix[u], prefix[u + w - 1])
        };
        *o = r.finish(s);
    }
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

    #[test]
    fn huge_windows_and_clipping() {
        let c = [1.0, 5.0, -2.0, 3.0];
        check(&Max, &c, 0, u32::MAX as usize, 6, 0.0);
        check(&Min, &c, 2, 1000, 6, 0.0);
        check(&Max, &c, 9, 12, 3, 0.0);
    }
}
