//! `ilc-router`: a Zenoh router, so that plants, clients and several servers meet through it
//! (README.md: "Many axes, several servers"). It is a router-mode session of the project's
//! own link, with the link's flags, and nothing else: no namespace, no keys of its own.

use std::io::Write as _;
use std::path::PathBuf;

use anyhow::{bail, Context};
use clap::Parser;
use ilc_link::{Exposure, Link, LinkConfig, Mode};

/// Zenoh router for ILC servers, plants and clients (multicast scouting off; gossip off
/// unless a Zenoh file turns it on).
#[derive(Parser)]
#[command(name = "ilc-router", version)]
struct Cli {
    /// Zenoh endpoint(s) to listen on, e.g. tcp/0.0.0.0:7447; port 0 picks a free port
    /// (comma-separated in the env)
    #[arg(short = 'l', long, env = "ILC_LISTEN", value_name = "ENDPOINT", value_delimiter = ',', num_args = 1..)]
    listen: Vec<String>,
    /// Other routers to connect to, e.g. tcp/10.0.0.2:7447 (comma-separated in the env)
    #[arg(short = 'e', long, env = "ILC_CONNECT", value_name = "ENDPOINT", value_delimiter = ',', num_args = 1..)]
    connect: Vec<String>,
    /// Zenoh's own json5 configuration file (TLS, access control); the flags win over its
    /// endpoints
    #[arg(
        short = 'c',
        long = "config",
        visible_alias = "zenoh-config",
        env = "ILC_ZENOH_CONFIG",
        value_name = "FILE"
    )]
    zenoh_config: Option<PathBuf>,
    /// One Zenoh setting, KEY:VALUE with VALUE in json5 (repeatable), inserted over the file
    /// and the flags above, e.g. --cfg 'transport/unicast/max_links:2'
    #[arg(long, value_name = "KEY:VALUE", value_parser = ilc_link::parse_cfg)]
    cfg: Vec<(String, String)>,
    /// Start even when listening on or connecting to more than loopback with nobody
    /// authenticated: anyone who reaches the port may then drive or answer the axes
    #[arg(long, env = "ILC_ALLOW_UNAUTHENTICATED")]
    allow_unauthenticated: bool,
}

/// How the router is allowed to open without authentication; named by the refusal.
const ALLOW_UNAUTHENTICATED: &str = "--allow-unauthenticated";

fn main() -> anyhow::Result<()> {
    ilc_link::logging::init(tracing::Level::INFO);
    let cli = Cli::parse();
    tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .context("starting the async runtime")?
        .block_on(route(cli))
}

async fn route(cli: Cli) -> anyhow::Result<()> {
    let config = LinkConfig {
        mode: Mode::Router,
        listen: cli.listen,
        connect: cli.connect,
        zenoh_config: cli.zenoh_config,
        cfg: cli.cfg,
        exposure: if cli.allow_unauthenticated {
            Exposure::Allowed
        } else {
            Exposure::Refused {
                setting: ALLOW_UNAUTHENTICATED,
            }
        },
        ..LinkConfig::default()
    };
    let link = Link::open(config).await.context("starting ilc-router")?;
    if link.locators().is_empty() {
        bail!("ilc-router listens nowhere: give --listen ENDPOINT (or listen/endpoints in --zenoh-config)");
    }
    // Armed before the "listening" line (see ilc_link::shutdown).
    let stop = ilc_link::shutdown::armed()?;
    {
        let mut out = std::io::stdout().lock();
        for locator in link.locators() {
            writeln!(out, "ilc-router listening on {locator}")?;
        }
        out.flush()?;
    }
    tracing::info!(locators = ?link.locators(), connect = ?link.config().connect, "ilc-router started");
    stop.await;
    tracing::info!("shutting down");
    link.close().await.context("closing the router session")?;
    Ok(())
}

#[cfg(test)]
mod tests {
    /// Every flag and subcommand says what it is for in `--help`.
    #[test]
    fn every_flag_and_subcommand_has_a_description() {
        let missing = ilc_link::undescribed(&<super::Cli as clap::CommandFactory>::command());
        assert!(missing.is_empty(), "no description in --help: {missing:?}");
    }
}
