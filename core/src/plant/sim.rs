//! A simulated plant: G(z), a trial mode and output noise.

use serde::{Deserialize, Serialize};

use super::noise::OutputNoise;
use super::TransferFunction;

/// How a trial relates to the previous one.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum TrialMode {
    /// The input repeats and the plant is in periodic steady state: Y(k) = G(e^{jω_k})U(k).
    #[default]
    Periodic,
    /// Every trial starts from rest.
    Transient,
}

impl std::str::FromStr for TrialMode {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "periodic" => Ok(TrialMode::Periodic),
            "transient" => Ok(TrialMode::Transient),
            other => Err(format!(
                "unknown trial mode `{other}` (expected periodic or transient)"
            )),
        }
    }
}

/// The outcome of one simulated trial.
#[derive(Debug, Clone, PartialEq)]
pub struct Trial {
    /// Measured output, noise included.
    pub y: Vec<f64>,
    /// Noise-free output G·u.
    pub y_clean: Vec<f64>,
}

#[derive(Debug, Clone)]
pub struct SimulatedPlant {
    pub plant: TransferFunction,
    pub mode: TrialMode,
    pub noise: OutputNoise,
}

impl SimulatedPlant {
    pub fn new(plant: TransferFunction, mode: TrialMode, noise: OutputNoise) -> Self {
        SimulatedPlant { plant, mode, noise }
    }

    /// Runs trial number `trial` with input `u`.
    pub fn run(&self, trial: u64, u: &[f64]) -> Trial {
        let mut y_clean = vec![0.0; u.len()];
        match self.mode {
            TrialMode::Periodic => self.plant.simulate_periodic(u, &mut y_clean),
            TrialMode::Transient => self.plant.simulate(u, &mut y_clean),
        }
        let mut y = y_clean.clone();
        self.noise.add(trial, &mut y);
        Trial { y, y_clean }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_seed_gives_the_same_trial_twice_and_noise_is_added_to_the_clean_output() {
        let sim = SimulatedPlant::new(
            TransferFunction::linear_motor(),
            TrialMode::Periodic,
            OutputNoise::new(0.1, 42),
        );
        let u: Vec<f64> = (0..300).map(|t| (t as f64 * 0.02).sin()).collect();
        let a = sim.run(5, &u);
        assert_eq!(a, sim.run(5, &u));
        assert_ne!(a.y, a.y_clean);
        let quiet = SimulatedPlant {
            noise: OutputNoise::new(0.0, 42),
            ..sim.clone()
        };
        assert_eq!(quiet.run(5, &u).y, a.y_clean);
    }

    #[test]
    fn transient_trials_start_from_rest_periodic_ones_do_not() {
        let mk = |mode| {
            SimulatedPlant::new(
                TransferFunction::linear_motor(),
                mode,
                OutputNoise::new(0.0, 0),
            )
        };
        let u = vec![1.0; 50];
        let transient = mk(TrialMode::Transient).run(1, &u);
        let periodic = mk(TrialMode::Periodic).run(1, &u);
        assert_eq!(transient.y[0], 0.0); // one-step delay from rest
        assert_ne!(periodic.y[0], 0.0);
    }
}
