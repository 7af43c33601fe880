//! Nothing is taken twice or silently: a second plant's report for a recorded trial is
//! refused as a conflict and changes nothing but the count; a failed trial is recorded and not
//! learned; every accepted trial's signals are kept (unless `keep_signals` is off) and served.

mod common;

use std::path::Path;
use std::time::Duration;

use common::plant;
use ilc_link::{Error as LinkError, Link, LinkConfig};
use ilc_proto::codec::{self, decode_value};
use ilc_proto::{
    AxisConfig, AxisEvent, DriveReport, ErrorCode, EventNotice, ExportRequest, HistoryRequest,
    InputRequest, Message, NextInput, ReferenceSpec, ResetAxis, Signals, SignalsRequest,
    StageBounds, StatusRequest, StopRule, SweepEnd, TrialOutcome, TrialReport,
};
use ilc_server::axis::AxisRecord;
use ilc_server::store::Store;
use ilc_server::{Server, ServerConfig};

const N: usize = 128;

fn axis_config(id: &str) -> AxisConfig {
    AxisConfig {
        id: id.into(),
        law: ilc_core::law::grammar::preset("ag-mfiic").unwrap(),
        reference: ReferenceSpec::Chirp {
            amplitude: 1.0,
            f0: 0.0,
            f1: 50.0,
            n: N,
            sample_period: 1e-3,
            sweep_end: SweepEnd::TrialEnd,
        },
        stages: StageBounds::default(),
        stop: StopRule::default(),
        limits: Default::default(),
        guard: Default::default(),
        detector: None,
        units: None,
        input_units: None,
    }
}

fn server_config(dir: &Path) -> ServerConfig {
    let mut config = ServerConfig::embedded_default();
    config.link = LinkConfig::listener("tcp/127.0.0.1:0");
    config.state_dir = dir.to_path_buf();
    config.axes = vec![axis_config("c")];
    config
}

async fn start(config: ServerConfig) -> (Server, Link) {
    let server = Server::start(config).await.unwrap();
    let mut link_config = LinkConfig::client(server.locators()[0].clone());
    link_config.timeout = Duration::from_secs(5);
    let link = Link::open(link_config).await.unwrap();
    (server, link)
}

async fn stop(server: Server, link: Link) {
    link.close().await.unwrap();
    server.shutdown().await.unwrap();
}

async fn send(link: &Link, msg: Message) -> NextInput {
    match link.request(&link.keys().trial("c"), &msg).await {
        Ok(Message::NextInput(n)) => n,
        other => panic!("expected NextInput, got {other:?}"),
    }
}

/// The refusal's code and message.
async fn refusal(link: &Link, key: &str, msg: Message) -> (ErrorCode, String) {
    match link.request(key, &msg).await {
        Err(LinkError::Refused { code, message }) => (code, message),
        other => panic!("expected a refusal, got {other:?}"),
    }
}

/// The History reply, encoded: the history as the wire carries it, byte for byte.
async fn history_bytes(link: &Link) -> Vec<u8> {
    let request = HistoryRequest {
        axis: "c".into(),
        from: 1,
        to: None,
        run: None,
    };
    let reply = link
        .request(&link.keys().history("c"), &request.into())
        .await
        .unwrap();
    assert!(matches!(reply, Message::History(_)), "{reply:?}");
    codec::encode(&reply).unwrap()
}

async fn conflicts(link: &Link) -> u64 {
    let request = StatusRequest {
        axis: Some("c".into()),
    };
    match link
        .request(&link.keys().status("c"), &request.into())
        .await
    {
        Ok(Message::AxisStatus(s)) => s.conflicts,
        other => panic!("expected AxisStatus, got {other:?}"),
    }
}

async fn signals(link: &Link, run: Option<u64>, iteration: u64) -> Result<Signals, LinkError> {
    let request = SignalsRequest {
        axis: "c".into(),
        run,
        iteration,
    };
    link.request(&link.keys().history("c"), &request.into())
        .await
        .map(|m| Signals::try_from(m).unwrap())
}

/// The stored axis record and law state, read from the closed store.
fn stored(dir: &Path) -> (AxisRecord, Vec<u8>) {
    let store = Store::open(dir).unwrap();
    let stored = store.axis("c").unwrap().unwrap();
    (decode_value(&stored.record).unwrap(), stored.law)
}

/// The plant's report with one sample moved: what a second plant on the axis would send.
fn another_plants(report: &TrialReport) -> TrialReport {
    let mut other = report.clone();
    other.y[7] += 0.25;
    other
}

#[tokio::test(flavor = "multi_thread")]
async fn a_conflicting_report_is_refused_changes_nothing_and_its_count_survives_a_restart() {
    let dir = tempfile::tempdir().unwrap();
    let (server, link) = start(server_config(dir.path())).await;
    let mut input = send(
        &link,
        InputRequest {
            axis: "c".into(),
            task: None,
        }
        .into(),
    )
    .await;
    let mut reports = Vec::new();
    for _ in 0..3 {
        let report = plant(&input);
        input = send(&link, report.clone().into()).await;
        reports.push(report);
    }
    assert_eq!(input.iteration, 4);
    stop(server, link).await;
    let (record_before, law_before) = stored(dir.path());

    let (server, link) = start(server_config(dir.path())).await;
    let history_before = history_bytes(&link).await;
    let notices = link
        .session()
        .declare_subscriber(link.keys().progress("c"))
        .await
        .unwrap();
    // The last trial (its hash is in memory) and an older one (read from the store).
    for (k, trial) in [(2, 3), (0, 1)] {
        let (code, message) = refusal(
            &link,
            &link.keys().trial("c"),
            another_plants(&reports[k]).into(),
        )
        .await;
        assert_eq!(code, ErrorCode::Conflict);
        assert!(
            message.contains("axis \"c\"") && message.contains(&format!("trial {trial} ")),
            "{message}"
        );
    }
    // The first plant's resends are still answered with the current input, unchanged.
    for report in [&reports[2], &reports[0]] {
        assert_eq!(send(&link, report.clone().into()).await, input);
    }
    assert_eq!(history_bytes(&link).await, history_before);
    let export = ExportRequest {
        axis: "c".into(),
        task: None,
    };
    match link.request(&link.keys().export("c"), &export.into()).await {
        Ok(Message::NextInput(current)) => assert_eq!(current, input),
        other => panic!("expected NextInput, got {other:?}"),
    }
    assert_eq!(conflicts(&link).await, 2);
    for (trial, count) in [(3, 1), (1, 2)] {
        let sample = tokio::time::timeout(Duration::from_secs(5), notices.recv_async())
            .await
            .expect("no conflict notice")
            .unwrap();
        match codec::decode(&sample.payload().to_bytes()).unwrap() {
            Message::EventNotice(EventNotice {
                event:
                    AxisEvent::Conflict {
                        trial: t,
                        conflicts,
                        ..
                    },
                ..
            }) => assert_eq!((t, conflicts), (trial, count)),
            other => panic!("expected a conflict notice, got {other:?}"),
        }
    }
    drop(notices);
    stop(server, link).await;

    // The law's state and the current input bit for bit; the statistics but for the count.
    let (record_after, law_after) = stored(dir.path());
    assert_eq!(law_after, law_before);
    assert_eq!(record_after.current, record_before.current);
    assert_eq!(record_after.stats.conflicts, 2);
    let mut stats = record_after.stats.clone();
    stats.conflicts = 0;
    assert_eq!(stats, record_before.stats);

    let (server, link) = start(server_config(dir.path())).await;
    assert_eq!(
        conflicts(&link).await,
        2,
        "the count did not survive a restart"
    );
    assert_eq!(history_bytes(&link).await, history_before);
    stop(server, link).await;
}

#[tokio::test(flavor = "multi_thread")]
async fn a_failed_trial_is_recorded_with_its_status_and_its_input_comes_back_for_the_next() {
    let dir = tempfile::tempdir().unwrap();
    let (server, link) = start(server_config(dir.path())).await;
    let first = send(
        &link,
        InputRequest {
            axis: "c".into(),
            task: None,
        }
        .into(),
    )
    .await;
    let drive = DriveReport {
        status: 0x8001,
        failed: true,
        started_unix_ns: Some(1_797_000_000_000_000_000),
        timestamps: Some((0..N).map(|k| k as f64 * 1e-3).collect()),
        message: "e-stop".into(),
    };
    let failed = TrialReport {
        drive: Some(drive.clone()),
        ..plant(&first)
    };
    let second = send(&link, failed.clone().into()).await;
    assert_eq!((second.iteration, &second.u), (2, &first.u));
    // A bad drive report is refused and changes nothing.
    let mut bad = plant(&second);
    bad.drive = Some(DriveReport {
        timestamps: Some(vec![0.0; N - 1]),
        ..DriveReport::default()
    });
    let history = history_bytes(&link).await;
    let (code, message) = refusal(&link, &link.keys().trial("c"), bad.into()).await;
    assert_eq!(code, ErrorCode::WrongLength, "{message}");
    assert!(
        message.contains("127 timestamps for 128 samples"),
        "{message}"
    );
    assert_eq!(history_bytes(&link).await, history);
    let third = send(&link, plant(&second).into()).await;
    assert_eq!(third.iteration, 3);

    let request = HistoryRequest {
        axis: "c".into(),
        from: 1,
        to: None,
        run: None,
    };
    let Ok(Message::History(h)) = link
        .request(&link.keys().history("c"), &request.into())
        .await
    else {
        panic!("no history")
    };
    let outcomes: Vec<_> = h
        .records
        .iter()
        .map(|r| (r.iteration, r.outcome, r.drive_status))
        .collect();
    assert_eq!(
        outcomes,
        [
            (1, TrialOutcome::Failed, Some(0x8001)),
            (2, TrialOutcome::Learned, None)
        ]
    );

    // Each trial's signals: the input it was driven with, its y, its drive report, and the
    // axis's reference.
    let r = ilc_core::reference::samples(&axis_config("c").reference).unwrap();
    let s1 = signals(&link, None, 1).await.unwrap();
    assert_eq!(
        s1,
        Signals {
            axis: "c".into(),
            run: 1,
            iteration: 1,
            sample_period: 1e-3,
            reference: r.clone(),
            u: first.u.clone(),
            y: failed.y.clone(),
            drive: Some(drive),
        }
    );
    let s2 = signals(&link, Some(1), 2).await.unwrap();
    assert_eq!(
        (s2.u, s2.y, s2.drive),
        (second.u.clone(), plant(&second).y, None)
    );
    for (run, iteration, code, says) in [
        (None, 3, ErrorCode::NoSignals, "no such trial was recorded"),
        (
            Some(1),
            0,
            ErrorCode::NoSignals,
            "no such trial was recorded",
        ),
        (Some(5), 1, ErrorCode::UnknownRun, "no run 5"),
    ] {
        let request = SignalsRequest {
            axis: "c".into(),
            run,
            iteration,
        };
        let (got, message) = refusal(&link, &link.keys().history("c"), request.into()).await;
        assert_eq!(got, code, "{message}");
        assert!(message.contains(says), "{message}");
    }

    // A reset keeps the old run's signals; the new run has none yet.
    let reset = ResetAxis { axis: "c".into() };
    link.request(&link.keys().admin(), &reset.into())
        .await
        .unwrap();
    assert_eq!(signals(&link, Some(1), 1).await.unwrap(), s1);
    let request = SignalsRequest {
        axis: "c".into(),
        run: None,
        iteration: 1,
    };
    let (code, message) = refusal(&link, &link.keys().history("c"), request.into()).await;
    assert_eq!(code, ErrorCode::NoSignals);
    assert!(message.contains("of run 2"), "{message}");
    stop(server, link).await;
}

#[tokio::test(flavor = "multi_thread")]
async fn without_keep_signals_none_are_stored_and_a_request_names_the_setting() {
    let dir = tempfile::tempdir().unwrap();
    let mut config = server_config(dir.path());
    config.keep_signals = false;
    let (server, link) = start(config).await;
    let first = send(
        &link,
        InputRequest {
            axis: "c".into(),
            task: None,
        }
        .into(),
    )
    .await;
    assert_eq!(send(&link, plant(&first).into()).await.iteration, 2);
    let request = SignalsRequest {
        axis: "c".into(),
        run: None,
        iteration: 1,
    };
    let (code, message) = refusal(&link, &link.keys().history("c"), request.into()).await;
    assert_eq!(code, ErrorCode::NoSignals);
    assert!(message.contains("keep_signals = false"), "{message}");
    stop(server, link).await;
    let store = Store::open(dir.path()).unwrap();
    assert_eq!(store.history("c", 1, 1, None).unwrap().len(), 1);
    assert_eq!(store.signals("c", 1, 1).unwrap(), None);
    drop(store);

    // Kept again from now on: the trial recorded meanwhile has none, and says so.
    let (server, link) = start(server_config(dir.path())).await;
    let request = SignalsRequest {
        axis: "c".into(),
        run: None,
        iteration: 1,
    };
    let (code, message) = refusal(&link, &link.keys().history("c"), request.into()).await;
    assert_eq!(code, ErrorCode::NoSignals);
    assert!(message.contains("recorded without them"), "{message}");
    stop(server, link).await;
}
