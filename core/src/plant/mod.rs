//! Discrete-time LTI plants G(z) = B(z)/A(z) and their simulation.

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
        let mut state = vec![0.0; self.a.len().max(self.b.len())];
        self.run(u, y, &mut state);
    }

    /// Output in periodic steady state for an input that repeats with period `u.len()`:
    /// the input is run twice from rest and the second period kept.
    pub fn simulate_periodic(&self, u: &[f64], y: &mut [f64]) {
        let mut state = vec![0.0; self.a.len().max(self.b.len())];
        self.run(u, y, &mut state);
        self.run(u, y, &mut state);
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

    #[test]
    fn periodic_simulation_equals_frequency_domain_product() {
        let g = TransferFunction::linear_motor();
        let n = 2000;
        let u = test_input(n);
        let mut y = vec![0.0; n];
        g.simulate_periodic(&u, &mut y);

        let mut planner = FftPlanner::<f64>::new();
        let mut spec: Vec<Complex64> = u.iter().map(|v| Complex64::new(*v, 0.0)).collect();
        planner.plan_fft_forward(n).process(&mut spec);
        for (k, c) in spec.iter_mut().enumerate() {
            *c *= g.frequency_response(2.0 * std::f64::consts::PI * k as f64 / n as f64);
        }
        planner.plan_fft_inverse(n).process(&mut spec);
        for (t, c) in spec.iter().enumerate() {
            let expect = c.re / n as f64;
            assert!((y[t] - expect).abs() < 1e-9, "t={t}: {} vs {expect}", y[t]);
        }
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
