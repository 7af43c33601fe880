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

mod echo;
mod fsync;
mod in_process;
mod memory;
mod parts;
mod report;
mod round_trip;
mod throughput;
mod trial;

use std::path::Path;

use clap::Parser;
use ilc_proto::codec;
use ilc_server::Durability;

use crate::report::{latency_header, latency_row, load_average, mount_of, verdict};
use crate::round_trip::Latencies;
use crate::trial::{input_of, report_of, stored_bytes_per_trial};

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
        load_average(),
        mount_of(scratch)
    );
    println!();

    let report_bytes = codec::encode(&report_of(&input_of(args.n), 0.9))?.len();
    let reply_bytes = codec::encode(&input_of(args.n).into())?.len();
    let stored_bytes = stored_bytes_per_trial(args.n)?;

    let Latencies {
        echo,
        fsync,
        immediate,
        relaxed,
    } = round_trip::latencies(&args, scratch, report_bytes, reply_bytes, stored_bytes).await?;
    let link_echo = echo::link_echo(&args).await?;
    let parts = parts::server_parts(&args, scratch)?;
    latency_header("latency (ms)");
    latency_row(
        &format!("raw zenoh echo {report_bytes} B → {reply_bytes} B"),
        &echo,
    );
    latency_row("  echo via Link::request, blocking-pool reply", &link_echo);
    latency_row(&format!("write + fsync {stored_bytes} B"), &fsync);
    latency_row("  server part: learning step (law, stats)", &parts.learn);
    latency_row(
        "  server part: codec, both messages, both ends",
        &parts.codec,
    );
    latency_row(
        "  server part: store commit, immediate",
        &parts.commit_immediate,
    );
    latency_row(
        "  server part: store commit, relaxed",
        &parts.commit_relaxed,
    );
    latency_row("trial round trip, immediate", &immediate);
    latency_row("trial round trip, relaxed", &relaxed);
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
            let rate = throughput::throughput(&args, scratch, durability, axes, trials).await?;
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
        let mem = memory::memory(&args, scratch).await?;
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
    println!("load average at end {}", load_average());
    Ok(())
}

fn name(d: Durability) -> &'static str {
    match d {
        Durability::Immediate => "immediate",
        Durability::Relaxed => "relaxed",
    }
}
