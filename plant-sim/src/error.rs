//! The plant-sim crate's one error type.

use thiserror::Error;

#[derive(Debug, Error)]
pub enum Error {
    #[error("invalid plant: {0}")]
    Plant(String),
}
