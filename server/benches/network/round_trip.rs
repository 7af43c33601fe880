//! The trial round trip (plant report → next input) against a real server, taken sample by
//! sample in turn with its baselines.

use std::path::Path;
use std::time::{Duration, Instant};

use anyhow::bail;
use ilc_link::Link;
use ilc_proto::{InputRequest, NextInput};
use ilc_server::{Durability, Server};

use crate::echo::Echo;
use crate::fsync::Fsync;
use crate::in_process::{client_of, server_config};
use crate::report::Samples;
use crate::trial::{next, report_of};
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

/// The round trips and their baselines, taken in turn sample by sample so that load from
/// elsewhere on the machine falls on all of them alike.
pub struct Latencies {
    pub echo: Samples,
    pub fsync: Samples,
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
    let echo = Echo::start(report_bytes, reply_bytes).await?;
    let fsync = Fsync::start(scratch, stored_bytes)?;
    let mut immediate = Plant::start(args, scratch, Durability::Immediate).await?;
    let mut relaxed = Plant::start(args, scratch, Durability::Relaxed).await?;
    let mut times: [Vec<Duration>; 4] = Default::default();
    for i in 0..args.warmup + args.samples {
        let taken = [
            echo.sample().await?,
            fsync.sample()?,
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
    immediate.stop().await?;
    relaxed.stop().await?;
    let [echo, fsync, immediate, relaxed] = times.map(Samples::new);
    Ok(Latencies {
        echo,
        fsync,
        immediate,
        relaxed,
    })
}
