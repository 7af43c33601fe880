//! Figures of merit: E_rms of one trial, its error spectrum, the M-RMS stage means (eq. 20) of
//! a run, and their mean and spread over seeds.
//!
//! The error spectrum is single-sided and in amplitude: with E(k) = Σ_t e(t)·e^{−2πjkt/N} the
//! DFT of e = r − y, bin k at f_k = k/(N·T) has
//!
//! a_k = c_k·|E(k)|/N,  c_k = 1 at DC (and at N/2 for even N), 2 elsewhere,
//!
//! the amplitude of the cosine at f_k that would make the bin: e(t) = A·cos(2π f_k t·T + φ)
//! gives a_k = A and nothing elsewhere. Parseval then reads E_rms² = a_0² + Σ_{0<k<N/2} a_k²/2
//! (+ a_{N/2}² for even N), the powers A²/2 of the cosines, and white noise of standard
//! deviation σ puts the bins at an RMS of 2σ/√N.

use ilc_proto::StageBounds;

pub use crate::samples::rms_error;
use crate::samples::{check_finite, check_len};

/// The error spectrum of one trial (module docs): `(f_k in Hz, a_k)` for k = 0…N/2.
pub fn error_spectrum(
    r: &[f64],
    y: &[f64],
    sample_period: f64,
) -> Result<Vec<(f64, f64)>, crate::Error> {
    let n = r.len();
    check_len("y", y, n)?;
    if n == 0 || !(sample_period.is_finite() && sample_period > 0.0) {
        return Err(crate::Error::InvalidReference(format!(
            "an error spectrum needs samples and a sample period > 0 (got {n} samples, T = \
             {sample_period})"
        )));
    }
    let e: Vec<f64> = r.iter().zip(y).map(|(r, y)| r - y).collect();
    check_finite("e", &e)?;
    let spectrum = crate::law::spectrum::Spectrum::new(n);
    let mut bins = vec![rustfft::num_complex::Complex64::default(); spectrum.bins()];
    spectrum.forward(&e, &mut bins)?;
    let df = 1.0 / (n as f64 * sample_period);
    Ok(bins
        .iter()
        .enumerate()
        // c_k of the module docs is Parseval's bin weight.
        .map(|(k, x)| {
            let c = crate::law::spectrum::bin_weight(k, n);
            (k as f64 * df, c * x.norm() / n as f64)
        })
        .collect())
}

/// The stage means of one run, or their seed mean / spread.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Mrms {
    pub e1: f64,
    pub e2: f64,
    pub e3: f64,
    /// E3 of the noise-free error r − G·u.
    pub e3_noise_free: f64,
}

/// Mean of `e_rms` over trials `from..=to` (1-based). The range must lie in the run.
pub fn stage_mean(e_rms: &[f64], (from, to): (u64, u64)) -> f64 {
    let slice = &e_rms[(from - 1) as usize..to as usize];
    slice.iter().sum::<f64>() / slice.len() as f64
}

impl Mrms {
    /// The stage means of a run's measured and noise-free E_rms, trial by trial.
    pub fn of(e_rms: &[f64], e_rms_noise_free: &[f64], stages: &StageBounds) -> Self {
        Mrms {
            e1: stage_mean(e_rms, stages.e1),
            e2: stage_mean(e_rms, stages.e2),
            e3: stage_mean(e_rms, stages.e3),
            e3_noise_free: stage_mean(e_rms_noise_free, stages.e3),
        }
    }

    fn map2(a: Mrms, b: Mrms, f: impl Fn(f64, f64) -> f64) -> Mrms {
        Mrms {
            e1: f(a.e1, b.e1),
            e2: f(a.e2, b.e2),
            e3: f(a.e3, b.e3),
            e3_noise_free: f(a.e3_noise_free, b.e3_noise_free),
        }
    }
}

/// Mean and sample standard deviation (n − 1) over seeds; the deviation is 0 for one seed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Spread {
    pub mean: Mrms,
    pub std: Mrms,
    pub seeds: usize,
}

/// Seed mean and spread of `per_seed` (at least one).
pub fn across_seeds(per_seed: &[Mrms]) -> Spread {
    let n = per_seed.len() as f64;
    let sum = per_seed
        .iter()
        .fold(Mrms::default(), |acc, m| Mrms::map2(acc, *m, |a, b| a + b));
    let mean = Mrms::map2(sum, sum, |s, _| s / n);
    let std = if per_seed.len() < 2 {
        Mrms::default()
    } else {
        let sq = per_seed.iter().fold(Mrms::default(), |acc, m| {
            Mrms::map2(
                acc,
                Mrms::map2(*m, mean, |x, mu| (x - mu) * (x - mu)),
                |a, b| a + b,
            )
        });
        Mrms::map2(sq, sq, |s, _| (s / (n - 1.0)).sqrt())
    };
    Spread {
        mean,
        std,
        seeds: per_seed.len(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_cosine_error_is_its_amplitude_at_its_frequency_and_nothing_elsewhere() {
        // N = 64 at T = 1 ms: bin 5 is 5/(64·1e-3) = 78.125 Hz. e = 0.3 + 0.75·cos(2π·5t/N + 1).
        let n = 64;
        let r: Vec<f64> = (0..n)
            .map(|t| {
                let phase = 2.0 * std::f64::consts::PI * 5.0 * t as f64 / n as f64;
                0.3 + 0.75 * (phase + 1.0).cos()
            })
            .collect();
        let y = vec![0.0; n];
        let a = error_spectrum(&r, &y, 1e-3).unwrap();
        assert_eq!(a.len(), n / 2 + 1);
        assert_eq!(a[5].0, 78.125);
        assert!((a[0].1 - 0.3).abs() < 1e-12, "{:?}", a[0]);
        assert!((a[5].1 - 0.75).abs() < 1e-12, "{:?}", a[5]);
        for (k, &(_, ak)) in a.iter().enumerate().filter(|(k, _)| ![0, 5].contains(k)) {
            assert!(ak < 1e-12, "bin {k}: {ak}");
        }
        // The last bin is Nyquist, 500 Hz.
        assert_eq!(a[n / 2].0, 500.0);
    }

    #[test]
    fn the_spectrum_keeps_parsevals_sum_of_the_error() {
        let n = 50;
        let r: Vec<f64> = (0..n).map(|t| ((t * 37 % 11) as f64 - 5.0) * 0.1).collect();
        let y: Vec<f64> = (0..n).map(|t| ((t * 13 % 7) as f64) * 0.05).collect();
        let a = error_spectrum(&r, &y, 1e-3).unwrap();
        let last = a.len() - 1;
        let power: f64 = a
            .iter()
            .enumerate()
            .map(|(k, &(_, ak))| match k {
                0 => ak * ak,
                k if k == last && n % 2 == 0 => ak * ak,
                _ => ak * ak / 2.0,
            })
            .sum();
        let e_rms = rms_error(&r, &y);
        assert!(
            (power - e_rms * e_rms).abs() < 1e-12,
            "{power} vs {}",
            e_rms * e_rms
        );
    }

    #[test]
    fn a_spectrum_of_mismatched_or_empty_signals_is_refused() {
        assert!(error_spectrum(&[1.0, 2.0], &[1.0], 1e-3).is_err());
        assert!(error_spectrum(&[], &[], 1e-3).is_err());
        assert!(error_spectrum(&[1.0], &[0.0], 0.0).is_err());
    }

    #[test]
    fn stage_means_use_inclusive_one_based_ranges() {
        let e: Vec<f64> = (1..=10).map(f64::from).collect();
        assert_eq!(stage_mean(&e, (1, 2)), 1.5);
        assert_eq!(stage_mean(&e, (3, 10)), 6.5);
        assert_eq!(stage_mean(&e, (10, 10)), 10.0);
        let noise_free: Vec<f64> = e.iter().map(|v| v / 10.0).collect();
        let stages = StageBounds {
            e1: (1, 2),
            e2: (3, 4),
            e3: (5, 10),
        };
        let m = Mrms::of(&e, &noise_free, &stages);
        assert_eq!((m.e1, m.e2, m.e3), (1.5, 3.5, 7.5));
        assert!((m.e3_noise_free - 0.75).abs() < 1e-15);
    }

    #[test]
    fn spread_is_the_sample_standard_deviation() {
        let m = |e3| Mrms {
            e3,
            ..Mrms::default()
        };
        let s = across_seeds(&[m(1.0), m(2.0), m(3.0), m(4.0)]);
        assert_eq!(s.mean.e3, 2.5);
        assert!((s.std.e3 - (5.0f64 / 3.0).sqrt()).abs() < 1e-15);
        assert_eq!(s.seeds, 4);
        let one = across_seeds(&[m(0.7)]);
        assert_eq!((one.mean.e3, one.std.e3), (0.7, 0.0));
    }
}
