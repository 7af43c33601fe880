//! Every kind of bad input gets its error reply, and the axis is unchanged afterwards.

use std::time::Duration;

use ilc_link::{Error, Link, LinkConfig};
use ilc_proto::{codec, ErrorCode, InputRequest, Message, NextInput, TrialReport};
use ilc_tests::Rig;

fn report(axis: &str, iteration: u64, y: Vec<f64>) -> Message {
    Message::TrialReport(TrialReport {
        axis: axis.into(),
        iteration,
        y,
        y_clean: None,
        drive: None,
        task: None,
    })
}

fn refused(result: Result<Message, Error>) -> (ErrorCode, String) {
    match result {
        Err(Error::Refused { code, message }) => (code, message),
        other => panic!("expected an error reply, got {other:?}"),
    }
}

/// Sends raw bytes to a key and decodes the reply as an ErrorReply.
async fn raw(link: &Link, key: &str, bytes: Vec<u8>) -> (ErrorCode, String) {
    let replies = link.session().get(key).payload(bytes).await.unwrap();
    let reply = tokio::time::timeout(Duration::from_secs(10), replies.recv_async())
        .await
        .expect("a reply in time")
        .expect("a reply");
    let sample = reply.into_result().expect("an ordinary reply");
    match codec::decode(&sample.payload().to_bytes()).unwrap() {
        Message::ErrorReply(e) => (e.code, e.message),
        other => panic!("expected an error reply, got {}", other.name()),
    }
}

#[tokio::test(flavor = "multi_thread")]
async fn bad_input_is_refused_with_its_reason_and_changes_nothing() {
    let rig = Rig::new(&ilc_tests::axis_toml("x", "ag-mfiic", 2000)).unwrap();
    let _server = rig.start_server().unwrap();
    let link = Link::open(LinkConfig::client(rig.endpoint()))
        .await
        .unwrap();
    let key = link.keys().trial("x");
    let current = |m: Message| match m {
        Message::NextInput(n) => n,
        other => panic!("expected NextInput, got {}", other.name()),
    };
    let ask = Message::InputRequest(InputRequest {
        axis: "x".into(),
        task: None,
    });
    let first: NextInput = current(link.request(&key, &ask).await.unwrap());
    assert_eq!(first.iteration, 1);

    // One good trial, so there is a history and a learned input to protect.
    let y: Vec<f64> = first.u.iter().map(|u| 0.9 * u).collect();
    let second = current(
        link.request(&key, &report("x", 1, y.clone()))
            .await
            .unwrap(),
    );
    assert_eq!(second.iteration, 2);
    let before = (rig.status("x").unwrap(), rig.history("x").unwrap());

    let mut nan = y.clone();
    nan[17] = f64::NAN;
    let mut inf = y.clone();
    inf[3] = f64::NEG_INFINITY;
    let cases = [
        (report("x", 2, nan), ErrorCode::NonFinite, "17"),
        (report("x", 2, inf), ErrorCode::NonFinite, "3"),
        (
            report("x", 2, vec![0.0; 1999]),
            ErrorCode::WrongLength,
            "1999",
        ),
        (report("x", 9, y.clone()), ErrorCode::FutureIteration, "9"),
        (
            report("nobody", 1, y.clone()),
            ErrorCode::UnknownAxis,
            "nobody",
        ),
    ];
    for (msg, code, detail) in cases {
        let target = match &msg {
            Message::TrialReport(r) => link.keys().trial(&r.axis),
            _ => unreachable!(),
        };
        let (got, message) = refused(link.request(&target, &msg).await);
        assert_eq!(got, code, "{message}");
        assert!(message.contains(detail), "`{message}` should name {detail}");
    }

    let (code, message) = raw(&link, &key, b"certainly not a trial report".to_vec()).await;
    assert!(matches!(code, ErrorCode::Malformed), "{code}: {message}");
    let mut wrong_version = codec::encode(&ask).unwrap();
    wrong_version[4] = 99;
    let (code, message) = raw(&link, &key, wrong_version).await;
    assert_eq!(code, ErrorCode::BadVersion, "{message}");
    let oversize = vec![0u8; ilc_proto::MAX_MESSAGE_BYTES + 1];
    let (code, message) = raw(&link, &key, oversize).await;
    assert_eq!(code, ErrorCode::Oversize, "{message}");

    // A resent report for trial 1 is answered with the same input and no second update.
    let again = current(link.request(&key, &report("x", 1, y)).await.unwrap());
    assert_eq!(again.iteration, second.iteration);
    assert_eq!(again.u, second.u);

    let after = (rig.status("x").unwrap(), rig.history("x").unwrap());
    assert_eq!(before.0["iteration"], after.0["iteration"]);
    assert_eq!(before.0["last_e_rms"], after.0["last_e_rms"]);
    assert_eq!(before.1, after.1, "history changed");
    let now = current(link.request(&key, &ask).await.unwrap());
    assert_eq!(now.u, second.u, "the learned input changed");
}

/// An admin's create that asks too much: refused before anything is allocated, and the
/// server keeps serving; past `max_axes` a create is refused with `too-many-axes`.
#[tokio::test(flavor = "multi_thread")]
async fn oversized_creates_are_refused_and_the_server_keeps_running() {
    let rig = Rig::new("").unwrap();
    // max_axes is a top-level setting: before the [zenoh] table the rig writes.
    let path = rig.dir.path().join("server.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    std::fs::write(&path, format!("max_axes = 2\n{text}")).unwrap();
    let _server = rig.start_server().unwrap();
    let link = Link::open(LinkConfig::client(rig.endpoint()))
        .await
        .unwrap();
    let config = |id: &str, n: usize| ilc_proto::AxisConfig {
        id: id.into(),
        law: ilc_core::law::grammar::preset("ag-mfiic").unwrap(),
        reference: ilc_proto::ReferenceSpec::Chirp {
            amplitude: 1.0,
            f0: 0.0,
            f1: 100.0,
            n,
            sample_period: 1e-3,
            sweep_end: ilc_proto::SweepEnd::TrialEnd,
        },
        stages: Default::default(),
        stop: Default::default(),
        limits: Default::default(),
        guard: Default::default(),
        detector: None,
        units: None,
        input_units: None,
    };
    let admin = link.keys().admin();
    for n in [1usize << 37, usize::MAX] {
        let (code, message) = refused(link.request(&admin, &config("big", n).into()).await);
        assert_eq!(code, ErrorCode::InvalidConfig, "{message}");
        assert!(message.contains("more than the limit"), "{message}");
    }
    for id in ["a", "b"] {
        let reply = link.request(&admin, &config(id, 64).into()).await.unwrap();
        assert!(matches!(reply, Message::AxisStatus(_)), "{reply:?}");
    }
    let (code, message) = refused(link.request(&admin, &config("c", 64).into()).await);
    assert_eq!(code, ErrorCode::TooManyAxes, "{message}");
    assert!(message.contains("max_axes"), "{message}");
    // Still serving.
    let ask = Message::InputRequest(InputRequest {
        axis: "a".into(),
        task: None,
    });
    let first = link.request(&link.keys().trial("a"), &ask).await.unwrap();
    assert!(matches!(first, Message::NextInput(_)), "{first:?}");
}
