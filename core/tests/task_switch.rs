//! Tasks on one axis: a law switched to another reference starts it from what it learned of
//! the plant (its warm start), resumes a task it ran before from that task's own input, and
//! refuses what does not fit, changing nothing.

use ilc_core::law::grammar::preset;
use ilc_core::law::testing::circular_plant;
use ilc_core::law::{build, Law, TaskStart};
use ilc_core::plant::{OutputNoise, SimulatedPlant, TransferFunction, TrialMode};
use ilc_core::reference::chirp;
use ilc_core::{run_tasks, RunOptions, TaskSwitch, Tasks};

const N: usize = 256;

fn rms(x: impl Iterator<Item = f64>) -> f64 {
    let (sum, n) = x.fold((0.0, 0usize), |(s, n), v| (s + v * v, n + 1));
    (sum / n as f64).sqrt()
}

fn error_rms(r: &[f64], y: &[f64]) -> f64 {
    rms(r.iter().zip(y).map(|(a, b)| a - b))
}

/// A sum of cosines in DFT bins `bins` of an N-sample trial.
fn tones(bins: &[usize]) -> Vec<f64> {
    (0..N)
        .map(|t| {
            bins.iter()
                .map(|&k| (2.0 * std::f64::consts::PI * (k * t) as f64 / N as f64 + k as f64).cos())
                .sum()
        })
        .collect()
}

/// A broadband task a: every bin up to `top` excited.
fn task_a(top: usize) -> Vec<f64> {
    tones(&(1..=top).collect::<Vec<_>>())
}

/// Runs `trials` noise-free periodic trials of `law` on the circular FIR plant.
fn learn(law: &mut dyn Law, trials: u64) -> Vec<f64> {
    let mut u = law.reference().to_vec();
    let mut next = vec![0.0; N];
    for i in 1..=trials {
        law.step(&circular_plant(&u), i, &mut next).unwrap();
        std::mem::swap(&mut u, &mut next);
    }
    u
}

#[test]
fn a_noise_free_model_makes_a_new_tasks_first_trial_track_exactly() {
    // Two trials of a broadband task leave ag-frf's Ĝ = G in every bin with residuals of 0,
    // so c = 1 and the warm start is R/G: the first trial of task b has y = r_b.
    let a = task_a(N / 2 - 1);
    let mut law = build(&preset("ag-frf").unwrap(), &a).unwrap();
    learn(law.as_mut(), 2);
    let b = tones(&[3, 17, 40]);
    let mut u = vec![0.0; N];
    let start = law.switch_task(&b, None, &mut u).unwrap();
    let Some((modelled, bins)) = (match start {
        TaskStart::Warm { modelled_bins } => modelled_bins,
        other => panic!("expected a warm start, got {other:?}"),
    }) else {
        panic!("a per-bin law counts its bins");
    };
    assert_eq!(modelled, bins, "every excited bin is known");
    assert!(bins >= 3, "task b excites its three tones: {bins}");
    let fresh = error_rms(&b, &circular_plant(&b));
    let warm = error_rms(&b, &circular_plant(&u));
    assert!(fresh > 0.3, "u = r does not track: {fresh}");
    assert!(warm < 1e-12 * fresh.max(1.0), "warm start: {warm}");
    assert_eq!(law.reference(), &b[..]);
}

#[test]
fn bins_no_task_excited_start_as_a_new_axis_would() {
    // Task a excites bins 1–40 only. Task b has a tone at bin 20 (known) and one at bin 90
    // (never excited): the first is inverted, the second starts at u = r.
    let a = task_a(40);
    let mut law = build(&preset("ag-frf").unwrap(), &a).unwrap();
    learn(law.as_mut(), 3);
    let b = tones(&[20, 90]);
    let mut u = vec![0.0; N];
    let start = law.switch_task(&b, None, &mut u).unwrap();
    assert_eq!(
        start,
        TaskStart::Warm {
            modelled_bins: Some((1, 2))
        }
    );
    let only = |k: usize, x: &[f64]| -> f64 {
        // The amplitude of bin k of x.
        let (re, im) = x.iter().enumerate().fold((0.0, 0.0), |(re, im), (t, v)| {
            let w = 2.0 * std::f64::consts::PI * (k * t) as f64 / N as f64;
            (re + v * w.cos(), im - v * w.sin())
        });
        (re * re + im * im).sqrt()
    };
    let e_warm: Vec<f64> = b
        .iter()
        .zip(circular_plant(&u))
        .map(|(r, y)| r - y)
        .collect();
    let e_fresh: Vec<f64> = b
        .iter()
        .zip(circular_plant(&b))
        .map(|(r, y)| r - y)
        .collect();
    assert!(
        only(20, &e_warm) < 1e-9 * only(20, &e_fresh),
        "bin 20 is known"
    );
    let (w90, f90) = (only(90, &e_warm), only(90, &e_fresh));
    assert!(
        (w90 - f90).abs() <= 1e-9 * f90,
        "bin 90 as fresh: {w90} vs {f90}"
    );
}

/// ρ·c of bins 5 and 30 in the first step of task b after 10 noise-free trials of a broadband
/// task, when b's first trial measures `gain` times what the model predicts.
fn first_gains_of_task_b(gain: f64) -> [f64; 2] {
    let a = task_a(N / 2 - 1);
    let mut law = build(&preset("ag-frf").unwrap(), &a).unwrap();
    learn(law.as_mut(), 10);
    let b = tones(&[5, 30]);
    let mut u = vec![0.0; N];
    law.switch_task(&b, None, &mut u).unwrap();
    let mut y = circular_plant(&u);
    y.iter_mut().for_each(|v| *v *= gain);
    law.step(&y, 11, &mut vec![0.0; N]).unwrap();
    let gains = law.bin_gains().unwrap();
    [gains[5], gains[30]]
}

#[test]
fn the_gain_clock_carries_over_to_a_new_task_the_model_predicts() {
    // ag-frf's ρ = 1/Σc: a known bin's next step on task b has ρ·c ≈ 1/11, not ρ_1 = 1: the
    // clock is task a's 10 trials counted in trials of b's input (Σ|U_j|²/|U_b|², a little
    // under 10 here, since u_1 = r had less than R/G).
    for g in first_gains_of_task_b(1.0) {
        assert!((1.0 / 12.0..1.0 / 9.0).contains(&g), "ρ·c = {g}");
    }
}

#[test]
fn a_new_task_the_model_misses_learns_from_rho_1_again() {
    // The first trial of b measures 0.9 times the prediction: far outside a noise-free
    // model's error, so those bins restart their clocks and step at ρ_1·c with c ≈ 1.
    for g in first_gains_of_task_b(0.9) {
        assert!(g > 0.9, "ρ·c = {g}");
    }
}

#[test]
fn a_task_switched_back_to_resumes_its_own_input() {
    let a = task_a(60);
    let mut law = build(&preset("ag-mfiic").unwrap(), &a).unwrap();
    let u_a = learn(law.as_mut(), 5);
    let b = tones(&[7]);
    let mut u = vec![0.0; N];
    let start = law.switch_task(&b, None, &mut u).unwrap();
    assert!(matches!(start, TaskStart::Fresh { .. }), "{start:?}");
    for (got, want) in u.iter().zip(&b) {
        assert!((got - want).abs() < 1e-12, "u = r: {got} vs {want}");
    }
    // A new task from u = r learns from ρ_1 again, not at ρ_6 = 1/6.
    let info = law.step(&circular_plant(&u), 6, &mut vec![0.0; N]).unwrap();
    assert_eq!(info.gain.unwrap().iteration_gain, 1.0);
    assert_eq!(
        law.switch_task(&a, Some(&u_a), &mut u).unwrap(),
        TaskStart::Resumed
    );
    for (got, want) in u.iter().zip(&u_a) {
        assert!((got - want).abs() < 1e-12, "{got} vs {want}");
    }
}

#[test]
fn a_switch_that_does_not_fit_is_refused_and_changes_nothing() {
    let a = task_a(60);
    for name in ["ag-frf", "ag-mfiic", "ag-lifted"] {
        let mut law = build(&preset(name).unwrap(), &a).unwrap();
        learn(law.as_mut(), 3);
        let before = law.save_state().unwrap();
        let mut u = vec![0.0; N];
        let short = vec![0.0; N - 1];
        let mut bad = tones(&[4]);
        bad[9] = f64::NAN;
        let good = tones(&[4]);
        let refusals = [
            law.switch_task(&short, None, &mut u).unwrap_err(),
            law.switch_task(&bad, None, &mut u).unwrap_err(),
            law.switch_task(&good, Some(&short), &mut u).unwrap_err(),
            law.switch_task(&good, Some(&bad), &mut u).unwrap_err(),
            law.switch_task(&good, None, &mut vec![0.0; N + 1])
                .unwrap_err(),
        ];
        for e in &refusals {
            let text = e.to_string();
            assert!(
                text.contains("task's") || text.contains("input buffer"),
                "{name}: {text}"
            );
        }
        assert_eq!(law.save_state().unwrap(), before, "{name}: state changed");
        assert_eq!(law.reference(), &a[..], "{name}: reference changed");
    }
}

#[test]
fn a_switched_law_restored_from_its_state_continues_bit_for_bit() {
    // The server keeps a law's state and the task it runs; a law built for that task's
    // reference and restored goes on exactly as the one that never stopped.
    let a = task_a(60);
    let b = tones(&[4, 33]);
    for name in ["ag-frf", "ag-mfiic", "ag-lifted"] {
        let spec = preset(name).unwrap();
        let mut law = build(&spec, &a).unwrap();
        learn(law.as_mut(), 4);
        let mut u = vec![0.0; N];
        law.switch_task(&b, None, &mut u).unwrap();
        let mut next = vec![0.0; N];
        for i in 5..8 {
            let mut y = circular_plant(&u);
            y[i] += 0.01; // something left to learn
            law.step(&y, i as u64, &mut next).unwrap();
            std::mem::swap(&mut u, &mut next);
        }
        let mut restored = build(&spec, &b).unwrap();
        restored.restore_state(&law.save_state().unwrap()).unwrap();
        let (mut ua, mut ub) = (vec![0.0; N], vec![0.0; N]);
        let y = circular_plant(&u);
        law.step(&y, 8, &mut ua).unwrap();
        restored.step(&y, 8, &mut ub).unwrap();
        assert_eq!(ua, ub, "{name}");
        assert_eq!(
            law.save_state().unwrap(),
            restored.save_state().unwrap(),
            "{name}"
        );
    }
}

#[test]
fn a_law_saved_between_a_switch_and_its_first_trial_restores_the_model_test() {
    // ag-frf tests its model on the first trial of a new task; a restart in between keeps
    // that, so the restored law restarts the same clocks.
    let a = task_a(N / 2 - 1);
    let b = tones(&[5, 30]);
    let spec = preset("ag-frf").unwrap();
    let mut law = build(&spec, &a).unwrap();
    learn(law.as_mut(), 10);
    let mut u = vec![0.0; N];
    law.switch_task(&b, None, &mut u).unwrap();
    let mut restored = build(&spec, &b).unwrap();
    restored.restore_state(&law.save_state().unwrap()).unwrap();
    let y: Vec<f64> = circular_plant(&u).iter().map(|v| v * 0.9).collect();
    let (mut ua, mut ub) = (vec![0.0; N], vec![0.0; N]);
    law.step(&y, 11, &mut ua).unwrap();
    restored.step(&y, 11, &mut ub).unwrap();
    assert_eq!(ua, ub);
    assert_eq!(law.bin_gains(), restored.bin_gains());
    assert!(law.bin_gains().unwrap()[5] > 0.9, "the clock restarted");
    assert_eq!(law.save_state().unwrap(), restored.save_state().unwrap());
}

#[test]
fn a_law_with_no_trials_starts_a_new_task_fresh() {
    let a = task_a(60);
    let b = tones(&[9]);
    for name in ["ag-frf", "ag-lifted"] {
        let mut law = build(&preset(name).unwrap(), &a).unwrap();
        let mut u = vec![0.0; N];
        match law.switch_task(&b, None, &mut u).unwrap() {
            TaskStart::Fresh { reason } => assert!(reason.contains("no trials"), "{reason}"),
            other => panic!("{name}: {other:?}"),
        }
        for (got, want) in u.iter().zip(&b) {
            assert!((got - want).abs() < 1e-12, "{name}: {got} vs {want}");
        }
    }
}

const A: f64 = 0.02;

/// Eq. 19 at A = 0.02, N = 2000: 150 trials of the 0–100 Hz chirp, then 30 of `b`; the first
/// trial of `b`, and a fresh start's on it (u = r).
fn switched(mode: TrialMode, law: &str, b: &[f64]) -> (f64, f64) {
    let a = chirp(1.0, 0.0, 100.0, 2000, 1e-3);
    let plant = SimulatedPlant::new(
        TransferFunction::linear_motor(),
        mode,
        OutputNoise::new(A, 7),
        a.len(),
    )
    .unwrap();
    let mut law = build(&preset(law).unwrap(), &a).unwrap();
    let references: [&[f64]; 2] = [&a, b];
    let tasks = Tasks {
        references: &references,
        switches: &[TaskSwitch { at: 151, task: 1 }],
    };
    let out = run_tasks(law.as_mut(), &plant, &[], tasks, 180, RunOptions::default()).unwrap();
    assert_eq!(out.task[149..152], [0, 1, 1]);
    assert_eq!(out.starts.len(), 1);
    let fresh = error_rms(b, &plant.run(151, b).unwrap().y);
    (out.run.e_rms[150], fresh)
}

/// A slower chirp inside the band the first task excited.
fn in_band() -> Vec<f64> {
    chirp(0.8, 0.0, 60.0, 2000, 1e-3)
}

#[test]
fn periodic_a_new_task_in_the_learned_band_starts_at_the_noise_floor() {
    // Periodic trials have e* = 0: the first trial of the new task is within 1.5·A.
    let (warm, fresh) = switched(TrialMode::Periodic, "ag-frf", &in_band());
    assert!(warm <= 1.5 * A, "ag-frf: first trial {warm}, fresh {fresh}");
    assert!(fresh > 10.0 * A, "u = r: {fresh}");
}

#[test]
fn from_rest_a_new_task_in_the_learned_band_starts_near_the_floor() {
    let (warm, fresh) = switched(TrialMode::Transient, "ag-lifted", &in_band());
    assert!(
        warm < 0.1 * fresh,
        "ag-lifted: first trial {warm}, fresh {fresh}"
    );
}

#[test]
fn a_run_with_switches_that_do_not_fit_is_refused_before_any_trial() {
    let a = task_a(60);
    let b = tones(&[9]);
    let short = vec![0.0; N - 1];
    let plant = SimulatedPlant::new(
        TransferFunction::linear_motor(),
        TrialMode::Periodic,
        OutputNoise::new(0.0, 0),
        N,
    )
    .unwrap();
    let switch = |at, task| TaskSwitch { at, task };
    /// The references, the switches, and what the refusal says.
    type Case<'a> = (&'a [&'a [f64]], &'a [TaskSwitch], &'a str);
    let cases: [Case; 5] = [
        (&[], &[], "at least one task"),
        (&[&a, &short], &[], "255 samples"),
        (&[&a, &b], &[switch(1, 1)], "after trial 1"),
        (&[&a, &b], &[switch(5, 1), switch(5, 0)], "ascending"),
        (&[&a, &b], &[switch(5, 2)], "one of the 2 tasks"),
    ];
    for (references, switches, expect) in cases {
        let mut law = build(&preset("ag-frf").unwrap(), &a).unwrap();
        let before = law.save_state().unwrap();
        let tasks = Tasks {
            references,
            switches,
        };
        let err = run_tasks(law.as_mut(), &plant, &[], tasks, 10, RunOptions::default())
            .unwrap_err()
            .to_string();
        assert!(err.contains(expect), "{expect}: {err}");
        assert_eq!(law.save_state().unwrap(), before, "{expect}");
    }
}
