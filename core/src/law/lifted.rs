//! A lifted, time-domain law for trials from rest (`ag-lifted`).
//!
//! A trial from rest is y = G·u + d with G the N×N lower-triangular Toeplitz matrix of the
//! plant's impulse response g. The law fits an impulse response ĝ of L = `taps` samples to
//! every trial so far by least squares,
//!
//!   ĝ = (Φ + δI)⁻¹·b,   Φ = Σ_j U_jᵀU_j,   b = Σ_j U_jᵀy_j,
//!
//! where U_j is the N×L Toeplitz matrix of u_j, so U_j·ĝ = ĝ ∗ u_j cut at N samples. Like
//! `ag-frf`'s Ĝ(k) it averages the noise of every trial, but it models the trial's transient
//! exactly, which a per-bin Y(k) = G(k)·U(k) cannot. The ridge δ = σ̂²·L/‖ĝ‖² is the Gaussian
//! prior of a response of ĝ's size, with σ̂² = RSS/(N·i − L) the noise variance the residuals
//! measure; it keeps directions no input has excited yet at ĝ ≈ 0 instead of at noise/0.
//!
//! The update is norm-optimal ILC on Ĝ,
//!
//!   u_{i+1} = u_i + ρ_i·(ĜᵀĜ + μI)⁻¹·Ĝᵀ·ê_i,   μ = `regularisation`·max_ω|Ĝ(e^{jω})|²,
//!
//! which minimises ‖ê_{i+1}‖² + μ‖u_{i+1} − u_i‖² for ρ = 1. ê_i is the measured error
//! e_i = r − y_i with its noise thinned out: e_i = (r − Ĝ·u_i) − ε_i, ε_i = y_i − Ĝ·u_i the
//! residual, what the model does not explain, and ê_i = (r − Ĝ·u_i) − S(ε_i). Once Ĝ is good
//! the residual is mostly noise, and with e_i the 1/i average left A²/i of it in every
//! direction u learns (noise-free E3 at 100 Hz, A = 1: 1.26·e*). S multiplies each bin
//! ε_i(k) (P's grid) by the largest of three factors max(0, 1 − c·v/|X(k)|²), v = N·σ̂² the
//! noise power of one trial's bin:
//!
//! - X = ε_i, c = 3: what stands out of this trial's noise. A bin of noise alone keeps 1.8%
//!   of its power (9·E₁(3) − 2e⁻³), a bin with 30 times its noise power 90% of its value;
//! - X = ε̄_i, the residuals' exponentially weighted mean over about 16 trials (weight
//!   max(1/i, 1/16), noise power v·Σw²), c = 4: a mismatch that persists but one trial's
//!   noise hides, such as a plant that has just changed;
//! - X = the plain mean of all residuals (noise power v/i), c = 4: a persistent mismatch
//!   however small, so that none is left behind for good.
//!
//! Noise-free (σ̂ = 0) ê_i = e_i. The preset's schedule is ρ_i = max(1/i, 0.01): with the
//! noise kept out of u the floor costs little, and it lets u follow a plant that changes.
//!
//! A non-minimum-phase zero makes ĜᵀĜ nearly singular (an exact inverse would grow without
//! bound); μ leaves those directions alone. The system is solved by conjugate gradients, each
//! product Ĝ·x and Ĝᵀ·x an FFT convolution of P ≥ N + L − 1 samples (no wrap-around),
//! preconditioned by the circulant (|Ĝ(k)|² + μ)⁻¹. Any fixed point has Ĝᵀê = 0: with Ĝ = G
//! and S(ε) = ε that is the least-squares optimum min_u ‖r − G·u‖, whatever μ. ρ_i follows
//! the law's schedule on a clock that counts trials since the law started, was last
//! restarted ([`super::Law::restart`]) or began a new task ([`super::Law::switch_task`]):
//! the model's correction of the new task's warm start is taken whole, which the noise kept
//! out of ê allows, and a direction the earlier tasks never excited is not learned at the
//! schedule's floor.
//!
//! Periodic trials. In periodic steady state U_j is circulant (y is the circular convolution
//! of u with the period's impulse response), and a from-rest model misses the previous
//! period's tail. The law keeps the sums of both models, Toeplitz on P samples and circulant
//! on N, starts from rest, and changes to the other model when its residual sum is smaller by
//! more than 8·σ̂²·√(2L), eight standard deviations of the difference between two equally good
//! fits (compared on the first 8 trials and every 16th after). A circulant Ĝ has no
//! non-minimum-phase singularity, so there μ is the estimate's own variance L²·σ̂²/tr Φ, and
//! the update tends to the plain inverse as the estimate firms up. On the circulant one the preconditioner is the exact inverse, so the
//! conjugate gradients take one iteration unless limits hold samples.
//!
//! Cost per trial: seven FFTs and O(L²) for the sums of both models, one Cholesky solve of
//! L×L (O(L³/6); two on comparison trials), nine FFTs for ê_i and Ĝᵀê_i, and six FFTs per
//! conjugate-gradient iteration.

use ilc_proto::{FrfBin, GainSpec, LawSpec, LiftedSpec};
use rustfft::num_complex::Complex64;
use serde::{Deserialize, Serialize};

use super::gain::Gain;
use super::params::LawParams;
use super::spectrum::Spectrum;
use super::state;
use super::{check_finite, check_len, Law, PlantEstimate, StepInfo, TaskStart};
use crate::samples::rms_error;
use crate::samples::{check_task, check_trial};
use crate::Error;

/// L when a law of this family does not say: eq. 19's slowest pole (|p| = 0.914) decays to
/// 10⁻⁵ in 128 samples.
pub const DEFAULT_TAPS: u32 = 128;
/// Largest L a spec may ask for. Φ and its Cholesky factor are L×L for each of the two
/// models, so L comes from a peer's `CreateAxis` straight into allocations: 1024 keeps each
/// at 8 MiB (below one message, `ilc_proto::MAX_MESSAGE_BYTES`) and the solve per trial at
/// about 0.2 GFLOP, far above what the study needs.
pub const MAX_TAPS: u32 = 1024;
/// μ relative to max|Ĝ|² when a law of this family does not say.
pub const DEFAULT_REGULARISATION: f64 = 1e-3;
/// A bin of the residual keeps the factor max(0, 1 − c·v/|ε(k)|²), c this, v its noise.
/// Chosen on the study (100 Hz, A = 1, 5 seeds, with the two means below and ρ ≥ 0.01):
/// c = 2, 3, 4 gave noise-free E3/e* of 1.045, 1.043, 1.046 on eq. 19 and 1.143, 1.126,
/// 1.127 on the resonance, and 40, 43, 43 trials to recover from eq. 19's gain halved;
/// without this factor (the means alone) 1.049, 1.128 and 43. Alone, without the means,
/// c = 2 was best (1.047 and 1.138, against 1.059 and 1.145 for c = 3).
const RESIDUAL_SHRINK: f64 = 3.0;
/// Trials the mean residual ε̄ remembers (its weight is max(1/i, 1/this)).
const MISMATCH_MEMORY: f64 = 16.0;
/// c for a bin of ε̄ or of the mean of all residuals against that mean's own noise; a bin
/// of ε_i passes with the largest of the factors. A mismatch that persists is then learned
/// even where one trial's noise hides it (a plant change: eq. 19's gain halved at A = 1),
/// while a bin of noise rarely stands 4 times out of the mean's noise. Chosen on the study
/// as above, with c = 3 for one trial: c = 2, 3, 4 gave 1.056, 1.042, 1.043 on eq. 19,
/// 1.179, 1.133, 1.126 on the resonance and 40, 40, 43 trials; c = 8 (with 2 for one
/// trial) 1.044, 1.138 and 46.
const PERSISTENT_SHRINK: f64 = 4.0;
/// Conjugate gradients stop at this relative residual, or after [`CG_MAX_ITERATIONS`].
const CG_TOLERANCE: f64 = 1e-3;
const CG_MAX_ITERATIONS: usize = 40;

/// The resolver arm of the lifted family: the gain, with L and μ at their defaults.
pub(crate) fn resolve(name: String, gain: GainSpec, params: &LawParams) -> Result<LawSpec, Error> {
    if params.forgetting.is_some() {
        return Err(Error::InvalidLaw(format!(
            "law `{name}`: `forgetting` belongs to the frf family (ag-frf), not to lifted"
        )));
    }
    if gain.raised_cosine_eps.is_some() {
        return Err(Error::InvalidLaw(format!(
            "law `{name}`: `eps` is a per-bin gain; the lifted family has no bins"
        )));
    }
    let spec = LiftedSpec {
        name,
        gain,
        taps: DEFAULT_TAPS,
        regularisation: DEFAULT_REGULARISATION,
    };
    check_spec(&spec)?;
    Ok(LawSpec::Lifted(spec))
}

fn check_spec(spec: &LiftedSpec) -> Result<(), Error> {
    let bad = |m: String| Err(Error::InvalidLaw(format!("law `{}`: {m}", spec.name)));
    if !(1..=MAX_TAPS).contains(&spec.taps) {
        return bad(format!("taps must be in 1..={MAX_TAPS}, got {}", spec.taps));
    }
    if !(spec.regularisation.is_finite() && spec.regularisation > 0.0) {
        return bad(format!(
            "regularisation must be finite and > 0, got {}",
            spec.regularisation
        ));
    }
    if spec.gain.raised_cosine_eps.is_some() {
        return bad("the lifted family takes no raised-cosine eps".into());
    }
    Ok(())
}

/// One of the two models' sums and fit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModelState {
    /// Φ = Σ U_jᵀU_j, L×L row-major (symmetric).
    pub phi: Vec<f64>,
    /// b = Σ U_jᵀy_j (L).
    pub b: Vec<f64>,
    /// ĝ of the last fit (L).
    pub g: Vec<f64>,
    /// σ̂² of the last fit; 0 before the first.
    pub noise_var: f64,
}

/// What [`LiftedLaw`] carries across a restart. [`LAYOUT`] stores it with the clock the law
/// began its task at after it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct State {
    /// The last trial learned; 0 before the first.
    pub last_iteration: u64,
    /// u_i, the input the next trial is driven with (N samples).
    pub u: Vec<f64>,
    /// Trials learned since the law started or restarted: the schedule's clock, and the
    /// number of trials in the sums.
    pub clock: u64,
    /// Σ ‖y_j‖².
    pub s_yy: f64,
    /// Per sample: +1 (−1) where the limits cut the law's proposal from above (below) and
    /// the law has not stepped back inside since; 0 elsewhere.
    pub held: Vec<i8>,
    /// Whether the periodic model is the one in use.
    pub periodic: bool,
    /// The trials-from-rest model (U_j lower-triangular Toeplitz).
    pub from_rest: ModelState,
    /// The periodic model (U_j circulant).
    pub steady: ModelState,
    /// ε̄, the weighted mean of the recent residuals ε_j = y_j − Ĝ_j·u_j (N). This and the
    /// next two come last: unversioned state saved before they existed is [`StateV1`].
    pub mean_residual: Vec<f64>,
    /// Σ w_j² of ε̄'s weights: its noise is σ²·Σ w_j² per sample.
    pub w2: f64,
    /// The plain mean of all residuals since the start or restart (N).
    pub all_residual: Vec<f64>,
}

/// The unversioned state saved before the residual means (see `upgrade_unversioned`): read
/// with both means at 0 and no weight, so the next trial starts them afresh.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StateV1 {
    pub last_iteration: u64,
    pub u: Vec<f64>,
    pub clock: u64,
    pub s_yy: f64,
    pub held: Vec<i8>,
    pub periodic: bool,
    pub from_rest: ModelState,
    pub steady: ModelState,
}

impl From<StateV1> for State {
    fn from(s: StateV1) -> Self {
        let n = s.u.len();
        State {
            last_iteration: s.last_iteration,
            u: s.u,
            clock: s.clock,
            s_yy: s.s_yy,
            held: s.held,
            periodic: s.periodic,
            from_rest: s.from_rest,
            steady: s.steady,
            mean_residual: vec![0.0; n],
            w2: 0.0,
            all_residual: vec![0.0; n],
        }
    }
}

/// The layout [`Law::save_state`] writes: [`State`], then the clock's value when the law last
/// began a new task, 0 if it never did (see `law/state.rs`).
pub const LAYOUT: u8 = 1;

/// An unversioned state (`law/state.rs`) in [`LAYOUT`], tried as the code that wrote it
/// tried it: a law that had begun a new task stored its clock after the state, any other
/// [`State`] alone (the layout from before tasks), and one older than the residual means
/// [`StateV1`]. Bytes none of them fit are refused with the first layout's error.
pub(super) fn upgrade_unversioned(bytes: &[u8]) -> Result<Vec<u8>, Error> {
    let stored: (State, u64) = match state::decode(bytes) {
        Ok(s) => s,
        Err(e) => match state::decode::<State>(bytes) {
            Ok(s) => (s, 0),
            Err(_) => (state::decode::<StateV1>(bytes).map_err(|_| e)?.into(), 0),
        },
    };
    state::encode(LAYOUT, &stored)
}

#[derive(Serialize)]
struct ModelRef<'a> {
    phi: &'a [f64],
    b: &'a [f64],
    g: &'a [f64],
    noise_var: f64,
}

#[derive(Serialize)]
struct StateRef<'a> {
    last_iteration: u64,
    u: &'a [f64],
    clock: u64,
    s_yy: f64,
    held: &'a [i8],
    periodic: bool,
    from_rest: ModelRef<'a>,
    steady: ModelRef<'a>,
    mean_residual: &'a [f64],
    w2: f64,
    all_residual: &'a [f64],
}

/// Trials on which both models are fitted and compared: the first few, then every 16th.
fn compare_at(clock: u64) -> bool {
    clock <= 8 || clock.is_multiple_of(16)
}

pub struct LiftedLaw {
    name: String,
    gain: Gain,
    reference: Vec<f64>,
    taps: usize,
    mu_rel: f64,
    u: Vec<f64>,
    last_iteration: u64,
    clock: u64,
    /// The clock's value when the law last began a new task: the schedule runs on
    /// clock − this (a task is learned from ρ_1), the fits on the clock.
    task_from: u64,
    s_yy: f64,
    mean_residual: Vec<f64>,
    w2: f64,
    all_residual: Vec<f64>,
    held: Vec<i8>,
    /// Index into `models` of the model in use: 0 from rest, 1 periodic.
    active: usize,
    models: [Model; 2],
    step: StepBuffers,
}

/// A model's sums, fit and FFT grid: from rest on P ≥ N + L − 1 samples (linear
/// convolution), periodic on N (circular convolution).
struct Model {
    circular: bool,
    phi: Vec<f64>,
    b: Vec<f64>,
    g: Vec<f64>,
    noise_var: f64,
    work: Work,
}

impl Model {
    fn new(n: usize, taps: usize, circular: bool) -> Self {
        let p = if circular { n } else { fast_len(n + taps) };
        Model {
            circular,
            phi: vec![0.0; taps * taps],
            b: vec![0.0; taps],
            g: vec![0.0; taps],
            noise_var: 0.0,
            work: Work::new(n, p, taps),
        }
    }

    fn state_ref(&self) -> ModelRef<'_> {
        ModelRef {
            phi: &self.phi,
            b: &self.b,
            g: &self.g,
            noise_var: self.noise_var,
        }
    }

    fn check(&self, s: &ModelState) -> Result<(), Error> {
        let l = self.b.len();
        for (what, got, want) in [
            ("phi", s.phi.len(), l * l),
            ("b", s.b.len(), l),
            ("g", s.g.len(), l),
        ] {
            if got != want {
                return Err(Error::LawState(format!(
                    "{what} has {got} entries, this law needs {want}"
                )));
            }
        }
        let finite = s.phi.iter().chain(&s.b).chain(&s.g).all(|v| v.is_finite());
        if !(finite && s.noise_var.is_finite() && s.noise_var >= 0.0) {
            return Err(Error::LawState(
                "a model's sums must be finite, its noise variance >= 0".into(),
            ));
        }
        Ok(())
    }

    fn restore(&mut self, s: ModelState) {
        self.phi = s.phi;
        self.b = s.b;
        self.g = s.g;
        self.noise_var = s.noise_var;
    }

    fn forget(&mut self) {
        self.phi.fill(0.0);
        self.b.fill(0.0);
        self.g.fill(0.0);
        self.noise_var = 0.0;
    }

    /// Adds trial (u, y) to Φ and b.
    fn absorb(&mut self, u: &[f64], y: &[f64]) -> Result<(), Error> {
        let (n, l) = (u.len(), self.b.len());
        let w = &mut self.work;
        let mut u_spec = std::mem::take(&mut w.spec);
        let mut y_spec = std::mem::take(&mut w.spec2);
        w.forward(u, &mut u_spec)?;
        w.forward(y, &mut y_spec)?;
        // The products go into the third buffer, which each inverse then consumes.
        w.spec = std::mem::take(&mut w.spec3);
        // b[a] = Σ_t y[t]·u[t − a]: the cross-correlation at lags 0…L−1 (circular on N).
        let mut lags = std::mem::take(&mut w.lags);
        for (s, (u, y)) in w.spec.iter_mut().zip(u_spec.iter().zip(&y_spec)) {
            *s = y * u.conj();
        }
        w.inverse_into(false, &mut lags)?;
        for (b, v) in self.b.iter_mut().zip(&lags) {
            *b += v;
        }
        // c_d = Σ_s u[s]·u[s − d]. Periodic: Φ[a][a + d] = c_d (circular). From rest: c_d
        // without the last a products, which a trial from rest never multiplies.
        for (s, u) in w.spec.iter_mut().zip(&u_spec) {
            *s = Complex64::new(u.norm_sqr(), 0.0);
        }
        w.inverse_into(false, &mut lags)?;
        for (d, c) in lags.iter().enumerate() {
            let mut tail = 0.0;
            for a in 0..l - d {
                let v = c - tail;
                self.phi[a * l + a + d] += v;
                if d > 0 {
                    self.phi[(a + d) * l + a] += v;
                }
                if !self.circular {
                    tail += u[n - 1 - a] * u[n - 1 - a - d];
                }
            }
        }
        let w = &mut self.work;
        w.lags = lags;
        w.spec3 = std::mem::replace(&mut w.spec, u_spec);
        w.spec2 = y_spec;
        Ok(())
    }

    /// Fills the work's Ĝ(k) from ĝ and returns the step's regularisation μ and the peak
    /// of |Ĝ(k)|². The circulant model has no zero to steer clear of (G(e^{jω}) ≠ 0 on the
    /// circle), so its μ is only the estimate's own uncertainty, Var Ĝ(k) ≈ L·σ̂²·L/tr Φ,
    /// which falls as 1/i; as in ag-frf, conj(Ĝ)/(|Ĝ|² + Var Ĝ) then becomes the plain
    /// inverse. From rest, μ is `mu_rel` times the peak.
    fn regularisation(&mut self, mu_rel: f64) -> Result<(f64, f64), Error> {
        let taps = self.b.len();
        let trace: f64 = (0..taps).map(|i| self.phi[i * taps + i]).sum();
        let circular_mu = (taps * taps) as f64 * self.noise_var / trace.max(f64::MIN_POSITIVE);
        let w = &mut self.work;
        let mut g_spec = std::mem::take(&mut w.g_spec);
        w.forward(&self.g, &mut g_spec)?;
        let peak = g_spec.iter().map(|g| g.norm_sqr()).fold(0.0, f64::max);
        w.g_spec = g_spec;
        let mu = if self.circular {
            circular_mu.max(1e-12 * peak)
        } else {
            mu_rel * peak
        }
        .max(f64::MIN_POSITIVE);
        Ok((mu, peak))
    }

    /// δ raised to what keeps Φ + δI positive definite in floating point.
    fn usable_ridge(&self, delta: f64) -> f64 {
        let l = self.b.len();
        let tiny = 1e-12 * (0..l).map(|i| self.phi[i * l + i]).sum::<f64>();
        delta.max(tiny.max(f64::MIN_POSITIVE))
    }

    /// The ridge of the last fit, δ = σ̂²·L/‖ĝ‖² (see [`Model::refit`]).
    fn ridge(&self) -> f64 {
        let size = dot(&self.g, &self.g);
        if size > 0.0 {
            self.noise_var * self.b.len() as f64 / size
        } else {
            0.0
        }
    }

    /// Fits ĝ with ridge δ and returns the residual noise variance.
    fn fit(&mut self, delta: f64, s_yy: f64, samples: f64) -> f64 {
        let l = self.b.len();
        let mut g = std::mem::take(&mut self.g);
        let mut d = self.usable_ridge(delta);
        while !cholesky_solve(&self.phi, d, &self.b, &mut self.work.chol, &mut g) {
            d *= 1e3;
        }
        // RSS = Σ‖y‖² − 2ĝᵀb + ĝᵀΦĝ.
        let quad: f64 = (0..l)
            .map(|i| g[i] * dot(&self.phi[i * l..(i + 1) * l], &g))
            .sum();
        let rss = (s_yy - 2.0 * dot(&g, &self.b) + quad).max(0.0);
        self.g = g;
        rss / (samples - l as f64).max(1.0)
    }

    /// Fits with the ridge δ = σ̂²·L/‖ĝ‖² of the last fit (a first fit has none, so it fits
    /// nearly unregularised first, then with the ridge).
    fn refit(&mut self, s_yy: f64, samples: f64, first: bool) {
        if first || self.noise_var == 0.0 {
            self.noise_var = self.fit(0.0, s_yy, samples);
        }
        self.noise_var = self.fit(self.ridge(), s_yy, samples);
    }

    /// Ĝ(k) = Σ_l ĝ_l·w^{kl}, w = e^{−2πj/N}, on an N-sample trial's grid, with
    /// Var Ĝ(k) = σ̂²·f_kᴴ(Φ + δI)⁻¹f_k, f_k = (w^{kl})_l: the least-squares covariance of ĝ
    /// seen through bin k. With A = (Φ + δI)⁻¹ symmetric, f_kᴴAf_k = Σ_d c_d·w^{−kd} =
    /// c_0 + 2·Σ_{d>0} c_d·cos(2πkd/N), where c_d = Σ_a A_{a+d,a} sums A's d-th diagonal:
    /// O(L³) once for A, then O(L) a bin.
    fn frequency_response(&self, n: usize) -> Vec<FrfBin> {
        let l = self.b.len();
        let mut chol = vec![0.0; l * l];
        let mut d = self.usable_ridge(self.ridge());
        while !cholesky(&self.phi, l, d, &mut chol) {
            d *= 1e3;
        }
        let mut diagonals = vec![0.0; l];
        let (mut unit, mut column) = (vec![0.0; l], vec![0.0; l]);
        for a in 0..l {
            unit.fill(0.0);
            unit[a] = 1.0;
            substitute(&chol, &unit, &mut column);
            for (sum, v) in diagonals.iter_mut().zip(&column[a..]) {
                *sum += v;
            }
        }
        let turn = |t: usize| 2.0 * std::f64::consts::PI * t as f64 / n as f64;
        let (cos, sin): (Vec<f64>, Vec<f64>) =
            (0..n).map(|t| (turn(t).cos(), turn(t).sin())).unzip();
        (0..=n / 2)
            .map(|k| {
                let (mut re, mut im, mut var) = (0.0, 0.0, diagonals[0]);
                for (tap, (g, c_d)) in self.g.iter().zip(&diagonals).enumerate() {
                    let at = (k * tap) % n;
                    re += g * cos[at];
                    im -= g * sin[at];
                    if tap > 0 {
                        var += 2.0 * c_d * cos[at];
                    }
                }
                FrfBin {
                    response: Some((re, im)),
                    variance: self.noise_var * var.max(0.0),
                }
            })
            .collect()
    }
}

/// FFT plans and buffers of one grid of P samples, reused every trial.
struct Work {
    spectrum: Spectrum,
    time: Vec<f64>,
    /// Ĝ(k) on P's grid.
    g_spec: Vec<Complex64>,
    spec: Vec<Complex64>,
    spec2: Vec<Complex64>,
    spec3: Vec<Complex64>,
    /// Cholesky factor of Φ + δI.
    chol: Vec<f64>,
    /// One trial's correlations at lags 0…L−1.
    lags: Vec<f64>,
    /// Conjugate-gradient vectors, N each.
    cg: [Vec<f64>; 5],
    /// 1 where the step may move u, 0 where a limit holds it (N); used only while `held`.
    free: Vec<f64>,
    held: bool,
}

/// Smallest 2^a·3^b·5^c ≥ n: a size the FFT handles fast.
fn fast_len(n: usize) -> usize {
    let mut best = n.next_power_of_two();
    let mut p5 = 1;
    while p5 < best {
        let mut p35 = p5;
        while p35 < best {
            let mut m = p35;
            while m < n {
                m *= 2;
            }
            best = best.min(m);
            p35 *= 3;
        }
        p5 *= 5;
    }
    best
}

impl Work {
    fn new(n: usize, p: usize, taps: usize) -> Self {
        let spectrum = Spectrum::new(p);
        let bins = spectrum.bins();
        Work {
            spectrum,
            time: vec![0.0; p],
            g_spec: vec![Complex64::default(); bins],
            spec: vec![Complex64::default(); bins],
            spec2: vec![Complex64::default(); bins],
            spec3: vec![Complex64::default(); bins],
            chol: vec![0.0; taps * taps],
            lags: vec![0.0; taps],
            cg: std::array::from_fn(|_| vec![0.0; n]),
            free: vec![1.0; n],
            held: false,
        }
    }

    /// X(k) of x (N samples) zero-padded to P, into `out`.
    fn forward(&mut self, x: &[f64], out: &mut [Complex64]) -> Result<(), Error> {
        let n = x.len();
        self.time[..n].copy_from_slice(x);
        self.time[n..].fill(0.0);
        self.spectrum.forward(&self.time, out)
    }

    /// The first `out.len()` samples of the inverse transform of `spec` (which it consumes).
    fn inverse_into(&mut self, spec_is_2: bool, out: &mut [f64]) -> Result<(), Error> {
        let spec = if spec_is_2 {
            &mut self.spec2
        } else {
            &mut self.spec
        };
        self.spectrum.inverse(spec, &mut self.time)?;
        out.copy_from_slice(&self.time[..out.len()]);
        Ok(())
    }

    /// out = Ĝ·x (`transpose` false) or Ĝᵀ·x, both N samples: linear convolution or
    /// correlation with ĝ, exact since P ≥ N + L − 1.
    fn apply(&mut self, x: &[f64], out: &mut [f64], transpose: bool) -> Result<(), Error> {
        let mut spec = std::mem::take(&mut self.spec);
        self.forward(x, &mut spec)?;
        for (s, g) in spec.iter_mut().zip(&self.g_spec) {
            *s *= if transpose { g.conj() } else { *g };
        }
        self.spec = spec;
        self.inverse_into(false, out)
    }

    /// out = (ĜᵀĜ + μI)·x.
    fn normal(&mut self, x: &[f64], out: &mut [f64], mu: f64) -> Result<(), Error> {
        let mut tmp = std::mem::take(&mut self.cg[4]);
        self.apply(x, &mut tmp, false)?;
        self.apply(&tmp, out, true)?;
        self.cg[4] = tmp;
        for (o, x) in out.iter_mut().zip(x) {
            *o += mu * x;
        }
        self.mask(out);
        Ok(())
    }

    /// Zeroes the held samples: the solve then runs on the free ones only.
    fn mask(&self, x: &mut [f64]) {
        if self.held {
            x.iter_mut().zip(&self.free).for_each(|(v, f)| *v *= f);
        }
    }

    /// out = the circulant preconditioner (|Ĝ(k)|² + μ)⁻¹ applied to x.
    fn precondition(&mut self, x: &[f64], out: &mut [f64], mu: f64) -> Result<(), Error> {
        let mut spec = std::mem::take(&mut self.spec2);
        self.forward(x, &mut spec)?;
        for (s, g) in spec.iter_mut().zip(&self.g_spec) {
            *s /= g.norm_sqr() + mu;
        }
        self.spec2 = spec;
        self.inverse_into(true, out)?;
        self.mask(out);
        Ok(())
    }

    /// Solves (ĜᵀĜ + μI)·x = rhs by preconditioned conjugate gradients from x = 0.
    fn solve(&mut self, rhs: &[f64], x: &mut [f64], mu: f64) -> Result<(), Error> {
        let [mut r, mut z, mut p, mut q, tmp] = std::mem::take(&mut self.cg);
        self.cg[4] = tmp;
        x.fill(0.0);
        r.copy_from_slice(rhs);
        self.mask(&mut r);
        let rhs_norm = dot(&r, &r).sqrt();
        if rhs_norm > 0.0 {
            self.precondition(&r, &mut z, mu)?;
            p.copy_from_slice(&z);
            let mut rz = dot(&r, &z);
            for _ in 0..CG_MAX_ITERATIONS {
                self.normal(&p, &mut q, mu)?;
                let pq = dot(&p, &q);
                if pq <= 0.0 {
                    break;
                }
                let alpha = rz / pq;
                axpy(alpha, &p, x);
                axpy(-alpha, &q, &mut r);
                if dot(&r, &r).sqrt() <= CG_TOLERANCE * rhs_norm {
                    break;
                }
                self.precondition(&r, &mut z, mu)?;
                let rz_next = dot(&r, &z);
                let beta = rz_next / rz;
                rz = rz_next;
                for (p, z) in p.iter_mut().zip(&z) {
                    *p = z + beta * *p;
                }
            }
        }
        let tmp = std::mem::take(&mut self.cg[4]);
        self.cg = [r, z, p, q, tmp];
        Ok(())
    }
}

/// A held sample stays where the limit put it while the descent direction Ĝᵀe (`rhs`)
/// pushes it further out; it is freed once that direction points back inside. So the fixed
/// point is the constrained optimum's, not that of a step the limits keep cutting.
fn release_held(held: &mut [i8], rhs: &[f64], work: &mut Work) {
    let mut any_held = false;
    for ((held, f), g) in held.iter_mut().zip(work.free.iter_mut()).zip(rhs) {
        *f = 1.0;
        if *held != 0 {
            if g.signum() == f64::from(*held) {
                *f = 0.0;
                any_held = true;
            } else {
                *held = 0;
            }
        }
    }
    work.held = any_held;
}

/// One step's vectors of N samples, kept between steps so that a step allocates nothing.
struct StepBuffers {
    /// Ĝ·u_i, then the model's error ê_i.
    predicted: Vec<f64>,
    /// The residual ε_i, then the descent direction Ĝᵀê_i: the solve's right-hand side.
    rhs: Vec<f64>,
    /// The solve's step x.
    x: Vec<f64>,
}

impl StepBuffers {
    fn new(n: usize) -> Self {
        StepBuffers {
            predicted: vec![0.0; n],
            rhs: vec![0.0; n],
            x: vec![0.0; n],
        }
    }
}

/// max(0, 1 − v/|X|²) for a bin of power |X|² = `power` over a noise of power v.
fn shrink_factor(power: f64, v: f64) -> f64 {
    if power > v {
        1.0 - v / power
    } else {
        0.0
    }
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

fn axpy(a: f64, x: &[f64], y: &mut [f64]) {
    for (y, x) in y.iter_mut().zip(x) {
        *y += a * x;
    }
}

/// Solves (M + δI)·x = b for symmetric positive definite M (L×L row-major) by Cholesky,
/// writing the factor into `chol`. Returns false when a pivot is not positive.
fn cholesky_solve(m: &[f64], delta: f64, b: &[f64], chol: &mut [f64], x: &mut [f64]) -> bool {
    let ok = cholesky(m, b.len(), delta, chol);
    if ok {
        substitute(chol, b, x);
    }
    ok
}

/// The lower factor C of M + δI = C·Cᵀ (L×L) into `chol`; false when a pivot is not positive.
fn cholesky(m: &[f64], l: usize, delta: f64, chol: &mut [f64]) -> bool {
    for i in 0..l {
        for j in 0..=i {
            let mut s = m[i * l + j] + if i == j { delta } else { 0.0 };
            s -= dot(&chol[i * l..i * l + j], &chol[j * l..j * l + j]);
            if i == j {
                if s.is_nan() || s <= 0.0 {
                    return false;
                }
                chol[i * l + i] = s.sqrt();
            } else {
                chol[i * l + j] = s / chol[j * l + j];
            }
        }
    }
    true
}

/// x = (C·Cᵀ)⁻¹·b from the factor of [`cholesky`].
fn substitute(chol: &[f64], b: &[f64], x: &mut [f64]) {
    let l = b.len();
    for i in 0..l {
        let s = b[i] - dot(&chol[i * l..i * l + i], &x[..i]);
        x[i] = s / chol[i * l + i];
    }
    for i in (0..l).rev() {
        let mut s = x[i];
        for k in i + 1..l {
            s -= chol[k * l + i] * x[k];
        }
        x[i] = s / chol[i * l + i];
    }
}

impl LiftedLaw {
    pub fn new(spec: &LiftedSpec, reference: &[f64]) -> Result<Self, Error> {
        check_spec(spec)?;
        if reference.len() < 2 {
            return Err(Error::InvalidReference(format!(
                "a trial needs at least 2 samples, the reference has {}",
                reference.len()
            )));
        }
        check_finite("reference", reference)?;
        let n = reference.len();
        let taps = (spec.taps as usize).min(n);
        Ok(LiftedLaw {
            name: spec.name.clone(),
            gain: Gain::from_spec(&spec.gain)?,
            reference: reference.to_vec(),
            taps,
            mu_rel: spec.regularisation,
            u: reference.to_vec(),
            last_iteration: 0,
            clock: 0,
            task_from: 0,
            s_yy: 0.0,
            mean_residual: vec![0.0; n],
            w2: 0.0,
            all_residual: vec![0.0; n],
            held: vec![0; n],
            active: 0,
            models: [Model::new(n, taps, false), Model::new(n, taps, true)],
            step: StepBuffers::new(n),
        })
    }

    /// Takes trial (u_i, y_i) into both models' sums and refits: the model in use every
    /// trial, both on the trials of a comparison, after which the trials follow the better.
    fn fit_models(&mut self, y: &[f64]) -> Result<(), Error> {
        let n = self.len();
        self.s_yy += dot(y, y);
        self.clock += 1;
        let samples = self.clock as f64 * n as f64;
        let taps = self.taps;
        // Both models take every trial into their sums; only the fit of the one not in use
        // (a Cholesky solve) waits for the next comparison.
        for model in &mut self.models {
            model.absorb(&self.u, y)?;
        }
        if compare_at(self.clock) {
            for model in &mut self.models {
                model.refit(self.s_yy, samples, self.clock == 1);
            }
            // The trials follow the other model once its residual sum is smaller by more than
            // 8 standard deviations of the difference two equally good fits would show
            // (σ̂²·√(2L)): a model that fits only by chance must not take a step.
            let margin = 8.0 * (2.0 * taps as f64).sqrt() / (samples - taps as f64).max(1.0);
            let other = 1 - self.active;
            if self.models[other].noise_var * (1.0 + margin) < self.models[self.active].noise_var {
                self.active = other;
            }
        } else {
            let first = self.clock == 1;
            self.models[self.active].refit(self.s_yy, samples, first);
        }
        Ok(())
    }

    /// Into `self.step.rhs`: Ĝᵀê_i, the descent direction of the model's error
    /// ê_i = r − Ĝ·u_i − S(ε_i), where ε_i = y_i − Ĝ·u_i is the residual, what the model
    /// does not explain, and S shrinks it by max(0, 1 − 2v/|ε_i(k)|²) per bin, v = N·σ̂² the
    /// noise a bin of one trial carries.
    fn descent_direction(&mut self, y: &[f64]) -> Result<(), Error> {
        let n = self.len();
        let model = &mut self.models[self.active];
        let v = n as f64 * model.noise_var;
        let w = &mut model.work;
        let StepBuffers {
            predicted, rhs: d, ..
        } = &mut self.step;
        w.apply(&self.u, predicted, false)?;
        for ((d, y), m) in d.iter_mut().zip(y).zip(predicted.iter()) {
            *d = y - m;
        }
        // ε̄, an exponentially weighted mean of the residuals over the last ~MISMATCH_MEMORY
        // trials (all of them while fewer), shows a mismatch that persists from trial to
        // trial even where one trial's noise hides it.
        let a = (1.0 / self.clock as f64).max(1.0 / MISMATCH_MEMORY);
        let all = 1.0 / self.clock as f64;
        for ((m, l), d) in self
            .mean_residual
            .iter_mut()
            .zip(&mut self.all_residual)
            .zip(d.iter())
        {
            *m += a * (d - *m);
            *l += all * (d - *l);
        }
        self.w2 = (1.0 - a) * (1.0 - a) * self.w2 + a * a;
        if v > 0.0 {
            let mut mean = std::mem::take(&mut w.spec2);
            w.forward(&self.mean_residual, &mut mean)?;
            let mut long = std::mem::take(&mut w.spec3);
            w.forward(&self.all_residual, &mut long)?;
            let mut spec = std::mem::take(&mut w.spec);
            w.forward(d, &mut spec)?;
            for ((s, m), l) in spec.iter_mut().zip(&mean).zip(&long) {
                let one = shrink_factor(s.norm_sqr(), RESIDUAL_SHRINK * v);
                let recent = shrink_factor(m.norm_sqr(), PERSISTENT_SHRINK * v * self.w2);
                let ever = shrink_factor(l.norm_sqr(), PERSISTENT_SHRINK * v * all);
                *s *= one.max(recent).max(ever);
            }
            w.spec = spec;
            w.spec2 = mean;
            w.spec3 = long;
            w.inverse_into(false, d)?;
        }
        for ((e, r), d) in predicted.iter_mut().zip(&self.reference).zip(d.iter()) {
            *e = r - *e - d;
        }
        w.apply(predicted, d, true)
    }

    /// u = r + (ĜᵀĜ + μI)⁻¹·Ĝᵀ·(r − Ĝ·r): the law's step with ρ = 1 from a virtual trial at
    /// u = r whose output the model predicts, on the u = r [`Law::switch_task`] left. μ keeps
    /// the directions the model does not know at u ≈ r.
    fn warm_start(&mut self) -> Result<TaskStart, Error> {
        let (mu, peak) = self.models[self.active].regularisation(self.mu_rel)?;
        if peak <= 0.0 {
            return Ok(TaskStart::Fresh {
                reason: "the model's impulse response is still 0".into(),
            });
        }
        let work = &mut self.models[self.active].work;
        let StepBuffers { predicted, rhs, x } = &mut self.step;
        release_held(&mut self.held, rhs, work);
        work.apply(&self.u, predicted, false)?;
        for (e, r) in predicted.iter_mut().zip(&self.reference) {
            *e = r - *e;
        }
        work.apply(predicted, rhs, true)?;
        work.solve(rhs, x, mu)?;
        for (u, x) in self.u.iter_mut().zip(x.iter()) {
            *u += x;
        }
        Ok(TaskStart::Warm {
            modelled_bins: None,
        })
    }

    /// The impulse-response estimate ĝ of the last step.
    pub fn impulse_response(&self) -> &[f64] {
        &self.models[self.active].g
    }

    /// Whether the law models the trials as periodic (circulant), not from rest.
    pub fn is_periodic(&self) -> bool {
        self.active == 1
    }
}

impl Law for LiftedLaw {
    fn name(&self) -> &str {
        &self.name
    }

    fn reference(&self) -> &[f64] {
        &self.reference
    }

    fn step(&mut self, y: &[f64], iteration: u64, u_next: &mut [f64]) -> Result<StepInfo, Error> {
        check_trial(y, u_next, self.len(), iteration, self.last_iteration)?;
        // Nothing below can fail but the FFTs, which cannot for these lengths.
        let e_rms = rms_error(&self.reference, y);
        self.fit_models(y)?;
        let (mu, peak) = self.models[self.active].regularisation(self.mu_rel)?;
        self.descent_direction(y)?;
        let (work, step) = (&mut self.models[self.active].work, &mut self.step);
        release_held(&mut self.held, &step.rhs, work);
        step.x.fill(0.0);
        if peak > 0.0 {
            work.solve(&step.rhs, &mut step.x, mu)?;
        }
        let rho = self.gain.at_count((self.clock - self.task_from) as f64);
        for ((u, x), out) in self.u.iter_mut().zip(&step.x).zip(u_next.iter_mut()) {
            *u += rho * x;
            *out = *u;
        }
        self.last_iteration = iteration;
        Ok(StepInfo { e_rms, gain: None })
    }

    fn set_input(&mut self, u: &[f64]) -> Result<(), Error> {
        check_len("input", u, self.len())?;
        check_finite("input", u)?;
        for ((held, mine), sent) in self.held.iter_mut().zip(&self.u).zip(u) {
            if mine != sent {
                *held = if mine > sent { 1 } else { -1 };
            }
        }
        self.u.copy_from_slice(u);
        Ok(())
    }

    fn switch_task(
        &mut self,
        reference: &[f64],
        input: Option<&[f64]>,
        u_next: &mut [f64],
    ) -> Result<TaskStart, Error> {
        check_task(reference, input, u_next, self.len())?;
        self.reference.copy_from_slice(reference);
        self.u.copy_from_slice(input.unwrap_or(reference));
        // No sample of the new task is held at a limit until the limits say so.
        self.held.fill(0);
        let start = match input {
            Some(_) => TaskStart::Resumed,
            None if self.clock == 0 => TaskStart::Fresh {
                reason: "the model has no trials yet".into(),
            },
            None => {
                self.task_from = self.clock;
                self.warm_start()?
            }
        };
        u_next.copy_from_slice(&self.u);
        Ok(start)
    }

    fn bin_gains(&self) -> Option<&[f64]> {
        None
    }

    fn noise_std(&self) -> Option<f64> {
        (self.clock > 0).then(|| self.models[self.active].noise_var.sqrt())
    }

    fn plant_estimate(&self) -> Option<PlantEstimate> {
        (self.clock > 0).then(|| PlantEstimate {
            trials: self.clock as f64,
            bins: self.models[self.active].frequency_response(self.reference.len()),
        })
    }

    fn restart(&mut self) {
        self.clock = 0;
        self.task_from = 0;
        self.s_yy = 0.0;
        self.w2 = 0.0;
        self.mean_residual.fill(0.0);
        self.all_residual.fill(0.0);
        self.models.iter_mut().for_each(Model::forget);
    }

    fn save_state(&self) -> Result<Vec<u8>, Error> {
        let s = StateRef {
            last_iteration: self.last_iteration,
            u: &self.u,
            clock: self.clock,
            s_yy: self.s_yy,
            mean_residual: &self.mean_residual,
            w2: self.w2,
            all_residual: &self.all_residual,
            held: &self.held,
            periodic: self.active == 1,
            from_rest: self.models[0].state_ref(),
            steady: self.models[1].state_ref(),
        };
        state::encode(LAYOUT, &(s, self.task_from))
    }

    fn restore_state(&mut self, bytes: &[u8]) -> Result<(), Error> {
        let (s, task_from): (State, u64) = match state::split(bytes)? {
            (LAYOUT, body) => state::decode(body)?,
            (found, _) => return Err(state::unknown_layout(&self.name, found, LAYOUT)),
        };
        let bad = |m: String| Err(Error::LawState(m));
        let n = self.len();
        for (what, got) in [
            ("u", s.u.len()),
            ("held", s.held.len()),
            ("mean_residual", s.mean_residual.len()),
            ("all_residual", s.all_residual.len()),
        ] {
            if got != n {
                return bad(format!("{what} has {got} entries, this law needs {n}"));
            }
        }
        if s.u
            .iter()
            .chain(&s.mean_residual)
            .chain(&s.all_residual)
            .any(|v| !v.is_finite())
            || !(s.s_yy.is_finite() && s.w2.is_finite())
        {
            return bad("the state must be finite".into());
        }
        if s.held.iter().any(|h| !(-1..=1).contains(h)) {
            return bad("held must be -1, 0 or 1 per sample".into());
        }
        if s.s_yy < 0.0 || s.w2 < 0.0 {
            return bad("sums of squares must be >= 0".into());
        }
        if s.clock > s.last_iteration {
            return bad(format!(
                "{} trials on the clock but only {} learned",
                s.clock, s.last_iteration
            ));
        }
        if task_from > s.clock {
            return bad(format!(
                "the task began at clock {task_from} but the clock is at {}",
                s.clock
            ));
        }
        self.models[0].check(&s.from_rest)?;
        self.models[1].check(&s.steady)?;
        self.last_iteration = s.last_iteration;
        self.u = s.u;
        self.clock = s.clock;
        self.task_from = task_from;
        self.s_yy = s.s_yy;
        self.mean_residual = s.mean_residual;
        self.w2 = s.w2;
        self.all_residual = s.all_residual;
        self.held = s.held;
        self.active = usize::from(s.periodic);
        let [rest, steady] = &mut self.models;
        rest.restore(s.from_rest);
        steady.restore(s.steady);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::law::grammar::preset;
    use crate::plant::TransferFunction;
    use ilc_proto::Schedule;
    use std::f64::consts::PI;

    /// From rest through g = [0, 0.6, 0.25, −0.1] times `scale`: a delay and two zeros inside
    /// the unit circle (0.25, −0.667), so y[1…] can follow r exactly and only e[0] = r[0] is
    /// left: the least-squares optimum has RMS |r[0]|/√N.
    fn fir(u: &[f64], scale: f64) -> Vec<f64> {
        let g =
            TransferFunction::from_polynomials(&[0.6, 0.25, -0.1], &[1.0, 0.0, 0.0, 0.0]).unwrap();
        let mut y = vec![0.0; u.len()];
        g.simulate(u, &mut y);
        y.iter_mut().for_each(|v| *v *= scale);
        y
    }

    fn spec(schedule: Schedule, regularisation: f64) -> LiftedSpec {
        let LawSpec::Lifted(mut s) = preset("ag-lifted").unwrap() else {
            unreachable!("ag-lifted is a lifted law")
        };
        s.gain.schedule = schedule;
        s.taps = 8;
        s.regularisation = regularisation;
        s
    }

    fn sweep(n: usize) -> Vec<f64> {
        crate::reference::chirp(1.0, 0.0, 500.0, n, 1e-3)
    }

    fn rms_off(r: &[f64], y: &[f64]) -> f64 {
        rms_error(r, y)
    }

    /// Seeded noise from the crate's plant noise.
    fn noisy(y: &mut [f64], trial: u64, std: f64) {
        crate::plant::OutputNoise::new(std, 3).add(trial, y);
    }

    /// The saved state and the clock the law began its task at.
    fn saved(law: &dyn Law) -> (State, u64) {
        state::decode(&law.save_state().unwrap()[1..]).unwrap()
    }

    /// The saved state of a law that has not begun a new task.
    fn state_of(law: &dyn Law) -> State {
        let (state, task_from) = saved(law);
        assert_eq!(task_from, 0);
        state
    }

    fn run(law: &mut dyn Law, r: &[f64], from: u64, to: u64, std: f64) -> Vec<f64> {
        let mut u = r.to_vec();
        let mut next = vec![0.0; r.len()];
        let (state, _) = saved(law);
        if state.last_iteration > 0 {
            u = state.u;
        }
        for i in from..=to {
            let mut y = fir(&u, 1.0);
            noisy(&mut y, i, std);
            law.step(&y, i, &mut next).unwrap();
            std::mem::swap(&mut u, &mut next);
        }
        u
    }

    /// Found by fuzzing `CreateAxis`: L = 2000 on a 2000-sample chirp asked for a 32 MB Φ,
    /// and L = 2^20 on a 2^20-sample one would have asked for 8 TB and aborted the server.
    #[test]
    fn taps_beyond_the_limit_are_refused_before_anything_is_allocated() {
        let r = sweep(2 * MAX_TAPS as usize);
        let mut s = spec(Schedule::Harmonic, 1e-3);
        for taps in [0, MAX_TAPS + 1, 2000, u32::MAX] {
            s.taps = taps;
            let err = LiftedLaw::new(&s, &r).err().expect("refused");
            assert!(
                matches!(&err, Error::InvalidLaw(m) if m.contains(&format!("got {taps}"))
                    && m.contains("1..=1024")),
                "{err}"
            );
        }
        s.taps = MAX_TAPS;
        let law = LiftedLaw::new(&s, &r).unwrap();
        assert_eq!(law.impulse_response().len(), MAX_TAPS as usize);
    }

    #[test]
    fn noise_free_one_step_with_the_true_model_reaches_the_least_squares_optimum() {
        let n = 256;
        let r = sweep(n);
        let mut law = LiftedLaw::new(&spec(Schedule::Constant { c: 1.0 }, 1e-10), &r).unwrap();
        let mut u = vec![0.0; n];
        law.step(&fir(&r, 1.0), 1, &mut u).unwrap();
        // One noise-free trial of an FIR plant of ≤ L taps identifies it exactly.
        let g = law.impulse_response();
        for (got, want) in g.iter().zip([0.0, 0.6, 0.25, -0.1, 0.0, 0.0, 0.0, 0.0]) {
            assert!((got - want).abs() < 1e-9, "ĝ = {g:?}");
        }
        assert!(law.noise_std().unwrap() < 1e-6);
        let optimum = r[0].abs() / (n as f64).sqrt();
        let after = rms_off(&r, &fir(&u, 1.0));
        assert!(rms_off(&r, &fir(&r, 1.0)) > 10.0 * optimum);
        assert!(
            (after - optimum).abs() < 1e-4 * optimum,
            "{after} vs {optimum}"
        );
    }

    /// G(e^{jω_k}) of [`crate::law::testing::circular_plant`].
    fn circular_response(k: usize, n: usize) -> Complex64 {
        [0.0, 0.6, 0.25, -0.1]
            .iter()
            .enumerate()
            .map(|(d, g)| Complex64::from_polar(*g, -2.0 * PI * (k * d) as f64 / n as f64))
            .sum()
    }

    fn response(bin: &FrfBin) -> Complex64 {
        let (re, im) = bin.response.expect("every bin has a response");
        Complex64::new(re, im)
    }

    #[test]
    fn its_plant_estimate_is_the_fir_plants_response_and_none_before_a_trial() {
        let n = 256;
        let r = sweep(n);
        let mut law = LiftedLaw::new(&spec(Schedule::Constant { c: 1.0 }, 1e-10), &r).unwrap();
        assert_eq!(law.plant_estimate(), None);
        let mut u = vec![0.0; n];
        law.step(&crate::law::testing::circular_plant(&r), 1, &mut u)
            .unwrap();
        let est = law.plant_estimate().unwrap();
        assert_eq!((est.trials, est.bins.len()), (1.0, n / 2 + 1));
        for (k, bin) in est.bins.iter().enumerate() {
            let off = (response(bin) - circular_response(k, n)).norm();
            assert!(off < 1e-9, "bin {k}: off by {off}");
            assert!(bin.variance < 1e-12, "bin {k}: variance {}", bin.variance);
        }
    }

    /// Var Ĝ(k) is what |Ĝ(k) − G(k)|² turns out to be: their ratio, averaged over the bins,
    /// is 1 for a calibrated variance.
    #[test]
    fn its_plant_estimates_variance_is_the_error_it_has() {
        let n = 512;
        let r = sweep(n);
        let mut law = LiftedLaw::new(&spec(Schedule::Constant { c: 0.5 }, 1e-3), &r).unwrap();
        let mut u = r.clone();
        let mut next = vec![0.0; n];
        for i in 1..=30 {
            let mut y = crate::law::testing::circular_plant(&u);
            noisy(&mut y, i, 0.05);
            law.step(&y, i, &mut next).unwrap();
            std::mem::swap(&mut u, &mut next);
        }
        let est = law.plant_estimate().unwrap();
        let bins = 1..n / 2;
        let ratio = bins
            .clone()
            .map(|k| {
                (response(&est.bins[k]) - circular_response(k, n)).norm_sqr() / est.bins[k].variance
            })
            .sum::<f64>()
            / bins.len() as f64;
        assert!((0.5..2.0).contains(&ratio), "mean |Ĝ − G|²/Var Ĝ = {ratio}");
    }

    #[test]
    fn on_periodic_trials_it_takes_the_periodic_model_and_tracks_after_one_step() {
        let n = 256;
        let r = sweep(n);
        let mut law = LiftedLaw::new(&spec(Schedule::Constant { c: 1.0 }, 1e-10), &r).unwrap();
        let mut u = vec![0.0; n];
        law.step(&crate::law::testing::circular_plant(&r), 1, &mut u)
            .unwrap();
        assert!(law.is_periodic());
        assert!((law.impulse_response()[1] - 0.6).abs() < 1e-9);
        // A circulant G with no zero on the unit circle is invertible: e = 0 after one step.
        let after = rms_off(&r, &crate::law::testing::circular_plant(&u));
        assert!(after < 1e-5, "{after}");
        // And from rest it takes the other model.
        let mut rest = LiftedLaw::new(&spec(Schedule::Constant { c: 1.0 }, 1e-10), &r).unwrap();
        rest.step(&fir(&r, 1.0), 1, &mut u).unwrap();
        assert!(!rest.is_periodic());
    }

    #[test]
    fn the_noise_estimate_is_the_output_noise() {
        let n = 512;
        let r = sweep(n);
        let mut law = LiftedLaw::new(&spec(Schedule::Harmonic, 1e-3), &r).unwrap();
        run(&mut law, &r, 1, 20, 0.1);
        let s = law.noise_std().unwrap();
        assert!((s / 0.1 - 1.0).abs() < 0.03, "σ̂ = {s}");
    }

    #[test]
    fn a_restarted_clock_gives_rho_one_and_a_fresh_estimate() {
        let n = 256;
        let r = sweep(n);
        let mut law = LiftedLaw::new(&spec(Schedule::Harmonic, 1e-10), &r).unwrap();
        let u = run(&mut law, &r, 1, 6, 0.0);
        // The plant's gain halves; the law is told and restarts.
        law.restart();
        assert_eq!(law.noise_std(), None);
        let mut next = vec![0.0; n];
        law.step(&fir(&u, 0.5), 7, &mut next).unwrap();
        // Trial 7 is learned like a first trial: ĝ = g/2 from it alone, and ρ = 1 lands on
        // the new plant's optimum in one step (ρ = 1/7 would not).
        assert!((law.impulse_response()[1] - 0.3).abs() < 1e-9);
        let optimum = r[0].abs() / (n as f64).sqrt();
        let after = rms_off(&r, &fir(&next, 0.5));
        assert!(
            (after - optimum).abs() < 1e-4 * optimum,
            "{after} vs {optimum}"
        );
        let s = state_of(&law);
        assert_eq!((s.clock, s.last_iteration), (1, 7));
    }

    #[test]
    fn a_restored_law_continues_exactly_like_an_uninterrupted_one() {
        let n = 300;
        let r = sweep(n);
        let spec = LawSpec::Lifted(spec(Schedule::Harmonic, 1e-3));
        let mut whole = super::super::build(&spec, &r).unwrap();
        let end = run(whole.as_mut(), &r, 1, 30, 0.2);
        let mut first = super::super::build(&spec, &r).unwrap();
        run(first.as_mut(), &r, 1, 11, 0.2);
        let stored = first.save_state().unwrap();
        let mut resumed = super::super::build(&spec, &r).unwrap();
        resumed.restore_state(&stored).unwrap();
        let resumed_end = run(resumed.as_mut(), &r, 12, 30, 0.2);
        assert_eq!(resumed_end, end);
        assert_eq!(resumed.save_state().unwrap(), whole.save_state().unwrap());
    }

    #[test]
    fn state_saved_before_the_residual_means_still_restores() {
        let n = 128;
        let r = sweep(n);
        let mut law = LiftedLaw::new(&spec(Schedule::Harmonic, 1e-3), &r).unwrap();
        run(&mut law, &r, 1, 5, 0.1);
        let s = state_of(&law);
        assert!(s.mean_residual.iter().any(|v| *v != 0.0) && s.w2 > 0.0);
        let old = StateV1 {
            last_iteration: s.last_iteration,
            u: s.u.clone(),
            clock: s.clock,
            s_yy: s.s_yy,
            held: s.held.clone(),
            periodic: s.periodic,
            from_rest: s.from_rest.clone(),
            steady: s.steady.clone(),
        };
        let mut resumed = LiftedLaw::new(&spec(Schedule::Harmonic, 1e-3), &r).unwrap();
        let unversioned = ilc_proto::codec::encode_value(&old).unwrap();
        resumed
            .restore_state(&upgrade_unversioned(&unversioned).unwrap())
            .unwrap();
        let back = state_of(&resumed);
        assert_eq!(back, State::from(old));
        assert_eq!((back.u, back.from_rest), (s.u, s.from_rest));
        assert!(back.mean_residual.iter().all(|v| *v == 0.0) && back.w2 == 0.0);
        run(&mut resumed, &r, 6, 8, 0.1);
    }

    #[test]
    fn a_state_saved_before_layout_bytes_restores_to_the_same_law() {
        let n = 128;
        let r = sweep(n);
        let other = crate::reference::chirp(0.5, 0.0, 200.0, n, 1e-3);
        let spec = spec(Schedule::Harmonic, 1e-3);
        for new_task in [false, true] {
            let mut a = LiftedLaw::new(&spec, &r).unwrap();
            run(&mut a, &r, 1, 5, 0.1);
            if new_task {
                let mut u = vec![0.0; n];
                a.switch_task(&other, None, &mut u).unwrap();
                a.set_input(&u).unwrap();
            }
            let bytes = a.save_state().unwrap();
            let (s, task_from) = saved(&a);
            assert_eq!(task_from, if new_task { 5 } else { 0 });
            // What the code before layout bytes saved: the clock only once a task had begun.
            let old = if new_task {
                ilc_proto::codec::encode_value(&(&s, task_from)).unwrap()
            } else {
                ilc_proto::codec::encode_value(&s).unwrap()
            };
            let mut b = LiftedLaw::new(&spec, &r).unwrap();
            if new_task {
                b.switch_task(&other, None, &mut vec![0.0; n]).unwrap();
            }
            b.restore_state(&upgrade_unversioned(&old).unwrap())
                .unwrap();
            assert_eq!(b.save_state().unwrap(), bytes);
            let reference = if new_task { &other } else { &r };
            assert_eq!(
                run(&mut b, reference, 6, 9, 0.1),
                run(&mut a, reference, 6, 9, 0.1)
            );
            assert_eq!(b.save_state().unwrap(), a.save_state().unwrap());
        }
    }

    #[test]
    fn an_unknown_layout_byte_is_refused_naming_it_and_changes_nothing() {
        let r = sweep(64);
        let mut law = LiftedLaw::new(&spec(Schedule::Harmonic, 1e-3), &r).unwrap();
        run(&mut law, &r, 1, 3, 0.1);
        state::tests::refuses_unknown_layouts(&mut law, LAYOUT);
    }

    #[test]
    fn bad_trials_and_bad_state_are_refused_and_change_nothing() {
        let n = 64;
        let r = sweep(n);
        let mut law = LiftedLaw::new(&spec(Schedule::Harmonic, 1e-3), &r).unwrap();
        run(&mut law, &r, 1, 3, 0.1);
        let before = law.save_state().unwrap();
        let mut nan = r.clone();
        nan[3] = f64::NAN;
        let mut next = vec![7.0; n];
        for (y, i) in [(&r, 3), (&r, 0), (&nan, 4)] {
            assert!(law.step(y, i, &mut next).is_err());
            assert!(law.step(&y[1..], 9, &mut next).is_err());
            assert!(law.set_input(&nan).is_err());
            assert_eq!(law.save_state().unwrap(), before);
            assert!(next.iter().all(|v| *v == 7.0));
        }
        let good = state_of(&law);
        let with = |edit: &dyn Fn(&mut State)| {
            let mut s = good.clone();
            edit(&mut s);
            state::encode(LAYOUT, &(s, 0u64)).unwrap()
        };
        for bytes in [
            with(&|s| s.from_rest.phi.truncate(3)),
            with(&|s| s.steady.g[0] = f64::NAN),
            with(&|s| s.s_yy = -1.0),
            with(&|s| s.clock = 9),
            with(&|s| s.held[2] = 2),
            with(&|s| {
                s.u.pop();
            }),
        ] {
            assert!(matches!(law.restore_state(&bytes), Err(Error::LawState(_))));
            assert_eq!(law.save_state().unwrap(), before);
        }
        let frf = super::super::build(&preset("ag-frf").unwrap(), &r).unwrap();
        assert!(law.restore_state(&frf.save_state().unwrap()).is_err());
        assert_eq!(law.save_state().unwrap(), before);
    }

    #[test]
    fn shrinking_keeps_what_stands_out_of_the_noise() {
        assert_eq!(shrink_factor(40.0, 2.0), 0.95);
        assert_eq!(shrink_factor(4.0, 2.0), 0.5);
        assert_eq!(shrink_factor(1.5, 2.0), 0.0);
        assert_eq!(shrink_factor(1.5, 0.0), 1.0);
        // A bin of complex Gaussian noise of power σ² shrunk against v = c·σ² keeps
        // (1 − c)·e^{−c} + c²·E₁(c) of its power on average: 0.0603 for c = 2, 0.0179 for
        // the law's c = 3 (E₁(2) = 0.0489005, E₁(3) = 0.0130484).
        let mut noise = vec![0.0; 400_000];
        crate::plant::OutputNoise::new(1.0, 11).add(1, &mut noise);
        let power: f64 = noise.iter().map(|x| x * x).sum::<f64>() / noise.len() as f64;
        for (c, e1) in [
            (2.0, 0.048_900_510_708_061_1),
            (RESIDUAL_SHRINK, 0.013_048_381_094_197),
        ] {
            let kept = noise
                .chunks(2)
                .map(|b| {
                    let p = b[0] * b[0] + b[1] * b[1];
                    shrink_factor(p, c * 2.0 * power).powi(2) * p
                })
                .sum::<f64>()
                / (noise.len() as f64 * power);
            let want = (1.0 - c) * (-c).exp() + c * c * e1;
            assert!(
                (kept - want).abs() < 0.1 * want,
                "c = {c}: kept {kept}, want {want}"
            );
        }
    }

    /// With ρ_i = 1/i the measured error's noise, averaged into u, would leave A²/i in every
    /// direction u learns: here noise-free RMS² ≈ optimum² + A²/i, 1.8 times the optimum over
    /// trials 201–250. The residual's shrinkage keeps u within 20% of it (1.07).
    #[test]
    fn under_heavy_noise_the_input_keeps_little_of_it() {
        let n = 512;
        let r = sweep(n);
        let mut law = LiftedLaw::new(&spec(Schedule::Harmonic, 1e-3), &r).unwrap();
        let optimum = r[0].abs() / (n as f64).sqrt();
        let mut sum = 0.0;
        let mut u = run(&mut law, &r, 1, 200, 1.0);
        for i in 201..=250 {
            sum += rms_off(&r, &fir(&u, 1.0));
            u = run(&mut law, &r, i, i, 1.0);
        }
        let mean = sum / 50.0;
        assert!(mean < 1.2 * optimum, "{mean} vs {optimum}");
    }

    /// A disturbance that repeats every trial, 0.3 RMS over all bins, under noise of 0.5: one
    /// trial's residual bins hold 0.36 of the noise's power, below the 3 that one trial's
    /// shrinkage asks, so only the residuals' means show it. Learned, the input cancels it:
    /// the optimum is then |r[0] − d[0]|/√N. Here 1.35 times that; without the means most of
    /// the disturbance stays (4.4 times, measured with c = 2 for one trial).
    #[test]
    fn a_repeating_disturbance_below_one_trials_noise_is_still_learned() {
        let n = 512;
        let r = sweep(n);
        let mut d = vec![0.0; n];
        crate::plant::OutputNoise::new(0.3, 5).add(0, &mut d);
        let mut s = spec(Schedule::Harmonic, 1e-3);
        s.gain.floor = 0.01;
        let mut law = LiftedLaw::new(&s, &r).unwrap();
        let optimum = (r[0] - d[0]).abs() / (n as f64).sqrt();
        let mut u = r.clone();
        let mut next = vec![0.0; n];
        let mut sum = 0.0;
        for i in 1..=300 {
            let mut y = fir(&u, 1.0);
            y.iter_mut().zip(&d).for_each(|(y, d)| *y += d);
            if i > 250 {
                sum += rms_off(&r, &y);
            }
            noisy(&mut y, i, 0.5);
            law.step(&y, i, &mut next).unwrap();
            std::mem::swap(&mut u, &mut next);
        }
        let mean = sum / 50.0;
        assert!(mean < 2.0 * optimum, "{mean} vs {optimum}");
    }

    #[test]
    fn fast_lengths_have_only_small_factors() {
        assert_eq!(fast_len(2128), 2160);
        assert_eq!(fast_len(7), 8);
        assert_eq!(fast_len(1), 1);
    }
}
