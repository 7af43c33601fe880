//! One learning update of each law at the paper's trial length N = 2000, each on a trial that
//! answers the law's previous input.
//!
//! Target: ≤ 15 µs per update of the per-bin laws and ≤ 1 ms of `ag-lifted` (a least-squares
//! impulse-response fit and a conjugate-gradient solve); after criterion's report each law's
//! median is printed beside its target, with MISSED when it misses.

use std::hint::black_box;
use std::time::{Duration, Instant, SystemTime};

use criterion::{criterion_group, Criterion};
use ilc_core::law::grammar::{nliic, preset};
use ilc_core::law::{build, noise_bin_rms};
use ilc_core::reference::chirp;
use ilc_proto::LawSpec;

const N: usize = 2000;
const NOISE_STD: f64 = 0.1;
/// Trials per run, as in the paper's study.
const TRIALS: u64 = 1000;
const TARGET_US: f64 = 15.0;
const LIFTED_TARGET_US: f64 = 1000.0;
const GROUP: &str = "law_update_n2000";
/// ag-lifted on trials from rest.
const FROM_REST: &str = "ag-lifted-from-rest";

#[path = "verdict.rs"]
mod verdict;

/// Deterministic stand-in for measurement noise, roughly uniform with standard deviation 1.
fn pseudo_noise(t: usize) -> f64 {
    let x = (t as u64 + 1).wrapping_mul(0x9E37_79B9_7F4A_7C15) >> 11;
    (x as f64 / (1u64 << 53) as f64 - 0.5) * 12f64.sqrt()
}

fn specs() -> [LawSpec; 5] {
    [
        preset("mfiic").expect("a preset"),
        nliic(3.0 * noise_bin_rms(NOISE_STD, N)),
        preset("ag-mfiic").expect("a preset"),
        preset("ag-frf").expect("a preset"),
        preset("ag-lifted").expect("a preset"),
    ]
}

fn law_update(c: &mut Criterion) {
    let r = chirp(1.0, 0.0, 100.0, N, 1e-3);
    let mut group = c.benchmark_group(GROUP);
    for spec in specs() {
        let mut law = build(&spec, &r).expect("the presets build");
        let (mut u, mut next, mut y) = (r.clone(), vec![0.0; N], vec![0.0; N]);
        let mut iteration = 0u64;
        group.bench_function(spec.name(), |b| {
            b.iter_custom(|iters| {
                let mut spent = Duration::ZERO;
                for _ in 0..iters {
                    // Start over after the study's 1000 trials, so the figure does not depend
                    // on how many steps criterion takes: over 10^4 trials NLIIC's damped bins
                    // decay into subnormal numbers, which are slow.
                    if iteration == TRIALS {
                        law = build(&spec, &r).expect("the presets build");
                        u.copy_from_slice(&r);
                        iteration = 0;
                    }
                    iteration += 1;
                    // The law keeps U_i, so each trial must answer its last input: a fixed y
                    // drives MFIIC's input to Inf within a few thousand steps, and the bench
                    // would time arithmetic on Inf and NaN. A plausible plant: u delayed a
                    // sample and scaled, plus fresh noise. Only the update is timed.
                    for (t, out) in y.iter_mut().enumerate() {
                        let noise = pseudo_noise(t + N * iteration as usize);
                        *out = 0.8 * u[(t + N - 1) % N] + NOISE_STD * noise;
                    }
                    let start = Instant::now();
                    law.step(black_box(&y), iteration, &mut next)
                        .expect("a valid trial");
                    spent += start.elapsed();
                    std::mem::swap(&mut u, &mut next);
                }
                spent
            })
        });
    }
    // The bench plant above is periodic (u wraps around), so ag-lifted runs on its circulant
    // model there; from rest it runs on the Toeplitz one, whose solve takes more iterations.
    let spec = preset("ag-lifted").expect("a preset");
    let mut law = build(&spec, &r).expect("the presets build");
    let (mut u, mut next, mut y) = (r.clone(), vec![0.0; N], vec![0.0; N]);
    let mut iteration = 0u64;
    group.bench_function(FROM_REST, |b| {
        b.iter_custom(|iters| {
            let mut spent = Duration::ZERO;
            for _ in 0..iters {
                if iteration == TRIALS {
                    law = build(&spec, &r).expect("the presets build");
                    u.copy_from_slice(&r);
                    iteration = 0;
                }
                iteration += 1;
                for (t, out) in y.iter_mut().enumerate() {
                    let noise = pseudo_noise(t + N * iteration as usize);
                    let last = if t == 0 { 0.0 } else { u[t - 1] };
                    *out = 0.8 * last + NOISE_STD * noise;
                }
                let start = Instant::now();
                law.step(black_box(&y), iteration, &mut next)
                    .expect("a valid trial");
                spent += start.elapsed();
                std::mem::swap(&mut u, &mut next);
            }
            spent
        })
    });
    group.finish();
}

criterion_group!(benches, law_update);

fn main() {
    let started = SystemTime::now();
    benches();
    Criterion::default().configure_from_args().final_summary();
    let names = specs().map(|s| s.name().to_string());
    let target = |n: &str| {
        if n == "ag-lifted" {
            LIFTED_TARGET_US
        } else {
            TARGET_US
        }
    };
    let mut targets: Vec<(&str, f64)> = names.iter().map(|n| (n.as_str(), target(n))).collect();
    targets.push((FROM_REST, LIFTED_TARGET_US));
    verdict::report(started, GROUP, &targets);
}
