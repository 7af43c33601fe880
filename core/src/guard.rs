//! The guard: when a trial is so much worse than the run's best that learning should stop.
//!
//! A trial with E_rms > `abort_rms`, or E_rms > `diverge_factor` · min_{j<i} E_rms,j, trips the
//! guard. The trial that trips it is not learned from: a failed sensor or a forged report would
//! otherwise enter the law's state.
//!
//! A dead sensor (y ≈ 0 from trial 1) never diverges from its own best, so `gain_drop` watches
//! the plant's apparent gain g_i = ‖y_i‖/‖u_i‖ instead: trial i trips it when
//! g_i < ĝ_{i−1}/gain_drop, where the running estimate ĝ is the mean of 1 and the apparent
//! gains of the trials learned so far, ĝ_i = (1 + Σ_j g_j)/(1 + n). The 1 is the gain the first
//! input u_1 = r presumes (an ILC plant is a loop that tracks its input, y ≈ u where the
//! reference lives), so a sensor dead from trial 1 trips at once; a plant scaled far from 1
//! needs a gain_drop above 1/g, or none. A trial driven with u = 0 says nothing about the gain
//! and never trips it.

use ilc_proto::{Guard, HoldReason};
use serde::{Deserialize, Serialize};

use crate::Error;

/// Refuses rules that make no sense, naming the setting.
pub fn validate(guard: &Guard) -> Result<(), Error> {
    if guard
        .diverge_factor
        .is_some_and(|f| !(f.is_finite() && f > 1.0))
    {
        return Err(Error::InvalidGuard(
            "diverge_factor must be a finite number above 1".into(),
        ));
    }
    if guard.abort_rms.is_some_and(|a| !(a.is_finite() && a > 0.0)) {
        return Err(Error::InvalidGuard(
            "abort_rms must be a finite number above 0".into(),
        ));
    }
    if guard.gain_drop.is_some_and(|g| !(g.is_finite() && g > 1.0)) {
        return Err(Error::InvalidGuard(
            "gain_drop must be a finite number above 1".into(),
        ));
    }
    Ok(())
}

/// The running estimate of the plant's apparent gain (module docs): the sum and count of the
/// gains of the trials learned, beside the prior 1.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct GainEstimate {
    pub sum: f64,
    pub trials: u64,
}

impl GainEstimate {
    /// ĝ = (1 + Σ g)/(1 + n).
    pub fn value(&self) -> f64 {
        (1.0 + self.sum) / (1.0 + self.trials as f64)
    }

    /// Counts a learned trial's apparent gain, if it has one.
    pub fn learn(&mut self, gain: Option<f64>) {
        if let Some(g) = gain.filter(|g| g.is_finite()) {
            self.sum += g;
            self.trials += 1;
        }
    }
}

/// ‖y‖/‖u‖, or `None` for u = 0, which says nothing about the gain.
pub fn apparent_gain(y: &[f64], u: &[f64]) -> Option<f64> {
    let norm = |x: &[f64]| x.iter().map(|v| v * v).sum::<f64>().sqrt();
    let u_norm = norm(u);
    (u_norm > 0.0).then(|| norm(y) / u_norm)
}

/// Why a trial whose apparent gain is `gain` trips the `gain_drop` rule, given the estimate.
pub fn gain_verdict(
    guard: &Guard,
    gain: Option<f64>,
    estimate: &GainEstimate,
) -> Option<HoldReason> {
    let (gain_drop, gain) = (guard.gain_drop?, gain?);
    let estimate = estimate.value();
    // A gain that is not a number trips it too.
    (gain.is_nan() || gain * gain_drop < estimate).then_some(HoldReason::GainDropped {
        gain,
        estimate,
        gain_drop,
    })
}

/// Why trial with `e_rms` trips the guard, given the best E_rms of the trials before it.
pub fn verdict(guard: &Guard, e_rms: f64, best_before: Option<f64>) -> Option<HoldReason> {
    // An E_rms that is not a number trips every rule that is set.
    let above = |limit: f64| e_rms.is_nan() || e_rms > limit;
    if let Some(abort_rms) = guard.abort_rms {
        if above(abort_rms) {
            return Some(HoldReason::Aborted { e_rms, abort_rms });
        }
    }
    match (guard.diverge_factor, best_before) {
        (Some(diverge_factor), Some(best_e_rms)) if above(diverge_factor * best_e_rms) => {
            Some(HoldReason::Diverged {
                e_rms,
                best_e_rms,
                diverge_factor,
            })
        }
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const GUARD: Guard = Guard {
        diverge_factor: Some(3.0),
        abort_rms: Some(5.0),
        gain_drop: None,
    };

    #[test]
    fn trips_above_the_factor_times_the_best_and_not_at_it() {
        assert_eq!(verdict(&GUARD, 0.3, Some(0.1)), None);
        assert_eq!(
            verdict(&GUARD, 0.31, Some(0.1)),
            Some(HoldReason::Diverged {
                e_rms: 0.31,
                best_e_rms: 0.1,
                diverge_factor: 3.0
            })
        );
        // The first trial has no best to compare with.
        assert_eq!(verdict(&GUARD, 4.0, None), None);
    }

    #[test]
    fn trips_above_abort_rms_and_on_an_overflowed_error() {
        assert_eq!(
            verdict(&GUARD, 5.5, None),
            Some(HoldReason::Aborted {
                e_rms: 5.5,
                abort_rms: 5.0
            })
        );
        let only_factor = Guard {
            abort_rms: None,
            ..GUARD
        };
        assert!(verdict(&only_factor, f64::INFINITY, Some(1.0)).is_some());
        assert_eq!(verdict(&Guard::default(), f64::INFINITY, Some(1.0)), None);
    }

    #[test]
    fn refuses_rules_that_make_no_sense() {
        for bad in [
            Guard {
                diverge_factor: Some(1.0),
                abort_rms: None,
                gain_drop: None,
            },
            Guard {
                diverge_factor: Some(f64::NAN),
                abort_rms: None,
                gain_drop: None,
            },
            Guard {
                diverge_factor: None,
                abort_rms: Some(0.0),
                gain_drop: None,
            },
            Guard {
                gain_drop: Some(1.0),
                ..Guard::default()
            },
            Guard {
                gain_drop: Some(f64::INFINITY),
                ..Guard::default()
            },
            Guard {
                gain_drop: Some(-10.0),
                ..Guard::default()
            },
        ] {
            assert!(
                matches!(validate(&bad), Err(Error::InvalidGuard(_))),
                "{bad:?}"
            );
        }
        assert!(validate(&GUARD).is_ok());
    }

    #[test]
    fn a_dead_sensor_trips_gain_drop_at_once_and_a_live_one_never() {
        let guard = Guard {
            gain_drop: Some(10.0),
            ..Guard::default()
        };
        let r: Vec<f64> = (0..64).map(|k| (k as f64 * 0.3).sin()).collect();
        let dead: Vec<f64> = r.iter().map(|v| 1e-7 * v).collect();
        let fresh = GainEstimate::default();
        let g = apparent_gain(&dead, &r);
        assert!(matches!(
            gain_verdict(&guard, g, &fresh),
            Some(HoldReason::GainDropped { gain, estimate, gain_drop })
                if (gain - 1e-7).abs() < 1e-15 && estimate == 1.0 && gain_drop == 10.0
        ));
        // A plant of gain 0.5 learned for a while: its estimate follows, and only a drop
        // past a tenth of it trips.
        let mut est = GainEstimate::default();
        for _ in 0..20 {
            let y: Vec<f64> = r.iter().map(|v| 0.5 * v).collect();
            let g = apparent_gain(&y, &r);
            assert_eq!(gain_verdict(&guard, g, &est), None);
            est.learn(g);
        }
        assert!((est.value() - (1.0 + 10.0) / 21.0).abs() < 1e-12);
        assert_eq!(gain_verdict(&guard, Some(0.06), &est), None);
        assert!(gain_verdict(&guard, Some(0.04), &est).is_some());
        assert!(gain_verdict(&guard, Some(f64::NAN), &est).is_some());
        // u = 0 says nothing; no rule set, nothing trips.
        assert_eq!(apparent_gain(&dead, &[0.0; 64]), None);
        assert_eq!(gain_verdict(&guard, None, &fresh), None);
        assert_eq!(gain_verdict(&Guard::default(), g, &fresh), None);
    }
}
