//! Several servers in-process on one namespace behind a router session: each serves the axes
//! it owns, leaves the others alone and names their owner; a CreateAxis goes to one server.

use std::time::Duration;

use ilc_link::{Error as LinkError, Link, LinkConfig, Mode};
use ilc_proto::{
    AxisConfig, AxisStatus, ErrorCode, HoldAxis, Message, ReferenceSpec, StageBounds,
    StatusRequest, StopRule, SweepEnd, TrialReport,
};
use ilc_server::{Server, ServerConfig};

fn axis_config(id: &str) -> AxisConfig {
    AxisConfig {
        id: id.into(),
        law: ilc_core::law::grammar::preset("mfiic").unwrap(),
        reference: ReferenceSpec::Chirp {
            amplitude: 1.0,
            f0: 0.0,
            f1: 50.0,
            n: 64,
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

async fn router() -> Link {
    let config = LinkConfig {
        mode: Mode::Router,
        ..LinkConfig::listener("tcp/127.0.0.1:0")
    };
    Link::open(config).await.unwrap()
}

fn behind(router: &Link) -> LinkConfig {
    LinkConfig {
        timeout: Duration::from_secs(3),
        ..LinkConfig::client(router.locators()[0].clone())
    }
}

fn config(router: &Link, name: &str, dir: &tempfile::TempDir, axes: &[&str]) -> ServerConfig {
    let mut config = ServerConfig::embedded_default();
    config.name = name.into();
    config.link = behind(router);
    config.state_dir = dir.path().to_path_buf();
    config.axes = axes.iter().map(|id| axis_config(id)).collect();
    config
}

async fn statuses(client: &Link) -> Vec<AxisStatus> {
    let msg = Message::from(StatusRequest::default());
    let replies = client
        .request_all(&client.keys().status_all(), &msg)
        .await
        .unwrap();
    let mut all: Vec<AxisStatus> = replies
        .into_iter()
        .map(|m| AxisStatus::try_from(m).unwrap())
        .collect();
    all.sort_by(|a, b| a.id.cmp(&b.id));
    all
}

#[tokio::test(flavor = "multi_thread")]
async fn a_server_leaves_an_owned_axis_to_its_owner_and_says_nothing_about_it() {
    let r = router().await;
    let (da, db) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let a = Server::start(config(&r, "a", &da, &["x"])).await.unwrap();
    let b = Server::start(config(&r, "b", &db, &["x", "y"]))
        .await
        .unwrap();
    assert_eq!(a.axes(), ["x"]);
    assert_eq!(b.axes(), ["y"]);
    assert_eq!(b.refused(), [("x".to_string(), "a".to_string())]);
    assert!(a.refused().is_empty());

    let client = Link::open(behind(&r)).await.unwrap();
    let ids: Vec<String> = statuses(&client).await.into_iter().map(|s| s.id).collect();
    assert_eq!(ids, ["x", "y"], "each axis answered once");
    // A plant's and an operator's requests on x get a's answer alone, never b's unknown-axis.
    for _ in 0..5 {
        let next = client
            .request(
                &client.keys().trial("x"),
                &Message::InputRequest(ilc_proto::InputRequest {
                    axis: "x".into(),
                    task: None,
                }),
            )
            .await
            .unwrap();
        assert!(matches!(next, Message::NextInput(n) if n.iteration == 1));
    }
    let hold = HoldAxis { axis: "x".into() };
    let held = client
        .request(&client.keys().admin(), &Message::from(hold))
        .await
        .unwrap();
    assert!(matches!(held, Message::AxisStatus(s) if s.held.is_some()));
    // Nobody's axis: every server says so.
    let unknown = client
        .request(
            &client.keys().status("nobody"),
            &Message::from(StatusRequest::default()),
        )
        .await
        .unwrap_err();
    assert!(
        matches!(
            unknown,
            LinkError::Refused {
                code: ErrorCode::UnknownAxis,
                ..
            }
        ),
        "{unknown}"
    );

    // CreateAxis: to the server named, else to the first name; never to two.
    let create = |id: &str| Message::CreateAxis(axis_config(id));
    let z = client
        .request(&client.keys().admin(), &create("z"))
        .await
        .unwrap();
    assert!(matches!(z, Message::AxisStatus(s) if s.id == "z"));
    let w = client
        .request(&client.keys().admin_for("b"), &create("w"))
        .await
        .unwrap();
    assert!(matches!(w, Message::AxisStatus(s) if s.id == "w"));
    assert_eq!(a.axes(), ["x", "z"]);
    assert_eq!(b.axes(), ["w", "y"]);
    let taken = client
        .request(&client.keys().admin_for("b"), &create("x"))
        .await
        .unwrap_err();
    match taken {
        LinkError::Refused { code, message } => {
            assert_eq!(code, ErrorCode::AxisExists);
            assert!(message.contains("\"a\""), "{message}");
        }
        other => panic!("expected axis-exists, got {other}"),
    }
    let again = client
        .request(&client.keys().admin(), &create("w"))
        .await
        .unwrap_err();
    assert!(
        matches!(
            again,
            LinkError::Refused {
                code: ErrorCode::AxisExists,
                ..
            }
        ),
        "{again}"
    );
    assert_eq!(b.axes(), ["w", "y"]);

    client.close().await.unwrap();
    b.shutdown().await.unwrap();
    a.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread")]
async fn two_servers_started_at_once_with_one_axis_serve_it_once() {
    let r = router().await;
    let (dc, dd) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let (c, d) = tokio::join!(
        Server::start(config(&r, "c", &dc, &["r", "only-c"])),
        Server::start(config(&r, "d", &dd, &["r"]))
    );
    let (c, d) = (c.unwrap(), d.unwrap());
    let serving: Vec<&str> = [(&c, "c"), (&d, "d")]
        .iter()
        .filter(|(s, _)| s.axes().contains(&"r".to_string()))
        .map(|(_, n)| *n)
        .collect();
    assert_eq!(serving.len(), 1, "r served by {serving:?}");
    let (winner, loser) = if serving[0] == "c" {
        (&c, &d)
    } else {
        (&d, &c)
    };
    assert_eq!(loser.refused(), [("r".to_string(), serving[0].to_string())]);
    assert!(winner.refused().is_empty());
    assert!(c.axes().contains(&"only-c".to_string()));

    let client = Link::open(behind(&r)).await.unwrap();
    let ids: Vec<String> = statuses(&client).await.into_iter().map(|s| s.id).collect();
    assert_eq!(ids, ["only-c", "r"]);
    client.close().await.unwrap();
    c.shutdown().await.unwrap();
    d.shutdown().await.unwrap();
}

async fn input(client: &Link, axis: &str) -> Result<Message, LinkError> {
    let request = ilc_proto::InputRequest {
        axis: axis.into(),
        task: None,
    };
    client
        .request(&client.keys().trial(axis), &request.into())
        .await
}

/// Trials of `axis` driven by the plant y = 0.5·u until `count` are done; the next input.
async fn drive(client: &Link, axis: &str, count: u64) -> ilc_proto::NextInput {
    loop {
        let Ok(Message::NextInput(next)) = input(client, axis).await else {
            panic!("no input for {axis}")
        };
        if next.iteration > count {
            return next;
        }
        let report = TrialReport {
            axis: axis.into(),
            iteration: next.iteration,
            y: next.u.iter().map(|u| 0.5 * u).collect(),
            y_clean: None,
            drive: None,
            task: None,
        };
        client
            .request(&client.keys().trial(axis), &report.into())
            .await
            .unwrap();
    }
}

/// The takeover of issue 17: shard-a serves x and goes down; shard-b, which has x in its
/// file too, restarts and must leave x to it (no iteration-1 input), until shard-a is back
/// and serves x with its trials, or an admin hands x over to shard-b.
#[tokio::test(flavor = "multi_thread")]
async fn a_restarted_server_leaves_a_sleeping_owners_axis_until_it_is_handed_over() {
    let r = router().await;
    let (da, db) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let client = Link::open(behind(&r)).await.unwrap();
    let a = Server::start(config(&r, "shard-a", &da, &["x"]))
        .await
        .unwrap();
    let b = Server::start(config(&r, "shard-b", &db, &["x", "y"]))
        .await
        .unwrap();
    assert_eq!(b.refused(), [("x".to_string(), "shard-a".to_string())]);
    assert_eq!(drive(&client, "x", 6).await.iteration, 7);

    // shard-a down, shard-b restarted: x is left to shard-a, and nobody answers for it.
    a.shutdown().await.unwrap();
    b.shutdown().await.unwrap();
    let b = Server::start(config(&r, "shard-b", &db, &["x", "y"]))
        .await
        .unwrap();
    assert_eq!(b.axes(), ["y"]);
    assert_eq!(
        b.refusals(),
        [("x".to_string(), "shard-a".to_string(), false)]
    );
    let unanswered = input(&client, "x").await;
    assert!(
        matches!(
            unanswered,
            Err(LinkError::NoReply { .. } | LinkError::Denied { .. })
        ),
        "{unanswered:?}"
    );

    // shard-a back: it serves x where it left off; shard-b still leaves it.
    let a = Server::start(config(&r, "shard-a", &da, &["x"]))
        .await
        .unwrap();
    assert_eq!(a.axes(), ["x"]);
    assert_eq!(drive(&client, "x", 8).await.iteration, 9);
    assert_eq!(b.axes(), ["y"]);

    // Handed over while shard-a serves it: shard-a stops, shard-b takes it (from its file:
    // the trials stay in shard-a's store), and every server knows from then on.
    let handover = ilc_proto::HandoverAxis {
        axis: "x".into(),
        to: "shard-b".into(),
    };
    let reply = client
        .request(&client.keys().admin(), &Message::from(handover))
        .await
        .unwrap();
    assert!(
        matches!(&reply, Message::AxisStatus(s) if s.id == "x" && s.server == "shard-b"),
        "{reply:?}"
    );
    assert_eq!(b.axes(), ["x", "y"]);
    assert!(a.axes().is_empty(), "{:?}", a.axes());
    let Ok(Message::NextInput(next)) = input(&client, "x").await else {
        panic!("x is not served")
    };
    assert_eq!(next.iteration, 1, "shard-b's own x");
    let ids: Vec<String> = statuses(&client).await.into_iter().map(|s| s.id).collect();
    assert_eq!(ids, ["x", "y"], "each axis answered once");

    // shard-a restarted leaves x to shard-b, and shard-b restarted keeps it.
    a.shutdown().await.unwrap();
    let a = Server::start(config(&r, "shard-a", &da, &["x"]))
        .await
        .unwrap();
    assert!(a.axes().is_empty());
    assert_eq!(
        a.refusals(),
        [("x".to_string(), "shard-b".to_string(), true)]
    );
    b.shutdown().await.unwrap();
    let b = Server::start(config(&r, "shard-b", &db, &["x", "y"]))
        .await
        .unwrap();
    assert_eq!(b.axes(), ["x", "y"]);

    client.close().await.unwrap();
    a.shutdown().await.unwrap();
    b.shutdown().await.unwrap();
}

/// The other way out of a wait for a sleeping owner: handed over while it is down.
#[tokio::test(flavor = "multi_thread")]
async fn an_axis_of_a_server_that_is_down_is_taken_on_a_handover() {
    let r = router().await;
    let (da, db) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let client = Link::open(behind(&r)).await.unwrap();
    let a = Server::start(config(&r, "shard-a", &da, &["x"]))
        .await
        .unwrap();
    let b = Server::start(config(&r, "shard-b", &db, &["x"]))
        .await
        .unwrap();
    a.shutdown().await.unwrap();
    b.shutdown().await.unwrap();
    let b = Server::start(config(&r, "shard-b", &db, &["x"]))
        .await
        .unwrap();
    assert!(b.axes().is_empty());
    // A handover to a server that is not running is answered by nobody.
    let to_nobody = ilc_proto::HandoverAxis {
        axis: "x".into(),
        to: "shard-z".into(),
    };
    let unanswered = client
        .request(&client.keys().admin(), &Message::from(to_nobody))
        .await;
    assert!(unanswered.is_err(), "{unanswered:?}");
    assert!(b.axes().is_empty());
    let handover = ilc_proto::HandoverAxis {
        axis: "x".into(),
        to: "shard-b".into(),
    };
    let reply = client
        .request(&client.keys().admin(), &Message::from(handover))
        .await
        .unwrap();
    assert!(
        matches!(&reply, Message::AxisStatus(s) if s.id == "x"),
        "{reply:?}"
    );
    assert_eq!(b.axes(), ["x"]);
    client.close().await.unwrap();
    b.shutdown().await.unwrap();
}
