//! `--config` means one thing wherever it is spelt: Zenoh's own json5 file, in every binary
//! that opens a Zenoh session from the shared link flags. The server is the one exception,
//! whose `--config` is its TOML, and its help says so and names the flag for Zenoh's file.

use std::process::Command;
use std::time::Duration;

use ilc_tests::{binary, run};

fn help(name: &str, args: &[&str]) -> String {
    let mut cmd = Command::new(binary(name));
    cmd.args(args).arg("--help");
    let out = run(cmd, Duration::from_secs(30)).unwrap();
    assert!(out.status.success(), "{name} {args:?} --help failed");
    String::from_utf8(out.stdout).unwrap()
}

/// The lines of `help` from the `--config` flag's to the next flag's.
fn config_entry(help: &str) -> String {
    let mut lines = help.lines().skip_while(|l| !l.contains("--config <"));
    let first = lines.next().unwrap_or_default();
    let rest = lines.take_while(|l| !l.trim_start().starts_with('-'));
    std::iter::once(first)
        .chain(rest)
        .collect::<Vec<_>>()
        .join(" ")
}

#[test]
fn config_is_zenohs_file_everywhere_and_the_servers_help_says_what_it_is_there() {
    for (name, args) in [
        ("ilc-client", &[][..]),
        ("ilc-router", &[]),
        ("ilc-plant-sim", &["sim"]),
        ("ilc-plant-sim", &["bridge"]),
    ] {
        let entry = config_entry(&help(name, args));
        assert!(
            entry.contains("Zenoh's own json5 configuration file"),
            "{name} {args:?}: {entry:?}"
        );
    }
    let server = config_entry(&help("ilc-server", &[]));
    assert!(
        server.contains("TOML configuration file") && server.contains("--zenoh-config"),
        "ilc-server: {server:?}"
    );
}
