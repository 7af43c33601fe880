//! A fake ILC server for the plant tests: a queryable on the trial key of a loopback session.

#![allow(dead_code)] // each test crate uses its own part of this

use std::sync::{Arc, Mutex};
use std::time::Duration;

use ilc_link::{Link, LinkConfig};
use ilc_proto::{codec, Message, NextInput};

pub const N: usize = 16;

/// What the fake server does with the k-th (0-based) message it receives: reply, or drop
/// the query unanswered (`None`).
pub type Behaviour = dyn Fn(&Message, usize) -> Option<Message> + Send + Sync;

pub struct FakeServer {
    /// Keeps the session (and its queryable) alive.
    _link: Link,
    pub received: Arc<Mutex<Vec<Message>>>,
    pub endpoint: String,
}

pub async fn fake_server(axis: &str, behaviour: Box<Behaviour>) -> FakeServer {
    let link = Link::open(LinkConfig::listener("tcp/127.0.0.1:0"))
        .await
        .unwrap();
    let endpoint = link.locators()[0].clone();
    let queryable = link
        .session()
        .declare_queryable(link.keys().trial(axis))
        .await
        .unwrap();
    let received = Arc::new(Mutex::new(Vec::new()));
    let log = Arc::clone(&received);
    tokio::spawn(async move {
        while let Ok(query) = queryable.recv_async().await {
            let msg = codec::decode(&query.payload().unwrap().to_bytes()).unwrap();
            let k = {
                let mut log = log.lock().unwrap();
                log.push(msg.clone());
                log.len() - 1
            };
            if let Some(reply) = behaviour(&msg, k) {
                let bytes = codec::encode(&reply).unwrap();
                query.reply(query.key_expr().clone(), bytes).await.unwrap();
            }
        }
    });
    FakeServer {
        _link: link,
        received,
        endpoint,
    }
}

pub async fn plant_link(endpoint: &str) -> Link {
    Link::open(LinkConfig {
        connect: vec![endpoint.to_string()],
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
