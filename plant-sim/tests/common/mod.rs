//! A fake ILC server for the plant tests: queryables on the trial and status keys of a
//! loopback session.

#![allow(dead_code)] // each test crate uses its own part of this

use std::sync::{Arc, Mutex};
use std::time::Duration;

use ilc_link::{Link, LinkConfig};
use ilc_proto::{
    codec, AxisConfig, AxisDefinition, Guard, Limits, Message, NextInput, ReferenceSpec,
    StageBounds, StopRule,
};
use tokio::process::Command;

pub const N: usize = 16;

/// What the fake server does with the k-th (0-based) message it receives on either key:
/// reply, or leave the query unanswered until it times out (`None`).
pub type Behaviour = dyn Fn(&Message, usize) -> Option<Message> + Send + Sync;

pub struct FakeServer {
    /// Keeps the session (and its queryable) alive.
    _link: Link,
    /// The owner token of its axis, if it holds one.
    _owner: Option<zenoh::liveliness::LivelinessToken>,
    pub received: Arc<Mutex<Vec<Message>>>,
    pub endpoint: String,
}

/// A server serving `axis`: it holds the axis's owner token, naming its session.
pub async fn fake_server(axis: &str, behaviour: Box<Behaviour>) -> FakeServer {
    serve(axis, behaviour, true).await
}

/// A peer answering on `axis`'s keys without holding its owner token.
pub async fn rogue(axis: &str, behaviour: Box<Behaviour>) -> FakeServer {
    serve(axis, behaviour, false).await
}

async fn serve(axis: &str, behaviour: Box<Behaviour>, owner: bool) -> FakeServer {
    let link = Link::open(LinkConfig::listener("tcp/127.0.0.1:0"))
        .await
        .unwrap();
    let endpoint = link.locators()[0].clone();
    let owner = match owner {
        true => {
            let session = link.session().zid().to_string();
            let key = link.keys().owner_token_at(axis, "fake", &session);
            Some(
                link.session()
                    .liveliness()
                    .declare_token(key)
                    .await
                    .unwrap(),
            )
        }
        false => None,
    };
    let trial = link
        .session()
        .declare_queryable(link.keys().trial(axis))
        .await
        .unwrap();
    let status = link
        .session()
        .declare_queryable(link.keys().status(axis))
        .await
        .unwrap();
    let received = Arc::new(Mutex::new(Vec::new()));
    let log = Arc::clone(&received);
    tokio::spawn(async move {
        let mut unanswered = Vec::new();
        loop {
            let query = tokio::select! {
                q = trial.recv_async() => q,
                q = status.recv_async() => q,
            };
            let Ok(query) = query else { break };
            let msg = codec::decode(&query.payload().unwrap().to_bytes()).unwrap();
            let k = {
                let mut log = log.lock().unwrap();
                log.push(msg.clone());
                log.len() - 1
            };
            match behaviour(&msg, k) {
                Some(reply) => {
                    let bytes = codec::encode(&reply).unwrap();
                    query.reply(query.key_expr().clone(), bytes).await.unwrap();
                }
                // Kept open until it times out: a lost reply, not a query closed at once
                // (which, with the owner token visible, reads as a denial).
                None => unanswered.push(query),
            }
        }
    });
    FakeServer {
        _link: link,
        _owner: owner,
        received,
        endpoint,
    }
}

pub struct Output {
    pub code: Option<i32>,
    pub stdout: String,
    pub stderr: String,
}

/// Runs the `ilc-plant-sim` binary with `args` and the link flags for `endpoint`, failing
/// the test rather than hanging if it does not end.
pub async fn plant_sim(endpoint: &str, args: &[&str], rust_log: &str) -> Output {
    let run = Command::new(env!("CARGO_BIN_EXE_ilc-plant-sim"))
        .args(args)
        .args([
            "--connect",
            endpoint,
            "--timeout-ms",
            "1000",
            "--retry-initial-ms",
            "10",
        ])
        .env("RUST_LOG", rust_log)
        .kill_on_drop(true)
        .output();
    let out = tokio::time::timeout(Duration::from_secs(30), run)
        .await
        .expect("ilc-plant-sim did not end within 30 s")
        .unwrap();
    Output {
        code: out.status.code(),
        stdout: String::from_utf8_lossy(&out.stdout).into_owned(),
        stderr: String::from_utf8_lossy(&out.stderr).into_owned(),
    }
}

pub async fn plant_link(endpoint: &str) -> Link {
    plant_link_to(&[endpoint]).await
}

/// A plant's link to several peers at once.
pub async fn plant_link_to(endpoints: &[&str]) -> Link {
    Link::open(LinkConfig {
        connect: endpoints.iter().map(|e| e.to_string()).collect(),
        timeout: Duration::from_millis(500),
        ..LinkConfig::default()
    })
    .await
    .unwrap()
}

pub fn input(iteration: u64) -> Message {
    Message::NextInput(NextInput {
        axis: "x".into(),
        iteration,
        u: (0..N)
            .map(|k| (k as f64 * 0.4).sin() + iteration as f64)
            .collect(),
        gain: None,
        e_rms: (iteration > 1).then(|| 1.0 / iteration as f64),
        clamp: None,
        held: None,
    })
}

/// The reference of the fake server's axis: N samples, k/N, at 1 ms.
pub fn reference() -> Vec<f64> {
    (0..N).map(|k| k as f64 / N as f64).collect()
}

/// The reply to a `ConfigRequest`: an axis of [`reference`].
pub fn definition() -> Message {
    Message::AxisDefinition(AxisDefinition {
        config: AxisConfig {
            id: "x".into(),
            law: ilc_core::law::grammar::preset("mfiic").unwrap(),
            reference: ReferenceSpec::Samples {
                sample_period: 1e-3,
                values: reference(),
            },
            stages: StageBounds::default(),
            stop: StopRule::default(),
            limits: Limits::default(),
            guard: Guard::default(),
            detector: None,
            units: None,
            input_units: None,
        },
    })
}
