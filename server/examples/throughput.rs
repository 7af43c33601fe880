//! Trials per second through the whole server (Zenoh loopback, learning, group commit) and
//! resident memory, with one simulated plant per axis in this same process.
//!
//! ```text
//! cargo run --release -p ilc-server --example throughput -- --axes 64 --n 2000 --trials 200
//! cargo run --release -p ilc-server --example throughput -- --axes 64 --durability relaxed
//! cargo run --release -p ilc-server --example throughput -- --axes 1000 --n 2000 --trials 5
//! ```

use std::sync::Arc;
use std::time::{Duration, Instant};

use clap::Parser;
use ilc_link::{Link, LinkConfig};
use ilc_proto::{
    AxisConfig, InputRequest, LawSpec, Message, NextInput, ReferenceSpec, StageBounds, StopRule,
    TrialReport,
};
use ilc_server::{Durability, Server, ServerConfig};

#[derive(Parser)]
struct Args {
    #[arg(long, default_value_t = 64)]
    axes: usize,
    /// Samples per trial.
    #[arg(long, default_value_t = 2000)]
    n: usize,
    /// Trials per axis.
    #[arg(long, default_value_t = 200)]
    trials: u64,
    #[arg(long, value_parser = ["immediate", "relaxed"], default_value = "immediate")]
    durability: String,
}

#[tokio::main(flavor = "multi_thread")]
async fn main() -> anyhow::Result<()> {
    let args = Args::parse();
    let dir = tempfile::tempdir()?;
    let mut config = ServerConfig::embedded_default();
    config.link = LinkConfig::listener("tcp/127.0.0.1:0");
    config.state_dir = dir.path().to_path_buf();
    config.durability = match args.durability.as_str() {
        "relaxed" => Durability::Relaxed,
        _ => Durability::Immediate,
    };
    config.axes = (0..args.axes)
        .map(|i| AxisConfig {
            id: format!("ax{i}"),
            law: LawSpec::ag_mfiic(),
            reference: ReferenceSpec::Chirp {
                amplitude: 1.0,
                f0: 0.0,
                f1: 100.0,
                n: args.n,
                sample_period: 1e-3,
            },
            stages: StageBounds::default(),
            stop: StopRule::default(),
        })
        .collect();
    let server = Server::start(config).await?;
    let rss_idle = rss_kb();
    let mut link_config = LinkConfig::client(server.locators()[0].clone());
    link_config.timeout = Duration::from_secs(30);
    let link = Arc::new(Link::open(link_config).await?);

    let start = Instant::now();
    let plants: Vec<_> = (0..args.axes)
        .map(|i| tokio::spawn(plant(link.clone(), format!("ax{i}"), args.trials)))
        .collect();
    for p in plants {
        p.await??;
    }
    let elapsed = start.elapsed().as_secs_f64();
    let total = args.axes as u64 * args.trials;
    println!(
        "{} axes × {} trials of N = {} ({}): {total} trials in {elapsed:.2} s = {:.0} trials/s",
        args.axes,
        args.trials,
        args.n,
        args.durability,
        total as f64 / elapsed
    );
    println!(
        "resident memory: {} MB with the axes loaded, {} MB after the run (server and plants \
         together, one plant request in flight per axis)",
        rss_idle / 1024,
        rss_kb() / 1024
    );
    Arc::try_unwrap(link)
        .map_err(|_| anyhow::anyhow!("link still shared"))?
        .close()
        .await?;
    server.shutdown().await?;
    Ok(())
}

/// Drives one axis for `trials` trials through y = 0.5·u.
async fn plant(link: Arc<Link>, axis: String, trials: u64) -> anyhow::Result<()> {
    let key = link.keys().trial(&axis);
    let mut input = next(&link, &key, InputRequest { axis: axis.clone() }.into()).await?;
    for _ in 0..trials {
        let report = TrialReport {
            axis: axis.clone(),
            iteration: input.iteration,
            y: input.u.iter().map(|u| 0.5 * u).collect(),
            y_clean: None,
        };
        input = next(&link, &key, report.into()).await?;
    }
    Ok(())
}

async fn next(link: &Link, key: &str, msg: Message) -> anyhow::Result<NextInput> {
    match link.request(key, &msg).await? {
        Message::NextInput(n) => Ok(n),
        other => anyhow::bail!("expected NextInput, got {}", other.name()),
    }
}

fn rss_kb() -> u64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmRSS:"))
                .and_then(|l| l.split_whitespace().nth(1)?.parse().ok())
        })
        .unwrap_or(0)
}
