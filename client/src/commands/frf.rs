//! `ilc-client frf`: the plant's frequency response as the axis's law has learned it.

use std::path::PathBuf;

use clap::Args;
use ilc_client::{frf, plot};
use ilc_link::Link;

use super::{Run, Running};

#[derive(Args)]
pub struct Frf {
    /// The axis, by id
    #[arg(long)]
    pub axis: String,
    /// CSV with a header row (k, f_hz, re, im, magnitude, phase_deg, variance,
    /// confidence) instead of the table
    #[arg(long)]
    pub csv: bool,
    /// Write a Bode plot (magnitude with its ±2σ band, phase, confidence) to this SVG
    /// file instead
    #[arg(short, long, value_name = "FILE.svg")]
    pub output: Option<PathBuf>,
}

impl Run for Frf {
    fn run(self: Box<Self>, link: Link) -> Running {
        Box::pin(async move {
            let response = frf::fetch(&link, &self.axis).await?;
            match self.output {
                Some(path) => {
                    plot::write_svg(&path, &plot::frf::render_svg(&response)?)?;
                    println!(
                        "axis {}: plotted {}'s frequency response ({} bins) to {}",
                        self.axis,
                        response.law,
                        response.bins.len(),
                        path.display()
                    );
                }
                None if self.csv => print!("{}", frf::render_csv(&response)?),
                None => print!("{}", frf::render_table(&response)?),
            }
            Ok(())
        })
    }
}
