//! `ilc-client signals`: one recorded trial's samples, or its error's spectrum.

use clap::Args;
use ilc_client::signals;
use ilc_link::Link;

use super::{Run, Running};

#[derive(Args)]
pub struct Signals {
    /// The axis, by id
    #[arg(long)]
    pub axis: String,
    /// The trial (iteration)
    #[arg(long, value_name = "K")]
    pub trial: u64,
    /// This run (see `axis runs`) [default: the run in progress]
    #[arg(long, value_name = "R")]
    pub run: Option<u64>,
    /// CSV with a header row instead of the table
    #[arg(long)]
    pub csv: bool,
    /// The error e = r - y as an amplitude spectrum instead: one row per DFT bin, its
    /// frequency in Hz and the amplitude of the cosine at it
    #[arg(long)]
    pub spectrum: bool,
}

impl Run for Signals {
    fn run(self: Box<Self>, link: Link) -> Running {
        Box::pin(async move {
            let s = signals::fetch_signals(&link, &self.axis, self.run, self.trial).await?;
            match (self.spectrum, self.csv) {
                (true, true) => print!("{}", signals::render_spectrum_csv(&s)?),
                (true, false) => print!("{}", signals::render_spectrum_table(&s)?),
                (false, true) => print!("{}", signals::render_csv(&s)?),
                (false, false) => print!("{}", signals::render_table(&s)),
            }
            Ok(())
        })
    }
}
