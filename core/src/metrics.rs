//! Figures of merit: E_rms of one trial, the M-RMS stage means (eq. 20) of a run, and their
//! mean and spread over seeds.

use ilc_proto::StageBounds;

use crate::trial_loop::Run;

/// RMS over a trial of r − y: the E_rms every layer reports (law, server, offline runs).
pub fn rms_error(r: &[f64], y: &[f64]) -> f64 {
    let sq: f64 = r.iter().zip(y).map(|(r, y)| (r - y) * (r - y)).sum();
    (sq / r.len() as f64).sqrt()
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
    pub fn of(run: &Run, stages: &StageBounds) -> Self {
        Mrms {
            e1: stage_mean(&run.e_rms, stages.e1),
            e2: stage_mean(&run.e_rms, stages.e2),
            e3: stage_mean(&run.e_rms, stages.e3),
            e3_noise_free: stage_mean(&run.e_rms_noise_free, stages.e3),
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
    fn stage_means_use_inclusive_one_based_ranges() {
        let e: Vec<f64> = (1..=10).map(f64::from).collect();
        assert_eq!(stage_mean(&e, (1, 2)), 1.5);
        assert_eq!(stage_mean(&e, (3, 10)), 6.5);
        assert_eq!(stage_mean(&e, (10, 10)), 10.0);
        let run = Run {
            e_rms: e.clone(),
            e_rms_noise_free: e.iter().map(|v| v / 10.0).collect(),
            gains: None,
            clamps: Default::default(),
            restarts: Vec::new(),
        };
        let stages = StageBounds {
            e1: (1, 2),
            e2: (3, 4),
            e3: (5, 10),
        };
        let m = Mrms::of(&run, &stages);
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
