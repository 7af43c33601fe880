//! The offline trial loop against closed forms.

use ilc_core::law::build;
use ilc_core::law::grammar::preset;
use ilc_core::plant::{OutputNoise, SimulatedPlant, TransferFunction, TrialMode};
use ilc_core::reference::chirp;
use ilc_core::{run, run_with, Error, RunOptions};

fn plant(mode: TrialMode, std: f64, seed: u64) -> SimulatedPlant {
    SimulatedPlant::new(
        TransferFunction::linear_motor(),
        mode,
        OutputNoise::new(std, seed),
        reference().len(),
    )
    .unwrap()
}

fn reference() -> Vec<f64> {
    chirp(1.0, 0.0, 100.0, 2000, 1e-3)
}

#[test]
fn a_seed_gives_the_same_run_twice_and_another_seed_does_not() {
    let r = reference();
    let go = |seed| {
        let mut law = build(&preset("ag-mfiic").unwrap(), &r).unwrap();
        run_with(
            law.as_mut(),
            &plant(TrialMode::Periodic, 0.1, seed),
            &r,
            40,
            RunOptions {
                gains_at: Some(7),
                ..RunOptions::default()
            },
        )
        .unwrap()
    };
    let a = go(11);
    assert_eq!(a, go(11));
    assert_ne!(a.e_rms, go(12).e_rms);
    assert_eq!(a.e_rms.len(), 40);
    assert_eq!(a.e_rms_noise_free.len(), 40);
}

#[test]
fn noise_free_periodic_mfiic_tracks_exactly_from_trial_two() {
    // Y = G·U exactly in periodic mode, so U_2 = U_1·R/Y_1 = R/G and e_2 = 0.
    let r = reference();
    let mut law = build(&preset("mfiic").unwrap(), &r).unwrap();
    let out = run(law.as_mut(), &plant(TrialMode::Periodic, 0.0, 0), &r, 5).unwrap();
    assert!(out.e_rms[0] > 0.1, "trial 1 runs u = r untracked");
    for i in 1..5 {
        assert!(out.e_rms[i] < 1e-9, "trial {}: {}", i + 1, out.e_rms[i]);
    }
    assert_eq!(
        out.e_rms, out.e_rms_noise_free,
        "no noise: measured = clean"
    );
    assert_eq!(out.gains, None);
}

#[test]
fn noise_free_rms_excludes_the_noise_and_measured_rms_includes_it() {
    // At A = 0.5 the measured error cannot fall below the noise itself, while the clean
    // error r − G·u of AG-MFIIC falls well below A.
    let r = reference();
    let a = 0.5;
    let mut law = build(&preset("ag-mfiic").unwrap(), &r).unwrap();
    let out = run(law.as_mut(), &plant(TrialMode::Periodic, a, 3), &r, 200).unwrap();
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let measured = mean(&out.e_rms[100..]);
    let clean = mean(&out.e_rms_noise_free[100..]);
    assert!(
        measured > 0.97 * a && measured < 1.1 * a,
        "measured {measured}"
    );
    assert!(clean < 0.3 * a, "clean {clean}");
}

#[test]
fn gains_are_recorded_at_the_chosen_trial() {
    let r = reference();
    let mut law = build(&preset("ag-mfiic").unwrap(), &r).unwrap();
    let options = RunOptions {
        gains_at: Some(8),
        ..RunOptions::default()
    };
    let out = run_with(
        law.as_mut(),
        &plant(TrialMode::Transient, 0.02, 1),
        &r,
        10,
        options,
    )
    .unwrap();
    let gains = out.gains.expect("gains at trial 8");
    assert_eq!(gains.len(), 1001);
    let active = gains.iter().filter(|g| **g > 0.0).count();
    assert!(active > 900, "{active} bins learn");
    assert!(gains.iter().all(|g| *g == 0.0 || *g == 0.125));
}

#[test]
fn bad_runs_are_refused() {
    let r = reference();
    let mut law = build(&preset("mfiic").unwrap(), &r).unwrap();
    let p = plant(TrialMode::Periodic, 0.1, 0);
    assert!(matches!(run(law.as_mut(), &p, &r, 0), Err(Error::NoTrials)));
    assert!(matches!(
        run(law.as_mut(), &p, &r[..1000], 3),
        Err(Error::LengthMismatch {
            reference: 1000,
            law: 2000
        })
    ));
}
