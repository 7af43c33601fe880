//! Offline reproduction of the paper's simulation study: every learning law against the
//! simulated linear motor under output noise, with M-RMS tables, CSV files and SVG figures.
//!
//! [`run`] is the trial loop itself — the reference that a networked run through the server
//! must match bit for bit. [`study::run_study`] runs a [`scenario::Scenario`] on all cores.

mod error;
pub mod figures;
pub mod metrics;
pub mod output;
pub mod paper;
mod run;
pub mod scenario;
pub mod study;
pub mod tables;

pub use error::Error;
pub use ilc_server::law::rms_error;
pub use run::{run, run_with, Run, RunOptions};
