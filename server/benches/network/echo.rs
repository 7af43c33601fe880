//! The network's own cost: a raw Zenoh echo of the trial's payload sizes, and the same echo
//! through the link's request path.

use std::time::{Duration, Instant};

use anyhow::bail;
use ilc_link::{Link, LinkConfig};
use ilc_proto::codec;
use zenoh::qos::CongestionControl;
use zenoh::query::ConsolidationMode;
use zenoh::Wait;

use crate::report::Samples;
use crate::trial::{input_of, next, report_of};
use crate::Args;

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
        let queryable = server
            .session()
            .declare_queryable(ECHO_KEY)
            .await
            .map_err(zerr)?;
        let reply = vec![7u8; reply_bytes];
        let responder = tokio::spawn(async move {
            while let Ok(query) = queryable.recv_async().await {
                let _ = query.reply(ECHO_KEY, reply.clone()).await;
            }
        });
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

/// The echo again, but with the server's I/O path and none of its work: the client sends a
/// real `TrialReport` through [`Link::request`] (codec, query from the blocking pool) and the
/// responder answers each query with an encoded `NextInput` from the blocking pool, as the
/// front does.
pub async fn link_echo(args: &Args) -> anyhow::Result<Samples> {
    let (server, client) = link_pair().await?;
    let key = client.keys().trial("ax0");
    let queryable = server
        .session()
        .declare_queryable(&key)
        .await
        .map_err(zerr)?;
    let input = input_of(args.n);
    let reply = codec::encode(&input.clone().into())?;
    let reply_key = key.clone();
    let responder = tokio::spawn(async move {
        while let Ok(query) = queryable.recv_async().await {
            let (key, reply) = (reply_key.clone(), reply.clone());
            let sent = tokio::task::spawn_blocking(move || query.reply(key, reply).wait());
            let _ = sent.await;
        }
    });
    let report = report_of(&input, 0.9);
    let mut times = Vec::with_capacity(args.samples);
    for i in 0..args.warmup + args.samples {
        let start = Instant::now();
        next(&client, &key, report.clone()).await?;
        if i >= args.warmup {
            times.push(start.elapsed());
        }
    }
    responder.abort();
    client.close().await?;
    server.close().await?;
    Ok(Samples::new(times))
}

fn zerr(e: impl std::fmt::Display) -> anyhow::Error {
    anyhow::anyhow!("zenoh: {e}")
}
