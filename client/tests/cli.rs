//! The `ilc-client` binary with nobody to talk to: every command must fail fast and say
//! which endpoint it tried.

use std::process::Command;

/// A port nobody listens on: bound, read back, released.
fn dead_endpoint() -> String {
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    format!("tcp/127.0.0.1:{port}")
}

fn client(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_ilc-client"))
        .args(args)
        .env_remove("RUST_LOG")
        .output()
        .unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn status_against_a_dead_endpoint_fails_naming_it() {
    let endpoint = dead_endpoint();
    let (code, stdout, stderr) = client(&["status", "--connect", &endpoint, "--timeout-ms", "300"]);
    assert_ne!(code, 0);
    assert_eq!(stdout, "");
    assert!(
        stderr.starts_with("error: cannot reach the ILC server"),
        "{stderr}"
    );
    assert!(stderr.contains(&endpoint), "{stderr}");
    assert_eq!(stderr.lines().count(), 1, "{stderr}");
}

#[test]
fn a_peer_client_with_no_server_fails_naming_the_endpoint() {
    let endpoint = dead_endpoint();
    for command in [&["status"][..], &["history", "--axis", "x"], &["watch"]] {
        let mut args = vec![
            "--mode",
            "peer",
            "--connect",
            &endpoint,
            "--timeout-ms",
            "300",
        ];
        args.extend_from_slice(command);
        let (code, _, stderr) = client(&args);
        assert_ne!(code, 0, "{command:?}");
        assert!(stderr.contains(&endpoint), "{command:?}: {stderr}");
    }
}

#[test]
fn bad_axis_input_fails_before_connecting() {
    let (code, _, stderr) = client(&["axis", "create", "--id", "x", "--law", "pid"]);
    assert_ne!(code, 0);
    assert!(stderr.contains("unknown preset `pid`"), "{stderr}");
    assert!(!stderr.contains("reach"), "tried to connect: {stderr}");
}

#[test]
fn logs_into_a_pipe_carry_no_colour_codes() {
    // A port that accepts connections but never speaks Zenoh: the client opens its session
    // (and Zenoh logs) rather than failing at once on a refused connection.
    let silent = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let endpoint = format!("tcp/{}", silent.local_addr().unwrap());
    let out = Command::new(env!("CARGO_BIN_EXE_ilc-client"))
        .args(["status", "--connect", &endpoint, "--timeout-ms", "300"])
        .env("RUST_LOG", "info")
        .env_remove("NO_COLOR")
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    // Zenoh logs its session id at info level; without a log line there is nothing to check.
    assert!(stderr.contains(" INFO "), "{stderr}");
    assert!(!stderr.contains("\x1b["), "{stderr:?}");
}

/// `axis create --help` names every preset and family the grammar has, from the code itself.
#[test]
fn axis_create_help_lists_every_law_preset_and_family() {
    let (code, help, _) = client(&["axis", "create", "--help"]);
    assert_eq!(code, 0);
    // A flag's line and its help, up to the next flag's line.
    let flag = |name: &str| {
        let mut lines = help
            .lines()
            .skip_while(|l| !l.trim_start().starts_with(name));
        let first = lines.next().unwrap_or_default().to_string();
        let rest: Vec<&str> = lines
            .take_while(|l| !l.trim_start().starts_with('-'))
            .collect();
        first + " " + &rest.join(" ")
    };
    let (preset, family) = (flag("--preset"), flag("--family"));
    for name in ilc_core::law::grammar::PRESETS {
        assert!(
            preset.contains(name),
            "--preset's help omits {name}: {preset}"
        );
    }
    for (name, _) in ilc_core::law::grammar::Family::ALL {
        assert!(
            family.contains(name),
            "--family's help omits {name}: {family}"
        );
    }
}
