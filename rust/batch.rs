//! Offline evaluation of a compiled bank over batched signal buffers `[B, T, P]`.
//!
//! [`robustness`] is the full robustness signal `ρ(φ, x, t)` for every `t`; [`rolling`] is the
//! rolling-window robustness of Sec. 4.6.1: at step `t`, each formula evaluated at the first
//! sample of the trailing window `x[max(0, t-H) ..= t]`, the window's end treated as the end of
//! the trace. Environments (and, for long single traces, blocks of time) run in parallel.

use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::incremental::{self, EnvRings, Plan, PushScratch};
use crate::program::{Columns, Program, Semantics, Workspace};

/// The shape of a batched signal buffer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Dims {
    /// Environments.
    pub envs: usize,
    /// Time steps.
    pub time: usize,
    /// Predicate columns.
    pub preds: usize,
}

/// Checks length and column count, and refuses NaN (naming env, time and predicate).
pub fn validate(prog: &Program, x: &[f64], d: Dims) -> Result<()> {
    if d.preds != prog.columns().len() {
        return Err(Error::shape(
            "margins",
            &[d.envs, d.time, d.preds],
            format!("{} predicate columns {:?}", prog.columns().len(), prog.columns()),
        ));
    }
    if x.len() != d.envs * d.time * d.preds {
        return Err(Error::shape(
            "margins",
            &[x.len()],
            format!("{} values", d.envs * d.time * d.preds),
        ));
    }
    if let Some(i) = x.iter().position(|v| v.is_nan()) {
        let p = i % d.preds;
        let t = (i / d.preds) % d.time.max(1);
        let e = i / (d.preds * d.time.max(1));
        return Err(Error::NanMargin {
            env: e,
            time: t,
            predicate: prog.columns()[p].clone(),
        });
    }
    Ok(())
}

fn transpose(x: &[f64], time: usize, preds: usize, out: &mut Vec<f64>) {
    out.resize(time * preds, 0.0);
    for (t, row) in x.chunks_exact(preds).enumerate() {
        for (p, &v) in row.iter().enumerate() {
            out[p * time + t] = v;
        }
    }
}

static PARALLEL_WS: std::sync::Mutex<Option<(Workspace, Vec<f64>)>> = std::sync::Mutex::new(None);

thread_local! {
    static ROLLING_SCRATCH: std::cell::RefCell<PushScratch> = std::cell::RefCell::new(PushScratch::default());
    static WS: std::cell::RefCell<(Workspace, Vec<f64>)> = std::cell::RefCell::new((Workspace::default(), Vec::new()));
}

/// Full robustness signal: `x` is `[B, T, P]` row-major; the result is `[B, T, F]`.
///
/// Environments run in parallel; a single long trace instead splits each window pass into
/// blocks on the pool.
pub fn robustness(prog: &Program, x: &[f64], d: Dims, sem: Semantics) -> Result<Vec<f64>> {
    validate(prog, x, d)?;
    let nf = prog.num_outputs();
    let mut out = vec![0.0; d.envs * d.time * nf];
    if d.time == 0 || nf == 0 {
        return Ok(out);
    }
    if d.envs == 1 && d.time >= PARALLEL_TIME {
        // A shared parallel workspace keeps its (large) buffers between calls; a concurrent
        // caller that finds it taken uses a fresh one.
        let mut guard = PARALLEL_WS.try_lock().ok();
        let mut fresh = None;
        let (ws, cols) = match guard.as_deref_mut() {
            Some(slot) => slot.get_or_insert_with(|| (Workspace::parallel(), Vec::new())),
            None => fresh.insert((Workspace::parallel(), Vec::new())),
        };
        transpose(x, d.time, d.preds, cols);
        let view = Columns {
            data: cols,
            stride: d.time,
            offset: 0,
            len: d.time,
        };
        crate::pool::pool()?.install(|| {
            prog.eval(&view, d.time, sem, ws, |f, vals| {
                for (t, &v) in vals.iter().enumerate() {
                    out[t * nf + f] = v;
                }
            });
        });
        return Ok(out);
    }
    let env_in = d.time * d.preds;
    let job = |(xe, oe): (&[f64], &mut [f64])| {
        WS.with(|cell| {
            let (ws, cols) = &mut *cell.borrow_mut();
            transpose(xe, d.time, d.preds, cols);
            let view = Columns {
                data: cols,
                stride: d.time,
                offset: 0,
                len: d.time,
            };
            prog.eval(&view, d.time, sem, ws, |f, vals| {
                for (t, &v) in vals.iter().enumerate() {
                    oe[t * nf + f] = v;
                }
            });
        });
    };
    if d.envs * d.time < SEQUENTIAL_SAMPLES {
        x.chunks(env_in.max(1))
            .zip(out.chunks_mut((d.time * nf).max(1)))
            .for_each(job);
    } else {
        crate::pool::pool()?.install(|| {
            x.par_chunks(env_in.max(1))
                .zip(out.par_chunks_mut((d.time * nf).max(1)))
                .for_each(job);
        });
    }
    Ok(out)
}

/// Time steps per parallel block of [`rolling`] (at least four windows long).
const ROLLING_BLOCK: usize = 2048;

/// Inputs with fewer samples than this run on the calling thread: handing them to the pool
/// costs more than it saves.
const SEQUENTIAL_SAMPLES: usize = 4096;

/// A single trace at least this long splits its window passes over the pool.
const PARALLEL_TIME: usize = 1 << 14;

/// Rolling-window robustness with local horizon `window` (`H`): `[B, T, P]` → `[B, T, F]`.
///
/// Streams each environment through the incremental engine of [`crate::monitor`], so the
/// offline and online values are computed the same way. Time is cut into blocks that run in
/// parallel; a block starting at `t0` first replays `x[t0 - H .. t0]`, which is all the history
/// a trailing window of length `H` reads.
pub fn rolling(prog: &Program, x: &[f64], d: Dims, window: usize, sem: Semantics) -> Result<Vec<f64>> {
    validate(prog, x, d)?;
    let nf = prog.num_outputs();
    let mut out = vec![0.0; d.envs * d.time * nf];
    if d.time == 0 || nf == 0 {
        return Ok(out);
    }
    // A window reaching past the start of the trace changes nothing, so it is clipped to the
    // trace length before any ring is sized.
    let window = window.min(d.time.saturating_sub(1));
    let plan = Plan::new(prog, window);
    let env_len = plan
        .env_len()
        .ok_or_else(|| Error::invalid("window", "small enough to allocate", window))?;
    let block = ROLLING_BLOCK.max(window.saturating_mul(4));
    let env_in = d.time * d.preds;
    let job = |(e, blk, oblock): (usize, usize, &mut [f64])| {
        let t0 = blk * block;
        let s0 = t0.saturating_sub(window);
        let mut rings = vec![0.0; env_len];
        let mut final_next = vec![0usize; plan.num_instrs()];
        let mut count = 0usize;
        let mut sink = vec![0.0; nf];
        let xe = &x[e * env_in..(e + 1) * env_in];
        ROLLING_SCRATCH.with(|cell| {
            let scratch = &mut *cell.borrow_mut();
            for (t, row) in xe
                .chunks_exact(d.preds)
                .enumerate()
                .take(t0 + oblock.len() / nf)
                .skip(s0)
            {
                let env = EnvRings {
                    rings: &mut rings,
                    final_next: &mut final_next,
                    count: &mut count,
                };
                let orow = if t >= t0 {
                    &mut oblock[(t - t0) * nf..(t - t0 + 1) * nf]
                } else {
                    &mut sink[..]
                };
                incremental::push(prog, &plan, sem, env, row, orow, scratch);
            }
        });
    };
    if d.envs * d.time < SEQUENTIAL_SAMPLES {
        out.chunks_mut(d.time * nf)
            .enumerate()
            .flat_map(|(e, oe)| oe.chunks_mut(block * nf).enumerate().map(move |(blk, ob)| (e, blk, ob)))
            .for_each(job);
    } else {
        crate::pool::pool()?.install(|| {
            out.par_chunks_mut(d.time * nf)
                .enumerate()
                .flat_map(|(e, oe)| {
                    oe.par_chunks_mut(block * nf)
                        .enumerate()
                        .map(move |(blk, ob)| (e, blk, ob))
                })
                .for_each(job);
        });
    }
    Ok(out)
}
