//! Model-free inversion: U_{i+1}(k) = U_i(k) + ρ_i(k)·(U_i(k)/Y_i(k))·E_i(k).
//!
//! MFIIC (ρ = 1), NLIIC (raised cosine in |Y|) and AG-MFIIC (ρ_i = 1/i) are this law with
//! three different gains. It carries U_i and the last trial learned from trial to trial
//! ([`BinsState`]), and the trial its schedule's clock restarted after ([`Law::restart`], 0
//! if it never was): ρ = schedule(i − that trial).

use ilc_proto::{GainSpec, InversionSpec, LawSpec};

use super::bins::{Bins, BinsState};
use super::params::LawParams;
use serde::{Deserialize, Serialize};

use super::state;
use super::{Law, StepInfo, TaskStart};
use crate::Error;

pub struct InversionLaw {
    bins: Bins,
    /// The last trial learned when the law was restarted; 0 if it never was.
    restarted_at: u64,
}

/// What [`InversionLaw`] carries across a restart, after its layout byte ([`LAYOUT`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct State {
    pub bins: BinsState,
    /// The last trial learned when the law was restarted; 0 if it never was.
    pub restarted_at: u64,
}

/// The layout [`Law::save_state`] writes: [`State`] (see `law/state.rs`).
pub const LAYOUT: u8 = 1;

/// An unversioned state (`law/state.rs`) in [`LAYOUT`]. It was a [`State`] if the law had been
/// restarted and a plain [`BinsState`] (the layout from before restarts) if not.
pub(super) fn upgrade_unversioned(bytes: &[u8]) -> Result<Vec<u8>, Error> {
    let stored = match state::decode::<State>(bytes) {
        Ok(s) => s,
        Err(_) => State {
            bins: state::decode(bytes)?,
            restarted_at: 0,
        },
    };
    state::encode(LAYOUT, &stored)
}

/// The resolver arm of the inversion family: everything but the gain is fixed.
pub(crate) fn resolve(name: String, gain: GainSpec, params: &LawParams) -> Result<LawSpec, Error> {
    if params.forgetting.is_some() {
        return Err(Error::InvalidLaw(format!(
            "law `{name}`: `forgetting` belongs to the frf family (ag-frf), not to inversion"
        )));
    }
    Ok(LawSpec::Inversion(InversionSpec { name, gain }))
}

impl InversionLaw {
    pub fn new(spec: &InversionSpec, reference: &[f64]) -> Result<Self, Error> {
        Ok(InversionLaw {
            bins: Bins::new(&spec.name, &spec.gain, reference)?,
            restarted_at: 0,
        })
    }
}

impl Law for InversionLaw {
    fn name(&self) -> &str {
        &self.bins.name
    }

    fn reference(&self) -> &[f64] {
        self.bins.reference()
    }

    fn step(&mut self, y: &[f64], iteration: u64, u_next: &mut [f64]) -> Result<StepInfo, Error> {
        let e_rms = self.bins.load(y, iteration, u_next)?;
        let rho_i = self.bins.gain.at_iteration(iteration - self.restarted_at);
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
        let resumed = self.bins.switch(reference, input, u_next)?;
        self.bins.input(u_next)?;
        if resumed {
            // The task's own input goes on at the gain the clock has reached.
            return Ok(TaskStart::Resumed);
        }
        // A new task starts at u = r, as a new axis: its gain starts at ρ_1 again, or a
        // decaying schedule would learn it at ρ ≈ 1/i of the trials before it.
        self.restarted_at = self.bins.last_iteration;
        Ok(TaskStart::Fresh {
            reason: format!(
                "`{}` keeps no model of the plant beyond one trial's spectra",
                self.bins.name
            ),
        })
    }

    fn bin_gains(&self) -> Option<&[f64]> {
        Some(&self.bins.gains)
    }

    fn restart(&mut self) {
        // U_i/Y_i holds nothing from earlier trials; only the clock restarts.
        self.restarted_at = self.bins.last_iteration;
    }

    fn save_state(&self) -> Result<Vec<u8>, Error> {
        state::encode(LAYOUT, &(self.bins.state_ref(), self.restarted_at))
    }

    fn restore_state(&mut self, bytes: &[u8]) -> Result<(), Error> {
        let stored: State = match state::split(bytes)? {
            (LAYOUT, body) => state::decode(body)?,
            (found, _) => return Err(state::unknown_layout(self.name(), found, LAYOUT)),
        };
        self.bins.check_state(&stored.bins)?;
        if stored.restarted_at > stored.bins.last_iteration {
            return Err(Error::LawState(format!(
                "restarted after trial {} but only {} learned",
                stored.restarted_at, stored.bins.last_iteration
            )));
        }
        self.bins.restore(&stored.bins);
        self.restarted_at = stored.restarted_at;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::law::grammar::{nliic, preset};
    use crate::law::testing::{circular_plant, tone};

    fn rms(x: &[f64]) -> f64 {
        (x.iter().map(|v| v * v).sum::<f64>() / x.len() as f64).sqrt()
    }

    /// Parts of U_i that are subnormal: NLIIC's damped bins decay geometrically towards 0 on
    /// long runs (to 1e-254 after 12,000 trials from rest on eq. 19, and 6 parts below
    /// f64::MIN_POSITIVE after 16,000), and arithmetic on subnormals costs some 100 times an
    /// ordinary operation on x86.
    fn subnormal_parts(law: &InversionLaw) -> usize {
        let parts = law.bins.u.iter().flat_map(|c| [c.re, c.im]);
        parts.filter(|v| v.is_subnormal()).count()
    }

    #[test]
    fn a_long_nliic_run_leaves_no_subnormal_part_in_its_input() {
        use crate::plant::{OutputNoise, SimulatedPlant, TransferFunction, TrialMode};
        let r = crate::reference::samples(&ilc_proto::ReferenceSpec::paper_chirp(100.0)).unwrap();
        let plant = SimulatedPlant::new(
            TransferFunction::linear_motor(),
            TrialMode::Transient,
            OutputNoise::new(0.1, 5),
            r.len(),
        )
        .unwrap();
        let mut law = law(&nliic(268.0), &r);
        let (mut u, mut next) = (r.clone(), vec![0.0; r.len()]);
        for i in 1..=16_000 {
            let y = plant.run(i, &u).unwrap().y;
            law.step(&y, i, &mut next).unwrap();
            std::mem::swap(&mut u, &mut next);
        }
        assert_eq!(subnormal_parts(&law), 0);
    }

    fn law(spec: &LawSpec, r: &[f64]) -> InversionLaw {
        let LawSpec::Inversion(spec) = spec else {
            panic!("not an inversion law: {spec:?}")
        };
        InversionLaw::new(spec, r).unwrap()
    }

    #[test]
    fn one_noise_free_step_tracks_exactly() {
        let n = 2000;
        let r = crate::reference::chirp(1.0, 0.0, 100.0, n, 1e-3);
        for spec in [preset("mfiic").unwrap(), preset("ag-mfiic").unwrap()] {
            let mut law = law(&spec, &r);
            let y1 = circular_plant(&r);
            let mut u2 = vec![0.0; n];
            let info = law.step(&y1, 1, &mut u2).unwrap();
            assert!(info.e_rms > 0.1, "the first trial does not track yet");
            assert_eq!(info.gain.unwrap().iteration_gain, 1.0);
            let y2 = circular_plant(&u2);
            let e2: Vec<f64> = r.iter().zip(&y2).map(|(a, b)| a - b).collect();
            assert!(rms(&e2) <= 1e-9, "{}: {}", spec.name(), rms(&e2));
        }
    }

    #[test]
    fn bins_without_output_or_reference_are_left_as_they_were() {
        let n = 64;
        // The reference has content at bins 5 and 7, the measured output only at 9 and 11:
        // no bin has both, so none may change and u_2 = u_1 = r.
        let r: Vec<f64> = tone(n, 5, 1.0)
            .iter()
            .zip(tone(n, 7, 0.5))
            .map(|(a, b)| a + b)
            .collect();
        let y: Vec<f64> = tone(n, 9, 0.2)
            .iter()
            .zip(tone(n, 11, 0.3))
            .map(|(a, b)| a + b)
            .collect();
        let mut law = law(&preset("mfiic").unwrap(), &r);
        let mut next = vec![0.0; n];
        let info = law.step(&y, 1, &mut next).unwrap();
        for (a, b) in r.iter().zip(&next) {
            assert!((a - b).abs() < 1e-12, "{a} vs {b}");
        }
        assert_eq!(info.gain.unwrap().bins_updated, 0);
        assert!(law.bin_gains().unwrap().iter().all(|g| *g == 0.0));
    }

    #[test]
    fn ag_mfiic_gain_falls_as_one_over_i_and_nliic_damps_weak_bins() {
        let n = 256;
        let r = crate::reference::chirp(1.0, 0.0, 20.0, n, 1e-3);
        let y = circular_plant(&r);
        let mut next = vec![0.0; n];
        let mut ag = law(&preset("ag-mfiic").unwrap(), &r);
        let gain = ag.step(&y, 4, &mut next).unwrap().gain.unwrap();
        assert_eq!(gain.iteration_gain, 0.25);
        assert_eq!(gain.max, 0.25);

        let mut nl = law(&nliic(1.0), &r);
        let gain = nl.step(&y, 4, &mut next).unwrap().gain.unwrap();
        assert_eq!(gain.iteration_gain, 1.0);
        assert!(gain.min < 0.5 && gain.max == 1.0, "{gain:?}");
        let g = nl.bin_gains().unwrap();
        let spectrum = super::super::spectrum::Spectrum::new(n);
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
        let mut law = law(&preset("mfiic").unwrap(), &r);
        let before = law.save_state().unwrap();
        let y = circular_plant(&r);
        let mut next = vec![7.0; n];
        let mut nan = y.clone();
        nan[4] = f64::NAN;
        let cases: Vec<(&[f64], u64)> = vec![(&nan, 1), (&y[..5], 1), (&y, 0)];
        for (y, i) in cases {
            assert!(law.step(y, i, &mut next).is_err());
            assert!(next.iter().all(|v| *v == 7.0), "u_next was written");
            assert_eq!(law.save_state().unwrap(), before);
        }
        let err = law.step(&nan, 1, &mut next).unwrap_err().to_string();
        assert!(err.contains("y[4]") && err.contains("NaN"), "{err}");
        assert!(law.step(&y, 1, &mut [0.0; 3]).is_err());
        assert_eq!(law.save_state().unwrap(), before);
        assert!(law.step(&y, 1, &mut next).is_ok());
        // Learning trial 1 again would apply its correction twice.
        let after = law.save_state().unwrap();
        let err = law.step(&y, 1, &mut next).unwrap_err();
        assert!(
            matches!(
                err,
                Error::AlreadyLearned {
                    iteration: 1,
                    last: 1
                }
            ),
            "{err}"
        );
        assert_eq!(law.save_state().unwrap(), after);
    }

    #[test]
    fn a_restored_law_continues_bit_for_bit() {
        let n = 128;
        let r = crate::reference::chirp(1.0, 0.0, 30.0, n, 1e-3);
        let spec = preset("ag-mfiic").unwrap();
        let mut a = law(&spec, &r);
        let mut u = r.clone();
        let mut next = vec![0.0; n];
        for i in 1..=3 {
            let y: Vec<f64> = circular_plant(&u).iter().map(|v| v * 0.9).collect();
            a.step(&y, i, &mut next).unwrap();
            std::mem::swap(&mut u, &mut next);
        }
        let mut b = law(&spec, &r);
        b.restore_state(&a.save_state().unwrap()).unwrap();
        let y = circular_plant(&u);
        let (mut na, mut nb) = (vec![0.0; n], vec![0.0; n]);
        assert_eq!(
            a.step(&y, 4, &mut na).unwrap(),
            b.step(&y, 4, &mut nb).unwrap()
        );
        assert_eq!(na, nb);
        assert_eq!(a.save_state().unwrap(), b.save_state().unwrap());
        // State of another length is refused and changes nothing.
        let mut short = law(&spec, &r[..64]);
        let fresh = short.save_state().unwrap();
        assert!(short.restore_state(&a.save_state().unwrap()).is_err());
        assert_eq!(short.save_state().unwrap(), fresh);
    }

    /// Learns trials `from..=to` on the circular plant at 0.9 of its gain, from input `u`.
    fn run(law: &mut InversionLaw, mut u: Vec<f64>, from: u64, to: u64) -> Vec<f64> {
        let mut next = vec![0.0; u.len()];
        for i in from..=to {
            let y: Vec<f64> = circular_plant(&u).iter().map(|v| v * 0.9).collect();
            law.step(&y, i, &mut next).unwrap();
            std::mem::swap(&mut u, &mut next);
        }
        u
    }

    #[test]
    fn a_state_saved_before_layout_bytes_restores_to_the_same_law() {
        let n = 128;
        let r = crate::reference::chirp(1.0, 0.0, 30.0, n, 1e-3);
        let spec = preset("ag-mfiic").unwrap();
        for restarted in [false, true] {
            let mut a = law(&spec, &r);
            let mut u = run(&mut a, r.clone(), 1, 3);
            if restarted {
                a.restart();
                u = run(&mut a, u, 4, 5);
            }
            let saved = a.save_state().unwrap();
            let stored: State = state::decode(&saved[1..]).unwrap();
            assert_eq!(stored.restarted_at, if restarted { 3 } else { 0 });
            // What the code before layout bytes saved: the plain BinsState until a restart.
            let old = if restarted {
                ilc_proto::codec::encode_value(&stored).unwrap()
            } else {
                ilc_proto::codec::encode_value(&stored.bins).unwrap()
            };
            let mut b = law(&spec, &r);
            b.restore_state(&super::super::upgrade_unversioned_state(&spec, &old).unwrap())
                .unwrap();
            assert_eq!(b.save_state().unwrap(), saved);
            let next = stored.bins.last_iteration + 1;
            assert_eq!(
                run(&mut b, u.clone(), next, next + 2),
                run(&mut a, u, next, next + 2)
            );
            assert_eq!(b.save_state().unwrap(), a.save_state().unwrap());
        }
    }

    #[test]
    fn an_unknown_layout_byte_is_refused_naming_it_and_changes_nothing() {
        let r = crate::reference::chirp(1.0, 0.0, 30.0, 64, 1e-3);
        let mut a = law(&preset("mfiic").unwrap(), &r);
        run(&mut a, r.clone(), 1, 2);
        state::tests::refuses_unknown_layouts(&mut a, LAYOUT);
    }
}
