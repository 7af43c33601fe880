//! The repro crate's one error type.

use thiserror::Error;

#[derive(Debug, Error)]
pub enum Error {
    #[error("law `{law}` at trial {trial}: {source}")]
    Law {
        law: String,
        trial: u64,
        #[source]
        source: Box<ilc_server::Error>,
    },
    #[error("cannot build law `{law}`: {source}")]
    BuildLaw {
        law: String,
        #[source]
        source: Box<ilc_server::Error>,
    },
    #[error("setting f1 = {freq_hz} Hz, A = {noise_std}: {source}")]
    InSetting {
        freq_hz: f64,
        noise_std: f64,
        #[source]
        source: Box<Error>,
    },
    #[error("reference: {0}")]
    Reference(#[source] Box<ilc_server::Error>),
    #[error("plant: {0}")]
    Plant(#[source] Box<ilc_plant_sim::Error>),
    #[error("reference has {reference} samples but the law expects {law}")]
    LengthMismatch { reference: usize, law: usize },
    #[error("a run needs at least one trial")]
    NoTrials,
    #[error("scenario: {0}")]
    Scenario(String),
    #[error("{path}: {message}")]
    File { path: String, message: String },
    #[error("figure {path}: {message}")]
    Figure { path: String, message: String },
}

impl Error {
    pub(crate) fn reference(e: ilc_server::Error) -> Self {
        Error::Reference(Box::new(e))
    }

    pub(crate) fn file(path: &std::path::Path, message: impl ToString) -> Self {
        Error::File {
            path: path.display().to_string(),
            message: message.to_string(),
        }
    }
}

impl From<ilc_plant_sim::Error> for Error {
    fn from(e: ilc_plant_sim::Error) -> Self {
        Error::Plant(Box::new(e))
    }
}
