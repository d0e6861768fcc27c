//! # video2stl — batched discrete-time STL robustness
//!
//! The kernel of the Video2STL pipeline: discrete-time Signal Temporal Logic robustness over
//! batched margin buffers `[envs, time, predicates]`.
//!
//! * [`formula`] and [`parser`]: the PSTL grammar (paper Sec. 4.2) with symbolic bounds.
//! * [`program`]: a bank compiled once into a flat, hash-consed instruction list.
//! * [`smooth`]: the sign-preserving Boltzmann reductions `smin_sp`/`smax_sp` (Sec. 4.5).
//! * [`window`]: sliding reductions whose cost does not grow with the window length.
//! * [`batch`]: full robustness signals and rolling-window robustness (Sec. 4.6.1), offline.
//! * [`incremental`]: trailing-window evaluation that recomputes only values not yet final.
//! * [`lanes`]: the env-lane state of the online monitor (envs as the innermost axis), with
//!   the smooth semantics' lane kernels in `soft_lanes`.
//! * [`monitor`]: the online rolling-window monitor (Sec. 4.6.1).
//! * [`prefix`]: the causal prefix monitor for the long-horizon backbone (Sec. 4.6.2).
//!
//! ## Semantics
//! Time is discrete (integer steps), intervals are inclusive, a trace is `x[t, p]` for
//! `t = 0..T-1`. An atom's robustness is its margin column; `NOT f = -ρ(f)`; `AND` is `min`,
//! `OR` is `max` (n-ary chains are one reduction); `f -> g = max(-ρ(f), ρ(g))`;
//! `ρ(F_[a,b] f, t) = max ρ(f, t')` over `t' ∈ [t+a, min(t+b, T-1)]`, `G` the same with `min`;
//! an empty window gives `-inf` for `F` and `+inf` for `G`. The smooth semantics replace every
//! `min`/`max` by `smin_sp`/`smax_sp`, with one sharpness for Boolean and one for temporal
//! reductions. `span(F_[a,b] g) = b + span(g)`.
//!
//! The Python bindings live in the `python` module behind the `python` feature, so
//! `cargo test` and `cargo bench` need no Python.

#![warn(missing_docs)]

pub mod batch;
pub mod error;
pub mod formula;
pub mod incremental;
pub mod lanes;
pub mod monitor;
pub mod parser;
pub mod pool;
pub mod prefix;
pub mod program;
pub mod smooth;
mod soft_lanes;
pub mod window;

#[cfg(feature = "python")]
mod python;

pub use batch::Dims;
pub use error::{Error, Result};
pub use formula::{Bound, Formula, Node, TemporalOp, MAX_DEPTH};
pub use monitor::RollingMonitor;
pub use prefix::{Backbone, PrefixMonitor};
pub use program::{Program, Semantics};
