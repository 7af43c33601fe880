//! `ilc-client dashboard`: the live web page, until Ctrl-C.

use std::sync::Arc;

use clap::Args;
use ilc_client::dashboard;
use ilc_link::Link;

use super::{Run, Running};

#[derive(Args)]
pub struct Dashboard {
    /// The HTTP address to serve on (--listen is Zenoh's); beyond loopback anyone who
    /// reaches it can watch
    #[arg(long, value_name = "ADDR:PORT", default_value = dashboard::DEFAULT_LISTEN)]
    pub http: std::net::SocketAddr,
    /// Show hold and resume buttons (each asks first), where access control lets this
    /// identity use <ns>/admin
    #[arg(long)]
    pub allow_admin: bool,
}

impl Run for Dashboard {
    fn run(self: Box<Self>, link: Link) -> Running {
        Box::pin(async move {
            let dashboard =
                dashboard::Dashboard::start(Arc::new(link), self.http, self.allow_admin).await?;
            println!("dashboard on {}", dashboard.url());
            tokio::select! {
                done = dashboard.serve() => done?,
                _ = tokio::signal::ctrl_c() => {}
            }
            Ok(())
        })
    }
}
