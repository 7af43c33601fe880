//! Soak: a real `ilc-server` process driven for a long run (64 axes × 4000 trials by default,
//! 256,000 in all, with the default retention), watched for what only a long run shows:
//! memory that keeps growing, a store that keeps growing once retention prunes, and round
//! trips that get slower as the store fills.
//!
//! ```text
//! cargo bench -p ilc-server --bench soak
//! cargo bench -p ilc-server --bench soak --profile dev -- --trials 500 --sample-ms 1000
//! ```
//!
//! Prints the server's VmRSS (from `/proc/<pid>/status`), CPU and store size over time, the
//! least-squares slope of VmRSS against trials after the warm-up, the store's growth over the
//! run's second half (and what it holds, as `ilc-server store info` shows it), and the round
//! trip's p50/p99 per window of trials; each target beside its figure, met or MISSED. The plants are simulated linear
//! motors with output noise, one task per axis on one client session, reporting as fast as
//! the server answers. State directories are made under `CARGO_TARGET_TMPDIR`.

#[path = "../network/report.rs"]
mod report;
#[path = "../network/schedstat.rs"]
mod schedstat;

mod plants;
mod sampler;

use std::path::Path;
use std::process::Command;
use std::sync::atomic::AtomicU64;
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::bail;
use clap::Parser;
use ilc_link::{Link, LinkConfig};
use ilc_server::store::retention::Retention;
use ilc_tests::measure::{file_mb, proc_status_kb, Line};
use ilc_tests::{axis_toml, Rig};

use crate::report::{
    figure_row, latency_header, latency_row, load_average, mount_of, target_header, target_row,
    Samples,
};
use crate::sampler::{Sample, Sampler};

#[derive(Parser)]
struct Args {
    /// Samples per trial.
    #[arg(long, default_value_t = 2000)]
    n: usize,
    /// Axes driven at once, each by its own plant.
    #[arg(long, default_value_t = 64)]
    axes: usize,
    /// Trials on every axis.
    #[arg(long, default_value_t = 4000)]
    trials: u64,
    /// Trials of each axis per window of round trips.
    #[arg(long, default_value_t = 200)]
    window: u64,
    /// Trials of each axis left out of the memory slope (caches and arenas filling).
    #[arg(long, default_value_t = 200)]
    warmup: u64,
    /// Milliseconds between samples of the server process.
    #[arg(long, default_value_t = 2000)]
    sample_ms: u64,
    /// Passed by `cargo bench`; ignored.
    #[arg(long, hide = true)]
    bench: bool,
}

/// VmRSS slope after the warm-up, KB per 1000 trials: 10 bytes a trial, a line's months (a
/// trial a second for a year grows it by 300 MB at most). Anything a trial could leave behind
/// is larger (its history record in memory is ~100 B, its query or reply 16 KB and more).
const RSS_SLOPE_KB_PER_1000: f64 = 10.0;
/// The last window's round-trip p99 over the first's: the store (and its history table)
/// grows all run long, and a trial's cost must not grow with it.
const P99_LAST_OVER_FIRST: f64 = 1.2;
/// The store's growth over the run's second half, KB a trial:
/// what stays is each trial's history record (~120 B) and every 100th trial's signals (16·N
/// bytes / 100 = 320 B at N = 2000), against 16·N bytes and more a trial with nothing pruned.
const STORE_KB_PER_TRIAL: f64 = 1.0;
/// The axes take the paper's three laws in turn.
const LAWS: [&str; 3] = ["ag-mfiic", "ag-frf", "mfiic"];

/// The `ilc-server` binary cargo built beside this bench, in the same profile.
const SERVER: &str = env!("CARGO_BIN_EXE_ilc-server");

#[tokio::main(flavor = "multi_thread")]
async fn main() -> anyhow::Result<()> {
    let args = Args::parse();
    if args.window == 0 || args.trials < args.window || args.warmup >= args.trials {
        bail!("need 0 < --window ≤ --trials and --warmup < --trials");
    }
    let scratch = Path::new(env!("CARGO_TARGET_TMPDIR"));
    std::fs::create_dir_all(scratch)?;
    let profile = if cfg!(debug_assertions) {
        "dev"
    } else {
        "release"
    };
    println!(
        "ilc-server soak bench: {} axes × {} trials, N = {}, {profile} profile",
        args.axes, args.trials, args.n
    );
    println!(
        "machine: {} cores, load average at start {}, state dir on {}",
        std::thread::available_parallelism().map_or(0, |n| n.get()),
        load_average(),
        mount_of(scratch)
    );
    println!();

    let ids: Vec<String> = (0..args.axes).map(|i| format!("s{i}")).collect();
    let axes: String = ids
        .iter()
        .enumerate()
        .map(|(i, id)| axis_toml(id, LAWS[i % LAWS.len()], args.n))
        .collect();
    let rig = Rig::new_in(scratch, &axes)?;
    let mut command = Command::new(SERVER);
    command.env("RUST_LOG", "warn");
    let server = rig.start_server_from(command)?;
    let pid = server.child.id();
    let mut config = LinkConfig::client(rig.endpoint());
    config.timeout = Duration::from_secs(60);
    let link = Arc::new(Link::open(config).await?);

    let done = Arc::new(AtomicU64::new(0));
    let store_file = rig.state_dir().join(ilc_server::store::DB_FILE);
    let sampler = Sampler::start(
        pid,
        store_file.clone(),
        Duration::from_millis(args.sample_ms),
        done.clone(),
    );
    let start = Instant::now();
    let round_trips = plants::drive(&link, &ids, args.n, args.trials, &done).await;
    let elapsed = start.elapsed();
    let samples = sampler.finish()?;
    let round_trips = round_trips?;
    let hwm_kb = proc_status_kb(pid, "VmHWM")?;
    let store_mb = file_mb(&store_file);
    Arc::try_unwrap(link)
        .map_err(|_| anyhow::anyhow!("link still shared"))?
        .close()
        .await?;
    let status = server.terminate(Duration::from_secs(60))?;
    if !status.success() {
        bail!("ilc-server stopped with {status}");
    }
    // What the store holds, per axis, as the operator's own command shows it.
    let info = Command::new(SERVER)
        .args(["store", "info", "--state-dir"])
        .arg(rig.state_dir())
        .env("RUST_LOG", "warn")
        .output()?;
    let info = String::from_utf8_lossy(&info.stdout);

    let total = args.axes as u64 * args.trials;
    let lines: Vec<&str> = info.lines().collect();
    // The file's line, the table's head and its first and last axes: enough to see what stays.
    for line in lines.iter().take(6).chain(lines.iter().rev().take(3).rev()) {
        println!("{line}");
    }
    println!();
    print_samples(&samples);
    println!();
    let windows = print_windows(&args, &round_trips);
    println!();

    let warm: Vec<(f64, f64)> = samples
        .iter()
        .filter(|s| s.trials >= args.warmup * args.axes as u64)
        .map(|s| (s.trials as f64 / 1000.0, s.rss_kb as f64))
        .collect();
    target_header("targets");
    match Line::fit(&warm) {
        Some(line) => target_row(
            "VmRSS slope after warm-up, KB / 1000 trials",
            &format!("{:.1} ± {:.1}", line.slope, line.slope_se),
            &format!("< {RSS_SLOPE_KB_PER_1000:.0}"),
            line.slope < RSS_SLOPE_KB_PER_1000,
        ),
        None => target_row(
            "VmRSS slope after warm-up, KB / 1000 trials",
            &format!("{} samples", warm.len()),
            "≥ 2 samples",
            false,
        ),
    }
    // redb grows its file by doubling, so a slope fitted across a doubling says nothing of
    // the data: the store's growth is read over the run's second half, by when every axis is
    // past the trials the rule keeps in full (the window is full, and pruning keeps pace).
    let half = total / 2;
    let engaged = Retention::default().signals_last * args.axes as u64;
    let second_half: Vec<&Sample> = samples.iter().filter(|s| s.trials >= half).collect();
    let label = "store growth over the run's second half, KB / trial";
    match (second_half.first(), second_half.last()) {
        (Some(from), Some(to)) if half >= engaged && to.trials > from.trials => {
            let kb = (to.store_bytes as f64 - from.store_bytes as f64) / 1024.0;
            let per_trial = kb / (to.trials - from.trials) as f64;
            target_row(
                label,
                &format!(
                    "{per_trial:.3} ({:.0} → {:.0} MB)",
                    from.store_bytes as f64 / 1e6,
                    to.store_bytes as f64 / 1e6
                ),
                &format!("≤ {STORE_KB_PER_TRIAL:.1}"),
                per_trial <= STORE_KB_PER_TRIAL,
            )
        }
        _ => target_row(
            label,
            &format!("{} trials per axis", args.trials),
            &format!(
                "≥ {} (twice signals_last)",
                2 * Retention::default().signals_last
            ),
            false,
        ),
    }
    let (first, last) = (windows.first().unwrap(), windows.last().unwrap());
    let ratio = last.p99() / first.p99();
    target_row(
        "round trip p99, last window / first",
        &format!("{ratio:.2}"),
        &format!("≤ {P99_LAST_OVER_FIRST:.2}"),
        ratio <= P99_LAST_OVER_FIRST,
    );
    println!();

    let mb = |kb: u64| format!("{:.0}", kb as f64 / 1024.0);
    target_header("figures");
    figure_row(
        &format!("trials/s over {:.0} s", elapsed.as_secs_f64()),
        &format!("{:.0}", total as f64 / elapsed.as_secs_f64()),
    );
    if let (Some(warmed), Some(end)) = (
        samples
            .iter()
            .find(|s| s.trials >= args.warmup * args.axes as u64),
        samples.last(),
    ) {
        figure_row("VmRSS MB after warm-up", &mb(warmed.rss_kb));
        figure_row("VmRSS MB at the end", &mb(end.rss_kb));
    }
    figure_row("VmHWM MB", &mb(hwm_kb));
    let cpu: u64 = samples.iter().map(|s| s.cpu_ns).sum();
    let waiting: u64 = samples.iter().map(|s| s.waiting_ns).sum();
    figure_row(
        "server CPU ms a trial",
        &format!("{:.3}", cpu as f64 / 1e6 / total as f64),
    );
    figure_row(
        "  its threads waiting for a CPU, ms a trial",
        &format!("{:.3}", waiting as f64 / 1e6 / total as f64),
    );
    figure_row("store file MB", &format!("{store_mb:.0}"));
    println!("load average at end {}", load_average());
    Ok(())
}

fn print_samples(samples: &[Sample]) {
    println!(
        "{:>7} {:>8} {:>10} {:>9} {:>14} {:>16}",
        "t (s)", "trials", "VmRSS MB", "store MB", "CPU ms/trial", "waiting ms/trial"
    );
    let mut previous = 0;
    for s in samples {
        let trials = s.trials - previous;
        previous = s.trials;
        let per_trial = |ns: u64| {
            if trials == 0 {
                "-".to_string()
            } else {
                format!("{:.3}", ns as f64 / 1e6 / trials as f64)
            }
        };
        println!(
            "{:>7.1} {:>8} {:>10.1} {:>9.1} {:>14} {:>16}",
            s.at.as_secs_f64(),
            s.trials,
            s.rss_kb as f64 / 1024.0,
            s.store_bytes as f64 / 1e6,
            per_trial(s.cpu_ns),
            per_trial(s.waiting_ns)
        );
    }
}

/// The round trips of every axis's trials in each window, printed and returned in order.
fn print_windows(args: &Args, round_trips: &[Vec<Duration>]) -> Vec<Samples> {
    latency_header(&format!("round trip per window, {} axes (ms)", args.axes));
    let window = args.window as usize;
    let trials = args.trials as usize;
    (0..trials.div_ceil(window))
        .map(|w| {
            let range = w * window..((w + 1) * window).min(trials);
            let label = format!("trials {}–{}", range.start + 1, range.end);
            let samples = Samples::new(
                round_trips
                    .iter()
                    .flat_map(|axis| axis[range.clone()].iter().copied())
                    .collect(),
            );
            latency_row(&label, &samples);
            samples
        })
        .collect()
}
