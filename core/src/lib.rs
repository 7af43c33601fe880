//! The pure code of the ILC trial server, shared by the server, the plants, the study and the
//! demo: no network, no runtime, no store, no clock.
//!
//! - [`axis`]: the one grammar every front end describes an axis in, its merge and its
//!   resolver to the wire's `AxisConfig`;
//! - [`law`]: the learning laws, their spectra and gain schedules, and the one grammar
//!   ([`law::grammar`]) every front end resolves a law through;
//! - [`reference`]: the trajectories an axis tracks (chirp, samples, CSV);
//! - [`plant`]: G(z) models and their simulation (periodic, transient, noise);
//! - [`envelope`]: the limits every input meets, and the projection onto them;
//! - [`guard`]: when a run has got worse and its axis should hold;
//! - [`metrics`]: E_rms and the M-RMS stages;
//! - [`text`]: byte counts as people read them, and aligned tables;
//! - [`trial_loop`]: a law, a plant, a reference and K trials give a history.

pub mod axis;
pub mod envelope;
mod error;
pub mod guard;
pub mod law;
pub mod metrics;
pub mod plant;
pub mod reference;
pub mod samples;
pub mod text;
pub mod trial_loop;

pub use envelope::Envelope;
pub use error::Error;
pub use samples::rms_error;
pub use trial_loop::{
    run, run_changing, run_tasks, run_with, Run, RunOptions, TaskRun, TaskSwitch, Tasks,
};
