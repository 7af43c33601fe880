//! Line protocol 2 end to end: the real `ilc-plant-sim bridge` against a fake server that
//! captures every `TrialReport`, with drive programs that log what they are given.

mod common;

use std::path::Path;

use common::{fake_server, input, plant_sim, N};
use ilc_plant_sim::line_protocol::format_line;
use ilc_plant_sim::reference_file::format_csv;
use ilc_proto::{DriveReport, Message, NextInput, TrialReport};

/// A fake server for axis x: its definition, `input(1)` first, and for each report the
/// input of the next iteration, which after a failed trial is the failed trial's input again.
async fn server() -> common::FakeServer {
    fake_server(
        "x",
        Box::new(|msg, _| match msg {
            Message::ConfigRequest(_) => Some(common::definition()),
            Message::InputRequest(_) => Some(input(1)),
            Message::TrialReport(r) if r.drive.as_ref().is_some_and(|d| d.failed) => {
                Some(again(r.iteration))
            }
            Message::TrialReport(r) => Some(input(r.iteration + 1)),
            _ => None,
        }),
    )
    .await
}

fn reports(server: &common::FakeServer) -> Vec<TrialReport> {
    server
        .received
        .lock()
        .unwrap()
        .iter()
        .filter_map(|m| match m {
            Message::TrialReport(r) => Some(r.clone()),
            _ => None,
        })
        .collect()
}

fn u(iteration: u64) -> Vec<f64> {
    next_input(iteration).u
}

fn next_input(iteration: u64) -> NextInput {
    match input(iteration) {
        Message::NextInput(next) => next,
        _ => unreachable!(),
    }
}

/// The reply to a failed trial `iteration`: its input again, for the next iteration.
fn again(iteration: u64) -> Message {
    Message::NextInput(NextInput {
        u: u(iteration),
        ..next_input(iteration + 1)
    })
}

/// A protocol-2 drive in Python that logs every line it gets to `log`, answers y = u and
/// reports its status word (the iteration); trial 2 fails.
fn python_drive(dir: &Path, log: &Path) -> String {
    let script = dir.join("drive.py");
    std::fs::write(
        &script,
        format!(
            r#"import sys
log = open({log:?}, "a")
greeting = sys.stdin.readline()
log.write(greeting)
for header in sys.stdin:
    u = sys.stdin.readline()
    log.write(header + u)
    log.flush()
    trial = dict(field.split("=", 1) for field in header.split()[1:])
    i, n, t = int(trial["iteration"]), int(trial["n"]), float(trial["t"])
    print(u.strip())
    print(f"status={{i:#06x}}")
    if i == 2:
        print("failed")
        print("message=missed trigger")
    else:
        print(f"started_unix_ns={{1000 * i}}")
        print("timestamps=" + " ".join(repr(k * t) for k in range(n)))
    print("end", flush=True)
"#,
            log = log.display().to_string()
        ),
    )
    .unwrap();
    format!("python3 {}", script.display())
}

#[tokio::test(flavor = "multi_thread")]
async fn the_drives_metadata_reaches_the_server_and_a_failed_trial_is_driven_again() {
    let server = server().await;
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("log");
    let references = dir.path().join("refs");
    let out = plant_sim(
        &server.endpoint,
        &[
            "bridge",
            "--axis",
            "x",
            "--exec",
            &python_drive(dir.path(), &log),
            "--reference-dir",
            references.to_str().unwrap(),
            "--trials",
            "3",
            "--no-limits",
        ],
        "off",
    )
    .await;
    assert_eq!(out.code, Some(0), "{}", out.stderr);
    assert_eq!(
        out.stdout,
        "axis x: trials 1..=3 done, 1 failed at the drive, last e_rms 2.500000e-1\n"
    );

    let timestamps: Vec<f64> = (0..N).map(|k| k as f64 * 1e-3).collect();
    let ok = |i: u64| DriveReport {
        status: i as u32,
        failed: false,
        started_unix_ns: Some(1000 * i),
        timestamps: Some(timestamps.clone()),
        message: String::new(),
    };
    let failed = DriveReport {
        status: 2,
        failed: true,
        message: "missed trigger".into(),
        ..DriveReport::default()
    };
    // The drive echoes u, so y is the input it was given: trial 3 drives trial 2's again.
    let report = |iteration: u64, driven: u64, drive: DriveReport| TrialReport {
        axis: "x".into(),
        iteration,
        y: u(driven),
        y_clean: None,
        drive: Some(drive),
        task: None,
    };
    assert_eq!(
        reports(&server),
        [
            report(1, 1, ok(1)),
            report(2, 2, failed),
            report(3, 2, ok(3))
        ]
    );

    let reference = references.join("x.reference.csv");
    assert_eq!(
        std::fs::read_to_string(&reference).unwrap(),
        format_csv(1e-3, &common::reference())
    );
    let header = |i: u64| {
        format!(
            "trial axis=x iteration={i} n={N} t=0.001 reference={}",
            reference.display()
        )
    };
    let mut expect = vec!["ilc-bridge 2".to_string()];
    for (i, driven) in [(1, 1), (2, 2), (3, 2)] {
        expect.extend([header(i), format_line(&u(driven))]);
    }
    let logged = std::fs::read_to_string(&log).unwrap();
    assert_eq!(logged.lines().collect::<Vec<_>>(), expect);
}

#[tokio::test(flavor = "multi_thread")]
async fn after_a_failed_trial_an_input_outside_the_limits_is_still_refused() {
    let mut bad = u(1);
    bad[3] = 9.0;
    let server = fake_server(
        "x",
        Box::new(move |msg, _| match msg {
            Message::ConfigRequest(_) => Some(common::definition()),
            Message::InputRequest(_) => Some(input(1)),
            // The next iteration, as after a failed trial, but past u_max.
            Message::TrialReport(r) => Some(Message::NextInput(NextInput {
                u: bad.clone(),
                ..next_input(r.iteration + 1)
            })),
            _ => None,
        }),
    )
    .await;
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("log");
    let drive = format!(
        "read -r greeting; while read -r header; do read -r u; printf '%s\\n' \"$u\" >> '{}'; \
         printf '%s\\nfailed\\nend\\n' \"$u\"; done",
        log.display()
    );
    let out = plant_sim(
        &server.endpoint,
        &[
            "bridge",
            "--axis",
            "x",
            "--exec",
            &drive,
            "--u-min",
            "-5",
            "--u-max",
            "5",
            "--max-slew",
            "100",
        ],
        "off",
    )
    .await;
    assert_eq!(out.code, Some(1), "{}", out.stderr);
    assert_eq!(
        out.stderr,
        "error: refusing to drive axis x trial 2: u[3] = 9 is above u_max = 5\n"
    );
    let driven = std::fs::read_to_string(&log).unwrap();
    assert_eq!(driven, format!("{}\n", format_line(&u(1))), "driven once");
    let reported: Vec<(u64, bool)> = reports(&server)
        .iter()
        .map(|r| (r.iteration, r.drive.as_ref().is_some_and(|d| d.failed)))
        .collect();
    assert_eq!(reported, [(1, true)]);
}

#[tokio::test(flavor = "multi_thread")]
async fn bad_metadata_stops_the_axis_naming_the_trial_and_line() {
    let server = server().await;
    let drive = "read -r greeting; while read -r header; do read -r u; \
                 printf '%s\\nfailed\\nstatus=on\\nend\\n' \"$u\"; done";
    let out = plant_sim(
        &server.endpoint,
        &["bridge", "--axis", "x", "--exec", drive, "--no-limits"],
        "off",
    )
    .await;
    assert_eq!(out.code, Some(1), "{}", out.stderr);
    assert_eq!(
        out.stderr,
        format!(
            "error: axis x: trial 1: drive program `{drive}`: bad answer line 3 \
             (`status=on`): status `on` is not a 32-bit status word (decimal, or hex after 0x)\n"
        )
    );
    assert!(reports(&server).is_empty(), "a bad answer is not reported");
}

#[tokio::test(flavor = "multi_thread")]
async fn protocol_1_asks_for_no_definition_and_reports_no_metadata() {
    let server = server().await;
    let out = plant_sim(
        &server.endpoint,
        &[
            "bridge",
            "--axis",
            "x",
            "--protocol",
            "1",
            "--exec",
            "cat",
            "--trials",
            "2",
            "--no-limits",
        ],
        "off",
    )
    .await;
    assert_eq!(out.code, Some(0), "{}", out.stderr);
    assert_eq!(
        out.stdout,
        "axis x: trials 1..=2 done, last e_rms 3.333333e-1\n"
    );
    let names: Vec<&str> = server
        .received
        .lock()
        .unwrap()
        .iter()
        .map(Message::name)
        .collect();
    assert_eq!(names, ["InputRequest", "TrialReport", "TrialReport"]);
    assert!(reports(&server).iter().all(|r| r.drive.is_none()));
}

#[tokio::test(flavor = "multi_thread")]
async fn a_reference_dir_without_protocol_2_is_refused_before_connecting() {
    let dir = tempfile::tempdir().unwrap();
    let marker = dir.path().join("started");
    let exec = format!("touch '{}'; cat", marker.display());
    // Nothing listens here: the flags must be refused before any connection.
    let out = plant_sim(
        "tcp/127.0.0.1:9",
        &[
            "bridge",
            "--axis",
            "x",
            "--protocol",
            "1",
            "--exec",
            &exec,
            "--reference-dir",
            dir.path().to_str().unwrap(),
        ],
        "off",
    )
    .await;
    assert_eq!(out.code, Some(1), "{}", out.stderr);
    assert_eq!(
        out.stderr,
        "error: --reference-dir is for --protocol 2; protocol 1 sends no reference\n"
    );
    assert!(!marker.exists());
}

#[tokio::test(flavor = "multi_thread")]
async fn a_bridge_told_a_task_names_it_to_the_server_and_in_each_header() {
    let server = fake_server(
        "x",
        Box::new(|msg, _| match msg {
            Message::ConfigRequest(_) => Some(common::definition()),
            Message::InputRequest(_) => Some(input(1)),
            Message::TrialReport(r) => Some(input(r.iteration + 1)),
            _ => None,
        }),
    )
    .await;
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("lines.log");
    let exec = python_drive(dir.path(), &log);
    let out = plant_sim(
        &server.endpoint,
        &[
            "bridge",
            "--axis",
            "x",
            "--task",
            "default",
            "--exec",
            &exec,
            "--trials",
            "1",
            "--no-limits",
        ],
        "off",
    )
    .await;
    assert_eq!(out.code, Some(0), "{}", out.stderr);
    let lines = std::fs::read_to_string(&log).unwrap();
    let header = lines.lines().nth(1).unwrap();
    assert!(
        header.starts_with("trial axis=x iteration=1 ") && header.ends_with(" task=default"),
        "{header}"
    );
    let received = server.received.lock().unwrap();
    for m in received.iter() {
        match m {
            Message::InputRequest(r) => assert_eq!(r.task.as_deref(), Some("default")),
            Message::TrialReport(r) => assert_eq!(r.task.as_deref(), Some("default")),
            // The reference file is the task's.
            Message::ConfigRequest(r) => assert_eq!(r.task.as_deref(), Some("default")),
            _ => {}
        }
    }
}

#[tokio::test(flavor = "multi_thread")]
async fn protocol_2_stops_on_a_task_the_axis_does_not_have_before_any_input() {
    let server = fake_server(
        "x",
        Box::new(|msg, _| match msg {
            Message::ConfigRequest(_) => Some(Message::ErrorReply(ilc_proto::ErrorReply {
                code: ilc_proto::ErrorCode::UnknownTask,
                message: "axis \"x\" has no task \"place\"; its tasks: default, pick".into(),
            })),
            _ => None,
        }),
    )
    .await;
    let out = plant_sim(
        &server.endpoint,
        &[
            "bridge",
            "--axis",
            "x",
            "--task",
            "place",
            "--exec",
            "cat",
            "--no-limits",
        ],
        "off",
    )
    .await;
    assert_eq!(out.code, Some(1), "{}", out.stderr);
    assert!(
        out.stderr
            .contains("has no task \"place\"; its tasks: default, pick"),
        "{}",
        out.stderr
    );
    let asked = server.received.lock().unwrap();
    assert!(
        asked.iter().all(|m| matches!(
            m,
            Message::ConfigRequest(r) if r.task.as_deref() == Some("place")
        )),
        "nothing but the task's definition was asked: {asked:?}"
    );
}
