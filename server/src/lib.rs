//! The ILC learning server: learning laws, references, per-axis state, durable store, Zenoh front.

mod error;
pub mod law;
pub mod reference;

pub mod axis;
mod axis_task;
mod clock;
pub mod committer;
pub mod config;
mod front;
mod presence;
mod registry;
mod server;
pub mod store;

pub use committer::Durability;
pub use config::ServerConfig;
pub use error::Error;
pub use server::Server;
