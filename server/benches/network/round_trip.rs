//! The trial round trip (plant report → next input) against a real server, taken sample by
//! sample in turn with its baselines, the echoes that split it and the server's parts.

use std::path::Path;
use std::time::{Duration, Instant};

use anyhow::bail;
use ilc_link::Link;
use ilc_proto::{InputRequest, NextInput};
use ilc_server::{Durability, Server};

use crate::echo::{Echo, HandoffEcho, Hops, LinkEcho};
use crate::fsync::Fsync;
use crate::in_process::{client_of, server_config};
use crate::parts::Parts;
use crate::report::Samples;
use crate::trial::{input_of, next, report_of};
use crate::Args;

/// One plant on one axis of its own server: the time from sending the report to holding
/// the next input.
struct Plant {
    server: Server,
    link: Link,
    key: String,
    input: NextInput,
    _dir: tempfile::TempDir,
}

impl Plant {
    async fn start(args: &Args, scratch: &Path, durability: Durability) -> anyhow::Result<Plant> {
        let (config, dir) = server_config(scratch, durability, 1, args.n)?;
        let server = Server::start(config).await?;
        let link = client_of(&server.locators()[0]).await?;
        let key = link.keys().trial("ax0");
        let input = next(&link, &key, InputRequest { axis: "ax0".into() }.into()).await?;
        Ok(Plant {
            server,
            link,
            key,
            input,
            _dir: dir,
        })
    }

    async fn sample(&mut self) -> anyhow::Result<Duration> {
        let report = report_of(&self.input, 0.9);
        let start = Instant::now();
        let got = next(&self.link, &self.key, report).await?;
        let elapsed = start.elapsed();
        if got.iteration != self.input.iteration + 1 {
            bail!("iteration {} after {}", got.iteration, self.input.iteration);
        }
        self.input = got;
        Ok(elapsed)
    }

    async fn stop(self) -> anyhow::Result<()> {
        self.link.close().await?;
        self.server.shutdown().await?;
        Ok(())
    }
}

/// The round trips, their baselines, the echoes between them and the server's parts, taken
/// in turn sample by sample so that load from elsewhere on the machine falls on all of them
/// alike. (Timed in a loop of their own, the parts' durable commit mostly measured the wait
/// for a CPU after its fsync: a thread busy back to back wakes behind other work.)
pub struct Latencies {
    pub echo: Samples,
    pub link_echo: Samples,
    pub handoff_echo: Samples,
    pub hops: Hops,
    pub fsync: Samples,
    /// In the order of [`crate::parts::NAMES`].
    pub parts: [Samples; 4],
    pub immediate: Samples,
    pub relaxed: Samples,
}

pub async fn latencies(
    args: &Args,
    scratch: &Path,
    report_bytes: usize,
    reply_bytes: usize,
    stored_bytes: usize,
) -> anyhow::Result<Latencies> {
    let input = input_of(args.n);
    let echo = Echo::start(report_bytes, reply_bytes).await?;
    let link_echo = LinkEcho::start(&input).await?;
    let handoff_echo = HandoffEcho::start(&input).await?;
    let fsync = Fsync::start(scratch, stored_bytes)?;
    let mut parts = Parts::start(scratch, args.n)?;
    let mut immediate = Plant::start(args, scratch, Durability::Immediate).await?;
    let mut relaxed = Plant::start(args, scratch, Durability::Relaxed).await?;
    let mut times: [Vec<Duration>; 10] = Default::default();
    for i in 0..args.warmup + args.samples {
        let [codec, axis_task, durable, lazy] = parts.sample()?;
        let taken = [
            echo.sample().await?,
            link_echo.sample().await?,
            handoff_echo.sample().await?,
            fsync.sample()?,
            codec,
            axis_task,
            durable,
            lazy,
            immediate.sample().await?,
            relaxed.sample().await?,
        ];
        if i >= args.warmup {
            for (t, d) in times.iter_mut().zip(taken) {
                t.push(d);
            }
        }
    }
    echo.stop().await?;
    link_echo.stop().await?;
    let hops = handoff_echo.stop(args.warmup).await?;
    immediate.stop().await?;
    relaxed.stop().await?;
    let [echo, link_echo, handoff_echo, fsync, codec, axis_task, durable, lazy, immediate, relaxed] =
        times.map(Samples::new);
    Ok(Latencies {
        echo,
        link_echo,
        handoff_echo,
        hops,
        fsync,
        parts: [codec, axis_task, durable, lazy],
        immediate,
        relaxed,
    })
}
