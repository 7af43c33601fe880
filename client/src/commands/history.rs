//! `ilc-client history`: the per-trial records of one axis.

use clap::Args;
use ilc_client::history;
use ilc_link::Link;

use super::{Run, Running};

#[derive(Args)]
pub struct History {
    /// The axis, by id
    #[arg(long)]
    pub axis: String,
    /// First trial
    #[arg(long, default_value_t = 1)]
    pub from: u64,
    /// Last trial [default: the latest]
    #[arg(long)]
    pub to: Option<u64>,
    /// This run (see `axis runs`) [default: the run in progress]
    #[arg(long, value_name = "K")]
    pub run: Option<u64>,
    /// CSV with a header row instead of the table
    #[arg(long)]
    pub csv: bool,
}

impl Run for History {
    fn run(self: Box<Self>, link: Link) -> Running {
        Box::pin(async move {
            let records =
                history::fetch_run(&link, &self.axis, self.run, self.from, self.to).await?;
            if self.csv {
                print!("{}", history::render_csv(&records)?);
            } else {
                print!("{}", history::render_table(&records));
            }
            Ok(())
        })
    }
}
