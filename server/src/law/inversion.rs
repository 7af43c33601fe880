//! Model-free inversion: U_{i+1}(k) = U_i(k) + ρ_i(k)·(U_i(k)/Y_i(k))·E_i(k).
//!
//! MFIIC (ρ = 1), NLIIC (raised cosine in |Y|) and AG-MFIIC (ρ_i = 1/i) are this law with
//! three different gains.

use ilc_proto::LawSpec;

use super::bins::Bins;
use super::{Law, LawState, StepInfo};
use crate::Error;

pub struct InversionLaw {
    bins: Bins,
}

impl InversionLaw {
    pub fn new(spec: &LawSpec, reference: &[f64]) -> Result<Self, Error> {
        Ok(InversionLaw {
            bins: Bins::new(spec, reference)?,
        })
    }
}

impl Law for InversionLaw {
    fn name(&self) -> &str {
        &self.bins.name
    }

    fn len(&self) -> usize {
        self.bins.len()
    }

    fn step(
        &mut self,
        u: &[f64],
        y: &[f64],
        iteration: u64,
        u_next: &mut [f64],
    ) -> Result<StepInfo, Error> {
        super::bins::check_len("u_next", u_next, self.len())?;
        let e_rms = self.bins.load(u, y, iteration)?;
        let rho_i = self.bins.gain.at_iteration(iteration);
        let b = &mut self.bins;
        for k in 0..b.u.len() {
            if !b.active(k) {
                b.gains[k] = 0.0;
                continue;
            }
            let rho = rho_i * b.gain.bin_factor(b.y[k].norm_sqr());
            let e = b.error(k);
            let step = rho * b.u[k] * e / b.y[k];
            b.u[k] += step;
            b.gains[k] = rho;
        }
        self.bins.finish(iteration, e_rms, u_next)
    }

    fn bin_gains(&self) -> &[f64] {
        &self.bins.gains
    }

    fn state(&self) -> LawState {
        LawState::Stateless
    }

    fn restore(&mut self, state: &LawState) -> Result<(), Error> {
        match state {
            LawState::Stateless => Ok(()),
            _ => Err(Error::LawState(format!(
                "`{}` keeps no state between trials",
                self.bins.name
            ))),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::law::testing::{circular_plant, tone};

    fn rms(x: &[f64]) -> f64 {
        (x.iter().map(|v| v * v).sum::<f64>() / x.len() as f64).sqrt()
    }

    #[test]
    fn one_noise_free_step_tracks_exactly() {
        let n = 2000;
        let r = crate::reference::chirp(1.0, 0.0, 100.0, n, 1e-3);
        for spec in [LawSpec::mfiic(), LawSpec::ag_mfiic()] {
            let mut law = InversionLaw::new(&spec, &r).unwrap();
            let y1 = circular_plant(&r);
            let mut u2 = vec![0.0; n];
            let info = law.step(&r, &y1, 1, &mut u2).unwrap();
            assert!(info.e_rms > 0.1, "the first trial does not track yet");
            assert_eq!(info.gain.iteration_gain, 1.0);
            let y2 = circular_plant(&u2);
            let e2: Vec<f64> = r.iter().zip(&y2).map(|(a, b)| a - b).collect();
            assert!(rms(&e2) <= 1e-9, "{}: {}", spec.name, rms(&e2));
        }
    }

    #[test]
    fn bins_without_output_or_reference_are_left_as_they_were() {
        let n = 64;
        let r = tone(n, 5, 1.0);
        // u has content at bins 5 and 9; the reference has none at 9, and the measured
        // output has none at 5 — neither bin may change.
        let u: Vec<f64> = tone(n, 5, 0.7)
            .iter()
            .zip(tone(n, 9, 0.4))
            .map(|(a, b)| a + b)
            .collect();
        let y: Vec<f64> = tone(n, 9, 0.2)
            .iter()
            .zip(tone(n, 11, 0.3))
            .map(|(a, b)| a + b)
            .collect();
        let mut law = InversionLaw::new(&LawSpec::mfiic(), &r).unwrap();
        let mut next = vec![0.0; n];
        let info = law.step(&u, &y, 1, &mut next).unwrap();
        for (a, b) in u.iter().zip(&next) {
            assert!((a - b).abs() < 1e-12, "{a} vs {b}");
        }
        assert_eq!(info.gain.bins_updated, 0);
        assert!(law.bin_gains().iter().all(|g| *g == 0.0));
    }

    #[test]
    fn ag_mfiic_gain_falls_as_one_over_i_and_nliic_damps_weak_bins() {
        let n = 256;
        let r = crate::reference::chirp(1.0, 0.0, 20.0, n, 1e-3);
        let y = circular_plant(&r);
        let mut next = vec![0.0; n];
        let mut ag = InversionLaw::new(&LawSpec::ag_mfiic(), &r).unwrap();
        let info = ag.step(&r, &y, 4, &mut next).unwrap();
        assert_eq!(info.gain.iteration_gain, 0.25);
        assert_eq!(info.gain.max, 0.25);

        let eps = 1.0;
        let mut nl = InversionLaw::new(&LawSpec::nliic(eps), &r).unwrap();
        let info = nl.step(&r, &y, 4, &mut next).unwrap();
        assert_eq!(info.gain.iteration_gain, 1.0);
        assert!(
            info.gain.min < 0.5 && info.gain.max == 1.0,
            "{:?}",
            info.gain
        );
        let g = nl.bin_gains();
        let mut spectrum = super::super::spectrum::Spectrum::new(n);
        let mut yk = vec![Default::default(); spectrum.bins()];
        spectrum.forward(&y, &mut yk).unwrap();
        for (k, gk) in g.iter().enumerate() {
            if *gk > 0.0 {
                let expect = nl.bins.gain.bin_factor(yk[k].norm_sqr());
                assert!((gk - expect).abs() < 1e-15);
            }
        }
    }

    #[test]
    fn bad_trials_are_refused_and_change_nothing() {
        let n = 32;
        let r = tone(n, 3, 1.0);
        let mut law = InversionLaw::new(&LawSpec::mfiic(), &r).unwrap();
        let y = circular_plant(&r);
        let mut next = vec![7.0; n];
        let mut nan = y.clone();
        nan[4] = f64::NAN;
        let mut inf = r.clone();
        inf[0] = f64::INFINITY;
        let cases: Vec<(&[f64], &[f64], u64)> = vec![
            (&r, &nan, 1),
            (&inf, &y, 1),
            (&r[..31], &y, 1),
            (&r, &y[..5], 1),
            (&r, &y, 0),
        ];
        for (u, y, i) in cases {
            assert!(law.step(u, y, i, &mut next).is_err());
            assert!(next.iter().all(|v| *v == 7.0), "u_next was written");
        }
        let err = law.step(&r, &nan, 1, &mut next).unwrap_err().to_string();
        assert!(err.contains("y[4]") && err.contains("NaN"), "{err}");
        assert!(law.step(&r, &y, 1, &mut [0.0; 3]).is_err());
        assert!(law.step(&r, &y, 1, &mut next).is_ok());
    }
}
