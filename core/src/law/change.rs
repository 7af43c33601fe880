//! Telling from a run's own figures that the plant has changed.
//!
//! A learning law's E_rms,i falls trial by trial and then rests at a level set by the noise
//! and what the law cannot reach. A plant that changes lifts it at once. The detector keeps
//! that level ℓ as an exponentially weighted mean of E_rms² over the trials that did not look
//! changed, splits it into the noise σ̂² the law's own estimate predicts
//! ([`super::Law::noise_std`]; 0 for a law without one) and the excess x = max(ℓ − σ̂², 0) the
//! law has not learned away, and calls a change when
//!
//!   E_rms,i² > ℓ + max((ratio² − 1)·x, z·√(2/N)·ℓ)
//!
//! holds for `persist` trials in a row. The first term asks the unlearned error to grow by
//! ratio² (2.25 by default); the second is `z` standard deviations of a trial's E_rms² when the
//! error is white noise (its relative spread is √(2/N), 3% at N = 2000), so where the noise
//! dominates, a change shows as soon as it stands out of the noise. A law without a noise
//! estimate has x = ℓ and keeps the first term only. A burst of the law's own, such as one trial
//! of MFIIC on a bin the noise nearly cancelled, lasts one trial; `persist` = 3 asks for three
//! in a row. The first `warmup` trials after a start or a change are not tested: E_rms is still
//! falling there and ℓ has not settled.
//!
//! Its state is plain data (serde), so a server can store it beside the law's.

use serde::{Deserialize, Serialize};

use crate::Error;

/// How the detector decides: wire data (an axis's `detector`), defined in `ilc-proto`.
pub use ilc_proto::DetectorConfig;

/// Refuses a configuration that makes no sense, naming the setting.
pub fn validate(config: &DetectorConfig) -> Result<(), Error> {
    let bad = |m: &str| Err(Error::InvalidLaw(format!("change detector: {m}")));
    if !(config.ratio.is_finite() && config.ratio > 1.0) {
        return bad("ratio must be finite and > 1");
    }
    if config.persist == 0 {
        return bad("persist must be at least 1");
    }
    if !(config.smoothing > 0.0 && config.smoothing <= 1.0) {
        return bad("smoothing must be in (0, 1]");
    }
    if !(config.z.is_finite() && config.z > 0.0) {
        return bad("z must be finite and > 0");
    }
    Ok(())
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
        validate(&config)?;
        Ok(ChangeDetector {
            config,
            level: None,
            since_change: 0,
            above: 0,
        })
    }

    /// Takes one trial's measured E_rms over `n` samples and the law's noise estimate; true
    /// when it calls a change, after which it starts over as if new.
    pub fn observe(&mut self, e_rms: f64, n: usize, noise_std: Option<f64>) -> bool {
        let e2 = e_rms * e_rms;
        self.since_change += 1;
        let Some(level) = self.level else {
            self.level = Some(e2);
            return false;
        };
        let noise = noise_std.map_or(0.0, |s| s * s);
        let excess = (level - noise).max(0.0);
        let ratio2 = self.config.ratio * self.config.ratio;
        let spread = self.config.z * (2.0 / n as f64).sqrt() * level;
        let threshold = level + ((ratio2 - 1.0) * excess).max(spread);
        if e2 > threshold && self.since_change > u64::from(self.config.warmup) {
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
            assert!(!d.observe(e, 2000, None), "trial {i}");
        }
        // Doubled from trial 201: called at the third trial above, and the detector restarts.
        assert!(!d.observe(0.2, 2000, None));
        assert!(!d.observe(0.2, 2000, None));
        assert!(d.observe(0.2, 2000, None));
        assert_eq!((d.level, d.since_change, d.above), (None, 0, 0));
        // Within the warm-up nothing is tested.
        for _ in 0..5 {
            assert!(!d.observe(if d.level.is_none() { 0.1 } else { 10.0 }, 2000, None));
        }
    }

    #[test]
    fn where_the_noise_dominates_a_rise_out_of_the_noise_is_a_change() {
        let config = DetectorConfig {
            warmup: 0,
            persist: 1,
            ..DetectorConfig::default()
        };
        // ℓ = 0.0101 of which σ̂² = 0.01 is noise: the threshold is ℓ·(1 + 8·√(2/N)).
        let (n, level) = (2000, 0.0101f64);
        let threshold = level * (1.0 + 8.0 * (2.0 / n as f64).sqrt());
        let below = (0.999 * threshold).sqrt();
        let above = (1.001 * threshold).sqrt();
        let second = |e: f64, noise: Option<f64>| {
            let mut d = ChangeDetector::new(config).unwrap();
            d.observe(level.sqrt(), n, noise);
            d.observe(e, n, noise)
        };
        assert!(!second(below, Some(0.1)));
        assert!(second(above, Some(0.1)));
        // Without a noise estimate the same rise is far below 1.5× the level.
        assert!(!second(above, None));
        assert!(!second(1.49 * level.sqrt(), None));
        assert!(second(1.51 * level.sqrt(), None));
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
