//! The online rolling-window monitor (Sec. 4.6.1) for batched environments.
//!
//! Each environment keeps its last `H + 1` samples in a mirrored ring buffer: every sample is
//! written twice, at `i` and `i + H + 1`, so the trailing window is always one contiguous slice
//! per predicate and no history is copied on a push. `push` returns, per environment, the
//! robustness of every formula at the first sample of the trailing window — the same numbers
//! [`crate::batch::rolling`] gives on the stream since the environment's last reset.

use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::program::{Columns, Program, Semantics, Workspace};

/// Fewer environments than this are pushed on the calling thread: handing them to the pool
/// costs more than it saves.
const PARALLEL_ENVS: usize = 64;

thread_local! {
    static WS: std::cell::RefCell<Workspace> = std::cell::RefCell::new(Workspace::default());
}

/// One environment's share of a push: its ring buffer, head and count, input row, output row.
type PushItem<'a> = (((&'a mut [f64], (&'a mut usize, &'a mut usize)), &'a [f64]), &'a mut [f64]);

/// A batched trailing-window monitor over a compiled bank.
pub struct RollingMonitor {
    prog: Program,
    sem: Semantics,
    envs: usize,
    window: usize,
    cap: usize,
    buf: Vec<f64>,
    head: Vec<usize>,
    count: Vec<usize>,
}

impl RollingMonitor {
    /// A monitor for `envs` environments with local horizon `window` (`H`).
    pub fn new(prog: Program, envs: usize, window: usize, sem: Semantics) -> Result<Self> {
        if envs == 0 {
            return Err(Error::invalid("num_envs", ">= 1", envs));
        }
        let cap = window
            .checked_add(1)
            .ok_or_else(|| Error::invalid("window", "small enough to allocate", window))?;
        let size = envs
            .checked_mul(prog.columns().len())
            .and_then(|v| v.checked_mul(2 * cap))
            .ok_or_else(|| Error::invalid("window", "small enough to allocate", window))?;
        let mut buf = Vec::new();
        buf.try_reserve_exact(size)
            .map_err(|_| Error::invalid("num_envs × predicates × (window + 1)", "small enough to allocate", size))?;
        buf.resize(size, 0.0);
        Ok(RollingMonitor {
            buf,
            head: vec![0; envs],
            count: vec![0; envs],
            prog,
            sem,
            envs,
            window,
            cap,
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
        let (cap, prog, sem) = (self.cap, &self.prog, self.sem);
        let env_buf = (np * 2 * cap).max(1);
        let job = |(((buf, (head, count)), row), orow): PushItem<'_>| {
            let i = *head;
            for (p, &v) in row.iter().enumerate() {
                buf[p * 2 * cap + i] = v;
                buf[p * 2 * cap + i + cap] = v;
            }
            *head = (i + 1) % cap;
            *count += 1;
            let len = (*count).min(cap);
            let view = Columns {
                data: buf,
                stride: 2 * cap,
                offset: i + cap + 1 - len,
                len,
            };
            WS.with(|cell| {
                let ws = &mut *cell.borrow_mut();
                prog.eval(&view, 1, sem, ws, |f, vals| orow[f] = vals[0]);
            });
        };
        if self.envs < PARALLEL_ENVS {
            self.buf
                .chunks_mut(env_buf)
                .zip(self.head.iter_mut().zip(self.count.iter_mut()))
                .zip(margins.chunks(np.max(1)))
                .zip(out.chunks_mut(nf.max(1)))
                .for_each(job);
        } else {
            crate::pool::pool()?.install(|| {
                self.buf
                    .par_chunks_mut(env_buf)
                    .zip(self.head.par_iter_mut().zip(self.count.par_iter_mut()))
                    .zip(margins.par_chunks(np.max(1)))
                    .zip(out.par_chunks_mut(nf.max(1)))
                    .with_min_len(PARALLEL_ENVS / 2)
                    .for_each(job);
            });
        }
        Ok(out)
    }

    /// Starts the chosen environments over (all of them for `None`).
    pub fn reset(&mut self, mask: Option<&[bool]>) -> Result<()> {
        match mask {
            None => {
                self.head.iter_mut().for_each(|h| *h = 0);
                self.count.iter_mut().for_each(|c| *c = 0);
            }
            Some(m) => {
                if m.len() != self.envs {
                    return Err(Error::shape("mask", &[m.len()], format!("[{}] (num_envs)", self.envs)));
                }
                for (e, &r) in m.iter().enumerate() {
                    if r {
                        self.head[e] = 0;
                        self.count[e] = 0;
                    }
                }
            }
        }
        Ok(())
    }
}
