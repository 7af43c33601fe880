//! The server end to end over Zenoh loopback, beside the two costs it cannot avoid: a raw Zenoh
//! echo of the same payload sizes and one write + fsync of the bytes one trial stores.
//!
//! ```text
//! cargo bench -p ilc-server --bench network
//! cargo bench -p ilc-server --bench network -- --samples 2000 --trials 100 --skip-memory
//! cargo bench -p ilc-server --bench network -- --memory-only --mem-plants 100
//! ```
//!
//! Prints: the trial round trip (plant report → next input) p50/p99 with immediate and
//! relaxed durability beside its baselines, and relaxed over mutual TLS with access control
//! (what `ilc-server certs` sets up) against plain TCP; where a round trip goes (the plant's link, the
//! server's two hand-offs and its reply send, timed on an echo that does no work, and the
//! server's parts timed alone: codec, the axis task's learning and encoding, store commits);
//! trials per second with 1 and 64 axes; and the resident memory of a real `ilc-server`
//! process holding 1000 axes. Each target is printed beside its figure, met or MISSED.
//! State directories are made under `CARGO_TARGET_TMPDIR`, on the project's disk.

mod echo;
mod fsync;
mod in_process;
mod memory;
mod parts;
mod report;
mod round_trip;
mod schedstat;
mod throughput;
mod trial;

use std::path::Path;

use clap::Parser;
use ilc_proto::codec;
use ilc_server::Durability;

use crate::report::{
    figure_row, latency_header, latency_row, load_average, mount_of, target_header, target_row,
};
use crate::trial::{input_of, report_of, stored_bytes_per_trial};

#[derive(Parser)]
struct Args {
    /// Samples per trial.
    #[arg(long, default_value_t = 2000)]
    n: usize,
    /// Timed samples of each latency (after the warm-up); the baselines, the echoes, the
    /// server's parts and both round trips are taken in turn, one sample each.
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
    /// Plants of the memory run driven at once, the next ones after they finish (default:
    /// one per axis); fewer tells the axes' own memory from that of the trials in flight.
    #[arg(long)]
    mem_plants: Option<usize>,
    #[arg(long)]
    skip_memory: bool,
    /// The memory run alone.
    #[arg(long, conflicts_with = "skip_memory")]
    memory_only: bool,
    /// Passed by `cargo bench`; ignored.
    #[arg(long, hide = true)]
    bench: bool,
}

/// Immediate round trip p50 over (echo p50 + fsync p50).
const IMMEDIATE_OVER_BASELINE: f64 = 1.3;
/// Relaxed round trip p50 over echo p50.
const RELAXED_OVER_ECHO: f64 = 1.5;
/// Relaxed round trip p50 over mutual TLS with access control, over plain TCP's.
const TLS_OVER_TCP: f64 = 1.15;
/// Bytes written to disk per trial over the bytes the trial itself stores (its record, its
/// signals and the axis's new state): what redb's pages add.
const WRITTEN_OVER_STORED: f64 = 1.5;
/// Trials per second with 64 axes, immediate durability.
const TRIALS_PER_S_64_AXES: f64 = 5000.0;
/// VmRSS after the trials and VmHWM of a server with 1000 axes.
const RSS_MB_1000_AXES: f64 = 250.0;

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

    let stored_bytes = stored_bytes_per_trial(args.n)?;
    if !args.memory_only {
        latency_and_throughput(&args, scratch, stored_bytes).await?;
    }
    if !args.skip_memory {
        let mem = memory::memory(&args, scratch).await?;
        let plants = args.mem_plants.unwrap_or(args.mem_axes).min(args.mem_axes);
        target_header("server resident memory (MB)");
        figure_row(
            &format!("{} axes loaded, before any trial (VmRSS)", args.mem_axes),
            &format!("{:.0}", mem.loaded_rss_mb),
        );
        let measured = [
            (
                format!("after {} trials on every axis (VmRSS)", args.mem_trials),
                mem.rss_mb,
            ),
            ("peak during the run (VmHWM)".to_string(), mem.hwm_mb),
        ];
        for (label, mb) in measured {
            if args.mem_axes == 1000 && plants == 1000 {
                let target = format!("< {RSS_MB_1000_AXES:.0}");
                target_row(&label, &format!("{mb:.0}"), &target, mb < RSS_MB_1000_AXES);
            } else {
                figure_row(&label, &format!("{mb:.0}"));
            }
        }
        figure_row(
            &format!("trials/s of that run, {plants} plants at once"),
            &format!("{:.0}", mem.rate),
        );
        println!(
            "  server CPU {:.3} ms a trial, waiting for a CPU {:.3} ms",
            mem.server_cpu_ms, mem.server_waiting_ms
        );
        println!(
            "history of axis m0 served back: {} records; store file {:.0} MB",
            mem.history_records, mem.store_mb
        );
        let ratio = mem.written_per_trial / stored_bytes as f64;
        target_row(
            &format!(
                "written to disk a trial (/proc io: {:.1} KB) / its own {:.1} KB",
                mem.written_per_trial / 1024.0,
                stored_bytes as f64 / 1024.0
            ),
            &format!("{ratio:.2}"),
            &format!("≤ {WRITTEN_OVER_STORED:.1}"),
            ratio <= WRITTEN_OVER_STORED,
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

/// Every part of the bench but the memory run.
async fn latency_and_throughput(
    args: &Args,
    scratch: &Path,
    stored_bytes: usize,
) -> anyhow::Result<()> {
    let report_bytes = codec::encode(&report_of(&input_of(args.n), 0.9))?.len();
    let reply_bytes = codec::encode(&input_of(args.n).into())?.len();
    let l = round_trip::latencies(args, scratch, report_bytes, reply_bytes, stored_bytes).await?;

    latency_header("latency (ms)");
    latency_row(
        &format!("raw zenoh echo {report_bytes} B → {reply_bytes} B"),
        &l.echo,
    );
    latency_row(&format!("write + fsync {stored_bytes} B"), &l.fsync);
    latency_row("trial round trip, immediate", &l.immediate);
    latency_row("trial round trip, relaxed", &l.relaxed);
    latency_row("trial round trip, relaxed, mTLS + ACL", &l.relaxed_tls);
    println!();
    latency_header("where a round trip goes (ms)");
    latency_row("echo via the plant's Link::request", &l.link_echo);
    latency_row("  and through the server's two hand-offs", &l.handoff_echo);
    latency_row(
        "    hand-off 1: query callback → axis task",
        &l.hops.to_task,
    );
    latency_row("    hand-off 2: axis task → committer", &l.hops.to_thread);
    latency_row("    reply send from the committer thread", &l.hops.send);
    for (name, samples) in parts::NAMES.iter().zip(&l.parts) {
        latency_row(name, samples);
    }
    println!();

    let ratio_immediate = l.immediate.p50() / (l.echo.p50() + l.fsync.p50());
    let ratio_relaxed = l.relaxed.p50() / l.echo.p50();
    target_header("ratio (p50)");
    target_row(
        "immediate / (echo + fsync)",
        &format!("{ratio_immediate:.2}"),
        &format!("≤ {IMMEDIATE_OVER_BASELINE:.2}"),
        ratio_immediate <= IMMEDIATE_OVER_BASELINE,
    );
    target_row(
        "relaxed / echo",
        &format!("{ratio_relaxed:.2}"),
        &format!("≤ {RELAXED_OVER_ECHO:.2}"),
        ratio_relaxed <= RELAXED_OVER_ECHO,
    );
    let ratio_tls = l.relaxed_tls.p50() / l.relaxed.p50();
    target_row(
        "relaxed over mTLS + ACL / over TCP",
        &format!("{ratio_tls:.2}"),
        &format!("≤ {TLS_OVER_TCP:.2}"),
        ratio_tls <= TLS_OVER_TCP,
    );
    println!();

    target_header("throughput (trials/s)");
    for durability in [Durability::Immediate, Durability::Relaxed] {
        for axes in [1, args.axes] {
            let trials = if axes == 1 {
                args.trials * args.axes as u64
            } else {
                args.trials
            };
            let t = throughput::throughput(args, scratch, durability, axes, trials).await?;
            let label = format!(
                "{axes} {} × {trials} trials, {}",
                if axes == 1 { "axis" } else { "axes" },
                name(durability)
            );
            let rate = format!("{:.0}", t.trials_per_s);
            if axes == 64 && durability == Durability::Immediate {
                let target = format!("≥ {TRIALS_PER_S_64_AXES:.0}");
                let met = t.trials_per_s >= TRIALS_PER_S_64_AXES;
                target_row(&label, &rate, &target, met);
            } else {
                figure_row(&label, &rate);
            }
            println!(
                "  CPU {:.3} ms a trial (server and plants), waiting for a CPU {:.3} ms",
                t.cpu_ms, t.waiting_ms
            );
        }
    }
    println!();

    Ok(())
}
