//! The `ilc-plant-sim` binary against the fake server: its one-line results and exit codes.

mod common;

use common::{fake_server, input, plant_sim};
use ilc_proto::{ErrorCode, ErrorReply, Message};

#[tokio::test(flavor = "multi_thread")]
async fn sim_runs_to_its_last_trial_and_says_so() {
    let server = fake_server(
        "x",
        Box::new(|msg, _| match msg {
            Message::InputRequest(_) => Some(input(1)),
            Message::TrialReport(r) => Some(input(r.iteration + 1)),
            _ => None,
        }),
    )
    .await;
    let out = plant_sim(
        &server.endpoint,
        &["sim", "--axis", "x", "--noise", "0.1", "--trials", "3"],
        "off",
    )
    .await;
    assert_eq!(out.code, Some(0), "{}", out.stderr);
    assert_eq!(
        out.stdout,
        "axis x: trials 1..=3 done, last e_rms 2.500000e-1\n"
    );
    let reports = server
        .received
        .lock()
        .unwrap()
        .iter()
        .filter(|m| matches!(m, Message::TrialReport(r) if r.y_clean.is_some()))
        .count();
    assert_eq!(reports, 3);
}

#[tokio::test(flavor = "multi_thread")]
async fn a_refusal_exits_non_zero_with_the_servers_message() {
    let server = fake_server(
        "x",
        Box::new(|_, _| {
            Some(Message::ErrorReply(ErrorReply {
                code: ErrorCode::UnknownAxis,
                message: "no axis \"x\"".into(),
            }))
        }),
    )
    .await;
    let out = plant_sim(
        &server.endpoint,
        &["bridge", "--axis", "x", "--exec", "cat", "--no-limits"],
        "off",
    )
    .await;
    assert_eq!(out.code, Some(1));
    assert_eq!(out.stdout, "");
    assert_eq!(
        out.stderr,
        "error: axis x: server refused: unknown-axis: no axis \"x\"\n"
    );
}

#[tokio::test(flavor = "multi_thread")]
async fn bad_tasks_are_refused_before_connecting() {
    // Nothing listens here: a refusal that waited for a server would time out.
    let nowhere = "tcp/127.0.0.1:1";
    for (args, says) in [
        (
            &["sim", "--axis", "x", "--task", "a,b"][..],
            "--switch-every K",
        ),
        (
            &["sim", "--axis", "x", "--tasks", "a", "--switch-every", "3"],
            "two or more tasks",
        ),
        (
            &["sim", "--axis", "x", "--task", "a b"],
            "invalid task name",
        ),
        (
            &[
                "bridge",
                "--axis",
                "x",
                "--exec",
                "cat",
                "--no-limits",
                "--task",
                "p/q",
            ],
            "invalid task name \"p/q\"",
        ),
    ] {
        let out = plant_sim(nowhere, args, "off").await;
        assert_eq!(out.code, Some(1), "{args:?}: {}", out.stderr);
        assert!(out.stderr.contains(says), "{args:?}: {}", out.stderr);
    }
}

#[tokio::test(flavor = "multi_thread")]
async fn sim_runs_the_task_it_is_told_in_every_request_and_report() {
    let server = fake_server(
        "x",
        Box::new(|msg, _| match msg {
            Message::InputRequest(_) => Some(input(1)),
            Message::TrialReport(r) => Some(input(r.iteration + 1)),
            _ => None,
        }),
    )
    .await;
    let out = plant_sim(
        &server.endpoint,
        &["sim", "--axis", "x", "--task", "place", "--trials", "2"],
        "off",
    )
    .await;
    assert_eq!(out.code, Some(0), "{}", out.stderr);
    assert!(out
        .stdout
        .starts_with("axis x task place: trials 1..=2 done"));
    let received = server.received.lock().unwrap();
    assert_eq!(received.len(), 3);
    for m in received.iter() {
        let task = match m {
            Message::InputRequest(r) => &r.task,
            Message::TrialReport(r) => &r.task,
            other => panic!("{other:?}"),
        };
        assert_eq!(task.as_deref(), Some("place"), "{m:?}");
    }
}
