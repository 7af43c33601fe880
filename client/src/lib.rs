//! `ilc-client`: status, watch, history, plots, exports, axis and task admin for the ILC
//! server.
//!
//! One module per command; each has a `run` that talks to the server and pure functions
//! that format what it got, so the formatting is tested without a server.

pub mod axis;
pub mod connect;
pub mod dashboard;
mod error;
pub mod export;
pub mod format;
pub mod frf;
pub mod history;
pub mod limits;
pub mod plot;
pub mod signals;
pub mod status;
pub mod tasks;
pub mod watch;

pub use error::Error;
