//! Plant processes for the ILC server: the simulated G(z) and the bridge to a real drive.

pub mod drive;
pub mod dry_run;
mod error;
pub mod exec_drive;
pub mod guarded_drive;
pub mod line_protocol;
pub mod plant_loop;
pub mod reference_file;
pub mod state_file;

pub use drive::{Drive, Measured, SimDrive};
pub use dry_run::DryRun;
pub use error::Error;
pub use exec_drive::{ExecDrive, Protocol};
pub use guarded_drive::GuardedDrive;
pub use plant_loop::{
    fetch_definition, fetch_input, run_axis, Backoff, LoopOptions, Summary, TaskPlan,
};
pub use reference_file::ReferenceFile;
pub use state_file::StateFile;
