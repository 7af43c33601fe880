//! `ilc-server`: runs the learning server until SIGINT or SIGTERM.

use std::io::Write as _;
use std::path::PathBuf;

use anyhow::Context;
use clap::{CommandFactory, FromArgMatches, Parser};
use ilc_certs::Enforcer;
use ilc_link::LinkArgs;
use ilc_server::{Server, ServerConfig};

/// ILC trial server: learns a better input for every axis after every trial.
#[derive(Parser)]
#[command(version, args_conflicts_with_subcommands = true)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
    /// TOML configuration file (see server/ilc-server.example.toml); without one, an
    /// embedded default: namespace ilc, listen on tcp/127.0.0.1:7447, state in ./ilc-state.
    /// (Zenoh's own json5 file is --zenoh-config here, not zenoh's -c/--config.)
    #[arg(
        long,
        visible_alias = "server-config",
        env = "ILC_SERVER_CONFIG",
        value_name = "FILE"
    )]
    config: Option<PathBuf>,
    /// Directory of the state store (overrides the file's `state_dir`)
    #[arg(long, env = "ILC_STATE_DIR", value_name = "DIR")]
    state_dir: Option<PathBuf>,
    /// This server's name, unique in the namespace (overrides the file's `name`; default main)
    #[arg(long, env = "ILC_SERVER_NAME", value_name = "NAME")]
    name: Option<String>,
    /// Start even when listening on or connecting to more than loopback with nobody
    /// authenticated (as `allow_unauthenticated = true` under [zenoh] in the file): anyone who
    /// reaches the port may then drive or answer the axes
    #[arg(long, env = "ILC_ALLOW_UNAUTHENTICATED")]
    allow_unauthenticated: bool,
    /// Serve Prometheus metrics on http://ADDR/metrics, ADDR an IP address and port such as
    /// 127.0.0.1:9464 (overrides the file's `metrics_listen`; off unless one of them says)
    #[arg(long, env = "ILC_METRICS_LISTEN", value_name = "ADDR", value_parser = ilc_server::config::parse_metrics_listen)]
    metrics_listen: Option<std::net::SocketAddr>,
    #[command(flatten)]
    link: LinkArgs,
}

#[derive(clap::Subcommand)]
enum Command {
    /// Make a lab CA, a certificate per subject (CN = its name) and the server's, and Zenoh
    /// files for mutual TLS with access control by role (README: Secure deployment)
    Certs(ilc_certs::CertsArgs),
    /// Look into the state store, or compact it, while no server has it open (opening it
    /// upgrades an older schema, as a server does)
    #[command(subcommand)]
    Store(StoreCommand),
}

#[derive(clap::Subcommand)]
enum StoreCommand {
    /// The file's size, and per axis its trials, its signals and what the retention rule
    /// would free of them
    Info(StoreArgs),
    /// Give the pages redb has freed (pruned signals, removed axes) back to the file system
    Compact(StoreArgs),
}

#[derive(clap::Args)]
struct StoreArgs {
    /// The server's TOML file, for its state_dir and [retention]
    #[arg(long, value_name = "FILE", conflicts_with = "state_dir")]
    config: Option<PathBuf>,
    /// The state directory [default: ./ilc-state, with the default retention]
    #[arg(long, value_name = "DIR")]
    state_dir: Option<PathBuf>,
}

/// Store reads, axis creation and the replies to status, history and admin queries run on
/// tokio's blocking pool (trials do not: see axis_task.rs). A few threads per core serve them
/// all; tokio's default ceiling (512) lets a burst start a thread, with its stack and malloc
/// arena, per request in flight, and that memory stays with the process.
const BLOCKING_THREADS_PER_CORE: usize = 4;

/// The command line: the link flags of every binary, except that `--config` is the TOML
/// here, so Zenoh's file is `--zenoh-config` only.
fn command() -> clap::Command {
    LinkArgs::leave_config_flag(Cli::command())
}

fn main() -> anyhow::Result<()> {
    let cli = Cli::from_arg_matches(&command().get_matches()).unwrap_or_else(|e| e.exit());
    match &cli.command {
        Some(Command::Certs(args)) => return certs(args),
        Some(Command::Store(command)) => return store(command),
        None => {}
    }
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    tokio::runtime::Builder::new_multi_thread()
        .max_blocking_threads(BLOCKING_THREADS_PER_CORE * cores)
        .enable_all()
        .build()
        .context("starting the async runtime")?
        .block_on(serve(cli))
}

fn certs(args: &ilc_certs::CertsArgs) -> anyhow::Result<()> {
    let written = ilc_certs::write(args).context("making the lab certificates")?;
    let mut out = std::io::stdout().lock();
    match &written.enforcer {
        Enforcer::Server(path) => {
            writeln!(out, "server: ilc-server --zenoh-config {}", path.display())?
        }
        Enforcer::Router(path) => {
            writeln!(out, "router: ilc-router --zenoh-config {}", path.display())?
        }
    }
    for (name, path) in &written.server_configs {
        writeln!(
            out,
            "{name}: ilc-server --name {name} --zenoh-config {}",
            path.display()
        )?;
    }
    for (name, path) in &written.subject_configs {
        writeln!(out, "{name}: --zenoh-config {}", path.display())?;
    }
    Ok(())
}

fn store(command: &StoreCommand) -> anyhow::Result<()> {
    // Opening upgrades an older schema, as a server would: the log says so.
    ilc_link::logging::init(tracing::Level::INFO);
    let (StoreCommand::Info(args) | StoreCommand::Compact(args)) = command;
    let config = match &args.config {
        Some(path) => ServerConfig::load(path)?,
        None => ServerConfig::embedded_default(),
    };
    let dir = args.state_dir.clone().unwrap_or(config.state_dir);
    if !dir.join(ilc_server::store::DB_FILE).exists() {
        anyhow::bail!("no state store in {}", dir.display());
    }
    let store = ilc_server::store::Store::open(&dir).with_context(|| {
        format!(
            "opening the state store in {} (is a server running on it?)",
            dir.display()
        )
    })?;
    let mut out = std::io::stdout().lock();
    match command {
        StoreCommand::Info(_) => {
            let info = store.info(&config.retention)?;
            write!(
                out,
                "{}",
                ilc_server::store_report::render(&dir, &info, &config.retention.default)
            )?;
        }
        StoreCommand::Compact(_) => {
            let (before, after) = store.compact()?;
            writeln!(
                out,
                "state store {}: {} before, {} after compacting",
                dir.display(),
                ilc_core::text::bytes(before),
                ilc_core::text::bytes(after)
            )?;
        }
    }
    Ok(())
}

async fn serve(cli: Cli) -> anyhow::Result<()> {
    ilc_link::logging::init(tracing::Level::INFO);
    let mut config = match &cli.config {
        Some(path) => {
            let loaded = ServerConfig::load(path);
            match path.extension().and_then(|e| e.to_str()) {
                Some("json5" | "json") => loaded.context(
                    "--config is ilc-server's TOML; give a Zenoh file with --zenoh-config",
                )?,
                _ => loaded?,
            }
        }
        None => ServerConfig::embedded_default(),
    };
    config.link = cli.link.into_config(config.link);
    if cli.allow_unauthenticated {
        config.link.exposure = ilc_link::Exposure::Allowed;
    }
    if let Some(dir) = cli.state_dir {
        config.state_dir = dir;
    }
    if let Some(addr) = cli.metrics_listen {
        config.metrics_listen = Some(addr);
    }
    if let Some(name) = cli.name {
        ilc_proto::validate_server_name(&name).context("--name")?;
        config.name = name;
    }

    let server = Server::start(config).await.context("starting ilc-server")?;
    // Armed before the "listening" line: a supervisor (or a test) that stops the server the
    // moment it says it listens gets a clean shutdown, not the default SIGTERM death.
    let stop = ilc_link::shutdown::armed()?;
    {
        let mut out = std::io::stdout().lock();
        for locator in server.locators() {
            writeln!(out, "ilc-server listening on {locator}")?;
        }
        if server.locators().is_empty() {
            // A client of a router listens nowhere: say where it is connected instead.
            for endpoint in server.connect_endpoints() {
                writeln!(out, "ilc-server connected to {endpoint}")?;
            }
        }
        if let Some(addr) = server.metrics_addr() {
            writeln!(out, "ilc-server metrics on http://{addr}/metrics")?;
        }
        // Also logged as errors; here for scripts, like the locators.
        for (axis, owner, serving) in server.refusals() {
            let why = match (owner.is_empty(), serving) {
                (true, _) => "the record of who serves it is damaged".to_string(),
                (false, true) => format!("server {owner} serves it"),
                (false, false) => {
                    format!("server {owner} served it and was not seen to release it")
                }
            };
            writeln!(out, "ilc-server refused axis {axis}: {why}")?;
        }
        out.flush()?;
    }
    stop.await;
    tracing::info!("shutting down");
    server.shutdown().await.context("shutting down")?;
    Ok(())
}

#[cfg(test)]
mod tests {
    /// Every flag and subcommand says what it is for in `--help`.
    #[test]
    fn every_flag_and_subcommand_has_a_description() {
        let missing = ilc_link::undescribed(&super::command());
        assert!(missing.is_empty(), "no description in --help: {missing:?}");
    }

    use std::path::Path;

    use super::*;

    #[test]
    fn config_is_the_toml_and_zenohs_file_is_zenoh_config() {
        command().debug_assert();
        let parse = |args: &[&str]| {
            command()
                .try_get_matches_from(args)
                .and_then(|m| Cli::from_arg_matches(&m))
        };
        let cli = parse(&[
            "ilc-server",
            "--config",
            "s.toml",
            "--zenoh-config",
            "z.json5",
            "-l",
            "tcp/127.0.0.1:0",
            "-m",
            "peer",
        ])
        .unwrap();
        assert_eq!(cli.config.as_deref(), Some(Path::new("s.toml")));
        assert_eq!(cli.link.zenoh_config.as_deref(), Some(Path::new("z.json5")));
        assert_eq!(cli.link.listen, ["tcp/127.0.0.1:0"]);
        let cli = parse(&["ilc-server", "--server-config", "s.toml"]).unwrap();
        assert_eq!(cli.config.as_deref(), Some(Path::new("s.toml")));
        assert!(parse(&["ilc-server", "-c", "z.json5"]).is_err());
    }
}
