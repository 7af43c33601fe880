//! The safety envelope of an axis, as wire data: the limits every input it sends must meet,
//! the guard that holds it when trials get worse, and what the server reports about both.
//!
//! `ilc-core` checks and enforces these; here they are plain data.

use std::fmt;

use serde::{Deserialize, Serialize};

/// Bounds on every input an axis sends. Each is optional; none set means no limit.
///
/// An input u meets them when, for every sample k, u_min ≤ u[k] ≤ u_max and
/// u[k] − max_slew ≤ u[k+1] ≤ u[k] + max_slew (in f64 arithmetic, as written), the same
/// across the trial boundary as `boundary` says, and RMS(u − u_prev) ≤ max_change_rms against
/// the input sent before it.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Limits {
    pub u_min: Option<f64>,
    pub u_max: Option<f64>,
    /// Largest |u[k+1] − u[k]| between neighbouring samples of one trial.
    pub max_slew: Option<f64>,
    /// Largest RMS of u_{i+1} − u_i between one input and the next (a trust region).
    pub max_change_rms: Option<f64>,
    /// How one trial joins the next, for `max_slew`: the drive's step from u[N−1] to u[0]
    /// ([`Boundary::Periodic`]), or from `u_rest` to u[0] and from u[N−1] back to `u_rest`
    /// ([`Boundary::FromRest`]).
    ///
    /// `None` checks nothing across the boundary, as protocol 4 did, and a server warns when an
    /// axis has a `max_slew` without it. It is not defaulted to either kind because each is
    /// wrong for the other's drives: from-rest at 0 would bar a periodic drive from any offset
    /// at its ends and still let its wrap-around step reach 2·max_slew, while periodic leaves
    /// the step from rest unchecked. A default would also change the inputs of every axis
    /// stored before protocol 5 at the next start. Only the operator knows how the drive
    /// joins its trials, so the operator says it.
    pub boundary: Option<Boundary>,
    /// The value a drive rests at between trials, for [`Boundary::FromRest`] only (refused
    /// with any other boundary); `None` there is 0. Must lie within [u_min, u_max].
    pub u_rest: Option<f64>,
}

/// How the trials of a drive join, for the slew limit across the trial boundary.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Boundary {
    /// Trials follow each other without a pause: u[N−1] of one is followed by u[0] of the
    /// next, so |u[0] − u[N−1]| ≤ max_slew.
    Periodic,
    /// Each trial starts from and returns to rest at `u_rest`: |u[0] − u_rest| ≤ max_slew and
    /// |u_rest − u[N−1]| ≤ max_slew.
    FromRest,
}

impl Boundary {
    /// The name in TOML, JSON and flags.
    pub fn as_str(self) -> &'static str {
        match self {
            Boundary::Periodic => "periodic",
            Boundary::FromRest => "from-rest",
        }
    }
}

impl fmt::Display for Boundary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl std::str::FromStr for Boundary {
    type Err = String;

    fn from_str(s: &str) -> Result<Boundary, String> {
        match s {
            "periodic" => Ok(Boundary::Periodic),
            "from-rest" => Ok(Boundary::FromRest),
            other => Err(format!(
                "boundary {other:?} is neither \"periodic\" nor \"from-rest\""
            )),
        }
    }
}

impl Limits {
    /// No bound is set.
    pub fn is_unlimited(&self) -> bool {
        *self == Limits::default()
    }

    /// The rest value the ends of a trial are slew-limited against: `u_rest` (0 unless set)
    /// for a from-rest boundary, `None` otherwise.
    pub fn rest(&self) -> Option<f64> {
        (self.boundary == Some(Boundary::FromRest)).then(|| self.u_rest.unwrap_or(0.0))
    }
}

/// When an axis stops learning and holds its input. Each rule is optional.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Guard {
    /// Hold when a trial's E_rms exceeds this factor times the best E_rms so far.
    pub diverge_factor: Option<f64>,
    /// Hold when a trial's E_rms exceeds this.
    pub abort_rms: Option<f64>,
    /// Hold when a trial's apparent plant gain ‖y‖/‖u‖ falls below 1/gain_drop of the running
    /// estimate (a dead sensor, an open loop): such a trial never diverges from its own best,
    /// and a law learning from it drives the input to its limits.
    pub gain_drop: Option<f64>,
}

impl Guard {
    /// No rule is set.
    pub fn is_off(&self) -> bool {
        *self == Guard::default()
    }
}

/// The limits an input sits on (within rounding): those that bind it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Binding {
    pub u_min: bool,
    pub u_max: bool,
    /// A step between neighbouring samples (or across the trial boundary) at `max_slew`.
    pub max_slew: bool,
    /// The change from the input before at `max_change_rms`.
    pub max_change_rms: bool,
}

impl Binding {
    pub fn any(&self) -> bool {
        self.u_min || self.u_max || self.max_slew || self.max_change_rms
    }
}

impl fmt::Display for Binding {
    /// The binding limits by setting name, `u_max, max_slew`; `none` when none binds.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let names: Vec<&str> = [
            (self.u_min, "u_min"),
            (self.u_max, "u_max"),
            (self.max_slew, "max_slew"),
            (self.max_change_rms, "max_change_rms"),
        ]
        .into_iter()
        .filter_map(|(on, name)| on.then_some(name))
        .collect();
        if names.is_empty() {
            f.write_str("none")
        } else {
            f.write_str(&names.join(", "))
        }
    }
}

/// How the projection onto the limits changed the input the law proposed.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct ClampSummary {
    /// Samples the projection moved.
    pub samples: u32,
    /// Largest |proposed − sent| over the trial.
    pub max_shift: f64,
    /// RMS of proposed − sent over the trial.
    pub rms_shift: f64,
}

/// Clamping since the axis was created or last reset.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct ClampTotals {
    /// Inputs the projection changed.
    pub inputs: u64,
    /// Samples moved, over all those inputs.
    pub samples: u64,
    /// Largest |proposed − sent| seen.
    pub max_shift: f64,
}

impl ClampTotals {
    pub fn add(&mut self, clamp: &ClampSummary) {
        self.inputs += 1;
        self.samples += u64::from(clamp.samples);
        self.max_shift = self.max_shift.max(clamp.max_shift);
    }
}

/// Why an axis is held.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum HoldReason {
    /// E_rms rose above `diverge_factor` × the best E_rms so far.
    Diverged {
        e_rms: f64,
        best_e_rms: f64,
        diverge_factor: f64,
    },
    /// E_rms rose above `abort_rms`.
    Aborted { e_rms: f64, abort_rms: f64 },
    /// An operator asked for it.
    Manual,
    /// The trial's apparent plant gain ‖y‖/‖u‖ fell below 1/`gain_drop` of the running
    /// estimate.
    GainDropped {
        gain: f64,
        estimate: f64,
        gain_drop: f64,
    },
}

impl fmt::Display for HoldReason {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            HoldReason::Diverged {
                e_rms,
                best_e_rms,
                diverge_factor,
            } => write!(
                f,
                "diverged: E_rms {e_rms:.3e} > {diverge_factor} x best {best_e_rms:.3e}"
            ),
            HoldReason::Aborted { e_rms, abort_rms } => {
                write!(f, "aborted: E_rms {e_rms:.3e} > abort_rms {abort_rms:.3e}")
            }
            HoldReason::Manual => f.write_str("held by hand"),
            HoldReason::GainDropped {
                gain,
                estimate,
                gain_drop,
            } => write!(
                f,
                "gain dropped: the plant's apparent gain ‖y‖/‖u‖ = {gain:.3e} is below 1/{gain_drop} \
                 of its estimate {estimate:.3e} (a dead sensor or an open loop?)"
            ),
        }
    }
}

/// An axis that has stopped learning and answers with a fixed input.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Hold {
    pub reason: HoldReason,
    /// The trial that caused the hold; for a manual hold, the last trial done.
    pub trial: u64,
    /// The trial whose input the axis rolled back to (the best so far), if it did.
    pub rollback_to: Option<u64>,
    pub unix_ms: u64,
}

impl fmt::Display for Hold {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} at trial {}", self.reason, self.trial)?;
        if let Some(best) = self.rollback_to {
            write!(f, ", input rolled back to trial {best}'s")?;
        }
        Ok(())
    }
}

/// What became of one trial report that was accepted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum TrialOutcome {
    /// The law learned from it.
    #[default]
    Learned,
    /// It tripped the guard: not learned, and the axis was held.
    Tripped,
    /// It was driven while the axis was held: recorded, not learned.
    Held,
    /// Learned, and it showed the plant had changed: the law forgot its estimate and
    /// restarted its schedule.
    Restarted,
    /// The drive reported that the trial failed: recorded, not learned; the same input is
    /// sent again, for the next iteration.
    Failed,
}

/// Something that happened to an axis besides a trial.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum AxisEvent {
    Held(Hold),
    /// Learning resumed; the next trial is `iteration`.
    Resumed {
        iteration: u64,
        unix_ms: u64,
    },
    /// The axis started again from iteration 1; its old trials are kept as run `archived`.
    Reset {
        archived: u64,
        unix_ms: u64,
    },
    /// Trial `trial` showed the plant had changed; the law restarted from it.
    PlantChanged {
        trial: u64,
        unix_ms: u64,
    },
    /// A report for trial `trial`, already recorded with another y, was refused as
    /// `conflict`: a second plant is driving the axis. `conflicts` counts them in this run.
    Conflict {
        trial: u64,
        conflicts: u64,
        unix_ms: u64,
    },
}

impl fmt::Display for AxisEvent {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            AxisEvent::Held(hold) => write!(f, "held: {hold}"),
            AxisEvent::Resumed { iteration, .. } => {
                write!(f, "resumed: learning again from trial {iteration}")
            }
            AxisEvent::Reset { archived, .. } => {
                write!(f, "reset: the old trials are run {archived}")
            }
            AxisEvent::PlantChanged { trial, .. } => write!(
                f,
                "plant changed: trial {trial} stood out of the settled error; the law restarted"
            ),
            AxisEvent::Conflict {
                trial, conflicts, ..
            } => write!(
                f,
                "conflict: a report for trial {trial} differs from the recorded one (another \
                 plant is driving the axis); refused, {conflicts} in this run"
            ),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn limits_read_from_toml_with_any_subset_and_refuse_unknown_names() {
        let l: Limits = toml::from_str("u_max = 2.0\nmax_slew = 0.2").unwrap();
        assert_eq!(
            l,
            Limits {
                u_max: Some(2.0),
                max_slew: Some(0.2),
                ..Limits::default()
            }
        );
        assert!(Limits::default().is_unlimited() && !l.is_unlimited());
        let err = toml::from_str::<Limits>("u_maks = 2.0").unwrap_err();
        assert!(err.to_string().contains("u_maks"), "{err}");
        let err = toml::from_str::<Guard>("diverge = 3.0").unwrap_err();
        assert!(err.to_string().contains("diverge"), "{err}");
    }

    #[test]
    fn a_hold_says_why_when_and_where_it_rolled_back() {
        let hold = Hold {
            reason: HoldReason::Diverged {
                e_rms: 0.9,
                best_e_rms: 0.1,
                diverge_factor: 3.0,
            },
            trial: 17,
            rollback_to: Some(12),
            unix_ms: 0,
        };
        assert_eq!(
            hold.to_string(),
            "diverged: E_rms 9.000e-1 > 3 x best 1.000e-1 at trial 17, \
             input rolled back to trial 12's"
        );
    }

    #[test]
    fn clamp_totals_add_up() {
        let mut t = ClampTotals::default();
        for (samples, max_shift) in [(3, 0.5), (1, 2.0), (4, 1.0)] {
            t.add(&ClampSummary {
                samples,
                max_shift,
                rms_shift: 0.0,
            });
        }
        assert_eq!((t.inputs, t.samples, t.max_shift), (3, 8, 2.0));
    }
}
