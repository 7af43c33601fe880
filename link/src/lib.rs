//! Zenoh session setup and request/reply shared by the ILC server, plants and client.
//!
//! Every process builds a [`LinkConfig`] (usually from [`LinkArgs`] on top of its own
//! defaults), opens a [`Link`] and speaks [`ilc_proto`] messages through it. The client and
//! the bridge also share their limit flags here ([`LimitFlags`]).

mod args;
mod config;
mod denials;
mod error;
mod handler;
mod limit_flags;
mod link;
pub mod logging;
pub mod owner;
pub mod pipe;
mod reach;
pub mod security;
pub mod shutdown;
pub mod tokens;
pub mod transport;

pub use args::{parse_cfg, undescribed, LinkArgs};
pub use config::{Exposure, LinkConfig, Mode, DEFAULT_TIMEOUT};
pub use error::{zenoh_reason, Error, Unanswered};
pub use handler::{QuietFifo, QuietUnbounded};
pub use limit_flags::LimitFlags;
pub use link::Link;
