//! Plant processes for the ILC server: the simulated G(z) and the bridge to a real drive.

pub mod drive;
mod error;
pub mod exec_drive;
pub mod line_protocol;
pub mod plant_loop;

pub use drive::{Drive, Measured, SimDrive};
pub use error::Error;
pub use exec_drive::ExecDrive;
pub use plant_loop::{run_axis, Backoff, LoopOptions, Summary};
