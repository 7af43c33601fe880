//! The server in-process on loopback (scouting off, a free port), driven through ilc-link.

mod common;

use std::path::Path;
use std::time::Duration;

use common::{history_iterations, plant};
use ilc_link::{Error as LinkError, Link, LinkConfig};
use ilc_proto::{
    codec, AxisConfig, ErrorCode, InputRequest, Message, NextInput, ReferenceSpec, ResetAxis,
    StageBounds, StatusRequest, StopRule, SweepEnd, MAX_MESSAGE_BYTES,
};
use ilc_server::{Server, ServerConfig};

fn axis_config(id: &str) -> AxisConfig {
    AxisConfig {
        id: id.into(),
        law: ilc_core::law::grammar::preset("ag-mfiic").unwrap(),
        reference: ReferenceSpec::Chirp {
            amplitude: 1.0,
            f0: 0.0,
            f1: 50.0,
            n: 256,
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

fn server_config(dir: &Path, axes: Vec<AxisConfig>) -> ServerConfig {
    let mut config = ServerConfig::embedded_default();
    config.link = LinkConfig::listener("tcp/127.0.0.1:0");
    config.state_dir = dir.to_path_buf();
    config.axes = axes;
    config
}

async fn client(server: &Server) -> Link {
    let mut config = LinkConfig::client(server.locators()[0].clone());
    config.timeout = Duration::from_secs(5);
    Link::open(config).await.unwrap()
}

async fn next_input(link: &Link, key: &str, msg: Message) -> NextInput {
    match link.request(key, &msg).await.unwrap() {
        Message::NextInput(n) => n,
        other => panic!("expected NextInput, got {other:?}"),
    }
}

async fn status(link: &Link, axis: &str) -> ilc_proto::AxisStatus {
    let msg = StatusRequest {
        axis: Some(axis.into()),
    };
    match link
        .request(&link.keys().status(axis), &msg.into())
        .await
        .unwrap()
    {
        Message::AxisStatus(s) => s,
        other => panic!("expected AxisStatus, got {other:?}"),
    }
}

fn refused(result: Result<Message, LinkError>) -> ErrorCode {
    match result {
        Err(LinkError::Refused { code, .. }) => code,
        other => panic!("expected a refusal, got {other:?}"),
    }
}

#[tokio::test(flavor = "multi_thread")]
async fn restarted_server_continues_from_stored_state() {
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(server_config(dir.path(), vec![axis_config("x")]))
        .await
        .unwrap();
    let link = client(&server).await;
    let key = link.keys().trial("x");
    let progress = link
        .session()
        .declare_subscriber(link.keys().progress("x"))
        .await
        .unwrap();

    let mut input = next_input(
        &link,
        &key,
        InputRequest {
            axis: "x".into(),
            task: None,
        }
        .into(),
    )
    .await;
    assert_eq!(input.iteration, 1);
    let mut last_report = None;
    for i in 1..=3 {
        let report = plant(&input);
        input = next_input(&link, &key, report.clone().into()).await;
        assert_eq!(input.iteration, i + 1);
        last_report = Some(report);
    }
    // The plant missed the reply and sends trial 3 again: same answer, no second update.
    let again = next_input(&link, &key, last_report.unwrap().into()).await;
    assert_eq!(again, input);
    let s = status(&link, "x").await;
    assert_eq!((s.iteration, s.trials_done), (3, 3));
    // The store's file and its disk, as the server measured them at start-up.
    let (store, free) = (s.store_bytes.unwrap(), s.disk_free_bytes.unwrap());
    assert!(store > 0 && free > 0, "{store} {free}");

    let sample = tokio::time::timeout(Duration::from_secs(5), progress.recv_async())
        .await
        .expect("no progress published")
        .unwrap();
    match codec::decode(&sample.payload().to_bytes()).unwrap() {
        Message::Progress(p) => assert_eq!((p.axis.as_str(), p.record.iteration), ("x", 1)),
        other => panic!("expected Progress, got {other:?}"),
    }
    drop(progress);
    link.close().await.unwrap();
    server.shutdown().await.unwrap();

    let server = Server::start(server_config(dir.path(), vec![axis_config("x")]))
        .await
        .unwrap();
    let link = client(&server).await;
    let resumed = next_input(
        &link,
        &key,
        InputRequest {
            axis: "x".into(),
            task: None,
        }
        .into(),
    )
    .await;
    assert_eq!(resumed, input);
    assert_eq!(status(&link, "x").await.iteration, 3);
    assert_eq!(history_iterations(&link, "x").await, [1, 2, 3]);
    let next = next_input(&link, &key, plant(&resumed).into()).await;
    assert_eq!(next.iteration, 5);
    link.close().await.unwrap();
    server.shutdown().await.unwrap();
}

async fn raw(link: &Link, key: &str, payload: Vec<u8>) -> Message {
    let replies = link.session().get(key).payload(payload).await.unwrap();
    let reply = tokio::time::timeout(Duration::from_secs(10), replies.recv_async())
        .await
        .expect("no reply")
        .unwrap();
    codec::decode(&reply.result().unwrap().payload().to_bytes()).unwrap()
}

fn code(msg: Message) -> ErrorCode {
    match msg {
        Message::ErrorReply(e) => e.code,
        other => panic!("expected ErrorReply, got {other:?}"),
    }
}

#[tokio::test(flavor = "multi_thread")]
async fn bad_payloads_get_error_replies_and_the_server_keeps_serving() {
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(server_config(dir.path(), vec![axis_config("x")]))
        .await
        .unwrap();
    let link = client(&server).await;
    let key = link.keys().trial("x");

    assert_eq!(
        code(raw(&link, &key, b"garbage".to_vec()).await),
        ErrorCode::Malformed
    );
    let mut truncated = codec::encode(
        &InputRequest {
            axis: "x".into(),
            task: None,
        }
        .into(),
    )
    .unwrap();
    truncated.pop();
    assert_eq!(
        code(raw(&link, &key, truncated).await),
        ErrorCode::Malformed
    );
    let oversize = vec![0u8; MAX_MESSAGE_BYTES + 1];
    assert_eq!(code(raw(&link, &key, oversize).await), ErrorCode::Oversize);

    let input = next_input(
        &link,
        &key,
        InputRequest {
            axis: "x".into(),
            task: None,
        }
        .into(),
    )
    .await;
    let mut future = plant(&input);
    future.iteration = 9;
    assert_eq!(
        refused(link.request(&key, &future.into()).await),
        ErrorCode::FutureIteration
    );
    let mut nan = plant(&input);
    nan.y[0] = f64::NAN;
    assert_eq!(
        refused(link.request(&key, &nan.into()).await),
        ErrorCode::NonFinite
    );
    let unknown = InputRequest {
        axis: "nope".into(),
        task: None,
    };
    assert_eq!(
        refused(
            link.request(&link.keys().trial("nope"), &unknown.into())
                .await
        ),
        ErrorCode::UnknownAxis
    );
    let misrouted = InputRequest {
        axis: "x".into(),
        task: None,
    };
    assert_eq!(
        refused(
            link.request(&link.keys().export("x"), &misrouted.into())
                .await
        ),
        ErrorCode::UnexpectedMessage
    );
    // None of that changed the axis.
    let s = status(&link, "x").await;
    assert_eq!(s.iteration, 0);
    let next = next_input(&link, &key, plant(&input).into()).await;
    assert_eq!(next.iteration, 2);
    link.close().await.unwrap();
    server.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread")]
async fn axes_are_created_listed_and_reset_at_run_time() {
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(server_config(dir.path(), vec![]))
        .await
        .unwrap();
    let link = client(&server).await;
    let admin = link.keys().admin();
    for id in ["a", "b"] {
        match link.request(&admin, &axis_config(id).into()).await.unwrap() {
            Message::AxisStatus(s) => assert_eq!((s.id.as_str(), s.iteration), (id, 0)),
            other => panic!("expected AxisStatus, got {other:?}"),
        }
    }
    assert_eq!(
        refused(link.request(&admin, &axis_config("a").into()).await),
        ErrorCode::AxisExists
    );
    let key = link.keys().trial("a");
    let input = next_input(
        &link,
        &key,
        InputRequest {
            axis: "a".into(),
            task: None,
        }
        .into(),
    )
    .await;
    next_input(&link, &key, plant(&input).into()).await;

    let all = link
        .request_all(
            &link.keys().status_all(),
            &StatusRequest { axis: None }.into(),
        )
        .await
        .unwrap();
    let mut seen: Vec<(String, u64)> = all
        .into_iter()
        .map(|m| match m {
            Message::AxisStatus(s) => (s.id, s.iteration),
            other => panic!("expected AxisStatus, got {other:?}"),
        })
        .collect();
    seen.sort();
    assert_eq!(seen, [("a".to_string(), 1), ("b".to_string(), 0)]);

    match link
        .request(&admin, &ResetAxis { axis: "a".into() }.into())
        .await
        .unwrap()
    {
        Message::AxisStatus(s) => assert_eq!(s.iteration, 0),
        other => panic!("expected AxisStatus, got {other:?}"),
    }
    let fresh = next_input(
        &link,
        &key,
        InputRequest {
            axis: "a".into(),
            task: None,
        }
        .into(),
    )
    .await;
    assert_eq!(fresh, input);
    link.close().await.unwrap();
    server.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread")]
async fn status_follows_the_plant_token() {
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(server_config(dir.path(), vec![axis_config("x")]))
        .await
        .unwrap();
    let link = client(&server).await;
    assert!(!status(&link, "x").await.plant_online);

    let token = link
        .session()
        .liveliness()
        .declare_token(link.keys().plant_token("x"))
        .await
        .unwrap();
    wait_for(|| async { status(&link, "x").await.plant_online }).await;
    token.undeclare().await.unwrap();
    wait_for(|| async { !status(&link, "x").await.plant_online }).await;
    assert!(status(&link, "x").await.last_seen_unix_ms.is_some());
    link.close().await.unwrap();
    server.shutdown().await.unwrap();
}

/// Polls `check` until it holds; gives up (failing) after a generous bound.
async fn wait_for<F, Fut>(check: F)
where
    F: Fn() -> Fut,
    Fut: std::future::Future<Output = bool>,
{
    for _ in 0..200 {
        if check().await {
            return;
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    panic!("condition never held");
}
