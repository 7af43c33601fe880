//! `ilc-client`'s commands, one module each, every one in two phases: [`Command::check`]
//! reads and checks what is local (flags, files) and fails before any connection is tried;
//! the [`Run`] it gives back then talks to the servers.

pub mod axis;
pub mod dashboard;
pub mod export;
pub mod frf;
pub mod history;
pub mod plot;
pub mod signals;
pub mod status;
pub mod watch;

use clap::Subcommand;
use futures_util::future::BoxFuture;
use ilc_link::Link;

/// A command whose local input is checked: what is left needs the servers.
pub trait Run: Send {
    fn run(self: Box<Self>, link: Link) -> Running;
}

/// What [`Run::run`] gives: the rest of the command, on the servers.
pub type Running = BoxFuture<'static, anyhow::Result<()>>;

/// A command with nothing local to check runs as it was parsed.
fn ready(command: impl Run + 'static) -> anyhow::Result<Box<dyn Run>> {
    Ok(Box::new(command))
}

#[derive(Subcommand)]
pub enum Command {
    /// One row per axis: the server serving it, law, current task, run, iteration, last and
    /// best E_rms,
    /// E1/E2/E3, plant, last seen, clamped inputs, and its state: held or stopped, two servers
    /// answering for it (duplicate), refused by a server, or no server answering for a plant
    /// that is online (server offline)
    Status(status::Status),
    /// Print one line per trial and per hold, resume or reset as the server reports them
    /// (Ctrl-C stops)
    Watch(watch::Watch),
    /// Serve a live web page of every axis: an overview, and per axis its E_rms per trial,
    /// last trial's signals with the limits, gains, events and runs, pushed as trials come
    /// (Ctrl-C stops)
    Dashboard(dashboard::Dashboard),
    /// Per-trial records of one axis
    History(history::History),
    /// The signals of one recorded trial: t (seconds), r, u, y, e = r − y
    Signals(signals::Signals),
    /// SVG plot of E_rms against trial (log y; the noise-free error too when known) of axes
    /// and runs overlaid, or of one trial's input u(t) with the axis's limits, error e(t) or
    /// output y(t), with its reference
    Plot(Box<plot::Plot>),
    /// The plant's frequency response Ĝ(f) as the axis's law (ag-frf, ag-lifted) has learned
    /// it, with its standard error and confidence per DFT bin
    Frf(frf::Frf),
    /// The learned input of one axis as CSV (`k,t_s,u`)
    Export(export::Export),
    /// Create, reset, hold, resume, remove or hand over an axis, change its limits, or list its
    /// runs
    #[command(subcommand)]
    Axis(axis::AxisCommand),
}

impl Command {
    /// Phase one: everything that needs no server.
    pub fn check(self) -> anyhow::Result<Box<dyn Run>> {
        match self {
            Command::Status(c) => c.check(),
            Command::Watch(c) => ready(c),
            Command::Dashboard(c) => ready(c),
            Command::History(c) => c.check(),
            Command::Signals(c) => ready(c),
            Command::Plot(c) => c.check(),
            Command::Frf(c) => ready(c),
            Command::Export(c) => c.check(),
            Command::Axis(c) => c.check(),
        }
    }
}
