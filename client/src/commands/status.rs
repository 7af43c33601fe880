//! `ilc-client status`: one row per axis.

use clap::Args;
use ilc_client::{format, status};
use ilc_link::Link;

use super::{Run, Running};

#[derive(Args)]
pub struct Status {
    /// Only this axis
    #[arg(long)]
    pub axis: Option<String>,
    /// JSON (an array of axis statuses, each with servers, refused_by, answers and
    /// server_offline) instead of the table
    #[arg(long)]
    pub json: bool,
}

impl Run for Status {
    fn run(self: Box<Self>, link: Link) -> Running {
        Box::pin(async move {
            let rows = status::survey(&link, self.axis.as_deref()).await?;
            if self.json {
                print!("{}", status::render_rows_json(&rows));
            } else {
                print!("{}", status::render(&rows, format::now_ms()));
            }
            Ok(())
        })
    }
}
