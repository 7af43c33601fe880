//! Discrete-time LTI plants G(z) = B(z)/A(z) and their simulation.
//!
//! A trial from rest is one pass of the filter ([`TransferFunction::simulate`]). A periodic
//! trial ([`PeriodicSolver`]) is the exact steady state for an input repeating with period N:
//! the output of the period whose filter state at its start equals the state at its end.

pub mod noise;
pub mod sim;

pub use noise::OutputNoise;
pub use sim::{SimulatedPlant, Trial, TrialMode};

use rustfft::num_complex::Complex64;
use serde::{Deserialize, Serialize};

use crate::Error;

/// G(z) = B(z)/A(z) held as coefficients of z^{-k}: b[0] + b[1]z^{-1} + …, a[0] = 1.
#[derive(Debug, Clone, PartialEq)]
pub struct TransferFunction {
    b: Vec<f64>,
    a: Vec<f64>,
}

/// How a plant is written in configuration files.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case")]
pub enum PlantSpec {
    /// The paper's linear-motor model, eq. 19.
    LinearMotor,
    /// Polynomials in z, highest power first: G(z) = (num[0]z^m + …)/(den[0]z^n + …), m ≤ n.
    Polynomials { num: Vec<f64>, den: Vec<f64> },
    /// Zeros and poles as [re, im] pairs (complex ones in conjugate pairs) and a gain.
    Zpk {
        zeros: Vec<[f64; 2]>,
        poles: Vec<[f64; 2]>,
        gain: f64,
    },
}

impl PlantSpec {
    pub fn build(&self) -> Result<TransferFunction, Error> {
        match self {
            PlantSpec::LinearMotor => Ok(TransferFunction::linear_motor()),
            PlantSpec::Polynomials { num, den } => TransferFunction::from_polynomials(num, den),
            PlantSpec::Zpk { zeros, poles, gain } => {
                let c = |v: &Vec<[f64; 2]>| -> Vec<Complex64> {
                    v.iter().map(|p| Complex64::new(p[0], p[1])).collect()
                };
                TransferFunction::from_zpk(&c(zeros), &c(poles), *gain)
            }
        }
    }
}

impl TransferFunction {
    /// From polynomials in z, highest power first. A numerator of lower degree is a delay.
    pub fn from_polynomials(num: &[f64], den: &[f64]) -> Result<Self, Error> {
        let num = strip_leading_zeros(num);
        let den = strip_leading_zeros(den);
        if den.is_empty() {
            return Err(Error::Plant("the denominator is zero".into()));
        }
        if num.len() > den.len() {
            return Err(Error::Plant(format!(
                "G(z) is not causal: numerator degree {} exceeds denominator degree {}",
                num.len() - 1,
                den.len() - 1
            )));
        }
        if !num.iter().chain(den).all(|v| v.is_finite()) {
            return Err(Error::Plant("coefficients must be finite".into()));
        }
        // Dividing both by z^n turns powers of z into powers of z^{-1}; the numerator's
        // missing high powers become leading zeros (the delay).
        let lead = den[0];
        let mut b = vec![0.0; den.len() - num.len()];
        b.extend(num.iter().map(|v| v / lead));
        let a = den.iter().map(|v| v / lead).collect();
        Ok(TransferFunction { b, a })
    }

    /// From zeros, poles and gain: G(z) = k·Π(z − z_j)/Π(z − p_j).
    pub fn from_zpk(zeros: &[Complex64], poles: &[Complex64], gain: f64) -> Result<Self, Error> {
        let num: Vec<f64> = real_poly(zeros)?.iter().map(|c| c * gain).collect();
        Self::from_polynomials(&num, &real_poly(poles)?)
    }

    /// Eq. 19 of the paper: a fourth-order linear-motor model,
    /// G(z) = −0.02(z − 1.664)(z − 0.648)(z + 0.036) / ((z² − 1.804z + 0.835)(z² − 1.599z + 0.764)).
    pub fn linear_motor() -> Self {
        let num = poly_mul(&poly_mul(&[1.0, -1.664], &[1.0, -0.648]), &[1.0, 0.036]);
        let num: Vec<f64> = num.iter().map(|c| -0.02 * c).collect();
        let den = poly_mul(&[1.0, -1.804, 0.835], &[1.0, -1.599, 0.764]);
        Self::from_polynomials(&num, &den).expect("eq. 19 is a valid plant")
    }

    /// b, a as coefficients of z^{-k}.
    pub fn coefficients(&self) -> (&[f64], &[f64]) {
        (&self.b, &self.a)
    }

    /// G(e^{jω}).
    pub fn frequency_response(&self, omega: f64) -> Complex64 {
        let z_inv = Complex64::from_polar(1.0, -omega);
        let eval = |c: &[f64]| {
            c.iter()
                .rev()
                .fold(Complex64::default(), |acc, &v| acc * z_inv + v)
        };
        eval(&self.b) / eval(&self.a)
    }

    /// Output for input `u`, starting from rest (the transient trial mode).
    pub fn simulate(&self, u: &[f64], y: &mut [f64]) {
        let mut state = vec![0.0; self.state_len()];
        self.run(u, y, &mut state);
    }

    /// Whether every pole lies strictly inside the unit circle, by the Schur–Cohn step-down
    /// test: A(z) of degree m is stable iff its last coefficient k = a_m has |k| < 1 and the
    /// degree m − 1 polynomial (a_i − k·a_{m−i}) / (1 − k²) is stable. No roots are computed.
    pub fn is_stable(&self) -> bool {
        let mut a = self.a.clone();
        while a.len() > 1 {
            let m = a.len() - 1;
            let k = a[m];
            if k.abs() >= 1.0 || k.is_nan() {
                return false;
            }
            a = (0..m)
                .map(|i| (a[i] - k * a[m - i]) / (1.0 - k * k))
                .collect();
        }
        true
    }

    /// Slots in the TDF-II state; the last one is always zero, so the order is one less.
    fn state_len(&self) -> usize {
        self.a.len().max(self.b.len())
    }

    /// Transposed direct form II: `state` carries the filter memory between calls.
    fn run(&self, u: &[f64], y: &mut [f64], state: &mut [f64]) {
        let order = state.len();
        let b = |k: usize| self.b.get(k).copied().unwrap_or(0.0);
        let a = |k: usize| self.a.get(k).copied().unwrap_or(0.0);
        for (x, out) in u.iter().zip(y.iter_mut()) {
            let v = b(0) * x + state[0];
            for k in 1..order {
                let next = if k + 1 < order { state[k] } else { 0.0 };
                state[k - 1] = b(k) * x - a(k) * v + next;
            }
            *out = v;
        }
    }
}

/// The periodic steady state of one stable plant for inputs of period `n`, with what does not
/// depend on the input computed once: a trial then costs one filter pass from rest plus
/// order·n multiply-adds.
///
/// With x the TDF-II state (length = order) and x0 its value at the start of the period, the
/// response is linear in x0 (superposition):
///
/// - output: y = y_zs + Σ_j x0_j·H_j,
/// - end state: x(N) = x_zs(N) + M·x0,
///
/// where y_zs, x_zs(N) are the output and end state of one pass from rest over u, H_j is the
/// free (zero-input) response from the unit state e_j, and M = A^N, whose column j is the end
/// state of H_j. The state is periodic when x(N) = x0, that is (I − M)·x0 = x_zs(N). With
/// every pole inside the unit circle, M's eigenvalues p^N are too, so I − M is invertible and
/// that periodic state is the one every start converges to.
#[derive(Debug, Clone)]
pub struct PeriodicSolver {
    plant: TransferFunction,
    n: usize,
    /// H_0, H_1, …, n samples each, back to back.
    free_responses: Vec<f64>,
    /// (I − M)^{-1}, order × order, row-major.
    inverse: Vec<f64>,
}

impl PeriodicSolver {
    /// Precomputes the free responses and (I − A^n)^{-1} for trials of `n` samples. Refuses a
    /// plant with a pole on or outside the unit circle: it has no periodic steady state.
    pub fn new(plant: TransferFunction, n: usize) -> Result<Self, Error> {
        if n == 0 {
            return Err(Error::EmptyTrial);
        }
        // The conditioning of I − M alone cannot tell: a pole at 1.01 gives 1 − 1.01^N,
        // far from zero, and a periodic but repelling solution.
        if !plant.is_stable() {
            return Err(Error::NotStable);
        }
        let order = plant.state_len() - 1;
        let zeros = vec![0.0; n];
        let mut free_responses = vec![0.0; order * n];
        let mut i_minus_m = vec![0.0; order * order];
        for (j, h) in free_responses.chunks_exact_mut(n).enumerate() {
            let mut state = vec![0.0; order + 1];
            state[j] = 1.0;
            plant.run(&zeros, h, &mut state);
            for (i, x) in state[..order].iter().enumerate() {
                let identity = if i == j { 1.0 } else { 0.0 };
                i_minus_m[i * order + j] = identity - x;
            }
        }
        // Stable but singular to working precision: a pole within rounding of the circle.
        let inverse = invert(&i_minus_m, order).ok_or(Error::NotStable)?;
        Ok(PeriodicSolver {
            plant,
            n,
            free_responses,
            inverse,
        })
    }

    /// The trial length this solver was built for.
    pub fn trial_len(&self) -> usize {
        self.n
    }

    /// Output in periodic steady state for an input `u` of the trial length, repeating.
    pub fn simulate(&self, u: &[f64]) -> Result<Vec<f64>, Error> {
        if u.len() != self.n {
            return Err(Error::InputLength {
                expected: self.n,
                got: u.len(),
            });
        }
        let mut y = vec![0.0; self.n];
        let mut state = vec![0.0; self.plant.state_len()];
        self.plant.run(u, &mut y, &mut state);
        let x0 = self.periodic_state(&state);
        for (x, h) in x0.iter().zip(self.free_responses.chunks_exact(self.n)) {
            for (out, h) in y.iter_mut().zip(h) {
                *out += x * h;
            }
        }
        Ok(y)
    }

    /// x0 = (I − M)^{-1}·x_zs(N), from the end state of a pass from rest (its order entries).
    fn periodic_state(&self, end_from_rest: &[f64]) -> Vec<f64> {
        let order = self.plant.state_len() - 1;
        (0..order)
            .map(|i| {
                let row = &self.inverse[i * order..(i + 1) * order];
                row.iter().zip(end_from_rest).map(|(m, x)| m * x).sum()
            })
            .collect()
    }
}

/// Inverse of the n × n row-major matrix `m` by Gauss–Jordan elimination with partial
/// pivoting; `None` when a pivot vanishes against the matrix's scale (singular to working
/// precision).
fn invert(m: &[f64], n: usize) -> Option<Vec<f64>> {
    let scale = m.iter().fold(0.0, |acc: f64, v| acc.max(v.abs()));
    let w = 2 * n;
    let mut aug = vec![0.0; n * w];
    for i in 0..n {
        aug[i * w..i * w + n].copy_from_slice(&m[i * n..(i + 1) * n]);
        aug[i * w + n + i] = 1.0;
    }
    for col in 0..n {
        let pivot_row =
            (col..n).max_by(|&i, &j| aug[i * w + col].abs().total_cmp(&aug[j * w + col].abs()))?;
        let pivot = aug[pivot_row * w + col];
        if pivot.abs() <= f64::EPSILON * scale || pivot.is_nan() {
            return None;
        }
        for k in 0..w {
            aug.swap(col * w + k, pivot_row * w + k);
        }
        for k in 0..w {
            aug[col * w + k] /= pivot;
        }
        for i in (0..n).filter(|&i| i != col) {
            let f = aug[i * w + col];
            for k in 0..w {
                aug[i * w + k] -= f * aug[col * w + k];
            }
        }
    }
    Some(
        (0..n)
            .flat_map(|i| aug[i * w + n..(i + 1) * w].iter().copied())
            .collect(),
    )
}

fn strip_leading_zeros(p: &[f64]) -> &[f64] {
    let start = p.iter().position(|v| *v != 0.0).unwrap_or(p.len());
    &p[start..]
}

fn poly_mul(p: &[f64], q: &[f64]) -> Vec<f64> {
    let mut out = vec![0.0; p.len() + q.len() - 1];
    for (i, a) in p.iter().enumerate() {
        for (j, b) in q.iter().enumerate() {
            out[i + j] += a * b;
        }
    }
    out
}

/// Π(z − r_j) with real coefficients; complex roots must come in conjugate pairs.
fn real_poly(roots: &[Complex64]) -> Result<Vec<f64>, Error> {
    let mut p = vec![Complex64::new(1.0, 0.0)];
    for r in roots {
        let mut next = vec![Complex64::default(); p.len() + 1];
        for (i, c) in p.iter().enumerate() {
            next[i] += c;
            next[i + 1] -= c * r;
        }
        p = next;
    }
    let scale = p.iter().map(|c| c.norm()).fold(1.0, f64::max);
    if p.iter().any(|c| c.im.abs() > 1e-9 * scale) {
        return Err(Error::Plant(
            "complex zeros and poles must come in conjugate pairs".into(),
        ));
    }
    Ok(p.iter().map(|c| c.re).collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use rustfft::FftPlanner;

    fn test_input(n: usize) -> Vec<f64> {
        (0..n)
            .map(|t| (0.05 * t as f64).sin() + 0.3 * (0.71 * t as f64).cos())
            .collect()
    }

    #[test]
    fn eq19_has_one_step_delay_and_known_dc_gain() {
        let g = TransferFunction::linear_motor();
        let (b, a) = g.coefficients();
        assert_eq!(b[0], 0.0);
        assert_eq!(a.len(), 5);
        let dc = -0.02 * (1.0 - 1.664) * (1.0 - 0.648) * 1.036
            / ((1.0 - 1.804 + 0.835) * (1.0 - 1.599 + 0.764));
        let g0 = g.frequency_response(0.0);
        assert!((g0.re - dc).abs() < 1e-12 && g0.im.abs() < 1e-12, "{g0}");
    }

    #[test]
    fn impulse_response_matches_difference_equation() {
        // G(z) = 0.5 / (1 − 0.9 z^{-1}): h[t] = 0.5·0.9^t.
        let g = TransferFunction::from_polynomials(&[0.5, 0.0], &[1.0, -0.9]).unwrap();
        let mut u = vec![0.0; 20];
        u[0] = 1.0;
        let mut y = vec![0.0; 20];
        g.simulate(&u, &mut y);
        for (t, v) in y.iter().enumerate() {
            assert!((v - 0.5 * 0.9f64.powi(t as i32)).abs() < 1e-15);
        }
    }

    /// Y(k) = G(e^{jω_k})U(k), back in time: the periodic steady state by definition.
    fn dft_product(g: &TransferFunction, u: &[f64]) -> Vec<f64> {
        let n = u.len();
        let mut planner = FftPlanner::<f64>::new();
        let mut spec: Vec<Complex64> = u.iter().map(|v| Complex64::new(*v, 0.0)).collect();
        planner.plan_fft_forward(n).process(&mut spec);
        for (k, c) in spec.iter_mut().enumerate() {
            *c *= g.frequency_response(2.0 * std::f64::consts::PI * k as f64 / n as f64);
        }
        planner.plan_fft_inverse(n).process(&mut spec);
        spec.iter().map(|c| c.re / n as f64).collect()
    }

    fn max_abs_diff(x: &[f64], y: &[f64]) -> f64 {
        x.iter()
            .zip(y)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max)
    }

    fn max_abs(x: &[f64]) -> f64 {
        x.iter().map(|v| v.abs()).fold(0.0, f64::max)
    }

    #[test]
    fn periodic_simulation_equals_frequency_domain_product() {
        let g = TransferFunction::linear_motor();
        let n = 2000;
        let u = test_input(n);
        let y = PeriodicSolver::new(g.clone(), n)
            .unwrap()
            .simulate(&u)
            .unwrap();
        let expect = dft_product(&g, &u);
        for t in 0..n {
            assert!(
                (y[t] - expect[t]).abs() < 1e-12,
                "t={t}: {} vs {}",
                y[t],
                expect[t]
            );
        }
    }

    #[test]
    fn a_slow_pole_is_periodic_exactly_where_two_periods_from_rest_are_not() {
        // G(z) = 0.5 / (1 − 0.99 z^{-1}): 0.99^100 ≈ 0.37 of the start state survives a period.
        let g = TransferFunction::from_polynomials(&[0.5, 0.0], &[1.0, -0.99]).unwrap();
        let n = 100;
        let u = test_input(n);
        let expect = dft_product(&g, &u);
        let y = PeriodicSolver::new(g.clone(), n)
            .unwrap()
            .simulate(&u)
            .unwrap();
        let rel = max_abs_diff(&y, &expect) / max_abs(&expect);
        assert!(rel <= 1e-12, "relative error {rel:e}");

        // What the periodic mode used to do: two periods from rest, the second one kept.
        let twice: Vec<f64> = u.iter().chain(&u).copied().collect();
        let mut y_twice = vec![0.0; 2 * n];
        g.simulate(&twice, &mut y_twice);
        let old_error = max_abs_diff(&y_twice[n..], &expect);
        assert!(
            old_error > 0.1,
            "two periods from rest were off by only {old_error}"
        );
    }

    #[test]
    fn one_more_period_from_the_periodic_state_reproduces_output_and_state() {
        for (g, n) in [
            (TransferFunction::linear_motor(), 300),
            (
                TransferFunction::from_polynomials(&[0.5, 0.0], &[1.0, -0.99]).unwrap(),
                100,
            ),
        ] {
            let u = test_input(n);
            let solver = PeriodicSolver::new(g.clone(), n).unwrap();
            let y = solver.simulate(&u).unwrap();

            let mut state = vec![0.0; g.state_len()];
            g.run(&u, &mut vec![0.0; n], &mut state);
            let x0 = solver.periodic_state(&state);
            let mut state: Vec<f64> = x0.iter().copied().chain([0.0]).collect();
            let mut y_again = vec![0.0; n];
            g.run(&u, &mut y_again, &mut state);

            let scale = max_abs(&y);
            assert!(max_abs_diff(&y_again, &y) <= 1e-12 * scale);
            assert!(max_abs_diff(&state[..x0.len()], &x0) <= 1e-12 * max_abs(&x0));
            assert!(
                max_abs(&x0) > 1e-3,
                "a zero start state would make this trivial"
            );
        }
    }

    #[test]
    fn stability_is_every_pole_strictly_inside_the_unit_circle() {
        let den = |den: &[f64]| TransferFunction::from_polynomials(&[1.0], den).unwrap();
        let pair = |r: f64, theta: f64| den(&[1.0, -2.0 * r * theta.cos(), r * r]);
        assert!(TransferFunction::linear_motor().is_stable());
        assert!(den(&[1.0, -0.99]).is_stable());
        assert!(den(&[1.0, 0.0]).is_stable()); // a pure delay: pole at 0
        assert!(pair(0.999, 0.3).is_stable());
        assert!(!den(&[1.0, -1.01]).is_stable());
        assert!(!den(&[1.0, -1.0]).is_stable()); // integrator
        assert!(!den(&[1.0, 1.0]).is_stable()); // pole at −1
        assert!(!pair(1.0, 0.3).is_stable());
        assert!(!pair(1.001, 0.3).is_stable());
        // Stable factor times unstable one: the step-down must look past the first coefficient.
        assert!(!den(&poly_mul(&[1.0, -0.5], &[1.0, 0.1, -1.2])).is_stable());
    }

    #[test]
    fn periodic_solver_refuses_unstable_plants_and_wrong_lengths() {
        let integrator = TransferFunction::from_polynomials(&[1.0, 0.0], &[1.0, -1.0]).unwrap();
        assert!(matches!(
            PeriodicSolver::new(integrator, 100),
            Err(Error::NotStable)
        ));
        let g = TransferFunction::linear_motor();
        assert!(matches!(
            PeriodicSolver::new(g.clone(), 0),
            Err(Error::EmptyTrial)
        ));
        let solver = PeriodicSolver::new(g, 100).unwrap();
        assert!(matches!(
            solver.simulate(&[0.0; 99]),
            Err(Error::InputLength {
                expected: 100,
                got: 99
            })
        ));
    }

    #[test]
    fn zpk_and_polynomials_agree() {
        let zeros = [Complex64::new(0.5, 0.0)];
        let poles = [Complex64::new(0.6, 0.3), Complex64::new(0.6, -0.3)];
        let g = TransferFunction::from_zpk(&zeros, &poles, 2.0).unwrap();
        let h = TransferFunction::from_polynomials(&[2.0, -1.0], &[1.0, -1.2, 0.45]).unwrap();
        for w in [0.0, 0.3, 1.7, 3.1] {
            assert!((g.frequency_response(w) - h.frequency_response(w)).norm() < 1e-12);
        }
        let lonely = [Complex64::new(0.6, 0.3)];
        assert!(TransferFunction::from_zpk(&[], &lonely, 1.0).is_err());
    }

    #[test]
    fn improper_or_empty_plants_are_refused() {
        assert!(TransferFunction::from_polynomials(&[1.0, 0.0, 0.0], &[1.0, 0.5]).is_err());
        assert!(TransferFunction::from_polynomials(&[1.0], &[0.0]).is_err());
        assert!(TransferFunction::from_polynomials(&[f64::NAN], &[1.0]).is_err());
    }
}
