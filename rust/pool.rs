//! The thread pool that batched kernels run on.
//!
//! Its size defaults to the `VIDEO2STL_NUM_THREADS` environment variable, else the number of
//! available cores, and can be changed at run time with [`set_num_threads`].

use std::sync::{Arc, RwLock};

use rayon::{ThreadPool, ThreadPoolBuilder};

use crate::error::{Error, Result};

static POOL: RwLock<Option<Arc<ThreadPool>>> = RwLock::new(None);

fn default_threads() -> usize {
    std::env::var("VIDEO2STL_NUM_THREADS")
        .ok()
        .and_then(|v| v.trim().parse::<usize>().ok())
        .filter(|&n| n > 0)
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, std::num::NonZeroUsize::get))
}

fn build(n: usize) -> Result<Arc<ThreadPool>> {
    ThreadPoolBuilder::new()
        .num_threads(n)
        .thread_name(|i| format!("video2stl-{i}"))
        .build()
        .map(Arc::new)
        .map_err(|e| Error::invalid("num_threads", "a size the OS can start", format!("{n} ({e})")))
}

/// The current pool, created on first use.
pub fn pool() -> Result<Arc<ThreadPool>> {
    if let Ok(guard) = POOL.read() {
        if let Some(p) = guard.as_ref() {
            return Ok(Arc::clone(p));
        }
    }
    let mut guard = POOL.write().unwrap_or_else(std::sync::PoisonError::into_inner);
    if let Some(p) = guard.as_ref() {
        return Ok(Arc::clone(p));
    }
    let p = build(default_threads())?;
    *guard = Some(Arc::clone(&p));
    Ok(p)
}

/// Replaces the pool by one of `n` threads (`n >= 1`).
pub fn set_num_threads(n: usize) -> Result<()> {
    if n == 0 {
        return Err(Error::invalid("num_threads", ">= 1", n));
    }
    let p = build(n)?;
    *POOL.write().unwrap_or_else(std::sync::PoisonError::into_inner) = Some(p);
    Ok(())
}

/// The number of threads of the current pool.
pub fn num_threads() -> Result<usize> {
    Ok(pool()?.current_num_threads())
}
