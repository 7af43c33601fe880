//! The core crate's one error type.

use std::path::PathBuf;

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
    /// A trial the law has learned already: learning it again would count its noise twice.
    #[error("trial {iteration} is not after trial {last}, the last one learned")]
    AlreadyLearned { iteration: u64, last: u64 },
    #[error("invalid law: {0}")]
    InvalidLaw(String),
    /// An axis's id, units or spelling, naming the field.
    #[error("invalid axis: {0}")]
    InvalidAxis(String),
    #[error("invalid reference: {0}")]
    InvalidReference(String),
    #[error("law state does not fit this law: {0}")]
    LawState(String),
    /// Saved state whose layout byte this build does not know: written by a newer build, or
    /// damaged.
    #[error(
        "the saved state of law `{law}` is in layout {found}, which this build cannot read \
         (it reads layouts up to {newest})"
    )]
    UnknownStateLayout { law: String, found: u8, newest: u8 },
    #[error("law state cannot be encoded or decoded")]
    StateEncoding(#[source] ilc_proto::ProtoError),
    #[error("FFT failed")]
    Fft(#[source] realfft::FftError),
    #[error("{}", path.display())]
    Csv {
        path: PathBuf,
        #[source]
        source: csv::Error,
    },
    #[error("{}: {message}", path.display())]
    CsvContent { path: PathBuf, message: String },
    #[error("{}", path.display())]
    InFile {
        path: PathBuf,
        #[source]
        source: Box<Error>,
    },
    #[error("invalid plant: {0}")]
    Plant(String),
    /// Periodic trials need a periodic steady state, which only a stable plant has.
    #[error(
        "the plant is not stable (a pole on or outside the unit circle): it has no periodic \
         steady state, so periodic trial mode cannot be used; use transient trial mode"
    )]
    NotStable,
    /// A simulation is built for one trial length; this input has another.
    #[error("the input has {got} samples but the simulation was built for trials of {expected}")]
    InputLength { expected: usize, got: usize },
    /// A simulation was asked for trials of no samples.
    #[error("a trial needs at least one sample")]
    EmptyTrial,
    #[error("law `{law}` at trial {trial}")]
    Trial {
        law: String,
        trial: u64,
        #[source]
        source: Box<Error>,
    },
    #[error("reference has {reference} samples but the law expects {law}")]
    LengthMismatch { reference: usize, law: usize },
    #[error("a run needs at least one trial")]
    NoTrials,
    #[error("invalid limits: {0}")]
    InvalidLimits(String),
    #[error("invalid guard: {0}")]
    InvalidGuard(String),
    /// The input sent before does not meet the limits, so the trust region around it cannot
    /// be honoured together with them.
    #[error("the previous input does not meet the limits")]
    InfeasiblePrevious(#[source] crate::envelope::Violation),
    #[error("the projection onto the limits failed to meet them")]
    Unprojectable(#[source] crate::envelope::Violation),
}
