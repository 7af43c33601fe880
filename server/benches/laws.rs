//! One learning update of each law at the paper's trial length N = 2000.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use ilc_proto::LawSpec;
use ilc_server::law::{build, noise_bin_rms};
use ilc_server::reference::chirp;

const N: usize = 2000;
const NOISE_STD: f64 = 0.1;

/// Deterministic stand-in for measurement noise, roughly uniform with standard deviation 1.
fn pseudo_noise(t: usize) -> f64 {
    let x = (t as u64 + 1).wrapping_mul(0x9E37_79B9_7F4A_7C15) >> 11;
    (x as f64 / (1u64 << 53) as f64 - 0.5) * 12f64.sqrt()
}

fn law_update(c: &mut Criterion) {
    let r = chirp(1.0, 0.0, 100.0, N, 1e-3);
    // A plausible measured output: r delayed a sample and scaled, plus noise.
    let y: Vec<f64> = (0..N)
        .map(|t| 0.8 * r[(t + N - 1) % N] + NOISE_STD * pseudo_noise(t))
        .collect();
    let specs = [
        LawSpec::mfiic(),
        LawSpec::nliic(3.0 * noise_bin_rms(NOISE_STD, N)),
        LawSpec::ag_mfiic(),
        LawSpec::ag_frf(),
    ];
    let mut group = c.benchmark_group("law_update_n2000");
    for spec in specs {
        let mut law = match build(&spec, &r) {
            Ok(law) => law,
            Err(e) => {
                eprintln!("skipping {}: {e}", spec.name);
                continue;
            }
        };
        let mut next = vec![0.0; N];
        let mut iteration = 0u64;
        group.bench_function(spec.name.as_str(), |b| {
            b.iter(|| {
                iteration += 1;
                law.step(black_box(&r), black_box(&y), iteration, &mut next)
                    .expect("a valid trial")
            })
        });
    }
    group.finish();
}

criterion_group!(benches, law_update);
criterion_main!(benches);
