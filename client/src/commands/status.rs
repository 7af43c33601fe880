//! `ilc-client status`: one row per axis.

use clap::Args;
use ilc_client::{format, status, tasks};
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
    /// With --axis: that task's figures after the table (with --json, its summary alone,
    /// with `current`)
    #[arg(long, value_name = "NAME", requires = "axis")]
    pub task: Option<String>,
}

impl Status {
    pub fn check(self) -> anyhow::Result<Box<dyn super::Run>> {
        if let Some(task) = &self.task {
            tasks::check_name(task)?;
        }
        Ok(Box::new(self))
    }
}

impl Run for Status {
    fn run(self: Box<Self>, link: Link) -> Running {
        Box::pin(async move {
            let rows = status::survey(&link, self.axis.as_deref()).await?;
            if let Some(task) = &self.task {
                // --task requires --axis: the rows are of that one axis.
                let Some(s) = rows.iter().find_map(|row| row.status.as_ref()) else {
                    anyhow::bail!(
                        "no server answers for axis {}, so its task {task} cannot be shown",
                        rows[0].id
                    );
                };
                let summary = tasks::find(s, task)?;
                if self.json {
                    print!("{}", tasks::render_json_one(s, summary));
                } else {
                    print!("{}", status::render(&rows, format::now_ms()));
                    println!("{}", tasks::line(s, summary));
                }
                return Ok(());
            }
            if self.json {
                print!("{}", status::render_rows_json(&rows));
            } else {
                print!("{}", status::render(&rows, format::now_ms()));
            }
            Ok(())
        })
    }
}
