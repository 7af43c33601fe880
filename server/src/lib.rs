//! The ILC learning server: per-axis state, durable store, Zenoh front. The laws and the rest
//! of the pure code are `ilc-core`'s.

mod error;

pub mod axis;
mod axis_task;
mod blocking;
mod clock;
pub mod committer;
pub mod config;
pub mod disk;
mod front;
mod in_flight;
mod learning;
pub mod metrics;
mod owners;
mod presence;
mod registry;
mod replies;
mod server;
pub mod store;
pub mod store_report;
pub mod tasks;

pub use committer::Durability;
pub use config::ServerConfig;
pub use error::{chain, Error};
pub use server::Server;
