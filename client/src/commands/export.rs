//! `ilc-client export`: the learned input as CSV.

use std::path::PathBuf;

use anyhow::Context;
use clap::Args;
use ilc_client::export;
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
}

impl Export {
    pub fn check(self) -> anyhow::Result<Box<dyn Run>> {
        if let Some(t) = self.sample_period {
            export::check_sample_period(t)?;
        }
        Ok(Box::new(self))
    }
}

impl Run for Export {
    fn run(self: Box<Self>, link: Link) -> Running {
        Box::pin(async move {
            let axis = &self.axis;
            let input = export::fetch(&link, axis).await?;
            let sample_period = match self.sample_period {
                Some(t) => t,
                None => export::fetch_sample_period(&link, axis).await?,
            };
            let text = export::render_csv(&input, sample_period)?;
            match &self.output {
                Some(path) => {
                    std::fs::write(path, text)
                        .with_context(|| format!("cannot write {}", path.display()))?;
                    println!(
                        "axis {axis}: wrote the input of iteration {} ({} samples) to {}",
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
