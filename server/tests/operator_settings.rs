//! The operator's settings win, over the wire: `SetLimits` changes an axis's limits live and
//! stored, `RemoveAxis` takes an axis out with its runs kept. The server in-process on
//! loopback (scouting off, a free port).

mod common;

use std::path::Path;
use std::time::Duration;

use common::plant;
use ilc_core::Envelope;
use ilc_link::{Error as LinkError, Link, LinkConfig};
use ilc_proto::{
    AxisConfig, AxisStatus, ErrorCode, Guard, HistoryRequest, InputRequest, Limits, Message,
    NextInput, ReferenceSpec, RemoveAxis, RunsRequest, SetLimits, StageBounds, StatusRequest,
    StopRule, SweepEnd,
};
use ilc_server::{Server, ServerConfig};

fn axis_config(id: &str) -> AxisConfig {
    AxisConfig {
        id: id.into(),
        law: ilc_core::law::grammar::preset("mfiic").unwrap(),
        reference: ReferenceSpec::Chirp {
            amplitude: 3.0,
            f0: 0.0,
            f1: 20.0,
            n: 128,
            sample_period: 1e-3,
            sweep_end: SweepEnd::TrialEnd,
        },
        stages: StageBounds::default(),
        stop: StopRule::default(),
        limits: Limits {
            u_min: Some(-3.0),
            u_max: Some(3.0),
            ..Limits::default()
        },
        guard: Guard::default(),
        detector: None,
        units: None,
        input_units: None,
    }
}

fn server_config(dir: &Path) -> ServerConfig {
    let mut config = ServerConfig::embedded_default();
    config.link = LinkConfig::listener("tcp/127.0.0.1:0");
    config.state_dir = dir.to_path_buf();
    config
}

async fn client(server: &Server) -> Link {
    let mut config = LinkConfig::client(server.locators()[0].clone());
    config.timeout = Duration::from_secs(10);
    Link::open(config).await.unwrap()
}

async fn ask(link: &Link, key: &str, msg: Message) -> Result<Message, LinkError> {
    link.request(key, &msg).await
}

async fn input(link: &Link, axis: &str) -> NextInput {
    let msg = InputRequest {
        axis: axis.into(),
        task: None,
    }
    .into();
    match ask(link, &link.keys().trial(axis), msg).await.unwrap() {
        Message::NextInput(n) => n,
        other => panic!("expected NextInput, got {other:?}"),
    }
}

async fn status(link: &Link, axis: &str) -> Result<AxisStatus, LinkError> {
    let msg = StatusRequest {
        axis: Some(axis.into()),
    };
    ask(link, &link.keys().status(axis), msg.into())
        .await
        .map(|m| match m {
            Message::AxisStatus(s) => s,
            other => panic!("expected AxisStatus, got {other:?}"),
        })
}

fn refused<T: std::fmt::Debug>(result: Result<T, LinkError>) -> (ErrorCode, String) {
    match result {
        Err(LinkError::Refused { code, message, .. }) => (code, message),
        other => panic!("expected a refusal, got {other:?}"),
    }
}

#[tokio::test(flavor = "multi_thread")]
async fn limits_set_live_take_effect_at_once_and_are_stored() {
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(server_config(dir.path())).await.unwrap();
    let link = client(&server).await;
    let admin = link.keys().admin();
    ask(&link, &admin, axis_config("x").into()).await.unwrap();
    let first = input(&link, "x").await;
    assert!(first.u.iter().any(|v| v.abs() > 2.0));

    let bad = SetLimits {
        axis: "x".into(),
        limits: Limits::default(),
        guard: Guard {
            gain_drop: Some(1.0),
            ..Guard::default()
        },
    };
    let (code, message) = refused(ask(&link, &admin, bad.into()).await);
    assert_eq!(code, ErrorCode::InvalidConfig);
    assert!(message.contains("gain_drop"), "{message}");
    assert_eq!(
        input(&link, "x").await,
        first,
        "a refusal changed the input"
    );
    let unknown = SetLimits {
        axis: "nope".into(),
        limits: Limits::default(),
        guard: Guard::default(),
    };
    let (code, _) = refused(ask(&link, &admin, unknown.into()).await);
    assert_eq!(code, ErrorCode::UnknownAxis);

    let tight = Limits {
        u_min: Some(-1.0),
        u_max: Some(1.0),
        max_change_rms: Some(0.1),
        ..Limits::default()
    };
    let set = SetLimits {
        axis: "x".into(),
        limits: tight,
        guard: Guard::default(),
    };
    match ask(&link, &admin, set.into()).await.unwrap() {
        Message::AxisStatus(s) => assert_eq!(s.limits, tight),
        other => panic!("expected AxisStatus, got {other:?}"),
    }
    let envelope = Envelope::new(&tight).unwrap();
    let now = input(&link, "x").await;
    assert_eq!(envelope.check(&now.u, None), Ok(()));
    // A forged report cannot take it past them either.
    let mut forged = plant(&now);
    forged.y.iter_mut().for_each(|y| *y *= 1e-3);
    let next = match ask(&link, &link.keys().trial("x"), forged.into())
        .await
        .unwrap()
    {
        Message::NextInput(n) => n,
        other => panic!("expected NextInput, got {other:?}"),
    };
    assert_eq!(envelope.check(&next.u, Some(&now.u)), Ok(()));
    link.close().await.unwrap();
    server.shutdown().await.unwrap();

    // Stored: a restart with no file serves them.
    let server = Server::start(server_config(dir.path())).await.unwrap();
    let link = client(&server).await;
    assert_eq!(status(&link, "x").await.unwrap().limits, tight);
    assert_eq!(input(&link, "x").await, next);
    link.close().await.unwrap();
    server.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread")]
async fn a_removed_axis_leaves_its_runs_readable() {
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(server_config(dir.path())).await.unwrap();
    let link = client(&server).await;
    let admin = link.keys().admin();
    ask(&link, &admin, axis_config("x").into()).await.unwrap();
    let mut u = input(&link, "x").await;
    for _ in 0..3 {
        u = match ask(&link, &link.keys().trial("x"), plant(&u).into())
            .await
            .unwrap()
        {
            Message::NextInput(n) => n,
            other => panic!("expected NextInput, got {other:?}"),
        };
    }
    let remove = || RemoveAxis { axis: "x".into() }.into();
    let (code, _) = refused(
        ask(
            &link,
            &admin,
            RemoveAxis {
                axis: "nope".into(),
            }
            .into(),
        )
        .await,
    );
    assert_eq!(code, ErrorCode::UnknownAxis);

    // Refused while a plant is online, and nothing changes.
    let token = link
        .session()
        .liveliness()
        .declare_token(link.keys().plant_token("x"))
        .await
        .unwrap();
    for _ in 0..200 {
        if status(&link, "x").await.unwrap().plant_online {
            break;
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    let (code, message) = refused(ask(&link, &admin, remove()).await);
    assert_eq!(code, ErrorCode::AxisInUse);
    assert!(
        message.contains("\"x\"") && message.contains("plant"),
        "{message}"
    );
    assert_eq!(input(&link, "x").await, u);
    token.undeclare().await.unwrap();
    for _ in 0..200 {
        if !status(&link, "x").await.unwrap().plant_online {
            break;
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }

    let runs = match ask(&link, &admin, remove()).await.unwrap() {
        Message::Runs(r) => r.runs,
        other => panic!("expected Runs, got {other:?}"),
    };
    assert_eq!(runs.len(), 1);
    assert_eq!((runs[0].run, runs[0].trials), (1, 3));
    assert!(runs[0].archived_unix_ms.is_some());
    let (code, _) = refused(status(&link, "x").await);
    assert_eq!(code, ErrorCode::UnknownAxis);
    let history = HistoryRequest {
        axis: "x".into(),
        from: 1,
        to: None,
        run: Some(1),
    };
    let key = link.keys().history("x");
    match ask(&link, &key, history.clone().into()).await.unwrap() {
        Message::History(h) => assert_eq!(h.records.len(), 3),
        other => panic!("expected History, got {other:?}"),
    }
    link.close().await.unwrap();
    server.shutdown().await.unwrap();

    // Gone from the store, runs still there; created again, it starts in run 2.
    let server = Server::start(server_config(dir.path())).await.unwrap();
    let link = client(&server).await;
    let admin = link.keys().admin();
    assert!(server.axes().is_empty());
    match ask(&link, &key, RunsRequest { axis: "x".into() }.into())
        .await
        .unwrap()
    {
        Message::Runs(r) => assert_eq!(r.runs, runs),
        other => panic!("expected Runs, got {other:?}"),
    }
    match ask(&link, &admin, axis_config("x").into()).await.unwrap() {
        Message::AxisStatus(s) => assert_eq!(s.run, 2),
        other => panic!("expected AxisStatus, got {other:?}"),
    }
    match ask(&link, &key, history.into()).await.unwrap() {
        Message::History(h) => assert_eq!(h.records.len(), 3),
        other => panic!("expected History, got {other:?}"),
    }
    link.close().await.unwrap();
    server.shutdown().await.unwrap();
}

/// A metrics address the server cannot have stops it at start-up, naming the setting, before
/// it opens its session: nothing is served without the endpoint the operator asked for.
#[tokio::test(flavor = "multi_thread")]
async fn a_metrics_address_already_taken_stops_the_start_naming_it() {
    let dir = tempfile::tempdir().unwrap();
    let taken = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = taken.local_addr().unwrap();
    let mut config = server_config(dir.path());
    config.metrics_listen = Some(addr);
    let err = match Server::start(config).await {
        Ok(_) => panic!("started with its metrics address taken"),
        Err(e) => ilc_server::chain(&e),
    };
    assert!(
        err.contains("metrics_listen") && err.contains(&addr.to_string()),
        "{err}"
    );
}
