//! The bridge's own limits, end to end: the real `ilc-plant-sim` binary against a fake server
//! that sends inputs outside them, with a drive program that logs every input it is given.

mod common;

use std::path::{Path, PathBuf};
use std::sync::Arc;

use common::{fake_server, plant_sim};
use ilc_plant_sim::line_protocol::format_line;
use ilc_proto::{ClampSummary, Hold, HoldReason, Message, NextInput};

fn next(iteration: u64, u: Vec<f64>) -> NextInput {
    NextInput {
        axis: "x".into(),
        iteration,
        u,
        gain: None,
        e_rms: None,
        clamp: None,
        held: None,
    }
}

/// A fake server that answers the first InputRequest with `inputs[0]` and the report of
/// trial i with `inputs[i]` (the input for trial i + 1).
async fn server_sending(inputs: Vec<NextInput>) -> common::FakeServer {
    let inputs = Arc::new(inputs);
    fake_server(
        "x",
        Box::new(move |msg, _| {
            let i = match msg {
                Message::ConfigRequest(_) => return Some(common::definition()),
                Message::InputRequest(_) => 0,
                Message::TrialReport(r) => r.iteration as usize,
                _ => return None,
            };
            inputs.get(i).cloned().map(Message::NextInput)
        }),
    )
    .await
}

/// A drive program speaking line protocol 2 that appends every input line to `log` and
/// answers y = u.
fn logging_drive(log: &Path) -> String {
    format!(
        "read -r greeting; while read -r header; do read -r line; \
         printf '%s\\n' \"$line\" >> '{}'; printf '%s\\nend\\n' \"$line\"; done",
        log.display()
    )
}

/// The same in protocol 1: one line in, the same line out.
fn logging_drive_v1(log: &Path) -> String {
    format!(
        "while read -r line; do printf '%s\\n' \"$line\" >> '{}'; printf '%s\\n' \"$line\"; done",
        log.display()
    )
}

fn driven(log: &Path) -> Vec<String> {
    match std::fs::read_to_string(log) {
        Ok(text) => text.lines().map(str::to_string).collect(),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Vec::new(),
        Err(e) => panic!("{e}"),
    }
}

fn reported(server: &common::FakeServer) -> Vec<u64> {
    server
        .received
        .lock()
        .unwrap()
        .iter()
        .filter_map(|m| match m {
            Message::TrialReport(r) => Some(r.iteration),
            _ => None,
        })
        .collect()
}

fn ramp(scale: f64) -> Vec<f64> {
    (0..common::N).map(|k| scale * k as f64 / 16.0).collect()
}

#[tokio::test(flavor = "multi_thread")]
async fn the_bridge_refuses_an_input_above_u_max_and_never_drives_it() {
    for protocol in ["1", "2"] {
        refuses_an_input_above_u_max(protocol).await;
    }
}

async fn refuses_an_input_above_u_max(protocol: &str) {
    let first = ramp(1.0);
    let mut bad = ramp(1.0);
    bad[12] = 2.5;
    let server = server_sending(vec![
        next(1, first.clone()),
        next(2, bad),
        next(3, ramp(0.5)),
    ])
    .await;
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("driven.txt");
    let drive = match protocol {
        "1" => logging_drive_v1(&log),
        _ => logging_drive(&log),
    };
    let out = plant_sim(
        &server.endpoint,
        &[
            "bridge",
            "--axis",
            "x",
            "--protocol",
            protocol,
            "--exec",
            &drive,
            "--u-min",
            "-2",
            "--u-max",
            "2",
            "--max-slew",
            "2",
            "--trials",
            "5",
        ],
        "error,zenoh=off",
    )
    .await;
    assert_eq!(out.code, Some(1), "{}", out.stderr);
    assert_eq!(out.stdout, "");
    let lines: Vec<&str> = out.stderr.lines().collect();
    assert_eq!(
        lines.last().copied(),
        Some("error: refusing to drive axis x trial 2: u[12] = 2.5 is above u_max = 2"),
        "{}",
        out.stderr
    );
    assert!(
        lines[..lines.len() - 1]
            .iter()
            .any(|l| l.contains("ERROR") && l.contains("refusing to drive")),
        "the refusal is logged first: {}",
        out.stderr
    );
    assert_eq!(driven(&log), [format_line(&first)]);
    assert_eq!(reported(&server), [1], "trial 2 must not be reported");
}

#[tokio::test(flavor = "multi_thread")]
async fn the_bridge_refuses_a_change_too_far_from_the_last_input_it_drove() {
    let flat = |v: f64| vec![v; common::N];
    // Each step is an RMS change of 0.4, the last 0.7; trial 3 is 0.8 from trial 1 but only
    // 0.4 from trial 2, the last driven.
    let server = server_sending(vec![
        next(1, flat(0.0)),
        next(2, flat(0.4)),
        next(3, flat(0.8)),
        next(4, flat(1.5)),
        next(5, flat(1.5)),
    ])
    .await;
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("driven.txt");
    let out = plant_sim(
        &server.endpoint,
        &[
            "bridge",
            "--axis",
            "x",
            "--exec",
            &logging_drive(&log),
            "--u-min",
            "-10",
            "--u-max",
            "10",
            "--max-slew",
            "10",
            "--max-change-rms",
            "0.5",
            "--state-dir",
            dir.path().to_str().unwrap(),
        ],
        "off",
    )
    .await;
    assert_eq!(out.code, Some(1), "{}", out.stderr);
    assert!(
        out.stderr.starts_with(
            "error: refusing to drive axis x trial 4: the RMS change from the previous input is 0.7"
        ) && out.stderr.ends_with("above max_change_rms = 0.5\n"),
        "{}",
        out.stderr
    );
    let expect: Vec<String> = [0.0, 0.4, 0.8].map(|v| format_line(&flat(v))).into();
    assert_eq!(driven(&log), expect);
    assert_eq!(reported(&server), [1, 2, 3]);
}

#[tokio::test(flavor = "multi_thread")]
async fn a_first_input_with_too_steep_a_slew_reaches_no_drive() {
    let mut steep = ramp(1.0);
    steep[5] += 1.0;
    let server = server_sending(vec![next(1, steep)]).await;
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("driven.txt");
    let out = plant_sim(
        &server.endpoint,
        &[
            "bridge",
            "--axis",
            "x",
            "--exec",
            &logging_drive(&log),
            "--u-min",
            "-10",
            "--u-max",
            "10",
            "--max-slew",
            "0.5",
        ],
        "off",
    )
    .await;
    assert_eq!(out.code, Some(1), "{}", out.stderr);
    assert!(
        out.stderr
            .starts_with("error: refusing to drive axis x trial 1: u[5] − u[4] = ")
            && out.stderr.ends_with("exceeds max_slew = 0.5\n"),
        "{}",
        out.stderr
    );
    assert_eq!(driven(&log), Vec::<String>::new());
    assert_eq!(reported(&server), Vec::<u64>::new());
}

fn held_input() -> NextInput {
    NextInput {
        clamp: Some(ClampSummary {
            samples: 1,
            max_shift: 0.5,
            rms_shift: 0.25,
        }),
        held: Some(Hold {
            reason: HoldReason::Diverged {
                e_rms: 0.9,
                best_e_rms: 0.1,
                diverge_factor: 3.0,
            },
            trial: 6,
            rollback_to: Some(4),
            unix_ms: 0,
        }),
        ..next(7, vec![0.5, 1.0, -0.25, 0.75])
    }
}

#[tokio::test(flavor = "multi_thread")]
async fn dry_run_prints_the_statistics_and_exits_by_the_limits_without_driving() {
    let server = server_sending(vec![held_input()]).await;
    let dir = tempfile::tempdir().unwrap();
    let marker = dir.path().join("started");
    let exec = format!("touch '{}'; cat", marker.display());
    // `ilc-client export`'s own CSV.
    let previous = dir.path().join("last.csv");
    std::fs::write(
        &previous,
        "k,t_s,u\n0,0,0.5\n1,0.001,1\n2,0.002,-0.25\n3,0.003,0.25\n",
    )
    .unwrap();

    let out = plant_sim(
        &server.endpoint,
        &[
            "bridge",
            "--axis",
            "x",
            "--dry-run",
            "--exec",
            &exec,
            "--u-min",
            "-1",
            "--u-max",
            "1",
            "--max-slew",
            "1.25",
            "--max-change-rms",
            "1",
            "--previous",
            previous.to_str().unwrap(),
        ],
        "off",
    )
    .await;
    assert_eq!(out.code, Some(0), "{}", out.stderr);
    assert_eq!(out.stderr, "");
    assert_eq!(
        out.stdout,
        "axis x trial 7: 4 samples\n\
         max |u|: 1 at u[1]\n\
         max slew: 1.25 from u[1] to u[2]\n\
         rms change from previous: 0.25\n\
         limits: pass (u_min = -1, u_max = 1, max_slew = 1.25, max_change_rms = 1)\n\
         held: diverged: E_rms 9.000e-1 > 3 x best 1.000e-1 at trial 6, input rolled back to \
         trial 4's\n\
         server clamp: 1 samples moved, max shift 0.5, rms shift 0.25\n"
    );

    // Outside the limits, and no --exec at all.
    let out = plant_sim(
        &server.endpoint,
        &["bridge", "--axis", "x", "--dry-run", "--u-max", "0.9"],
        "off",
    )
    .await;
    assert_eq!(out.code, Some(1), "{}", out.stderr);
    assert!(
        out.stdout
            .contains("rms change from previous: no previous input given\n")
            && out
                .stdout
                .contains("limits: violated: u[1] = 1 is above u_max = 0.9\n"),
        "{}",
        out.stdout
    );
    assert_eq!(
        out.stderr,
        "error: axis x trial 7 would be refused: u[1] = 1 is above u_max = 0.9\n"
    );

    // No limits: nothing was checked, which is a failure unless asked for.
    let bare = ["bridge", "--axis", "x", "--dry-run"];
    let out = plant_sim(&server.endpoint, &bare, "off").await;
    assert_eq!(out.code, Some(1), "{}", out.stderr);
    assert!(
        out.stdout.contains("limits: no limits checked"),
        "{}",
        out.stdout
    );
    assert!(
        out.stderr.contains("no limits checked") && out.stderr.contains("--no-limits"),
        "{}",
        out.stderr
    );
    let out = plant_sim(
        &server.endpoint,
        &[&bare[..], &["--no-limits"]].concat(),
        "off",
    )
    .await;
    assert_eq!(out.code, Some(0), "{}", out.stderr);

    assert!(!marker.exists(), "the drive program was started");
    let received = server.received.lock().unwrap();
    assert!(
        received
            .iter()
            .all(|m| matches!(m, Message::InputRequest(_))),
        "a dry run sent more than InputRequests: {received:?}"
    );
    assert_eq!(received.len(), 4);
}

#[tokio::test(flavor = "multi_thread")]
async fn bad_limit_flags_are_refused_at_start_up_naming_the_flag() {
    let dir = tempfile::tempdir().unwrap();
    let marker: PathBuf = dir.path().join("started");
    let exec = format!("touch '{}'; cat", marker.display());
    let cases: [(&[&str], &str); 5] = [
        (&["--max-slew", "0"], "--max-slew 0"),
        (&["--max-change-rms", "-1"], "--max-change-rms -1"),
        (&["--u-max", "NaN"], "--u-max NaN"),
        (&["--u-min", "inf"], "--u-min inf"),
        (
            &["--u-min", "3", "--u-max", "2"],
            "--u-min 3 with --u-max 2",
        ),
    ];
    for (flags, named) in cases {
        for mode in [&["--exec", exec.as_str()][..], &["--dry-run"]] {
            let mut args = vec!["bridge", "--axis", "x"];
            args.extend_from_slice(mode);
            args.extend_from_slice(flags);
            // Nothing listens here: the flags must be refused before any connection.
            let out = plant_sim("tcp/127.0.0.1:9", &args, "off").await;
            assert_eq!(out.code, Some(1), "{args:?}: {}", out.stderr);
            assert!(
                out.stderr
                    .starts_with(&format!("error: {named}: invalid limits: ")),
                "{args:?}: {}",
                out.stderr
            );
        }
    }
    assert!(!marker.exists(), "the drive program was started");
}

#[tokio::test(flavor = "multi_thread")]
async fn the_bridge_refuses_to_start_without_its_own_limits_unless_told_not_to_check() {
    let dir = tempfile::tempdir().unwrap();
    let marker: PathBuf = dir.path().join("started");
    let exec = format!("touch '{}'; cat", marker.display());
    let state_dir = dir.path().join("state");
    let state = state_dir.to_str().unwrap();
    let cases: [(&[&str], &str); 4] = [
        (&[], "--u-min, --u-max, --max-slew not given"),
        (&["--u-min", "-2", "--u-max", "2"], "--max-slew not given"),
        (
            &["--u-max", "2", "--max-slew", "0.5", "--state-dir", state],
            "--u-min not given",
        ),
        (
            &[
                "--u-min",
                "-2",
                "--u-max",
                "2",
                "--max-slew",
                "0.5",
                "--max-change-rms",
                "1",
            ],
            "--max-change-rms needs --state-dir DIR",
        ),
    ];
    for (flags, named) in cases {
        let mut args = vec!["bridge", "--axis", "x", "--exec", exec.as_str()];
        args.extend_from_slice(flags);
        // Nothing listens here: the bridge must stop before any connection.
        let out = plant_sim("tcp/127.0.0.1:9", &args, "off").await;
        assert_eq!(out.code, Some(1), "{args:?}: {}", out.stderr);
        assert!(
            out.stderr.starts_with("error: ") && out.stderr.contains(named),
            "{args:?}: {}",
            out.stderr
        );
    }
    // --no-limits says so explicitly, and cannot be mixed with limits.
    let out = plant_sim(
        "tcp/127.0.0.1:9",
        &[
            "bridge",
            "--axis",
            "x",
            "--exec",
            &exec,
            "--no-limits",
            "--u-max",
            "2",
        ],
        "off",
    )
    .await;
    assert_eq!(out.code, Some(2), "{}", out.stderr);
    assert!(out.stderr.contains("--no-limits"), "{}", out.stderr);
    assert!(!marker.exists(), "the drive program was started");
    assert!(
        !state_dir.exists(),
        "a refused bridge created its state directory"
    );
}

#[tokio::test(flavor = "multi_thread")]
async fn a_bridge_restarted_with_its_state_file_refuses_a_change_too_far_from_the_last_input_it_drove(
) {
    let flat = |v: f64| vec![v; common::N];
    // The axis is at trial 1 (input 0) for the first run; the second run finds it at trial 2
    // with an input an RMS change of 0.9 away (a reset, a forged report, another plant).
    let first = server_sending(vec![next(1, flat(0.0)), next(2, flat(0.9))]).await;
    let second = server_sending(vec![
        next(2, flat(0.9)),
        next(2, flat(0.9)),
        next(3, flat(0.9)),
    ])
    .await;
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("driven.txt");
    let bridge = |state: &Path, trials: &'static str| -> Vec<String> {
        [
            "bridge",
            "--axis",
            "x",
            "--exec",
            &logging_drive(&log),
            "--u-min",
            "-2",
            "--u-max",
            "2",
            "--max-slew",
            "1",
            "--max-change-rms",
            "0.5",
            "--state-dir",
            state.to_str().unwrap(),
            "--trials",
            trials,
        ]
        .map(String::from)
        .into()
    };
    let state = dir.path().join("state");
    let args = bridge(&state, "1");
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let out = plant_sim(&first.endpoint, &args, "off").await;
    assert_eq!(out.code, Some(0), "{}", out.stderr);
    let kept = std::fs::read_to_string(state.join("x.last-input")).unwrap();
    assert!(
        kept.starts_with("# last input driven on axis x: trial 1\n"),
        "{kept}"
    );

    // Restarted: the trust region is measured from the input driven before the restart.
    let restarted = bridge(&state, "3");
    let restarted: Vec<&str> = restarted.iter().map(String::as_str).collect();
    let out = plant_sim(&second.endpoint, &restarted, "off").await;
    assert_eq!(out.code, Some(1), "{}", out.stderr);
    assert!(
        out.stderr.starts_with(
            "error: refusing to drive axis x trial 2: the RMS change from the previous input is 0.9"
        ) && out.stderr.ends_with("above max_change_rms = 0.5\n"),
        "{}",
        out.stderr
    );
    assert_eq!(
        driven(&log),
        [format_line(&flat(0.0))],
        "trial 2 was driven"
    );
    assert_eq!(reported(&second), Vec::<u64>::new());
    assert_eq!(
        std::fs::read_to_string(state.join("x.last-input")).unwrap(),
        kept,
        "the refused input was kept"
    );

    // A bridge with no state yet has nothing to measure from, and drives it.
    let fresh = bridge(&dir.path().join("fresh"), "2");
    let fresh: Vec<&str> = fresh.iter().map(String::as_str).collect();
    let out = plant_sim(&second.endpoint, &fresh, "off").await;
    assert_eq!(out.code, Some(0), "{}", out.stderr);
    assert_eq!(reported(&second), [2]);
}
