//! The learning laws: pure code over arrays (no network, no runtime, no clock).
//!
//! Every law maps one trial (u_i, y_i, i) to the next input u_{i+1}, working per DFT bin of
//! the trial. A law is an inverse estimate times a [`gain::Gain`]; the paper's three laws are
//! three configurations of [`InversionLaw`].

pub mod gain;
pub mod spectrum;

mod bins;
pub use bins::rms_error;
pub(crate) use bins::{check_finite, check_len};
mod frf;
mod inversion;

use ilc_proto::{GainSummary, InverseSpec, LawSpec};
use serde::{Deserialize, Serialize};

use crate::Error;
pub use frf::FrfLaw;
pub use inversion::InversionLaw;

/// What one learning step reports besides the next input.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepInfo {
    /// Measured RMS of e_i = r − y_i over the trial (noise included).
    pub e_rms: f64,
    /// The gain ρ_i(k) applied, summarised over the bins that were updated.
    pub gain: GainSummary,
}

/// State a law carries from trial to trial, in a form the server can store and restore.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum LawState {
    /// The law keeps nothing between trials but the input it is handed.
    Stateless,
    /// [`FrfLaw`]'s least-squares sums; per-bin vectors have one entry per bin k = 0…N/2.
    Frf {
        /// Iteration number of the last trial learned (0: none yet).
        last_iteration: u64,
        /// Σ_j λ^{i−j}, the effective number of trials.
        weight: f64,
        /// Σ_j λ^{i−j}·|U_j(k)|².
        s_uu: Vec<f64>,
        /// Σ_j λ^{2(i−j)}·|U_j(k)|².
        s_uu2: Vec<f64>,
        /// Σ_j λ^{i−j}·Y_j(k)·conj(U_j(k)) as [re, im].
        s_yu: Vec<[f64; 2]>,
        /// Σ_j λ^{i−j}·|Y_j(k) − Ĝ_i(k)·U_j(k)|², the residual sum.
        rss: Vec<f64>,
        /// Σ_j c_j(k), the confidence-weighted count of trials learned: the gain's clock.
        learned: Vec<f64>,
    },
}

/// One iterative learning law.
pub trait Law: Send {
    /// Name shown in status, tables and files.
    fn name(&self) -> &str;

    /// Samples per trial.
    fn len(&self) -> usize;

    /// Always false: a law tracks a reference of at least two samples.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Computes u_{i+1} into `u_next` from the input `u` of trial `iteration` and its measured
    /// output `y`. Bad input (wrong length, NaN/Inf, iteration 0) is an error and changes nothing.
    fn step(
        &mut self,
        u: &[f64],
        y: &[f64],
        iteration: u64,
        u_next: &mut [f64],
    ) -> Result<StepInfo, Error>;

    /// ρ_i(k) per non-negative-frequency bin as used in the last step (0 where not updated).
    fn bin_gains(&self) -> &[f64];

    /// What the law must carry across a restart.
    fn state(&self) -> LawState;

    /// Resumes from a stored [`Law::state`].
    fn restore(&mut self, state: &LawState) -> Result<(), Error>;
}

/// Builds the law `spec` describes for tracking `reference`.
pub fn build(spec: &LawSpec, reference: &[f64]) -> Result<Box<dyn Law>, Error> {
    match spec.inverse {
        InverseSpec::SingleTrial => Ok(Box::new(InversionLaw::new(spec, reference)?)),
        InverseSpec::Frf { forgetting } => Ok(Box::new(FrfLaw::new(spec, forgetting, reference)?)),
    }
}

/// RMS magnitude of one DFT bin of white noise with standard deviation `std` over `n` samples.
pub fn noise_bin_rms(std: f64, n: usize) -> f64 {
    std * (n as f64).sqrt()
}

#[cfg(test)]
pub(crate) mod testing {
    //! Small exact plants for closed-form tests.

    /// A pure cosine in DFT bin `k` of an `n`-sample trial.
    pub fn tone(n: usize, k: usize, amplitude: f64) -> Vec<f64> {
        (0..n)
            .map(|t| amplitude * (2.0 * std::f64::consts::PI * (k * t) as f64 / n as f64).cos())
            .collect()
    }

    /// Periodic steady state of the FIR plant g = [0, 0.6, 0.25, −0.1] (circular convolution):
    /// Y(k) = G(e^{jω_k})U(k) exactly, and G has no zero on the unit circle.
    pub fn circular_plant(u: &[f64]) -> Vec<f64> {
        const G: [f64; 4] = [0.0, 0.6, 0.25, -0.1];
        let n = u.len();
        (0..n)
            .map(|t| {
                G.iter()
                    .enumerate()
                    .map(|(d, g)| g * u[(t + n - d) % n])
                    .sum()
            })
            .collect()
    }
}
