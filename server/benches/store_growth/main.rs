//! Store growth: one axis learning for a long run (200,000 trials of N = 2000 by default),
//! its every trial committed to a real redb store as the server commits it (record, signals,
//! the pruning retention asks for, the axis), with the default `[retention]` and, beside it in
//! the same run, with none (every trial's signals kept, as before retention). Commits are
//! durable as the server's default `durability = "immediate"` makes them, or relaxed (every
//! 256th durable) with `--durability relaxed`.
//!
//! ```text
//! cargo bench -p ilc-server --bench store_growth
//! cargo bench -p ilc-server --bench store_growth -- --trials 20000 --baseline-trials 20000
//! ```
//!
//! Prints the file's size and the bytes it holds (records and signals, from `store info`)
//! every tenth of the run and, against their targets, the file at 100,000 trials (≤ 150 MB
//! with the defaults) and how flat it stays once retention engages: over the last tenth the
//! live bytes grow by no more than the trials' records, 0.2 KB a trial. The axis learns `ag-mfiic` on eq. 19's motor with
//! output noise A = 0.1 in periodic mode. State directories are made under
//! `CARGO_TARGET_TMPDIR`.

#[path = "../network/report.rs"]
mod report;

use std::path::Path;
use std::time::Instant;

use clap::Parser;
use ilc_core::plant::{OutputNoise, SimulatedPlant, TransferFunction, TrialMode};
use ilc_proto::codec::encode_value;
use ilc_proto::{AxisConfig, ReferenceSpec, StageBounds, StopRule, TrialReport};
use ilc_server::axis::{Axis, Outcome};
use ilc_server::committer::RELAXED_CHECKPOINT;
use ilc_server::store::retention::{Retention, Rules};
use ilc_server::store::{encode_signals, Store, Write, DB_FILE};

use crate::report::{
    figure_row, latency_header, latency_row, load_average, mount_of, target_header, target_row,
    Samples,
};

#[derive(Parser)]
struct Args {
    /// Samples per trial.
    #[arg(long, default_value_t = 2000)]
    n: usize,
    /// Trials with the default retention.
    #[arg(long, default_value_t = 200_000)]
    trials: u64,
    /// Trials with no retention (the baseline; its store grows by some 33 KB a trial).
    #[arg(long, default_value_t = 20_000)]
    baseline_trials: u64,
    /// How the commits are made: "immediate" (the server's default: every commit durable,
    /// two-phase) or "relaxed" (every 256th durable).
    #[arg(long, default_value = "immediate")]
    durability: Commits,
    /// Accepted for `cargo bench`'s own flag.
    #[arg(long, hide = true)]
    bench: bool,
}

/// The server's two durabilities, as this bench commits them.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum Commits {
    Immediate,
    Relaxed,
}

fn config(n: usize) -> AxisConfig {
    AxisConfig {
        id: "x".into(),
        law: ilc_core::law::grammar::preset("ag-mfiic").expect("a preset"),
        reference: ReferenceSpec::Chirp {
            amplitude: 1.0,
            f0: 0.0,
            f1: 100.0,
            n,
            sample_period: 1e-3,
            sweep_end: Default::default(),
        },
        stages: StageBounds::default(),
        stop: StopRule::default(),
        limits: Default::default(),
        guard: ilc_proto::Guard {
            diverge_factor: Some(10.0),
            ..Default::default()
        },
        detector: None,
        units: None,
        input_units: None,
    }
}

fn mb(path: &Path) -> f64 {
    std::fs::metadata(path).map_or(0.0, |m| m.len() as f64 / 1e6)
}

/// What one run measured after each tenth of its trials: (trial, the file's size in MB, the
/// bytes of its records and signals in MB); and every commit's duration.
struct Measured {
    sizes: Vec<(u64, f64, f64)>,
    commits: Samples,
}

/// Drives `trials` trials into a fresh store under `rule`.
fn run(args: &Args, trials: u64, rule: Option<Retention>, name: &str) -> anyhow::Result<Measured> {
    let n = args.n;
    let dir = tempfile::tempdir_in(env!("CARGO_TARGET_TMPDIR"))?;
    let store = Store::open(dir.path())?;
    let file = dir.path().join(DB_FILE);
    let mut axis = Axis::create(config(n))?;
    let plant = SimulatedPlant::new(
        TransferFunction::linear_motor(),
        TrialMode::Periodic,
        OutputNoise::new(0.1, 1),
        n,
    )?;
    let started = Instant::now();
    let mut sizes = Vec::new();
    let mut commits = Vec::with_capacity(trials as usize);
    for i in 1..=trials {
        let trial = plant.run(i, &axis.current().u)?;
        let report = TrialReport {
            axis: "x".into(),
            iteration: i,
            y: trial.y,
            y_clean: None,
            drive: None,
            task: None,
        };
        let Outcome::Accepted { record, .. } = axis.handle_report(&report, i)? else {
            anyhow::bail!("trial {i} was not accepted");
        };
        let run = axis.run();
        let mut writes = vec![
            Write::Trial {
                axis: "x".into(),
                run,
                iteration: i,
                record: encode_value(&record)?,
            },
            Write::Signals {
                axis: "x".into(),
                run,
                iteration: i,
                signals: encode_signals(axis.driven_input(), &report.y, None)?,
            },
            Write::Axis {
                id: "x".into(),
                stored: axis.stored()?,
            },
        ];
        if let Some(rule) = rule {
            writes.push(Write::Prune {
                axis: "x".into(),
                run,
                latest: i,
                best: axis.best_trial(),
                rule,
            });
        }
        let commit = Instant::now();
        // As the committer commits: in relaxed mode redb reuses freed pages only once a
        // durable commit has made them free.
        let durable = match args.durability {
            Commits::Immediate => true,
            Commits::Relaxed => i % RELAXED_CHECKPOINT == 0,
        };
        store.commit(&writes, durable)?;
        commits.push(commit.elapsed());
        if i % (trials / 10).max(1) == 0 {
            let size = mb(&file);
            let info = store.info(&Rules {
                default: rule.unwrap_or_default(),
                ..Rules::default()
            })?;
            let live = info
                .axes
                .iter()
                .map(|a| (a.trial_bytes + a.signal_bytes) as f64 / 1e6)
                .sum::<f64>();
            sizes.push((i, size, live));
            println!(
                "{name}: trial {i:>7}  file {size:>8.1} MB  records and signals {live:>8.1} MB  ({:.0} s)",
                started.elapsed().as_secs_f64()
            );
        }
    }
    Ok(Measured {
        sizes,
        commits: Samples::new(commits),
    })
}

fn main() -> anyhow::Result<()> {
    let args = Args::parse();
    let rule = Retention::default();
    println!(
        "one axis, N = {}, ag-mfiic on eq. 19, {:?} commits; retention: last {}, every {}th; \
         store on {}; load {}",
        args.n,
        args.durability,
        rule.signals_last,
        rule.signals_every,
        mount_of(Path::new(env!("CARGO_TARGET_TMPDIR"))),
        load_average()
    );
    let with = run(&args, args.trials, Some(rule), "retention")?;
    let without = run(&args, args.baseline_trials, None, "no retention")?;
    println!();
    latency_header("commit of one trial, ms");
    latency_row("with the default retention", &with.commits);
    latency_row("no retention", &without.commits);
    println!();
    let (kept, all) = (with.sizes, without.sizes);
    target_header("store, one axis");
    if let Some(&(i, file, _)) = kept.iter().find(|s| s.0 >= 100_000) {
        target_row(
            &format!("file after {i} trials, default retention, MB"),
            &format!("{file:.1}"),
            "≤ 150",
            file <= 150.0,
        );
    }
    if let Some(&(i, file, _)) = kept.last() {
        figure_row(&format!("file after {i} trials, MB"), &format!("{file:.1}"));
    }
    if let [.., (a, _, before), (b, _, after)] = kept[..] {
        let per_trial_kb = (after - before) * 1e3 / (b - a) as f64;
        target_row(
            &format!("live growth, trials {a}..{b}, KB a trial"),
            &format!("{per_trial_kb:.3}"),
            "≤ 0.2",
            per_trial_kb <= 0.2,
        );
    }
    if let Some(&(i, file, _)) = all.last() {
        let per_trial_kb = file * 1e3 / i as f64;
        figure_row(
            &format!("no retention: file after {i} trials, KB a trial"),
            &format!("{per_trial_kb:.1}"),
        );
        figure_row(
            &format!("no retention, extrapolated to {} trials, MB", args.trials),
            &format!("{:.0}", per_trial_kb * args.trials as f64 / 1e3),
        );
    }
    Ok(())
}
