//! One simulated trial of the linear motor (eq. 19) at N = 2000, noise included.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use ilc_plant_sim::model::TransferFunction;
use ilc_plant_sim::noise::OutputNoise;
use ilc_plant_sim::sim::{SimulatedPlant, TrialMode};

const N: usize = 2000;

fn trial(c: &mut Criterion) {
    let u: Vec<f64> = (0..N)
        .map(|t| {
            let t = t as f64 * 1e-3;
            (2.0 * std::f64::consts::PI * 100.0 * t * t / (2.0 * 1.999)).cos()
        })
        .collect();
    let mut group = c.benchmark_group("simulated_trial_n2000");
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
                sim.run(trial, black_box(&u)).expect("u has N samples")
            })
        });
    }
    group.finish();
}

criterion_group!(benches, trial);
criterion_main!(benches);
