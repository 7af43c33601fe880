//! Switching a law to a new task at the paper's trial length N = 2000: its warm start from the
//! model it learned over 200 trials of the 0–100 Hz chirp (ag-frf: a pass over the bins and an
//! inverse FFT; ag-lifted: one regularised solve on its impulse-response model), with the
//! state restored before each switch so every measurement is a first switch.
//!
//! Target: ≤ 5 ms per switch; after criterion's report each median is printed beside it,
//! with MISSED when it misses.

use std::hint::black_box;
use std::time::{Duration, Instant, SystemTime};

use criterion::{criterion_group, Criterion};
use ilc_core::law::build;
use ilc_core::law::grammar::preset;
use ilc_core::plant::{OutputNoise, SimulatedPlant, TransferFunction, TrialMode};
use ilc_core::reference::chirp;
use ilc_core::run;

const N: usize = 2000;
const LEARNED_TRIALS: u64 = 200;
const TARGET_US: f64 = 5000.0;
const GROUP: &str = "warm_start_n2000";
const LAWS: [(&str, TrialMode); 2] = [
    ("ag-frf", TrialMode::Periodic),
    ("ag-lifted", TrialMode::Transient),
];

#[path = "verdict.rs"]
mod verdict;

fn warm_start(c: &mut Criterion) {
    let a = chirp(1.0, 0.0, 100.0, N, 1e-3);
    let b = chirp(0.8, 0.0, 60.0, N, 1e-3);
    let mut group = c.benchmark_group(GROUP);
    for (name, mode) in LAWS {
        let spec = preset(name).expect("a preset");
        let mut law = build(&spec, &a).expect("the presets build");
        let plant = SimulatedPlant::new(
            TransferFunction::linear_motor(),
            mode,
            OutputNoise::new(0.02, 1),
            N,
        )
        .expect("eq. 19 simulates");
        run(law.as_mut(), &plant, &a, LEARNED_TRIALS).expect("the run");
        let learned = law.save_state().expect("the state");
        let mut u = vec![0.0; N];
        group.bench_function(name, |bench| {
            bench.iter_custom(|iters| {
                let mut spent = Duration::ZERO;
                for _ in 0..iters {
                    let mut fresh = build(&spec, &a).expect("the presets build");
                    fresh.restore_state(&learned).expect("its own state");
                    let start = Instant::now();
                    fresh
                        .switch_task(black_box(&b), None, &mut u)
                        .expect("a switch");
                    spent += start.elapsed();
                }
                spent
            })
        });
    }
    group.finish();
}

criterion_group!(benches, warm_start);

fn main() {
    let started = SystemTime::now();
    benches();
    Criterion::default().configure_from_args().final_summary();
    let targets: Vec<(&str, f64)> = LAWS.iter().map(|(n, _)| (*n, TARGET_US)).collect();
    verdict::report(started, GROUP, &targets);
}
