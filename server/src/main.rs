//! `ilc-server`: runs the learning server until SIGINT or SIGTERM.

use std::io::Write as _;
use std::path::PathBuf;

use anyhow::Context;
use clap::Parser;
use ilc_link::LinkArgs;
use ilc_server::{Server, ServerConfig};

/// ILC trial server: learns a better input for every axis after every trial.
#[derive(Parser)]
#[command(version, args_conflicts_with_subcommands = true)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
    /// TOML configuration file (see server/ilc-server.example.toml); without one, an
    /// embedded default: namespace ilc, listen on tcp/127.0.0.1:7447, state in ./ilc-state
    #[arg(long, env = "ILC_SERVER_CONFIG", value_name = "FILE")]
    config: Option<PathBuf>,
    /// Directory of the state store (overrides the file's `state_dir`)
    #[arg(long, env = "ILC_STATE_DIR", value_name = "DIR")]
    state_dir: Option<PathBuf>,
    #[command(flatten)]
    link: LinkArgs,
}

#[derive(clap::Subcommand)]
enum Command {
    /// Make a lab CA, a certificate per subject (CN = its name) and the server's, and Zenoh
    /// files for mutual TLS with access control by role (README: Secure deployment)
    Certs(ilc_server::certs::CertsArgs),
}

/// Store reads, axis creation and the replies to status, history and admin queries run on
/// tokio's blocking pool (trials do not: see axis_task.rs). A few threads per core serve them
/// all; tokio's default ceiling (512) lets a burst start a thread, with its stack and malloc
/// arena, per request in flight, and that memory stays with the process.
const BLOCKING_THREADS_PER_CORE: usize = 4;

fn main() -> anyhow::Result<()> {
    let cli = Cli::parse();
    if let Some(Command::Certs(args)) = &cli.command {
        return certs(args);
    }
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    tokio::runtime::Builder::new_multi_thread()
        .max_blocking_threads(BLOCKING_THREADS_PER_CORE * cores)
        .enable_all()
        .build()
        .context("starting the async runtime")?
        .block_on(serve(cli))
}

fn certs(args: &ilc_server::certs::CertsArgs) -> anyhow::Result<()> {
    let written = ilc_server::certs::write(args).context("making the lab certificates")?;
    let mut out = std::io::stdout().lock();
    writeln!(
        out,
        "server: ilc-server --zenoh-config {}",
        written.server_config.display()
    )?;
    for (name, path) in &written.subject_configs {
        writeln!(out, "{name}: --zenoh-config {}", path.display())?;
    }
    Ok(())
}

async fn serve(cli: Cli) -> anyhow::Result<()> {
    ilc_link::logging::init(tracing::Level::INFO);
    let mut config = match &cli.config {
        Some(path) => ServerConfig::load(path)?,
        None => ServerConfig::embedded_default(),
    };
    config.link = cli.link.into_config(config.link);
    if let Some(dir) = cli.state_dir {
        config.state_dir = dir;
    }

    let server = Server::start(config).await.context("starting ilc-server")?;
    {
        let mut out = std::io::stdout().lock();
        for locator in server.locators() {
            writeln!(out, "ilc-server listening on {locator}")?;
        }
        out.flush()?;
    }
    shutdown_signal().await?;
    tracing::info!("shutting down");
    server.shutdown().await.context("shutting down")?;
    Ok(())
}

async fn shutdown_signal() -> anyhow::Result<()> {
    use tokio::signal::unix::{signal, SignalKind};
    let mut term = signal(SignalKind::terminate())?;
    tokio::select! {
        r = tokio::signal::ctrl_c() => r?,
        _ = term.recv() => {}
    }
    Ok(())
}
