//! The command-line and environment form of a [`LinkConfig`], shared by every binary.
//!
//! The flags zenoh's own examples take mean the same here: `-e/--connect`, `-l/--listen`,
//! `-m/--mode`, `-c/--config` (Zenoh's json5 file, also `--zenoh-config`) and
//! `--cfg KEY:VALUE` (one Zenoh setting in json5, inserted last).

use std::path::PathBuf;
use std::time::Duration;

use crate::config::{LinkConfig, Mode};

/// Flags win over environment variables, which win over the defaults handed to
/// [`into_config`](Self::into_config) (for the server: its TOML file).
/// They show under their own heading in every binary's `--help`.
#[derive(Debug, Clone, Default, clap::Args)]
#[command(next_help_heading = "Zenoh link")]
pub struct LinkArgs {
    /// Key namespace [default: ilc]
    #[arg(long, env = "ILC_NAMESPACE")]
    pub namespace: Option<String>,
    /// Zenoh endpoint(s) to connect to, e.g. tcp/127.0.0.1:7447 (comma-separated in the env)
    #[arg(short = 'e', long, env = "ILC_CONNECT", value_name = "ENDPOINT", value_delimiter = ',', num_args = 1..)]
    pub connect: Vec<String>,
    /// Zenoh endpoint(s) to listen on, e.g. tcp/127.0.0.1:0
    #[arg(short = 'l', long, env = "ILC_LISTEN", value_name = "ENDPOINT", value_delimiter = ',', num_args = 1..)]
    pub listen: Vec<String>,
    /// Zenoh session mode
    #[arg(short = 'm', long, env = "ILC_MODE", value_enum)]
    pub mode: Option<Mode>,
    /// Zenoh's own json5 configuration file
    #[arg(
        short = 'c',
        long = "config",
        visible_alias = "zenoh-config",
        env = "ILC_ZENOH_CONFIG",
        value_name = "FILE"
    )]
    pub zenoh_config: Option<PathBuf>,
    /// One Zenoh setting, KEY:VALUE with VALUE in json5 (repeatable), inserted over the file
    /// and the flags above, e.g. --cfg 'transport/unicast/max_links:2'
    #[arg(long, value_name = "KEY:VALUE", value_parser = parse_cfg)]
    pub cfg: Vec<(String, String)>,
    /// Per-request timeout in milliseconds [default: 5000]
    #[arg(long, env = "ILC_TIMEOUT_MS", value_name = "MS")]
    pub timeout_ms: Option<u64>,
}

/// The clap id of the Zenoh file's flag: its field's name.
const ZENOH_CONFIG_ID: &str = "zenoh_config";

impl LinkArgs {
    /// For a binary whose own `--config` is its own file (ilc-server's TOML): the Zenoh file
    /// is then only `--zenoh-config`, and `-c` is left out rather than meaning something
    /// else there.
    pub fn leave_config_flag(cmd: clap::Command) -> clap::Command {
        cmd.mut_arg(ZENOH_CONFIG_ID, |a| {
            a.short(None).long("zenoh-config").visible_alias(None)
        })
    }

    /// `defaults` with every field given on the command line or in the environment replaced.
    ///
    /// A Zenoh file given here also beats the defaults' endpoints where it names its own
    /// (`connect/endpoints`, `listen/endpoints`), so that a deployment file such as
    /// `ilc-server certs` writes (`tls/…` endpoints) works without repeating them as flags.
    pub fn into_config(self, mut defaults: LinkConfig) -> LinkConfig {
        if let Some(file) = self
            .zenoh_config
            .as_ref()
            .and_then(|path| zenoh::Config::from_file(path).ok())
        {
            let names = |key: &str| !crate::security::endpoints(&file, key).is_empty();
            if names("connect/endpoints") {
                defaults.connect.clear();
            }
            if names("listen/endpoints") {
                defaults.listen.clear();
            }
        }
        let or = |given: Vec<String>, default: Vec<String>| {
            if given.is_empty() {
                default
            } else {
                given
            }
        };
        LinkConfig {
            namespace: self.namespace.unwrap_or(defaults.namespace),
            mode: self.mode.unwrap_or(defaults.mode),
            connect: or(self.connect, defaults.connect),
            listen: or(self.listen, defaults.listen),
            zenoh_config: self.zenoh_config.or(defaults.zenoh_config),
            cfg: defaults.cfg.into_iter().chain(self.cfg).collect(),
            timeout: self
                .timeout_ms
                .map(Duration::from_millis)
                .unwrap_or(defaults.timeout),
            exposure: defaults.exposure,
        }
    }
}

/// `--cfg KEY:VALUE`, split at the first `:` (a value may have more: an endpoint), and
/// tried on a default Zenoh configuration so a bad key or value is refused naming it.
pub fn parse_cfg(arg: &str) -> Result<(String, String), String> {
    let Some((key, value)) = arg
        .split_once(':')
        .filter(|(k, v)| !k.is_empty() && !v.is_empty())
    else {
        return Err("expected KEY:VALUE, e.g. transport/unicast/max_links:2".into());
    };
    zenoh::Config::default()
        .insert_json5(key, value)
        .map_err(|e| format!("zenoh refuses `{key}` = `{value}`: {e}"))?;
    Ok((key.to_string(), value.to_string()))
}

/// Every flag, argument and subcommand of `cmd` (and of its subcommands) that `--help` would
/// show without a description, as `path: name`; the binaries' tests want none.
pub fn undescribed(cmd: &clap::Command) -> Vec<String> {
    let mut missing = Vec::new();
    collect_undescribed(cmd, cmd.get_name(), &mut missing);
    missing
}

fn collect_undescribed(cmd: &clap::Command, path: &str, missing: &mut Vec<String>) {
    let blank =
        |s: Option<&clap::builder::StyledStr>| s.is_none_or(|s| s.to_string().trim().is_empty());
    for arg in cmd.get_arguments().filter(|a| !a.is_hide_set()) {
        if blank(arg.get_help()) && blank(arg.get_long_help()) {
            missing.push(format!("{path}: {}", arg.get_id()));
        }
    }
    for sub in cmd.get_subcommands().filter(|s| !s.is_hide_set()) {
        let sub_path = format!("{path} {}", sub.get_name());
        if blank(sub.get_about()) && blank(sub.get_long_about()) {
            missing.push(sub_path.clone());
        }
        collect_undescribed(sub, &sub_path, missing);
    }
}

#[cfg(test)]
mod tests {
    use std::path::Path;

    use clap::Parser;

    use super::*;

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        link: LinkArgs,
    }

    #[test]
    fn flags_override_defaults_and_absent_flags_keep_them() {
        let defaults = LinkConfig {
            namespace: "lab".into(),
            listen: vec!["tcp/127.0.0.1:1".into()],
            ..LinkConfig::default()
        };
        let cli = Cli::try_parse_from([
            "x",
            "--connect",
            "tcp/127.0.0.1:2",
            "tcp/127.0.0.1:3",
            "--mode",
            "client",
            "--timeout-ms",
            "250",
        ])
        .unwrap();
        let config = cli.link.into_config(defaults);
        assert_eq!(config.namespace, "lab");
        assert_eq!(config.mode, Mode::Client);
        assert_eq!(config.connect, ["tcp/127.0.0.1:2", "tcp/127.0.0.1:3"]);
        assert_eq!(config.listen, ["tcp/127.0.0.1:1"]);
        assert_eq!(config.timeout, Duration::from_millis(250));
    }

    #[test]
    fn zenohs_short_flags_mean_the_same_here() {
        let cli = Cli::try_parse_from([
            "x",
            "-e",
            "tcp/127.0.0.1:2",
            "-l",
            "tcp/127.0.0.1:3",
            "-m",
            "peer",
            "-c",
            "z.json5",
            "--cfg",
            "transport/unicast/max_links:2",
            "--cfg",
            r#"connect/endpoints:["tcp/127.0.0.1:4"]"#,
        ])
        .unwrap();
        let link = &cli.link;
        assert_eq!(link.connect, ["tcp/127.0.0.1:2"]);
        assert_eq!(link.listen, ["tcp/127.0.0.1:3"]);
        assert_eq!(link.mode, Some(Mode::Peer));
        assert_eq!(link.zenoh_config.as_deref(), Some(Path::new("z.json5")));
        assert_eq!(
            link.cfg,
            [
                ("transport/unicast/max_links".into(), "2".into()),
                ("connect/endpoints".into(), r#"["tcp/127.0.0.1:4"]"#.into())
            ]
        );
        for long in ["--config", "--zenoh-config"] {
            let cli = Cli::try_parse_from(["x", long, "z.json5"]).unwrap();
            assert_eq!(cli.link.zenoh_config.as_deref(), Some(Path::new("z.json5")));
        }
        let config = cli.link.clone().into_config(LinkConfig {
            cfg: vec![("mode".into(), "\"peer\"".into())],
            ..LinkConfig::default()
        });
        assert_eq!(
            config.cfg.len(),
            3,
            "the defaults' settings first, then the flags'"
        );
        assert_eq!(config.cfg[0].0, "mode");
    }

    #[test]
    fn a_bad_cfg_is_refused_naming_it() {
        for (arg, says) in [
            ("transport/unicast/max_links", "expected KEY:VALUE"),
            (":2", "expected KEY:VALUE"),
            ("transport/unicast/max_links:", "expected KEY:VALUE"),
            (
                "transport/unicast/max_linkz:2",
                "zenoh refuses `transport/unicast/max_linkz` = `2`",
            ),
            (
                "transport/unicast/max_links:two",
                "zenoh refuses `transport/unicast/max_links` = `two`",
            ),
        ] {
            let err = Cli::try_parse_from(["x", "--cfg", arg])
                .err()
                .unwrap_or_else(|| panic!("--cfg {arg} was accepted"))
                .to_string();
            assert!(
                err.contains(&format!("'{arg}'")) && err.contains("--cfg") && err.contains(says),
                "{arg}: {err}"
            );
        }
    }

    #[test]
    fn a_binary_with_its_own_config_keeps_zenohs_as_zenoh_config_only() {
        #[derive(Parser)]
        struct Server {
            #[arg(long)]
            config: Option<PathBuf>,
            #[command(flatten)]
            link: LinkArgs,
        }
        let cmd = LinkArgs::leave_config_flag(<Server as clap::CommandFactory>::command());
        cmd.clone().debug_assert();
        let parse = |args: &[&str]| {
            cmd.clone()
                .try_get_matches_from(args)
                .and_then(|m| <Server as clap::FromArgMatches>::from_arg_matches(&m))
        };
        let server = parse(&[
            "s",
            "--config",
            "s.toml",
            "--zenoh-config",
            "z.json5",
            "-e",
            "tcp/a:1",
        ])
        .unwrap();
        assert_eq!(server.config.as_deref(), Some(Path::new("s.toml")));
        assert_eq!(
            server.link.zenoh_config.as_deref(),
            Some(Path::new("z.json5"))
        );
        assert_eq!(server.link.connect, ["tcp/a:1"]);
        assert!(parse(&["s", "-c", "z.json5"]).is_err(), "-c is not offered");
    }
}
