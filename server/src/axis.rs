//! One axis's learning state machine: pure code (no network, no runtime, no clock).
//!
//! A trial report is checked completely before anything changes; an accepted one is learned at
//! once, in place. The caller stores the result ([`Axis::stored`]) before it replies; if that
//! fails, it goes back to the committed state by [`Axis::restore`] from the store, so no
//! per-trial snapshot of the law is kept.
//!
//! Every input the axis sends is first projected onto its limits
//! ([`ilc_core::envelope`]), and the law is told what was sent. A trial that trips the guard
//! ([`ilc_core::guard`]) is not learned: the axis is held, and rolls back toward the input of
//! its best trial (within the trust region, so a rollback is an input like any other). While
//! held, trials are recorded but not learned, until [`Axis::resume`].
//!
//! The operator's limits win: [`Axis::set_limits`] projects the current input onto new limits
//! at once, without the trust region of the old ones. A reset keeps the trust region: the new
//! run's first inputs step from the last input sent toward its start (the reference projected
//! onto the limits) within `max_change_rms`, recorded and not learned, as a rollback does;
//! learning starts with the trial driven with the start itself. A trial whose apparent plant
//! gain drops below the guard's `gain_drop` rule is not learned either, and holds the axis.
//!
//! Nothing is taken twice: a report for a trial already recorded is a resend only if its y
//! hashes ([`ilc_proto::y_hash`]) to the recorded trial's; otherwise it is a conflict (a
//! second plant on the axis), refused and counted. A trial whose drive says it failed is
//! recorded and not learned, and its input is sent again for the next iteration.

use ilc_core::envelope::Envelope;
use ilc_core::guard::{self, GainEstimate};
use ilc_core::law::change::ChangeDetector;
use ilc_core::law::{self, Law};
use ilc_core::{reference, rms_error};
use ilc_proto::{
    y_hash, AxisConfig, AxisEvent, AxisStatus, Binding, ClampSummary, ClampTotals, DriveReport,
    ErrorCode, FrequencyResponse, Guard, Hold, HoldReason, LawSpec, Limits, NextInput, StageMeans,
    TrialOutcome, TrialRecord, TrialReport, DEFAULT_TASK, LIMITED_AFTER, MAX_DRIVE_MESSAGE_LEN,
    MAX_SAMPLES,
};
use serde::{Deserialize, Serialize};

use crate::tasks::TaskBook;
use crate::Error;

mod task_switch;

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
    /// Set while the axis is held.
    pub held: Option<Hold>,
    pub clamps: ClampTotals,
    /// The run this axis is in: 1, and one more per reset.
    pub run: u64,
    /// The input of the best trial so far, kept when the guard is on (the rollback target).
    pub best_input: Option<BestInput>,
    /// The plant-change detector's state, when the axis has one.
    pub detector: Option<ChangeDetector>,
    /// Reports refused as conflicts in this run.
    pub conflicts: u64,
    /// [`TrialRecord::y_hash`] of the last trial recorded, to tell a resend of it from a
    /// conflict without reading the store; `None` before the first trial of a run, and for a
    /// trial recorded before protocol 4.
    pub last_y_hash: Option<u64>,
    /// The running estimate of the plant's apparent gain ‖y‖/‖u‖ over the learned trials, for
    /// the guard's `gain_drop` rule.
    pub gain_estimate: GainEstimate,
    /// Set after a reset while the inputs step toward the run's start (the reference projected
    /// onto the limits), which is this: learning starts with the trial driven with it.
    pub start: Option<Vec<f64>>,
}

/// The input a trial was driven with.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BestInput {
    pub iteration: u64,
    pub u: Vec<f64>,
}

/// Everything about an axis that survives a restart but its law's own state, which the law
/// encodes itself ([`Law::save_state`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AxisRecord {
    pub config: AxisConfig,
    /// The input for trial `current.iteration`.
    pub current: NextInput,
    pub stats: Stats,
    pub tasks: TaskBook,
}

/// [`AxisRecord`] borrowed from a live axis, for encoding without a copy.
#[derive(Serialize)]
struct AxisRecordRef<'a> {
    config: &'a AxisConfig,
    current: &'a NextInput,
    stats: &'a Stats,
    tasks: &'a TaskBook,
}

/// An axis as the store keeps it: its encoded [`AxisRecord`] and its law's encoded state.
#[derive(Debug, Clone, PartialEq)]
pub struct StoredAxis {
    pub record: Vec<u8>,
    pub law: Vec<u8>,
}

/// What a trial report did.
// Returned once per trial and never kept: boxing the record would allocate on every trial.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Outcome {
    /// A resend of a trial already recorded (the same y): answer with the current input;
    /// nothing changed.
    Current,
    /// A report for trial `iteration`, older than the last: whether it is a resend depends on
    /// that trial's recorded y, which the caller reads from the store and hands to
    /// [`Axis::judge_resend`]. Nothing changed.
    Older { iteration: u64 },
    /// A report for trial `trial`, already recorded with another y: refused. The axis counted
    /// it (`conflicts` in this run, this one included); store the axis, then answer with
    /// [`Error::Conflict`]. Nothing else changed.
    Conflict { trial: u64, conflicts: u64 },
    /// A new trial, accepted (learned, or recorded while held): store it, then answer with
    /// the current input. `event` is set when this trial made the axis hold.
    Accepted {
        record: TrialRecord,
        event: Option<AxisEvent>,
    },
}

pub struct Axis {
    config: AxisConfig,
    law: Box<dyn Law>,
    envelope: Envelope,
    current: NextInput,
    stats: Stats,
    tasks: TaskBook,
    /// The buffer u_{i+1} is written into; u_i stays in `current` until the step is done.
    spare: Vec<f64>,
    /// The law's proposals the projection changed in a row, and (from LIMITED_AFTER on) what
    /// bound the last one; not stored: after a restart it counts again.
    limited: Limited,
}

/// See [`Axis::note_limits`].
#[derive(Debug, Clone, Copy, Default)]
struct Limited {
    trials: u64,
    binding: Binding,
}

impl Axis {
    /// A fresh axis at iteration 1, whose first input is the reference projected onto the
    /// limits (u_1 = r when r meets them).
    pub fn create(config: AxisConfig) -> Result<Axis, Error> {
        Axis::create_in_run(config, 1)
    }

    /// [`Axis::create`] in run `run`: an axis created again under the id of a removed one
    /// starts in the run after the removed one's, whose trials stay in the store.
    pub fn create_in_run(config: AxisConfig, run: u64) -> Result<Axis, Error> {
        Axis::create_starting(config, run, None, TaskBook::single(DEFAULT_TASK))
    }

    /// [`Axis::create_in_run`] with `initial_input` for trial 1 in place of u₁ = r: N finite
    /// samples, projected onto the limits like every input sent (the clamp is reported and
    /// counted), and handed to the law as the input it learns from.
    pub fn create_with_input(
        config: AxisConfig,
        run: u64,
        initial_input: Vec<f64>,
    ) -> Result<Axis, Error> {
        Axis::create_starting(
            config,
            run,
            Some(initial_input),
            TaskBook::single(DEFAULT_TASK),
        )
    }

    /// A fresh axis in run `run` on the current task of `tasks`, whose first input is `first`
    /// (that task's reference when `None`) projected onto the limits.
    fn create_starting(
        config: AxisConfig,
        run: u64,
        first: Option<Vec<f64>>,
        tasks: TaskBook,
    ) -> Result<Axis, Error> {
        ilc_proto::validate_axis_id(&config.id)?;
        let spec = tasks
            .current()
            .reference
            .as_ref()
            .unwrap_or(&config.reference);
        let reference = reference::samples(spec)?;
        if reference.len() > MAX_SAMPLES {
            return Err(Error::InvalidAxis(format!(
                "axis {:?}: {} samples per trial is more than the limit of {MAX_SAMPLES}",
                config.id,
                reference.len()
            )));
        }
        check_config(&config)?;
        let in_axis = |source| Error::InvalidAxis(format!("axis {:?}: {source}", config.id));
        guard::validate(&config.guard).map_err(in_axis)?;
        let mut envelope = Envelope::new(&config.limits).map_err(in_axis)?;
        warn_unchecked_boundary(&config);
        let mut law = law::build(&config.law, &reference)?;
        // The law starts from u₁ = r; any other first input it is told of.
        let told = first.is_some();
        let mut u = match first {
            Some(u) => {
                check_samples("initial input", &u, reference.len())?;
                u
            }
            None => reference,
        };
        let clamp = envelope.project(&mut u, None)?;
        let detector = config.detector.map(ChangeDetector::new).transpose();
        let mut stats = Stats {
            run,
            detector: detector.map_err(in_axis)?,
            ..Stats::default()
        };
        if told || clamp.is_some() {
            law.set_input(&u)?;
        }
        if let Some(clamp) = &clamp {
            stats.clamps.add(clamp);
        }
        Ok(Axis {
            current: NextInput {
                axis: config.id.clone(),
                iteration: 1,
                u,
                gain: None,
                e_rms: None,
                clamp,
                held: None,
            },
            stats,
            tasks,
            config,
            law,
            envelope,
            spare: Vec::new(),
            limited: Limited::default(),
        })
    }

    /// The plant's frequency response as the axis's law estimates it.
    pub fn plant_estimate(&self) -> Result<FrequencyResponse, Error> {
        let none = |why: &str| Error::NoModel {
            axis: self.id().to_string(),
            why: why.to_string(),
        };
        if matches!(self.config.law, LawSpec::Inversion(_)) {
            return Err(none(&format!(
                "law {} divides by each trial's own spectra and keeps no model; ag-frf and \
                 ag-lifted do",
                self.config.law.name()
            )));
        }
        let estimate = self
            .law
            .plant_estimate()
            .ok_or_else(|| none("the law has learned no trial since it started or restarted"))?;
        Ok(FrequencyResponse {
            axis: self.id().to_string(),
            law: self.config.law.name().to_string(),
            n: self.law.reference().len() as u32,
            sample_period: self.config.reference.sample_period(),
            trials: estimate.trials,
            bins: estimate.bins,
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
        let mut axis = Axis::create_starting(record.config, record.stats.run, None, record.tasks)?;
        law::check_len(
            "stored input",
            &record.current.u,
            axis.law.reference().len(),
        )
        .map_err(fits)?;
        axis.law.restore_state(&stored.law).map_err(fits)?;
        axis.current = record.current;
        axis.stats = record.stats;
        axis.check_restored()?;
        Ok(axis)
    }

    /// The restored input is answered as it is, without a projection, and the best input is
    /// the rollback's target: both must meet the stored limits (finite, within amplitude and
    /// slew; the trust region needs the input before, which is not stored).
    ///
    /// One that does not is refused, taking the axis out of service, rather than projected
    /// onto the limits: it met them when it was sent, so the store is damaged (or was before
    /// its checksums), and its projection would be an input no law proposed, as far from
    /// what the drive last did as the damage made it, which the trust region cannot bound
    /// without the input before.
    fn check_restored(&self) -> Result<(), Error> {
        let refuse = |iteration, what: &str, violation: String| Error::RestoredInput {
            axis: self.id().to_string(),
            iteration,
            violation: format!("{what}: {violation}"),
        };
        let n = self.law.reference().len();
        let current = &self.current;
        self.envelope
            .check(&current.u, None)
            .map_err(|v| refuse(current.iteration, "the current input", v.to_string()))?;
        if let Some(best) = &self.stats.best_input {
            law::check_len("stored best input", &best.u, n)
                .map_err(|e| refuse(best.iteration, "the best input", e.to_string()))?;
            self.envelope
                .check(&best.u, None)
                .map_err(|v| refuse(best.iteration, "the best input", v.to_string()))?;
        }
        self.check_parked()
    }

    /// The axis as the store should keep it now.
    pub fn stored(&self) -> Result<StoredAxis, Error> {
        let record = ilc_proto::codec::encode_value(&AxisRecordRef {
            config: &self.config,
            current: &self.current,
            stats: &self.stats,
            tasks: &self.tasks,
        })?;
        Ok(StoredAxis {
            record,
            law: self.law.save_state()?,
        })
    }

    pub fn id(&self) -> &str {
        &self.config.id
    }

    /// The trial of the best input so far (the rollback's target), if there is one.
    pub fn best_trial(&self) -> Option<u64> {
        self.stats.best_input.as_ref().map(|b| b.iteration)
    }

    pub fn config(&self) -> &AxisConfig {
        &self.config
    }

    pub fn current(&self) -> &NextInput {
        &self.current
    }

    /// The run this axis is in.
    pub fn run(&self) -> u64 {
        self.stats.run
    }

    /// Checks `report` in full, then either leaves the axis as it is (a resend, or an older
    /// report to judge by the store), counts a conflict, or takes the trial. Any error leaves
    /// the axis exactly as it was.
    pub fn handle_report(&mut self, report: &TrialReport, unix_ms: u64) -> Result<Outcome, Error> {
        self.check_report(report)?;
        let current = self.current.iteration;
        if report.iteration + 1 == current {
            return Ok(self.judge_resend(report, self.stats.last_y_hash));
        }
        if report.iteration < current {
            return Ok(Outcome::Older {
                iteration: report.iteration,
            });
        }
        if let Some(reason) = &self.stats.stopped {
            return Err(Error::AxisStopped {
                axis: self.id().to_string(),
                reason: reason.clone(),
            });
        }
        let e_rms = rms_error(self.law.reference(), &report.y);
        let mut record = TrialRecord {
            iteration: current,
            e_rms,
            e_rms_noise_free: report
                .y_clean
                .as_deref()
                .map(|y| rms_error(self.law.reference(), y)),
            gain: None,
            unix_ms,
            clamp: None,
            outcome: TrialOutcome::Held,
            drive_status: report.drive.as_ref().map(|d| d.status),
            y_hash: Some(y_hash(&report.y)),
            task: self.tasks.current,
            task_start: self.tasks.start,
        };
        if report.drive.as_ref().is_some_and(|d| d.failed) {
            self.failed_step(&mut record);
            return Ok(Outcome::Accepted {
                record,
                event: None,
            });
        }
        if let Some(hold) = self.stats.held {
            self.hold_step(&mut record, hold);
            return Ok(Outcome::Accepted {
                record,
                event: None,
            });
        }
        if let Some(start) = self.stats.start.take() {
            if start != self.current.u {
                self.start_step(&mut record, start);
                return Ok(Outcome::Accepted {
                    record,
                    event: None,
                });
            }
        }
        let gain = guard::apparent_gain(&report.y, &self.current.u);
        let verdict = guard::verdict(&self.config.guard, e_rms, self.stats.best_e_rms)
            .or_else(|| guard::gain_verdict(&self.config.guard, gain, &self.stats.gain_estimate));
        if let Some(reason) = verdict {
            let hold = Hold {
                reason,
                trial: current,
                rollback_to: self.stats.best_input.as_ref().map(|b| b.iteration),
                unix_ms,
            };
            record.outcome = TrialOutcome::Tripped;
            self.stats.held = Some(hold);
            self.hold_step(&mut record, hold);
            return Ok(Outcome::Accepted {
                record,
                event: Some(AxisEvent::Held(hold)),
            });
        }
        let event = self.learn(report, &mut record)?;
        self.stats.gain_estimate.learn(gain);
        Ok(Outcome::Accepted { record, event })
    }

    /// A report (already checked by [`Axis::handle_report`]) for trial `report.iteration`,
    /// which was recorded with y hash `recorded`: a resend if the hashes agree, or if the
    /// record has none (recorded before protocol 4, or not found), else a conflict, counted.
    pub fn judge_resend(&mut self, report: &TrialReport, recorded: Option<u64>) -> Outcome {
        match recorded {
            Some(hash) if hash != y_hash(&report.y) => {
                self.stats.conflicts += 1;
                Outcome::Conflict {
                    trial: report.iteration,
                    conflicts: self.stats.conflicts,
                }
            }
            _ => Outcome::Current,
        }
    }

    /// The input the trial just accepted was driven with: right after [`Axis::handle_report`]
    /// returned [`Outcome::Accepted`], the buffer of u_i is the spare one (see
    /// [`Axis::advance`]) until the next step.
    pub fn driven_input(&self) -> &[f64] {
        &self.spare
    }

    /// Frees the buffer of [`Axis::driven_input`] once what is stored of the trial is encoded:
    /// a server of many axes would otherwise keep one per axis between trials (16 KB at
    /// N = 2000), and the next step allocates its own.
    pub fn release_driven_input(&mut self) {
        self.spare = Vec::new();
    }

    /// Learns from trial i (driven with `current.u`) and makes u_{i+1} the current input;
    /// returns the plant change the trial showed, if it did.
    fn learn(
        &mut self,
        report: &TrialReport,
        record: &mut TrialRecord,
    ) -> Result<Option<AxisEvent>, Error> {
        let mut u_next = std::mem::take(&mut self.spare);
        u_next.resize(self.law.reference().len(), 0.0);
        let info = match self.law.step(&report.y, record.iteration, &mut u_next) {
            Ok(info) => info,
            Err(e) => {
                self.spare = u_next;
                return Err(e.into());
            }
        };
        record.gain = info.gain;
        record.outcome = TrialOutcome::Learned;
        let n = self.law.reference().len();
        let noise = self.law.noise_std();
        let changed = self
            .stats
            .detector
            .as_mut()
            .is_some_and(|d| d.observe(record.e_rms, n, noise));
        if changed {
            // The law forgets its estimate and its clock; u_{i+1} is still its proposal.
            self.law.restart();
            record.outcome = TrialOutcome::Restarted;
        }
        record.clamp = self.send(&mut u_next, true);
        self.note_limits(record.clamp.is_some(), &u_next);
        if !self.config.guard.is_off() && self.stats.best_e_rms.is_none_or(|b| record.e_rms < b) {
            self.stats.best_input = Some(BestInput {
                iteration: record.iteration,
                u: self.current.u.clone(),
            });
        }
        self.advance(record, u_next, info.gain, None);
        Ok(changed.then_some(AxisEvent::PlantChanged {
            trial: record.iteration,
            unix_ms: record.unix_ms,
        }))
    }

    /// A trial of a held axis (the one that tripped the guard, or one driven while held):
    /// recorded, not learned; the next input moves toward the hold's target.
    fn hold_step(&mut self, record: &mut TrialRecord, hold: Hold) {
        let mut u_next = std::mem::take(&mut self.spare);
        u_next.clear();
        match (&self.stats.best_input, hold.rollback_to) {
            (Some(best), Some(_)) => u_next.extend_from_slice(&best.u),
            _ => u_next.extend_from_slice(&self.current.u),
        }
        record.clamp = self.send(&mut u_next, false);
        self.advance(record, u_next, None, Some(hold));
    }

    /// A trial of a run that has not reached its start yet (after a reset): recorded, not
    /// learned (outcome `Held`); the next input steps toward the start within the limits.
    fn start_step(&mut self, record: &mut TrialRecord, start: Vec<f64>) {
        let mut u_next = std::mem::take(&mut self.spare);
        u_next.clear();
        u_next.extend_from_slice(&start);
        self.stats.start = Some(start);
        record.clamp = self.send(&mut u_next, false);
        self.advance(record, u_next, None, None);
    }

    /// A trial the drive says failed: recorded, not learned (the law, the guard, the
    /// detector, the best input and the stage statistics never see it); the same input is
    /// sent again for the next iteration, so each trial keeps its own history key. The input
    /// met the limits when it was sent, and sending it again changes nothing, so it is not
    /// projected again.
    fn failed_step(&mut self, record: &mut TrialRecord) {
        record.outcome = TrialOutcome::Failed;
        let mut u_next = std::mem::take(&mut self.spare);
        u_next.clear();
        u_next.extend_from_slice(&self.current.u);
        self.advance(record, u_next, None, self.stats.held);
    }

    /// Accounts for trial `record` and makes `u_next` the input of the next trial; u_i's
    /// buffer is kept as the driven input, and written u_{i+2} into unless it is released.
    fn advance(
        &mut self,
        record: &TrialRecord,
        u_next: Vec<f64>,
        gain: Option<ilc_proto::GainSummary>,
        held: Option<Hold>,
    ) {
        self.account(record);
        self.spare = std::mem::replace(&mut self.current.u, u_next);
        self.current.iteration = record.iteration + 1;
        self.current.gain = gain;
        self.current.e_rms = Some(record.e_rms);
        self.current.clamp = record.clamp;
        self.current.held = held;
    }

    /// Projects `u` onto the limits around the current input, and tells the law what is sent
    /// unless it is the law's own proposal unchanged. Should the projection ever fail, the
    /// current input, which met the limits when it was sent, is sent again.
    fn send(&mut self, u: &mut [f64], from_law: bool) -> Option<ClampSummary> {
        let clamp = match self.envelope.project(u, Some(&self.current.u)) {
            Ok(clamp) => clamp,
            Err(e) => {
                tracing::error!(axis = self.id(), "sending the last input again: {e}");
                u.copy_from_slice(&self.current.u);
                Some(ClampSummary {
                    samples: u.len() as u32,
                    max_shift: f64::INFINITY,
                    rms_shift: f64::INFINITY,
                })
            }
        };
        let law_knows = from_law && clamp.is_none() || !from_law && *u == self.current.u;
        if !law_knows {
            if let Err(e) = self.law.set_input(u) {
                // Only a wrong length or a non-finite sample fails, and the projection gives
                // neither; the law then keeps its own idea of the input, which is logged.
                tracing::error!(axis = self.id(), "the law cannot take the input sent: {e}");
            }
        }
        if let Some(clamp) = &clamp {
            self.stats.clamps.add(clamp);
        }
        clamp
    }

    /// Counts the law's proposals that the projection changed in a row (`sent` the last,
    /// `current` still the input before it), and warns once when they reach
    /// [`LIMITED_AFTER`]: from then on the limits, not the law, decide the input, and status
    /// says which bind.
    fn note_limits(&mut self, clamped: bool, sent: &[f64]) {
        if !clamped {
            self.limited = Limited::default();
            return;
        }
        self.limited.trials += 1;
        // Only status shows it, and only from LIMITED_AFTER on: no pass over u before.
        if self.limited.trials >= LIMITED_AFTER {
            self.limited.binding = self.envelope.binding(sent, Some(&self.current.u));
        }
        if self.limited.trials == LIMITED_AFTER {
            let binding = self.limited.binding;
            tracing::warn!(
                axis = self.id(),
                limits = %binding,
                "the limits changed the law's input {LIMITED_AFTER} trials in a row ({binding} \
                 bind): the axis cannot learn to its floor while they do; widen them if the \
                 drive allows (ilc-client axis limits)"
            );
        }
    }

    /// Holds the axis by hand: learning pauses and the current input stays.
    pub fn hold(&mut self, unix_ms: u64) -> Result<AxisEvent, Error> {
        if let Some(hold) = &self.stats.held {
            return Err(Error::HoldState(format!(
                "axis {:?} is already held ({hold})",
                self.id()
            )));
        }
        let hold = Hold {
            reason: HoldReason::Manual,
            trial: self.current.iteration - 1,
            rollback_to: None,
            unix_ms,
        };
        self.stats.held = Some(hold);
        self.current.held = Some(hold);
        Ok(AxisEvent::Held(hold))
    }

    /// Learns again from the next trial, which is driven with the current (held) input.
    pub fn resume(&mut self, unix_ms: u64) -> Result<AxisEvent, Error> {
        if self.stats.held.take().is_none() {
            return Err(Error::HoldState(format!(
                "axis {:?} is not held",
                self.id()
            )));
        }
        self.current.held = None;
        Ok(AxisEvent::Resumed {
            iteration: self.current.iteration,
            unix_ms,
        })
    }

    /// The axis as [`Axis::create`] would make it from the same configuration, in the next
    /// run; refused once the axis has [`MAX_RUNS`](ilc_proto::MAX_RUNS) runs.
    pub fn reset_state(&self) -> Result<Axis, Error> {
        if self.stats.run >= ilc_proto::MAX_RUNS as u64 {
            return Err(Error::TooManyRuns {
                axis: self.id().to_string(),
                max: ilc_proto::MAX_RUNS,
            });
        }
        let mut fresh = Axis::create_starting(
            self.config.clone(),
            self.stats.run + 1,
            None,
            self.tasks.for_new_run(),
        )?;
        fresh.start_from(&self.current.u);
        Ok(fresh)
    }

    /// Makes the first input of a fresh run the first step from `last` (the input sent before
    /// the reset) toward the run's start, where the trust region does not reach that far.
    fn start_from(&mut self, last: &[f64]) {
        if self.envelope.check(&self.current.u, Some(last)).is_ok() {
            return;
        }
        let start = self.current.u.clone();
        let mut u = start.clone();
        match self.envelope.project(&mut u, Some(last)) {
            Ok(clamp) => {
                if let Some(clamp) = &clamp {
                    self.stats.clamps.add(clamp);
                }
                self.current.clamp = clamp;
            }
            Err(e) => {
                // The last input met the limits when it was sent: stay there, step from it.
                tracing::error!(
                    axis = self.id(),
                    "the reset starts from the last input: {e}"
                );
                u.copy_from_slice(last);
            }
        }
        if let Err(e) = self.law.set_input(&u) {
            tracing::error!(axis = self.id(), "the law cannot take the input sent: {e}");
        }
        self.current.u = u;
        self.stats.start = Some(start);
    }

    /// Replaces the limits and the guard, refusing (and changing nothing) if either is
    /// invalid. The current input is projected onto the new limits at once, without the old
    /// trust region: the new limits win. Returns how the projection moved it, if it did.
    pub fn set_limits(
        &mut self,
        limits: Limits,
        guard: Guard,
    ) -> Result<Option<ClampSummary>, Error> {
        let in_axis = |source| Error::InvalidAxis(format!("axis {:?}: {source}", self.id()));
        guard::validate(&guard).map_err(in_axis)?;
        let mut envelope = Envelope::new(&limits).map_err(in_axis)?;
        let mut u = self.current.u.clone();
        // Only a previous input fails a projection, and there is none here; should rounding
        // still defeat it, nothing has changed yet.
        let clamp = envelope.project(&mut u, None)?;
        self.envelope = envelope;
        self.config.limits = limits;
        self.config.guard = guard;
        warn_unchecked_boundary(&self.config);
        // What the axis keeps to send later meets them too, as a restore checks.
        self.project_kept_inputs();
        if let Some(summary) = &clamp {
            if let Err(e) = self.law.set_input(&u) {
                tracing::error!(axis = self.id(), "the law cannot take the input sent: {e}");
            }
            self.stats.clamps.add(summary);
            self.current.u = u;
            self.current.clamp = clamp;
            tracing::warn!(
                axis = self.id(),
                samples = summary.samples,
                max_shift = summary.max_shift,
                rms_shift = summary.rms_shift,
                "the current input did not meet the new limits: projected onto them"
            );
        }
        Ok(clamp)
    }

    /// This run's summary, as the runs table keeps it once the run is archived.
    pub fn run_summary(&self, archived_unix_ms: Option<u64>) -> ilc_proto::RunSummary {
        ilc_proto::RunSummary {
            run: self.stats.run,
            law: self.config.law.name().to_string(),
            trials: self.stats.trials_done,
            best_e_rms: self.stats.best_e_rms,
            last_e_rms: self.stats.last_e_rms,
            archived_unix_ms,
        }
    }

    /// Status without the plant's presence, which the axis does not know.
    pub fn status(&self) -> AxisStatus {
        let s = &self.stats;
        let mean = |(sum, count): (f64, u64)| (count > 0).then(|| sum / count as f64);
        AxisStatus {
            id: self.id().to_string(),
            law: self.config.law.name().to_string(),
            n: self.law.reference().len() as u32,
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
            held: s.held,
            clamps: s.clamps,
            run: s.run,
            limits: self.config.limits,
            guard: self.config.guard,
            conflicts: s.conflicts,
            limited: (self.limited.trials >= LIMITED_AFTER).then_some(self.limited.binding),
            // The axis does not know its server; the axis task fills it in.
            server: String::new(),
            units: self.config.units.clone(),
            input_units: self.config.input_units.clone(),
            // The axis does not know its store's disk either.
            store_bytes: None,
            disk_free_bytes: None,
            task: self.tasks.current().name.clone(),
            tasks: self.tasks.summary(),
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
        let n = self.law.reference().len();
        check_samples("y", &report.y, n)?;
        if let Some(y_clean) = &report.y_clean {
            check_samples("y_clean", y_clean, n)?;
        }
        if report.iteration == 0 {
            return Err(ilc_core::Error::BadIteration(0).into());
        }
        if let Some(name) = &report.task {
            let task = self.task_named(name)?;
            if task.id != self.tasks.current {
                return Err(Error::NotCurrentTask {
                    axis: self.id().to_string(),
                    task: name.clone(),
                    current: self.tasks.current().name.clone(),
                });
            }
        }
        let current = self.current.iteration;
        if report.iteration > current {
            return Err(Error::FutureIteration {
                axis: self.id().to_string(),
                got: report.iteration,
                current,
            });
        }
        if let Some(drive) = &report.drive {
            check_drive(drive, n).map_err(|(code, problem)| Error::BadDriveReport {
                axis: self.id().to_string(),
                iteration: report.iteration,
                code,
                problem,
            })?;
        }
        Ok(())
    }

    fn account(&mut self, record: &TrialRecord) {
        self.tasks.account(record.e_rms, record.outcome);
        self.tasks.start = None;
        let stats = &mut self.stats;
        let i = record.iteration;
        stats.trials_done = i;
        stats.last_y_hash = record.y_hash;
        if record.outcome == TrialOutcome::Failed {
            // Its y says nothing about the error the input gives: no E_rms figure, stage or
            // stop rule counts it.
            return;
        }
        stats.last_e_rms = Some(record.e_rms);
        // The best is over learned trials: the guard compares with it.
        if matches!(
            record.outcome,
            TrialOutcome::Learned | TrialOutcome::Restarted
        ) {
            stats.best_e_rms = Some(
                stats
                    .best_e_rms
                    .map_or(record.e_rms, |b| b.min(record.e_rms)),
            );
        }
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

/// Says so when a slew limit stops at the trial boundary because the axis does not say how its
/// trials join.
fn warn_unchecked_boundary(config: &AxisConfig) {
    if config.limits.max_slew.is_some() && config.limits.boundary.is_none() {
        tracing::warn!(
            axis = config.id,
            "max_slew is not checked across the trial boundary: set limits.boundary to \
             \"periodic\" or \"from-rest\" (with u_rest) to say how the drive joins trials"
        );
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
    for (what, units) in [
        ("units", &config.units),
        ("input_units", &config.input_units),
    ] {
        if let Some(units) = units {
            ilc_proto::check_units(what, units)
                .map_err(|m| Error::InvalidAxis(format!("axis {:?}: {m}", config.id)))?;
        }
    }
    if let Some(t) = config.stop.target_rms {
        if !(t.is_finite() && t >= 0.0) {
            return bad(format!("target_rms must be finite and >= 0, got {t}"));
        }
    }
    Ok(())
}

/// A drive's report must have a message of at most [`MAX_DRIVE_MESSAGE_LEN`] bytes and, if it
/// has timestamps, one per sample, finite and non-decreasing. The error's code says which.
fn check_drive(drive: &DriveReport, n: usize) -> Result<(), (ErrorCode, String)> {
    if drive.message.len() > MAX_DRIVE_MESSAGE_LEN {
        return Err((
            ErrorCode::Malformed,
            format!(
                "its message has {} bytes, more than the limit of {MAX_DRIVE_MESSAGE_LEN}",
                drive.message.len()
            ),
        ));
    }
    let Some(t) = &drive.timestamps else {
        return Ok(());
    };
    if t.len() != n {
        return Err((
            ErrorCode::WrongLength,
            format!("it has {} timestamps for {n} samples", t.len()),
        ));
    }
    if let Some(k) = t.iter().position(|v| !v.is_finite()) {
        return Err((
            ErrorCode::NonFinite,
            format!("its timestamp {k} is {}", t[k]),
        ));
    }
    if let Some(k) = t.windows(2).position(|w| w[1] < w[0]) {
        return Err((
            ErrorCode::Malformed,
            format!(
                "its timestamps go back at sample {}: {} after {}",
                k + 1,
                t[k + 1],
                t[k]
            ),
        ));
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
    use ilc_proto::{Boundary, Guard, Limits, ReferenceSpec, StageBounds, StopRule, SweepEnd};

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
            limits: ilc_proto::Limits::default(),
            guard: ilc_proto::Guard::default(),
            detector: None,
            units: None,
            input_units: None,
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
            drive: None,
            y,
            task: None,
        }
    }

    /// Handles `report`, expecting a new trial.
    pub(crate) fn learn(axis: &mut Axis, report: &TrialReport) -> TrialRecord {
        match axis.handle_report(report, 42).unwrap() {
            Outcome::Accepted { record, .. } => record,
            other => panic!("iteration {} was not learned: {other:?}", report.iteration),
        }
    }

    fn axis() -> Axis {
        Axis::create(config("a", StopRule::default())).unwrap()
    }

    #[test]
    fn an_initial_input_drives_trial_1_projected_onto_the_limits_and_the_law_learns_from_it() {
        let mut c = config("a", StopRule::default());
        c.limits = Limits {
            u_max: Some(0.5),
            max_slew: Some(0.2),
            boundary: Some(Boundary::Periodic),
            ..Limits::default()
        };
        let n = 64;
        let wanted: Vec<f64> = (0..n).map(|k| 0.8 * (k as f64 * 0.3).sin()).collect();
        let mut a = Axis::create_with_input(c.clone(), 1, wanted.clone()).unwrap();
        let sent = a.current().u.clone();
        assert_eq!(a.envelope.check(&sent, None), Ok(()));
        assert_ne!(sent, wanted);
        let clamp = a.current().clamp.expect("the projection moved it");
        assert!(clamp.max_shift > 0.29, "{clamp:?}");
        assert_eq!((a.status().clamps.inputs, a.current().iteration), (1, 1));
        // Where it met the limits it is sent as given.
        let inside: Vec<f64> = wanted.iter().map(|v| v * 0.1).collect();
        let b = Axis::create_with_input(c.clone(), 1, inside.clone()).unwrap();
        assert_eq!((b.current().u.clone(), b.current().clamp), (inside, None));
        assert_eq!(b.status().clamps.inputs, 0);
        // It learns on from what was driven, within the limits.
        let report = report(&a);
        assert_eq!(learn(&mut a, &report).iteration, 1);
        assert_eq!(a.current().iteration, 2);
        assert_eq!(a.envelope.check(&a.current().u, Some(&sent)), Ok(()));
        // Refused, nothing made: the wrong length, a NaN.
        for (bad, code) in [
            (vec![0.0; n - 1], ErrorCode::WrongLength),
            (vec![f64::NAN; n], ErrorCode::NonFinite),
        ] {
            let err = Axis::create_with_input(c.clone(), 1, bad).err().unwrap();
            assert_eq!(err.code(), code, "{err}");
            assert!(err.to_string().contains("initial input"), "{err}");
        }
    }

    #[test]
    fn the_plant_estimate_is_the_laws_and_none_for_an_inversion_law_or_before_a_trial() {
        let mut c = config("a", StopRule::default());
        let inversion = Axis::create(c.clone()).unwrap();
        let err = inversion.plant_estimate().unwrap_err();
        assert_eq!(err.code(), ErrorCode::NoModel);
        assert!(err.to_string().contains("ag-frf and ag-lifted do"), "{err}");
        c.law = ilc_core::law::grammar::preset("ag-frf").unwrap();
        let mut a = Axis::create(c).unwrap();
        let err = a.plant_estimate().unwrap_err();
        assert!(err.to_string().contains("learned no trial"), "{err}");
        let report = report(&a);
        learn(&mut a, &report);
        let frf = a.plant_estimate().unwrap();
        assert_eq!((frf.n, frf.bins.len(), frf.trials), (64, 33, 1.0));
        assert_eq!((frf.law.as_str(), frf.sample_period), ("ag-frf", 1e-3));
    }

    #[test]
    fn units_are_shown_in_status_and_bad_ones_refused() {
        let mut c = config("a", StopRule::default());
        c.units = Some("mm".into());
        c.input_units = Some("V".into());
        let s = Axis::create(c.clone()).unwrap().status();
        assert_eq!(
            (s.units.as_deref(), s.input_units.as_deref()),
            (Some("mm"), Some("V"))
        );
        c.input_units = Some("volts\t".into());
        let err = Axis::create(c).err().unwrap();
        assert_eq!(err.code(), ErrorCode::InvalidConfig);
        assert!(err.to_string().contains("input_units"), "{err}");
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
    fn older_report_is_judged_by_its_recorded_hash() {
        let mut a = axis();
        let r1 = report(&a);
        let first = learn(&mut a, &r1);
        let r2 = report(&a);
        learn(&mut a, &r2);
        assert_eq!(a.current().iteration, 3);
        let before = a.stored().unwrap();
        // The axis does not hold trial 1's hash: the caller reads it from the store.
        assert_eq!(
            a.handle_report(&r1, 0).unwrap(),
            Outcome::Older { iteration: 1 }
        );
        assert_eq!(first.y_hash, Some(y_hash(&r1.y)));
        assert_eq!(a.judge_resend(&r1, first.y_hash), Outcome::Current);
        // A record from before protocol 4 has no hash: a resend, as it always was.
        let mut other = r1.clone();
        other.y[0] += 1e-3;
        assert_eq!(a.judge_resend(&other, None), Outcome::Current);
        assert_eq!(a.stored().unwrap(), before);
        assert_eq!(
            a.judge_resend(&other, first.y_hash),
            Outcome::Conflict {
                trial: 1,
                conflicts: 1
            }
        );
        assert_eq!((a.current().iteration, a.status().iteration), (3, 2));
    }

    /// A second plant's report for the last trial: refused, counted, and nothing else moves —
    /// the law's state and the current input bit for bit; the first plant's resend is still
    /// answered as before, and the count is stored with the axis.
    #[test]
    fn a_conflicting_report_is_refused_counted_and_changes_nothing_else() {
        let mut a = axis();
        let r1 = report(&a);
        learn(&mut a, &r1);
        let law = a.law.save_state().unwrap();
        let input = a.current().clone();
        let mut second = r1.clone();
        second.y[5] = -second.y[5];
        second.drive = Some(DriveReport::default());
        for n in 1..=2 {
            assert_eq!(
                a.handle_report(&second, 50).unwrap(),
                Outcome::Conflict {
                    trial: 1,
                    conflicts: n
                }
            );
        }
        assert_eq!(a.law.save_state().unwrap(), law);
        assert_eq!(*a.current(), input);
        assert_eq!(a.status().conflicts, 2);
        assert_eq!((a.status().iteration, a.status().trials_done), (1, 1));
        assert_eq!(a.handle_report(&r1, 51).unwrap(), Outcome::Current);
        assert_eq!(*a.current(), input);
        let restored = Axis::restore(&a.stored().unwrap()).unwrap();
        assert_eq!(restored.status().conflicts, 2);
        assert_eq!(restored.stats.last_y_hash, Some(y_hash(&r1.y)));
        // A reset starts the count again.
        assert_eq!(a.reset_state().unwrap().status().conflicts, 0);
    }

    fn failed(mut r: TrialReport, status: u32) -> TrialReport {
        r.drive = Some(DriveReport {
            status,
            failed: true,
            message: "e-stop".into(),
            ..DriveReport::default()
        });
        r
    }

    /// Runs are numbered up to MAX_RUNS; the reset past it is refused and changes nothing.
    #[test]
    fn a_reset_past_the_last_run_is_refused() {
        let mut a = axis();
        a.stats.run = ilc_proto::MAX_RUNS as u64 - 1;
        assert_eq!(a.reset_state().unwrap().run(), ilc_proto::MAX_RUNS as u64);
        a.stats.run = ilc_proto::MAX_RUNS as u64;
        let Err(err) = a.reset_state() else {
            panic!("a reset past MAX_RUNS was accepted");
        };
        assert_eq!(err.code(), ilc_proto::ErrorCode::TooManyRuns);
        assert_eq!(a.run(), ilc_proto::MAX_RUNS as u64);
    }

    /// A failed trial is recorded with the drive's status and never learned: the law, the
    /// best E_rms, the stage sums and the guard never see it, and the same input goes out
    /// again for the next iteration.
    #[test]
    fn a_failed_trial_is_recorded_not_learned_and_its_input_sent_again() {
        let guard = Guard {
            diverge_factor: Some(2.0),
            abort_rms: Some(3.0),
            gain_drop: None,
        };
        let mut a = limited(Limits::default(), guard);
        for _ in 0..3 {
            let r = report(&a);
            learn(&mut a, &r);
        }
        let law = a.law.save_state().unwrap();
        let (input, stats) = (a.current().clone(), a.stats.clone());
        // A drive that tripped: y is nothing like a trial, far past the guard's limits.
        let mut bad = failed(report(&a), 0x8001);
        bad.y.iter_mut().for_each(|v| *v = 100.0);
        let record = learn(&mut a, &bad);
        assert_eq!(
            a.driven_input(),
            input.u,
            "the signals' u is not the input driven"
        );
        assert_eq!(record.outcome, TrialOutcome::Failed);
        assert_eq!((record.iteration, record.drive_status), (4, Some(0x8001)));
        assert_eq!(record.e_rms, rms_error(a.law.reference(), &bad.y));
        assert_eq!((record.gain, record.clamp), (None, None));
        assert_eq!(a.law.save_state().unwrap(), law);
        assert_eq!(a.current().iteration, 5);
        assert_eq!(a.current().u, input.u);
        assert_eq!(a.current().e_rms, Some(record.e_rms));
        assert_eq!(a.status().held, None, "the guard was consulted");
        assert_eq!(
            a.stats,
            Stats {
                trials_done: 4,
                last_y_hash: Some(y_hash(&bad.y)),
                ..stats
            }
        );
        // Driven again as trial 5, it is learned like any other.
        let r5 = report(&a);
        assert_eq!(learn(&mut a, &r5).outcome, TrialOutcome::Learned);
        assert_eq!(a.driven_input(), input.u);
        assert_ne!(a.current().u, input.u);
        assert_ne!(a.law.save_state().unwrap(), law);
    }

    #[test]
    fn a_failed_trial_of_a_held_axis_keeps_the_hold_and_the_input() {
        let mut a = axis();
        let r = report(&a);
        learn(&mut a, &r);
        a.hold(5).unwrap();
        let input = a.current().clone();
        let r = failed(report(&a), 9);
        let record = learn(&mut a, &r);
        assert_eq!(record.outcome, TrialOutcome::Failed);
        assert_eq!(a.current().u, input.u);
        assert_eq!(a.current().held, input.held);
        assert!(a.status().held.is_some());
    }

    #[test]
    fn the_drive_status_is_recorded_for_every_report_that_carries_one() {
        let mut a = axis();
        let mut r = report(&a);
        r.drive = Some(DriveReport {
            status: 17,
            ..DriveReport::default()
        });
        let record = learn(&mut a, &r);
        assert_eq!(
            (record.outcome, record.drive_status),
            (TrialOutcome::Learned, Some(17))
        );
        let r = report(&a);
        assert_eq!(learn(&mut a, &r).drive_status, None);
    }

    #[test]
    fn bad_drive_reports_are_refused_naming_the_problem_and_change_nothing() {
        use ilc_proto::ErrorCode::*;
        let mut a = axis();
        let r1 = report(&a);
        learn(&mut a, &r1);
        let before = a.stored().unwrap();
        let n = a.law.reference().len();
        let good = DriveReport {
            timestamps: Some((0..n).map(|k| k as f64 * 1e-3).collect()),
            message: "m".repeat(MAX_DRIVE_MESSAGE_LEN),
            ..DriveReport::default()
        };
        let with = |f: &dyn Fn(&mut DriveReport)| {
            let mut d = good.clone();
            f(&mut d);
            TrialReport {
                drive: Some(d),
                ..report(&a)
            }
        };
        let cases = [
            (with(&|d| d.message.push('m')), Malformed, "257 bytes"),
            (
                with(&|d| {
                    d.timestamps.as_mut().unwrap().pop();
                }),
                WrongLength,
                "63 timestamps for 64 samples",
            ),
            (
                with(&|d| d.timestamps.as_mut().unwrap()[9] = f64::NAN),
                NonFinite,
                "timestamp 9 is NaN",
            ),
            (
                with(&|d| d.timestamps.as_mut().unwrap()[9] = 0.0),
                Malformed,
                "go back at sample 9",
            ),
        ];
        for (bad, code, says) in cases {
            let err = a
                .handle_report(&bad, 0)
                .expect_err("bad drive report accepted");
            assert_eq!(err.code(), code, "{err}");
            let text = err.to_string();
            assert!(text.contains(says) && text.contains("trial 2"), "{text}");
            assert_eq!(a.stored().unwrap(), before);
        }
        // The longest message and equal timestamps are fine.
        let mut fine = good.clone();
        fine.timestamps.as_mut().unwrap()[1] = 0.0;
        let ok = TrialReport {
            drive: Some(fine),
            ..report(&a)
        };
        assert_eq!(learn(&mut a, &ok).iteration, 2);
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

    fn limited(limits: Limits, guard: Guard) -> Axis {
        let mut c = config("a", StopRule::default());
        c.law = ilc_core::law::grammar::preset("mfiic").unwrap();
        c.limits = limits;
        c.guard = guard;
        Axis::create(c).unwrap()
    }

    /// A plant with gain 8: MFIIC's inverse step then proposes r/8, well inside ±0.5 — but
    /// the first input r (amplitude 1) is not.
    fn strong_report(axis: &Axis, gain: f64) -> TrialReport {
        let y: Vec<f64> = circular_plant(&axis.current().u)
            .iter()
            .map(|v| gain * v)
            .collect();
        TrialReport {
            axis: axis.id().into(),
            iteration: axis.current().iteration,
            y_clean: None,
            drive: None,
            y,
            task: None,
        }
    }

    #[test]
    fn every_input_meets_the_limits_and_the_law_learns_what_was_sent() {
        let limits = Limits {
            u_min: Some(-0.5),
            u_max: Some(0.5),
            max_slew: Some(0.3),
            max_change_rms: Some(0.2),
            boundary: None,
            u_rest: None,
        };
        let mut a = limited(limits, Guard::default());
        let envelope = Envelope::new(&limits).unwrap();
        // The reference itself is projected for trial 1, and the law is told.
        assert!(a.current().clamp.is_some());
        assert_eq!(envelope.check(&a.current().u, None), Ok(()));
        let mut previous = a.current().u.clone();
        for _ in 0..20 {
            let r = strong_report(&a, 8.0);
            let record = learn(&mut a, &r);
            assert_eq!(record.outcome, TrialOutcome::Learned);
            assert_eq!(envelope.check(&a.current().u, Some(&previous)), Ok(()));
            assert_eq!(record.clamp, a.current().clamp);
            previous = a.current().u.clone();
        }
        let clamps = a.status().clamps;
        assert!(clamps.inputs >= 2 && clamps.samples > 0, "{clamps:?}");
        // The law's state is what was sent: a restored axis continues identically.
        let mut b = Axis::restore(&a.stored().unwrap()).unwrap();
        let r = strong_report(&a, 8.0);
        assert_eq!(learn(&mut a, &r), learn(&mut b, &r));
        assert_eq!(a.current(), b.current());
    }

    #[test]
    fn limits_never_reached_change_nothing_bit_for_bit() {
        let wide = Limits {
            u_min: Some(-100.0),
            u_max: Some(100.0),
            max_slew: Some(100.0),
            max_change_rms: Some(100.0),
            boundary: None,
            u_rest: None,
        };
        let mut a = limited(wide, Guard::default());
        let mut b = limited(Limits::default(), Guard::default());
        for _ in 0..10 {
            let r = report(&a);
            let (ra, rb) = (learn(&mut a, &r), learn(&mut b, &r));
            assert_eq!(ra, rb);
            assert_eq!(a.current(), b.current());
        }
        assert_eq!(a.status().clamps, ClampTotals::default());
        assert_eq!(a.status().limited, None);
    }

    #[test]
    fn an_axis_whose_every_input_the_limits_change_shows_which_bind_after_ten_trials() {
        let tight = Limits {
            u_min: Some(-0.5),
            u_max: Some(0.5),
            ..Limits::default()
        };
        let mut a = limited(tight, Guard::default());
        // A plant with gain 0.1: MFIIC's inverse asks for 10·r, far beyond ±0.5, every time.
        for trial in 1..=LIMITED_AFTER {
            assert_eq!(a.status().limited, None, "after {} trials", trial - 1);
            let r = strong_report(&a, 0.1);
            assert!(learn(&mut a, &r).clamp.is_some());
        }
        let binding = a
            .status()
            .limited
            .expect("limited after ten clamped inputs");
        assert!(
            binding.u_max && binding.u_min && !binding.max_slew,
            "{binding:?}"
        );
        // One input the law proposes inside the limits ends it: a strong plant asks for r/8.
        let r = strong_report(&a, 8.0);
        let record = learn(&mut a, &r);
        assert_eq!(record.clamp, None);
        assert_eq!(a.status().limited, None);
    }

    #[test]
    fn a_forged_report_holds_the_axis_and_rolls_back_to_the_best_input() {
        let guard = Guard {
            diverge_factor: Some(3.0),
            abort_rms: Some(5.0),
            gain_drop: None,
        };
        let mut a = limited(Limits::default(), guard);
        for _ in 0..4 {
            let r = report(&a);
            learn(&mut a, &r);
        }
        let best = a.stats.best_input.clone().unwrap();
        let law_before = a.law.save_state().unwrap();
        // A sensor that failed: y = 1e-7·r.
        let mut forged = report(&a);
        forged.y = a.law.reference().iter().map(|v| 1e-7 * v).collect();
        let Outcome::Accepted { record, event } = a.handle_report(&forged, 7).unwrap() else {
            panic!("the forged report was not accepted");
        };
        assert_eq!(record.outcome, TrialOutcome::Tripped);
        let Some(AxisEvent::Held(hold)) = event else {
            panic!("no hold: {event:?}");
        };
        assert!(matches!(hold.reason, HoldReason::Diverged { .. }), "{hold}");
        assert_eq!((hold.trial, hold.rollback_to), (5, Some(best.iteration)));
        assert_eq!(a.current().u, best.u);
        assert_eq!(a.current().held, Some(hold));
        assert_eq!(a.status().held, Some(hold));
        // Not learned: the law's sums are as before, only its input is the rolled-back one.
        let mut relearned = Axis::restore(&a.stored().unwrap()).unwrap();
        relearned.law.restore_state(&law_before).unwrap();
        relearned.law.set_input(&best.u).unwrap();
        assert_eq!(
            relearned.law.save_state().unwrap(),
            a.law.save_state().unwrap()
        );

        // Held: trials are recorded, not learned, and the held input stays.
        let r = report(&a);
        let record = learn(&mut a, &r);
        assert_eq!(record.outcome, TrialOutcome::Held);
        assert_eq!(a.current().u, best.u);
        assert_eq!(a.current().iteration, 7);
        assert!(a.hold(0).is_err(), "held twice");
        // Resumed: the next trial is learned from the held input.
        assert!(matches!(
            a.resume(9),
            Ok(AxisEvent::Resumed { iteration: 7, .. })
        ));
        assert!(a.resume(9).is_err(), "resumed twice");
        let r = report(&a);
        assert_eq!(learn(&mut a, &r).outcome, TrialOutcome::Learned);
        assert_eq!(a.current().held, None);
    }

    #[test]
    fn a_rollback_stays_within_the_trust_region() {
        let limits = Limits {
            max_change_rms: Some(0.05),
            ..Limits::default()
        };
        let guard = Guard {
            abort_rms: Some(0.5),
            ..Guard::default()
        };
        let mut a = limited(limits, guard);
        let envelope = Envelope::new(&limits).unwrap();
        for _ in 0..6 {
            let r = report(&a);
            learn(&mut a, &r);
        }
        let best = a.stats.best_input.clone().unwrap();
        let mut bad = report(&a);
        bad.y.iter_mut().for_each(|v| *v += 10.0);
        let mut previous = a.current().u.clone();
        learn(&mut a, &bad);
        assert!(a.status().held.is_some());
        // Each held trial moves toward the best input by at most the trust region.
        for _ in 0..200 {
            assert_eq!(envelope.check(&a.current().u, Some(&previous)), Ok(()));
            previous = a.current().u.clone();
            let r = report(&a);
            learn(&mut a, &r);
        }
        let gap = rms_error(&a.current().u, &best.u);
        assert!(gap < 1e-9, "the rollback did not arrive: {gap}");
    }

    #[test]
    fn bad_limits_and_guards_are_refused_naming_the_setting() {
        for (limits, guard, name) in [
            (
                Limits {
                    max_slew: Some(-1.0),
                    ..Limits::default()
                },
                Guard::default(),
                "max_slew",
            ),
            (
                Limits::default(),
                Guard {
                    diverge_factor: Some(0.5),
                    ..Guard::default()
                },
                "diverge_factor",
            ),
        ] {
            let mut c = config("a", StopRule::default());
            c.limits = limits;
            c.guard = guard;
            let err = Axis::create(c).err().unwrap();
            assert_eq!(err.code(), ilc_proto::ErrorCode::InvalidConfig);
            assert!(err.to_string().contains(name), "{err}");
        }
    }

    #[test]
    fn a_plant_that_changes_is_detected_recorded_and_learned_again() {
        let mut c = config("a", StopRule::default());
        c.law = ilc_core::law::grammar::preset("ag-frf").unwrap();
        c.detector = Some(ilc_proto::DetectorConfig::default());
        let mut a = Axis::create(c).unwrap();
        let mut before = 0.0;
        for _ in 0..40 {
            let r = strong_report(&a, 1.0);
            let record = learn(&mut a, &r);
            assert_eq!(record.outcome, TrialOutcome::Learned, "a false alarm");
            before = record.e_rms;
        }
        // The plant's gain halves at trial 41.
        let mut detected = None;
        for _ in 0..10 {
            let r = strong_report(&a, 0.5);
            let Outcome::Accepted { record, event } = a.handle_report(&r, 1).unwrap() else {
                panic!("not accepted");
            };
            if let Some(event) = event {
                assert_eq!(record.outcome, TrialOutcome::Restarted);
                assert!(
                    matches!(event, AxisEvent::PlantChanged { trial, .. } if trial == record.iteration)
                );
                detected = Some(record.iteration);
                break;
            }
        }
        let at = detected.expect("the change was not detected within 10 trials");
        assert!(at <= 45, "detected only at trial {at}");
        // The detector's state is stored with the axis: a restored axis goes on identically.
        let mut b = Axis::restore(&a.stored().unwrap()).unwrap();
        let mut after = f64::INFINITY;
        for _ in 0..30 {
            let r = strong_report(&a, 0.5);
            let (ra, rb) = (learn(&mut a, &r), learn(&mut b, &r));
            assert_eq!(ra, rb);
            after = ra.e_rms;
        }
        assert!(
            after <= 1.05 * before.max(1e-9),
            "E_rms {after:.3e} vs {before:.3e} before"
        );
    }

    fn max_abs(u: &[f64]) -> f64 {
        u.iter().fold(0.0, |m, v| m.max(v.abs()))
    }

    /// The numbers: with max_change_rms = 0.1, the first input after a reset changed
    /// by an RMS of 1.54. Now every input steps within 0.1 from the last one sent toward the
    /// new start, recorded and not learned, and learning starts from the start itself.
    #[test]
    fn a_reset_moves_to_the_new_start_within_the_trust_region() {
        let limits = Limits {
            u_min: Some(-3.0),
            u_max: Some(3.0),
            max_change_rms: Some(0.1),
            ..Limits::default()
        };
        let envelope = Envelope::new(&limits).unwrap();
        let mut a = limited(limits, Guard::default());
        // A weak plant: the law pushes the input well away from r.
        for _ in 0..40 {
            let r = strong_report(&a, 0.3);
            learn(&mut a, &r);
        }
        let start = a.law.reference().to_vec();
        let gap = rms_error(&a.current().u, &start);
        assert!(gap > 0.5, "the input stayed near r: {gap}");
        let mut previous = a.current().u.clone();
        let mut b = a.reset_state().unwrap();
        assert_eq!((b.run(), b.current().iteration), (2, 1));
        let mut steps = 0;
        while b.current().u != start {
            assert_eq!(envelope.check(&b.current().u, Some(&previous)), Ok(()));
            previous = b.current().u.clone();
            let r = strong_report(&b, 1.0);
            let record = learn(&mut b, &r);
            assert_eq!(
                record.outcome,
                TrialOutcome::Held,
                "learned before the start"
            );
            steps += 1;
            assert!(steps < 100, "never arrived");
        }
        assert_eq!(envelope.check(&b.current().u, Some(&previous)), Ok(()));
        assert!(
            steps >= (gap / 0.1) as usize,
            "{steps} steps for a gap of {gap}"
        );
        // The trial driven with the start is the first one learned, as in a fresh run.
        let r = strong_report(&b, 1.0);
        assert_eq!(learn(&mut b, &r).outcome, TrialOutcome::Learned);
        // A restart in the middle of the way goes on the same way.
        let mut c = a.reset_state().unwrap();
        let r = strong_report(&c, 1.0);
        learn(&mut c, &r);
        let mut d = Axis::restore(&c.stored().unwrap()).unwrap();
        let r = strong_report(&c, 1.0);
        assert_eq!(learn(&mut c, &r), learn(&mut d, &r));
        assert_eq!(c.current(), d.current());
        // Without a trust region the new run starts at r at once, as before.
        let mut free = limited(Limits::default(), Guard::default());
        let r = strong_report(&free, 0.3);
        learn(&mut free, &r);
        assert_eq!(free.reset_state().unwrap().current().u, start);
    }

    /// The dead sensor: y = 1e-7·r from trial 1 never diverges from its own best, and
    /// without gain_drop the law drives the input to its limits. With it the axis holds at
    /// once and the input stays where it was.
    #[test]
    fn a_dead_sensor_holds_the_axis_at_once() {
        let limits = Limits {
            u_min: Some(-2.0),
            u_max: Some(2.0),
            max_change_rms: Some(0.5),
            ..Limits::default()
        };
        let dead = |a: &Axis| TrialReport {
            axis: a.id().into(),
            iteration: a.current().iteration,
            y: a.law.reference().iter().map(|v| 1e-7 * v).collect(),
            y_clean: None,
            drive: None,
            task: None,
        };
        let mut unguarded = limited(
            limits,
            Guard {
                diverge_factor: Some(3.0),
                ..Guard::default()
            },
        );
        for _ in 0..10 {
            let r = dead(&unguarded);
            assert_eq!(learn(&mut unguarded, &r).outcome, TrialOutcome::Learned);
        }
        assert!(
            max_abs(&unguarded.current().u) > 1.99,
            "the law did not run away"
        );

        let guard = Guard {
            diverge_factor: Some(3.0),
            gain_drop: Some(10.0),
            ..Guard::default()
        };
        let mut a = limited(limits, guard);
        let first = a.current().u.clone();
        let r = dead(&a);
        let Outcome::Accepted { record, event } = a.handle_report(&r, 1).unwrap() else {
            panic!("not accepted");
        };
        assert_eq!(record.outcome, TrialOutcome::Tripped);
        let Some(AxisEvent::Held(hold)) = event else {
            panic!("no hold: {event:?}");
        };
        assert!(
            matches!(hold.reason, HoldReason::GainDropped { gain, estimate, gain_drop }
                if gain < 1e-6 && estimate == 1.0 && gain_drop == 10.0),
            "{hold}"
        );
        assert!(hold.to_string().contains("gain dropped"), "{hold}");
        for _ in 0..20 {
            let r = dead(&a);
            assert_eq!(learn(&mut a, &r).outcome, TrialOutcome::Held);
            assert_eq!(a.current().u, first);
        }
        // A live plant (gain about 0.75) never trips it.
        let gain_only = Guard {
            gain_drop: Some(10.0),
            ..Guard::default()
        };
        let mut live = limited(limits, gain_only);
        for _ in 0..30 {
            let r = strong_report(&live, 1.0);
            assert_eq!(learn(&mut live, &r).outcome, TrialOutcome::Learned);
        }
    }

    /// Limits tightened from ±3 to ±1 (the issue's): the current input is projected at once,
    /// and every input after it meets the new limits, trust region included.
    #[test]
    fn tightened_limits_take_effect_at_once() {
        let wide = Limits {
            u_min: Some(-3.0),
            u_max: Some(3.0),
            max_change_rms: Some(0.5),
            ..Limits::default()
        };
        let mut a = limited(wide, Guard::default());
        for _ in 0..20 {
            let r = strong_report(&a, 0.3);
            learn(&mut a, &r);
        }
        assert!(max_abs(&a.current().u) > 1.5, "{}", max_abs(&a.current().u));
        let tight = Limits {
            u_min: Some(-1.0),
            u_max: Some(1.0),
            max_slew: Some(0.5),
            max_change_rms: Some(0.1),
            boundary: Some(Boundary::Periodic),
            u_rest: None,
        };
        let guard = Guard {
            gain_drop: Some(10.0),
            ..Guard::default()
        };
        let clamp = a.set_limits(tight, guard).unwrap();
        assert!(clamp.is_some_and(|c| c.samples > 0));
        let envelope = Envelope::new(&tight).unwrap();
        assert_eq!(envelope.check(&a.current().u, None), Ok(()));
        assert_eq!((a.status().limits, a.status().guard), (tight, guard));
        assert_eq!(a.config().limits, tight);
        let mut previous = a.current().u.clone();
        for _ in 0..10 {
            let r = strong_report(&a, 0.3);
            learn(&mut a, &r);
            assert_eq!(envelope.check(&a.current().u, Some(&previous)), Ok(()));
            previous = a.current().u.clone();
        }
        // Stored and restored with them.
        let b = Axis::restore(&a.stored().unwrap()).unwrap();
        assert_eq!(b.config().limits, tight);
    }

    #[test]
    fn bad_limits_and_guards_set_live_are_refused_and_change_nothing() {
        let mut a = limited(Limits::default(), Guard::default());
        let r = report(&a);
        learn(&mut a, &r);
        let before = a.stored().unwrap();
        let box_ = Limits {
            u_min: Some(-1.0),
            u_max: Some(1.0),
            max_slew: Some(0.1),
            ..Limits::default()
        };
        for (limits, guard, name) in [
            (
                box_,
                Guard {
                    gain_drop: Some(1.0),
                    ..Guard::default()
                },
                "gain_drop",
            ),
            (
                Limits {
                    boundary: Some(Boundary::FromRest),
                    u_rest: Some(2.0),
                    ..box_
                },
                Guard::default(),
                "u_rest = 2 is outside",
            ),
            (
                Limits {
                    boundary: Some(Boundary::Periodic),
                    u_rest: Some(0.0),
                    ..box_
                },
                Guard::default(),
                "from-rest",
            ),
            (
                Limits {
                    u_min: Some(2.0),
                    ..box_
                },
                Guard::default(),
                "u_min",
            ),
        ] {
            let err = a.set_limits(limits, guard).unwrap_err();
            assert_eq!(err.code(), ilc_proto::ErrorCode::InvalidConfig);
            assert!(err.to_string().contains(name), "{err}");
            assert_eq!(a.stored().unwrap(), before);
        }
    }
}
