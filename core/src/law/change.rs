//! Telling from a run's own figures that the plant has changed.
//!
//! A learning law's E_rms,i falls trial by trial and then rests at a level set by the noise
//! and what the law cannot reach. A plant that changes lifts it at once. The detector keeps
//! that level ℓ as an exponentially weighted mean of E_rms² over the trials that did not look
//! changed, and calls a change when
//!
//!   E_rms,i² > ratio²·max(ℓ, σ̂²)
//!
//! holds for `persist` trials in a row, where σ̂ is the law's own noise estimate
//! ([`super::Law::noise_std`], if it has one). A trial's E_rms² of white noise over N samples
//! has a relative spread of √(2/N) (3% at N = 2000), so with the default ratio 1.5 (E_rms
//! 2.25 times ℓ in energy) a stationary run crosses it only by a burst of the law's own,
//! such as a single trial of MFIIC on a bin the noise nearly cancelled; `persist` = 3 asks
//! for three in a row. The first `warmup` trials after a start or a change are not tested:
//! E_rms is still falling there and ℓ has not settled.
//!
//! Its state is plain data (serde), so a server can store it beside the law's.

use serde::{Deserialize, Serialize};

use crate::Error;

/// How the detector decides.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DetectorConfig {
    /// E_rms over the settled level that counts as changed (> 1).
    pub ratio: f64,
    /// Trials in a row above it before a change is called (≥ 1).
    pub persist: u32,
    /// Trials after a start or change that are not tested.
    pub warmup: u32,
    /// Weight of a new trial in the level ℓ, in (0, 1].
    pub smoothing: f64,
}

impl Default for DetectorConfig {
    fn default() -> Self {
        DetectorConfig {
            ratio: 1.5,
            persist: 3,
            warmup: 5,
            smoothing: 0.1,
        }
    }
}

impl DetectorConfig {
    pub fn check(&self) -> Result<(), Error> {
        let bad = |m: &str| Err(Error::InvalidLaw(format!("change detector: {m}")));
        if !(self.ratio.is_finite() && self.ratio > 1.0) {
            return bad("ratio must be finite and > 1");
        }
        if self.persist == 0 {
            return bad("persist must be at least 1");
        }
        if !(self.smoothing > 0.0 && self.smoothing <= 1.0) {
            return bad("smoothing must be in (0, 1]");
        }
        Ok(())
    }
}

/// The detector of one axis.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ChangeDetector {
    pub config: DetectorConfig,
    /// ℓ, the settled E_rms²; `None` before the first trial after a start or change.
    pub level: Option<f64>,
    /// Trials seen since the start or the last change.
    pub since_change: u64,
    /// Trials in a row above the threshold.
    pub above: u32,
}

impl ChangeDetector {
    pub fn new(config: DetectorConfig) -> Result<Self, Error> {
        config.check()?;
        Ok(ChangeDetector {
            config,
            level: None,
            since_change: 0,
            above: 0,
        })
    }

    /// Takes one trial's measured E_rms and the law's noise estimate; true when it calls a
    /// change, after which it starts over as if new.
    pub fn observe(&mut self, e_rms: f64, noise_std: Option<f64>) -> bool {
        let e2 = e_rms * e_rms;
        self.since_change += 1;
        let Some(level) = self.level else {
            self.level = Some(e2);
            return false;
        };
        let floor = noise_std.map_or(0.0, |s| s * s);
        let reference = level.max(floor);
        let ratio2 = self.config.ratio * self.config.ratio;
        if e2 > ratio2 * reference && self.since_change > u64::from(self.config.warmup) {
            self.above += 1;
            if self.above >= self.config.persist {
                *self = ChangeDetector::new(self.config).expect("a checked config");
                return true;
            }
            return false;
        }
        self.above = 0;
        self.level = Some(level + self.config.smoothing * (e2 - level));
        false
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_level_that_stays_is_never_called_a_change_and_one_that_jumps_is_after_persist() {
        let mut d = ChangeDetector::new(DetectorConfig::default()).unwrap();
        // Falling, then flat with a one-trial burst of 10×: no change.
        for i in 1..=200u64 {
            let e = if i == 150 { 1.0 } else { 0.1 + 1.0 / i as f64 };
            assert!(!d.observe(e, Some(0.1)), "trial {i}");
        }
        // Doubled from trial 201: called at the third trial above, and the detector restarts.
        assert!(!d.observe(0.2, Some(0.1)));
        assert!(!d.observe(0.2, Some(0.1)));
        assert!(d.observe(0.2, Some(0.1)));
        assert_eq!((d.level, d.since_change, d.above), (None, 0, 0));
        // Within the warm-up nothing is tested.
        for _ in 0..5 {
            assert!(!d.observe(if d.level.is_none() { 0.1 } else { 10.0 }, None));
        }
    }

    #[test]
    fn the_noise_estimate_bounds_the_level_from_below() {
        let config = DetectorConfig {
            warmup: 0,
            persist: 1,
            ..DetectorConfig::default()
        };
        let mut d = ChangeDetector::new(config).unwrap();
        d.observe(0.1, None);
        // 0.14 is 1.4× the level, and below 1.5× a noise estimate of 0.1: no change.
        assert!(!d.observe(0.14, Some(0.1)));
        // 0.16 is above 1.5·max(level, σ̂).
        assert!(d.observe(0.16, Some(0.1)));
    }

    #[test]
    fn nonsense_configs_are_refused() {
        for c in [
            DetectorConfig {
                ratio: 1.0,
                ..DetectorConfig::default()
            },
            DetectorConfig {
                persist: 0,
                ..DetectorConfig::default()
            },
            DetectorConfig {
                smoothing: 0.0,
                ..DetectorConfig::default()
            },
        ] {
            assert!(ChangeDetector::new(c).is_err());
        }
    }
}
