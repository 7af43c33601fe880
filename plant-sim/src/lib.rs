//! Plant processes for the ILC server: the simulated G(z) and the bridge to a real drive.

mod error;
pub mod model;
pub mod noise;
pub mod sim;

pub use error::Error;
