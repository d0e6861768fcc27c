//! Lane kernels of the env-lane monitor (Sec. 4.6.1) for the smooth semantics: the paper's
//! sign-preserving Boltzmann reductions (Sec. 4.5, eq. 3) over the contiguous envs of a tile.
//!
//! `smax_sp_β` reads the Boltzmann-weighted sum over the positive coordinates of a multiset
//! when it has one, and over all of them otherwise, so that sum alone is its state: the
//! running maximum `m`, `s = Σ e^{β(z-m)}` and `n = Σ e^{β(z-m)} z` over the selected
//! coordinates (three numbers; [`crate::smooth::SoftMax`] keeps the full and the positive sums,
//! six). Two states merge associatively: a state whose maximum is positive absorbs one whose
//! maximum is not, and two states on the same side of zero merge as Boltzmann sums. The sums
//! over the selected coordinates all have one sign, so `n / s` loses no digits to cancellation.
//!
//! A state lane holds `[m | s | n]`, each as long as the tile. Every loop is branch-free over
//! the envs so that the compiler vectorises it, exponential included ([`exp_nonpos`]).

use crate::lanes::{Logic, Reduce};

/// Coordinates of a smooth state: `m`, `s`, `n`.
const K: usize = 3;

/// The smallest positive number: the result when rounding would give the wrong sign.
const TINY: f64 = f64::from_bits(1);

/// `e^x` for `x <= 0` (`0` below `-708`, where `e^x` is under the smallest normal number, and
/// for NaN), in straight-line arithmetic the compiler vectorises. The lane loops run compiled
/// with FMA where the CPU has it (see `lanes::push_tile`); elsewhere `mul_add` is exact in
/// software, so every path gives the same numbers.
///
/// `x = k ln 2 + r` with `k` the nearest integer to `x / ln 2` (`|r| <= ln 2 / 2`; `k ln 2` is
/// subtracted in two parts, the first exact) and `e^r` by its Taylor polynomial of degree 13,
/// whose truncation error is below `0.3466^14 / 14! < 4e-18`, evaluated by Estrin's scheme (a
/// dependency chain of depth five where Horner's has thirteen); `2^k` is built from its exponent
/// bits. With rounding, the relative error against `f64::exp` measured over 2·10^6 points of
/// `[-708, 0]` is at most `4.3e-16` (two units in the last place; the test below checks
/// `5e-16`), far inside the `1e-10` to which the monitor matches the per-env engine.
#[inline(always)]
pub(crate) fn exp_nonpos(x: f64) -> f64 {
    const SHIFT: f64 = 6_755_399_441_055_744.0; // 1.5 * 2^52: adding it rounds to an integer
    const LN2_HI: f64 = f64::from_bits(0x3FE6_2E42_FEE0_0000);
    const LN2_LO: f64 = f64::from_bits(0x3DEA_39EF_3579_3C76);
    const C: [f64; 14] = [
        1.0,
        1.0,
        1.0 / 2.0,
        1.0 / 6.0,
        1.0 / 24.0,
        1.0 / 120.0,
        1.0 / 720.0,
        1.0 / 5_040.0,
        1.0 / 40_320.0,
        1.0 / 362_880.0,
        1.0 / 3_628_800.0,
        1.0 / 39_916_800.0,
        1.0 / 479_001_600.0,
        1.0 / 6_227_020_800.0,
    ];
    // Also NaN (from -inf - -inf or inf - inf in a merge): no weight. One unordered compare
    // (`!(x >= l)` is true for NaN) where `x < l || x.is_nan()` takes two.
    #[allow(clippy::neg_cmp_op_on_partial_ord)]
    let under = !(x >= -708.0);
    let y = if under { 0.0 } else { x };
    let t = y.mul_add(std::f64::consts::LOG2_E, SHIFT);
    let k = t - SHIFT;
    let r = k.mul_add(-LN2_LO, k.mul_add(-LN2_HI, y));
    let (r2, q) = (r * r, |i: usize| C[i + 1].mul_add(r, C[i]));
    let (r4, s) = (
        r2 * r2,
        [
            q(2).mul_add(r2, q(0)),
            q(6).mul_add(r2, q(4)),
            q(10).mul_add(r2, q(8)),
            q(12),
        ],
    );
    let p = s[3].mul_add(r4, s[2]).mul_add(r4 * r4, s[1].mul_add(r4, s[0]));
    // k is an integer in [-1022, 0]: its offset from SHIFT is in the low bits of t.
    let bits = (t.to_bits() as i64 - SHIFT.to_bits() as i64 + 1023) << 52;
    let v = p * f64::from_bits(bits as u64);
    if under {
        0.0
    } else {
        v
    }
}

/// `{z}` as a state.
#[inline(always)]
fn single(z: f64) -> (f64, f64, f64) {
    let m = z;
    let s = if z == f64::NEG_INFINITY { 0.0 } else { 1.0 };
    let n = if z.is_infinite() { 0.0 } else { z };
    (m, s, n)
}

/// The union of two states.
#[inline(always)]
fn merge(beta: f64, x: (f64, f64, f64), y: (f64, f64, f64)) -> (f64, f64, f64) {
    let first = x.0 >= y.0;
    let (hm, hs, hn) = if first { x } else { y };
    let (lm, ls, ln) = if first { y } else { x };
    // The smaller one adds nothing when empty (`lm = -inf`) or under `+inf` (the exponent is
    // then `-inf` or NaN), or when it is non-positive under a positive.
    let excl = hm > 0.0 && lm <= 0.0;
    let e = exp_nonpos(if excl { f64::NEG_INFINITY } else { beta * (lm - hm) });
    (hm, ls.mul_add(e, hs), ln.mul_add(e, hn))
}

/// `smax_sp_β` of a state (`-inf` when empty); its sign is that of the maximum.
#[inline(always)]
fn value((m, s, n): (f64, f64, f64)) -> f64 {
    let mean = if s == 0.0 || m.is_infinite() { m } else { n / s };
    if m > 0.0 {
        if mean > 0.0 {
            mean
        } else {
            TINY
        }
    } else if m < 0.0 {
        if mean < 0.0 {
            mean
        } else {
            -TINY
        }
    } else {
        0.0
    }
}

/// The three coordinate lanes of a state lane.
#[inline(always)]
fn parts(d: &[f64]) -> (&[f64], &[f64], &[f64]) {
    let w = d.len() / K;
    let (m, rest) = d.split_at(w);
    let (s, n) = rest.split_at(w);
    (m, s, &n[..w])
}

#[inline(always)]
fn parts_mut(d: &mut [f64]) -> (&mut [f64], &mut [f64], &mut [f64]) {
    let w = d.len() / K;
    let (m, rest) = d.split_at_mut(w);
    let (s, n) = rest.split_at_mut(w);
    (m, s, &mut n[..w])
}

/// `smax_sp_β` (`sign = 1`, `F`) or `smin_sp_β = -smax_sp_β(-·)` (`sign = -1`, `G`) over a
/// temporal window, with states of the values times `sign`.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Soft {
    beta: f64,
    sign: f64,
}

impl Soft {
    /// `d = d ∪ {sign · c}` lane-wise.
    #[inline(always)]
    fn fold_into(self, d: &mut [f64], x: &[f64], c: &[f64]) {
        let (xm, xs, xn) = parts(x);
        let (dm, ds, dn) = parts_mut(d);
        for (((((dm, ds), dn), &m), &s), (&n, &c)) in dm
            .iter_mut()
            .zip(ds.iter_mut())
            .zip(dn.iter_mut())
            .zip(xm)
            .zip(xs)
            .zip(xn.iter().zip(c))
        {
            (*dm, *ds, *dn) = merge(self.beta, (m, s, n), single(self.sign * c));
        }
    }
}

impl Reduce for Soft {
    const K: usize = K;
    type S = (f64, f64, f64);

    #[inline(always)]
    fn empty(self, d: &mut [f64]) {
        let (m, s, n) = parts_mut(d);
        m.fill(f64::NEG_INFINITY);
        s.fill(0.0);
        n.fill(0.0);
    }

    #[inline(always)]
    fn lift(self, d: &mut [f64], c: &[f64]) {
        let (dm, ds, dn) = parts_mut(d);
        for (((dm, ds), dn), &c) in dm.iter_mut().zip(ds.iter_mut()).zip(dn.iter_mut()).zip(c) {
            (*dm, *ds, *dn) = single(self.sign * c);
        }
    }

    #[inline(always)]
    fn fold(self, d: &mut [f64], c: &[f64]) {
        let (dm, ds, dn) = parts_mut(d);
        for (((dm, ds), dn), &c) in dm.iter_mut().zip(ds.iter_mut()).zip(dn.iter_mut()).zip(c) {
            (*dm, *ds, *dn) = merge(self.beta, (*dm, *ds, *dn), single(self.sign * c));
        }
    }

    #[inline(always)]
    fn cons(self, d: &mut [f64], c: &[f64], next: &[f64]) {
        self.fold_into(d, next, c);
    }

    #[inline(always)]
    fn snoc(self, d: &mut [f64], prev: &[f64], c: &[f64]) {
        self.fold_into(d, prev, c);
    }

    #[inline(always)]
    fn finish(self, o: &mut [f64], x: &[f64]) {
        let (xm, xs, xn) = parts(x);
        for (((o, &m), &s), &n) in o.iter_mut().zip(xm).zip(xs).zip(xn) {
            *o = self.sign * value((m, s, n));
        }
    }

    #[inline(always)]
    fn join_finish(self, o: &mut [f64], x: &[f64], y: &[f64]) {
        let ((xm, xs, xn), (ym, ys, yn)) = (parts(x), parts(y));
        for ((((o, &m), &s), &n), ((&m2, &s2), &n2)) in
            o.iter_mut().zip(xm).zip(xs).zip(xn).zip(ym.iter().zip(ys).zip(yn))
        {
            *o = self.sign * value(merge(self.beta, (m, s, n), (m2, s2, n2)));
        }
    }

    #[inline(always)]
    fn fold_finish<'a>(self, o: &mut [f64], x: &[f64], cs: impl Iterator<Item = &'a [f64]>, tmp: &mut [f64]) {
        let tmp = &mut tmp[..x.len()];
        tmp.copy_from_slice(x);
        for c in cs {
            self.fold(tmp, c);
        }
        self.finish(o, tmp);
    }

    #[inline(always)]
    fn union(self, d: &mut [f64], x: &[f64], y: &[f64]) {
        let ((xm, xs, xn), (ym, ys, yn)) = (parts(x), parts(y));
        let (dm, ds, dn) = parts_mut(d);
        for ((((dm, ds), dn), ((&m, &s), &n)), ((&m2, &s2), &n2)) in dm
            .iter_mut()
            .zip(ds.iter_mut())
            .zip(dn.iter_mut())
            .zip(xm.iter().zip(xs).zip(xn))
            .zip(ym.iter().zip(ys).zip(yn))
        {
            (*dm, *ds, *dn) = merge(self.beta, (m, s, n), (m2, s2, n2));
        }
    }

    #[inline(always)]
    fn grow(self, d: &mut [f64], c: &[f64], f: usize, starts: &[usize], a: usize, b: usize) {
        let (dm, ds, dn) = parts_mut(d);
        for ((((dm, ds), dn), &c), &st) in dm.iter_mut().zip(ds.iter_mut()).zip(dn.iter_mut()).zip(c).zip(starts) {
            let z = single(self.sign * c);
            let (lo, hi) = (st.saturating_add(a), st.saturating_add(b));
            let grown = merge(self.beta, (*dm, *ds, *dn), z);
            let keep = (*dm, *ds, *dn);
            (*dm, *ds, *dn) = if f == lo {
                z
            } else if lo < f && f <= hi {
                grown
            } else {
                keep
            };
        }
    }

    #[inline(always)]
    fn none(self) -> Self::S {
        single(f64::NEG_INFINITY)
    }

    #[inline(always)]
    fn get(self, lane: &[f64], w: usize, k: usize) -> Self::S {
        (lane[k], lane[w + k], lane[2 * w + k])
    }

    #[inline(always)]
    fn put(self, lane: &mut [f64], w: usize, k: usize, x: Self::S) {
        (lane[k], lane[w + k], lane[2 * w + k]) = x;
    }

    #[inline(always)]
    fn add(self, x: Self::S, c: f64) -> Self::S {
        merge(self.beta, x, single(self.sign * c))
    }
}

/// The smooth semantics over lanes: `beta_bool` for AND/OR/->, `beta_temporal` for F/G.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Smooth {
    /// Sharpness of Boolean reductions.
    pub(crate) beta_bool: f64,
    /// Sharpness of temporal reductions.
    pub(crate) beta_temporal: f64,
}

/// `o = out · smax_sp_β(sx · x, sy · y)` lane-wise, as [`crate::smooth::smax2`] computes it.
#[inline(always)]
fn smax2_lanes(beta: f64, o: &mut [f64], x: &[f64], y: &[f64], (sx, sy, out): (f64, f64, f64)) {
    for ((o, &p), &q) in o.iter_mut().zip(x).zip(y) {
        let (a, b) = (sx * p, sy * q);
        let (lo, hi) = if a <= b { (a, b) } else { (b, a) };
        let keep = hi == 0.0 || (hi > 0.0 && lo <= 0.0) || hi == f64::INFINITY || lo == f64::NEG_INFINITY;
        let e = exp_nonpos(if keep { 0.0 } else { beta * (lo - hi) });
        let v = (hi + lo * e) / (1.0 + e);
        let v = if hi > 0.0 {
            if v > 0.0 {
                v
            } else {
                TINY
            }
        } else if v < 0.0 {
            v
        } else {
            -TINY
        };
        *o = out * if keep { hi } else { v };
    }
}

impl Logic for Smooth {
    type Ev = Soft;
    type Alw = Soft;

    #[inline(always)]
    fn eventually(self) -> Soft {
        Soft {
            beta: self.beta_temporal,
            sign: 1.0,
        }
    }

    #[inline(always)]
    fn always(self) -> Soft {
        Soft {
            beta: self.beta_temporal,
            sign: -1.0,
        }
    }

    #[inline(always)]
    fn boolean<'a>(
        self,
        o: &mut [f64],
        mut ops: impl ExactSizeIterator<Item = &'a [f64]>,
        is_and: bool,
        tmp: &mut [f64],
    ) {
        // AND is -smax_sp(-operands), as in `Program::apply`.
        let sign = if is_and { -1.0 } else { 1.0 };
        let (Some(x), Some(y)) = (ops.next(), ops.next()) else {
            return;
        };
        if ops.len() == 0 {
            smax2_lanes(self.beta_bool, o, x, y, (sign, sign, sign));
            return;
        }
        let r = Soft {
            beta: self.beta_bool,
            sign,
        };
        let tmp = &mut tmp[..K * o.len()];
        r.lift(tmp, x);
        r.fold(tmp, y);
        for c in ops {
            r.fold(tmp, c);
        }
        r.finish(o, tmp);
    }

    #[inline(always)]
    fn implies(self, o: &mut [f64], x: &[f64], y: &[f64]) {
        smax2_lanes(self.beta_bool, o, x, y, (-1.0, 1.0, 1.0));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exp_is_accurate_on_the_non_positive_half_line() {
        let mut worst = 0.0f64;
        let n = 2_000_000;
        for i in 0..=n {
            let x = -708.0 * f64::from(i) / f64::from(n);
            let (got, want) = (exp_nonpos(x), x.exp());
            worst = worst.max(((got - want) / want).abs());
        }
        for x in [-1e-300, -1e-10, -0.5, -0.346, -0.347, -1.0, -707.9] {
            worst = worst.max(((exp_nonpos(x) - x.exp()) / x.exp()).abs());
        }
        assert!(worst <= 5e-16, "{worst}");
        assert_eq!(exp_nonpos(0.0), 1.0);
        assert_eq!(exp_nonpos(-708.5), 0.0);
        assert_eq!(exp_nonpos(f64::NEG_INFINITY), 0.0);
    }

    #[test]
    fn states_match_the_sign_preserving_max() {
        let vals = [
            0.0,
            1.0,
            -1.0,
            0.3,
            -0.2,
            2.5,
            1e6,
            -1e6,
            f64::INFINITY,
            f64::NEG_INFINITY,
        ];
        for beta in [0.5, 10.0, 100.0] {
            for &a in &vals {
                for &b in &vals {
                    for &c in &vals {
                        let st = [a, b, c]
                            .iter()
                            .fold(single(f64::NEG_INFINITY), |s, &z| merge(beta, s, single(z)));
                        let (got, want) = (value(st), crate::smooth::smax_sp(&[a, b, c], beta));
                        assert!(
                            got == want || (got - want).abs() <= 1e-13 * want.abs(),
                            "{a} {b} {c} {beta}: {got} vs {want}"
                        );
                    }
                }
            }
        }
    }
}
