//! Defence in depth on the drive side: every input is checked against the axis's limits
//! before it reaches the drive, whatever the server promised.
//!
//! The server projects every input onto the limits it knows, but a misconfigured server, a
//! wrong axis or a bug must not move a real motor outside what the bridge's operator allows.
//! An input that fails the check is not driven and the loop stops with [`Error::Unsafe`]:
//! for a real drive, stopping is the safe state.

use ilc_core::Envelope;

use crate::drive::{Drive, Measured};
use crate::state_file::StateFile;
use crate::Error;

/// A [`Drive`] that drives only inputs meeting its [`Envelope`]. The trust region
/// (`max_change_rms`) is measured from the last input this wrapper actually handed to the
/// drive; before the first there is none, unless a [`StateFile`] kept it from an earlier run.
#[derive(Debug)]
pub struct GuardedDrive<D> {
    inner: D,
    axis: String,
    envelope: Envelope,
    last_driven: Option<Vec<f64>>,
    state: Option<StateFile>,
}

impl<D: Drive> GuardedDrive<D> {
    pub fn new(inner: D, axis: &str, envelope: Envelope) -> Self {
        GuardedDrive {
            inner,
            axis: axis.to_string(),
            envelope,
            last_driven: None,
            state: None,
        }
    }

    /// Starts from the input `state` kept, if any, and keeps each input driven there once
    /// the drive has taken it, before the trial is reported.
    pub fn with_state(mut self, state: StateFile) -> Result<Self, Error> {
        self.last_driven = state.load()?;
        if self.last_driven.is_some() {
            tracing::info!(axis = self.axis, file = %state.path().display(), "the trust region starts from the last input driven before");
        }
        self.state = Some(state);
        Ok(self)
    }

    /// The last input handed to the drive, if any.
    pub fn last_driven(&self) -> Option<&[f64]> {
        self.last_driven.as_deref()
    }

    pub fn into_inner(self) -> D {
        self.inner
    }
}

impl<D: Drive> Drive for GuardedDrive<D> {
    fn run_trial(&mut self, iteration: u64, u: &[f64]) -> Result<Measured, Error> {
        if let Err(violation) = self.envelope.check(u, self.last_driven.as_deref()) {
            tracing::error!(axis = self.axis, trial = iteration, %violation, "refusing to drive an input outside the limits");
            return Err(Error::Unsafe {
                axis: self.axis.clone(),
                trial: iteration,
                violation,
            });
        }
        // Recorded before the drive runs: once handed over, the drive may have applied it
        // even if the trial then fails.
        match &mut self.last_driven {
            Some(last) => {
                last.clear();
                last.extend_from_slice(u);
            }
            slot => *slot = Some(u.to_vec()),
        }
        let measured = self.inner.run_trial(iteration, u);
        let Some(state) = &self.state else {
            return measured;
        };
        // Kept before the report: a restart then measures from this input.
        match (state.store(&self.axis, iteration, u), measured) {
            (Ok(()), measured) => measured,
            (Err(e), Ok(_)) => Err(e),
            (Err(e), Err(trial)) => {
                tracing::error!(axis = self.axis, trial = iteration, error = %e, "cannot keep the input driven");
                Err(trial)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use std::sync::{Arc, Mutex};

    use ilc_core::envelope::Violation;
    use ilc_proto::Limits;

    use super::*;

    /// Trial number and input of each call.
    type Driven = Vec<(u64, Vec<f64>)>;

    /// Records every input it is asked to drive and answers y = u.
    #[derive(Clone, Default)]
    struct Recorder(Arc<Mutex<Driven>>);

    impl Drive for Recorder {
        fn run_trial(&mut self, iteration: u64, u: &[f64]) -> Result<Measured, Error> {
            self.0.lock().unwrap().push((iteration, u.to_vec()));
            Ok(Measured {
                y: u.to_vec(),
                y_clean: None,
                drive: None,
            })
        }
    }

    fn guarded(limits: Limits) -> (GuardedDrive<Recorder>, Recorder) {
        let recorder = Recorder::default();
        let envelope = Envelope::new(&limits).unwrap();
        (GuardedDrive::new(recorder.clone(), "x", envelope), recorder)
    }

    #[test]
    fn an_input_outside_the_box_or_slew_is_refused_and_never_driven() {
        let (mut drive, recorder) = guarded(Limits {
            u_min: Some(-2.0),
            u_max: Some(2.0),
            max_slew: Some(0.5),
            ..Limits::default()
        });
        assert_eq!(
            drive.run_trial(1, &[0.0, 0.5, 1.0]).unwrap().y,
            [0.0, 0.5, 1.0]
        );

        let err = drive.run_trial(2, &[0.0, 0.5, 2.5]).unwrap_err();
        assert_eq!(
            err.to_string(),
            "refusing to drive axis x trial 2: u[2] = 2.5 is above u_max = 2"
        );
        let err = drive.run_trial(3, &[0.0, 0.6, 1.0]).unwrap_err();
        match err {
            Error::Unsafe {
                axis,
                trial: 3,
                violation: Violation::Slew { index: 0, .. },
            } if axis == "x" => {}
            other => panic!("expected a slew refusal of trial 3, got {other:?}"),
        }
        let err = drive.run_trial(4, &[-2.5, -2.0, -1.5]).unwrap_err();
        assert!(
            err.to_string().contains("u[0] = -2.5 is below u_min = -2"),
            "{err}"
        );
        let err = drive.run_trial(5, &[0.0, f64::NAN, 0.0]).unwrap_err();
        assert!(
            err.to_string().contains("u[1] is not a finite number"),
            "{err}"
        );

        let driven = recorder.0.lock().unwrap();
        assert_eq!(*driven, [(1, vec![0.0, 0.5, 1.0])]);
        assert_eq!(drive.last_driven(), Some(&[0.0, 0.5, 1.0][..]));
    }

    #[test]
    fn the_trust_region_is_measured_from_the_last_input_actually_driven() {
        let (mut drive, recorder) = guarded(Limits {
            max_change_rms: Some(1.0),
            ..Limits::default()
        });
        // No previous input: any first input is within the trust region.
        assert_eq!(drive.last_driven(), None);
        drive.run_trial(1, &[5.0, 5.0]).unwrap();
        // 0.9 from the first.
        drive.run_trial(2, &[5.9, 5.9]).unwrap();
        // 1.8 from the first but 0.9 from the second, the last driven: allowed.
        drive.run_trial(3, &[6.8, 6.8]).unwrap();
        // 2 from the last driven: refused, and it does not become the previous input.
        let err = drive.run_trial(4, &[8.8, 8.8]).unwrap_err();
        assert!(
            matches!(err, Error::Unsafe { trial: 4, violation: Violation::Change { rms, .. }, .. } if (rms - 2.0).abs() < 1e-12),
            "{err:?}"
        );
        assert!(
            err.to_string().contains("above max_change_rms = 1"),
            "{err}"
        );
        // Measured from trial 3's input, not from the refused one: 0.5 away, allowed.
        drive.run_trial(4, &[7.3, 7.3]).unwrap();
        let driven: Vec<u64> = recorder.0.lock().unwrap().iter().map(|(i, _)| *i).collect();
        assert_eq!(driven, [1, 2, 3, 4]);
        assert_eq!(drive.last_driven(), Some(&[7.3, 7.3][..]));
    }

    #[test]
    fn without_limits_only_non_finite_input_is_refused() {
        let (mut drive, recorder) = guarded(Limits::default());
        drive.run_trial(1, &[1e300, -1e300]).unwrap();
        assert!(drive.run_trial(2, &[f64::INFINITY, 0.0]).is_err());
        assert_eq!(recorder.0.lock().unwrap().len(), 1);
    }
}
