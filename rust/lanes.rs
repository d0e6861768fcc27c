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

/// Per-thread buffers of a push: the arena, the suffix and prefix scans, and one state lane.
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
        let (mut next, mut arena, mut scan) = (0usize, 0usize, 0usize);
        let mut nodes = Vec::with_capacity(n);
        for i in 0..n {
            let mut val = Val::Arena(0);
            let mut acc = None;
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
            }
            nodes.push(Node {
                op: ops[i].clone(),
                lo: tracked[i],
                span: span[i],
                need: need[i],
                val,
                acc,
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
                tmp.resize(layout.k * w, 0.0);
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

/// [`Layout::push_tile`], compiled for AVX2 where the CPU has it (four lanes per instruction
/// instead of two; the lane loops are the same code, so the results are too).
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
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU supports AVX2 (checked just above), the only requirement of the call.
        unsafe { push_tile_avx2(layout, logic, tile, t, rows, starts, out, bufs) };
        return;
    }
    layout.push_tile(logic, tile, t, rows, starts, out, bufs);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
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
    /// Env `k`'s state in a state lane of width `w`.
    fn get(self, lane: &[f64], w: usize, k: usize) -> Self::S;
    /// `x ∪ y`.
    fn merge(self, x: Self::S, y: Self::S) -> Self::S;
    /// `x ∪ {c}`.
    fn add(self, x: Self::S, c: f64) -> Self::S;
    /// The value of a state.
    fn value(self, x: Self::S) -> f64;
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
    /// AND or OR of single values.
    fn boolean_s(self, vals: impl ExactSizeIterator<Item = f64>, is_and: bool) -> f64;
    /// `x -> y` of single values.
    fn implies_s(self, x: f64, y: f64) -> f64;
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

    #[inline]
    fn get(self, lane: &[f64], _w: usize, k: usize) -> f64 {
        lane[k]
    }

    #[inline]
    fn merge(self, x: f64, y: f64) -> f64 {
        pick::<MAX>(x, y)
    }

    #[inline]
    fn add(self, x: f64, c: f64) -> f64 {
        pick::<MAX>(x, c)
    }

    #[inline]
    fn value(self, x: f64) -> f64 {
        x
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

    fn boolean_s(self, mut vals: impl ExactSizeIterator<Item = f64>, is_and: bool) -> f64 {
        let first = vals
            .next()
            .unwrap_or(if is_and { f64::INFINITY } else { f64::NEG_INFINITY });
        vals.fold(first, |v, x| if is_and { v.min(x) } else { v.max(x) })
    }

    fn implies_s(self, x: f64, y: f64) -> f64 {
        (-x).max(y)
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
            let ring_base = match (node.val, node.acc) {
                (_, Some(acc)) | (Val::Ring(acc), None) => acc.base,
                (Val::Arena(_) | Val::Lazy(_), None) => tile.len(),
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
                        arena_values: node.acc.is_some(),
                        lazy: matches!(node.val, Val::Lazy(_)),
                    };
                    let (own, scan) = match node.val {
                        Val::Lazy(_) => (&mut [][..], own),
                        _ => (own, &mut *scan),
                    };
                    if max {
                        win.update(logic.eventually(), &rd, ring, own, scan, tmp);
                    } else {
                        win.update(logic.always(), &rd, ring, own, scan, tmp);
                    }
                }
            }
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
                *o = self.value(logic, &rd, r, s, k);
            }
        }
    }

    /// Node `i` at position `s` for env `k` of the tile, after the lane pass of a push.
    fn value<L: Logic>(&self, logic: L, rd: &Reader<'_>, i: usize, s: usize, k: usize) -> f64 {
        let node = &self.nodes[i];
        let Val::Lazy(scan) = node.val else {
            return rd.lane(i, s)[k];
        };
        match &node.op {
            Op::Not(c) => -self.value(logic, rd, *c, s, k),
            Op::And(cs) | Op::Or(cs) => {
                let is_and = matches!(node.op, Op::And(_));
                logic.boolean_s(cs.iter().map(|&c| self.value(logic, rd, c, s, k)), is_and)
            }
            Op::Implies(l, r) => logic.implies_s(self.value(logic, rd, *l, s, k), self.value(logic, rd, *r, s, k)),
            &Op::Temporal { max, child, .. } => {
                if max {
                    self.window_value(logic.eventually(), rd, i, scan, child, s, k)
                } else {
                    self.window_value(logic.always(), rd, i, scan, child, s, k)
                }
            }
            Op::Atom(_) => rd.lane(i, s)[k],
        }
    }

    /// Lazy temporal node `i` (scans at arena lane `scan`) at position `s` for env `k`.
    #[allow(clippy::too_many_arguments)]
    fn window_value<R: Reduce>(
        &self,
        r: R,
        rd: &Reader<'_>,
        i: usize,
        scan: usize,
        child: usize,
        s: usize,
        k: usize,
    ) -> f64 {
        let node = &self.nodes[i];
        let (t, w) = (rd.t, rd.w);
        let Some(acc) = node.acc else {
            return rd.lane(i, s)[k];
        };
        let Op::Temporal { a, b, .. } = node.op else {
            return rd.lane(i, s)[k];
        };
        let sw = R::K * w;
        let x = r.get(&rd.tile[acc.at(s, sw)..acc.at(s, sw) + sw], w, k);
        let lo = node.lo.unwrap_or(0);
        let first = t
            .saturating_add(lo)
            .saturating_sub(self.window)
            .max(t.saturating_sub(node.span));
        let cs = self.nodes[child].span;
        let prov = t.checked_sub(cs).map_or(0, |f| f + 1);
        let v0 = prov.max(first.saturating_add(a));
        let (wl, wr) = (s.saturating_add(a).max(prov), s.saturating_add(b).min(t));
        let m = (t + 1).saturating_sub(v0);
        let entry = |j: usize| {
            let e = scan * w + j * sw;
            r.get(&rd.arena[e..e + sw], w, k)
        };
        r.value(if s < first || wl > wr || v0 > t {
            x
        } else if wr == t {
            r.merge(x, entry(wl - v0))
        } else if wl == v0 {
            r.merge(x, entry(m + wr - v0))
        } else {
            (wl..=wr).fold(x, |v, u| r.add(v, rd.lane(child, u)[k]))
        })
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
        let Some(acc) = self.acc else { return };
        let at = |u: usize| acc.at(u, sw) - acc.base;
        // The newest position starts empty; the child value final at this push joins every
        // accumulator whose window holds it.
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
