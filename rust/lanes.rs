//! The env-lane engine of the online rolling monitor (Sec. 4.6.1), for the hard and the smooth
//! semantics.
//!
//! An RL loop pushes every environment in lockstep through the same compiled bank, so the
//! state is laid out with environments as the innermost axis: tiles of up to [`TILE`] envs,
//! and inside a tile `[slot][position][env]`. One lane operation (a `min`, `max` or negation
//! over the contiguous values of all envs of a tile at one position) replaces a separate
//! program run per env.
//!
//! Positions are counted on one clock shared by all envs (pushes since the monitor was built).
//! An env's episode start is the position of its first sample after its last reset, and its
//! trailing window at clock `T` starts at `s = max(T - H, start)`. Future-time operators only
//! read forward, so a node's value at a position at or after `start` depends on that episode's
//! samples alone: envs with different starts share every lane operation, and only the final
//! read of each root at `s` is per env. A node is kept over the positions `[T - H + lo, T]` a
//! root read at some `s` in `[T - H, T]` can reach (`lo` its smallest offset from a root).
//!
//! Only what later pushes need is kept per env: the history of each predicate column and each
//! temporal node's accumulators, as far back as a reader looks. Boolean nodes and the current
//! values of temporal nodes are recomputed every push into a per-tile arena that stays in
//! cache (over the positions their readers need this push), so the bytes streamed per push are
//! those of the persistent rings alone.
//!
//! A node at position `u` is final once `u + span <= T`, so a push changes each node only at
//! its newest `span + 1` positions:
//! * Boolean nodes are recomputed there pointwise from their operands;
//! * a temporal node `F_[a,b](c)` / `G_[a,b](c)` keeps per position an accumulator: the
//!   reduction of the child's *final* values in its window. One child value becomes final per
//!   push (`c` at `T - span(c)`) and is folded into the at most `b - a + 1` accumulators whose
//!   window holds it — a sliding structure that never revisits a final value. The child's
//!   provisional positions `(T - span(c), T]` are reduced by one suffix scan per push (and one
//!   prefix scan where a window ends before `T`) and joined to the accumulators; when
//!   `span(c) = 0` there are none and the accumulator is the value itself.
//!
//! The smooth semantics (Sec. 4.5, eq. 3) run the same passes: their reductions merge
//! associatively too, so an accumulator, a scan entry or an n-ary Boolean node is a
//! Boltzmann-sum state of [`Reduce::K`] numbers per env ([`crate::soft_lanes`]) where the hard
//! one is a single `min` or `max`, and a temporal node's values are its states read out
//! (`finish`). The semantics is a type parameter ([`Logic`]), so each is compiled on its own.

use rayon::prelude::*;

use crate::formula::TemporalOp;
use crate::program::{Instr, Program, Semantics};
use crate::soft_lanes::Smooth;

/// Envs per tile: the length of one lane.
pub const TILE: usize = 64;

/// At least this many envs are pushed on the thread pool, one tile per task.
pub const PARALLEL_ENVS: usize = 256;

/// A ring of positions inside a tile: where it starts and how many positions it holds.
#[derive(Debug, Clone, Copy)]
struct Slot {
    base: usize,
    cap: usize,
}

impl Slot {
    /// Start of position `p`'s lane of `w` envs.
    #[inline]
    fn at(self, p: usize, w: usize) -> usize {
        self.base + (p % self.cap) * w
    }
}

/// Where a node's current values live.
#[derive(Debug, Clone, Copy)]
enum Val {
    /// In the persistent tile state.
    Ring(Slot),
    /// In the arena, lane `offset + (T - u)` for position `u`.
    Arena(usize),
    /// Not computed over lanes: read only by the final per-env read of the roots (directly or
    /// through other such nodes), which evaluates it at each env's window start. A temporal
    /// node keeps its suffix and prefix scans at this arena lane for that read.
    Lazy(usize),
}

/// Nodes at most this deep below a root (through other lazy nodes) are evaluated lazily.
const LAZY_DEPTH: usize = 16;

#[derive(Debug, Clone)]
enum Op {
    Atom(usize),
    Not(usize),
    And(Vec<usize>),
    Or(Vec<usize>),
    Implies(usize, usize),
    Temporal {
        max: bool,
        a: usize,
        b: usize,
        child: usize,
    },
}

#[derive(Debug, Clone)]
struct Node {
    op: Op,
    /// Smallest offset from a root's read position (`None`: never read within a window).
    lo: Option<usize>,
    span: usize,
    /// How far back from `T` readers read this node during a push.
    need: usize,
    val: Val,
    /// The accumulators of a temporal node whose child has a span (its values are then in the
    /// arena); a temporal node whose child has none keeps them as its values.
    acc: Option<Slot>,
    /// Above one number per state: the block structure of a lazy temporal node.
    once: Option<Once>,
    /// Above one number per state: the arena lane of this node's value at each env's window
    /// start, for the nodes the root read uses.
    read: Option<usize>,
}

/// A lazy temporal node `F_[a,b](c)` / `G_[a,b](c)` of the smooth layout, read only at each
/// env's window start `s = max(T - H, start)`; the final part of its window,
/// `[s + a, min(s + b, T - span(c))]`, is kept without an accumulator per position:
/// * while `s = T - H`, the part is `[L, L + len)` with `L = T - H + a`, a window of fixed
///   length sliding one position per push and shared by every such env. The child's final
///   values are cut into blocks of `len` positions; the part is the suffix of `L`'s block from
///   `L` joined to the prefix of the next block up to its end (van Herk / Gil–Werman). One
///   prefix state is added per push, and each block's suffix states are computed once, when
///   `L` enters the block, from a ring of the child's final values;
/// * while `s = start`, the part grows from `start + a` one value per push: one state per env.
#[derive(Debug, Clone, Copy)]
struct Once {
    /// Length of the sliding part (`0` when it is always empty).
    len: usize,
    /// The child's final values over `[L, T - span(c)]`.
    child: Slot,
    /// Prefix states of the blocks over the newest positions, from two before the sliding
    /// part's end.
    pre: Slot,
    /// Suffix states of `L`'s block, at `position mod len`.
    suf: Slot,
    /// Per env: the growing part.
    young: Slot,
}

/// The lane layout of a bank for local horizon `H` and a number of envs.
#[derive(Debug, Clone)]
struct Layout {
    nodes: Vec<Node>,
    roots: Vec<usize>,
    window: usize,
    width: usize,
    tile_len: usize,
    arena_len: usize,
    scan_len: usize,
    preds: usize,
    /// Numbers per env in an accumulator or a scan entry ([`Reduce::K`]).
    k: usize,
}

/// The env-lane state of a rolling monitor.
pub struct Lanes {
    layout: Layout,
    sem: Semantics,
    /// Tiles of `tile_len` samples, `[slot][position][env]` inside each.
    data: Vec<f64>,
    /// Per env: the clock position of its first sample since its last reset.
    start: Vec<usize>,
    /// Position of the next sample.
    clock: usize,
}

/// Per-thread buffers of a push: the arena, the suffix and prefix scans, and two state lanes.
#[derive(Default)]
struct Scratch {
    arena: Vec<f64>,
    scan: Vec<f64>,
    tmp: Vec<f64>,
}

thread_local! {
    static SCRATCH: std::cell::RefCell<Scratch> = std::cell::RefCell::new(Scratch::default());
}

fn op_of(ins: &Instr) -> Op {
    match ins {
        Instr::Atom(p) => Op::Atom(*p),
        Instr::Not(c) => Op::Not(*c),
        Instr::And(cs) => Op::And(cs.clone()),
        Instr::Or(cs) => Op::Or(cs.clone()),
        Instr::Implies(l, r) => Op::Implies(*l, *r),
        Instr::Temporal { op, a, b, child } => Op::Temporal {
            max: *op == TemporalOp::Eventually,
            a: *a,
            b: *b,
            child: *child,
        },
    }
}

impl Layout {
    /// `k` numbers per env in an accumulator: `1` keeps the hard layout, where a temporal node
    /// whose child has no span keeps its values as its accumulators; above `1` every temporal
    /// node keeps accumulators apart from its values, and may be read lazily.
    fn new(prog: &Program, envs: usize, window: usize, k: usize) -> Option<Layout> {
        let crate::program::Reach { lo, span, .. } = prog.reach();
        let width = envs.min(TILE);
        let ops: Vec<Op> = prog.instrs().iter().map(op_of).collect();
        let n = ops.len();
        let tracked: Vec<Option<usize>> = lo.iter().map(|&l| (l <= window).then_some(l)).collect();
        // How far back each node is read, parents before children.
        let mut need = vec![0usize; n];
        for &r in prog.roots() {
            need[r] = window;
        }
        for i in (0..n).rev() {
            if tracked[i].is_none() {
                continue;
            }
            let own = need[i];
            let mut raise = |c: usize, d: usize| {
                let lim = tracked[c].map_or(0, |l| window - l);
                need[c] = need[c].max(d.min(lim));
            };
            match &ops[i] {
                Op::Atom(_) => {}
                Op::Not(c) => raise(*c, own),
                Op::And(cs) | Op::Or(cs) => cs.iter().for_each(|&c| raise(c, own)),
                Op::Implies(l, r) => {
                    raise(*l, own);
                    raise(*r, own);
                }
                Op::Temporal { child, .. } => raise(*child, span[*child]),
            }
        }
        // Which nodes only the per-env root read uses (parents before children).
        let mut lazy = vec![false; n];
        let mut lanes_read = vec![false; n];
        let mut depth = vec![0usize; n];
        for i in (0..n).rev() {
            if tracked[i].is_none() {
                continue;
            }
            let sc = |c: usize| span[c];
            lazy[i] = !lanes_read[i]
                && depth[i] < LAZY_DEPTH
                && match &ops[i] {
                    Op::Atom(_) => false,
                    Op::Temporal { child, .. } => sc(*child) > 0 || k > 1,
                    _ => true,
                };
            let kids: Vec<usize> = match &ops[i] {
                Op::Atom(_) => Vec::new(),
                Op::Not(c) => vec![*c],
                Op::And(cs) | Op::Or(cs) => cs.clone(),
                Op::Implies(l, r) => vec![*l, *r],
                Op::Temporal { child, .. } => vec![*child],
            };
            let through = lazy[i] && !matches!(ops[i], Op::Temporal { .. });
            for c in kids {
                if through {
                    depth[c] = depth[c].max(depth[i] + 1);
                } else {
                    lanes_read[c] = true;
                }
            }
        }
        // Above one number per state, the nodes read at each env's window start get a lane.
        let mut reads = vec![false; n];
        if k > 1 {
            for &r in prog.roots() {
                reads[r] = true;
            }
            for i in (0..n).rev() {
                if !(reads[i] && lazy[i]) {
                    continue;
                }
                match &ops[i] {
                    Op::Atom(_) | Op::Temporal { .. } => {}
                    Op::Not(c) => reads[*c] = true,
                    Op::And(cs) | Op::Or(cs) => cs.iter().for_each(|&c| reads[c] = true),
                    Op::Implies(l, r) => {
                        reads[*l] = true;
                        reads[*r] = true;
                    }
                }
            }
        }
        let (mut next, mut arena, mut scan) = (0usize, 0usize, 0usize);
        let mut nodes = Vec::with_capacity(n);
        for i in 0..n {
            let mut val = Val::Arena(0);
            let (mut acc, mut once, mut read) = (None, None, None);
            if let Some(l) = tracked[i] {
                let mut ring = |depth: usize, k: usize| -> Option<Slot> {
                    let cap = depth.checked_add(1)?;
                    let slot = Slot { base: next, cap };
                    next = next.checked_add(cap.checked_mul(width)?.checked_mul(k)?)?;
                    Some(slot)
                };
                // Positions a push updates reach back min(span, H - lo).
                let updated = span[i].min(window - l);
                match &ops[i] {
                    Op::Atom(_) => val = Val::Ring(ring(need[i], 1)?),
                    Op::Temporal { child, .. } if span[*child] == 0 && k == 1 => {
                        val = Val::Ring(ring(need[i].max(updated), 1)?)
                    }
                    &Op::Temporal { a, b, child, .. } if k > 1 && lazy[i] => {
                        // The sliding part [T - H + a, min(T - H + b, T - span(c))].
                        let end = b.min(window.saturating_sub(span[child]));
                        let (len, lag) = match (window >= span[child], end.checked_sub(a)) {
                            (true, Some(d)) => (d + 1, window - span[child] - end),
                            _ => (0, 0),
                        };
                        once = Some(Once {
                            len,
                            child: ring(len.checked_add(lag)?.saturating_sub(1), 1)?,
                            pre: ring(lag.checked_add(1)?, k)?,
                            suf: ring(len.saturating_sub(1), k)?,
                            young: ring(0, k)?,
                        });
                        let lanes = span[child].min(window.saturating_add(1));
                        scan = scan.max(lanes);
                        val = Val::Lazy(arena);
                        arena = arena.checked_add(lanes.checked_mul(2)?.checked_mul(k)?)?;
                    }
                    Op::Temporal { child, .. } => {
                        acc = Some(ring(need[i].max(updated), k)?);
                        let lanes = span[*child].min(window.saturating_add(1));
                        scan = scan.max(lanes);
                        if lazy[i] {
                            val = Val::Lazy(arena);
                            arena = arena.checked_add(lanes.checked_mul(2)?.checked_mul(k)?)?;
                        }
                    }
                    _ if lazy[i] => val = Val::Lazy(0),
                    _ => {}
                }
                if !lazy[i] && (acc.is_some() || !matches!(ops[i], Op::Atom(_) | Op::Temporal { .. })) {
                    val = Val::Arena(arena);
                    arena = arena.checked_add(need[i].checked_add(1)?)?;
                }
                if reads[i] {
                    read = Some(arena);
                    arena = arena.checked_add(1)?;
                }
            }
            nodes.push(Node {
                op: ops[i].clone(),
                lo: tracked[i],
                span: span[i],
                need: need[i],
                val,
                acc,
                once,
                read,
            });
        }
        Some(Layout {
            nodes,
            roots: prog.roots().to_vec(),
            window,
            width,
            tile_len: next,
            arena_len: arena.checked_mul(width)?,
            scan_len: scan.checked_mul(2)?.checked_mul(width)?.checked_mul(k)?,
            preds: prog.columns().len(),
            k,
        })
    }
}

/// Numbers per env in an accumulator under `sem`.
fn state_k(sem: Semantics) -> usize {
    match sem {
        Semantics::Hard => <Hard as Logic>::Ev::K,
        Semantics::Smooth { .. } => <Smooth as Logic>::Ev::K,
    }
}

impl Lanes {
    /// Samples of state the lane layout of `prog` keeps for `envs` envs, horizon `window` and
    /// semantics `sem` (`None` if that overflows).
    pub fn state_len(prog: &Program, envs: usize, window: usize, sem: Semantics) -> Option<usize> {
        let layout = Layout::new(prog, envs, window, state_k(sem))?;
        envs.div_ceil(layout.width.max(1)).checked_mul(layout.tile_len)
    }

    /// Lane state for `envs` envs, all starting at the first push; `None` if it cannot be
    /// allocated.
    pub fn new(prog: &Program, envs: usize, window: usize, sem: Semantics) -> Option<Lanes> {
        let layout = Layout::new(prog, envs, window, state_k(sem))?;
        let len = envs.div_ceil(layout.width.max(1)).checked_mul(layout.tile_len)?;
        let mut data = Vec::new();
        data.try_reserve_exact(len).ok()?;
        data.resize(len, 0.0);
        Some(Lanes {
            layout,
            sem,
            data,
            start: vec![0; envs],
            clock: 0,
        })
    }

    /// Appends one sample per env (`margins` `[B, P]`, already validated) and writes the rolling
    /// robustness `[B, F]` into `out`. On error nothing is changed.
    pub fn push(&mut self, margins: &[f64], out: &mut [f64]) -> crate::error::Result<()> {
        match self.sem {
            Semantics::Hard => self.push_with(Hard, margins, out),
            Semantics::Smooth {
                beta_bool,
                beta_temporal,
            } => self.push_with(
                Smooth {
                    beta_bool,
                    beta_temporal,
                },
                margins,
                out,
            ),
        }
    }

    fn push_with<L: Logic>(&mut self, logic: L, margins: &[f64], out: &mut [f64]) -> crate::error::Result<()> {
        let Lanes {
            layout,
            data,
            start,
            clock,
            ..
        } = self;
        let t = *clock;
        let (w, np, nf) = (layout.width, layout.preds, layout.roots.len());
        if nf == 0 || layout.tile_len == 0 {
            *clock = t + 1;
            return Ok(());
        }
        let (layout, start) = (&*layout, &*start);
        let job = |(i, (tile, orow)): (usize, (&mut [f64], &mut [f64]))| {
            let envs = orow.len() / nf;
            let rows = &margins[i * w * np..(i * w + envs) * np];
            let starts = &start[i * w..i * w + envs];
            SCRATCH.with(|cell| {
                let Scratch { arena, scan, tmp } = &mut *cell.borrow_mut();
                arena.resize(layout.arena_len, 0.0);
                scan.resize(layout.scan_len, 0.0);
                tmp.resize(2 * layout.k * w, 0.0);
                let bufs = Bufs { arena, scan, tmp };
                push_tile(layout, logic, tile, t, rows, starts, orow, bufs);
            });
        };
        if start.len() < PARALLEL_ENVS {
            data.chunks_mut(layout.tile_len)
                .zip(out.chunks_mut(w * nf))
                .enumerate()
                .for_each(job);
        } else {
            crate::pool::pool()?.install(|| {
                data.par_chunks_mut(layout.tile_len)
                    .zip(out.par_chunks_mut(w * nf))
                    .enumerate()
                    .for_each(job);
            });
        }
        *clock = t + 1;
        Ok(())
    }

    /// Starts env `e` over at the next push.
    pub fn reset(&mut self, e: usize) {
        self.start[e] = self.clock;
    }
}

/// The per-thread buffers of one tile's push.
struct Bufs<'a> {
    arena: &'a mut [f64],
    scan: &'a mut [f64],
    tmp: &'a mut [f64],
}

/// [`Layout::push_tile`], compiled for AVX-512 or AVX2 (with FMA) where the CPU has them (eight
/// or four lanes per instruction instead of two; the lane loops are the same code and use
/// only correctly rounded operations, so the results are the same on every path).
#[allow(clippy::too_many_arguments)]
fn push_tile<L: Logic>(
    layout: &Layout,
    logic: L,
    tile: &mut [f64],
    t: usize,
    rows: &[f64],
    starts: &[usize],
    out: &mut [f64],
    bufs: Bufs<'_>,
) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("fma") {
        if std::arch::is_x86_feature_detected!("avx512f") {
            // SAFETY: the CPU supports AVX-512F and FMA (checked just above), the only
            // requirements of the call.
            unsafe { push_tile_avx512(layout, logic, tile, t, rows, starts, out, bufs) };
            return;
        }
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2 and FMA (checked just above), the only
            // requirements of the call.
            unsafe { push_tile_avx2(layout, logic, tile, t, rows, starts, out, bufs) };
            return;
        }
    }
    layout.push_tile(logic, tile, t, rows, starts, out, bufs);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,fma")]
#[allow(clippy::too_many_arguments)]
fn push_tile_avx512<L: Logic>(
    layout: &Layout,
    logic: L,
    tile: &mut [f64],
    t: usize,
    rows: &[f64],
    starts: &[usize],
    out: &mut [f64],
    bufs: Bufs<'_>,
) {
    layout.push_tile(logic, tile, t, rows, starts, out, bufs);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[allow(clippy::too_many_arguments)]
fn push_tile_avx2<L: Logic>(
    layout: &Layout,
    logic: L,
    tile: &mut [f64],
    t: usize,
    rows: &[f64],
    starts: &[usize],
    out: &mut [f64],
    bufs: Bufs<'_>,
) {
    layout.push_tile(logic, tile, t, rows, starts, out, bufs);
}

/// A reduction of a temporal window over lanes: its state lanes (`K` numbers per env, one
/// lane of the tile's width each) and, for the per-env read of the roots, single states `S`.
pub(crate) trait Reduce: Copy {
    /// Numbers per env in a state.
    const K: usize;
    /// One env's state.
    type S: Copy;
    /// `d` = the empty set.
    fn empty(self, d: &mut [f64]);
    /// `d = {c}` for values `c`.
    fn lift(self, d: &mut [f64], c: &[f64]);
    /// `d = d ∪ {c}`.
    fn fold(self, d: &mut [f64], c: &[f64]);
    /// `d = {c} ∪ next` (a suffix scan step).
    fn cons(self, d: &mut [f64], c: &[f64], next: &[f64]);
    /// `d = prev ∪ {c}` (a prefix scan step).
    fn snoc(self, d: &mut [f64], prev: &[f64], c: &[f64]);
    /// Values `o` of the states `x`.
    fn finish(self, o: &mut [f64], x: &[f64]);
    /// Values `o` of `x ∪ y`.
    fn join_finish(self, o: &mut [f64], x: &[f64], y: &[f64]);
    /// Values `o` of `x` with every lane of `cs` added (`tmp` holds one state lane).
    fn fold_finish<'a>(self, o: &mut [f64], x: &[f64], cs: impl Iterator<Item = &'a [f64]>, tmp: &mut [f64]);
    /// `d = x ∪ y`.
    fn union(self, d: &mut [f64], x: &[f64], y: &[f64]);
    /// The window `[start + a, start + b]` of each env growing by the value `c` at position
    /// `f`: `d = {c}` for the envs whose window starts at `f`, `d = d ∪ {c}` for those whose
    /// window holds `f` after its start; the others keep `d`.
    fn grow(self, d: &mut [f64], c: &[f64], f: usize, starts: &[usize], a: usize, b: usize);
    /// The empty state.
    fn none(self) -> Self::S;
    /// Env `k`'s state in a state lane of width `w`.
    fn get(self, lane: &[f64], w: usize, k: usize) -> Self::S;
    /// Writes env `k`'s state into a state lane of width `w`.
    fn put(self, lane: &mut [f64], w: usize, k: usize, x: Self::S);
    /// `x ∪ {c}`.
    fn add(self, x: Self::S, c: f64) -> Self::S;
}

/// A semantics over lanes: its temporal reductions and its Boolean operators.
pub(crate) trait Logic: Copy + Send + Sync {
    /// The reduction of `F`.
    type Ev: Reduce;
    /// The reduction of `G` (with as many numbers per state as `F`'s).
    type Alw: Reduce;
    /// `F`'s reduction.
    fn eventually(self) -> Self::Ev;
    /// `G`'s reduction.
    fn always(self) -> Self::Alw;
    /// `o` = AND (`is_and`) or OR of the operand lanes (at least one; `tmp` holds one state lane).
    fn boolean<'a>(self, o: &mut [f64], ops: impl ExactSizeIterator<Item = &'a [f64]>, is_and: bool, tmp: &mut [f64]);
    /// `o = x -> y`.
    fn implies(self, o: &mut [f64], x: &[f64], y: &[f64]);
}

/// The hard semantics: `max` (`MAX`) or `min` of a window, the state being the value itself.
#[derive(Debug, Clone, Copy)]
struct Pick<const MAX: bool>;

impl<const MAX: bool> Reduce for Pick<MAX> {
    const K: usize = 1;
    type S = f64;

    #[inline(always)]
    fn empty(self, d: &mut [f64]) {
        d.fill(if MAX { f64::NEG_INFINITY } else { f64::INFINITY });
    }

    #[inline(always)]
    fn lift(self, d: &mut [f64], c: &[f64]) {
        d.copy_from_slice(c);
    }

    #[inline(always)]
    fn fold(self, d: &mut [f64], c: &[f64]) {
        fold::<MAX>(d, c);
    }

    #[inline(always)]
    fn cons(self, d: &mut [f64], c: &[f64], next: &[f64]) {
        join::<MAX>(d, c, next);
    }

    #[inline(always)]
    fn snoc(self, d: &mut [f64], prev: &[f64], c: &[f64]) {
        join::<MAX>(d, prev, c);
    }

    #[inline(always)]
    fn finish(self, o: &mut [f64], x: &[f64]) {
        o.copy_from_slice(x);
    }

    #[inline(always)]
    fn join_finish(self, o: &mut [f64], x: &[f64], y: &[f64]) {
        join::<MAX>(o, x, y);
    }

    #[inline(always)]
    fn fold_finish<'a>(self, o: &mut [f64], x: &[f64], cs: impl Iterator<Item = &'a [f64]>, _tmp: &mut [f64]) {
        o.copy_from_slice(x);
        for c in cs {
            fold::<MAX>(o, c);
        }
    }

    #[inline(always)]
    fn union(self, d: &mut [f64], x: &[f64], y: &[f64]) {
        join::<MAX>(d, x, y);
    }

    #[inline(always)]
    fn grow(self, d: &mut [f64], c: &[f64], f: usize, starts: &[usize], a: usize, b: usize) {
        for ((d, &c), &st) in d.iter_mut().zip(c).zip(starts) {
            if f == st.saturating_add(a) {
                *d = c;
            } else if st.saturating_add(a) < f && f <= st.saturating_add(b) {
                *d = pick::<MAX>(*d, c);
            }
        }
    }

    #[inline]
    fn none(self) -> f64 {
        if MAX {
            f64::NEG_INFINITY
        } else {
            f64::INFINITY
        }
    }

    #[inline]
    fn get(self, lane: &[f64], _w: usize, k: usize) -> f64 {
        lane[k]
    }

    #[inline]
    fn put(self, lane: &mut [f64], _w: usize, k: usize, x: f64) {
        lane[k] = x;
    }

    #[inline]
    fn add(self, x: f64, c: f64) -> f64 {
        pick::<MAX>(x, c)
    }
}

/// The hard semantics over lanes.
#[derive(Debug, Clone, Copy)]
struct Hard;

impl Logic for Hard {
    type Ev = Pick<true>;
    type Alw = Pick<false>;

    #[inline(always)]
    fn eventually(self) -> Pick<true> {
        Pick
    }

    #[inline(always)]
    fn always(self) -> Pick<false> {
        Pick
    }

    #[inline(always)]
    fn boolean<'a>(
        self,
        o: &mut [f64],
        mut ops: impl ExactSizeIterator<Item = &'a [f64]>,
        is_and: bool,
        _tmp: &mut [f64],
    ) {
        let Some(first) = ops.next() else { return };
        o.copy_from_slice(first);
        for x in ops {
            if is_and {
                for (o, &x) in o.iter_mut().zip(x) {
                    *o = o.min(x);
                }
            } else {
                for (o, &x) in o.iter_mut().zip(x) {
                    *o = o.max(x);
                }
            }
        }
    }

    #[inline(always)]
    fn implies(self, o: &mut [f64], x: &[f64], y: &[f64]) {
        for ((o, &x), &y) in o.iter_mut().zip(x).zip(y) {
            *o = (-x).max(y);
        }
    }
}

#[inline]
fn pick<const MAX: bool>(x: f64, y: f64) -> f64 {
    if MAX {
        if x >= y {
            x
        } else {
            y
        }
    } else if x <= y {
        x
    } else {
        y
    }
}

/// `dst[k] = pick(dst[k], src[k])`.
#[inline]
fn fold<const MAX: bool>(dst: &mut [f64], src: &[f64]) {
    for (d, &s) in dst.iter_mut().zip(src) {
        *d = pick::<MAX>(*d, s);
    }
}

/// `dst[k] = pick(x[k], y[k])`.
#[inline]
fn join<const MAX: bool>(dst: &mut [f64], x: &[f64], y: &[f64]) {
    for ((d, &x), &y) in dst.iter_mut().zip(x).zip(y) {
        *d = pick::<MAX>(x, y);
    }
}

/// Read access to the values computed so far in a push: the persistent rings below some
/// node's own, and the arena below its own lanes.
struct Reader<'a> {
    nodes: &'a [Node],
    tile: &'a [f64],
    arena: &'a [f64],
    t: usize,
    w: usize,
}

impl<'a> Reader<'a> {
    /// Node `c`'s lane at position `u` (`T - need(c) <= u <= T`).
    #[inline]
    fn lane(&self, c: usize, u: usize) -> &'a [f64] {
        let s = match self.nodes[c].val {
            Val::Ring(slot) => return &self.tile[slot.at(u, self.w)..slot.at(u, self.w) + self.w],
            Val::Arena(off) | Val::Lazy(off) => (off + (self.t - u)) * self.w,
        };
        &self.arena[s..s + self.w]
    }

    /// The state lane (`sw` numbers) of a tile slot at position `p`.
    #[inline]
    fn tile_lane(&self, slot: Slot, p: usize, sw: usize) -> &'a [f64] {
        let i = slot.at(p, sw);
        &self.tile[i..i + sw]
    }
}

impl Layout {
    /// One push for the envs of one tile: `rows` `[n, P]`, `starts` `[n]`, `out` `[n, F]`.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn push_tile<L: Logic>(
        &self,
        logic: L,
        tile: &mut [f64],
        t: usize,
        rows: &[f64],
        starts: &[usize],
        out: &mut [f64],
        bufs: Bufs<'_>,
    ) {
        let Bufs { arena, scan, tmp } = bufs;
        let (w, np, h) = (self.width, self.preds, self.window);
        for node in &self.nodes {
            let Some(lo) = node.lo else { continue };
            // The oldest position kept, and the oldest this push can change.
            let oldest = t.saturating_add(lo).saturating_sub(h);
            let first = oldest.max(t.saturating_sub(node.span));
            let from = oldest.max(t.saturating_sub(node.need));
            let ring_base = match (node.val, node.acc, node.once) {
                (_, Some(acc), _) | (Val::Ring(acc), None, _) => acc.base,
                (_, None, Some(once)) => once.child.base,
                (Val::Arena(_) | Val::Lazy(_), None, None) => tile.len(),
            };
            let arena_base = match node.val {
                Val::Arena(off) | Val::Lazy(off) => off * w,
                Val::Ring(_) => arena.len(),
            };
            if matches!(node.val, Val::Lazy(_)) && !matches!(node.op, Op::Temporal { .. }) {
                continue;
            }
            let (tile_lo, ring) = tile.split_at_mut(ring_base);
            let (arena_lo, own) = arena.split_at_mut(arena_base);
            let rd = Reader {
                nodes: &self.nodes,
                tile: tile_lo,
                arena: arena_lo,
                t,
                w,
            };
            // Lane of this node's arena values at position u.
            let dst = |u: usize| (t - u) * w;
            match &node.op {
                &Op::Atom(p) => {
                    if let Val::Ring(slot) = node.val {
                        let d = slot.at(t, w) - slot.base;
                        for (k, o) in ring[d..d + starts.len()].iter_mut().enumerate() {
                            *o = rows[k * np + p];
                        }
                    }
                }
                Op::Not(c) => {
                    for u in from..=t {
                        for (o, &x) in own[dst(u)..dst(u) + w].iter_mut().zip(rd.lane(*c, u)) {
                            *o = -x;
                        }
                    }
                }
                Op::And(cs) | Op::Or(cs) => {
                    let is_and = matches!(node.op, Op::And(_));
                    for u in from..=t {
                        let o = &mut own[dst(u)..dst(u) + w];
                        logic.boolean(o, cs.iter().map(|&c| rd.lane(c, u)), is_and, tmp);
                    }
                }
                Op::Implies(l, r) => {
                    for u in from..=t {
                        logic.implies(&mut own[dst(u)..dst(u) + w], rd.lane(*l, u), rd.lane(*r, u));
                    }
                }
                &Op::Temporal { max, a, b, child } => {
                    let win = Window {
                        a,
                        b,
                        first,
                        from,
                        child,
                        child_span: self.nodes[child].span,
                        acc: node.acc.or(match node.val {
                            Val::Ring(s) => Some(s),
                            Val::Arena(_) | Val::Lazy(_) => None,
                        }),
                        arena_values: node.acc.is_some() || node.once.is_some(),
                        lazy: matches!(node.val, Val::Lazy(_)),
                    };
                    let (own, scan) = match node.val {
                        Val::Lazy(_) => (&mut [][..], own),
                        _ => (own, &mut *scan),
                    };
                    if let Some(once) = node.once {
                        let shape = (h, a, b, child);
                        if max {
                            once.update(logic.eventually(), &rd, ring, ring_base, shape, starts);
                        } else {
                            once.update(logic.always(), &rd, ring, ring_base, shape, starts);
                        }
                    }
                    if max {
                        win.update(logic.eventually(), &rd, ring, own, scan, tmp);
                    } else {
                        win.update(logic.always(), &rd, ring, own, scan, tmp);
                    }
                }
            }
        }
        if self.k > 1 {
            self.read_lanes(logic, tile, t, starts, out, arena, tmp);
            return;
        }
        let rd = Reader {
            nodes: &self.nodes,
            tile,
            arena,
            t,
            w,
        };
        let nf = self.roots.len();
        for (k, &st) in starts.iter().enumerate() {
            let s = t.saturating_sub(h).max(st);
            for (o, &r) in out[k * nf..(k + 1) * nf].iter_mut().zip(&self.roots) {
                *o = self.value(&rd, r, s, k);
            }
        }
    }

    /// Node `i` at position `s` for env `k` of the tile, after the lane pass of a hard push.
    fn value(&self, rd: &Reader<'_>, i: usize, s: usize, k: usize) -> f64 {
        let node = &self.nodes[i];
        let Val::Lazy(scan) = node.val else {
            return rd.lane(i, s)[k];
        };
        match &node.op {
            Op::Not(c) => -self.value(rd, *c, s, k),
            Op::And(cs) | Op::Or(cs) => {
                let is_and = matches!(node.op, Op::And(_));
                let mut v = self.value(rd, cs[0], s, k);
                for &c in &cs[1..] {
                    let x = self.value(rd, c, s, k);
                    v = if is_and { v.min(x) } else { v.max(x) };
                }
                v
            }
            Op::Implies(l, r) => (-self.value(rd, *l, s, k)).max(self.value(rd, *r, s, k)),
            &Op::Temporal { max, .. } => {
                if max {
                    self.window_value::<true>(rd, i, scan, s, k)
                } else {
                    self.window_value::<false>(rd, i, scan, s, k)
                }
            }
            Op::Atom(_) => rd.lane(i, s)[k],
        }
    }

    /// Lazy temporal node `i` (scans at arena lane `scan`) at position `s` for env `k`, hard.
    fn window_value<const MAX: bool>(&self, rd: &Reader<'_>, i: usize, scan: usize, s: usize, k: usize) -> f64 {
        let node = &self.nodes[i];
        let (t, w) = (rd.t, rd.w);
        let (Some(acc), &Op::Temporal { a, b, child, .. }) = (node.acc, &node.op) else {
            return rd.lane(i, s)[k];
        };
        let x = rd.tile[acc.at(s, w) + k];
        let first = self.first(node, t);
        let prov = t.checked_sub(self.nodes[child].span).map_or(0, |f| f + 1);
        let v0 = prov.max(first.saturating_add(a));
        let (wl, wr) = (s.saturating_add(a).max(prov), s.saturating_add(b).min(t));
        let m = (t + 1).saturating_sub(v0);
        if s < first || wl > wr || v0 > t {
            x
        } else if wr == t {
            pick::<MAX>(x, rd.arena[(scan + wl - v0) * w + k])
        } else if wl == v0 {
            pick::<MAX>(x, rd.arena[(scan + m + wr - v0) * w + k])
        } else {
            (wl..=wr).fold(x, |v, u| pick::<MAX>(v, rd.lane(child, u)[k]))
        }
    }

    /// The oldest position of `node` a push updates.
    fn first(&self, node: &Node, t: usize) -> usize {
        t.saturating_add(node.lo.unwrap_or(0))
            .saturating_sub(self.window)
            .max(t.saturating_sub(node.span))
    }

    /// Above one number per state: every node the root read uses, at each env's window start,
    /// into its read lane (children before parents), and the roots into `out`.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn read_lanes<L: Logic>(
        &self,
        logic: L,
        tile: &[f64],
        t: usize,
        starts: &[usize],
        out: &mut [f64],
        arena: &mut [f64],
        tmp: &mut [f64],
    ) {
        let (w, h) = (self.width, self.window);
        let at = |k: usize| t.saturating_sub(h).max(starts[k]);
        for (i, node) in self.nodes.iter().enumerate() {
            let Some(ro) = node.read else { continue };
            let (arena_lo, hi) = arena.split_at_mut(ro * w);
            let o = &mut hi[..w];
            let rd = Reader {
                nodes: &self.nodes,
                tile,
                arena: arena_lo,
                t,
                w,
            };
            let lane = |c: usize| match self.nodes[c].read {
                Some(r) => &arena_lo[r * w..(r + 1) * w],
                None => &arena_lo[..0],
            };
            match (node.val, &node.op) {
                (Val::Lazy(_), Op::Not(c)) => {
                    for (o, &x) in o.iter_mut().zip(lane(*c)) {
                        *o = -x;
                    }
                }
                (Val::Lazy(_), Op::And(cs) | Op::Or(cs)) => {
                    logic.boolean(o, cs.iter().map(|&c| lane(c)), matches!(node.op, Op::And(_)), tmp);
                }
                (Val::Lazy(_), Op::Implies(l, r)) => logic.implies(o, lane(*l), lane(*r)),
                (Val::Lazy(scan), &Op::Temporal { max: true, .. }) => {
                    self.read_once(logic.eventually(), &rd, node, scan, starts, o, tmp);
                }
                (Val::Lazy(scan), &Op::Temporal { max: false, .. }) => {
                    self.read_once(logic.always(), &rd, node, scan, starts, o, tmp);
                }
                _ => {
                    for (k, o) in o.iter_mut().enumerate().take(starts.len()) {
                        *o = rd.lane(i, at(k))[k];
                    }
                }
            }
        }
        let nf = self.roots.len();
        for (f, &r) in self.roots.iter().enumerate() {
            let Some(ro) = self.nodes[r].read else { continue };
            for (k, &v) in arena[ro * w..ro * w + starts.len()].iter().enumerate() {
                out[k * nf + f] = v;
            }
        }
    }

    /// A lazy temporal node of the smooth layout at each env's window start: the final part of
    /// its window from its block structure, joined to the provisional part from its scans.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn read_once<R: Reduce>(
        &self,
        r: R,
        rd: &Reader<'_>,
        node: &Node,
        scan: usize,
        starts: &[usize],
        o: &mut [f64],
        tmp: &mut [f64],
    ) {
        let (t, w, h) = (rd.t, rd.w, self.window);
        let sw = R::K * w;
        let (Some(once), &Op::Temporal { a, b, child, .. }) = (node.once, &node.op) else {
            return;
        };
        let (fin, part) = tmp.split_at_mut(sw);
        let part = &mut part[..sw];
        let cs = self.nodes[child].span;
        let newest = t.checked_sub(cs);
        // The sliding part, shared by the envs whose window starts at T - H.
        let old = t.checked_sub(h);
        match old.filter(|_| once.len > 0) {
            Some(th) => {
                let l = th + a;
                let e = l + once.len - 1;
                let p = rd.tile_lane(once.pre, e, sw);
                if l % once.len == 0 {
                    fin.copy_from_slice(p);
                } else {
                    r.union(fin, rd.tile_lane(once.suf, l, sw), p);
                }
            }
            None => r.empty(fin),
        }
        let young = rd.tile_lane(once.young, 0, sw);
        let first = self.first(node, t);
        let prov = newest.map_or(0, |f| f + 1);
        let v0 = prov.max(first.saturating_add(a));
        let m = (t + 1).saturating_sub(v0);
        let at = |j: usize| scan * w + j * sw;
        // Every env's window starting at T - H (no reset in the last H pushes) reads the same
        // scan entry: one lane operation.
        if let Some(s) = old.filter(|&th| starts.iter().all(|&st| st <= th)) {
            let (wl, wr) = (s.saturating_add(a).max(prov), s.saturating_add(b).min(t));
            if s < first || wl > wr || v0 > t {
                r.finish(o, fin);
                return;
            } else if wr == t {
                r.join_finish(o, fin, &rd.arena[at(wl - v0)..at(wl - v0) + sw]);
                return;
            } else if wl == v0 {
                r.join_finish(o, fin, &rd.arena[at(m + wr - v0)..at(m + wr - v0) + sw]);
                return;
            }
        }
        for (k, &st) in starts.iter().enumerate() {
            let s = t.saturating_sub(h).max(st);
            if old.is_none_or(|th| st > th) {
                let x = match newest {
                    Some(f) if once.len > 0 && f >= st.saturating_add(a) => r.get(young, w, k),
                    _ => r.none(),
                };
                r.put(fin, w, k, x);
            }
            let (wl, wr) = (s.saturating_add(a).max(prov), s.saturating_add(b).min(t));
            let x = if s < first || wl > wr || v0 > t {
                r.none()
            } else if wr == t {
                r.get(&rd.arena[at(wl - v0)..at(wl - v0) + sw], w, k)
            } else if wl == v0 {
                r.get(&rd.arena[at(m + wr - v0)..at(m + wr - v0) + sw], w, k)
            } else {
                (wl..=wr).fold(r.none(), |v, u| r.add(v, rd.lane(child, u)[k]))
            };
            r.put(part, w, k, x);
        }
        r.join_finish(o, fin, part);
    }
}

impl Once {
    /// One push: the growing part of each env, and (when there is a sliding part) the newest
    /// final child value into the ring and the prefix states, and the suffix states of the
    /// block `L` enters at this push.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn update<R: Reduce>(
        &self,
        r: R,
        rd: &Reader<'_>,
        ring: &mut [f64],
        base: usize,
        (h, a, b, child): (usize, usize, usize, usize),
        starts: &[usize],
    ) {
        let (t, w) = (rd.t, rd.w);
        let sw = R::K * w;
        // Without a sliding part no window start reaches a final child value (`a > H - span(c)`).
        let len = self.len;
        let Some(f) = t.checked_sub(rd.nodes[child].span).filter(|_| len > 0) else {
            return;
        };
        let c = rd.lane(child, f);
        let y = self.young.at(0, sw) - base;
        r.grow(&mut ring[y..y + sw], c, f, starts, a, b);
        let ci = self.child.at(f, w) - base;
        ring[ci..ci + w].copy_from_slice(c);
        // The child ring, then the prefix states, then the suffix states lie in this order.
        let (p, q) = (self.pre.at(f, sw) - base, self.pre.at(f.wrapping_sub(1), sw) - base);
        if f % len == 0 {
            r.lift(&mut ring[p..p + sw], c);
        } else if q < p {
            let (lo, hi) = ring.split_at_mut(p);
            r.snoc(&mut hi[..sw], &lo[q..q + sw], c);
        } else {
            let (lo, hi) = ring.split_at_mut(q);
            r.snoc(&mut lo[p..p + sw], &hi[..sw], c);
        }
        let Some(l) = (t + a).checked_sub(h).filter(|l| l % len == 0) else {
            return;
        };
        let (lo, sufs) = ring.split_at_mut(self.suf.base - base);
        let value = |v: usize| {
            let i = self.child.at(v, w) - base;
            &lo[i..i + w]
        };
        let last = (len - 1) * sw;
        r.lift(&mut sufs[last..last + sw], value(l + len - 1));
        for j in (0..len - 1).rev() {
            let (x, next) = sufs.split_at_mut((j + 1) * sw);
            r.cons(&mut x[j * sw..], value(l + j), &next[..sw]);
        }
    }
}

/// One push of a temporal node `F_[a,b]`/`G_[a,b]`: accumulators updated over `first ..= T`,
/// values (when they live in the arena) written over `from ..= T`.
struct Window {
    a: usize,
    b: usize,
    first: usize,
    from: usize,
    child: usize,
    child_span: usize,
    acc: Option<Slot>,
    arena_values: bool,
    /// Only the scans are kept (for the per-env root read); no values are written.
    lazy: bool,
}

impl Window {
    #[inline(always)]
    fn update<R: Reduce>(
        &self,
        r: R,
        rd: &Reader<'_>,
        ring: &mut [f64],
        own: &mut [f64],
        scan: &mut [f64],
        tmp: &mut [f64],
    ) {
        let Window { a, b, first, from, .. } = *self;
        let (t, w) = (rd.t, rd.w);
        let sw = R::K * w;
        // A lazy node of the smooth layout keeps no accumulators (see `Once`), only scans.
        let at = |u: usize| self.acc.map_or(0, |acc| acc.at(u, sw) - acc.base);
        if self.acc.is_some() {
            // The newest position starts empty; the child value final at this push joins
            // every accumulator whose window holds it.
            r.empty(&mut ring[at(t)..at(t) + sw]);
            if let Some(f) = t.checked_sub(self.child_span) {
                if let Some(hi_u) = f.checked_sub(a) {
                    let lo_u = first.max(f.saturating_sub(b));
                    if lo_u <= hi_u {
                        let c = rd.lane(self.child, f);
                        for u in lo_u..=hi_u {
                            r.fold(&mut ring[at(u)..at(u) + sw], c);
                        }
                    }
                }
            }
        }
        if !self.arena_values {
            return;
        }
        let dst = |u: usize| (t - u) * w;
        // The child's provisional positions v0 ..= T that some window reads.
        let prov = t.checked_sub(self.child_span).map_or(0, |f| f + 1);
        let v0 = prov.max(first.saturating_add(a));
        if v0 > t {
            if self.lazy {
                return;
            }
            for u in from..=t {
                r.finish(&mut own[dst(u)..dst(u) + w], &ring[at(u)..at(u) + sw]);
            }
            return;
        }
        let m = t - v0 + 1;
        let (suf, rest) = scan.split_at_mut(m * sw);
        let pre = &mut rest[..m * sw];
        r.lift(&mut suf[(m - 1) * sw..], rd.lane(self.child, t));
        for j in (0..m - 1).rev() {
            let (lo, hi) = suf.split_at_mut((j + 1) * sw);
            r.cons(&mut lo[j * sw..], rd.lane(self.child, v0 + j), &hi[..sw]);
        }
        if first.saturating_add(b) < t {
            r.lift(&mut pre[..sw], rd.lane(self.child, v0));
            for j in 1..m {
                let (lo, hi) = pre.split_at_mut(j * sw);
                r.snoc(&mut hi[..sw], &lo[(j - 1) * sw..], rd.lane(self.child, v0 + j));
            }
        }
        if self.lazy {
            return;
        }
        for u in from..=t {
            let wl = u.saturating_add(a).max(prov);
            let wr = u.saturating_add(b).min(t);
            let o = &mut own[dst(u)..dst(u) + w];
            let x = &ring[at(u)..at(u) + sw];
            if wl > wr || u < first {
                r.finish(o, x);
            } else if wr == t {
                r.join_finish(o, x, &suf[(wl - v0) * sw..(wl - v0 + 1) * sw]);
            } else if wl == v0 {
                r.join_finish(o, x, &pre[(wr - v0) * sw..(wr - v0 + 1) * sw]);
            } else {
                r.fold_finish(o, x, (wl..=wr).map(|v| rd.lane(self.child, v)), tmp);
            }
        }
    }
}
