//! The network's own cost, and the server's I/O path without its work: a raw Zenoh echo of
//! the trial's payload sizes; the same echo from a plant's [`Link::request`]; and that echo
//! again through the server's two hand-offs, each timed.

use std::time::{Duration, Instant};

use anyhow::bail;
use ilc_link::{Link, LinkConfig};
use ilc_proto::{codec, Message, NextInput};
use tokio::sync::mpsc;
use zenoh::qos::CongestionControl;
use zenoh::query::{ConsolidationMode, Query, Queryable};
use zenoh::Wait;

use crate::report::Samples;
use crate::trial::{next, report_of};

/// A listening peer and a client connected to it, configured exactly as server and plant.
async fn link_pair() -> anyhow::Result<(Link, Link)> {
    let server = Link::open(LinkConfig::listener("tcp/127.0.0.1:0")).await?;
    let client = Link::open(LinkConfig::client(server.locators()[0].clone())).await?;
    Ok((server, client))
}

/// A queryable answering every query with `reply_bytes` bytes, and a client sending
/// `report_bytes`-byte queries to it with the congestion control the link uses.
pub struct Echo {
    server: Link,
    client: Link,
    responder: tokio::task::JoinHandle<()>,
    payload: Vec<u8>,
    reply_bytes: usize,
}

const ECHO_KEY: &str = "bench/echo";

impl Echo {
    pub async fn start(report_bytes: usize, reply_bytes: usize) -> anyhow::Result<Echo> {
        let (server, client) = link_pair().await?;
        let responder = reply_from_task(&server, ECHO_KEY, vec![7u8; reply_bytes]).await?;
        Ok(Echo {
            server,
            client,
            responder,
            payload: vec![5u8; report_bytes],
            reply_bytes,
        })
    }

    pub async fn sample(&self) -> anyhow::Result<Duration> {
        let start = Instant::now();
        let replies = self
            .client
            .session()
            .get(ECHO_KEY)
            .payload(self.payload.clone())
            .consolidation(ConsolidationMode::None)
            .congestion_control(CongestionControl::Block)
            .await
            .map_err(zerr)?;
        let reply = replies.recv_async().await.map_err(zerr)?;
        let len = reply
            .result()
            .map_err(|e| anyhow::anyhow!("{e:?}"))?
            .payload()
            .len();
        let elapsed = start.elapsed();
        if len != self.reply_bytes {
            bail!("echo replied {len} bytes, not {}", self.reply_bytes);
        }
        Ok(elapsed)
    }

    pub async fn stop(self) -> anyhow::Result<()> {
        self.responder.abort();
        self.client.close().await?;
        self.server.close().await?;
        Ok(())
    }
}

/// The raw echo's responder: a task answering each query from the queryable's channel.
async fn reply_from_task(
    server: &Link,
    key: &str,
    reply: Vec<u8>,
) -> anyhow::Result<tokio::task::JoinHandle<()>> {
    let queryable = server
        .session()
        .declare_queryable(key)
        .await
        .map_err(zerr)?;
    let key = key.to_string();
    Ok(tokio::spawn(async move {
        while let Ok(query) = queryable.recv_async().await {
            let _ = query.reply(key.clone(), reply.clone()).await;
        }
    }))
}

/// A plant's request: a real `TrialReport` through [`Link::request`], which encodes it,
/// sends the query from the blocking pool and decodes the `NextInput` that comes back.
struct Request {
    client: Link,
    key: String,
    report: Message,
}

impl Request {
    async fn sample(&self) -> anyhow::Result<Duration> {
        let start = Instant::now();
        next(&self.client, &self.key, self.report.clone()).await?;
        Ok(start.elapsed())
    }
}

/// The raw echo's responder, asked by a plant's link: the difference to the raw echo is the
/// plant's side of a round trip.
pub struct LinkEcho {
    server: Link,
    request: Request,
    responder: tokio::task::JoinHandle<()>,
}

impl LinkEcho {
    pub async fn start(input: &NextInput) -> anyhow::Result<LinkEcho> {
        let (server, client) = link_pair().await?;
        let key = client.keys().trial(&input.axis);
        let responder = reply_from_task(&server, &key, codec::encode_next_input(input)?).await?;
        let report = report_of(input, 0.9);
        Ok(LinkEcho {
            server,
            request: Request {
                client,
                key,
                report,
            },
            responder,
        })
    }

    pub async fn sample(&self) -> anyhow::Result<Duration> {
        self.request.sample().await
    }

    pub async fn stop(self) -> anyhow::Result<()> {
        self.responder.abort();
        self.request.client.close().await?;
        self.server.close().await?;
        Ok(())
    }
}

/// The server's trial path with none of its work: Zenoh's callback queues the query for a
/// task (hand-off one, as the front queues it for its axis task), the task passes it to a
/// plain thread (hand-off two, as the axis task passes it to the committer), and the thread
/// replies with a ready `NextInput`, blocking, as the committer does.
pub struct HandoffEcho {
    server: Link,
    request: Request,
    queryable: Queryable<()>,
    replier: std::thread::JoinHandle<Vec<[Duration; 3]>>,
}

/// Each hand-off and the reply, per query.
pub struct Hops {
    /// Zenoh's callback → the task.
    pub to_task: Samples,
    /// The task → the replying thread.
    pub to_thread: Samples,
    /// `query.reply(..).wait()` on that thread.
    pub send: Samples,
}

impl HandoffEcho {
    pub async fn start(input: &NextInput) -> anyhow::Result<HandoffEcho> {
        let (server, client) = link_pair().await?;
        let key = client.keys().trial(&input.axis);
        let reply = codec::encode_next_input(input)?;
        let (to_task, mut task_rx) = mpsc::channel::<(Query, Instant)>(64);
        let (to_thread, mut thread_rx) = mpsc::unbounded_channel::<(Query, [Instant; 2])>();
        let queryable = server
            .session()
            .declare_queryable(&key)
            .callback(move |query| {
                let _ = to_task.try_send((query, Instant::now()));
            })
            .await
            .map_err(zerr)?;
        tokio::spawn(async move {
            while let Some((query, called)) = task_rx.recv().await {
                let _ = to_thread.send((query, [called, Instant::now()]));
            }
        });
        let replier = std::thread::spawn(move || {
            let mut hops = Vec::new();
            while let Some((query, [called, tasked])) = thread_rx.blocking_recv() {
                let (threaded, bytes) = (Instant::now(), reply.clone());
                let _ = query.reply(query.key_expr().clone(), bytes).wait();
                hops.push([tasked - called, threaded - tasked, threaded.elapsed()]);
            }
            hops
        });
        let report = report_of(input, 0.9);
        Ok(HandoffEcho {
            server,
            request: Request {
                client,
                key,
                report,
            },
            queryable,
            replier,
        })
    }

    pub async fn sample(&self) -> anyhow::Result<Duration> {
        self.request.sample().await
    }

    /// Undeclaring drops the callback, which ends the task and then the thread; the hops of
    /// all but the first `warmup` queries.
    pub async fn stop(self, warmup: usize) -> anyhow::Result<Hops> {
        self.queryable.undeclare().await.map_err(zerr)?;
        let hops = tokio::task::spawn_blocking(move || self.replier.join())
            .await?
            .map_err(|_| anyhow::anyhow!("the replying thread panicked"))?;
        self.request.client.close().await?;
        self.server.close().await?;
        let hop = |i: usize| Samples::new(hops.iter().skip(warmup).map(|h| h[i]).collect());
        Ok(Hops {
            to_task: hop(0),
            to_thread: hop(1),
            send: hop(2),
        })
    }
}

fn zerr(e: impl std::fmt::Display) -> anyhow::Error {
    anyhow::anyhow!("zenoh: {e}")
}
