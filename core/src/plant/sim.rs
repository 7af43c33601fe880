//! A simulated plant: G(z), a trial mode and output noise.

use serde::{Deserialize, Serialize};

use super::noise::OutputNoise;
use super::{PeriodicSolver, TransferFunction};
use crate::Error;

/// How a trial relates to the previous one.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum TrialMode {
    /// The input repeats and the plant is in periodic steady state: Y(k) = G(e^{jω_k})U(k).
    /// Only a stable plant has one.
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

/// A plant for trials of one length, with what its mode needs precomputed.
#[derive(Debug, Clone)]
pub struct SimulatedPlant {
    simulation: Simulation,
    noise: OutputNoise,
    n: usize,
}

#[derive(Debug, Clone)]
enum Simulation {
    Periodic(PeriodicSolver),
    Transient(TransferFunction),
}

impl SimulatedPlant {
    /// A plant for trials of `n` samples. Periodic mode precomputes its steady-state solver
    /// here, and refuses a plant that is not stable: such a plant has no periodic steady state.
    pub fn new(
        plant: TransferFunction,
        mode: TrialMode,
        noise: OutputNoise,
        n: usize,
    ) -> Result<Self, Error> {
        if n == 0 {
            return Err(Error::EmptyTrial);
        }
        let simulation = match mode {
            TrialMode::Periodic => Simulation::Periodic(PeriodicSolver::new(plant, n)?),
            TrialMode::Transient => Simulation::Transient(plant),
        };
        Ok(SimulatedPlant {
            simulation,
            noise,
            n,
        })
    }

    /// The trial length this plant was built for.
    pub fn trial_len(&self) -> usize {
        self.n
    }

    /// Runs trial number `trial` with input `u`, which must have the trial length.
    pub fn run(&self, trial: u64, u: &[f64]) -> Result<Trial, Error> {
        if u.len() != self.n {
            return Err(Error::InputLength {
                expected: self.n,
                got: u.len(),
            });
        }
        let y_clean = match &self.simulation {
            Simulation::Periodic(solver) => solver.simulate(u)?,
            Simulation::Transient(plant) => {
                let mut y = vec![0.0; self.n];
                plant.simulate(u, &mut y);
                y
            }
        };
        let mut y = y_clean.clone();
        self.noise.add(trial, &mut y);
        Ok(Trial { y, y_clean })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn motor(mode: TrialMode, noise: OutputNoise, n: usize) -> SimulatedPlant {
        SimulatedPlant::new(TransferFunction::linear_motor(), mode, noise, n).unwrap()
    }

    #[test]
    fn a_seed_gives_the_same_trial_twice_and_noise_is_added_to_the_clean_output() {
        let sim = motor(TrialMode::Periodic, OutputNoise::new(0.1, 42), 300);
        let u: Vec<f64> = (0..300).map(|t| (t as f64 * 0.02).sin()).collect();
        let a = sim.run(5, &u).unwrap();
        assert_eq!(a, sim.run(5, &u).unwrap());
        assert_ne!(a.y, a.y_clean);
        let quiet = motor(TrialMode::Periodic, OutputNoise::new(0.0, 42), 300);
        assert_eq!(quiet.run(5, &u).unwrap().y, a.y_clean);
    }

    #[test]
    fn transient_trials_start_from_rest_periodic_ones_do_not() {
        let u = vec![1.0; 50];
        let quiet = OutputNoise::new(0.0, 0);
        let transient = motor(TrialMode::Transient, quiet, 50).run(1, &u).unwrap();
        let periodic = motor(TrialMode::Periodic, quiet, 50).run(1, &u).unwrap();
        assert_eq!(transient.y[0], 0.0); // one-step delay from rest
        assert_ne!(periodic.y[0], 0.0);
    }

    #[test]
    fn an_input_of_another_length_is_refused() {
        let sim = motor(TrialMode::Transient, OutputNoise::new(0.0, 0), 50);
        let err = sim.run(1, &[1.0; 49]).unwrap_err();
        assert!(matches!(
            err,
            Error::InputLength {
                expected: 50,
                got: 49
            }
        ));
        assert!(matches!(
            SimulatedPlant::new(
                TransferFunction::linear_motor(),
                TrialMode::Transient,
                OutputNoise::new(0.0, 0),
                0
            ),
            Err(Error::EmptyTrial)
        ));
    }

    #[test]
    fn unstable_and_marginal_plants_are_refused_in_periodic_mode_only() {
        for (what, den) in [("pole at 1.01", [1.0, -1.01]), ("integrator", [1.0, -1.0])] {
            let g = TransferFunction::from_polynomials(&[1.0, 0.0], &den).unwrap();
            let noise = OutputNoise::new(0.0, 0);
            let err = SimulatedPlant::new(g.clone(), TrialMode::Periodic, noise, 100)
                .expect_err(what)
                .to_string();
            assert!(
                err.contains("not stable") && err.contains("periodic") && err.contains("transient"),
                "{what}: {err}"
            );
            let transient = SimulatedPlant::new(g, TrialMode::Transient, noise, 100).unwrap();
            let y = transient.run(1, &[1.0; 100]).unwrap().y;
            assert!(
                y[99] >= 100.0,
                "{what}: the step response grows without bound: {}",
                y[99]
            );
        }
    }
}
