//! The learning laws: pure code over arrays (no network, no runtime, no clock).
//!
//! Every law maps the measured output y_i of trial i to the next input u_{i+1}. The law keeps
//! the input it proposed last (u_1 = r) as its own state, so a step takes only y_i: the per-bin
//! laws hold U_i(k) in the frequency domain and need one forward FFT of y and one inverse per
//! trial, not a transform of u_i again. The server and the offline [`crate::trial_loop`] call the
//! same [`Law::step`], so their histories are equal bit for bit.
//!
//! One module per law family, each owning its resolver arm, its serde state (saved behind a
//! layout byte, `law/state.rs`) and its `impl Law`: [`inversion`] (MFIIC, NLIIC, AG-MFIIC), [`frf`] (`ag-frf`) and [`lifted`]
//! (`ag-lifted`, for trials from rest). [`change`] tells from a run's E_rms when the plant has
//! changed, so that a law can [`Law::restart`]. [`grammar`] turns
//! the configuration every front end speaks into a [`LawSpec`]; [`build`] turns that into a law.

pub mod gain;
pub mod grammar;
pub mod spectrum;

mod bins;
pub mod change;
pub mod frf;
pub mod inversion;
pub mod lifted;
mod params;
mod state;

pub use crate::samples::{check_finite, check_len};
pub use bins::BinsState;

use ilc_proto::{FrfBin, GainSummary, LawSpec};

use crate::Error;
pub use frf::FrfLaw;
pub use inversion::InversionLaw;
pub use lifted::LiftedLaw;

/// What one learning step reports besides the next input.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepInfo {
    /// Measured RMS of e_i = r − y_i over the trial (noise included).
    pub e_rms: f64,
    /// The gain ρ_i(k) applied, summarised over the bins that were updated; `None` for a law
    /// that does not work per DFT bin.
    pub gain: Option<GainSummary>,
}

/// The plant's frequency response as a law's own model estimates it.
#[derive(Debug, Clone, PartialEq)]
pub struct PlantEstimate {
    /// Trials the model rests on since the law started or restarted (Σλ^{i−j}).
    pub trials: f64,
    /// Ĝ(k) and its variance for k = 0…N/2: Y(k) ≈ Ĝ(k)·U(k) in the trial's DFT.
    pub bins: Vec<FrfBin>,
}

/// How a law began a task it was switched to ([`Law::switch_task`]).
#[derive(Debug, Clone, PartialEq)]
pub enum TaskStart {
    /// From the task's own input, learned on its earlier trials.
    Resumed,
    /// From the law's model of the plant (its warm start). A per-bin law says how many of the
    /// bins the reference excites it inverted with a confidence of at least ½, and out of
    /// how many: the rest lean towards u = r, where nothing is known.
    Warm {
        modelled_bins: Option<(usize, usize)>,
    },
    /// From u = r, as a new axis would start, for `reason`.
    Fresh { reason: String },
}

/// One iterative learning law.
pub trait Law: Send {
    /// Name shown in status, tables and files.
    fn name(&self) -> &str;

    /// The reference r the law tracks; the axis keeps no copy of its own.
    fn reference(&self) -> &[f64];

    /// Samples per trial.
    fn len(&self) -> usize {
        self.reference().len()
    }

    /// Always false: a law tracks a reference of at least two samples.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Learns from trial `iteration`, which was driven with the input this law proposed last
    /// (the reference for the first trial) and measured `y`, and writes u_{i+1} into `u_next`.
    /// Bad input (wrong length, NaN/Inf, iteration 0, a trial already learned) is an error and
    /// changes nothing.
    fn step(&mut self, y: &[f64], iteration: u64, u_next: &mut [f64]) -> Result<StepInfo, Error>;

    /// Makes `u` the input of the next trial in place of the one this law proposed last: the
    /// projection of its proposal onto the axis limits, or a held input. The next step learns
    /// as if the law had proposed `u`, so its state stays consistent with what the plant was
    /// really driven with. Bad input (wrong length, NaN/Inf) is an error and changes nothing.
    fn set_input(&mut self, u: &[f64]) -> Result<(), Error>;

    /// Switches the law to another task of its axis: from the next trial on it tracks
    /// `reference` (the same length), driven with `input` when the task has learned one, and
    /// otherwise with the law's warm start from what it knows of the plant. That knowledge, its
    /// model and the clocks its gains run on, carries over, so the trials of every task feed
    /// one model, and `iteration` goes on counting the axis's trials. Writes the task's next
    /// input into `u_next`; like any input, the caller projects it onto the limits and hands
    /// back what was sent ([`Law::set_input`]). Bad input (another length, NaN/Inf) is an error
    /// and changes nothing.
    fn switch_task(
        &mut self,
        reference: &[f64],
        input: Option<&[f64]>,
        u_next: &mut [f64],
    ) -> Result<TaskStart, Error>;

    /// ρ_i(k) per non-negative-frequency bin as used in the last step (0 where not updated);
    /// `None` for a law that does not work per bin.
    fn bin_gains(&self) -> Option<&[f64]>;

    /// The output noise σ̂ the law's own estimate measures, where it has one; the change
    /// detector ([`change`]) compares E_rms with it.
    fn noise_std(&self) -> Option<f64> {
        None
    }

    /// The plant model the law has learned, as a frequency response; `None` for a law that
    /// keeps none (the inversion laws divide by one trial's spectra) or before its first
    /// trial.
    fn plant_estimate(&self) -> Option<PlantEstimate> {
        None
    }

    /// Forgets what the law learned about the plant and restarts its schedule's clock, so the
    /// next trial is learned with ρ as at trial 1; keeps the input it proposed last (the plant
    /// is driven on from there). Called when the plant is known, or detected, to have changed.
    fn restart(&mut self);

    /// What the law must carry across a restart, encoded: a layout byte, then the state in
    /// that layout (`law/state.rs`). [`Law::restore_state`] of these bytes gives a law that
    /// continues bit for bit like this one.
    fn save_state(&self) -> Result<Vec<u8>, Error>;

    /// Resumes from bytes of [`Law::save_state`], read by their layout byte. Bytes that do not
    /// fit this law, or whose layout byte it does not know, are refused and change nothing.
    /// State saved before the layout byte goes through [`upgrade_unversioned_state`] first.
    fn restore_state(&mut self, bytes: &[u8]) -> Result<(), Error>;
}

/// Longest law name, in bytes: it is shown in tables and stored with every axis.
pub const MAX_LAW_NAME_LEN: usize = 64;

/// A law's name is 1 to [`MAX_LAW_NAME_LEN`] bytes.
pub fn check_name(name: &str) -> Result<(), Error> {
    if name.is_empty() || name.len() > MAX_LAW_NAME_LEN {
        return Err(Error::InvalidLaw(format!(
            "a law's name must be 1 to {MAX_LAW_NAME_LEN} bytes, this one has {}",
            name.len()
        )));
    }
    Ok(())
}

/// Builds the law `spec` describes for tracking `reference`.
pub fn build(spec: &LawSpec, reference: &[f64]) -> Result<Box<dyn Law>, Error> {
    check_name(spec.name())?;
    match spec {
        LawSpec::Inversion(s) => Ok(Box::new(InversionLaw::new(s, reference)?)),
        LawSpec::Frf(s) => Ok(Box::new(FrfLaw::new(s, reference)?)),
        LawSpec::Lifted(s) => Ok(Box::new(LiftedLaw::new(s, reference)?)),
    }
}

/// A law state saved before states began with their layout byte (a store of schema 5 or older
/// holds only those), rewritten in the current layout of `spec`'s family, value for value, so
/// that [`Law::restore_state`] resumes from it exactly as the old code did; only the family of
/// `spec` is used. Bytes that are not an unversioned state of that family are refused. Used once per stored state, by
/// the server's store upgrade; see `law/state.rs` for why the two forms cannot be told apart
/// by looking.
pub fn upgrade_unversioned_state(spec: &LawSpec, bytes: &[u8]) -> Result<Vec<u8>, Error> {
    match spec {
        LawSpec::Inversion(_) => inversion::upgrade_unversioned(bytes),
        LawSpec::Frf(_) => frf::upgrade_unversioned(bytes),
        LawSpec::Lifted(_) => lifted::upgrade_unversioned(bytes),
    }
}

/// RMS magnitude of one DFT bin of white noise with standard deviation `std` over `n` samples.
pub fn noise_bin_rms(std: f64, n: usize) -> f64 {
    std * (n as f64).sqrt()
}

#[doc(hidden)]
pub mod testing {
    //! Small exact plants for closed-form tests, here and in the crates built on this one.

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
