//! What runs a trial: the [`Drive`] trait and the simulated drive.

use crate::Error;
use ilc_core::plant::SimulatedPlant;

/// The outcome of one trial, as sent to the server.
#[derive(Debug, Clone, PartialEq)]
pub struct Measured {
    /// Measured output, one sample per input sample.
    pub y: Vec<f64>,
    /// Noise-free output, known only to simulators.
    pub y_clean: Option<Vec<f64>>,
}

/// Something that turns a trial's input into its measured output: a simulation or a bridge
/// to a real drive. Runs on a blocking thread, so it may block for the whole trial.
pub trait Drive: Send + 'static {
    /// Drives trial `iteration` (1-based) with input `u`. The loop may call this again with
    /// the same iteration after a restart; a simulation should then give the same output.
    fn run_trial(&mut self, iteration: u64, u: &[f64]) -> Result<Measured, Error>;
}

/// A [`SimulatedPlant`] as a drive. Its noise depends only on (seed, trial), so a resent or
/// rerun trial reproduces exactly.
#[derive(Debug, Clone)]
pub struct SimDrive {
    plant: SimulatedPlant,
}

impl SimDrive {
    pub fn new(plant: SimulatedPlant) -> Self {
        SimDrive { plant }
    }
}

impl Drive for SimDrive {
    fn run_trial(&mut self, iteration: u64, u: &[f64]) -> Result<Measured, Error> {
        let trial = self.plant.run(iteration, u);
        Ok(Measured {
            y: trial.y,
            y_clean: Some(trial.y_clean),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ilc_core::plant::{OutputNoise, TransferFunction, TrialMode};

    #[test]
    fn sim_drive_sends_noisy_and_clean_output_and_repeats_a_trial_exactly() {
        let plant = SimulatedPlant::new(
            TransferFunction::linear_motor(),
            TrialMode::Periodic,
            OutputNoise::new(0.1, 9),
        );
        let mut drive = SimDrive::new(plant.clone());
        let u: Vec<f64> = (0..64).map(|t| (t as f64 * 0.1).sin()).collect();
        let first = drive.run_trial(3, &u).unwrap();
        let expect = plant.run(3, &u);
        assert_eq!(first.y, expect.y);
        assert_eq!(first.y_clean.as_deref(), Some(&expect.y_clean[..]));
        assert_eq!(drive.run_trial(3, &u).unwrap(), first);
        assert_ne!(drive.run_trial(4, &u).unwrap().y, first.y);
    }
}
