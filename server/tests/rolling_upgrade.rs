//! A plant and a client of the previous release (protocol 6) keep working against this
//! server: it reads their payloads and answers each in protocol 6, while peers of this release
//! are answered in protocol 7 beside them. The axis is created from the previous release's own
//! CreateAxis payload (proto/tests/fixtures), and every input it is sent meets its limits.

mod common;

use std::time::Duration;

use common::plant;
use ilc_core::Envelope;
use ilc_link::{Link, LinkConfig};
use ilc_proto::codec::{self, Version};
use ilc_proto::{
    ConfigRequest, ErrorCode, HistoryRequest, InputRequest, Message, NextInput, StatusRequest,
};
use ilc_server::{Server, ServerConfig};

/// The previous release's first CreateAxis sample: axis-1, ag-mfiic on a 0–100 Hz chirp of
/// 2000 samples, |u| ≤ 2 and a trust region of 0.5.
fn previous_release_create_axis() -> Vec<u8> {
    let samples = ilc_proto::samples::previous_release();
    let create = samples.into_iter().find(|(name, _)| name == "CreateAxis");
    create
        .expect("the previous release has a CreateAxis sample")
        .1
}

/// Sends raw bytes; returns the reply's bytes.
async fn raw(link: &Link, key: &str, payload: Vec<u8>) -> Vec<u8> {
    let replies = link.session().get(key).payload(payload).await.unwrap();
    let reply = tokio::time::timeout(Duration::from_secs(20), replies.recv_async())
        .await
        .expect("no reply")
        .unwrap();
    reply.result().unwrap().payload().to_bytes().to_vec()
}

/// `msg` as a protocol-5 peer sends it, and the reply as it reads it: the header says 5.
async fn as_previous(link: &Link, key: &str, msg: Message) -> Message {
    let payload = codec::encode_as(msg, Version::Previous).unwrap();
    previous(&raw(link, key, payload).await)
}

fn previous(reply: &[u8]) -> Message {
    assert_eq!(
        &reply[4..6],
        &codec::PREVIOUS_VERSION.to_le_bytes(),
        "not answered in protocol 6"
    );
    let (msg, version) = codec::decode_any(reply).unwrap();
    assert_eq!(version, Version::Previous);
    msg
}

#[tokio::test(flavor = "multi_thread")]
async fn a_previous_release_plant_and_client_are_answered_in_their_own_version() {
    let dir = tempfile::tempdir().unwrap();
    let mut config = ServerConfig::embedded_default();
    config.link = LinkConfig::listener("tcp/127.0.0.1:0");
    config.state_dir = dir.path().to_path_buf();
    let server = Server::start(config).await.unwrap();
    let mut client = LinkConfig::client(server.locators()[0].clone());
    client.timeout = Duration::from_secs(20);
    let link = Link::open(client).await.unwrap();
    let keys = link.keys().clone();

    // The client of the previous release creates the axis with its own bytes.
    let created = previous(&raw(&link, &keys.admin(), previous_release_create_axis()).await);
    let Message::AxisStatus(created) = created else {
        panic!("expected AxisStatus, got {created:?}");
    };
    assert_eq!((created.id.as_str(), created.iteration), ("axis-1", 0));
    let axis = "axis-1";

    // Its plant reads the axis's definition, then runs trials.
    let definition = as_previous(
        &link,
        &keys.status(axis),
        ConfigRequest {
            axis: axis.into(),
            task: None,
        }
        .into(),
    )
    .await;
    let Message::AxisDefinition(definition) = definition else {
        panic!("expected AxisDefinition, got {definition:?}");
    };
    assert_eq!(definition.config.reference.len(), 2000);
    let envelope = Envelope::new(&definition.config.limits).unwrap();
    let trial_key = keys.trial(axis);
    let next = |m: Message| match m {
        Message::NextInput(n) => n,
        other => panic!("expected NextInput, got {other:?}"),
    };
    let mut u: NextInput = next(
        as_previous(
            &link,
            &trial_key,
            InputRequest {
                axis: axis.into(),
                task: None,
            }
            .into(),
        )
        .await,
    );
    let mut previous_u = None;
    let mut sent = None;
    for trial in 1..=5 {
        assert_eq!(u.iteration, trial);
        assert_eq!(envelope.check(&u.u, previous_u.as_deref()), Ok(()));
        let report = plant(&u);
        let reply = as_previous(&link, &trial_key, report.clone().into()).await;
        previous_u = Some(u.u.clone());
        sent = Some(report);
        u = next(reply);
    }
    // A resend of the last trial gets the same answer, in its version.
    let resent = as_previous(&link, &trial_key, sent.unwrap().into()).await;
    assert_eq!(next(resent), u);

    // Its client reads status, history and a refusal, each in protocol 6.
    let status = as_previous(
        &link,
        &keys.status(axis),
        StatusRequest {
            axis: Some(axis.into()),
        }
        .into(),
    )
    .await;
    let Message::AxisStatus(status) = status else {
        panic!("expected AxisStatus, got {status:?}");
    };
    assert_eq!((status.iteration, status.server.as_str()), (5, "main"));
    let history = as_previous(
        &link,
        &keys.history(axis),
        HistoryRequest {
            axis: axis.into(),
            from: 1,
            to: None,
            run: None,
        }
        .into(),
    )
    .await;
    let Message::History(history) = history else {
        panic!("expected History, got {history:?}");
    };
    let iterations: Vec<u64> = history.records.iter().map(|r| r.iteration).collect();
    assert_eq!(iterations, [1, 2, 3, 4, 5]);
    let refused = as_previous(
        &link,
        &keys.status("nobody"),
        StatusRequest {
            axis: Some("nobody".into()),
        }
        .into(),
    )
    .await;
    assert!(
        matches!(&refused, Message::ErrorReply(e) if e.code == ErrorCode::UnknownAxis),
        "{refused:?}"
    );

    // A peer of this release, beside it, is answered in protocol 7.
    let now = link
        .request(
            &keys.status(axis),
            &StatusRequest {
                axis: Some(axis.into()),
            }
            .into(),
        )
        .await
        .unwrap();
    let Message::AxisStatus(now) = now else {
        panic!("expected AxisStatus, got {now:?}");
    };
    assert_eq!(now.iteration, 5);
    assert!(now.store_bytes.is_some());

    link.close().await.unwrap();
    server.shutdown().await.unwrap();
}
