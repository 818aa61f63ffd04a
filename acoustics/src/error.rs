//! Errors of the acoustics crate. Every fallible public function returns [`Result`].

use thiserror::Error;

/// Everything that can go wrong in this crate. No function panics on user input.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum AcousticsError {
    /// A parameter is out of its physical or allowed range.
    #[error("invalid parameter `{name}` = {}: {reason}", show(*.value))]
    InvalidParameter {
        name: &'static str,
        value: f64,
        reason: &'static str,
    },
    /// A number outside its physically meaningful range.
    #[error("`{name}` = {}: expected a number from {lo} to {hi}", show(*.value))]
    OutOfRange {
        name: &'static str,
        value: f64,
        lo: f64,
        hi: f64,
    },
    /// A name or spelled value that is not one of those known.
    #[error("unknown {what} `{given}`: expected {expected}")]
    Unknown {
        what: &'static str,
        given: String,
        expected: &'static str,
    },
    /// Two inputs that must agree in length do not.
    #[error("length mismatch in {context}: expected {expected}, got {got}")]
    LengthMismatch {
        context: &'static str,
        expected: usize,
        got: usize,
    },
    /// A computation produced NaN or infinity; `context` says where.
    #[error("non-finite value in {context}")]
    NonFinite { context: String },
    /// A board description is invalid.
    #[error("invalid board: {0}")]
    InvalidBoard(String),
    /// A file could not be read or parsed.
    #[error("cannot load {path}: {reason}")]
    Load { path: String, reason: String },
    /// The point lies on a transducer (distance zero), where the field is singular.
    #[error("point {point:?} coincides with transducer {transducer}")]
    OnTransducer { point: [f64; 3], transducer: usize },
    /// The physics has no answer here (e.g. no equilibrium exists).
    #[error("{0}")]
    NoSolution(String),
}

/// Result alias of this crate.
pub type Result<T> = std::result::Result<T, AcousticsError>;

/// Checks a user parameter: finite and strictly positive.
pub(crate) fn positive(name: &'static str, value: f64) -> Result<f64> {
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(AcousticsError::InvalidParameter {
            name,
            value,
            reason: "must be finite and > 0",
        })
    }
}

/// Checks a user parameter: finite and within [lo, hi].
pub(crate) fn within(name: &'static str, value: f64, lo: f64, hi: f64) -> Result<f64> {
    if value.is_finite() && (lo..=hi).contains(&value) {
        Ok(value)
    } else {
        Err(AcousticsError::OutOfRange {
            name,
            value,
            lo,
            hi,
        })
    }
}

/// A number as people write it: 8.02, 1e308, 1e-300.
pub fn show(x: f64) -> String {
    if x.is_finite() && x != 0.0 && (x.abs() < 1e-3 || x.abs() >= 1e6) {
        format!("{x:e}")
    } else {
        format!("{x}")
    }
}
