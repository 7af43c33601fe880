//! The ILC learning server: learning laws, references, per-axis state, durable store, Zenoh front.

mod error;
pub mod law;
pub mod reference;

pub use error::Error;
