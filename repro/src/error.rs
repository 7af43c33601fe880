//! The repro crate's one error type.

use thiserror::Error;

#[derive(Debug, Error)]
pub enum Error {
    /// A law, reference, plant or run the core refused.
    #[error(transparent)]
    Core(#[from] ilc_core::Error),
    #[error("cannot build law `{law}`")]
    BuildLaw {
        law: String,
        #[source]
        source: Box<ilc_core::Error>,
    },
    #[error("setting f1 = {freq_hz} Hz, A = {noise_std}")]
    InSetting {
        freq_hz: f64,
        noise_std: f64,
        #[source]
        source: Box<Error>,
    },
    #[error("reference")]
    Reference(#[source] Box<ilc_core::Error>),
    #[error("scenario: {0}")]
    Scenario(String),
    #[error("{path}: {message}")]
    File { path: String, message: String },
    #[error("figure {path}: {message}")]
    Figure { path: String, message: String },
}

impl Error {
    pub(crate) fn reference(e: ilc_core::Error) -> Self {
        Error::Reference(Box::new(e))
    }

    pub(crate) fn file(path: &std::path::Path, message: impl ToString) -> Self {
        Error::File {
            path: path.display().to_string(),
            message: message.to_string(),
        }
    }
}
