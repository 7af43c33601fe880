//! Offline reproduction of the paper's simulation study: every learning law against the
//! simulated linear motor under output noise, with M-RMS tables, CSV files and SVG figures.
//!
//! [`run`] (`ilc-core`'s offline trial loop) is the trial loop itself — the reference that a networked run through the server
//! must match bit for bit. [`study::run_study`] runs a [`scenario::Scenario`] on all cores.

mod error;
pub mod figures;
pub mod optimum;
pub mod output;
pub mod paper;
pub mod scenario;
pub mod study;
pub mod tables;

pub use error::Error;
pub use ilc_core::metrics;
pub use ilc_core::{rms_error, run, run_with, Run, RunOptions};
