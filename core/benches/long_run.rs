//! A long run: 100,000 NLIIC updates at N = 2000 on eq. 19 from rest with output noise
//! A = 0.1, the run on which NLIIC's damped bins decay towards 0 (below f64::MIN_POSITIVE after
//! some 16,000 trials, where each operation on them would cost some 100 times an ordinary one
//! without the flush in `law::bins`). Only the law's update is timed.
//!
//! ```text
//! cargo bench -p ilc-core --bench long_run
//! ```
//!
//! The law's state is saved early in the run (before trial 3001) and at its end (before trial
//! 100,000), each with that trial's measured output; then both updates are timed in turns,
//! each from its restored state, so that the machine's load weighs on both alike.
//!
//! Target: the late update's median is within 1.1× of the early one's; printed with met or
//! MISSED.

use std::hint::black_box;
use std::time::Instant;

use ilc_core::law::grammar::nliic;
use ilc_core::law::{build, noise_bin_rms};
use ilc_core::plant::{OutputNoise, SimulatedPlant, TransferFunction, TrialMode};
use ilc_core::reference::samples;
use ilc_proto::ReferenceSpec;

const TRIALS: u64 = 100_000;
/// The early state's trial: past the first thousand, while the gain schedule settles.
const EARLY: u64 = 3001;
/// Timed updates of each state.
const REPEATS: usize = 2000;
const NOISE: f64 = 0.1;
const LAST_OVER_FIRST: f64 = 1.1;

/// A law's state before a trial, with that trial's measured output.
struct Before {
    state: Vec<u8>,
    iteration: u64,
    y: Vec<f64>,
}

fn main() {
    // `cargo test --benches` runs benches without --bench: nothing to time then.
    if !std::env::args().any(|a| a == "--bench") {
        return;
    }
    let r = samples(&ReferenceSpec::paper_chirp(100.0)).expect("the paper's chirp");
    let n = r.len();
    let plant = SimulatedPlant::new(
        TransferFunction::linear_motor(),
        TrialMode::Transient,
        OutputNoise::new(NOISE, 5),
        n,
    )
    .expect("eq. 19");
    let spec = nliic(3.0 * noise_bin_rms(NOISE, n));
    let mut law = build(&spec, &r).expect("NLIIC builds");
    let (mut u, mut next) = (r.clone(), vec![0.0; n]);
    let started = Instant::now();
    let mut saved = Vec::new();
    for i in 1..=TRIALS {
        let y = plant.run(i, &u).expect("a trial").y;
        if i == EARLY || i == TRIALS {
            saved.push(Before {
                state: law.save_state().expect("the state encodes"),
                iteration: i,
                y: y.clone(),
            });
        }
        law.step(&y, i, &mut next).expect("a valid trial");
        std::mem::swap(&mut u, &mut next);
    }
    let run_s = started.elapsed().as_secs_f64();
    let mut spent: [Vec<f64>; 2] = [Vec::new(), Vec::new()];
    for _ in 0..REPEATS {
        for (before, times) in saved.iter().zip(spent.iter_mut()) {
            law.restore_state(&before.state).expect("its own state");
            let start = Instant::now();
            law.step(black_box(&before.y), before.iteration, &mut next)
                .expect("a valid trial");
            times.push(start.elapsed().as_nanos() as f64 / 1000.0);
        }
    }
    let median = |times: &mut Vec<f64>| {
        times.sort_by(f64::total_cmp);
        times[times.len() / 2]
    };
    let [mut early, mut late] = spent;
    let (first, last) = (median(&mut early), median(&mut late));
    let ratio = last / first;
    let verdict = if ratio <= LAST_OVER_FIRST {
        "met"
    } else {
        "MISSED"
    };
    println!("nliic long run, N = {n}, {TRIALS} trials from rest at A = {NOISE} ({run_s:.0} s)");
    println!("  median update of trial {EARLY}: {first:.1} µs");
    println!("  median update of trial {TRIALS}: {last:.1} µs");
    println!("  late / early: {ratio:.3} (target ≤ {LAST_OVER_FIRST}) {verdict}");
}
