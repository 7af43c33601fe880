//! What every per-bin law shares: the reference spectrum, the input spectrum U_i it carries
//! from trial to trial, input checks, the transform of y_i, the τ test, and turning the updated
//! spectrum into u_{i+1}.

use std::cell::RefCell;

use ilc_proto::{GainSpec, GainSummary};
use rustfft::num_complex::Complex64;
use serde::{Deserialize, Serialize};

use super::gain::Gain;
use super::spectrum::Spectrum;
use super::state::{to_complex, ComplexSeq};
use super::StepInfo;
use crate::samples::{check_finite, check_len, check_task, check_trial, rms_error};
use crate::Error;

pub(crate) struct Bins {
    pub name: String,
    pub gain: Gain,
    spectrum: Spectrum,
    reference: Vec<f64>,
    /// R(k) of the reference the law tracks (the task it was switched to last).
    pub r: Vec<Complex64>,
    /// τ/max|R(k)|, kept to place τ again when the reference changes ([`Bins::switch`]).
    threshold_rel: f64,
    /// τ² in absolute units (compared with |·|², which needs no square root).
    tau_sq: f64,
    /// |R(k)| > τ, placed with R.
    r_active: Vec<bool>,
    /// U_i(k), the spectrum of the input the law proposed last (R before the first trial);
    /// updated in place into U_{i+1}(k) by the law.
    pub u: Vec<Complex64>,
    /// Y_i(k) of the trial being learned, in a buffer the thread lends from
    /// [`Bins::load`] to [`Bins::finish`]; empty between steps.
    pub y: Vec<Complex64>,
    /// ρ_i(k) of the last step.
    pub gains: Vec<f64>,
    /// The last trial learned; 0 before the first.
    pub last_iteration: u64,
}

thread_local! {
    /// Y_i for the step in progress on this thread (see [`Bins::y`]): a thread steps one
    /// axis at a time, so the axes need not each keep one between their trials.
    static Y_BUFFER: RefCell<Vec<Complex64>> = const { RefCell::new(Vec::new()) };
}

/// What a per-bin law carries besides its own sums: the last trial learned and U_i.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BinsState {
    pub last_iteration: u64,
    /// U_i(k) for k = 0…N/2 as (re, im).
    pub u: Vec<(f64, f64)>,
}

/// [`BinsState`] borrowed from the live law, for encoding without a copy.
#[derive(Serialize)]
pub(crate) struct BinsStateRef<'a> {
    last_iteration: u64,
    u: ComplexSeq<'a>,
}

impl Bins {
    pub fn new(name: &str, spec: &GainSpec, reference: &[f64]) -> Result<Self, Error> {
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
        let spectrum = Spectrum::new(reference.len());
        let bins = spectrum.bins();
        let target = Target::of(&spectrum, reference, spec.threshold_rel)?;
        Ok(Bins {
            name: name.to_string(),
            gain,
            spectrum,
            reference: reference.to_vec(),
            // u_1 = r.
            u: target.r.clone(),
            r: target.r,
            threshold_rel: spec.threshold_rel,
            tau_sq: target.tau_sq,
            r_active: target.r_active,
            y: Vec::new(),
            gains: vec![0.0; bins],
            last_iteration: 0,
        })
    }

    /// Tracks `reference` (another task's) from now on, with U = DFT(`input`) when the task
    /// has one and U = R otherwise (for the law to set); true if it had one. R, τ and the bins
    /// that take part follow the new reference; the gain, the trials learned and the law's
    /// own sums stay. Refused, changing nothing, unless [`check_task`] passes.
    pub fn switch(
        &mut self,
        reference: &[f64],
        input: Option<&[f64]>,
        u_next: &[f64],
    ) -> Result<bool, Error> {
        check_task(reference, input, u_next, self.len())?;
        let target = Target::of(&self.spectrum, reference, self.threshold_rel)?;
        self.reference.copy_from_slice(reference);
        self.u.copy_from_slice(&target.r);
        self.r = target.r;
        self.tau_sq = target.tau_sq;
        self.r_active = target.r_active;
        match input {
            Some(u) => self.set_input(u).map(|()| true),
            None => Ok(false),
        }
    }

    /// τ/max|R(k)|, the law's `threshold_rel`.
    pub fn threshold_rel(&self) -> f64 {
        self.threshold_rel
    }

    /// Whether bin k of the reference takes part in learning: |R(k)| > τ.
    pub fn reference_active(&self, k: usize) -> bool {
        self.r_active[k]
    }

    /// Writes u = IDFT(U) of the law's current input into `u`.
    pub fn input(&self, u: &mut [f64]) -> Result<(), Error> {
        check_len("the input buffer", u, self.len())?;
        self.spectrum.inverse_of(&self.u, u)
    }

    pub fn len(&self) -> usize {
        self.reference.len()
    }

    pub fn reference(&self) -> &[f64] {
        &self.reference
    }

    /// Checks the trial and loads Y_i; returns the measured E_rms. Nothing is changed when the
    /// trial is refused, and nothing after this can fail, so a step either happens whole or not.
    pub fn load(&mut self, y: &[f64], iteration: u64, u_next: &[f64]) -> Result<f64, Error> {
        check_trial(y, u_next, self.len(), iteration, self.last_iteration)?;
        if self.y.is_empty() {
            self.y = Y_BUFFER.with_borrow_mut(std::mem::take);
            self.y.resize(self.r.len(), Complex64::default());
        }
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

    /// Writes u_{i+1} from the updated `self.u`, records the trial as learned and summarises
    /// the gains, with ρ_i = `iteration_gain` as the schedule gave it.
    pub fn finish(
        &mut self,
        iteration: u64,
        iteration_gain: f64,
        e_rms: f64,
        u_next: &mut [f64],
    ) -> Result<StepInfo, Error> {
        self.u.iter_mut().for_each(flush_complex);
        // U stays: the inverse works on a copy in the thread's buffers, not the axis's.
        self.spectrum.inverse_of(&self.u, u_next)?;
        Y_BUFFER.with_borrow_mut(|buffer| *buffer = std::mem::take(&mut self.y));
        self.last_iteration = iteration;
        Ok(StepInfo {
            e_rms,
            gain: Some(summarise(iteration_gain, &self.gains)),
        })
    }

    /// U = DFT(u): the input of the next trial is `u`, not the one the law proposed.
    pub fn set_input(&mut self, u: &[f64]) -> Result<(), Error> {
        check_len("input", u, self.len())?;
        check_finite("input", u)?;
        self.spectrum.forward(u, &mut self.u)
    }

    pub fn state_ref(&self) -> BinsStateRef<'_> {
        BinsStateRef {
            last_iteration: self.last_iteration,
            u: ComplexSeq(&self.u),
        }
    }

    /// Checks a stored [`BinsState`] against this law; `Ok` means [`Bins::restore`] will take it.
    pub fn check_state(&self, state: &BinsState) -> Result<(), Error> {
        let bins = self.u.len();
        if state.u.len() != bins {
            return Err(Error::LawState(format!(
                "the stored input spectrum has {} bins, this law has {bins}",
                state.u.len()
            )));
        }
        if state
            .u
            .iter()
            .any(|(re, im)| !(re.is_finite() && im.is_finite()))
        {
            return Err(Error::LawState(
                "the stored input spectrum must be finite".into(),
            ));
        }
        Ok(())
    }

    /// Takes a state that passed [`Bins::check_state`].
    pub fn restore(&mut self, state: &BinsState) {
        self.u = to_complex(&state.u);
        self.last_iteration = state.last_iteration;
    }
}

/// What a reference fixes in a per-bin law: R(k), τ² and the bins |R(k)| > τ.
struct Target {
    r: Vec<Complex64>,
    tau_sq: f64,
    r_active: Vec<bool>,
}

impl Target {
    fn of(spectrum: &Spectrum, reference: &[f64], threshold_rel: f64) -> Result<Self, Error> {
        let mut r = vec![Complex64::default(); spectrum.bins()];
        spectrum.forward(reference, &mut r)?;
        let r_max_sq = r.iter().map(|c| c.norm_sqr()).fold(0.0, f64::max);
        let tau_sq = threshold_rel * threshold_rel * r_max_sq;
        let r_active = r.iter().map(|c| c.norm_sqr() > tau_sq).collect();
        Ok(Target {
            r,
            tau_sq,
            r_active,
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

/// 0 for a subnormal `v`. A part of a spectrum that has decayed below `f64::MIN_POSITIVE`
/// (2.2e-308) is some 300 orders of magnitude below anything a trial measures, and every
/// operation on a subnormal costs some 100 times an ordinary one on x86: a law's damped bins
/// (NLIIC's, a forgotten FRF sum) would make each update slower the longer the run. Flushing
/// changes a value by less than 2.2e-308.
pub(crate) fn flush(v: f64) -> f64 {
    if v.is_subnormal() {
        0.0
    } else {
        v
    }
}

/// [`flush`] of both parts.
pub(crate) fn flush_complex(c: &mut Complex64) {
    c.re = flush(c.re);
    c.im = flush(c.im);
}
