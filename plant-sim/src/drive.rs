//! What runs a trial: the [`Drive`] trait and the simulated drive.

use crate::Error;
use ilc_core::plant::{OutputNoise, SimulatedPlant, TransferFunction, TrialMode};
use ilc_proto::DriveReport;

/// The outcome of one trial, as sent to the server.
#[derive(Debug, Clone, PartialEq)]
pub struct Measured {
    /// Measured output, one sample per input sample.
    pub y: Vec<f64>,
    /// Noise-free output, known only to simulators.
    pub y_clean: Option<Vec<f64>>,
    /// What the drive said about the trial (status, failure, timestamps), if anything.
    pub drive: Option<DriveReport>,
}

/// Something that turns a trial's input into its measured output: a simulation or a bridge
/// to a real drive. Runs on a blocking thread, so it may block for the whole trial.
pub trait Drive: Send + 'static {
    /// Drives trial `iteration` (1-based) with input `u`. The loop may call this again with
    /// the same iteration after a restart; a simulation should then give the same output.
    fn run_trial(&mut self, iteration: u64, u: &[f64]) -> Result<Measured, Error>;
}

/// A [`SimulatedPlant`] as a drive. Its noise depends only on (seed, trial), so a resent or
/// rerun trial reproduces exactly. The trial length comes from the server's input, so the
/// simulation is built on the first trial (and again if the length changes).
#[derive(Debug, Clone)]
pub struct SimDrive {
    plant: TransferFunction,
    mode: TrialMode,
    noise: OutputNoise,
    sim: Option<SimulatedPlant>,
}

impl SimDrive {
    /// Refuses a plant periodic mode cannot simulate now rather than at the first trial.
    pub fn new(
        plant: TransferFunction,
        mode: TrialMode,
        noise: OutputNoise,
    ) -> Result<Self, Error> {
        if mode == TrialMode::Periodic && !plant.is_stable() {
            return Err(ilc_core::Error::NotStable.into());
        }
        Ok(SimDrive {
            plant,
            mode,
            noise,
            sim: None,
        })
    }
}

impl Drive for SimDrive {
    fn run_trial(&mut self, iteration: u64, u: &[f64]) -> Result<Measured, Error> {
        let sim = match &mut self.sim {
            Some(sim) if sim.trial_len() == u.len() => sim,
            slot => slot.insert(SimulatedPlant::new(
                self.plant.clone(),
                self.mode,
                self.noise,
                u.len(),
            )?),
        };
        let trial = sim.run(iteration, u)?;
        Ok(Measured {
            y: trial.y,
            y_clean: Some(trial.y_clean),
            drive: None,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sim_drive_sends_noisy_and_clean_output_and_repeats_a_trial_exactly() {
        let (g, noise) = (TransferFunction::linear_motor(), OutputNoise::new(0.1, 9));
        let mut drive = SimDrive::new(g.clone(), TrialMode::Periodic, noise).unwrap();
        let u: Vec<f64> = (0..64).map(|t| (t as f64 * 0.1).sin()).collect();
        let first = drive.run_trial(3, &u).unwrap();
        let plant = SimulatedPlant::new(g, TrialMode::Periodic, noise, u.len()).unwrap();
        let expect = plant.run(3, &u).unwrap();
        assert_eq!(first.y, expect.y);
        assert_eq!(first.y_clean.as_deref(), Some(&expect.y_clean[..]));
        assert_eq!(drive.run_trial(3, &u).unwrap(), first);
        assert_ne!(drive.run_trial(4, &u).unwrap().y, first.y);
        // A new length rebuilds the simulation instead of refusing the input.
        assert_eq!(drive.run_trial(5, &u[..40]).unwrap().y.len(), 40);
    }

    #[test]
    fn sim_drive_refuses_an_unstable_plant_in_periodic_mode_up_front() {
        let integrator = TransferFunction::from_polynomials(&[1.0, 0.0], &[1.0, -1.0]).unwrap();
        let noise = OutputNoise::new(0.0, 0);
        assert!(matches!(
            SimDrive::new(integrator.clone(), TrialMode::Periodic, noise),
            Err(Error::Core(ilc_core::Error::NotStable))
        ));
        assert!(SimDrive::new(integrator, TrialMode::Transient, noise).is_ok());
    }
}
