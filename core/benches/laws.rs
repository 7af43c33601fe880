//! One learning update of each law at the paper's trial length N = 2000.
//!
//! Target: ≤ 15 µs per update; after criterion's report each law's median is printed beside
//! it, with MISSED when it misses.

use std::hint::black_box;
use std::time::SystemTime;

use criterion::{criterion_group, Criterion};
use ilc_core::law::grammar::{nliic, preset};
use ilc_core::law::{build, noise_bin_rms};
use ilc_core::reference::chirp;
use ilc_proto::LawSpec;

const N: usize = 2000;
const NOISE_STD: f64 = 0.1;
const TARGET_US: f64 = 15.0;
const GROUP: &str = "law_update_n2000";

#[path = "verdict.rs"]
mod verdict;

/// Deterministic stand-in for measurement noise, roughly uniform with standard deviation 1.
fn pseudo_noise(t: usize) -> f64 {
    let x = (t as u64 + 1).wrapping_mul(0x9E37_79B9_7F4A_7C15) >> 11;
    (x as f64 / (1u64 << 53) as f64 - 0.5) * 12f64.sqrt()
}

fn specs() -> [LawSpec; 4] {
    [
        preset("mfiic").expect("a preset"),
        nliic(3.0 * noise_bin_rms(NOISE_STD, N)),
        preset("ag-mfiic").expect("a preset"),
        preset("ag-frf").expect("a preset"),
    ]
}

fn law_update(c: &mut Criterion) {
    let r = chirp(1.0, 0.0, 100.0, N, 1e-3);
    // A plausible measured output: r delayed a sample and scaled, plus noise.
    let y: Vec<f64> = (0..N)
        .map(|t| 0.8 * r[(t + N - 1) % N] + NOISE_STD * pseudo_noise(t))
        .collect();
    let mut group = c.benchmark_group(GROUP);
    for spec in specs() {
        let mut law = build(&spec, &r).expect("the presets build");
        let mut next = vec![0.0; N];
        let mut iteration = 0u64;
        group.bench_function(spec.name(), |b| {
            b.iter(|| {
                iteration += 1;
                law.step(black_box(&y), iteration, &mut next)
                    .expect("a valid trial")
            })
        });
    }
    group.finish();
}

criterion_group!(benches, law_update);

fn main() {
    let started = SystemTime::now();
    benches();
    Criterion::default().configure_from_args().final_summary();
    let names = specs().map(|s| s.name().to_string());
    let targets: Vec<(&str, f64)> = names.iter().map(|n| (n.as_str(), TARGET_US)).collect();
    verdict::report(started, GROUP, &targets);
}
