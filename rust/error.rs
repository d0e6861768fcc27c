//! The one error type of the crate.
//!
//! Every fallible entry point returns [`Result`]; the Python bindings map each variant to a
//! `ValueError`, `KeyError` or `TypeError` whose message names the offending field, shape,
//! predicate or position.

use thiserror::Error;

/// Everything that can go wrong when parsing, compiling or evaluating a formula.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum Error {
    /// The formula text does not follow the grammar.
    #[error("parse error at position {position} near {token:?}: {message}")]
    Parse {
        /// 0-based character offset of the offending token.
        position: usize,
        /// The offending token's text (empty at the end of the input).
        token: String,
        /// What was expected.
        message: String,
    },
    /// A symbolic bound has no value.
    #[error("unbound symbolic parameter {name:?} in {context}")]
    UnboundParameter {
        /// The symbol.
        name: String,
        /// The operator it bounds, as text.
        context: String,
    },
    /// A parameter value is not a non-negative integer.
    #[error("parameter {name:?} must be a non-negative integer, got {value}")]
    InvalidParameter {
        /// The symbol.
        name: String,
        /// The rejected value, as text.
        value: String,
    },
    /// A temporal interval `[lo, hi]` with `lo > hi`.
    #[error("reversed interval [{lo}, {hi}] in {context}: the lower bound exceeds the upper bound")]
    ReversedInterval {
        /// Lower bound.
        lo: u64,
        /// Upper bound.
        hi: u64,
        /// The operator, as text.
        context: String,
    },
    /// A formula uses a predicate that is not among the signal columns.
    #[error("unknown predicate {predicate:?}: not among the columns {columns:?}")]
    UnknownPredicate {
        /// The predicate's canonical text.
        predicate: String,
        /// The available columns.
        columns: Vec<String>,
    },
    /// The same predicate names two columns.
    #[error("duplicate predicate column {predicate:?}")]
    DuplicatePredicate {
        /// The repeated name.
        predicate: String,
    },
    /// An array has the wrong shape.
    #[error("{what} has shape {got:?}, expected {expected}")]
    Shape {
        /// Which argument.
        what: String,
        /// The shape that was given.
        got: Vec<usize>,
        /// A description of the expected shape.
        expected: String,
    },
    /// A margin is NaN.
    #[error("NaN margin at env {env}, time {time}, predicate {predicate:?}")]
    NanMargin {
        /// Environment (batch) index.
        env: usize,
        /// Time step (for monitors: steps since the env's last reset).
        time: usize,
        /// The predicate column's name.
        predicate: String,
    },
    /// A window length or count that must be non-negative/positive is not.
    #[error("{what} must be {requirement}, got {value}")]
    InvalidArgument {
        /// Which argument.
        what: String,
        /// What it must satisfy.
        requirement: String,
        /// The rejected value, as text.
        value: String,
    },
    /// A formula tree nests deeper than [`crate::formula::MAX_DEPTH`] operators.
    #[error("the formula nests deeper than {limit} operators, the nesting limit")]
    TooDeep {
        /// The limit.
        limit: usize,
    },
    /// A formula is not of the nested-sequence backbone shape a prefix monitor needs.
    #[error("not a nested-sequence backbone: {reason} (at {subformula})")]
    NotABackbone {
        /// Why.
        reason: String,
        /// The subformula where the shape broke, as text.
        subformula: String,
    },
}

/// Shorthand for `std::result::Result<T, Error>`.
pub type Result<T> = std::result::Result<T, Error>;

impl Error {
    pub(crate) fn invalid(what: &str, requirement: &str, value: impl ToString) -> Self {
        Error::InvalidArgument {
            what: what.to_string(),
            requirement: requirement.to_string(),
            value: value.to_string(),
        }
    }

    pub(crate) fn shape(what: &str, got: &[usize], expected: impl Into<String>) -> Self {
        Error::Shape {
            what: what.to_string(),
            got: got.to_vec(),
            expected: expected.into(),
        }
    }
}
