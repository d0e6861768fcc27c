//! The paper's sign-preserving Boltzmann reductions (Sec. 4.5, eq. 3).
//!
//! `BMax_β(z; A) = Σ_{i∈A} e^{βz_i} z_i / Σ_{j∈A} e^{βz_j}`. `smax_sp(z)` applies `BMax` to the
//! positive coordinates when `max z > 0`, to all coordinates when `max z < 0`, and is `0` when
//! `max z = 0`; `smin_sp(z) = -smax_sp(-z)` (the same rule with `BMin` and negative coordinates).
//! Hence `smax_sp(z) >= 0 ⟺ max z >= 0` and `smin_sp(z) >= 0 ⟺ min z >= 0`, exactly.
//!
//! The sums are kept as a running maximum `m` with weights `e^{β(z-m)} <= 1`, so no exponential
//! overflows for any finite input (margins of ±1e6 with β = 100 are fine). Infinities: a `+inf`
//! coordinate dominates `BMax` (the result is `+inf`); a `-inf` coordinate has zero weight unless
//! every coordinate is `-inf` (the result is `-inf`). An empty reduction is `-inf` for `smax_sp`
//! and `+inf` for `smin_sp`, matching the hard semantics of an empty `F`/`G` window.

/// A Boltzmann-weighted sum over a set: running maximum `m`, `s = Σ e^{β(z-m)}`,
/// `n = Σ e^{β(z-m)} z`. The empty set has `m = -inf`, `s = n = 0`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Weighted {
    m: f64,
    s: f64,
    n: f64,
}

impl Weighted {
    /// The empty set.
    pub const EMPTY: Weighted = Weighted {
        m: f64::NEG_INFINITY,
        s: 0.0,
        n: 0.0,
    };

    /// The set `{z}`.
    #[inline]
    pub fn single(z: f64) -> Weighted {
        if z == f64::NEG_INFINITY {
            Weighted::EMPTY
        } else if z == f64::INFINITY {
            Weighted { m: z, s: 1.0, n: 0.0 }
        } else {
            Weighted { m: z, s: 1.0, n: z }
        }
    }

    /// The union of two disjoint sets.
    #[inline]
    pub fn merge(self, other: Weighted, beta: f64) -> Weighted {
        let (big, small) = if self.m >= other.m {
            (self, other)
        } else {
            (other, self)
        };
        if small.s == 0.0 || big.m == f64::INFINITY {
            return big;
        }
        let w = (beta * (small.m - big.m)).exp();
        Weighted {
            m: big.m,
            s: big.s + small.s * w,
            n: big.n + small.n * w,
        }
    }

    /// The largest element (`-inf` for the empty set).
    #[inline]
    pub fn max(&self) -> f64 {
        self.m
    }

    /// `BMax_β` of the set: the Boltzmann-weighted mean, within `[min, max]` of the set.
    #[inline]
    pub fn mean(&self) -> f64 {
        if self.s == 0.0 || self.m.is_infinite() {
            self.m
        } else {
            self.n / self.s
        }
    }
}

/// The state of a sign-preserving soft maximum over a multiset: all coordinates, and the
/// positive ones.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SoftMax {
    all: Weighted,
    pos: Weighted,
}

impl SoftMax {
    /// The empty multiset.
    pub const EMPTY: SoftMax = SoftMax {
        all: Weighted::EMPTY,
        pos: Weighted::EMPTY,
    };

    /// The multiset `{z}`.
    #[inline]
    pub fn single(z: f64) -> SoftMax {
        let w = Weighted::single(z);
        SoftMax {
            all: w,
            pos: if z > 0.0 { w } else { Weighted::EMPTY },
        }
    }

    /// The union of two multisets.
    #[inline]
    pub fn merge(self, other: SoftMax, beta: f64) -> SoftMax {
        let all = self.all.merge(other.all, beta);
        let pos = if self.pos == self.all && other.pos == other.all {
            all
        } else {
            self.pos.merge(other.pos, beta)
        };
        SoftMax { all, pos }
    }

    /// `smax_sp_β` of the multiset (`-inf` when empty). The sign is exactly that of the maximum.
    #[inline]
    pub fn value(&self) -> f64 {
        let top = self.all.max();
        if top > 0.0 {
            let v = self.pos.mean();
            if v > 0.0 {
                v
            } else {
                f64::from_bits(1)
            }
        } else if top < 0.0 {
            let v = self.all.mean();
            if v < 0.0 {
                v
            } else {
                -f64::from_bits(1)
            }
        } else {
            0.0
        }
    }
}

/// `smax_sp_β(a, b)` of two values, without the general fold.
#[inline]
pub fn smax2(a: f64, b: f64, beta: f64) -> f64 {
    let (lo, hi) = if a <= b { (a, b) } else { (b, a) };
    if hi == 0.0 || (hi > 0.0 && lo <= 0.0) || hi == f64::INFINITY || lo == f64::NEG_INFINITY {
        return hi;
    }
    let w = (beta * (lo - hi)).exp();
    let v = (hi + lo * w) / (1.0 + w);
    if hi > 0.0 {
        if v > 0.0 {
            v
        } else {
            f64::from_bits(1)
        }
    } else if v < 0.0 {
        v
    } else {
        -f64::from_bits(1)
    }
}

/// `smax_sp_β(z)` of a slice (`-inf` for an empty slice).
pub fn smax_sp(z: &[f64], beta: f64) -> f64 {
    z.iter()
        .fold(SoftMax::EMPTY, |acc, &v| acc.merge(SoftMax::single(v), beta))
        .value()
}

/// `smin_sp_β(z) = -smax_sp_β(-z)` of a slice (`+inf` for an empty slice).
pub fn smin_sp(z: &[f64], beta: f64) -> f64 {
    -z.iter()
        .fold(SoftMax::EMPTY, |acc, &v| acc.merge(SoftMax::single(-v), beta))
        .value()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bmax(z: &[f64], beta: f64) -> f64 {
        let w: Vec<f64> = z.iter().map(|v| (beta * v).exp()).collect();
        z.iter().zip(&w).map(|(v, w)| v * w).sum::<f64>() / w.iter().sum::<f64>()
    }

    #[test]
    fn matches_the_definition() {
        let z = [0.3, -0.2, 0.1, 0.5];
        assert!((smax_sp(&z, 2.0) - bmax(&[0.3, 0.1, 0.5], 2.0)).abs() < 1e-12);
        let z = [-0.3, -0.2, -0.1];
        assert!((smax_sp(&z, 2.0) - bmax(&z, 2.0)).abs() < 1e-12);
        assert_eq!(smax_sp(&[0.0, -1.0], 3.0), 0.0);
        let z = [0.3, -0.2, 0.1];
        let neg: Vec<f64> = vec![0.2];
        assert!((smin_sp(&z, 2.0) - (-bmax(&neg, 2.0))).abs() < 1e-12);
        assert!((smin_sp(&[0.3, 0.1], 2.0) - (-bmax(&[-0.3, -0.1], 2.0))).abs() < 1e-12);
    }

    #[test]
    fn pair_matches_fold() {
        let vals = [
            0.0,
            1.0,
            -1.0,
            0.3,
            -0.2,
            1e6,
            -1e6,
            1e-320,
            f64::INFINITY,
            f64::NEG_INFINITY,
        ];
        for &a in &vals {
            for &b in &vals {
                for beta in [0.5, 10.0, 100.0] {
                    let (x, y) = (smax2(a, b, beta), smax_sp(&[a, b], beta));
                    assert!(
                        x == y || (x - y).abs() <= 1e-12 * (1.0 + y.abs()),
                        "{a} {b} {beta}: {x} vs {y}"
                    );
                }
            }
        }
    }

    #[test]
    fn stable_and_infinite() {
        let v = smax_sp(&[1e6, -1e6, 5e5], 100.0);
        assert_eq!(v, 1e6);
        let v = smin_sp(&[1e6, -1e6, 5e5], 100.0);
        assert_eq!(v, -1e6);
        assert_eq!(smax_sp(&[f64::INFINITY, 1.0], 1.0), f64::INFINITY);
        assert_eq!(smax_sp(&[f64::NEG_INFINITY, 1.0], 1.0), 1.0);
        assert_eq!(smax_sp(&[f64::NEG_INFINITY, -1.0], 1.0), -1.0);
        assert_eq!(smax_sp(&[f64::NEG_INFINITY], 1.0), f64::NEG_INFINITY);
        assert_eq!(smax_sp(&[], 1.0), f64::NEG_INFINITY);
        assert_eq!(smin_sp(&[], 1.0), f64::INFINITY);
        assert_eq!(smin_sp(&[f64::INFINITY, 2.0], 1.0), 2.0);
        assert_eq!(smin_sp(&[f64::NEG_INFINITY, 2.0], 1.0), f64::NEG_INFINITY);
        assert!(smax_sp(&[1e-320, -5.0], 1.0) > 0.0);
    }
}
