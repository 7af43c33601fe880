//! The one merge: one description of an axis put over another, field by field.

use ilc_proto::{Guard, Limits};

use super::params::{AxisParams, ReferenceParams, StageParams, StopParams};

/// `self` with every field `over` has replaced by `over`'s: flags over a file, or an
/// operator's flags over an axis's live limits.
pub trait Overlay {
    fn overridden_by(self, over: Self) -> Self;
}

impl Overlay for AxisParams {
    fn overridden_by(self, over: AxisParams) -> AxisParams {
        AxisParams {
            id: over.id.or(self.id),
            law: self.law.overridden_by(over.law),
            reference: self.reference.overridden_by(over.reference),
            stages: self.stages.overridden_by(over.stages),
            stop: self.stop.overridden_by(over.stop),
            limits: self.limits.overridden_by(over.limits),
            guard: self.guard.overridden_by(over.guard),
            detector: over.detector.or(self.detector),
            units: over.units.or(self.units),
            input_units: over.input_units.or(self.input_units),
        }
    }
}

impl Overlay for ReferenceParams {
    fn overridden_by(self, over: ReferenceParams) -> ReferenceParams {
        ReferenceParams {
            kind: over.kind.or(self.kind),
            amplitude: over.amplitude.or(self.amplitude),
            f0: over.f0.or(self.f0),
            f1: over.f1.or(self.f1),
            n: over.n.or(self.n),
            sample_period: over.sample_period.or(self.sample_period),
            sweep_end: over.sweep_end.or(self.sweep_end),
            values: over.values.or(self.values),
            csv: over.csv.or(self.csv),
        }
    }
}

impl Overlay for StageParams {
    fn overridden_by(self, over: StageParams) -> StageParams {
        StageParams {
            e1: over.e1.or(self.e1),
            e2: over.e2.or(self.e2),
            e3: over.e3.or(self.e3),
        }
    }
}

impl Overlay for StopParams {
    fn overridden_by(self, over: StopParams) -> StopParams {
        StopParams {
            max_trials: over.max_trials.or(self.max_trials),
            target_rms: over.target_rms.or(self.target_rms),
        }
    }
}

impl Overlay for Limits {
    fn overridden_by(self, over: Limits) -> Limits {
        Limits {
            u_min: over.u_min.or(self.u_min),
            u_max: over.u_max.or(self.u_max),
            max_slew: over.max_slew.or(self.max_slew),
            max_change_rms: over.max_change_rms.or(self.max_change_rms),
            boundary: over.boundary.or(self.boundary),
            u_rest: over.u_rest.or(self.u_rest),
        }
    }
}

impl Overlay for Guard {
    fn overridden_by(self, over: Guard) -> Guard {
        Guard {
            diverge_factor: over.diverge_factor.or(self.diverge_factor),
            abort_rms: over.abort_rms.or(self.abort_rms),
            gain_drop: over.gain_drop.or(self.gain_drop),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::law::grammar::LawParams;

    #[test]
    fn a_field_over_wins_and_one_it_lacks_is_kept() {
        let file = AxisParams {
            id: Some("file".into()),
            law: LawParams::preset("ag-frf"),
            stop: StopParams {
                max_trials: Some(500),
                target_rms: Some(0.1),
            },
            limits: Limits {
                u_min: Some(-1.0),
                u_max: Some(1.0),
                ..Limits::default()
            },
            units: Some("mm".into()),
            ..AxisParams::default()
        };
        let flags = AxisParams {
            stop: StopParams {
                max_trials: Some(7),
                target_rms: None,
            },
            limits: Limits {
                u_max: Some(1.5),
                ..Limits::default()
            },
            ..AxisParams::default()
        };
        let merged = file.clone().overridden_by(flags);
        assert_eq!(merged.id.as_deref(), Some("file"));
        assert_eq!(merged.law, LawParams::preset("ag-frf"));
        assert_eq!(
            merged.stop,
            StopParams {
                max_trials: Some(7),
                target_rms: Some(0.1)
            }
        );
        assert_eq!(
            (merged.limits.u_min, merged.limits.u_max),
            (Some(-1.0), Some(1.5))
        );
        assert_eq!(merged.units.as_deref(), Some("mm"));
        // Nothing over it: the file as it was.
        assert_eq!(file.clone().overridden_by(AxisParams::default()), file);
    }
}
