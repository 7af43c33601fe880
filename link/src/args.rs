//! The command-line and environment form of a [`LinkConfig`], shared by every binary.

use std::path::PathBuf;
use std::time::Duration;

use crate::config::{LinkConfig, Mode};

/// Flags win over environment variables, which win over the defaults handed to
/// [`into_config`](Self::into_config) (for the server: its TOML file).
#[derive(Debug, Clone, Default, clap::Args)]
pub struct LinkArgs {
    /// Key namespace [default: ilc]
    #[arg(long, env = "ILC_NAMESPACE")]
    pub namespace: Option<String>,
    /// Zenoh endpoint(s) to connect to, e.g. tcp/127.0.0.1:7447 (comma-separated in the env)
    #[arg(long, env = "ILC_CONNECT", value_name = "ENDPOINT", value_delimiter = ',', num_args = 1..)]
    pub connect: Vec<String>,
    /// Zenoh endpoint(s) to listen on, e.g. tcp/127.0.0.1:0
    #[arg(long, env = "ILC_LISTEN", value_name = "ENDPOINT", value_delimiter = ',', num_args = 1..)]
    pub listen: Vec<String>,
    /// Zenoh session mode
    #[arg(long, env = "ILC_MODE", value_enum)]
    pub mode: Option<Mode>,
    /// Zenoh's own json5 configuration file
    #[arg(long, env = "ILC_ZENOH_CONFIG", value_name = "FILE")]
    pub zenoh_config: Option<PathBuf>,
    /// Per-request timeout in milliseconds [default: 5000]
    #[arg(long, env = "ILC_TIMEOUT_MS", value_name = "MS")]
    pub timeout_ms: Option<u64>,
}

impl LinkArgs {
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
            timeout: self
                .timeout_ms
                .map(Duration::from_millis)
                .unwrap_or(defaults.timeout),
        }
    }
}

#[cfg(test)]
mod tests {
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
}
