//! `ilc-client export`: the learned input as CSV.

use std::path::PathBuf;

use anyhow::Context;
use clap::Args;
use ilc_client::{export, status, tasks};
use ilc_link::Link;

use super::{Run, Running};

#[derive(Args)]
pub struct Export {
    /// The axis, by id
    #[arg(long)]
    pub axis: String,
    /// The sample period T in seconds for the time column t = k·T [default: the axis's,
    /// from the server]
    #[arg(long, value_name = "T")]
    pub sample_period: Option<f64>,
    /// Write to this file instead of stdout
    #[arg(short, long, value_name = "FILE")]
    pub output: Option<PathBuf>,
    /// The learned input of this task (see `axis task list`) [default: the task the axis is
    /// on]
    #[arg(long, value_name = "NAME")]
    pub task: Option<String>,
}

impl Export {
    pub fn check(self) -> anyhow::Result<Box<dyn Run>> {
        if let Some(t) = self.sample_period {
            export::check_sample_period(t)?;
        }
        if let Some(task) = &self.task {
            tasks::check_name(task)?;
        }
        Ok(Box::new(self))
    }
}

impl Run for Export {
    fn run(self: Box<Self>, link: Link) -> Running {
        Box::pin(async move {
            let axis = &self.axis;
            if let Some(task) = &self.task {
                // Refused here naming the axis's tasks, as history and plot refuse it.
                tasks::find(&status::fetch(&link, Some(axis)).await?[0], task)?;
            }
            let input = export::fetch(&link, axis, self.task.as_deref()).await?;
            let sample_period = match self.sample_period {
                Some(t) => t,
                None => export::fetch_sample_period(&link, axis).await?,
            };
            let text = export::render_csv(&input, sample_period)?;
            match &self.output {
                Some(path) => {
                    std::fs::write(path, text)
                        .with_context(|| format!("cannot write {}", path.display()))?;
                    let task = self
                        .task
                        .as_ref()
                        .map(|t| format!(" task {t}"))
                        .unwrap_or_default();
                    println!(
                        "axis {axis}{task}: wrote the input of iteration {} ({} samples) to {}",
                        input.iteration,
                        input.u.len(),
                        path.display()
                    );
                }
                None => print!("{text}"),
            }
            Ok(())
        })
    }
}
