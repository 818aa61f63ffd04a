//! Errors of the acoustics crate. Every fallible public function returns [`Result`].

use thiserror::Error;

/// Everything that can go wrong in this crate. No function panics on user input.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum AcousticsError {
    /// A parameter is out of its physical or allowed range.
    #[error("invalid parameter `{name}` = {value}: {reason}")]
    InvalidParameter {
        name: &'static str,
        value: f64,
        reason: &'static str,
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
