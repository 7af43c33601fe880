//! `ilc-client watch`: a line per trial and per event, until Ctrl-C.

use clap::Args;
use ilc_client::watch;
use ilc_link::Link;

use super::{Run, Running};

#[derive(Args)]
pub struct Watch {
    /// Only this axis
    #[arg(long)]
    pub axis: Option<String>,
    /// Exit after this many trial lines
    #[arg(long, value_name = "N")]
    pub count: Option<u64>,
}

impl Run for Watch {
    fn run(self: Box<Self>, link: Link) -> Running {
        Box::pin(async move {
            tokio::select! {
                done = watch::run(&link, self.axis.as_deref(), self.count) => done?,
                _ = tokio::signal::ctrl_c() => {}
            }
            Ok(())
        })
    }
}
