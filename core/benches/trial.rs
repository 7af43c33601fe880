//! One simulated trial of the linear motor (eq. 19) at N = 2000, noise included, alone and as
//! the offline loop runs it: plant and noise, one AG-MFIIC update, and the clean error.
//!
//! Target: the whole periodic trial ≤ 30 µs; after criterion's report its median is printed
//! beside it, with MISSED when it misses.

use std::hint::black_box;
use std::time::SystemTime;

use criterion::{criterion_group, Criterion};
use ilc_core::law::{build, grammar};
use ilc_core::plant::{OutputNoise, SimulatedPlant, TransferFunction, TrialMode};
use ilc_core::reference::chirp;
use ilc_core::rms_error;

const N: usize = 2000;
const GROUP: &str = "simulated_trial_n2000";

#[path = "verdict.rs"]
mod verdict;

fn trial(c: &mut Criterion) {
    let r = chirp(1.0, 0.0, 100.0, N, 1e-3);
    let mut group = c.benchmark_group(GROUP);
    for (name, mode) in [
        ("periodic", TrialMode::Periodic),
        ("transient", TrialMode::Transient),
    ] {
        let sim = SimulatedPlant::new(
            TransferFunction::linear_motor(),
            mode,
            OutputNoise::new(0.1, 1),
            N,
        )
        .expect("eq. 19 is stable");
        let mut trial = 0u64;
        group.bench_function(name, |b| {
            b.iter(|| {
                trial += 1;
                sim.run(trial, black_box(&r)).expect("a trial of N samples")
            })
        });
    }
    let sim = SimulatedPlant::new(
        TransferFunction::linear_motor(),
        TrialMode::Periodic,
        OutputNoise::new(0.1, 1),
        N,
    )
    .expect("eq. 19 is stable");
    let spec = grammar::preset("ag-mfiic").expect("a preset");
    let mut law = build(&spec, &r).expect("the preset builds");
    let (mut u, mut next) = (r.clone(), vec![0.0; N]);
    let mut trial = 0u64;
    group.bench_function("periodic_with_update_and_metrics", |b| {
        b.iter(|| {
            trial += 1;
            let measured = sim.run(trial, &u).expect("a trial of N samples");
            let info = law
                .step(&measured.y, trial, &mut next)
                .expect("a valid trial");
            std::mem::swap(&mut u, &mut next);
            (info.e_rms, rms_error(&r, &measured.y_clean))
        })
    });
    group.finish();
}

criterion_group!(benches, trial);

fn main() {
    let started = SystemTime::now();
    benches();
    Criterion::default().configure_from_args().final_summary();
    verdict::report(
        started,
        GROUP,
        &[("periodic_with_update_and_metrics", 30.0)],
    );
}
