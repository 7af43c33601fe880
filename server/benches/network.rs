//! The server end to end over Zenoh loopback, beside the two costs it cannot avoid: a raw Zenoh
//! echo of the same payload sizes and one write + fsync of the bytes one trial stores.
//!
//! ```text
//! cargo bench -p ilc-server --bench network
//! cargo bench -p ilc-server --bench network -- --samples 2000 --trials 100 --skip-memory
//! ```
//!
//! Prints one table: trial round trip (plant report → next input) p50/p99 with full and
//! relaxed durability and their ratios to the baselines, the server's parts timed alone
//! (learning step, codec, store commit, the link's blocking-pool hops), trials per second
//! with 1 and 64 axes, and the resident memory of a real `ilc-server` process holding 1000
//! axes. State directories are made under `CARGO_TARGET_TMPDIR`, on the project's disk.

use std::io::{BufRead, BufReader, Write as _};
use std::os::unix::fs::FileExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{bail, Context};
use clap::Parser;
use ilc_link::{Link, LinkConfig};
use ilc_proto::{
    codec, AxisConfig, HistoryRequest, InputRequest, Message, NextInput, ReferenceSpec,
    StageBounds, StopRule, SweepEnd, TrialRecord, TrialReport,
};
use ilc_server::axis::{Axis, Outcome};
use ilc_server::store::{Store, Write};
use ilc_server::{Durability, Server, ServerConfig};
use zenoh::qos::CongestionControl;
use zenoh::query::ConsolidationMode;
use zenoh::Wait;

#[derive(Parser)]
struct Args {
    /// Samples per trial.
    #[arg(long, default_value_t = 2000)]
    n: usize,
    /// Timed samples of each latency (after the warm-up); echo, fsync and both round trips
    /// are taken in turn.
    #[arg(long, default_value_t = 1000)]
    samples: usize,
    /// Untimed round trips before each measurement.
    #[arg(long, default_value_t = 50)]
    warmup: usize,
    /// Concurrent axes of the throughput run.
    #[arg(long, default_value_t = 64)]
    axes: usize,
    /// Trials per axis in the throughput runs (the 1-axis run does `axes` times as many).
    #[arg(long, default_value_t = 50)]
    trials: u64,
    /// Axes of the memory run (a separate `ilc-server` process).
    #[arg(long, default_value_t = 1000)]
    mem_axes: usize,
    /// Trials on every axis of the memory run.
    #[arg(long, default_value_t = 20)]
    mem_trials: u64,
    #[arg(long)]
    skip_memory: bool,
    /// Passed by `cargo bench`; ignored.
    #[arg(long, hide = true)]
    bench: bool,
}

#[tokio::main(flavor = "multi_thread")]
async fn main() -> anyhow::Result<()> {
    let args = Args::parse();
    let scratch = Path::new(env!("CARGO_TARGET_TMPDIR"));
    std::fs::create_dir_all(scratch)?;
    println!("ilc-server network bench, N = {}", args.n);
    println!(
        "machine: {} cores, load average at start {}, state dir on {}",
        std::thread::available_parallelism().map_or(0, |n| n.get()),
        std::fs::read_to_string("/proc/loadavg")
            .unwrap_or_default()
            .split_whitespace()
            .take(3)
            .collect::<Vec<_>>()
            .join(" "),
        mount_of(scratch)
    );
    println!();

    let report_bytes = codec::encode(&report_of(&input_of(args.n), 0.9))?.len();
    let reply_bytes = codec::encode(&input_of(args.n).into())?.len();
    let stored_bytes = stored_bytes_per_trial(args.n)?;

    let mut rows = Vec::new();
    let Latencies {
        echo,
        fsync,
        immediate,
        relaxed,
    } = latencies(&args, scratch, report_bytes, reply_bytes, stored_bytes).await?;
    rows.push(row(
        &format!("raw zenoh echo {report_bytes} B → {reply_bytes} B"),
        &echo,
    ));
    let link_echo = link_echo(&args).await?;
    rows.push(row(
        "  echo via Link::request, blocking-pool reply",
        &link_echo,
    ));
    rows.push(row(&format!("write + fsync {stored_bytes} B"), &fsync));
    let parts = server_parts(&args, scratch)?;
    rows.push(row(
        "  server part: learning step (law, stats)",
        &parts.learn,
    ));
    rows.push(row(
        "  server part: codec, both messages, both ends",
        &parts.codec,
    ));
    rows.push(row(
        "  server part: store commit, immediate",
        &parts.commit_immediate,
    ));
    rows.push(row(
        "  server part: store commit, relaxed",
        &parts.commit_relaxed,
    ));
    rows.push(row("trial round trip, immediate", &immediate));
    rows.push(row("trial round trip, relaxed", &relaxed));

    println!(
        "{:<44} {:>9} {:>9} {:>9} {:>7}",
        "latency (ms)", "p50", "p99", "mean", "samples"
    );
    for r in rows {
        println!("{r}");
    }
    println!();
    let ratio_immediate = immediate.p50() / (echo.p50() + fsync.p50());
    let ratio_relaxed = relaxed.p50() / echo.p50();
    println!("{:<44} {:>9} {:>9}", "ratio (p50)", "measured", "aim");
    println!(
        "{:<44} {:>9.2} {:>9} {}",
        "immediate / (echo + fsync)",
        ratio_immediate,
        "≤ 1.20",
        verdict(ratio_immediate <= 1.2)
    );
    println!(
        "{:<44} {:>9.2} {:>9} {}",
        "relaxed / echo",
        ratio_relaxed,
        "≤ 1.20",
        verdict(ratio_relaxed <= 1.2)
    );
    println!();

    println!(
        "{:<44} {:>9} {:>9}",
        "throughput (trials/s)", "measured", "aim"
    );
    for durability in [Durability::Immediate, Durability::Relaxed] {
        for axes in [1, args.axes] {
            let trials = if axes == 1 {
                args.trials * args.axes as u64
            } else {
                args.trials
            };
            let rate = throughput(&args, scratch, durability, axes, trials).await?;
            let aim = (axes == 64 && durability == Durability::Immediate).then_some(3000.0);
            println!(
                "{:<44} {:>9.0} {:>9} {}",
                format!(
                    "{axes} {} × {trials} trials, {}",
                    if axes == 1 { "axis" } else { "axes" },
                    name(durability)
                ),
                rate,
                aim.map_or(String::new(), |a| format!("≥ {a:.0}")),
                aim.map_or("", |a| verdict(rate >= a))
            );
        }
    }
    println!();

    if !args.skip_memory {
        let mem = memory(&args, scratch).await?;
        println!(
            "{:<44} {:>9} {:>9}",
            "server resident memory (MB)", "measured", "aim"
        );
        println!(
            "{:<44} {:>9.0}",
            format!("{} axes loaded, before any trial (VmRSS)", args.mem_axes),
            mem.loaded_rss_mb
        );
        println!(
            "{:<44} {:>9.0} {:>9} {}",
            format!("after {} trials on every axis (VmRSS)", args.mem_trials),
            mem.rss_mb,
            "< 300",
            verdict(mem.rss_mb < 300.0)
        );
        println!(
            "{:<44} {:>9.0} {:>9} {}",
            "peak during the run (VmHWM)",
            mem.hwm_mb,
            "< 300",
            verdict(mem.hwm_mb < 300.0)
        );
        println!(
            "{:<44} {:>9.0}",
            format!("trials/s of the memory run ({} plants)", args.mem_axes),
            mem.rate
        );
        println!(
            "history of axis m0 served back: {} records; store file {:.0} MB",
            mem.history_records, mem.store_mb
        );
    }
    println!(
        "load average at end {}",
        std::fs::read_to_string("/proc/loadavg")
            .unwrap_or_default()
            .split_whitespace()
            .take(3)
            .collect::<Vec<_>>()
            .join(" ")
    );
    Ok(())
}

/// Round trips in milliseconds, sorted.
struct Samples(Vec<f64>);

impl Samples {
    fn new(mut durations: Vec<Duration>) -> Samples {
        durations.sort();
        Samples(durations.iter().map(|d| d.as_secs_f64() * 1e3).collect())
    }

    fn quantile(&self, q: f64) -> f64 {
        self.0[((self.0.len() - 1) as f64 * q).round() as usize]
    }

    fn p50(&self) -> f64 {
        self.quantile(0.5)
    }

    fn mean(&self) -> f64 {
        self.0.iter().sum::<f64>() / self.0.len() as f64
    }
}

fn row(label: &str, s: &Samples) -> String {
    format!(
        "{label:<44} {:>9.3} {:>9.3} {:>9.3} {:>7}",
        s.p50(),
        s.quantile(0.99),
        s.mean(),
        s.0.len()
    )
}

fn verdict(met: bool) -> &'static str {
    if met {
        "met"
    } else {
        "MISSED"
    }
}

fn name(d: Durability) -> &'static str {
    match d {
        Durability::Immediate => "immediate",
        Durability::Relaxed => "relaxed",
    }
}

fn axis_config(id: String, n: usize) -> AxisConfig {
    AxisConfig {
        id,
        law: ilc_core::law::grammar::preset("ag-mfiic").expect("a preset"),
        reference: ReferenceSpec::Chirp {
            amplitude: 1.0,
            f0: 0.0,
            f1: 100.0,
            n,
            sample_period: 1e-3,
            sweep_end: SweepEnd::TrialEnd,
        },
        stages: StageBounds::default(),
        stop: StopRule::default(),
    }
}

/// A stand-in input of the right shape, for payload sizes.
fn input_of(n: usize) -> NextInput {
    let axis = Axis::create(axis_config("ax0".into(), n)).expect("a valid axis");
    axis.current().clone()
}

/// The plant: y = gain·u for the input it was given.
fn report_of(input: &NextInput, gain: f64) -> Message {
    TrialReport {
        axis: input.axis.clone(),
        iteration: input.iteration,
        y: input.u.iter().map(|u| gain * u).collect(),
        y_clean: None,
    }
    .into()
}

/// What the server does for one trial, each part timed alone on this thread.
struct Parts {
    learn: Samples,
    codec: Samples,
    commit_immediate: Samples,
    commit_relaxed: Samples,
}

fn server_parts(args: &Args, scratch: &Path) -> anyhow::Result<Parts> {
    // One store per durability: a durable commit after relaxed ones on the same file would
    // also pay for theirs.
    let dirs = [
        tempfile::tempdir_in(scratch)?,
        tempfile::tempdir_in(scratch)?,
    ];
    let stores = [Store::open(dirs[0].path())?, Store::open(dirs[1].path())?];
    let mut axis = Axis::create(axis_config("ax0".into(), args.n))?;
    for store in &stores {
        store.commit(&[axis_write(&axis)?], true)?;
    }
    let (mut learn, mut codec_t, mut immediate, mut relaxed) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for i in 0..args.warmup + args.samples {
        let report = report_of(axis.current(), 0.9);
        let start = Instant::now();
        let bytes = codec::encode(&report)?;
        let Message::TrialReport(report) = codec::decode(&bytes)? else {
            bail!("decoded another message");
        };
        let reply = codec::encode(&axis.current().clone().into())?;
        codec::decode(&reply)?;
        let coded = start.elapsed();
        let start = Instant::now();
        // The axis task's share: learn, then encode the stored state and the reply.
        let Outcome::Learned(record) = axis.handle_report(&report, 0)? else {
            bail!("a fresh report was not learned");
        };
        let writes = trial_writes(&axis, &record)?;
        codec::encode_next_input(axis.current())?;
        let learned = start.elapsed();
        let start = Instant::now();
        stores[0].commit(&writes, true)?;
        let durable = start.elapsed();
        let start = Instant::now();
        stores[1].commit(&writes, false)?;
        let lazy = start.elapsed();
        if i >= args.warmup {
            learn.push(learned);
            codec_t.push(coded);
            immediate.push(durable);
            relaxed.push(lazy);
        }
    }
    Ok(Parts {
        learn: Samples::new(learn),
        codec: Samples::new(codec_t),
        commit_immediate: Samples::new(immediate),
        commit_relaxed: Samples::new(relaxed),
    })
}

/// Bytes one accepted trial puts in the store: its history record and the axis state.
fn stored_bytes_per_trial(n: usize) -> anyhow::Result<usize> {
    let mut axis = Axis::create(axis_config("ax0".into(), n))?;
    let mut bytes = 0;
    for _ in 0..3 {
        let Message::TrialReport(report) = report_of(axis.current(), 0.9) else {
            unreachable!()
        };
        let Outcome::Learned(record) = axis.handle_report(&report, 0)? else {
            bail!("a fresh report was not learned");
        };
        let stored = axis.stored()?;
        bytes = codec::encode_value(&record)?.len() + stored.record.len() + stored.law.len();
    }
    Ok(bytes)
}

fn axis_write(axis: &Axis) -> anyhow::Result<Write> {
    Ok(Write::Axis {
        id: axis.id().to_string(),
        stored: axis.stored()?,
    })
}

/// The writes the server makes for one learned trial.
fn trial_writes(axis: &Axis, record: &TrialRecord) -> anyhow::Result<[Write; 2]> {
    Ok([
        Write::Trial {
            axis: axis.id().to_string(),
            iteration: record.iteration,
            record: codec::encode_value(record)?,
        },
        axis_write(axis)?,
    ])
}

/// A listening peer and a client connected to it, configured exactly as server and plant.
async fn link_pair() -> anyhow::Result<(Link, Link)> {
    let server = Link::open(LinkConfig::listener("tcp/127.0.0.1:0")).await?;
    let client = Link::open(LinkConfig::client(server.locators()[0].clone())).await?;
    Ok((server, client))
}

/// A queryable answering every query with `reply_bytes` bytes, and a client sending
/// `report_bytes`-byte queries to it with the congestion control the link uses.
struct Echo {
    server: Link,
    client: Link,
    responder: tokio::task::JoinHandle<()>,
    payload: Vec<u8>,
    reply_bytes: usize,
}

const ECHO_KEY: &str = "bench/echo";

impl Echo {
    async fn start(report_bytes: usize, reply_bytes: usize) -> anyhow::Result<Echo> {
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

    async fn sample(&self) -> anyhow::Result<Duration> {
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

    async fn stop(self) -> anyhow::Result<()> {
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
async fn link_echo(args: &Args) -> anyhow::Result<Samples> {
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

/// Overwrites `bytes` bytes of a file in `dir` and fsyncs it, as a store commit of that size
/// would (redb rewrites pages of a file whose size has settled).
struct Fsync {
    _dir: tempfile::TempDir,
    file: std::fs::File,
    data: Vec<u8>,
}

impl Fsync {
    fn start(dir: &Path, bytes: usize) -> anyhow::Result<Fsync> {
        let dir = tempfile::tempdir_in(dir)?;
        let file = std::fs::File::create(dir.path().join("fsync.bin"))?;
        Ok(Fsync {
            _dir: dir,
            file,
            data: vec![3u8; bytes],
        })
    }

    fn sample(&self) -> anyhow::Result<Duration> {
        let start = Instant::now();
        self.file.write_all_at(&self.data, 0)?;
        self.file.sync_all()?;
        Ok(start.elapsed())
    }
}

fn server_config(
    scratch: &Path,
    durability: Durability,
    axes: usize,
    n: usize,
) -> anyhow::Result<(ServerConfig, tempfile::TempDir)> {
    let dir = tempfile::tempdir_in(scratch)?;
    let mut config = ServerConfig::embedded_default();
    config.link = LinkConfig::listener("tcp/127.0.0.1:0");
    config.state_dir = dir.path().to_path_buf();
    config.durability = durability;
    config.axes = (0..axes)
        .map(|i| axis_config(format!("ax{i}"), n))
        .collect();
    Ok((config, dir))
}

async fn client_of(locator: &str) -> anyhow::Result<Link> {
    let mut config = LinkConfig::client(locator);
    config.timeout = Duration::from_secs(60);
    Ok(Link::open(config).await?)
}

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
struct Latencies {
    echo: Samples,
    fsync: Samples,
    immediate: Samples,
    relaxed: Samples,
}

async fn latencies(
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

/// Trials per second with one plant task per axis, all through one client session.
async fn throughput(
    args: &Args,
    scratch: &Path,
    durability: Durability,
    axes: usize,
    trials: u64,
) -> anyhow::Result<f64> {
    let (config, _dir) = server_config(scratch, durability, axes, args.n)?;
    let server = Server::start(config).await?;
    let link = Arc::new(client_of(&server.locators()[0]).await?);
    let rate = drive(&link, (0..axes).map(|i| format!("ax{i}")), trials).await?;
    Arc::try_unwrap(link)
        .map_err(|_| anyhow::anyhow!("link still shared"))?
        .close()
        .await?;
    server.shutdown().await?;
    Ok(rate)
}

/// Runs `trials` trials on every axis concurrently; trials per second.
async fn drive(
    link: &Arc<Link>,
    axes: impl Iterator<Item = String>,
    trials: u64,
) -> anyhow::Result<f64> {
    let start = Instant::now();
    let plants: Vec<_> = axes
        .map(|axis| tokio::spawn(plant(link.clone(), axis, trials)))
        .collect();
    let count = plants.len() as u64;
    for p in plants {
        p.await??;
    }
    Ok((count * trials) as f64 / start.elapsed().as_secs_f64())
}

async fn plant(link: Arc<Link>, axis: String, trials: u64) -> anyhow::Result<()> {
    let key = link.keys().trial(&axis);
    let mut input = next(&link, &key, InputRequest { axis }.into()).await?;
    for _ in 0..trials {
        input = next(&link, &key, report_of(&input, 0.9)).await?;
    }
    Ok(())
}

async fn next(link: &Link, key: &str, msg: Message) -> anyhow::Result<NextInput> {
    match link.request(key, &msg).await? {
        Message::NextInput(n) => Ok(n),
        other => bail!("expected NextInput, got {}", other.name()),
    }
}

struct Memory {
    loaded_rss_mb: f64,
    rss_mb: f64,
    hwm_mb: f64,
    rate: f64,
    history_records: usize,
    store_mb: f64,
}

/// The real `ilc-server` binary with `mem_axes` axes from its file, driven from here.
async fn memory(args: &Args, scratch: &Path) -> anyhow::Result<Memory> {
    let binary = server_binary()?;
    let dir = tempfile::tempdir_in(scratch)?;
    let port = std::net::TcpListener::bind("127.0.0.1:0")?
        .local_addr()?
        .port();
    let mut toml = format!(
        "namespace = \"ilc\"\nstate_dir = \"{}\"\n\n[zenoh]\nmode = \"peer\"\n\
         listen = [\"tcp/127.0.0.1:{port}\"]\n",
        dir.path().join("state").display()
    );
    for i in 0..args.mem_axes {
        toml.push_str(&format!(
            "\n[[axis]]\nid = \"m{i}\"\nlaw = \"ag-mfiic\"\nreference = {{ kind = \"chirp\", \
             amplitude = 1.0, f0 = 0.0, f1 = 100.0, n = {}, sample_period = 0.001 }}\n",
            args.n
        ));
    }
    let config = dir.path().join("server.toml");
    std::fs::write(&config, toml)?;
    let mut server = ServerProcess::start(&binary, &config)?;
    let pid = server.child.id();
    let loaded = proc_status_kb(pid, "VmRSS")?;

    let link = Arc::new(client_of(&format!("tcp/127.0.0.1:{port}")).await?);
    let rate = drive(
        &link,
        (0..args.mem_axes).map(|i| format!("m{i}")),
        args.mem_trials,
    )
    .await?;
    let history = link
        .request(
            &link.keys().history("m0"),
            &HistoryRequest {
                axis: "m0".into(),
                from: 1,
                to: None,
            }
            .into(),
        )
        .await?;
    let history_records = match history {
        Message::History(h) => h.records.len(),
        other => bail!("expected History, got {}", other.name()),
    };
    // Let the server drop what the finished queries held before reading its memory.
    tokio::time::sleep(Duration::from_millis(500)).await;
    let rss = proc_status_kb(pid, "VmRSS")?;
    let hwm = proc_status_kb(pid, "VmHWM")?;
    let store_mb = std::fs::metadata(dir.path().join("state").join(ilc_server::store::DB_FILE))
        .map_or(0.0, |m| m.len() as f64 / 1e6);
    Arc::try_unwrap(link)
        .map_err(|_| anyhow::anyhow!("link still shared"))?
        .close()
        .await?;
    server.stop()?;
    let mb = |kb: u64| kb as f64 / 1024.0;
    Ok(Memory {
        loaded_rss_mb: mb(loaded),
        rss_mb: mb(rss),
        hwm_mb: mb(hwm),
        rate,
        history_records,
        store_mb,
    })
}

/// `target/release/ilc-server`, built now so it matches this source.
fn server_binary() -> anyhow::Result<PathBuf> {
    let manifest = Path::new(env!("CARGO_MANIFEST_DIR"));
    let target = std::env::var_os("CARGO_TARGET_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| manifest.parent().expect("a workspace").join("target"));
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    eprintln!("building the ilc-server binary (release) for the memory run");
    let status = Command::new(&cargo)
        .args([
            "build",
            "--release",
            "-p",
            "ilc-server",
            "--bin",
            "ilc-server",
        ])
        .current_dir(manifest)
        .status()
        .with_context(|| format!("running {cargo} build"))?;
    let binary = target.join("release").join("ilc-server");
    if !status.success() || !binary.exists() {
        bail!(
            "no ilc-server binary at {}; build it with `cargo build --release -p ilc-server` \
             or pass --skip-memory",
            binary.display()
        );
    }
    Ok(binary)
}

/// A server child process, killed if the bench fails half-way.
struct ServerProcess {
    child: Child,
}

impl ServerProcess {
    fn start(binary: &Path, config: &Path) -> anyhow::Result<ServerProcess> {
        let mut child = Command::new(binary)
            .arg("--config")
            .arg(config)
            .env("RUST_LOG", "warn")
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .stdin(Stdio::null())
            .spawn()
            .with_context(|| format!("starting {}", binary.display()))?;
        let stdout = child.stdout.take().expect("piped stdout");
        let mut process = ServerProcess { child };
        let mut lines = BufReader::new(stdout).lines();
        loop {
            match lines.next() {
                Some(Ok(line)) if line.contains("ilc-server listening on") => break,
                Some(Ok(_)) => continue,
                _ => {
                    let status = process.child.wait()?;
                    bail!("ilc-server exited ({status}) before listening");
                }
            }
        }
        std::thread::spawn(move || lines.for_each(drop));
        Ok(process)
    }

    /// SIGTERM, then wait for the clean shutdown.
    fn stop(&mut self) -> anyhow::Result<()> {
        Command::new("kill")
            .args(["-TERM", &self.child.id().to_string()])
            .status()?;
        let status = self.child.wait()?;
        std::io::stdout().flush()?;
        if !status.success() {
            bail!("ilc-server stopped with {status}");
        }
        Ok(())
    }
}

impl Drop for ServerProcess {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

fn proc_status_kb(pid: u32, field: &str) -> anyhow::Result<u64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status"))?;
    status
        .lines()
        .find_map(|l| l.strip_prefix(field)?.strip_prefix(':'))
        .and_then(|v| v.split_whitespace().next()?.parse().ok())
        .with_context(|| format!("no {field} in /proc/{pid}/status"))
}

/// "device (fstype) at mountpoint" of the filesystem holding `path`.
fn mount_of(path: &Path) -> String {
    let path = path.canonicalize().unwrap_or_else(|_| path.to_path_buf());
    let mounts = std::fs::read_to_string("/proc/self/mounts").unwrap_or_default();
    mounts
        .lines()
        .filter_map(|l| {
            let mut f = l.split_whitespace();
            Some((f.next()?, f.next()?, f.next()?))
        })
        .filter(|(_, at, _)| path.starts_with(at))
        .max_by_key(|(_, at, _)| at.len())
        .map_or("?".into(), |(dev, at, fs)| format!("{dev} ({fs}) at {at}"))
}

fn zerr(e: impl std::fmt::Display) -> anyhow::Error {
    anyhow::anyhow!("zenoh: {e}")
}
