//! The learning gain ρ_i(k): an iteration-axis schedule times an optional frequency-axis factor.

use ilc_proto::{GainSpec, Schedule};

use crate::Error;

/// ρ_i(k) = max(schedule(i), floor) · f(|Y_i(k)|), with f the NLIIC raised cosine or 1.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gain {
    schedule: Schedule,
    floor: f64,
    raised_cosine_eps: Option<f64>,
}

/// Largest constant gain: an inversion step with ρ > 2 moves every bin further from the
/// reference than it was (|1 − ρ| > 1).
pub const MAX_CONSTANT_GAIN: f64 = 2.0;

/// Largest gain floor: a floor above 1 would make every gain larger than the full step.
pub const MAX_FLOOR: f64 = 1.0;

/// Largest power-schedule exponent; 1/i^10 is already zero for practical purposes at i = 100.
pub const MAX_ALPHA: f64 = 10.0;

impl Gain {
    pub fn new(
        schedule: Schedule,
        floor: f64,
        raised_cosine_eps: Option<f64>,
    ) -> Result<Self, Error> {
        let bad = |what: &str| Err(Error::InvalidLaw(what.to_string()));
        match schedule {
            Schedule::Constant { c } if !(c > 0.0 && c <= MAX_CONSTANT_GAIN) => {
                return bad(&format!(
                    "constant gain c = {c} must be above 0 and at most {MAX_CONSTANT_GAIN} \
                     (above 2 every inversion step overshoots)"
                ))
            }
            Schedule::Power { alpha } if !(0.0..=MAX_ALPHA).contains(&alpha) => {
                return bad(&format!(
                    "schedule exponent alpha = {alpha} must be in 0..={MAX_ALPHA}"
                ))
            }
            _ => {}
        }
        if !(0.0..=MAX_FLOOR).contains(&floor) {
            return bad(&format!("gain floor = {floor} must be in 0..={MAX_FLOOR}"));
        }
        if let Some(eps) = raised_cosine_eps {
            if !(eps.is_finite() && eps > 0.0) {
                return bad("raised-cosine epsilon must be finite and > 0");
            }
        }
        Ok(Gain {
            schedule,
            floor,
            raised_cosine_eps,
        })
    }

    pub fn from_spec(spec: &GainSpec) -> Result<Self, Error> {
        Self::new(spec.schedule, spec.floor, spec.raised_cosine_eps)
    }

    /// The iteration-axis gain of trial `i` (1-based).
    pub fn at_iteration(&self, i: u64) -> f64 {
        self.at_count(i as f64)
    }

    /// The schedule at a fractional trial count (at least 1): for laws that count a trial by
    /// how much of it they learned.
    pub fn at_count(&self, trials: f64) -> f64 {
        let i = trials.max(1.0);
        let rho = match self.schedule {
            Schedule::Constant { c } => c,
            Schedule::Harmonic => 1.0 / i,
            Schedule::Power { alpha } => i.powf(-alpha),
        };
        rho.max(self.floor)
    }

    /// The frequency-axis factor for a bin whose measured output Y has |Y|² = `y_norm_sqr`.
    ///
    /// Taking the square keeps the common case (no raised cosine, or |Y| above ε) free of a
    /// square root: the laws call this once per bin per trial.
    pub fn bin_factor(&self, y_norm_sqr: f64) -> f64 {
        match self.raised_cosine_eps {
            Some(eps) if y_norm_sqr <= eps * eps => {
                0.5 * (1.0 - (std::f64::consts::PI * y_norm_sqr.sqrt() / eps).cos())
            }
            _ => 1.0,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn schedules_follow_their_formulas() {
        let c = Gain::new(Schedule::Constant { c: 0.7 }, 0.0, None).unwrap();
        assert_eq!(c.at_iteration(1), 0.7);
        assert_eq!(c.at_iteration(500), 0.7);
        let h = Gain::new(Schedule::Harmonic, 0.0, None).unwrap();
        assert_eq!(h.at_iteration(1), 1.0);
        assert_eq!(h.at_iteration(4), 0.25);
        let p = Gain::new(Schedule::Power { alpha: 0.5 }, 0.0, None).unwrap();
        assert!((p.at_iteration(16) - 0.25).abs() < 1e-15);
    }

    #[test]
    fn floor_bounds_the_schedule_from_below() {
        let h = Gain::new(Schedule::Harmonic, 0.05, None).unwrap();
        assert_eq!(h.at_iteration(10), 0.1);
        assert_eq!(h.at_iteration(100), 0.05);
    }

    #[test]
    fn raised_cosine_rises_from_zero_to_one_at_eps_in_y_squared() {
        let g = Gain::new(Schedule::Constant { c: 1.0 }, 0.0, Some(2.0)).unwrap();
        assert_eq!(g.bin_factor(0.0), 0.0);
        assert!((g.bin_factor(1.0) - 0.5).abs() < 1e-15);
        assert!((g.bin_factor(4.0) - 1.0).abs() < 1e-15);
        assert_eq!(g.bin_factor(9.0), 1.0);
        let plain = Gain::new(Schedule::Harmonic, 0.0, None).unwrap();
        assert_eq!(plain.bin_factor(0.0), 1.0);
    }

    #[test]
    fn nonsense_parameters_are_refused() {
        assert!(Gain::new(Schedule::Constant { c: f64::NAN }, 0.0, None).is_err());
        assert!(Gain::new(Schedule::Constant { c: 0.0 }, 0.0, None).is_err());
        assert!(Gain::new(Schedule::Power { alpha: -1.0 }, 0.0, None).is_err());
        assert!(Gain::new(Schedule::Harmonic, -0.1, None).is_err());
        assert!(Gain::new(Schedule::Harmonic, 0.0, Some(0.0)).is_err());
    }
}
