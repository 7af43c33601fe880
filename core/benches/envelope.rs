//! Projecting a proposal that breaks the limits onto them, at N = 2000: what an axis pays on
//! top of the learning update in a trial where the limits bind (a proposal within them costs
//! one check).
//!
//! Targets: amplitude and slew ≤ 200 µs; with a trust region that binds too ≤ 1 ms (it
//! repeats the amplitude-and-slew projection once per step of its root search). The boundary
//! cases (from rest, periodic) have no target yet: they are measured. After criterion's report each
//! median is printed beside its target, with MISSED when it misses.

use std::hint::black_box;
use std::time::SystemTime;

use criterion::{criterion_group, BatchSize, Criterion};
use ilc_core::envelope::Envelope;
use ilc_core::reference::chirp;
use ilc_proto::{Boundary, Limits};

const N: usize = 2000;
const GROUP: &str = "envelope_project_n2000";

#[path = "verdict.rs"]
mod verdict;

/// An input as wild as MFIIC's at noise 1: the reference at three times its size with a
/// sample-to-sample ripple, far outside ±2 and slew 0.2.
fn proposal(r: &[f64]) -> Vec<f64> {
    r.iter()
        .enumerate()
        .map(|(t, v)| 3.0 * v + if t % 2 == 0 { 0.7 } else { -0.7 })
        .collect()
}

fn cases() -> [(&'static str, Limits); 5] {
    let box_slew = Limits {
        u_min: Some(-2.0),
        u_max: Some(2.0),
        max_slew: Some(0.2),
        max_change_rms: None,
        boundary: None,
        u_rest: None,
    };
    [
        (
            "amplitude",
            Limits {
                max_slew: None,
                ..box_slew
            },
        ),
        ("amplitude_and_slew", box_slew),
        (
            "all_limits",
            Limits {
                max_change_rms: Some(0.1),
                ..box_slew
            },
        ),
        // The slew across the boundary too: from rest at 0, and periodic (the root search
        // over u[0], two programmes a step, whenever the plain chain does not close).
        (
            "from_rest",
            Limits {
                boundary: Some(Boundary::FromRest),
                ..box_slew
            },
        ),
        (
            "periodic",
            Limits {
                boundary: Some(Boundary::Periodic),
                ..box_slew
            },
        ),
    ]
}

fn project(c: &mut Criterion) {
    let r = chirp(1.0, 0.0, 100.0, N, 1e-3);
    let p = proposal(&r);
    let mut group = c.benchmark_group(GROUP);
    for (name, limits) in cases() {
        let mut envelope = Envelope::new(&limits).expect("valid limits");
        // The input sent before: the reference, projected as trial 1's would be.
        let mut previous = r.clone();
        envelope
            .project(&mut previous, None)
            .expect("no previous input");
        group.bench_function(name, |b| {
            b.iter_batched_ref(
                || p.clone(),
                |u| {
                    let clamp = envelope.project(black_box(u), Some(&previous));
                    assert!(matches!(clamp, Ok(Some(_))), "the limits must bind");
                },
                BatchSize::SmallInput,
            )
        });
    }
    group.finish();
}

criterion_group!(benches, project);

fn main() {
    let started = SystemTime::now();
    benches();
    Criterion::default().configure_from_args().final_summary();
    verdict::report(
        started,
        GROUP,
        &[("amplitude_and_slew", 200.0), ("all_limits", 1000.0)],
    );
}
