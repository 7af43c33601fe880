//! Frequency-response inversion (`ag-frf`): U_{i+1}(k) = U_i(k) + ρ_i(k)·E_i(k)/Ĝ_i(k), where
//! Ĝ_i(k) is the least-squares frequency response over every trial so far,
//!
//!   Ĝ_i(k) = Σ_j λ^{i−j}·Y_j(k)·conj(U_j(k)) / Σ_j λ^{i−j}·|U_j(k)|².
//!
//! The single-trial inverse U_i/Y_i carries the whole noise of one trial; this one averages it
//! out of the plant estimate as ρ_i = 1/i averages it out of the input.
//!
//! Safeguard. While Ĝ rests on a few trials, a bin whose output G·U is below the noise (u_1 = r,
//! so wherever |G·R| is small) can have |Ĝ| ≪ |G|, and 1/Ĝ overshoots many times over. The
//! residuals Y_j − Ĝ·U_j measure the estimate's variance P(k), and the step is weighted by the
//! confidence c = |Ĝ|²/(|Ĝ|² + P): ρ·c/Ĝ = ρ·conj(Ĝ)/(|Ĝ|² + P) is the inverse that minimises
//! the expected error when G is only known as Ĝ ± √P. P falls as 1/i wherever the input excites
//! the bin, so c → 1 and the law becomes the plain one.
//!
//! The schedule runs on each bin's own clock, Σ_j c_j(k): a trial learned at confidence c counts
//! as c trials. Without it, steps held back early would spend the schedule's large early gains,
//! and with ρ_i = 1/i the error left behind would only fade as i^{−c}, lifting E3. The first
//! trial has no residuals, so its step is the plain one and counts 1 provisionally; at the second
//! trial it is recounted by the confidence its estimate turns out to have deserved. A first step
//! that overshot on a bad Ĝ_1 then weighs little, and the next step undoes it at once instead
//! of at the schedule's rate.
//!
//! Warm start. A task the axis has not run yet starts from the model, not from u = r: in each
//! bin its reference excites,
//!
//!   U(k) = (1 − c(k))·R(k) + c(k)·R(k)/Ĝ(k),   c = |Ĝ|²/(|Ĝ|² + P),
//!
//! which is the law's own step (ρ = 1) from a virtual trial at u = r whose output the model
//! predicts as Ĝ·R. Where the earlier tasks excited the bin, c → 1 and the first trial tracks
//! as well as Ĝ knows G; where they never did (no estimate, or P ≫ |Ĝ|²), c → 0 and the bin
//! starts as a new axis would. A bin whose estimate rests on one trial has no residuals to
//! give P, and counts as unknown, as does one the inputs excited only at rounding level
//! (Σλ|U_j|² at most τ_rel² times the best-excited bin's).
//!
//! The sums carry over, and so does each bin's clock, but counted in trials of the new task:
//! what the sums know of bin k is worth (Σλ|U_j|²)²/(Σλ²|U_j|²·|U(k)|²) trials driven with the
//! task's input U(k) (for λ = 1, Σ|U_j|²/|U(k)|²), and the clock is cut to that where it was
//! more. A bin the earlier tasks excited as strongly goes on at the small gain it had reached;
//! one they excited only faintly, however many trials ago, learns again at ρ_1. Without the
//! cut a task that reaches outside the earlier band learns there at ρ ≈ 1/500 after 500
//! trials: its E3 was 13 times a fresh axis's.

use ilc_proto::{FrfBin, FrfSpec, GainSpec, LawSpec};
use rustfft::num_complex::Complex64;
use serde::{Deserialize, Serialize};

use super::bins::{flush, flush_complex, Bins, BinsState, BinsStateRef};
use super::params::LawParams;
use super::state::{self, to_complex, ComplexSeq};
use super::{Law, PlantEstimate, StepInfo, TaskStart};
use crate::Error;

/// λ when a law of this family does not say.
pub const DEFAULT_FORGETTING: f64 = 1.0;

pub struct FrfLaw {
    bins: Bins,
    /// λ ∈ (0, 1].
    forgetting: f64,
    est: Estimate,
    /// The law has switched tasks and not yet learned a trial of the new one: the next step
    /// tests the model against that trial first ([`MISFIT`]).
    new_task: bool,
}

/// |Y − Ĝ·U|² beyond this many times its expected value σ²(k)·(1 + |U|²·Var Ĝ/σ²) on the
/// first trial of a new task (5 standard deviations: e⁻²⁵ ≈ 10⁻¹¹ for a bin of Gaussian
/// noise) says the model does not hold for the new trajectory in bin k, and the bin's clock
/// starts again at ρ_1 there. Trials from rest need it: a per-bin model of a transient
/// trial fits the trajectory it was learned on, and without the test a task after 500
/// trials of another learned at ρ ≈ 1/500 from that misfit (from rest, E3 2.4–4.0 times a
/// fresh axis's; 1.8–2.7 times with it, since the sums still hold the old trajectory's fit:
/// ag-lifted is the law for trials from rest).
const MISFIT: f64 = 25.0;

/// The resolver arm of the frf family: the gain plus the forgetting factor.
pub(crate) fn resolve(name: String, gain: GainSpec, params: &LawParams) -> Result<LawSpec, Error> {
    let forgetting = params.forgetting.unwrap_or(DEFAULT_FORGETTING);
    check_forgetting(&name, forgetting)?;
    Ok(LawSpec::Frf(FrfSpec {
        name,
        gain,
        forgetting,
    }))
}

fn check_forgetting(name: &str, forgetting: f64) -> Result<(), Error> {
    if forgetting > 0.0 && forgetting <= 1.0 {
        Ok(())
    } else {
        Err(Error::InvalidLaw(format!(
            "law `{name}`: forgetting factor must be in (0, 1], got {forgetting}"
        )))
    }
}

/// The least-squares sums of every trial learned so far: O(bins), no per-trial history.
#[derive(Debug, Clone, PartialEq)]
struct Estimate {
    /// Σ λ^{i−j}: the effective number of trials.
    weight: f64,
    /// Σ λ^{i−j}·|U_j(k)|².
    s_uu: Vec<f64>,
    /// Σ λ^{2(i−j)}·|U_j(k)|²: what the weighted sum's variance and degrees of freedom need.
    s_uu2: Vec<f64>,
    /// Σ λ^{i−j}·Y_j(k)·conj(U_j(k)).
    s_yu: Vec<Complex64>,
    /// Σ λ^{i−j}·|Y_j(k) − Ĝ_i(k)·U_j(k)|², updated recursively (no cancellation).
    rss: Vec<f64>,
    /// Σ_j c_j(k): trials learned, each counted by the confidence it was applied with. The
    /// gain schedule runs on this clock.
    learned: Vec<f64>,
}

/// What [`FrfLaw`] carries across a restart: U_i and the last trial, and the sums of
/// [`Estimate`]; per-bin vectors have one entry per bin k = 0…N/2. [`LAYOUT`] stores it with
/// the law's task flag after it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct State {
    pub bins: BinsState,
    /// Σ_j λ^{i−j}, the effective number of trials.
    pub weight: f64,
    /// Σ_j λ^{i−j}·|U_j(k)|².
    pub s_uu: Vec<f64>,
    /// Σ_j λ^{2(i−j)}·|U_j(k)|².
    pub s_uu2: Vec<f64>,
    /// Σ_j λ^{i−j}·Y_j(k)·conj(U_j(k)) as (re, im).
    pub s_yu: Vec<(f64, f64)>,
    /// Σ_j λ^{i−j}·|Y_j(k) − Ĝ_i(k)·U_j(k)|², the residual sum.
    pub rss: Vec<f64>,
    /// Σ_j c_j(k), the confidence-weighted count of trials learned: the gain's clock.
    pub learned: Vec<f64>,
}

/// The layout [`Law::save_state`] writes: [`State`], then whether the law has switched tasks
/// and not yet learned a trial of the new one (see `law/state.rs`).
pub const LAYOUT: u8 = 1;

/// An unversioned state (`law/state.rs`) in [`LAYOUT`]. A law between a task switch and its
/// next trial stored the flag after the sums; any other stored [`State`] alone (the layout
/// from before tasks).
pub(super) fn upgrade_unversioned(bytes: &[u8]) -> Result<Vec<u8>, Error> {
    let stored = match state::decode::<(State, bool)>(bytes) {
        Ok(s) => s,
        Err(_) => (state::decode::<State>(bytes)?, false),
    };
    state::encode(LAYOUT, &stored)
}

/// [`State`] borrowed from the live law.
#[derive(Serialize)]
struct StateRef<'a> {
    bins: BinsStateRef<'a>,
    weight: f64,
    s_uu: &'a [f64],
    s_uu2: &'a [f64],
    s_yu: ComplexSeq<'a>,
    rss: &'a [f64],
    learned: &'a [f64],
}

impl Estimate {
    fn new(bins: usize) -> Self {
        Estimate {
            weight: 0.0,
            s_uu: vec![0.0; bins],
            s_uu2: vec![0.0; bins],
            s_yu: vec![Complex64::default(); bins],
            rss: vec![0.0; bins],
            learned: vec![0.0; bins],
        }
    }

    /// Adds bin k of a trial with weight 1, the past decayed by λ (`past_weight` is Σλ^{i−j}
    /// before this trial). Returns the estimate the bin had before, and its variance per unit
    /// noise, when that rested on exactly one trial.
    fn absorb(
        &mut self,
        k: usize,
        lambda: f64,
        past_weight: f64,
        u: Complex64,
        y: Complex64,
    ) -> Option<(Complex64, f64)> {
        let (s, s2) = (self.s_uu[k], self.s_uu2[k]);
        let before = (s > 0.0).then(|| self.s_yu[k] / s);
        let single = before.filter(|_| past_weight - s2 / s == 0.0);
        let past = lambda * s;
        let uu = u.norm_sqr();
        let total = past + uu;
        // Recursive least squares: the new residual sum is the old one plus the a-priori error
        // of the old estimate, scaled by the old estimate's share of the information.
        self.rss[k] *= lambda;
        if let Some(g) = before {
            self.rss[k] += (y - g * u).norm_sqr() * (past / total);
        }
        self.s_yu[k] = self.s_yu[k] * lambda + y * u.conj();
        self.s_uu[k] = total;
        self.s_uu2[k] = lambda * lambda * s2 + uu;
        // A bin no trial excites any more decays by λ a trial: 0, not subnormal, once it is
        // gone (see `bins::flush`).
        self.rss[k] = flush(self.rss[k]);
        flush_complex(&mut self.s_yu[k]);
        self.s_uu[k] = flush(self.s_uu[k]);
        self.s_uu2[k] = flush(self.s_uu2[k]);
        single.map(|g| (g, s2 / (s * s)))
    }

    /// Sets the clock of every bin whose trial (`b.y`, driven with `b.u`) the model misses by
    /// more than [`MISFIT`] times the expected a-priori error back to 0. The relative floor
    /// 10⁻¹⁸·|Ĝ·U|² keeps a noise-free model's rounding from counting as a misfit.
    fn restart_clocks_where_the_model_misfits(&mut self, b: &Bins) {
        for k in 0..b.u.len() {
            let Some(g) = self.response(k).filter(|_| self.dof(k) > 0.0) else {
                continue;
            };
            let predicted = g * b.u[k];
            let expected = self.noise(k) * (1.0 + b.u[k].norm_sqr() * self.unit_variance(k));
            let misfit = (b.y[k] - predicted).norm_sqr();
            if misfit > MISFIT * expected + 1e-18 * predicted.norm_sqr() {
                self.learned[k] = 0.0;
            }
        }
    }

    /// Ĝ(k), or `None` where no trial has excited the bin.
    fn response(&self, k: usize) -> Option<Complex64> {
        let g = self.s_yu[k] / self.s_uu[k];
        (self.s_uu[k] > 0.0 && g.norm_sqr() > 0.0).then_some(g)
    }

    /// The residuals' degrees of freedom in bin k, Σw − Σw²|U|²/Σw|U|² (E[rss] = σ²·that);
    /// NaN where no trial excited the bin.
    fn dof(&self, k: usize) -> f64 {
        self.weight - self.s_uu2[k] / self.s_uu[k]
    }

    /// The noise variance σ²(k) the residuals measure; 0 while they have no degree of freedom.
    fn noise(&self, k: usize) -> f64 {
        let dof = self.dof(k);
        if dof > 0.0 {
            self.rss[k] / dof
        } else {
            0.0
        }
    }

    /// Var Ĝ(k) per unit noise: Σw²|U|²/(Σw|U|²)².
    fn unit_variance(&self, k: usize) -> f64 {
        self.s_uu2[k] / (self.s_uu[k] * self.s_uu[k])
    }

    /// Checks the sums of a stored state against a law with `bins` bins.
    fn from_state(state: &State, bins: usize) -> Result<Self, Error> {
        let bad = |m: String| Err(Error::LawState(m));
        for (what, len) in [
            ("s_uu", state.s_uu.len()),
            ("s_uu2", state.s_uu2.len()),
            ("s_yu", state.s_yu.len()),
            ("rss", state.rss.len()),
            ("learned", state.learned.len()),
        ] {
            if len != bins {
                return bad(format!("{what} has {len} bins, this law has {bins}"));
            }
        }
        let sums = || {
            state
                .s_uu
                .iter()
                .chain(&state.s_uu2)
                .chain(&state.rss)
                .chain(&state.learned)
                .chain([&state.weight])
        };
        let s_yu_finite = state
            .s_yu
            .iter()
            .all(|(re, im)| re.is_finite() && im.is_finite());
        if !s_yu_finite || sums().any(|v| !v.is_finite()) {
            return bad("the accumulators must be finite".into());
        }
        if sums().any(|v| *v < 0.0) {
            return bad("weights and sums of squares must be >= 0".into());
        }
        let last = state.bins.last_iteration;
        // A restarted law has learned trials but no weight yet.
        if last == 0 && state.weight != 0.0 {
            return bad(format!(
                "{last} trials learned but total weight {}",
                state.weight
            ));
        }
        Ok(Estimate {
            weight: state.weight,
            s_uu: state.s_uu.clone(),
            s_uu2: state.s_uu2.clone(),
            s_yu: to_complex(&state.s_yu),
            rss: state.rss.clone(),
            learned: state.learned.clone(),
        })
    }
}

/// c = |Ĝ|²/(|Ĝ|² + Var Ĝ): the weight of a step by 1/Ĝ.
fn confidence(g: Complex64, variance: f64) -> f64 {
    g.norm_sqr() / (g.norm_sqr() + variance)
}

impl FrfLaw {
    pub fn new(spec: &FrfSpec, reference: &[f64]) -> Result<Self, Error> {
        check_forgetting(&spec.name, spec.forgetting)?;
        let bins = Bins::new(&spec.name, &spec.gain, reference)?;
        let est = Estimate::new(bins.u.len());
        Ok(FrfLaw {
            bins,
            forgetting: spec.forgetting,
            est,
            new_task: false,
        })
    }

    /// U = (1 − c)·R + c·R/Ĝ in every bin the reference excites (see the module docs), on the
    /// U = R that [`Bins::switch`] left.
    fn warm_start(&mut self) -> TaskStart {
        let (b, est) = (&mut self.bins, &self.est);
        // A bin the trials excited only at rounding level is unknown, however well its
        // rounding fits: the inputs' own τ, relative to the best-excited bin.
        let s_max = est.s_uu.iter().copied().fold(0.0, f64::max);
        let excited_floor = b.threshold_rel() * b.threshold_rel() * s_max;
        let (mut modelled, mut excited) = (0, 0);
        for k in 0..b.u.len() {
            if !b.reference_active(k) {
                continue;
            }
            excited += 1;
            let g = match est.response(k) {
                Some(g) if est.dof(k) > 0.0 && est.s_uu[k] > excited_floor => g,
                _ => continue,
            };
            let g2 = g.norm_sqr();
            let inv = 1.0 / (g2 + est.noise(k) * est.unit_variance(k));
            let c = g2 * inv;
            let r = b.r[k];
            b.u[k] = r * (1.0 - c) + r * g.conj() * inv;
            if c >= 0.5 {
                modelled += 1;
            }
        }
        b.u.iter_mut().for_each(flush_complex);
        TaskStart::Warm {
            modelled_bins: Some((modelled, excited)),
        }
    }

    /// Cuts each bin's clock to what the sums know of it in trials of the current input (see
    /// the module docs).
    fn count_clocks_in_task_trials(&mut self) {
        let (b, est) = (&self.bins, &mut self.est);
        for k in 0..b.u.len() {
            let uu = b.u[k].norm_sqr();
            if uu > 0.0 && est.s_uu2[k] > 0.0 {
                let worth = est.s_uu[k] * est.s_uu[k] / (est.s_uu2[k] * uu);
                est.learned[k] = flush(est.learned[k].min(worth));
            }
        }
    }
}

impl Law for FrfLaw {
    fn name(&self) -> &str {
        &self.bins.name
    }

    fn reference(&self) -> &[f64] {
        self.bins.reference()
    }

    fn step(&mut self, y: &[f64], iteration: u64, u_next: &mut [f64]) -> Result<StepInfo, Error> {
        // Refuses a trial already learned: counting its noise twice would bias Ĝ.
        let e_rms = self.bins.load(y, iteration, u_next)?;
        let b = &mut self.bins;
        let est = &mut self.est;
        let lambda = self.forgetting;
        if std::mem::take(&mut self.new_task) {
            est.restart_clocks_where_the_model_misfits(b);
        }
        let past_weight = est.weight;
        est.weight = lambda * past_weight + 1.0;
        for k in 0..b.u.len() {
            let first = est.absorb(k, lambda, past_weight, b.u[k], b.y[k]);
            let active = b.active(k);
            if first.is_none() && !active {
                b.gains[k] = 0.0;
                continue;
            }
            let noise = est.noise(k);
            // The first trial's step had no residuals to weigh it and counted as a whole trial;
            // now that they exist, it counts by the confidence it deserved.
            if let Some((g1, unit1)) = first.filter(|_| est.learned[k] > 0.0) {
                est.learned[k] = confidence(g1, noise * unit1);
            }
            let g = match est.response(k) {
                Some(g) if active => g,
                _ => {
                    b.gains[k] = 0.0;
                    continue;
                }
            };
            // c/Ĝ = conj(Ĝ)/(|Ĝ|² + P): one real division serves both.
            let g2 = g.norm_sqr();
            let inv = 1.0 / (g2 + noise * est.unit_variance(k));
            let c = g2 * inv;
            est.learned[k] += c;
            let rho_k = b.gain.at_count(est.learned[k]) * b.gain.bin_factor(b.y[k].norm_sqr());
            let e = b.error(k);
            b.u[k] += e * g.conj() * (rho_k * inv);
            b.gains[k] = rho_k * c;
        }
        // Each bin runs on its own clock; ρ_i is the schedule's at the trial's number.
        let rho_i = self.bins.gain.at_iteration(iteration);
        self.bins.finish(iteration, rho_i, e_rms, u_next)
    }

    fn set_input(&mut self, u: &[f64]) -> Result<(), Error> {
        self.bins.set_input(u)
    }

    fn switch_task(
        &mut self,
        reference: &[f64],
        input: Option<&[f64]>,
        u_next: &mut [f64],
    ) -> Result<TaskStart, Error> {
        let start = if self.bins.switch(reference, input, u_next)? {
            TaskStart::Resumed
        } else if self.est.weight > 0.0 {
            self.warm_start()
        } else {
            TaskStart::Fresh {
                reason: "the model has no trials yet".into(),
            }
        };
        self.count_clocks_in_task_trials();
        self.new_task = true;
        self.bins.input(u_next)?;
        Ok(start)
    }

    fn noise_std(&self) -> Option<f64> {
        // σ̂² per bin of the unnormalised DFT is N·σ²; average over bins that have dof.
        let n = self.bins.len() as f64;
        let (sum, count) = (0..self.est.s_uu.len())
            .filter(|&k| self.est.s_uu[k] > 0.0)
            .map(|k| self.est.noise(k))
            .filter(|v| *v > 0.0)
            .fold((0.0, 0usize), |(s, c), v| (s + v, c + 1));
        (count > 0).then(|| (sum / count as f64 / n).sqrt())
    }

    fn plant_estimate(&self) -> Option<PlantEstimate> {
        let est = &self.est;
        (est.weight > 0.0).then(|| PlantEstimate {
            trials: est.weight,
            bins: (0..est.s_uu.len())
                .map(|k| match est.response(k) {
                    Some(g) => FrfBin {
                        response: Some((g.re, g.im)),
                        variance: est.noise(k) * est.unit_variance(k),
                    },
                    None => FrfBin {
                        response: None,
                        variance: 0.0,
                    },
                })
                .collect(),
        })
    }

    fn restart(&mut self) {
        // Every bin's clock Σc_j restarts with the sums it counts.
        self.est = Estimate::new(self.bins.u.len());
    }

    fn bin_gains(&self) -> Option<&[f64]> {
        Some(&self.bins.gains)
    }

    fn save_state(&self) -> Result<Vec<u8>, Error> {
        let est = &self.est;
        let sums = StateRef {
            bins: self.bins.state_ref(),
            weight: est.weight,
            s_uu: &est.s_uu,
            s_uu2: &est.s_uu2,
            s_yu: ComplexSeq(&est.s_yu),
            rss: &est.rss,
            learned: &est.learned,
        };
        state::encode(LAYOUT, &(sums, self.new_task))
    }

    fn restore_state(&mut self, bytes: &[u8]) -> Result<(), Error> {
        let (stored, new_task): (State, bool) = match state::split(bytes)? {
            (LAYOUT, body) => state::decode(body)?,
            (found, _) => return Err(state::unknown_layout(self.name(), found, LAYOUT)),
        };
        self.bins.check_state(&stored.bins)?;
        let est = Estimate::from_state(&stored, self.bins.u.len())?;
        self.bins.restore(&stored.bins);
        self.est = est;
        self.new_task = new_task;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::law::grammar::preset;
    use crate::law::spectrum::Spectrum;
    use crate::law::testing::{circular_plant, tone};
    use ilc_proto::Schedule;

    /// G(e^{jω_k}) of [`circular_plant`].
    fn plant_response(k: usize, n: usize) -> Complex64 {
        [0.0, 0.6, 0.25, -0.1]
            .iter()
            .enumerate()
            .map(|(d, g)| {
                let w = -2.0 * std::f64::consts::PI * (k * d) as f64 / n as f64;
                Complex64::from_polar(*g, w)
            })
            .sum()
    }

    /// Seeded white Gaussian noise (SplitMix64 and Box–Muller): the server has no RNG of its own.
    struct Noise(u64);

    impl Noise {
        fn next_unit(&mut self) -> f64 {
            self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = self.0;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            (((z ^ (z >> 31)) >> 11) as f64 + 0.5) / (1u64 << 53) as f64
        }

        fn add(&mut self, std: f64, y: &mut [f64]) {
            for v in y.iter_mut() {
                let (a, b) = (self.next_unit(), self.next_unit());
                *v += std * (-2.0 * a.ln()).sqrt() * (2.0 * std::f64::consts::PI * b).cos();
            }
        }
    }

    fn rms(x: &[f64]) -> f64 {
        (x.iter().map(|v| v * v).sum::<f64>() / x.len() as f64).sqrt()
    }

    fn error_rms(r: &[f64], y: &[f64]) -> f64 {
        let e: Vec<f64> = r.iter().zip(y).map(|(a, b)| a - b).collect();
        rms(&e)
    }

    /// A chirp through every bin of an `n`-sample trial.
    fn sweep(n: usize) -> Vec<f64> {
        crate::reference::chirp(1.0, 0.0, 500.0, n, 1e-3)
    }

    fn ag_frf() -> LawSpec {
        preset("ag-frf").unwrap()
    }

    fn spec_with(schedule: Schedule, forgetting: f64) -> FrfSpec {
        let LawSpec::Frf(mut spec) = ag_frf() else {
            unreachable!("ag-frf is an frf law")
        };
        spec.gain.schedule = schedule;
        spec.forgetting = forgetting;
        spec
    }

    fn frf(spec: &LawSpec, r: &[f64]) -> FrfLaw {
        let LawSpec::Frf(spec) = spec else {
            unreachable!("an frf spec")
        };
        FrfLaw::new(spec, r).unwrap()
    }

    /// A bin no trial excites any more is forgotten to 0, not into subnormals: with λ = 0.5
    /// its |U(3)|² = 2^10 halves every trial, below f64::MIN_POSITIVE = 2^−1022 from trial
    /// 1034 on and below the least subnormal after 1085.
    #[test]
    fn forgotten_sums_end_at_zero_not_in_subnormals() {
        let n = 64;
        let r = tone(n, 3, 1.0);
        let mut law = FrfLaw::new(&spec_with(Schedule::Constant { c: 0.5 }, 0.5), &r).unwrap();
        let zeros = vec![0.0; n];
        let mut next = vec![0.0; n];
        law.step(&circular_plant(&r), 1, &mut next).unwrap();
        assert!(law.est.s_uu[3] > 0.0);
        for i in 2..=1050 {
            law.set_input(&zeros).unwrap();
            law.step(&zeros, i, &mut next).unwrap();
        }
        let est = &law.est;
        let parts = est
            .s_uu
            .iter()
            .chain(&est.s_uu2)
            .chain(&est.rss)
            .copied()
            .chain(est.s_yu.iter().flat_map(|c| [c.re, c.im]));
        assert_eq!(parts.filter(|v| v.is_subnormal()).count(), 0);
        assert_eq!(est.s_uu[3], 0.0, "forgotten");
    }

    fn response(bin: &FrfBin) -> Complex64 {
        let (re, im) = bin.response.expect("the sweep excites every bin");
        Complex64::new(re, im)
    }

    #[test]
    fn one_noise_free_trial_gives_the_plants_response_exactly_with_no_variance_yet() {
        let n = 256;
        let r = sweep(n);
        let mut law = frf(&ag_frf(), &r);
        assert_eq!(law.plant_estimate(), None);
        let mut next = vec![0.0; n];
        law.step(&circular_plant(&r), 1, &mut next).unwrap();
        let est = law.plant_estimate().unwrap();
        assert_eq!((est.trials, est.bins.len()), (1.0, n / 2 + 1));
        for (k, bin) in est.bins.iter().enumerate() {
            let off = (response(bin) - plant_response(k, n)).norm();
            assert!(
                off < 1e-12 * plant_response(k, n).norm().max(1.0),
                "bin {k}: {off}"
            );
            assert_eq!(
                bin.variance, 0.0,
                "bin {k}: no residual has a degree of freedom"
            );
        }
    }

    /// Var Ĝ(k) is what |Ĝ(k) − G(k)|² turns out to be, averaged over the bins; forgetting
    /// shows in the trial count, Σλ^{i−j}.
    #[test]
    fn the_plant_estimates_variance_is_the_error_it_has() {
        let n = 512;
        let r = sweep(n);
        for (lambda, trials) in [(1.0, 40.0), (0.9, (1.0 - 0.9f64.powi(40)) / 0.1)] {
            let mut law =
                FrfLaw::new(&spec_with(Schedule::Constant { c: 0.5 }, lambda), &r).unwrap();
            let mut noise = Noise(11);
            let mut u = r.clone();
            let mut next = vec![0.0; n];
            for i in 1..=40 {
                let mut y = circular_plant(&u);
                noise.add(0.05, &mut y);
                law.step(&y, i, &mut next).unwrap();
                std::mem::swap(&mut u, &mut next);
            }
            let est = law.plant_estimate().unwrap();
            assert!(
                (est.trials - trials).abs() < 1e-9,
                "{} vs {trials}",
                est.trials
            );
            let bins = 1..n / 2;
            let ratio = bins
                .clone()
                .map(|k| {
                    (response(&est.bins[k]) - plant_response(k, n)).norm_sqr()
                        / est.bins[k].variance
                })
                .sum::<f64>()
                / bins.len() as f64;
            assert!(
                (0.8..1.25).contains(&ratio),
                "λ = {lambda}: mean |Ĝ − G|²/Var Ĝ = {ratio}"
            );
        }
    }

    /// The saved state of a law that is not between a task switch and its next trial.
    fn state_of(law: &dyn Law) -> State {
        let saved = law.save_state().unwrap();
        let (state, new_task): (State, bool) = state::decode(&saved[1..]).unwrap();
        assert!(!new_task);
        state
    }

    fn restore(law: &mut dyn Law, state: &State) -> Result<(), Error> {
        law.restore_state(&state::encode(LAYOUT, &(state, false)).unwrap())
    }

    /// Makes `u` the input the law takes its next trial to have been driven with.
    fn drive_with(law: &mut FrfLaw, u: &[f64]) {
        Spectrum::new(u.len()).forward(u, &mut law.bins.u).unwrap();
    }

    /// Runs trials `from..=to` on the circular plant with seeded noise, returning the last input.
    fn run(law: &mut dyn Law, mut u: Vec<f64>, from: u64, to: u64, std: f64) -> Vec<f64> {
        let mut next = vec![0.0; u.len()];
        for i in from..=to {
            let mut y = circular_plant(&u);
            Noise(i).add(std, &mut y);
            law.step(&y, i, &mut next).unwrap();
            std::mem::swap(&mut u, &mut next);
        }
        u
    }

    #[test]
    fn noise_free_with_an_exact_plant_it_tracks_after_one_update_and_stays() {
        let n = 2000;
        let r = crate::reference::chirp(1.0, 0.0, 100.0, n, 1e-3);
        let mut law = super::super::build(&ag_frf(), &r).unwrap();
        assert_eq!(law.name(), "ag-frf");
        let mut u = r.clone();
        let mut next = vec![0.0; n];
        for i in 1..=5 {
            let y = circular_plant(&u);
            let info = law.step(&y, i, &mut next).unwrap();
            if i == 1 {
                assert!(info.e_rms > 0.1, "the first trial does not track yet");
                assert_eq!(info.gain.unwrap().max, 1.0);
            } else {
                assert!(info.e_rms < 1e-9, "trial {i}: {}", info.e_rms);
            }
            std::mem::swap(&mut u, &mut next);
        }
        assert!(error_rms(&r, &circular_plant(&u)) < 1e-9);
    }

    #[test]
    fn with_noise_the_estimate_approaches_g_as_one_over_root_i() {
        let (n, std) = (256, 0.05);
        let r = sweep(n);
        let mut law = frf(&ag_frf(), &r);
        let sigma2 = std * std * n as f64; // E|D(k)|² of the unnormalised DFT
                                           // Mean over bins of |Ĝ − G|² (relative to |G|²) and of |Ĝ − G|²·Σ|U|²/σ², which the
                                           // least-squares variance σ²/Σ|U|² makes 1.
        let errors = |law: &FrfLaw| {
            let bins = law.est.s_uu.len();
            let (mut rel, mut normalised) = (0.0, 0.0);
            for k in 0..bins {
                let g = plant_response(k, n);
                let d = (law.est.s_yu[k] / law.est.s_uu[k] - g).norm_sqr();
                rel += d / g.norm_sqr();
                normalised += d * law.est.s_uu[k] / sigma2;
            }
            (rel / bins as f64, normalised / bins as f64)
        };
        let u = run(&mut law, r.clone(), 1, 25, std);
        let (early, normalised_early) = errors(&law);
        run(&mut law, u, 26, 400, std);
        let (late, normalised_late) = errors(&law);
        // Sixteen times the trials: a quarter of the RMS error.
        let ratio = (early / late).sqrt();
        assert!((3.3..4.8).contains(&ratio), "RMS error ratio {ratio}");
        for v in [normalised_early, normalised_late] {
            assert!((0.75..1.3).contains(&v), "normalised error {v}");
        }
    }

    #[test]
    fn a_gain_one_law_with_the_true_inverse_settles_at_root_two_a() {
        let (n, std) = (2000, 0.1);
        let r = sweep(n);
        let mut law = FrfLaw::new(&spec_with(Schedule::Constant { c: 1.0 }, 1.0), &r).unwrap();
        // One noise-free trial gives Ĝ = G exactly; weighting it like 10^12 trials keeps the
        // noise that follows from moving it. Then u_{i+1} = G⁻¹(R − D_i), e_{i+1} = D_i − D_{i+1}.
        let mut u = vec![0.0; n];
        law.step(&circular_plant(&r), 1, &mut u).unwrap();
        let mut primed = state_of(&law);
        primed
            .s_uu
            .iter_mut()
            .chain(&mut primed.s_uu2)
            .for_each(|v| *v *= 1e12);
        for (re, im) in &mut primed.s_yu {
            *re *= 1e12;
            *im *= 1e12;
        }
        restore(&mut law, &primed).unwrap();
        let mut next = vec![0.0; n];
        let mut sum = 0.0;
        let trials = 300;
        for i in 2..=trials + 2 {
            let mut y = circular_plant(&u);
            Noise(i).add(std, &mut y);
            let info = law.step(&y, i, &mut next).unwrap();
            if i > 2 {
                sum += info.e_rms;
            }
            std::mem::swap(&mut u, &mut next);
        }
        let settled = sum / trials as f64 / std;
        assert!(
            (settled - 2f64.sqrt()).abs() < 0.02 * 2f64.sqrt(),
            "E_rms/A = {settled}"
        );
    }

    #[test]
    fn an_estimate_its_residuals_show_uncertain_is_trusted_less() {
        let n = 64;
        let r = tone(n, 5, 1.0);
        let y = circular_plant(&r);
        let mut sure = frf(&ag_frf(), &r);
        let mut next = vec![0.0; n];
        // The same trial twice: Σ|U|² = 2|R|², two trials on the clock, no residual.
        sure.step(&y, 1, &mut next).unwrap();
        drive_with(&mut sure, &r);
        sure.step(&y, 2, &mut next).unwrap();
        drive_with(&mut sure, &r);
        let mut doubtful = state_of(&sure);
        let (r5, g5) = (n as f64 / 2.0, plant_response(5, n));
        let p = 5.0 * g5.norm_sqr(); // Var Ĝ = rss/dof·Σ|U|²/(Σ|U|²)² with dof = 1
        doubtful.rss[5] = p * 2.0 * r5 * r5;
        let mut unsure = frf(&ag_frf(), &r);
        restore(&mut unsure, &doubtful).unwrap();
        // A third trial with the measured output off: both laws take a step at bin 5.
        let half: Vec<f64> = y.iter().map(|v| 0.5 * v).collect();
        let (mut a, mut b) = (vec![0.0; n], vec![0.0; n]);
        sure.step(&half, 3, &mut a).unwrap();
        unsure.step(&half, 3, &mut b).unwrap();
        // Trial 3 adds |Y_3 − Ĝ_2·U_3|²·(2/3) to both residual sums and leaves 2 degrees of
        // freedom; c = |Ĝ|²/(|Ĝ|² + P), and the clock turns the schedule's 1/3 into c/(2 + c).
        let g3 = g5 * (2.0 + 0.5) / 3.0;
        let added = (0.5 * g5 * r5).norm_sqr() * 2.0 / 3.0;
        let gain = |rss: f64| {
            let var = rss / 2.0 / (3.0 * r5 * r5);
            let c = g3.norm_sqr() / (g3.norm_sqr() + var);
            c / (2.0 + c)
        };
        let (expect_sure, expect_unsure) = (gain(added), gain(added + p * 2.0 * r5 * r5));
        let ga = sure.bin_gains().unwrap()[5];
        let gb = unsure.bin_gains().unwrap()[5];
        assert!((ga - expect_sure).abs() < 1e-12, "{ga} vs {expect_sure}");
        assert!(
            (gb - expect_unsure).abs() < 1e-12,
            "{gb} vs {expect_unsure}"
        );
        assert!(gb < 0.5 * ga);
        // The step in u is the gain times the same E/Ĝ.
        let step = |x: &[f64]| error_rms(x, &r);
        assert!((step(&b) / step(&a) - gb / ga).abs() < 1e-9);
    }

    #[test]
    fn a_first_step_on_a_bad_estimate_is_recounted_once_residuals_exist() {
        let n = 64;
        let r = tone(n, 5, 1.0);
        let mut law = super::super::build(&ag_frf(), &r).unwrap();
        // Trial 1: noise cancels 95% of the output, so Ĝ_1 = G/20 and the step overshoots 20×.
        let y1: Vec<f64> = circular_plant(&r).iter().map(|v| 0.05 * v).collect();
        let mut u2 = vec![0.0; n];
        law.step(&y1, 1, &mut u2).unwrap();
        // Trial 2 measures the true plant; the residual of Ĝ_1 reveals how wrong it was.
        let mut u3 = vec![0.0; n];
        law.step(&circular_plant(&u2), 2, &mut u3).unwrap();

        let spectrum = Spectrum::new(n);
        let mut x = vec![Complex64::default(); spectrum.bins()];
        spectrum.forward(&u2, &mut x).unwrap();
        let (g, r5, v2) = (plant_response(5, n), n as f64 / 2.0, x[5]);
        let (a, b) = (r5 * r5, v2.norm_sqr());
        let g1 = 0.05 * g;
        let rss = ((g - g1) * v2).norm_sqr() * a / (a + b);
        let g2 = (g1 * a + g * b) / (a + b);
        let c1 = g1.norm_sqr() / (g1.norm_sqr() + rss / a);
        let c2 = g2.norm_sqr() / (g2.norm_sqr() + rss / (a + b));
        let expect = c2 / (c1 + c2);
        let got = law.bin_gains().unwrap()[5];
        assert!((got - expect).abs() < 1e-9, "{got} vs {expect}");
        assert!(
            got > 0.95,
            "the overshoot is undone almost at once: ρ_2 = {got}"
        );
        // The schedule alone would have halved it; the recount leaves a few percent.
        let off = |u: &[f64]| error_rms(&r, &circular_plant(u));
        assert!(off(&u3) < 0.05 * off(&u2), "{} vs {}", off(&u3), off(&u2));
    }

    #[test]
    fn a_restored_law_continues_exactly_like_an_uninterrupted_one() {
        let (n, std) = (512, 0.2);
        let r = sweep(n);
        let spec = ag_frf();
        let mut whole = super::super::build(&spec, &r).unwrap();
        let end = run(whole.as_mut(), r.clone(), 1, 40, std);

        let mut first = super::super::build(&spec, &r).unwrap();
        let u = run(first.as_mut(), r.clone(), 1, 17, std);
        // Through the bytes the server's store keeps.
        let stored = first.save_state().unwrap();
        drop(first);
        let mut resumed = super::super::build(&spec, &r).unwrap();
        resumed.restore_state(&stored).unwrap();
        let resumed_end = run(resumed.as_mut(), u, 18, 40, std);

        assert_eq!(resumed_end, end);
        assert_eq!(resumed.save_state().unwrap(), whole.save_state().unwrap());
        assert_eq!(resumed.bin_gains(), whole.bin_gains());
        // The borrowed encoding and the stored type agree field for field.
        let decoded = state_of(resumed.as_ref());
        assert_eq!(
            state::encode(LAYOUT, &(decoded, false)).unwrap(),
            resumed.save_state().unwrap()
        );
    }

    #[test]
    fn a_state_saved_before_layout_bytes_restores_to_the_same_law() {
        let (n, std) = (128, 0.1);
        let r = sweep(n);
        let other = tone(n, 9, 0.5);
        let spec = ag_frf();
        for new_task in [false, true] {
            let mut a = frf(&spec, &r);
            let mut u = run(&mut a, r.clone(), 1, 4, std);
            if new_task {
                u = vec![0.0; n];
                a.switch_task(&other, None, &mut u).unwrap();
                a.set_input(&u).unwrap();
            }
            let saved = a.save_state().unwrap();
            let (stored, flag): (State, bool) = state::decode(&saved[1..]).unwrap();
            assert_eq!(flag, new_task);
            // What the code before layout bytes saved: the flag only while it was set.
            let old = if new_task {
                ilc_proto::codec::encode_value(&(&stored, true)).unwrap()
            } else {
                ilc_proto::codec::encode_value(&stored).unwrap()
            };
            let mut b = frf(&spec, &r);
            if new_task {
                b.switch_task(&other, None, &mut vec![0.0; n]).unwrap();
            }
            b.restore_state(&super::super::upgrade_unversioned_state(&spec, &old).unwrap())
                .unwrap();
            assert_eq!(b.save_state().unwrap(), saved);
            assert_eq!(run(&mut b, u.clone(), 5, 7, std), run(&mut a, u, 5, 7, std));
            assert_eq!(b.save_state().unwrap(), a.save_state().unwrap());
        }
    }

    #[test]
    fn an_unknown_layout_byte_is_refused_naming_it_and_changes_nothing() {
        let r = sweep(64);
        let mut law = frf(&ag_frf(), &r);
        run(&mut law, r.clone(), 1, 3, 0.1);
        state::tests::refuses_unknown_layouts(&mut law, LAYOUT);
    }

    #[test]
    fn state_that_does_not_fit_is_refused_and_changes_nothing() {
        let n = 64;
        let r = sweep(n);
        let mut law = super::super::build(&ag_frf(), &r).unwrap();
        run(law.as_mut(), r.clone(), 1, 3, 0.1);
        let before = law.save_state().unwrap();
        let good = state_of(law.as_ref());
        let with = |edit: &dyn Fn(&mut State)| {
            let mut s = good.clone();
            edit(&mut s);
            s
        };
        let bad = [
            with(&|s| s.s_uu.truncate(n / 2)),
            with(&|s| s.rss[3] = f64::NAN),
            with(&|s| s.s_uu[0] = -1.0),
            with(&|s| s.weight = f64::INFINITY),
            with(&|s| s.bins.last_iteration = 0),
            with(&|s| {
                s.bins.u.pop();
            }),
            with(&|s| s.bins.u[2].1 = f64::INFINITY),
        ];
        for state in &bad {
            let err = restore(law.as_mut(), state).unwrap_err();
            assert!(matches!(err, Error::LawState(_)), "{state:?}: {err}");
            assert_eq!(law.save_state().unwrap(), before);
        }
        // A single-trial law's state is not this law's, and the other way round.
        let single = super::super::build(&preset("ag-mfiic").unwrap(), &r).unwrap();
        assert!(law.restore_state(&single.save_state().unwrap()).is_err());
        assert_eq!(law.save_state().unwrap(), before);
        let mut single = super::super::build(&preset("ag-mfiic").unwrap(), &r).unwrap();
        assert!(single.restore_state(&before).is_err());
    }

    #[test]
    fn a_trial_already_learned_or_malformed_is_refused_and_changes_nothing() {
        let n = 64;
        let r = sweep(n);
        let mut law = super::super::build(&ag_frf(), &r).unwrap();
        let u = run(law.as_mut(), r.clone(), 1, 4, 0.1);
        let before = law.save_state().unwrap();
        let y = circular_plant(&u);
        let mut nan = y.clone();
        nan[7] = f64::NAN;
        let mut next = vec![3.0; n];
        for (y, i) in [(&y, 4), (&y, 2), (&y, 0), (&nan, 5)] {
            assert!(law.step(y, i, &mut next).is_err(), "trial {i}");
            assert!(law.step(&y[1..], 9, &mut next).is_err());
            assert_eq!(law.save_state().unwrap(), before);
            assert!(next.iter().all(|v| *v == 3.0), "u_next was written");
        }
        let err = law.step(&y, 3, &mut next).unwrap_err().to_string();
        assert!(err.contains("trial 3") && err.contains("trial 4"), "{err}");
        // A later trial, even after a gap, is learned.
        assert!(law.step(&y, 7, &mut next).is_ok());
    }

    #[test]
    fn forgetting_follows_a_plant_that_changes() {
        let n = 128;
        let r = sweep(n);
        let drift = |lambda: f64| {
            let mut law = FrfLaw::new(&spec_with(Schedule::Harmonic, lambda), &r).unwrap();
            let mut u = r.clone();
            let mut next = vec![0.0; n];
            for i in 1..=60 {
                // The plant's gain rises by half at trial 10.
                let scale = if i < 10 { 1.0 } else { 1.5 };
                let y: Vec<f64> = circular_plant(&u).iter().map(|v| scale * v).collect();
                law.step(&y, i, &mut next).unwrap();
                std::mem::swap(&mut u, &mut next);
            }
            (0..law.est.s_uu.len())
                .map(|k| {
                    let g = 1.5 * plant_response(k, n);
                    (law.est.s_yu[k] / law.est.s_uu[k] - g).norm() / g.norm()
                })
                .fold(0.0, f64::max)
        };
        assert!(drift(0.7) < 1e-6, "λ = 0.7: {}", drift(0.7));
        assert!(drift(1.0) > 0.01, "λ = 1 keeps the old plant in the sum");
    }

    #[test]
    fn the_forgetting_factor_must_lie_in_zero_one() {
        let r = sweep(64);
        for bad in [0.0, -0.5, 1.01, f64::NAN, f64::INFINITY] {
            let spec = spec_with(Schedule::Harmonic, bad);
            let err = FrfLaw::new(&spec, &r).err().expect("refused");
            assert!(err.to_string().contains("forgetting"), "{err}");
        }
        assert!(FrfLaw::new(&spec_with(Schedule::Harmonic, 0.9), &r).is_ok());
    }
}
