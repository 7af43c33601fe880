//! The server crate's one error type.

use thiserror::Error;

#[derive(Debug, Error)]
pub enum Error {
    #[error("{what} has {got} samples, expected {expected}")]
    WrongLength {
        what: &'static str,
        expected: usize,
        got: usize,
    },
    #[error("{what}[{index}] is {value}, not a finite number")]
    NonFinite {
        what: &'static str,
        index: usize,
        value: f64,
    },
    #[error("iteration numbers start at 1, got {0}")]
    BadIteration(u64),
    #[error("invalid law: {0}")]
    InvalidLaw(String),
    #[error("invalid reference: {0}")]
    InvalidReference(String),
    #[error("law state does not fit this law: {0}")]
    LawState(String),
    #[error("FFT failed: {0}")]
    Fft(String),
    #[error("{path}: {message}")]
    File { path: String, message: String },
}
