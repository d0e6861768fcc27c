//! The online rolling-window monitor (Sec. 4.6.1) for batched environments.
//!
//! `push` returns, per environment, the robustness of every formula at the first sample of the
//! trailing window `x[max(0, t-H) ..= t]` of the stream since the environment's last reset —
//! the same numbers [`crate::batch::rolling`] gives (for the smooth semantics, up to rounding).
//! The state is laid out in env lanes ([`crate::lanes`]): every env runs the same program in
//! lockstep, one lane operation per node and position, for the hard and the smooth semantics
//! alike. Horizons whose lane state would be much larger than the per-env rings run the per-env
//! incremental engine ([`crate::incremental`]) that the offline rolling robustness uses. Either
//! way no history is copied, and only node values that are not final yet are updated.

use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::incremental::{self, EnvRings, Plan, PushScratch};
use crate::lanes::Lanes;
use crate::program::{Program, Semantics};

/// Fewer environments than this are pushed on the calling thread: handing them to the pool
/// costs more than it saves.
const PARALLEL_ENVS: usize = 64;

thread_local! {
    static SCRATCH: std::cell::RefCell<PushScratch> = std::cell::RefCell::new(PushScratch::default());
}

/// One environment's share of a push: its rings, final markers and count, input and output row.
type PushItem<'a> = (
    ((&'a mut [f64], (&'a mut [usize], &'a mut usize)), &'a [f64]),
    &'a mut [f64],
);

/// Lane state is used while it is at most this many times the per-env rings (or this many
/// samples, whichever is more): long horizons make every lane ring as long as the window.
const LANE_GROWTH: usize = 8;
const LANE_FLOOR: usize = 1 << 22;

/// Per-env rings of the incremental engine.
struct PerEnv {
    plan: Plan,
    rings: Vec<f64>,
    final_next: Vec<usize>,
}

enum Engine {
    Lanes(Lanes),
    PerEnv(PerEnv),
}

/// A batched trailing-window monitor over a compiled bank.
pub struct RollingMonitor {
    prog: Program,
    engine: Engine,
    sem: Semantics,
    envs: usize,
    window: usize,
    count: Vec<usize>,
}

fn alloc<T: Clone>(len: Option<usize>, fill: T, what: &str) -> Result<Vec<T>> {
    let too_big = || Error::invalid(what, "small enough to allocate", "the requested size");
    let len = len.ok_or_else(too_big)?;
    let mut v = Vec::new();
    v.try_reserve_exact(len).map_err(|_| too_big())?;
    v.resize(len, fill);
    Ok(v)
}

impl RollingMonitor {
    /// A monitor for `envs` environments with local horizon `window` (`H`).
    pub fn new(prog: Program, envs: usize, window: usize, sem: Semantics) -> Result<Self> {
        if envs == 0 {
            return Err(Error::invalid("num_envs", ">= 1", envs));
        }
        let plan = Plan::new(&prog, window);
        let per_env = plan.env_len().and_then(|l| l.checked_mul(envs));
        let lane_len = Lanes::state_len(&prog, envs, window, sem);
        let lanes_fit = match (lane_len, per_env) {
            (Some(l), Some(p)) => l <= p.saturating_mul(LANE_GROWTH).max(LANE_FLOOR),
            (Some(l), None) => l <= LANE_FLOOR,
            (None, _) => false,
        };
        let lanes = if lanes_fit {
            Lanes::new(&prog, envs, window, sem)
        } else {
            None
        };
        let engine = match lanes {
            Some(l) => Engine::Lanes(l),
            None => {
                let what = "num_envs × (predicates + nodes) × (window + 1)";
                let rings = alloc(per_env, 0.0, what)?;
                let final_next = alloc(plan.num_instrs().checked_mul(envs), 0usize, what)?;
                Engine::PerEnv(PerEnv {
                    plan,
                    rings,
                    final_next,
                })
            }
        };
        Ok(RollingMonitor {
            count: vec![0; envs],
            engine,
            prog,
            sem,
            envs,
            window,
        })
    }

    /// Number of environments.
    pub fn num_envs(&self) -> usize {
        self.envs
    }

    /// The local horizon `H`.
    pub fn window(&self) -> usize {
        self.window
    }

    /// The compiled bank.
    pub fn program(&self) -> &Program {
        &self.prog
    }

    /// Samples pushed since each environment's last reset.
    pub fn steps(&self) -> &[usize] {
        &self.count
    }

    /// Appends one sample per environment (`margins` is `[B, P]` row-major) and returns the
    /// rolling robustness `[B, F]`. On error nothing is changed.
    pub fn push(&mut self, margins: &[f64]) -> Result<Vec<f64>> {
        let np = self.prog.columns().len();
        if margins.len() != self.envs * np {
            return Err(Error::shape(
                "margins",
                &[margins.len()],
                format!("[{}, {}] (num_envs, predicates)", self.envs, np),
            ));
        }
        if let Some(i) = margins.iter().position(|v| v.is_nan()) {
            return Err(Error::NanMargin {
                env: i / np,
                time: self.count[i / np],
                predicate: self.prog.columns()[i % np].clone(),
            });
        }
        let nf = self.prog.num_outputs();
        let mut out = vec![0.0; self.envs * nf];
        match &mut self.engine {
            Engine::Lanes(lanes) => lanes.push(margins, &mut out)?,
            Engine::PerEnv(per_env) => {
                Self::push_per_env(&self.prog, per_env, self.sem, &mut self.count, margins, &mut out)?
            }
        }
        self.count.iter_mut().for_each(|c| *c += 1);
        Ok(out)
    }

    fn push_per_env(
        prog: &Program,
        per_env: &mut PerEnv,
        sem: Semantics,
        count: &mut [usize],
        margins: &[f64],
        out: &mut [f64],
    ) -> Result<()> {
        let np = prog.columns().len();
        let nf = prog.num_outputs();
        let envs = count.len();
        let PerEnv {
            plan,
            rings,
            final_next,
        } = per_env;
        if plan.num_instrs() == 0 {
            return Ok(());
        }
        let plan = &*plan;
        // The per-env engine advances a copy of each count; the caller advances the counts.
        let job = |(((rings, (final_next, count)), row), orow): PushItem<'_>| {
            SCRATCH.with(|cell| {
                let mut t = *count;
                let env = EnvRings {
                    rings,
                    final_next,
                    count: &mut t,
                };
                incremental::push(prog, plan, sem, env, row, orow, &mut cell.borrow_mut());
            });
        };
        let env_len = plan.env_len().unwrap_or(0).max(1);
        let ni = plan.num_instrs().max(1);
        if envs < PARALLEL_ENVS {
            rings
                .chunks_mut(env_len)
                .zip(final_next.chunks_mut(ni).zip(count.iter_mut()))
                .zip(margins.chunks(np.max(1)))
                .zip(out.chunks_mut(nf.max(1)))
                .for_each(job);
        } else {
            crate::pool::pool()?.install(|| {
                rings
                    .par_chunks_mut(env_len)
                    .zip(final_next.par_chunks_mut(ni).zip(count.par_iter_mut()))
                    .zip(margins.par_chunks(np.max(1)))
                    .zip(out.par_chunks_mut(nf.max(1)))
                    .with_min_len(PARALLEL_ENVS / 2)
                    .for_each(job);
            });
        }
        Ok(())
    }

    /// Starts the chosen environments over (all of them for `None`).
    pub fn reset(&mut self, mask: Option<&[bool]>) -> Result<()> {
        if let Some(m) = mask {
            if m.len() != self.envs {
                return Err(Error::shape("mask", &[m.len()], format!("[{}] (num_envs)", self.envs)));
            }
        }
        for e in 0..self.envs {
            if mask.is_none_or(|m| m[e]) {
                self.count[e] = 0;
                match &mut self.engine {
                    Engine::Lanes(lanes) => lanes.reset(e),
                    Engine::PerEnv(p) => {
                        let ni = p.plan.num_instrs();
                        incremental::reset(&mut p.final_next[e * ni..(e + 1) * ni], &mut self.count[e]);
                    }
                }
            }
        }
        Ok(())
    }
}
