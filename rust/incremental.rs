//! Incremental trailing-window evaluation, shared by the online monitor and the offline
//! rolling robustness (Sec. 4.6.1).
//!
//! At step `t` with window start `s = max(0, t - H)` every formula is read at position `s` of
//! the trace truncated at `t`. Future-time operators only look forward, so the value of a node
//! at position `u` depends on the samples `u ..= min(u + span, t)` alone: once `u + span <= t`
//! it is final and never changes again. Each environment therefore keeps, for every node of
//! the compiled bank, its values over the positions of the window in a mirrored ring buffer
//! (every value written at `i` and `i + H + 1`, so any run of positions is one slice), and a
//! push recomputes a node only at the positions its parents read that are not final yet: the
//! newest positions, at most `span + 1` of them. Work per push is then bounded by the spans of
//! the nodes rather than by the window length times the number of nodes.

use crate::program::{Program, Semantics};
use crate::window::{Scratch, SoftScratch};

/// What a bank needs for incremental evaluation: per instruction the range of root-relative
/// offsets its parents read, and its span.
#[derive(Debug, Clone)]
pub struct Plan {
    lo: Vec<usize>,
    hi: Vec<usize>,
    span: Vec<usize>,
    preds: usize,
    window: usize,
    /// Per ring slot (predicate columns, then instructions): positions it holds.
    cap: Vec<usize>,
    /// Per ring slot: where it starts in an environment's storage.
    base: Vec<usize>,
    env_len: Option<usize>,
}

impl Plan {
    /// The plan of `prog` for local horizon `window` (`H`).
    pub fn new(prog: &Program, window: usize) -> Self {
        let crate::program::Reach { lo, hi, lo_read, span } = prog.reach();
        let preds = prog.columns().len();
        let full = window.saturating_add(1);
        // A node's values are handed to its parents from position s + lo_read up to s + hi
        // (clipped to the window), so it keeps that many positions.
        let width = |i: usize| {
            if lo[i] == usize::MAX {
                0
            } else {
                hi[i].saturating_sub(lo_read[i]).saturating_add(1).min(full)
            }
        };
        let mut cap = vec![0usize; preds + span.len()];
        for i in 0..span.len() {
            match prog.atom_column(i) {
                // A sample arrives at the window's end and is read from s + lo_read on.
                Some(p) if lo[i] != usize::MAX => cap[p] = full.saturating_sub(lo_read[i]).max(1),
                Some(_) => {}
                None => cap[preds + i] = width(i),
            }
        }
        // Powers of two turn the ring index into a mask.
        for c in cap.iter_mut().filter(|c| **c > 0) {
            *c = c.checked_next_power_of_two().unwrap_or(*c);
        }
        let mut base = Vec::with_capacity(cap.len());
        let mut total = Some(0usize);
        for &c in &cap {
            base.push(total.unwrap_or(0));
            total = total.and_then(|t| t.checked_add(c.checked_mul(2)?));
        }
        Plan {
            lo,
            hi,
            span,
            preds,
            window,
            cap,
            base,
            env_len: total,
        }
    }

    /// Samples of ring storage per environment (`None` if it overflows).
    pub fn env_len(&self) -> Option<usize> {
        self.env_len
    }

    /// Number of instructions.
    pub fn num_instrs(&self) -> usize {
        self.span.len()
    }
}

/// Scratch space for [`push`].
#[derive(Default)]
pub struct PushScratch {
    hard: Scratch<f64>,
    soft: SoftScratch,
    values: Vec<f64>,
}

/// One environment's rings (`Plan::env_len` samples), the first not-final position of every
/// instruction, and the number of samples pushed since its reset.
pub struct EnvRings<'a> {
    /// Mirrored rings, one slot after another.
    pub rings: &'a mut [f64],
    /// Per instruction: every needed position below this is final and stored.
    pub final_next: &'a mut [usize],
    /// Samples pushed since the reset; the next sample is at this position.
    pub count: &'a mut usize,
}

/// `position mod cap`, a mask when `cap` is a power of two.
#[inline]
fn ring_index(position: usize, cap: usize) -> usize {
    if cap.is_power_of_two() {
        position & (cap - 1)
    } else {
        position % cap
    }
}

impl Plan {
    /// Positions `from .. from + len` of a slot, as one slice (`len` at most its capacity).
    #[inline]
    fn slice<'r>(&self, rings: &'r [f64], slot: usize, from: usize, len: usize) -> &'r [f64] {
        let start = self.base[slot] + ring_index(from, self.cap[slot]);
        &rings[start..start + len]
    }

    /// Stores `values` at positions `from ..` of a slot, each twice (mirrored).
    #[inline]
    fn write(&self, rings: &mut [f64], slot: usize, from: usize, values: &[f64]) {
        let (base, cap) = (self.base[slot], self.cap[slot]);
        let mut r = ring_index(from, cap);
        for &v in values {
            rings[base + r] = v;
            rings[base + r + cap] = v;
            r += 1;
            if r == cap {
                r = 0;
            }
        }
    }
}

/// Appends the sample `row` (`[P]`) to one environment and writes the rolling robustness of
/// every formula into `out` (`[F]`).
#[allow(clippy::needless_range_loop)] // `i` indexes the program, the plan and `final_next` alike
pub fn push(
    prog: &Program,
    plan: &Plan,
    sem: Semantics,
    env: EnvRings<'_>,
    row: &[f64],
    out: &mut [f64],
    scratch: &mut PushScratch,
) {
    let EnvRings {
        rings,
        final_next,
        count,
    } = env;
    let t = *count;
    for (p, &v) in row.iter().enumerate() {
        if plan.cap[p] > 0 {
            plan.write(rings, p, t, &[v]);
        }
    }
    let s = t.saturating_sub(plan.window);
    let slot = |i: usize| prog.atom_column(i).unwrap_or(plan.preds + i);
    for i in 0..plan.num_instrs() {
        if prog.atom_column(i).is_some() || plan.lo[i] == usize::MAX {
            continue;
        }
        let lo = s.saturating_add(plan.lo[i]);
        let hi = s.saturating_add(plan.hi[i]).min(t);
        let start = lo.max(final_next[i]);
        if start > hi {
            continue;
        }
        let n = hi - start + 1;
        let PushScratch { hard, soft, values } = scratch;
        values.resize(n, 0.0);
        {
            let rings = &*rings;
            let known = |c: usize| s.saturating_add(plan.hi[c]).min(t) - start + 1;
            prog.apply(i, sem, (hard, soft), &mut values[..n], |c| {
                plan.slice(rings, slot(c), start, known(c))
            });
        }
        plan.write(rings, plan.preds + i, start, &values[..n]);
        if let Some(last_final) = t.checked_sub(plan.span[i]) {
            if last_final >= start {
                final_next[i] = final_next[i].max(last_final.min(hi) + 1);
            }
        }
    }
    for (o, &r) in out.iter_mut().zip(prog.roots()) {
        *o = plan.slice(rings, slot(r), s, 1)[0];
    }
    *count = t + 1;
}

/// Forgets an environment's history.
pub fn reset(final_next: &mut [usize], count: &mut usize) {
    final_next.iter_mut().for_each(|f| *f = 0);
    *count = 0;
}
