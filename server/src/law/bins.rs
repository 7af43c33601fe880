//! What every per-bin law shares: the reference spectrum, input checks, the transforms of
//! u_i and y_i, the τ test, and turning the updated spectrum back into u_{i+1}.

use ilc_proto::{GainSummary, LawSpec};
use rustfft::num_complex::Complex64;

use super::gain::Gain;
use super::spectrum::Spectrum;
use super::StepInfo;
use crate::Error;

pub(crate) struct Bins {
    pub name: String,
    pub gain: Gain,
    spectrum: Spectrum,
    reference: Vec<f64>,
    /// R(k), fixed for the life of the law.
    pub r: Vec<Complex64>,
    /// τ² in absolute units (compared with |·|², which needs no square root).
    tau_sq: f64,
    /// |R(k)| > τ, fixed with R.
    r_active: Vec<bool>,
    /// U_i(k), updated in place into U_{i+1}(k) by the law; consumed by [`Bins::finish`].
    pub u: Vec<Complex64>,
    /// Y_i(k).
    pub y: Vec<Complex64>,
    /// ρ_i(k) of the last step.
    pub gains: Vec<f64>,
}

impl Bins {
    pub fn new(spec: &LawSpec, reference: &[f64]) -> Result<Self, Error> {
        if reference.len() < 2 {
            return Err(Error::InvalidReference(format!(
                "a trial needs at least 2 samples, the reference has {}",
                reference.len()
            )));
        }
        check_finite("reference", reference)?;
        if !(spec.threshold_rel.is_finite() && spec.threshold_rel >= 0.0) {
            return Err(Error::InvalidLaw(format!(
                "threshold_rel must be finite and >= 0, got {}",
                spec.threshold_rel
            )));
        }
        let gain = Gain::from_spec(spec)?;
        let mut spectrum = Spectrum::new(reference.len());
        let bins = spectrum.bins();
        let mut r = vec![Complex64::default(); bins];
        spectrum.forward(reference, &mut r)?;
        let r_max_sq = r.iter().map(|c| c.norm_sqr()).fold(0.0, f64::max);
        let tau_sq = spec.threshold_rel * spec.threshold_rel * r_max_sq;
        let r_active = r.iter().map(|c| c.norm_sqr() > tau_sq).collect();
        Ok(Bins {
            name: spec.name.clone(),
            gain,
            spectrum,
            reference: reference.to_vec(),
            r,
            tau_sq,
            r_active,
            u: vec![Complex64::default(); bins],
            y: vec![Complex64::default(); bins],
            gains: vec![0.0; bins],
        })
    }

    pub fn len(&self) -> usize {
        self.reference.len()
    }

    /// Checks the trial and loads U_i, Y_i; returns the measured E_rms. Nothing is changed
    /// when the trial is refused.
    pub fn load(&mut self, u: &[f64], y: &[f64], iteration: u64) -> Result<f64, Error> {
        let n = self.len();
        check_len("u", u, n)?;
        check_len("y", y, n)?;
        check_finite("u", u)?;
        check_finite("y", y)?;
        if iteration == 0 {
            return Err(Error::BadIteration(iteration));
        }
        self.spectrum.forward(u, &mut self.u)?;
        self.spectrum.forward(y, &mut self.y)?;
        Ok(rms_error(&self.reference, y))
    }

    /// Whether bin k takes part in learning: |Y_i(k)| > τ and |R(k)| > τ.
    pub fn active(&self, k: usize) -> bool {
        self.r_active[k] && self.y[k].norm_sqr() > self.tau_sq
    }

    /// E_i(k) = R(k) − Y_i(k).
    pub fn error(&self, k: usize) -> Complex64 {
        self.r[k] - self.y[k]
    }

    /// Writes u_{i+1} from the updated `self.u` and summarises the gains.
    pub fn finish(
        &mut self,
        iteration: u64,
        e_rms: f64,
        u_next: &mut [f64],
    ) -> Result<StepInfo, Error> {
        check_len("u_next", u_next, self.len())?;
        self.spectrum.inverse(&mut self.u, u_next)?;
        Ok(StepInfo {
            e_rms,
            gain: summarise(self.gain.at_iteration(iteration), &self.gains),
        })
    }
}

fn summarise(iteration_gain: f64, gains: &[f64]) -> GainSummary {
    let mut summary = GainSummary {
        iteration_gain,
        min: f64::INFINITY,
        mean: 0.0,
        max: 0.0,
        bins_updated: 0,
    };
    let mut sum = 0.0;
    for &g in gains.iter().filter(|g| **g > 0.0) {
        summary.min = summary.min.min(g);
        summary.max = summary.max.max(g);
        sum += g;
        summary.bins_updated += 1;
    }
    if summary.bins_updated == 0 {
        summary.min = 0.0;
    } else {
        summary.mean = sum / summary.bins_updated as f64;
    }
    summary
}

/// RMS over a trial of r − y: the E_rms every layer reports (law, server, offline runs).
pub fn rms_error(r: &[f64], y: &[f64]) -> f64 {
    let sq: f64 = r.iter().zip(y).map(|(r, y)| (r - y) * (r - y)).sum();
    (sq / r.len() as f64).sqrt()
}

pub(crate) fn check_len(what: &'static str, x: &[f64], expected: usize) -> Result<(), Error> {
    if x.len() == expected {
        Ok(())
    } else {
        Err(Error::WrongLength {
            what,
            expected,
            got: x.len(),
        })
    }
}

pub(crate) fn check_finite(what: &'static str, x: &[f64]) -> Result<(), Error> {
    match x.iter().position(|v| !v.is_finite()) {
        None => Ok(()),
        Some(index) => Err(Error::NonFinite {
            what,
            index,
            value: x[index],
        }),
    }
}
