//! The pure code of the ILC trial server, shared by the server, the plants, the study and the
//! demo: no network, no runtime, no store, no clock.
//!
//! - [`law`]: the learning laws, their spectra and gain schedules, and the one grammar
//!   ([`law::grammar`]) every front end resolves a law through;
//! - [`reference`]: the trajectories an axis tracks (chirp, samples, CSV);
//! - [`plant`]: G(z) models and their simulation (periodic, transient, noise);
//! - [`metrics`]: E_rms and the M-RMS stages;
//! - [`trial_loop`]: a law, a plant, a reference and K trials give a history.

mod error;
pub mod law;
pub mod metrics;
pub mod plant;
pub mod reference;
pub mod trial_loop;

pub use error::Error;
pub use metrics::rms_error;
pub use trial_loop::{run, run_with, Run, RunOptions};
