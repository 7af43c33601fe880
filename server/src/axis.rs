//! One axis's learning state machine: pure code (no network, no runtime, no clock).
//!
//! A trial report is checked completely before anything changes; an accepted one is learned at
//! once, in place. The caller stores the result ([`Axis::stored`]) before it replies; if that
//! fails, it goes back to the committed state by [`Axis::restore`] from the store, so no
//! per-trial snapshot of the law is kept.

use ilc_core::law::{self, Law};
use ilc_core::{reference, rms_error};
use ilc_proto::{
    AxisConfig, AxisStatus, NextInput, StageMeans, TrialRecord, TrialReport, MAX_SAMPLES,
};
use serde::{Deserialize, Serialize};

use crate::Error;

/// Running figures of merit, kept so status needs no history scan.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Stats {
    pub trials_done: u64,
    pub last_e_rms: Option<f64>,
    pub best_e_rms: Option<f64>,
    pub last_e_rms_noise_free: Option<f64>,
    /// (sum of E_rms, trial count) over each of the stages E1, E2, E3.
    pub stage_sums: [(f64, u64); 3],
    /// Why learning stopped, if it has.
    pub stopped: Option<String>,
}

/// Everything about an axis that survives a restart but its law's own state, which the law
/// encodes itself ([`Law::save_state`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AxisRecord {
    pub config: AxisConfig,
    /// The input for trial `current.iteration`.
    pub current: NextInput,
    pub stats: Stats,
}

/// [`AxisRecord`] borrowed from a live axis, for encoding without a copy.
#[derive(Serialize)]
struct AxisRecordRef<'a> {
    config: &'a AxisConfig,
    current: &'a NextInput,
    stats: &'a Stats,
}

/// An axis as the store keeps it: its encoded [`AxisRecord`] and its law's encoded state.
#[derive(Debug, Clone, PartialEq)]
pub struct StoredAxis {
    pub record: Vec<u8>,
    pub law: Vec<u8>,
}

/// What a trial report did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Outcome {
    /// The report is for an iteration already learned (a resend, or a plant behind): answer
    /// with the current input; nothing changed.
    Current,
    /// A new trial, learned: store it, then answer with the current input.
    Learned(TrialRecord),
}

pub struct Axis {
    config: AxisConfig,
    reference: Vec<f64>,
    law: Box<dyn Law>,
    current: NextInput,
    stats: Stats,
}

impl Axis {
    /// A fresh axis at iteration 1, whose first input is the reference itself (u_1 = r).
    pub fn create(config: AxisConfig) -> Result<Axis, Error> {
        ilc_proto::validate_axis_id(&config.id)?;
        let reference = reference::samples(&config.reference)?;
        if reference.len() > MAX_SAMPLES {
            return Err(Error::InvalidAxis(format!(
                "axis {:?}: {} samples per trial is more than the limit of {MAX_SAMPLES}",
                config.id,
                reference.len()
            )));
        }
        check_config(&config)?;
        let law = law::build(&config.law, &reference)?;
        Ok(Axis {
            current: NextInput {
                axis: config.id.clone(),
                iteration: 1,
                u: reference.clone(),
                gain: None,
                e_rms: None,
            },
            stats: Stats::default(),
            config,
            law,
            reference,
        })
    }

    /// Resumes a stored axis.
    pub fn restore(stored: &StoredAxis) -> Result<Axis, Error> {
        let record: AxisRecord = ilc_proto::codec::decode_value(&stored.record)?;
        let id = record.config.id.clone();
        let fits = |source| Error::StoredState {
            axis: id.clone(),
            source,
        };
        let mut axis = Axis::create(record.config)?;
        law::check_len("stored input", &record.current.u, axis.reference.len()).map_err(fits)?;
        axis.law.restore_state(&stored.law).map_err(fits)?;
        axis.current = record.current;
        axis.stats = record.stats;
        Ok(axis)
    }

    /// The axis as the store should keep it now.
    pub fn stored(&self) -> Result<StoredAxis, Error> {
        let record = ilc_proto::codec::encode_value(&AxisRecordRef {
            config: &self.config,
            current: &self.current,
            stats: &self.stats,
        })?;
        Ok(StoredAxis {
            record,
            law: self.law.save_state()?,
        })
    }

    pub fn id(&self) -> &str {
        &self.config.id
    }

    pub fn config(&self) -> &AxisConfig {
        &self.config
    }

    pub fn current(&self) -> &NextInput {
        &self.current
    }

    /// Checks `report` in full, then either leaves the axis as it is (a resend) or learns from
    /// it. Any error leaves the axis exactly as it was.
    pub fn handle_report(&mut self, report: &TrialReport, unix_ms: u64) -> Result<Outcome, Error> {
        self.check_report(report)?;
        let current = self.current.iteration;
        if report.iteration < current {
            return Ok(Outcome::Current);
        }
        if let Some(reason) = &self.stats.stopped {
            return Err(Error::AxisStopped {
                axis: self.id().to_string(),
                reason: reason.clone(),
            });
        }
        // The law keeps U_i itself; u_i's buffer is reused for u_{i+1}.
        let mut u_next = std::mem::take(&mut self.current.u);
        let info = match self.law.step(&report.y, current, &mut u_next) {
            Ok(info) => info,
            Err(e) => {
                // A refused step writes nothing: the buffer still holds u_i.
                self.current.u = u_next;
                return Err(e.into());
            }
        };
        let record = TrialRecord {
            iteration: current,
            e_rms: info.e_rms,
            e_rms_noise_free: report
                .y_clean
                .as_deref()
                .map(|y| rms_error(&self.reference, y)),
            gain: info.gain,
            unix_ms,
        };
        self.account(&record);
        self.current = NextInput {
            axis: std::mem::take(&mut self.current.axis),
            iteration: current + 1,
            u: u_next,
            gain: info.gain,
            e_rms: Some(info.e_rms),
        };
        Ok(Outcome::Learned(record))
    }

    /// The axis as [`Axis::create`] would make it from the same configuration.
    pub fn reset_state(&self) -> Result<Axis, Error> {
        Axis::create(self.config.clone())
    }

    /// Status without the plant's presence, which the axis does not know.
    pub fn status(&self) -> AxisStatus {
        let s = &self.stats;
        let mean = |(sum, count): (f64, u64)| (count > 0).then(|| sum / count as f64);
        AxisStatus {
            id: self.id().to_string(),
            law: self.config.law.name().to_string(),
            n: self.reference.len() as u32,
            iteration: self.current.iteration - 1,
            trials_done: s.trials_done,
            last_e_rms: s.last_e_rms,
            best_e_rms: s.best_e_rms,
            last_e_rms_noise_free: s.last_e_rms_noise_free,
            stages: StageMeans {
                e1: mean(s.stage_sums[0]),
                e2: mean(s.stage_sums[1]),
                e3: mean(s.stage_sums[2]),
            },
            plant_online: false,
            last_seen_unix_ms: None,
            stopped: s.stopped.clone(),
        }
    }

    fn check_report(&self, report: &TrialReport) -> Result<(), Error> {
        if report.axis != self.id() {
            return Err(Error::Unexpected(format!(
                "report names axis {:?} but was sent to axis {:?}",
                report.axis,
                self.id()
            )));
        }
        let n = self.reference.len();
        check_samples("y", &report.y, n)?;
        if let Some(y_clean) = &report.y_clean {
            check_samples("y_clean", y_clean, n)?;
        }
        if report.iteration == 0 {
            return Err(ilc_core::Error::BadIteration(0).into());
        }
        let current = self.current.iteration;
        if report.iteration > current {
            return Err(Error::FutureIteration {
                axis: self.id().to_string(),
                got: report.iteration,
                current,
            });
        }
        Ok(())
    }

    fn account(&mut self, record: &TrialRecord) {
        let stats = &mut self.stats;
        let i = record.iteration;
        stats.trials_done = i;
        stats.last_e_rms = Some(record.e_rms);
        stats.best_e_rms = Some(
            stats
                .best_e_rms
                .map_or(record.e_rms, |b| b.min(record.e_rms)),
        );
        stats.last_e_rms_noise_free = record.e_rms_noise_free;
        let st = &self.config.stages;
        for (k, (lo, hi)) in [st.e1, st.e2, st.e3].into_iter().enumerate() {
            if (lo..=hi).contains(&i) {
                stats.stage_sums[k].0 += record.e_rms;
                stats.stage_sums[k].1 += 1;
            }
        }
        let stop = &self.config.stop;
        if stop.max_trials.is_some_and(|max| i >= max) {
            stats.stopped = Some(format!("max-trials: {i} trials done"));
        } else if stop.target_rms.is_some_and(|t| record.e_rms <= t) {
            stats.stopped = Some(format!(
                "target-rms: E_rms {:.3e} at trial {i}",
                record.e_rms
            ));
        }
    }
}

fn check_config(config: &AxisConfig) -> Result<(), Error> {
    let bad = |m: String| Err(Error::InvalidAxis(format!("axis {:?}: {m}", config.id)));
    let st = &config.stages;
    for (name, (lo, hi)) in [("e1", st.e1), ("e2", st.e2), ("e3", st.e3)] {
        if lo == 0 || lo > hi {
            return bad(format!(
                "stage {name} = ({lo}, {hi}) is not a 1-based range"
            ));
        }
    }
    if config.stop.max_trials == Some(0) {
        return bad("max_trials must be at least 1".into());
    }
    if let Some(t) = config.stop.target_rms {
        if !(t.is_finite() && t >= 0.0) {
            return bad(format!("target_rms must be finite and >= 0, got {t}"));
        }
    }
    Ok(())
}

fn check_samples(what: &'static str, x: &[f64], n: usize) -> Result<(), Error> {
    law::check_len(what, x, n)?;
    Ok(law::check_finite(what, x)?)
}

#[cfg(test)]
pub(crate) mod tests {
    use ilc_core::law::testing::circular_plant;
    use ilc_proto::{ReferenceSpec, StageBounds, StopRule, SweepEnd};

    use super::*;

    pub(crate) fn config(id: &str, stop: StopRule) -> AxisConfig {
        AxisConfig {
            id: id.into(),
            law: ilc_core::law::grammar::preset("ag-mfiic").unwrap(),
            reference: ReferenceSpec::Chirp {
                amplitude: 1.0,
                f0: 0.0,
                f1: 100.0,
                n: 64,
                sample_period: 1e-3,
                sweep_end: SweepEnd::TrialEnd,
            },
            stages: StageBounds {
                e1: (1, 2),
                e2: (3, 4),
                e3: (5, 10),
            },
            stop,
        }
    }

    /// The report a plant driving the current input would send.
    fn report(axis: &Axis) -> TrialReport {
        let u = &axis.current().u;
        let y = circular_plant(u);
        TrialReport {
            axis: axis.id().into(),
            iteration: axis.current().iteration,
            y_clean: Some(y.clone()),
            y,
        }
    }

    /// Handles `report`, expecting a new trial.
    pub(crate) fn learn(axis: &mut Axis, report: &TrialReport) -> TrialRecord {
        match axis.handle_report(report, 42).unwrap() {
            Outcome::Learned(record) => record,
            Outcome::Current => panic!("iteration {} was not learned", report.iteration),
        }
    }

    fn axis() -> Axis {
        Axis::create(config("a", StopRule::default())).unwrap()
    }

    #[test]
    fn first_input_is_the_reference() {
        let a = axis();
        assert_eq!(a.current().iteration, 1);
        assert_eq!(
            a.current().u,
            reference::samples(&a.config().reference).unwrap()
        );
        assert_eq!(a.status().iteration, 0);
    }

    #[test]
    fn resent_report_gets_the_same_reply_and_no_second_update() {
        let mut a = axis();
        let r1 = report(&a);
        let record = learn(&mut a, &r1);
        assert_eq!(record.iteration, 1);
        let after_first = a.stored().unwrap();
        let input = a.current().clone();
        assert_eq!(input.iteration, 2);
        assert_eq!(a.handle_report(&r1, 43).unwrap(), Outcome::Current);
        assert_eq!(*a.current(), input);
        assert_eq!(a.stored().unwrap(), after_first);
        assert_eq!(a.status().trials_done, 1);
    }

    #[test]
    fn older_report_is_answered_with_the_current_input() {
        let mut a = axis();
        let r1 = report(&a);
        learn(&mut a, &r1);
        let r2 = report(&a);
        learn(&mut a, &r2);
        assert_eq!(a.current().iteration, 3);
        assert_eq!(a.handle_report(&r1, 0).unwrap(), Outcome::Current);
        assert_eq!(a.current().iteration, 3);
        assert_eq!(a.status().iteration, 2);
    }

    #[test]
    fn future_report_is_refused_and_changes_nothing() {
        let mut a = axis();
        let before = a.stored().unwrap();
        let mut r = report(&a);
        r.iteration = 5;
        let err = a.handle_report(&r, 0).err().unwrap();
        assert_eq!(err.code(), ilc_proto::ErrorCode::FutureIteration);
        assert!(err.to_string().contains("iteration 5"), "{err}");
        assert_eq!(a.stored().unwrap(), before);
    }

    #[test]
    fn bad_samples_are_refused_and_change_nothing() {
        use ilc_proto::ErrorCode::*;
        let mut a = axis();
        let r1 = report(&a);
        learn(&mut a, &r1);
        let before = a.stored().unwrap();
        let good = report(&a);
        let mut nan = good.clone();
        nan.y[3] = f64::NAN;
        let mut inf_clean = good.clone();
        inf_clean.y_clean.as_mut().unwrap()[0] = f64::INFINITY;
        let mut short = good.clone();
        short.y.pop();
        let mut short_clean = good.clone();
        short_clean.y_clean.as_mut().unwrap().push(0.0);
        let mut zero = good.clone();
        zero.iteration = 0;
        let mut other = good.clone();
        other.axis = "b".into();
        for (bad, code) in [
            (nan, NonFinite),
            (inf_clean, NonFinite),
            (short, WrongLength),
            (short_clean, WrongLength),
            (zero, Malformed),
            (other, UnexpectedMessage),
        ] {
            let err = a.handle_report(&bad, 0).expect_err("bad report accepted");
            assert_eq!(err.code(), code, "{err}");
            assert_eq!(a.stored().unwrap(), before);
        }
        // The axis still learns from the good report afterwards, exactly once.
        assert_eq!(learn(&mut a, &good).iteration, 2);
    }

    #[test]
    fn noise_free_error_is_recorded_from_y_clean() {
        let mut a = axis();
        let mut r = report(&a);
        let r_samples = reference::samples(&a.config().reference).unwrap();
        let clean = r_samples.iter().map(|v| v - 0.5).collect::<Vec<_>>();
        r.y_clean = Some(clean);
        let record = learn(&mut a, &r);
        assert!((record.e_rms_noise_free.unwrap() - 0.5).abs() < 1e-12);
        let mut r = report(&a);
        r.y_clean = None;
        assert_eq!(learn(&mut a, &r).e_rms_noise_free, None);
    }

    #[test]
    fn max_trials_stops_the_axis_until_reset() {
        let stop = StopRule {
            max_trials: Some(3),
            target_rms: None,
        };
        let mut a = Axis::create(config("a", stop)).unwrap();
        for _ in 0..3 {
            let r = report(&a);
            learn(&mut a, &r);
        }
        let status = a.status();
        assert_eq!((status.iteration, status.trials_done), (3, 3));
        assert!(status.stopped.as_deref().unwrap().starts_with("max-trials"));
        let r4 = report(&a);
        let err = a.handle_report(&r4, 0).err().unwrap();
        assert_eq!(err.code(), ilc_proto::ErrorCode::AxisStopped);
        // The current input is still there for a plant that asks.
        assert_eq!(a.current().iteration, 4);
        let mut fresh = a.reset_state().unwrap();
        assert_eq!(fresh.status().stopped, None);
        let r1 = report(&fresh);
        assert_eq!(learn(&mut fresh, &r1).iteration, 1);
    }

    #[test]
    fn target_rms_stops_the_axis() {
        let stop = StopRule {
            max_trials: None,
            target_rms: Some(1e9),
        };
        let mut a = Axis::create(config("a", stop)).unwrap();
        let r = report(&a);
        learn(&mut a, &r);
        assert!(a.status().stopped.unwrap().starts_with("target-rms"));
    }

    #[test]
    fn stats_follow_the_records() {
        let mut a = axis();
        let mut records = Vec::new();
        for _ in 0..5 {
            let r = report(&a);
            records.push(learn(&mut a, &r));
        }
        let s = a.status();
        let e: Vec<f64> = records.iter().map(|r| r.e_rms).collect();
        assert_eq!(s.last_e_rms, Some(e[4]));
        assert_eq!(
            s.best_e_rms,
            Some(e.iter().copied().fold(f64::INFINITY, f64::min))
        );
        assert_eq!(s.stages.e1, Some((e[0] + e[1]) / 2.0));
        assert_eq!(s.stages.e2, Some((e[2] + e[3]) / 2.0));
        assert_eq!(s.stages.e3, Some(e[4]));
        // The law learns: the error falls on this invertible plant.
        assert!(e[4] < e[0], "{e:?}");
    }

    #[test]
    fn back_to_the_committed_state_then_retry_gives_the_same_update() {
        let mut a = axis();
        let r1 = report(&a);
        learn(&mut a, &r1);
        let committed = a.stored().unwrap();
        let r2 = report(&a);
        learn(&mut a, &r2);
        let expected = a.stored().unwrap();
        // The store refused trial 2: the axis goes back to what it holds.
        let mut a = Axis::restore(&committed).unwrap();
        assert_eq!(a.current().iteration, 2);
        assert_eq!(learn(&mut a, &r2).iteration, 2);
        assert_eq!(a.stored().unwrap(), expected);
    }

    #[test]
    fn restore_resumes_the_stored_state() {
        let mut a = axis();
        for _ in 0..3 {
            let r = report(&a);
            learn(&mut a, &r);
        }
        let mut b = Axis::restore(&a.stored().unwrap()).unwrap();
        assert_eq!(b.stored().unwrap(), a.stored().unwrap());
        let r = report(&a);
        assert_eq!(learn(&mut a, &r), learn(&mut b, &r));
        assert_eq!(a.stored().unwrap(), b.stored().unwrap());
    }

    #[test]
    fn bad_configs_are_refused() {
        let mut c = config("a b", StopRule::default());
        assert_eq!(
            Axis::create(c.clone()).err().unwrap().code(),
            ilc_proto::ErrorCode::InvalidConfig
        );
        c.id = "a".into();
        c.stages.e2 = (5, 4);
        assert!(Axis::create(c.clone())
            .err()
            .unwrap()
            .to_string()
            .contains("e2"));
    }
}
