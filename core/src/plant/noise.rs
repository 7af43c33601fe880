//! Output noise d ~ N(0, A²), reproducible per (seed, trial).

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

/// White Gaussian output noise.
///
/// The noise of trial i is drawn from its own ChaCha stream (seed, stream = i), so it depends
/// only on the seed and the trial number: a plant that restarts, or resends a trial, sees the
/// same noise as an uninterrupted run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OutputNoise {
    pub std: f64,
    pub seed: u64,
}

impl OutputNoise {
    pub fn new(std: f64, seed: u64) -> Self {
        OutputNoise { std, seed }
    }

    /// Adds trial `trial`'s noise to `y`.
    pub fn add(&self, trial: u64, y: &mut [f64]) {
        if self.std == 0.0 {
            return;
        }
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed);
        rng.set_stream(trial);
        for v in y.iter_mut() {
            let d: f64 = StandardNormal.sample(&mut rng);
            *v += self.std * d;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_seed_and_trial_same_noise_and_others_differ() {
        let draw = |seed, trial| {
            let mut y = vec![0.0; 500];
            OutputNoise::new(0.5, seed).add(trial, &mut y);
            y
        };
        assert_eq!(draw(7, 3), draw(7, 3));
        assert_ne!(draw(7, 3), draw(7, 4));
        assert_ne!(draw(7, 3), draw(8, 3));
    }

    #[test]
    fn noise_has_the_requested_spread() {
        let mut y = vec![0.0; 200_000];
        OutputNoise::new(0.5, 1).add(1, &mut y);
        let mean = y.iter().sum::<f64>() / y.len() as f64;
        let var = y.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / y.len() as f64;
        assert!(mean.abs() < 0.01, "mean {mean}");
        assert!((var.sqrt() - 0.5).abs() < 0.005, "std {}", var.sqrt());
    }
}
