//! Real DFTs of one trial length, planned once and run on reused buffers.

use std::cell::RefCell;
use std::sync::{Arc, Mutex, OnceLock};

use realfft::{ComplexToReal, RealFftPlanner, RealToComplex};
use rustfft::num_complex::Complex64;

use crate::Error;

/// Forward and inverse real FFTs of length `n`.
///
/// The forward transform is unnormalised, X(k) = Σ x(t)·e^{−2πjkt/n}; the inverse divides
/// by `n`, so `inverse(forward(x)) == x`.
///
/// The plans are shared by the process and the working buffers by the thread (see
/// [`BUFFERS`]), so an axis's transforms cost it nothing between its trials.
pub struct Spectrum {
    n: usize,
    forward: Arc<dyn RealToComplex<f64>>,
    inverse: Arc<dyn ComplexToReal<f64>>,
    scratch_len: usize,
}

/// The transforms' working buffers: the forward transform consumes a copy of its input, so
/// does [`Spectrum::inverse_of`], and both need FFT scratch. A thread runs one transform at a time, so one set per thread serves
/// every axis it steps (a server with 1000 axes of 2000 samples held 32 MB of them, one set
/// per axis). They grow to the longest trial the thread has seen.
#[derive(Default)]
struct Buffers {
    time: Vec<f64>,
    spec: Vec<Complex64>,
    scratch: Vec<Complex64>,
}

thread_local! {
    static BUFFERS: RefCell<Buffers> = RefCell::new(Buffers::default());
}

impl Spectrum {
    /// Plans come from one planner shared by the whole process, so a server with many axes
    /// of the same length holds one plan (and its twiddle tables), not one per axis.
    pub fn new(n: usize) -> Self {
        static PLANNER: OnceLock<Mutex<RealFftPlanner<f64>>> = OnceLock::new();
        let planner = PLANNER.get_or_init(|| Mutex::new(RealFftPlanner::new()));
        // A poisoned planner is still a valid cache of plans.
        let mut planner = planner.lock().unwrap_or_else(|e| e.into_inner());
        Self::with_planner(n, &mut planner)
    }

    fn with_planner(n: usize, planner: &mut RealFftPlanner<f64>) -> Self {
        let forward = planner.plan_fft_forward(n);
        let inverse = planner.plan_fft_inverse(n);
        let scratch_len = forward.get_scratch_len().max(inverse.get_scratch_len());
        Spectrum {
            n,
            forward,
            inverse,
            scratch_len,
        }
    }

    /// Samples per trial.
    pub fn len(&self) -> usize {
        self.n
    }

    /// Always false: a spectrum has at least one sample.
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// Number of non-negative-frequency bins, n/2 + 1.
    pub fn bins(&self) -> usize {
        self.n / 2 + 1
    }

    /// X(k) for k = 0…n/2 of the real signal `x` into `out`.
    pub fn forward(&self, x: &[f64], out: &mut [Complex64]) -> Result<(), Error> {
        BUFFERS.with_borrow_mut(|b| {
            b.time.clear();
            b.time.extend_from_slice(x);
            let scratch = at_least(&mut b.scratch, self.scratch_len);
            self.forward
                .process_with_scratch(&mut b.time, out, scratch)
                .map_err(Error::Fft)
        })
    }

    /// The real signal whose half spectrum is `spec`, into `out`. `spec` is used as scratch
    /// and left undefined: the laws build it anew from u_i every trial, so no copy is kept.
    ///
    /// The imaginary parts of the DC bin and (for even n) the Nyquist bin are dropped: a real
    /// signal has none, and rounding in an update must not break Hermitian symmetry.
    pub fn inverse(&self, spec: &mut [Complex64], out: &mut [f64]) -> Result<(), Error> {
        spec[0].im = 0.0;
        if self.n.is_multiple_of(2) {
            let last = spec.len() - 1;
            spec[last].im = 0.0;
        }
        BUFFERS.with_borrow_mut(|b| {
            let scratch = at_least(&mut b.scratch, self.scratch_len);
            self.inverse
                .process_with_scratch(spec, out, scratch)
                .map_err(Error::Fft)
        })?;
        let scale = 1.0 / self.n as f64;
        out.iter_mut().for_each(|v| *v *= scale);
        Ok(())
    }

    /// [`Spectrum::inverse`] of `spec` left as it is: the transform consumes a copy in the
    /// thread's buffers.
    pub fn inverse_of(&self, spec: &[Complex64], out: &mut [f64]) -> Result<(), Error> {
        let mut copy = BUFFERS.with_borrow_mut(|b| std::mem::take(&mut b.spec));
        copy.clear();
        copy.extend_from_slice(spec);
        let result = self.inverse(&mut copy, out);
        BUFFERS.with_borrow_mut(|b| b.spec = copy);
        result
    }
}

/// The first `len` values of `buffer`, grown to hold them.
fn at_least(buffer: &mut Vec<Complex64>, len: usize) -> &mut [Complex64] {
    if buffer.len() < len {
        buffer.resize(len, Complex64::default());
    }
    &mut buffer[..len]
}

/// Weight of bin k in Parseval's sum over the half spectrum: 1 for DC and Nyquist, else 2.
pub fn bin_weight(k: usize, n: usize) -> f64 {
    if k == 0 || (n.is_multiple_of(2) && k == n / 2) {
        1.0
    } else {
        2.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn signal(n: usize) -> Vec<f64> {
        (0..n)
            .map(|t| (0.37 * t as f64).sin() + 0.5 * (t as f64 * 1.3).cos() + 0.1)
            .collect()
    }

    #[test]
    fn inverse_undoes_forward() {
        for n in [1, 2, 7, 2000, 2001] {
            let s = Spectrum::new(n);
            let x = signal(n);
            let mut spec = vec![Complex64::default(); s.bins()];
            let mut back = vec![0.0; n];
            s.forward(&x, &mut spec).unwrap();
            s.inverse(&mut spec, &mut back).unwrap();
            for (a, b) in x.iter().zip(&back) {
                assert!((a - b).abs() < 1e-12, "n={n}: {a} vs {b}");
            }
        }
    }

    #[test]
    fn dc_bin_is_the_sum_and_parseval_holds() {
        let n = 2000;
        let s = Spectrum::new(n);
        let x = signal(n);
        let mut spec = vec![Complex64::default(); s.bins()];
        s.forward(&x, &mut spec).unwrap();
        let sum: f64 = x.iter().sum();
        assert!((spec[0].re - sum).abs() < 1e-9);
        let energy_time: f64 = x.iter().map(|v| v * v).sum();
        let energy_freq: f64 = spec
            .iter()
            .enumerate()
            .map(|(k, c)| bin_weight(k, n) * c.norm_sqr())
            .sum::<f64>()
            / n as f64;
        assert!((energy_time - energy_freq).abs() < 1e-9 * energy_time);
    }

    #[test]
    fn a_pure_tone_lands_in_its_bin() {
        let n = 64;
        let s = Spectrum::new(n);
        let x: Vec<f64> = (0..n)
            .map(|t| (2.0 * std::f64::consts::PI * 5.0 * t as f64 / n as f64).cos())
            .collect();
        let mut spec = vec![Complex64::default(); s.bins()];
        s.forward(&x, &mut spec).unwrap();
        for (k, c) in spec.iter().enumerate() {
            let expect = if k == 5 { n as f64 / 2.0 } else { 0.0 };
            assert!(
                (c.re - expect).abs() < 1e-9 && c.im.abs() < 1e-9,
                "bin {k}: {c}"
            );
        }
    }
}
