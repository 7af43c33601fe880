//! Property: whatever the reports, the law and the limits, no reply of an axis is outside its
//! limits, and a refused report changes nothing.

use ilc_core::envelope::Envelope;
use ilc_core::law::grammar::{nliic, preset, PRESETS};
use ilc_core::law::testing::circular_plant;
use ilc_proto::{
    AxisConfig, Guard, Limits, ReferenceSpec, StageBounds, StopRule, SweepEnd, TrialReport,
};
use ilc_server::axis::{Axis, Outcome};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn random_limits(rng: &mut ChaCha8Rng) -> Limits {
    let maybe =
        |rng: &mut ChaCha8Rng, lo: f64, hi: f64| rng.gen_bool(0.6).then(|| rng.gen_range(lo..hi));
    Limits {
        u_min: maybe(rng, -3.0, -0.2),
        u_max: maybe(rng, 0.2, 3.0),
        max_slew: maybe(rng, 0.01, 1.0),
        max_change_rms: maybe(rng, 0.01, 1.0),
        boundary: None,
        u_rest: None,
    }
}

fn random_guard(rng: &mut ChaCha8Rng) -> Guard {
    Guard {
        diverge_factor: rng.gen_bool(0.5).then(|| rng.gen_range(1.5..10.0)),
        abort_rms: rng.gen_bool(0.3).then(|| rng.gen_range(0.5..10.0)),
        gain_drop: None,
    }
}

/// A plant's answer, honest or not: the FIR plant at a random gain, a failed sensor, a huge
/// or a tiny output, or noise.
fn random_y(rng: &mut ChaCha8Rng, u: &[f64], r: &[f64]) -> Vec<f64> {
    let clean = circular_plant(u);
    match rng.gen_range(0..6) {
        0 => r.iter().map(|v| 1e-7 * v).collect(),
        1 => clean.iter().map(|v| v * 1e6).collect(),
        2 => vec![0.0; u.len()],
        3 => (0..u.len()).map(|_| rng.gen_range(-5.0..5.0)).collect(),
        _ => {
            let gain = rng.gen_range(0.2..5.0);
            clean
                .iter()
                .map(|v| gain * v + rng.gen_range(-0.05..0.05))
                .collect()
        }
    }
}

#[test]
fn no_reply_is_ever_outside_the_limits() {
    let mut rng = ChaCha8Rng::seed_from_u64(2026);
    let mut checked = 0;
    for case in 0..60 {
        let law = match PRESETS[case % PRESETS.len()] {
            "nliic" => nliic(0.5),
            name => preset(name).unwrap(),
        };
        let limits = random_limits(&mut rng);
        let config = AxisConfig {
            id: format!("p{case}"),
            law,
            reference: ReferenceSpec::Chirp {
                amplitude: rng.gen_range(0.5..4.0),
                f0: 0.0,
                f1: 100.0,
                n: 128,
                sample_period: 1e-3,
                sweep_end: SweepEnd::TrialEnd,
            },
            stages: StageBounds::default(),
            stop: StopRule::default(),
            limits,
            guard: random_guard(&mut rng),
            detector: None,
            units: None,
            input_units: None,
        };
        let r = ilc_core::reference::samples(&config.reference).unwrap();
        let envelope = Envelope::new(&limits).unwrap();
        let mut axis = Axis::create(config).unwrap();
        assert_eq!(
            envelope.check(&axis.current().u, None),
            Ok(()),
            "case {case}: u_1"
        );
        let mut previous = axis.current().u.clone();
        for trial in 0..40 {
            if rng.gen_bool(0.05) {
                let _ = if axis.status().held.is_some() {
                    axis.resume(0)
                } else {
                    axis.hold(0)
                };
            }
            let iteration = axis.current().iteration;
            let report = TrialReport {
                axis: axis.id().into(),
                iteration,
                y: random_y(&mut rng, &axis.current().u, &r),
                y_clean: None,
                drive: None,
                task: None,
            };
            match axis.handle_report(&report, trial) {
                Ok(Outcome::Accepted { .. }) => {}
                other => panic!("case {case} trial {trial}: {other:?}"),
            }
            let u = &axis.current().u;
            if let Err(v) = envelope.check(u, Some(&previous)) {
                panic!("case {case} trial {trial}: reply outside {limits:?}: {v}");
            }
            checked += 1;
            previous = u.clone();
            // A refused report (wrong length) changes nothing.
            let before = axis.stored().unwrap();
            let mut bad = report.clone();
            bad.iteration = axis.current().iteration;
            bad.y.pop();
            assert!(axis.handle_report(&bad, 0).is_err());
            assert_eq!(
                axis.stored().unwrap(),
                before,
                "case {case}: a refusal changed the axis"
            );
        }
    }
    assert_eq!(checked, 60 * 40);
}
