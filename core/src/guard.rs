//! The guard: when a trial is so much worse than the run's best that learning should stop.
//!
//! A trial with E_rms > `abort_rms`, or E_rms > `diverge_factor` · min_{j<i} E_rms,j, trips the
//! guard. The trial that trips it is not learned from: a failed sensor or a forged report would
//! otherwise enter the law's state.

use ilc_proto::{Guard, HoldReason};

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
    Ok(())
}

/// Why trial with `e_rms` trips the guard, given the best E_rms of the trials before it.
pub fn verdict(guard: &Guard, e_rms: f64, best_before: Option<f64>) -> Option<HoldReason> {
    if let Some(abort_rms) = guard.abort_rms {
        // A NaN E_rms trips it too.
        if !matches!(
            e_rms.partial_cmp(&abort_rms),
            Some(std::cmp::Ordering::Less | std::cmp::Ordering::Equal)
        ) {
            return Some(HoldReason::Aborted { e_rms, abort_rms });
        }
    }
    match (guard.diverge_factor, best_before) {
        (Some(diverge_factor), Some(best_e_rms))
            if !matches!(
                e_rms.partial_cmp(&(diverge_factor * best_e_rms)),
                Some(std::cmp::Ordering::Less | std::cmp::Ordering::Equal)
            ) =>
        {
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
            },
            Guard {
                diverge_factor: Some(f64::NAN),
                abort_rms: None,
            },
            Guard {
                diverge_factor: None,
                abort_rms: Some(0.0),
            },
        ] {
            assert!(
                matches!(validate(&bad), Err(Error::InvalidGuard(_))),
                "{bad:?}"
            );
        }
        assert!(validate(&GUARD).is_ok());
    }
}
