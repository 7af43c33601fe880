//! The trial round trip (plant report → next input) against a real server, taken sample by
//! sample in turn with its baselines, the echoes that split it and the server's parts.

use std::path::Path;
use std::time::{Duration, Instant};

use anyhow::bail;
use ilc_certs::{self as certs, CertsArgs, Written};
use ilc_link::{Link, LinkConfig};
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
    _certs: Option<tempfile::TempDir>,
}

impl Plant {
    async fn start(args: &Args, scratch: &Path, durability: Durability) -> anyhow::Result<Plant> {
        Plant::start_with(args, scratch, durability, None).await
    }

    /// The same over mutual TLS with access control, as `ilc-server certs` sets them up.
    async fn start_tls(
        args: &Args,
        scratch: &Path,
        durability: Durability,
    ) -> anyhow::Result<Plant> {
        let certs = tempfile::tempdir_in(scratch)?;
        let written = certs::write(&CertsArgs {
            out: certs.path().join("lab"),
            plant: vec!["ax0".into()],
            viewer: vec![],
            admin: vec![],
            server: vec![],
            endpoint: "tls/127.0.0.1:7447".into(),
            namespace: ilc_proto::DEFAULT_NAMESPACE.into(),
        })?;
        let mut plant =
            Plant::start_with(args, scratch, durability, Some((&written, certs.path()))).await?;
        plant._certs = Some(certs);
        Ok(plant)
    }

    async fn start_with(
        args: &Args,
        scratch: &Path,
        durability: Durability,
        tls: Option<(&Written, &Path)>,
    ) -> anyhow::Result<Plant> {
        let (mut config, dir) = server_config(scratch, durability, 1, args.n)?;
        if let Some((written, _)) = tls {
            config.link.listen = vec!["tls/127.0.0.1:0".into()];
            let certs::Enforcer::Server(file) = &written.enforcer else {
                anyhow::bail!("a lab without --server is enforced by its server");
            };
            config.link.zenoh_config = Some(file.clone());
        }
        let server = Server::start(config).await?;
        let link = match tls {
            None => client_of(&server.locators()[0]).await?,
            Some((written, _)) => {
                let mut config = LinkConfig::client(&server.locators()[0]);
                config.timeout = Duration::from_secs(60);
                config.zenoh_config = Some(written.subject_configs[0].1.clone());
                Link::open(config).await?
            }
        };
        let key = link.keys().trial("ax0");
        let input = next(
            &link,
            &key,
            InputRequest {
                axis: "ax0".into(),
                task: None,
            }
            .into(),
        )
        .await?;
        Ok(Plant {
            server,
            link,
            key,
            input,
            _dir: dir,
            _certs: None,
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
    /// `relaxed` over mutual TLS with access control.
    pub relaxed_tls: Samples,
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
    let mut relaxed_tls = Plant::start_tls(args, scratch, Durability::Relaxed).await?;
    let mut times: [Vec<Duration>; 11] = Default::default();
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
            relaxed_tls.sample().await?,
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
    relaxed_tls.stop().await?;
    let [echo, link_echo, handoff_echo, fsync, codec, axis_task, durable, lazy, immediate, relaxed, relaxed_tls] =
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
        relaxed_tls,
    })
}
