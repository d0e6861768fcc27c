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

use std::collections::VecDeque;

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
                let col = columns.iter().position(|c| *c == text).ok_or_else(|| Error::UnknownPredicate {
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
                    return Err(not_backbone("a persistence stage's operand must be a state condition", body));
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
                return Err(not_backbone("a stage needs exactly one F_[a,b](next stage) operand", body));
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

/// The times a stage was reached that can still open the next stage's window `[w + lo, w + hi]`.
/// With `lo = 0` the latest time dominates every earlier one, so it alone is kept.
#[derive(Debug, Clone)]
enum Witnesses {
    Latest(Option<usize>),
    All(VecDeque<usize>),
}

impl Witnesses {
    fn clear(&mut self) {
        match self {
            Witnesses::Latest(w) => *w = None,
            Witnesses::All(q) => q.clear(),
        }
    }

    fn record(&mut self, t: usize) {
        match self {
            Witnesses::Latest(w) => *w = Some(t),
            Witnesses::All(q) => q.push_back(t),
        }
    }

    /// Whether some witness `w` has `w + lo <= t <= w + hi`; drops witnesses too old for `t`.
    fn admits(&mut self, t: usize, lo: usize, hi: usize) -> bool {
        match self {
            Witnesses::Latest(w) => w.is_some_and(|w| w.saturating_add(hi) >= t && w + lo <= t),
            Witnesses::All(q) => {
                while q.front().is_some_and(|&w| w.saturating_add(hi) < t) {
                    q.pop_front();
                }
                q.front().is_some_and(|&w| w + lo <= t)
            }
        }
    }
}

#[derive(Debug, Clone, Default)]
struct EnvState {
    t: usize,
    reached: usize,
    witnesses: Vec<Witnesses>,
    run: usize,
    eligible: VecDeque<bool>,
}

impl EnvState {
    fn clear(&mut self) {
        self.t = 0;
        self.reached = 0;
        self.witnesses.iter_mut().for_each(Witnesses::clear);
        self.run = 0;
        self.eligible.clear();
    }
}

/// Fewer environments than this are stepped on the calling thread.
const PARALLEL_ENVS: usize = 512;


/// Batched causal progress monitor over a [`Backbone`].
pub struct PrefixMonitor {
    backbone: Backbone,
    envs: Vec<EnvState>,
}

impl PrefixMonitor {
    /// A monitor for `num_envs` environments.
    pub fn new(backbone: Backbone, num_envs: usize) -> Result<Self> {
        if num_envs == 0 {
            return Err(Error::invalid("num_envs", ">= 1", num_envs));
        }
        let k = backbone.num_stages();
        let proto = EnvState {
            witnesses: (0..k)
                .map(|i| match backbone.stages.get(i + 1) {
                    Some(next) if next.lo > 0 => Witnesses::All(VecDeque::new()),
                    _ => Witnesses::Latest(None),
                })
                .collect(),
            ..EnvState::default()
        };
        let mut envs = Vec::new();
        envs.try_reserve_exact(num_envs)
            .map_err(|_| Error::invalid("num_envs", "small enough to allocate", num_envs))?;
        envs.resize(num_envs, proto);
        Ok(PrefixMonitor { backbone, envs })
    }

    /// Number of stages `K`.
    pub fn num_stages(&self) -> usize {
        self.backbone.num_stages()
    }

    /// Number of environments.
    pub fn num_envs(&self) -> usize {
        self.envs.len()
    }

    /// Furthest stage `b_t` reached by each environment.
    pub fn stages(&self) -> Vec<usize> {
        self.envs.iter().map(|e| e.reached).collect()
    }

    /// Steps since each environment's last reset.
    pub fn steps(&self) -> Vec<usize> {
        self.envs.iter().map(|e| e.t).collect()
    }

    /// The column order `step` reads.
    pub fn columns(&self) -> &[String] {
        &self.backbone.columns
    }

    /// Consumes one sample per environment (`[B, P]`) and returns the progress reward `[B]`.
    pub fn step(&mut self, margins: &[f64]) -> Result<Vec<f64>> {
        let np = self.backbone.columns.len();
        let b = self.envs.len();
        if margins.len() != b * np {
            return Err(Error::shape("margins", &[margins.len()], format!("[{b}, {np}] (num_envs, predicates)")));
        }
        if let Some(i) = margins.iter().position(|v| v.is_nan()) {
            return Err(Error::NanMargin {
                env: i / np,
                time: self.envs[i / np].t,
                predicate: self.backbone.columns[i % np].clone(),
            });
        }
        let backbone = &self.backbone;
        let k = backbone.num_stages() as f64;
        let mut out = vec![0.0; b];
        let job = |((env, row), reward): ((&mut EnvState, &[f64]), &mut f64)| {
            let before = env.reached;
            advance(backbone, env, row);
            *reward = (env.reached - before) as f64 / k;
        };
        if self.envs.len() < PARALLEL_ENVS {
            self.envs
                .iter_mut()
                .zip(margins.chunks(np.max(1)))
                .zip(out.iter_mut())
                .for_each(job);
        } else {
            crate::pool::pool()?.install(|| {
                self.envs
                    .par_iter_mut()
                    .zip(margins.par_chunks(np.max(1)))
                    .zip(out.par_iter_mut())
                    .with_min_len(PARALLEL_ENVS / 2)
                    .for_each(job);
            });
        }
        Ok(out)
    }

    /// Starts the chosen environments over (all of them for `None`).
    pub fn reset(&mut self, mask: Option<&[bool]>) -> Result<()> {
        if let Some(m) = mask {
            if m.len() != self.envs.len() {
                return Err(Error::shape("mask", &[m.len()], format!("[{}] (num_envs)", self.envs.len())));
            }
            for (env, &r) in self.envs.iter_mut().zip(m) {
                if r {
                    env.clear();
                }
            }
        } else {
            self.envs.iter_mut().for_each(EnvState::clear);
        }
        Ok(())
    }
}

fn holds(stage: &Stage, row: &[f64]) -> bool {
    stage.cond.robustness(row) >= 0.0
}

/// Whether stage `k` may be reached at step `t`: inside the first window for `k = 0`, else
/// within `[w + lo, w + hi]` of some witness `w` of stage `k - 1`.
fn may_enter(backbone: &Backbone, env: &mut EnvState, k: usize, t: usize) -> bool {
    let s = &backbone.stages[k];
    if k == 0 {
        return s.lo <= t && t <= s.hi;
    }
    env.witnesses[k - 1].admits(t, s.lo, s.hi)
}

fn advance(backbone: &Backbone, env: &mut EnvState, row: &[f64]) {
    let t = env.t;
    let last = backbone.stages.len() - 1;
    for k in 0..=last {
        let stage = &backbone.stages[k];
        let enter = may_enter(backbone, env, k, t);
        let reached = match stage.hold {
            None => enter && holds(stage, row),
            Some(g) => {
                env.eligible.push_back(enter);
                if env.eligible.len() > g + 1 {
                    env.eligible.pop_front();
                }
                env.run = if holds(stage, row) { env.run + 1 } else { 0 };
                env.run > g && env.eligible.len() == g + 1 && env.eligible.front() == Some(&true)
            }
        };
        if reached {
            env.reached = env.reached.max(k + 1);
            if k < last {
                env.witnesses[k].record(t);
            }
        }
    }
    env.t += 1;
}
