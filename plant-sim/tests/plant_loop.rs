//! The plant loop against a fake server: a queryable on a second loopback session.

mod common;

use std::sync::{Arc, Mutex};
use std::time::Duration;

use common::{fake_server, input, plant_link, plant_link_to, rogue, N};
use ilc_core::plant::{OutputNoise, SimulatedPlant, TransferFunction, TrialMode};
use ilc_plant_sim::{run_axis, Backoff, Error, LoopOptions, SimDrive, TaskPlan};
use ilc_proto::{ErrorCode, ErrorReply, Message};

fn plant() -> SimulatedPlant {
    SimulatedPlant::new(
        TransferFunction::linear_motor(),
        TrialMode::Periodic,
        OutputNoise::new(0.1, 3),
        N,
    )
    .unwrap()
}

/// The same plant as a drive, which learns N from the first input.
fn drive() -> SimDrive {
    SimDrive::new(
        TransferFunction::linear_motor(),
        TrialMode::Periodic,
        OutputNoise::new(0.1, 3),
    )
    .unwrap()
}

fn options(until_trial: u64) -> LoopOptions {
    LoopOptions {
        until_trial: Some(until_trial),
        pace: None,
        backoff: Backoff {
            initial: Duration::from_millis(10),
            max: Duration::from_millis(100),
        },
        tasks: TaskPlan::Current,
    }
}

/// What the plant asked for and reported, in order: `input <task>` or `report <i> <task>`
/// (`-` for no task).
fn task_log(server: &common::FakeServer) -> Vec<String> {
    let name = |t: &Option<String>| t.clone().unwrap_or_else(|| "-".into());
    server
        .received
        .lock()
        .unwrap()
        .iter()
        .filter_map(|m| match m {
            Message::InputRequest(r) => Some(format!("input {}", name(&r.task))),
            Message::TrialReport(r) => Some(format!("report {} {}", r.iteration, name(&r.task))),
            _ => None,
        })
        .collect()
}

/// A server whose axis starts at `iteration`, answers every report with the next input and
/// every input request (a task switch too) with the input after the last trial reported.
async fn following_server(iteration: u64) -> common::FakeServer {
    let next = Arc::new(Mutex::new(iteration));
    fake_server(
        "x",
        Box::new(move |msg, _| {
            let mut next = next.lock().unwrap();
            match msg {
                Message::InputRequest(_) => Some(input(*next)),
                Message::TrialReport(r) => {
                    *next = r.iteration + 1;
                    Some(input(*next))
                }
                _ => None,
            }
        }),
    )
    .await
}

#[tokio::test(flavor = "multi_thread")]
async fn without_a_task_the_plant_names_none_and_with_one_names_it_everywhere() {
    let server = following_server(1).await;
    let link = plant_link(&server.endpoint).await;
    run_axis(&link, "x", drive(), &options(2)).await.unwrap();
    assert_eq!(task_log(&server), ["input -", "report 1 -", "report 2 -"]);

    let server = following_server(1).await;
    let link = plant_link(&server.endpoint).await;
    let one = LoopOptions {
        tasks: TaskPlan::One("b".into()),
        ..options(2)
    };
    let summary = run_axis(&link, "x", drive(), &one).await.unwrap();
    assert_eq!(task_log(&server), ["input b", "report 1 b", "report 2 b"]);
    assert_eq!(
        summary.to_string(),
        "axis x task b: trials 1..=2 done, last e_rms 3.333333e-1"
    );
}

#[tokio::test(flavor = "multi_thread")]
async fn alternating_tasks_asks_for_the_next_ones_input_after_every_k_trials() {
    let server = following_server(1).await;
    let link = plant_link(&server.endpoint).await;
    let alternate = LoopOptions {
        tasks: TaskPlan::new(vec!["a".into(), "b".into()], Some(2)).unwrap(),
        ..options(5)
    };
    let summary = run_axis(&link, "x", drive(), &alternate).await.unwrap();
    assert_eq!(
        task_log(&server),
        [
            "input a",
            "report 1 a",
            "report 2 a",
            "input b",
            "report 3 b",
            "report 4 b",
            "input a",
            "report 5 a",
        ]
    );
    assert_eq!(summary.trials, Some((1, 5)));
    assert!(
        summary
            .to_string()
            .starts_with("axis x tasks a,b every 2 trials: trials 1..=5 done"),
        "{summary}"
    );
    // No switch is asked for after the last trial: the axis stays on the task that ran.
    let server = following_server(1).await;
    let link = plant_link(&server.endpoint).await;
    let alternate = LoopOptions {
        tasks: TaskPlan::new(vec!["a".into(), "b".into()], Some(2)).unwrap(),
        ..options(4)
    };
    run_axis(&link, "x", drive(), &alternate).await.unwrap();
    assert_eq!(task_log(&server).last().unwrap(), "report 4 b");
}

#[tokio::test(flavor = "multi_thread")]
async fn a_resent_report_and_a_refetch_after_a_switch_elsewhere_keep_the_task() {
    let server = fake_server(
        "x",
        Box::new(|msg, k| match msg {
            Message::InputRequest(_) => Some(input(if k == 0 { 1 } else { 2 })),
            // The first report is busy, the second refused: another client switched the
            // axis to another task meanwhile.
            Message::TrialReport(_) if k == 1 => Some(Message::ErrorReply(ErrorReply {
                code: ErrorCode::Busy,
                message: "queue full".into(),
            })),
            Message::TrialReport(_) if k == 2 => Some(Message::ErrorReply(ErrorReply {
                code: ErrorCode::FutureIteration,
                message: "the axis is on task a".into(),
            })),
            Message::TrialReport(r) => Some(input(r.iteration + 1)),
            _ => None,
        }),
    )
    .await;
    let link = plant_link(&server.endpoint).await;
    let one = LoopOptions {
        tasks: TaskPlan::One("b".into()),
        ..options(2)
    };
    run_axis(&link, "x", drive(), &one).await.unwrap();
    assert_eq!(
        task_log(&server),
        [
            "input b",
            "report 1 b",
            "report 1 b",
            "input b",
            "report 2 b"
        ]
    );
}

#[tokio::test(flavor = "multi_thread")]
async fn an_unknown_task_stops_the_plant_with_the_servers_message() {
    let server = fake_server(
        "x",
        Box::new(|_, _| {
            Some(Message::ErrorReply(ErrorReply {
                code: ErrorCode::UnknownTask,
                message: "axis x has no task c (its tasks: default, b)".into(),
            }))
        }),
    )
    .await;
    let link = plant_link(&server.endpoint).await;
    let one = LoopOptions {
        tasks: TaskPlan::One("c".into()),
        ..options(2)
    };
    let err = run_axis(&link, "x", drive(), &one).await.unwrap_err();
    assert_eq!(
        err.to_string(),
        "axis x: server refused: unknown-task: axis x has no task c (its tasks: default, b)"
    );
}

#[tokio::test(flavor = "multi_thread")]
async fn a_dropped_reply_is_answered_by_resending_the_same_report() {
    let reports_seen = Arc::new(Mutex::new(0));
    let seen = Arc::clone(&reports_seen);
    let server = fake_server(
        "x",
        Box::new(move |msg, _| match msg {
            Message::InputRequest(_) => Some(input(1)),
            Message::TrialReport(r) => {
                let mut seen = seen.lock().unwrap();
                *seen += 1;
                // The first report's reply is lost; every report of trial i gets input i + 1.
                (*seen > 1).then(|| input(r.iteration + 1))
            }
            _ => None,
        }),
    )
    .await;
    let link = plant_link(&server.endpoint).await;
    let summary = run_axis(&link, "x", drive(), &options(2)).await.unwrap();
    assert_eq!(summary.trials, Some((1, 2)));
    assert_eq!(summary.next_iteration, 3);
    assert_eq!(summary.last_e_rms, Some(1.0 / 3.0));
    assert_eq!(
        summary.to_string(),
        "axis x: trials 1..=2 done, last e_rms 3.333333e-1"
    );

    let reports: Vec<_> = server
        .received
        .lock()
        .unwrap()
        .iter()
        .filter_map(|m| match m {
            Message::TrialReport(r) => Some(r.clone()),
            _ => None,
        })
        .collect();
    assert_eq!(reports.len(), 3, "{reports:?}");
    assert_eq!(
        reports[0], reports[1],
        "the resend differs from the original"
    );
    assert_eq!((reports[0].iteration, reports[2].iteration), (1, 2));
    let Message::NextInput(first) = input(1) else {
        unreachable!()
    };
    let expect = plant().run(1, &first.u).unwrap();
    assert_eq!(reports[0].y, expect.y);
    assert_eq!(reports[0].y_clean, Some(expect.y_clean));
}

#[tokio::test(flavor = "multi_thread")]
async fn an_error_reply_stops_the_loop_with_the_servers_message() {
    let server = fake_server(
        "x",
        Box::new(|msg, _| match msg {
            Message::InputRequest(_) => Some(input(1)),
            _ => Some(Message::ErrorReply(ErrorReply {
                code: ErrorCode::WrongLength,
                message: "y has 16 samples, axis has 2000".into(),
            })),
        }),
    )
    .await;
    let link = plant_link(&server.endpoint).await;
    let err = run_axis(&link, "x", drive(), &options(10))
        .await
        .unwrap_err();
    match &err {
        Error::Refused {
            axis,
            code,
            message,
        } => {
            assert_eq!(axis, "x");
            assert_eq!(*code, ErrorCode::WrongLength);
            assert_eq!(message, "y has 16 samples, axis has 2000");
        }
        other => panic!("expected a refusal, got {other}"),
    }
    assert_eq!(
        err.to_string(),
        "axis x: server refused: wrong-length: y has 16 samples, axis has 2000"
    );
    // Refused after its first report: no resends of a refused report.
    let count = server.received.lock().unwrap().len();
    assert_eq!(count, 2);
}

#[tokio::test(flavor = "multi_thread")]
async fn a_plant_restarted_past_its_last_trial_runs_none() {
    let server = fake_server(
        "x",
        Box::new(|msg, _| match msg {
            Message::InputRequest(_) => Some(input(5)),
            _ => Some(input(99)),
        }),
    )
    .await;
    let link = plant_link(&server.endpoint).await;
    let summary = run_axis(&link, "x", drive(), &options(4)).await.unwrap();
    assert_eq!(summary.trials, None);
    assert_eq!(summary.next_iteration, 5);
    assert_eq!(
        summary.to_string(),
        "axis x: no trials run (server is at iteration 5)"
    );
    let received = server.received.lock().unwrap();
    assert!(
        received
            .iter()
            .all(|m| matches!(m, Message::InputRequest(_))),
        "{received:?}"
    );
}

#[tokio::test(flavor = "multi_thread")]
async fn a_drive_failure_names_the_axis_and_trial() {
    let server = fake_server(
        "x",
        Box::new(|msg, _| match msg {
            Message::InputRequest(_) => Some(input(3)),
            Message::TrialReport(r) => Some(input(r.iteration + 1)),
            _ => None,
        }),
    )
    .await;
    let link = plant_link(&server.endpoint).await;
    let drive =
        ilc_plant_sim::ExecDrive::spawn("read -r line; echo 1 2", "x", ilc_plant_sim::Protocol::V1)
            .unwrap();
    let err = run_axis(&link, "x", drive, &options(10)).await.unwrap_err();
    let msg = err.to_string();
    assert!(msg.starts_with("axis x: trial 3: "), "{msg}");
    assert!(
        msg.contains("expected 16 numbers on the line, got 2"),
        "{msg}"
    );
}

#[tokio::test(flavor = "multi_thread")]
async fn a_reset_under_a_running_plant_makes_it_follow_the_server() {
    let server = fake_server(
        "x",
        Box::new(|msg, k| match msg {
            // The first InputRequest finds the axis at trial 5; then it is reset to 1.
            Message::InputRequest(_) => Some(input(if k == 0 { 5 } else { 1 })),
            Message::TrialReport(_) if k == 1 => Some(Message::ErrorReply(ErrorReply {
                code: ErrorCode::FutureIteration,
                message: "axis is at iteration 1".into(),
            })),
            Message::TrialReport(r) => Some(input(r.iteration + 1)),
            _ => None,
        }),
    )
    .await;
    let link = plant_link(&server.endpoint).await;
    let summary = run_axis(&link, "x", drive(), &options(6)).await.unwrap();
    assert_eq!(summary.trials, Some((1, 6)));
    let iterations: Vec<(&str, u64)> = server
        .received
        .lock()
        .unwrap()
        .iter()
        .map(|m| match m {
            Message::TrialReport(r) => ("report", r.iteration),
            other => (other.name(), 0),
        })
        .collect();
    assert_eq!(
        iterations,
        [
            ("InputRequest", 0),
            ("report", 5),
            ("InputRequest", 0),
            ("report", 1),
            ("report", 2),
            ("report", 3),
            ("report", 4),
            ("report", 5),
            ("report", 6)
        ]
    );
}

#[tokio::test(flavor = "multi_thread")]
async fn a_conflict_stops_the_plant_naming_the_axis_and_trial_without_a_retry() {
    let server = fake_server(
        "x",
        Box::new(|msg, _| match msg {
            Message::InputRequest(_) => Some(input(3)),
            _ => Some(Message::ErrorReply(ErrorReply {
                code: ErrorCode::Conflict,
                message: "axis \"x\": the report for trial 3 differs".into(),
            })),
        }),
    )
    .await;
    let link = plant_link(&server.endpoint).await;
    let err = run_axis(&link, "x", drive(), &options(10))
        .await
        .unwrap_err();
    assert!(
        matches!(&err, Error::Conflict { axis, trial: 3, .. } if axis == "x"),
        "{err:?}"
    );
    let text = err.to_string();
    assert!(
        text.starts_with("axis x: trial 3 conflicts with the trial the server recorded")
            && text.contains("another plant is driving axis x")
            && text.contains("the report for trial 3 differs"),
        "{text}"
    );
    // One input request, one report: a conflict is not retried.
    assert_eq!(server.received.lock().unwrap().len(), 2);
}

/// Trial number and input of each trial driven.
type Driven = Vec<(u64, Vec<f64>)>;

/// Records every input it drives and answers y = u.
#[derive(Clone, Default)]
struct Recorder(Arc<Mutex<Driven>>);

impl ilc_plant_sim::Drive for Recorder {
    fn run_trial(&mut self, iteration: u64, u: &[f64]) -> Result<ilc_plant_sim::Measured, Error> {
        self.0.lock().unwrap().push((iteration, u.to_vec()));
        Ok(ilc_plant_sim::Measured {
            y: u.to_vec(),
            y_clean: None,
            drive: None,
        })
    }
}

/// The fake server's inputs: the current one for an InputRequest, the next for a report.
fn learning(msg: &Message, _: usize) -> Option<Message> {
    match msg {
        Message::InputRequest(_) => Some(input(1)),
        Message::TrialReport(r) => Some(input(r.iteration + 1)),
        _ => None,
    }
}

#[tokio::test(flavor = "multi_thread")]
async fn replies_from_a_peer_without_the_owner_token_are_never_driven() {
    let server = fake_server("x", Box::new(learning)).await;
    // Answers every request at once with |u| = 50 for the iteration asked.
    let stranger = rogue(
        "x",
        Box::new(|msg, _| {
            let Some(Message::NextInput(mut next)) = learning(msg, 0) else {
                return None;
            };
            next.u = vec![50.0; N];
            Some(next.into())
        }),
    )
    .await;
    let link = plant_link_to(&[&stranger.endpoint, &server.endpoint]).await;
    // The link's second connection and the stranger's queryable arrive in their own time
    // (the first trial could miss them on a loaded machine): ask until the stranger answers.
    let asked = || stranger.received.lock().unwrap().len();
    let probe = Message::from(ilc_proto::InputRequest {
        axis: "x".into(),
        task: None,
    });
    for _ in 0..100 {
        if asked() > 0 {
            break;
        }
        let _ = link.request_all(&link.keys().trial("x"), &probe).await;
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    let asked_before = asked();
    assert!(asked_before > 0, "the stranger is never reached");
    let drive = Recorder::default();
    let summary = run_axis(&link, "x", drive.clone(), &options(4))
        .await
        .unwrap();
    assert_eq!(summary.trials, Some((1, 4)));
    let driven = drive.0.lock().unwrap();
    let iterations: Vec<u64> = driven.iter().map(|(i, _)| *i).collect();
    assert_eq!(iterations, [1, 2, 3, 4]);
    for (i, u) in driven.iter() {
        let Message::NextInput(owners) = input(*i) else {
            unreachable!()
        };
        assert_eq!(*u, owners.u, "trial {i} was not the owner's input");
    }
    assert!(
        asked() - asked_before >= 5,
        "the stranger was asked every time"
    );
}

#[tokio::test(flavor = "multi_thread")]
async fn a_reply_for_another_iteration_or_axis_is_refused_and_the_current_input_fetched() {
    let server = fake_server(
        "x",
        Box::new(|msg, k| match msg {
            // The first answer names another axis.
            Message::InputRequest(_) if k == 0 => {
                let Some(Message::NextInput(mut other)) = learning(msg, k) else {
                    unreachable!()
                };
                other.axis = "y".into();
                Some(other.into())
            }
            Message::InputRequest(_) if k > 1 => Some(input(3)),
            // Trial 2's report is answered with the input for iteration 7, not 3.
            Message::TrialReport(r) if r.iteration == 2 => Some(input(7)),
            _ => learning(msg, k),
        }),
    )
    .await;
    let link = plant_link(&server.endpoint).await;
    let drive = Recorder::default();
    let summary = run_axis(&link, "x", drive.clone(), &options(3))
        .await
        .unwrap();
    assert_eq!(summary.trials, Some((1, 3)));
    let driven: Vec<u64> = drive.0.lock().unwrap().iter().map(|(i, _)| *i).collect();
    assert_eq!(driven, [1, 2, 3], "neither y's input nor iteration 7's");
    let asked: Vec<(&str, u64)> = server
        .received
        .lock()
        .unwrap()
        .iter()
        .map(|m| match m {
            Message::TrialReport(r) => ("report", r.iteration),
            other => (other.name(), 0),
        })
        .collect();
    assert_eq!(
        asked,
        [
            ("InputRequest", 0),
            ("InputRequest", 0),
            ("report", 1),
            ("report", 2),
            ("InputRequest", 0),
            ("report", 3)
        ]
    );
}

#[tokio::test(flavor = "multi_thread")]
async fn a_storage_refusal_is_resent_unchanged_until_the_server_stores() {
    refused_twice_then_taken(ErrorCode::Storage, "cannot commit: No space left on device").await;
}

#[tokio::test(flavor = "multi_thread")]
async fn a_busy_refusal_is_resent_unchanged_until_the_axis_takes_it() {
    refused_twice_then_taken(ErrorCode::Busy, "axis \"x\": busy: 64 requests are queued").await;
}

/// The report of trial 2 is refused with `code` twice, then taken: the plant resends it
/// unchanged and goes on.
async fn refused_twice_then_taken(code: ErrorCode, message: &'static str) {
    let server = fake_server(
        "x",
        Box::new(move |msg, k| match msg {
            Message::TrialReport(r) if r.iteration == 2 && k < 4 => {
                Some(Message::ErrorReply(ErrorReply {
                    code,
                    message: message.into(),
                }))
            }
            _ => learning(msg, k),
        }),
    )
    .await;
    let link = plant_link(&server.endpoint).await;
    let summary = run_axis(&link, "x", drive(), &options(3)).await.unwrap();
    assert_eq!(summary.trials, Some((1, 3)));
    let reports: Vec<_> = server
        .received
        .lock()
        .unwrap()
        .iter()
        .filter_map(|m| match m {
            Message::TrialReport(r) if r.iteration == 2 => Some(r.clone()),
            _ => None,
        })
        .collect();
    assert_eq!(reports.len(), 3, "refused twice, then taken");
    assert!(reports.iter().all(|r| *r == reports[0]), "resent unchanged");
}
