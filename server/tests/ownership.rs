//! Several servers in-process on one namespace behind a router session: each serves the axes
//! it owns, leaves the others alone and names their owner; a CreateAxis goes to one server.

use std::time::Duration;

use ilc_link::{Error as LinkError, Link, LinkConfig, Mode};
use ilc_proto::{
    AxisConfig, AxisStatus, ErrorCode, HoldAxis, Message, ReferenceSpec, StageBounds,
    StatusRequest, StopRule, SweepEnd,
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
                &Message::InputRequest(ilc_proto::InputRequest { axis: "x".into() }),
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
