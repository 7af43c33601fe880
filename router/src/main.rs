//! `ilc-router`: a Zenoh router, so that plants, clients and several servers meet through it
//! (README.md: "Many axes, several servers"). It is a router-mode session of the project's
//! own link, with the link's flags, and nothing else: no namespace, no keys of its own.

use std::io::Write as _;

use anyhow::{bail, Context};
use clap::parser::ValueSource;
use clap::{ArgMatches, CommandFactory, FromArgMatches, Parser};
use ilc_link::{Exposure, Link, LinkArgs, LinkConfig, Mode};

/// Zenoh router for ILC servers, plants and clients (multicast scouting off; gossip off
/// unless a Zenoh file turns it on). It takes the link flags every binary takes; those that
/// do not apply to a router (it routes every namespace, answers no request, and is always
/// in router mode) are refused on its command line, and ignored in the environment the
/// other binaries share.
#[derive(Parser)]
#[command(name = "ilc-router", version)]
struct Cli {
    #[command(flatten)]
    link: LinkArgs,
    /// Start even when listening on or connecting to more than loopback with nobody
    /// authenticated: anyone who reaches the port may then drive or answer the axes
    #[arg(long, env = "ILC_ALLOW_UNAUTHENTICATED")]
    allow_unauthenticated: bool,
}

/// The link flags a router cannot honour, by clap id, and why.
const NOT_FOR_A_ROUTER: [(&str, &str, &str); 3] = [
    (
        "namespace",
        "--namespace",
        "a router routes every namespace; the namespace is the servers', plants' and clients'",
    ),
    (
        "timeout_ms",
        "--timeout-ms",
        "a router sends no requests of its own",
    ),
    ("mode", "--mode", "ilc-router is always a Zenoh router"),
];

/// The command line: the link's flags, those in [`NOT_FOR_A_ROUTER`] hidden from `--help`
/// (still parsed, so that giving one is refused by name rather than as unknown).
fn command() -> clap::Command {
    NOT_FOR_A_ROUTER
        .iter()
        .fold(Cli::command(), |cmd, (id, _, _)| {
            cmd.mut_arg(*id, |a| a.hide(true))
        })
}

/// `cli`'s link flags as a router's link, or the first flag given that it cannot honour.
fn router_config(cli: Cli, matches: &ArgMatches) -> anyhow::Result<LinkConfig> {
    for (id, flag, why) in NOT_FOR_A_ROUTER {
        if matches.value_source(id) == Some(ValueSource::CommandLine) {
            bail!("ilc-router does not take {flag}: {why}");
        }
    }
    let link = LinkArgs {
        namespace: None,
        mode: None,
        timeout_ms: None,
        ..cli.link
    };
    Ok(LinkConfig {
        exposure: if cli.allow_unauthenticated {
            Exposure::Allowed
        } else {
            Exposure::Refused {
                setting: ALLOW_UNAUTHENTICATED,
            }
        },
        ..link.into_config(LinkConfig {
            mode: Mode::Router,
            ..LinkConfig::default()
        })
    })
}

/// How the router is allowed to open without authentication; named by the refusal.
const ALLOW_UNAUTHENTICATED: &str = "--allow-unauthenticated";

fn main() -> anyhow::Result<()> {
    ilc_link::logging::init(tracing::Level::INFO);
    let matches = command().get_matches();
    let cli = Cli::from_arg_matches(&matches).unwrap_or_else(|e| e.exit());
    let config = router_config(cli, &matches)?;
    tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .context("starting the async runtime")?
        .block_on(route(config))
}

async fn route(config: LinkConfig) -> anyhow::Result<()> {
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
    use super::*;

    fn config(args: &[&str]) -> anyhow::Result<LinkConfig> {
        let matches = command().try_get_matches_from(args)?;
        router_config(Cli::from_arg_matches(&matches)?, &matches)
    }

    /// Every flag and subcommand says what it is for in `--help`.
    #[test]
    fn every_flag_and_subcommand_has_a_description() {
        let missing = ilc_link::undescribed(&command());
        assert!(missing.is_empty(), "no description in --help: {missing:?}");
    }

    #[test]
    fn the_link_flags_mean_what_they_mean_in_every_binary() {
        let c = config(&[
            "ilc-router",
            "-l",
            "tcp/127.0.0.1:7447",
            "-e",
            "tcp/10.0.0.2:7447",
            "--cfg",
            "transport/unicast/max_links:2",
        ])
        .unwrap();
        assert_eq!(c.mode, Mode::Router);
        assert_eq!(c.listen, ["tcp/127.0.0.1:7447"]);
        assert_eq!(c.connect, ["tcp/10.0.0.2:7447"]);
        assert_eq!(c.cfg.len(), 1);
        assert!(matches!(c.exposure, Exposure::Refused { .. }));
        let open = config(&["ilc-router", "--allow-unauthenticated"]).unwrap();
        assert!(matches!(open.exposure, Exposure::Allowed));
    }

    #[test]
    fn flags_a_router_cannot_honour_are_refused_naming_them() {
        for (args, flag) in [
            (["ilc-router", "--namespace", "lab"], "--namespace"),
            (["ilc-router", "--timeout-ms", "10"], "--timeout-ms"),
            (["ilc-router", "--mode", "client"], "--mode"),
        ] {
            let err = config(&args).unwrap_err().to_string();
            assert!(err.contains(flag), "{args:?}: {err}");
        }
    }
}
