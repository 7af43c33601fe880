//! `ilc-client history`: the per-trial records of one axis.

use clap::Args;
use ilc_client::{history, status, tasks};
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
    /// Only the trials of this task (see `axis task list`)
    #[arg(long, value_name = "NAME")]
    pub task: Option<String>,
}

impl History {
    pub fn check(self) -> anyhow::Result<Box<dyn Run>> {
        if let Some(task) = &self.task {
            tasks::check_name(task)?;
        }
        Ok(Box::new(self))
    }
}

impl Run for History {
    fn run(self: Box<Self>, link: Link) -> Running {
        Box::pin(async move {
            // Records name their task by id; the status has every task's name.
            let axis = status::fetch(&link, Some(&self.axis)).await?.remove(0);
            let only = match &self.task {
                Some(task) => Some(tasks::find(&axis, task)?.id),
                None => None,
            };
            let mut records =
                history::fetch_run(&link, &self.axis, self.run, self.from, self.to).await?;
            records.retain(|r| only.is_none_or(|id| r.task == id));
            let names = tasks::TaskNames::of(&axis);
            if self.csv {
                print!("{}", history::render_csv(&records, &names)?);
            } else {
                print!("{}", history::render_table(&records, &names));
            }
            Ok(())
        })
    }
}
