//! The causal prefix monitor for a long-horizon backbone (Sec. 4.6.2).
//!
//! A backbone of the nested-sequence shape
//! `F_[a1,b1](μ1 AND F_[a2,b2](μ2 AND ... F_[aK,bK](μK)))`, optionally ending in a terminal
//! persistence stage `F_[aK,bK](G_[0,g](μK))`, is a sequence of `K` stages. Stage 1 is reached at
//! a step `t1 ∈ [a1, b1]` (steps counted from the environment's reset) where `μ1 >= 0`; stage
//! `k+1` at a step in `[t_k + a_{k+1}, t_k + b_{k+1}]` (the same step when `a_{k+1} = 0`) where
//! `μ_{k+1} >= 0`, for some time `t_k` at which stage `k` was reached. A terminal `G_[0,g](μ)`
//! stage is reached at `τ + g` when `μ >= 0` on all of `[τ, τ + g]` and `τ` lies in the stage's
//! window. The monitor keeps `b_t`, the furthest stage reached so far, and pays
//! `(b_t - b_{t-1}) / K`, so the progress reward sums to at most 1 per episode. It reads only
//! the samples pushed so far.

use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::formula::{Formula, Node, TemporalOp};

/// A state condition resolved to margin columns, evaluated with the hard semantics.
#[derive(Debug, Clone)]
enum Cond {
    Atom(usize),
    Not(Box<Cond>),
    And(Vec<Cond>),
    Or(Vec<Cond>),
    Implies(Box<Cond>, Box<Cond>),
}

impl Cond {
    fn new(node: &Node, columns: &[String]) -> Result<Cond> {
        Ok(match node {
            Node::Pred { name, args } => {
                let text = Node::atom_text(name, args);
                let col = columns
                    .iter()
                    .position(|c| *c == text)
                    .ok_or_else(|| Error::UnknownPredicate {
                        predicate: text.clone(),
                        columns: columns.to_vec(),
                    })?;
                Cond::Atom(col)
            }
            Node::Not(c) => Cond::Not(Box::new(Cond::new(c, columns)?)),
            Node::And(cs) => Cond::And(cs.iter().map(|c| Cond::new(c, columns)).collect::<Result<_>>()?),
            Node::Or(cs) => Cond::Or(cs.iter().map(|c| Cond::new(c, columns)).collect::<Result<_>>()?),
            Node::Implies(l, r) => Cond::Implies(Box::new(Cond::new(l, columns)?), Box::new(Cond::new(r, columns)?)),
            Node::Temporal { .. } => return Err(not_backbone("a stage condition has no temporal operator", node)),
        })
    }

    fn robustness(&self, row: &[f64]) -> f64 {
        match self {
            Cond::Atom(c) => row[*c],
            Cond::Not(c) => -c.robustness(row),
            Cond::And(cs) => cs.iter().map(|c| c.robustness(row)).fold(f64::INFINITY, f64::min),
            Cond::Or(cs) => cs.iter().map(|c| c.robustness(row)).fold(f64::NEG_INFINITY, f64::max),
            Cond::Implies(l, r) => (-l.robustness(row)).max(r.robustness(row)),
        }
    }
}

#[derive(Debug, Clone)]
struct Stage {
    cond: Cond,
    lo: usize,
    hi: usize,
    hold: Option<usize>,
}

/// The stages of a backbone formula.
#[derive(Debug, Clone)]
pub struct Backbone {
    stages: Vec<Stage>,
    columns: Vec<String>,
}

fn not_backbone(reason: &str, node: &Node) -> Error {
    Error::NotABackbone {
        reason: reason.to_string(),
        subformula: node.to_string(),
    }
}

/// A state condition: a Boolean combination of atoms, with no temporal operator.
fn is_state(node: &Node) -> bool {
    match node {
        Node::Pred { .. } => true,
        Node::Not(c) => is_state(c),
        Node::And(cs) | Node::Or(cs) => cs.iter().all(is_state),
        Node::Implies(l, r) => is_state(l) && is_state(r),
        Node::Temporal { .. } => false,
    }
}

fn bounds(node: &Node) -> Result<(usize, usize)> {
    if let Node::Temporal { lo, hi, .. } = node {
        let a = lo.value().ok_or_else(|| node.unbound(lo))?;
        let b = hi.value().ok_or_else(|| node.unbound(hi))?;
        let cast = |v: u64| usize::try_from(v).unwrap_or(usize::MAX);
        return Ok((cast(a), cast(b)));
    }
    Err(not_backbone("expected a temporal operator", node))
}

impl Backbone {
    /// Splits a backbone formula into stages; the stage conditions are compiled against
    /// `columns`.
    pub fn from_formula(f: &Formula, columns: &[String]) -> Result<Self> {
        f.require_bound()?;
        let root = f.root();
        let Node::Temporal {
            op: TemporalOp::Eventually,
            child,
            ..
        } = root
        else {
            return Err(not_backbone("a backbone starts with F_[a,b]", root));
        };
        let (mut lo, mut hi) = bounds(root)?;
        let mut body: &Node = child;
        let mut stages = Vec::new();
        let compile = |n: &Node| Cond::new(n, columns);
        loop {
            if is_state(body) {
                stages.push(Stage {
                    cond: compile(body)?,
                    lo,
                    hi,
                    hold: None,
                });
                break;
            }
            if let Node::Temporal {
                op: TemporalOp::Always,
                child: cond,
                ..
            } = body
            {
                let (ga, g) = bounds(body)?;
                if ga != 0 {
                    return Err(not_backbone("a terminal persistence stage must be G_[0,g]", body));
                }
                if !is_state(cond) {
                    return Err(not_backbone(
                        "a persistence stage's operand must be a state condition",
                        body,
                    ));
                }
                stages.push(Stage {
                    cond: compile(cond)?,
                    lo,
                    hi,
                    hold: Some(g),
                });
                break;
            }
            let Node::And(items) = body else {
                return Err(not_backbone("expected 'condition AND F_[a,b](next stage)'", body));
            };
            let (now, later): (Vec<&Node>, Vec<&Node>) = items.iter().partition(|n| is_state(n));
            let [next] = later.as_slice() else {
                return Err(not_backbone(
                    "a stage needs exactly one F_[a,b](next stage) operand",
                    body,
                ));
            };
            let Node::Temporal {
                op: TemporalOp::Eventually,
                child: next_body,
                ..
            } = next
            else {
                return Err(not_backbone("the next stage must be reached through F_[a,b]", next));
            };
            let cond = if now.len() == 1 {
                now[0].clone()
            } else {
                Node::And(now.into_iter().cloned().collect())
            };
            stages.push(Stage {
                cond: compile(&cond)?,
                lo,
                hi,
                hold: None,
            });
            (lo, hi) = bounds(next)?;
            body = next_body;
        }
        Ok(Backbone {
            stages,
            columns: columns.to_vec(),
        })
    }

    /// Number of stages `K`.
    pub fn num_stages(&self) -> usize {
        self.stages.len()
    }
}

/// Envs per block of state; blocks are stepped in parallel from two blocks on.
pub const PARALLEL_ENVS: usize = 256;

/// How the witnesses of one stage are kept: the times it was reached, as disjoint runs
/// `[first, last]` merged whenever their windows `[w + lo, w + hi]` for the next stage touch,
/// so a run opens exactly `[first + lo, last + hi]`. A ring of `cap` runs per env suffices:
/// runs are dropped once `last + hi` is behind the time they are queried at (`lag` steps
/// before the current one for a persistence stage), and live ones are separated by gaps of
/// more than `hi - lo + 1` steps.
#[derive(Debug, Clone, Copy)]
struct RunRing {
    lo: usize,
    hi: usize,
    lag: usize,
    cap: usize,
    /// Offsets in a block: head and length `[env]`, then runs `[env][cap][first, last]`.
    head: usize,
    len: usize,
    runs: usize,
}

/// Offsets of the per-env state inside one block of [`PARALLEL_ENVS`] envs.
#[derive(Debug, Clone)]
struct BlockLayout {
    /// Steps since the reset `[env]`.
    t: usize,
    /// Furthest stage reached `[env]`.
    reached: usize,
    /// Length of the current run of steps where the persistence stage's condition holds.
    run: usize,
    /// Per stage but the last: its witness runs.
    rings: Vec<RunRing>,
    len: usize,
}

impl BlockLayout {
    fn new(backbone: &Backbone) -> Option<BlockLayout> {
        let n = PARALLEL_ENVS;
        let stages = &backbone.stages;
        let mut next = 3 * n;
        let mut rings = Vec::new();
        for s in &stages[1..] {
            let lag = s.hold.unwrap_or(0);
            let gap = s.hi.saturating_sub(s.lo).saturating_add(2);
            let cap = (s.lo.checked_add(lag)? / gap).checked_add(2)?;
            let ring = RunRing {
                lo: s.lo,
                hi: s.hi,
                lag,
                cap,
                head: next,
                len: next.checked_add(n)?,
                runs: next.checked_add(2 * n)?,
            };
            next = ring.runs.checked_add(n.checked_mul(cap)?.checked_mul(2)?)?;
            rings.push(ring);
        }
        Some(BlockLayout {
            t: 0,
            reached: n,
            run: 2 * n,
            rings,
            len: next,
        })
    }
}

impl RunRing {
    /// `i mod cap` for `i < 2 cap`.
    #[inline]
    fn wrap(&self, i: usize) -> usize {
        if i >= self.cap {
            i - self.cap
        } else {
            i
        }
    }

    /// Drops env `e`'s runs whose windows end before `q`.
    #[inline]
    fn prune(&self, st: &mut [usize], e: usize, q: usize) {
        let (h, l) = (self.head + e, self.len + e);
        while st[l] > 0 {
            let last = st[self.runs + (e * self.cap + st[h]) * 2 + 1];
            if last.saturating_add(self.hi) >= q {
                break;
            }
            st[h] = self.wrap(st[h] + 1);
            st[l] -= 1;
        }
    }

    /// Whether some witness `w` of env `e` has `w + lo <= q <= w + hi`.
    #[inline]
    fn admits(&self, st: &mut [usize], e: usize, q: usize) -> bool {
        self.prune(st, e, q);
        st[self.len + e] > 0 && st[self.runs + (e * self.cap + st[self.head + e]) * 2].saturating_add(self.lo) <= q
    }

    /// Records that env `e` reached the stage at step `t`.
    #[inline]
    fn record(&self, st: &mut [usize], e: usize, t: usize) {
        if let Some(q) = t.checked_sub(self.lag) {
            self.prune(st, e, q);
        }
        let (h, l) = (st[self.head + e], st[self.len + e]);
        if l > 0 {
            let back = self.runs + (e * self.cap + self.wrap(h + l - 1)) * 2;
            if t <= st[back + 1].saturating_add(self.hi - self.lo).saturating_add(1) {
                st[back + 1] = t;
                return;
            }
        }
        // The bound on live runs (see the type's note) keeps `l < cap` here.
        let slot = self.runs + (e * self.cap + self.wrap(h + l)) * 2;
        st[slot] = t;
        st[slot + 1] = t;
        st[self.len + e] = (l + 1).min(self.cap);
    }
}

/// Batched causal progress monitor over a [`Backbone`]: the state of all envs in flat arrays,
/// blocks of [`PARALLEL_ENVS`] envs, each `[field][env]`.
pub struct PrefixMonitor {
    backbone: Backbone,
    layout: BlockLayout,
    state: Vec<usize>,
    envs: usize,
}

impl PrefixMonitor {
    /// A monitor for `num_envs` environments.
    pub fn new(backbone: Backbone, num_envs: usize) -> Result<Self> {
        if num_envs == 0 {
            return Err(Error::invalid("num_envs", ">= 1", num_envs));
        }
        let too_big = || {
            Error::invalid(
                "num_envs",
                "small enough to allocate with these stage windows",
                num_envs,
            )
        };
        let layout = BlockLayout::new(&backbone).ok_or_else(too_big)?;
        let len = num_envs
            .div_ceil(PARALLEL_ENVS)
            .checked_mul(layout.len)
            .ok_or_else(too_big)?;
        let mut state = Vec::new();
        state.try_reserve_exact(len).map_err(|_| too_big())?;
        state.resize(len, 0);
        Ok(PrefixMonitor {
            backbone,
            layout,
            state,
            envs: num_envs,
        })
    }

    /// Number of stages `K`.
    pub fn num_stages(&self) -> usize {
        self.backbone.num_stages()
    }

    /// Number of environments.
    pub fn num_envs(&self) -> usize {
        self.envs
    }

    fn field(&self, offset: usize) -> Vec<usize> {
        (0..self.envs)
            .map(|e| self.state[(e / PARALLEL_ENVS) * self.layout.len + offset + e % PARALLEL_ENVS])
            .collect()
    }

    /// Furthest stage `b_t` reached by each environment.
    pub fn stages(&self) -> Vec<usize> {
        self.field(self.layout.reached)
    }

    /// Steps since each environment's last reset.
    pub fn steps(&self) -> Vec<usize> {
        self.field(self.layout.t)
    }

    /// The column order `step` reads.
    pub fn columns(&self) -> &[String] {
        &self.backbone.columns
    }

    /// Consumes one sample per environment (`[B, P]`) and returns the progress reward `[B]`.
    pub fn step(&mut self, margins: &[f64]) -> Result<Vec<f64>> {
        let np = self.backbone.columns.len();
        let b = self.envs;
        if margins.len() != b * np {
            return Err(Error::shape(
                "margins",
                &[margins.len()],
                format!("[{b}, {np}] (num_envs, predicates)"),
            ));
        }
        if let Some(i) = margins.iter().position(|v| v.is_nan()) {
            return Err(Error::NanMargin {
                env: i / np,
                time: self.steps()[i / np],
                predicate: self.backbone.columns[i % np].clone(),
            });
        }
        let (backbone, layout) = (&self.backbone, &self.layout);
        let mut out = vec![0.0; b];
        let job = |(i, (st, reward)): (usize, (&mut [usize], &mut [f64]))| {
            let rows = &margins[i * PARALLEL_ENVS * np..(i * PARALLEL_ENVS + reward.len()) * np];
            advance(backbone, layout, st, rows, reward);
        };
        if b <= PARALLEL_ENVS {
            self.state
                .chunks_mut(layout.len)
                .zip(out.chunks_mut(PARALLEL_ENVS))
                .enumerate()
                .for_each(job);
        } else {
            crate::pool::pool()?.install(|| {
                self.state
                    .par_chunks_mut(layout.len)
                    .zip(out.par_chunks_mut(PARALLEL_ENVS))
                    .enumerate()
                    .for_each(job);
            });
        }
        Ok(out)
    }

    /// Starts the chosen environments over (all of them for `None`).
    pub fn reset(&mut self, mask: Option<&[bool]>) -> Result<()> {
        if let Some(m) = mask {
            if m.len() != self.envs {
                return Err(Error::shape("mask", &[m.len()], format!("[{}] (num_envs)", self.envs)));
            }
        }
        let layout = &self.layout;
        for (block, st) in self.state.chunks_mut(layout.len).enumerate() {
            for e in 0..PARALLEL_ENVS.min(self.envs - block * PARALLEL_ENVS) {
                if mask.is_none_or(|m| m[block * PARALLEL_ENVS + e]) {
                    st[layout.t + e] = 0;
                    st[layout.reached + e] = 0;
                    st[layout.run + e] = 0;
                    for r in &layout.rings {
                        st[r.len + e] = 0;
                    }
                }
            }
        }
        Ok(())
    }
}

fn holds(stage: &Stage, row: &[f64]) -> bool {
    stage.cond.robustness(row) >= 0.0
}

/// One step of the envs of one block (`rows` `[n, P]`, `reward` `[n]`).
fn advance(backbone: &Backbone, layout: &BlockLayout, st: &mut [usize], rows: &[f64], reward: &mut [f64]) {
    let stages = &backbone.stages;
    let last = stages.len() - 1;
    let np = backbone.columns.len();
    let k_total = stages.len() as f64;
    for (e, r) in reward.iter_mut().enumerate() {
        let row = &rows[e * np..(e + 1) * np];
        let t = st[layout.t + e];
        let before = st[layout.reached + e];
        for (k, stage) in stages.iter().enumerate() {
            // Stage k is entered at q (its window opens there): q = t, or the start of the
            // persistence run for a G_[0,g] stage.
            let reached = match stage.hold {
                None => {
                    let enter = if k == 0 {
                        stage.lo <= t && t <= stage.hi
                    } else {
                        layout.rings[k - 1].admits(st, e, t)
                    };
                    enter && holds(stage, row)
                }
                Some(g) => {
                    let run = if holds(stage, row) { st[layout.run + e] + 1 } else { 0 };
                    st[layout.run + e] = run;
                    run > g
                        && t.checked_sub(g).is_some_and(|q| {
                            if k == 0 {
                                stage.lo <= q && q <= stage.hi
                            } else {
                                layout.rings[k - 1].admits(st, e, q)
                            }
                        })
                }
            };
            if reached {
                let r = st[layout.reached + e].max(k + 1);
                st[layout.reached + e] = r;
                if k < last {
                    layout.rings[k].record(st, e, t);
                }
            }
        }
        st[layout.t + e] = t + 1;
        *r = (st[layout.reached + e] - before) as f64 / k_total;
    }
}
