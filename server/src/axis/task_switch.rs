//! An axis's tasks ([`crate::tasks`]): adding and removing them, and switching between them.
//!
//! A switch is a change of input like a reset's, and keeps every limit the same way. The new
//! task's input — its own learned one, or the law's warm start from its model of the plant
//! ([`ilc_core::law::Law::switch_task`]) — is projected onto the limits; then, where the trust
//! region (or the slew across the trial boundary) does not reach it from the last input sent,
//! the axis steps toward it within the limits, trials recorded and not learned, and learning
//! starts with the trial driven with it. The guard's best trial, its gain estimate and the
//! change detector are the task's own: another trajectory's figures would trip or mislead them.

use ilc_core::guard::GainEstimate;
use ilc_core::law::change::ChangeDetector;
use ilc_core::reference;
use ilc_proto::{NextInput, ReferenceSpec};

use super::{Axis, Limited};
use crate::tasks::{start_note, Parked, Task};
use crate::Error;

impl Axis {
    /// The task called `name`, or [`Error::UnknownTask`] listing the axis's tasks.
    pub(super) fn task_named(&self, name: &str) -> Result<&Task, Error> {
        self.tasks.find(name).ok_or_else(|| Error::UnknownTask {
            axis: self.id().to_string(),
            task: name.to_string(),
            tasks: self.tasks.names(),
        })
    }

    /// The reference `task` tracks.
    fn reference_of<'a>(&'a self, task: &'a Task) -> &'a ReferenceSpec {
        task.reference.as_ref().unwrap_or(&self.config.reference)
    }

    /// The reference of the task whose id is `id`; `None` for a task removed since.
    pub fn task_reference(&self, id: u32) -> Option<ReferenceSpec> {
        self.tasks.by_id(id).map(|t| self.reference_of(t).clone())
    }

    pub fn has_task(&self, name: &str) -> bool {
        self.tasks.find(name).is_some()
    }

    /// Projects onto the current limits every input the axis keeps to send later: the best
    /// input (the rollback's target) and each other task's input and best input. Each was
    /// projected onto the limits of its day; new limits must hold for it too, and a restore
    /// refuses one that does not ([`Axis::check_parked`]).
    pub(super) fn project_kept_inputs(&mut self) {
        let envelope = &mut self.envelope;
        let kept = self.stats.best_input.iter_mut().map(|b| &mut b.u).chain(
            self.tasks
                .tasks
                .iter_mut()
                .filter_map(|t| t.parked.as_mut())
                .flat_map(|p| {
                    std::iter::once(&mut p.input).chain(p.best_input.iter_mut().map(|b| &mut b.u))
                }),
        );
        for u in kept {
            if let Err(e) = envelope.project(u, None) {
                tracing::error!(axis = %self.config.id, "a kept input cannot be projected: {e}");
            }
        }
    }

    /// A restored axis's other tasks' inputs must meet its limits, as its own must
    /// ([`Axis::restore`]): one that does not is damage, and takes the axis out of service.
    pub(super) fn check_parked(&self) -> Result<(), Error> {
        let n = self.law.len();
        for task in &self.tasks.tasks {
            let Some(parked) = &task.parked else {
                continue;
            };
            let inputs = std::iter::once(("input", &parked.input))
                .chain(parked.best_input.iter().map(|b| ("best input", &b.u)));
            for (what, u) in inputs {
                let violation = ilc_core::law::check_len(what, u, n)
                    .map_err(|e| e.to_string())
                    .and_then(|()| self.envelope.check(u, None).map_err(|v| v.to_string()));
                if let Err(violation) = violation {
                    return Err(Error::RestoredInput {
                        axis: self.id().to_string(),
                        iteration: self.current.iteration,
                        violation: format!("task {:?}'s {what}: {violation}", task.name),
                    });
                }
            }
        }
        Ok(())
    }

    /// The configuration, with the reference of task `name` in place of the first task's when
    /// one is named.
    pub fn definition(&self, name: Option<&str>) -> Result<ilc_proto::AxisConfig, Error> {
        let mut config = self.config.clone();
        if let Some(name) = name {
            config.reference = self.reference_of(self.task_named(name)?).clone();
        }
        Ok(config)
    }

    /// The task the axis is on.
    pub fn task(&self) -> &str {
        &self.tasks.current().name
    }

    /// Names the axis's first task `name` in place of `default` (the server file's first
    /// `[[axis.task]]`), before it has run.
    pub fn name_first_task(&mut self, name: &str) -> Result<(), Error> {
        ilc_proto::validate_task_name(name)?;
        self.tasks.current_mut().name = name.to_string();
        Ok(())
    }

    /// Adds task `name` tracking `reference`, which must have the axis's N and sample period.
    /// Refused, changing nothing: a bad or taken name, a bad reference, one of another N or
    /// T, or an axis with [`ilc_proto::MAX_TASKS`] tasks already.
    pub fn add_task(&mut self, name: &str, reference: ReferenceSpec) -> Result<(), Error> {
        ilc_proto::validate_task_name(name)?;
        let bad = |m: String| Error::InvalidAxis(format!("axis {:?}: {m}", self.id()));
        if self.tasks.find(name).is_some() {
            return Err(bad(format!("it has a task {name:?} already")));
        }
        if self.tasks.full() {
            return Err(bad(format!(
                "it has {} tasks, the most an axis holds",
                ilc_proto::MAX_TASKS
            )));
        }
        let n = self.law.len();
        let samples = reference::samples(&reference)?;
        if samples.len() != n {
            return Err(bad(format!(
                "task {name:?} has {} samples per trial, the axis {n}: every task of an axis \
                 shares its N",
                samples.len()
            )));
        }
        let (t, axis_t) = (
            reference.sample_period(),
            self.config.reference.sample_period(),
        );
        if t != axis_t {
            return Err(bad(format!(
                "task {name:?} has a sample period of {t} s, the axis {axis_t} s: every task of \
                 an axis shares its T"
            )));
        }
        self.tasks.add(name.to_string(), reference);
        Ok(())
    }

    /// Removes task `name`; its trials stay in the history under its id. Refused, changing
    /// nothing, for an unknown task and for the one the axis is on (its plant drives it).
    pub fn remove_task(&mut self, name: &str) -> Result<(), Error> {
        let id = self.task_named(name)?.id;
        if id == self.tasks.current {
            return Err(Error::AxisInUse(format!(
                "axis {:?}: task {name:?} is the one the axis is on, which its plant drives; \
                 switch the plant to another task first",
                self.id()
            )));
        }
        self.tasks.remove(id);
        Ok(())
    }

    /// The input task `name` learned last: the current input for the task the axis is on.
    pub fn task_input(&self, name: &str) -> Result<NextInput, Error> {
        let task = self.task_named(name)?;
        if task.id == self.tasks.current {
            return Ok(self.current.clone());
        }
        let parked = task.parked.as_ref().ok_or_else(|| Error::NoModel {
            axis: self.id().to_string(),
            why: format!("task {name:?} has not run in this run, so has learned no input"),
        })?;
        Ok(NextInput {
            u: parked.input.clone(),
            gain: None,
            e_rms: task.last_e_rms,
            clamp: None,
            held: None,
            ..self.current.clone()
        })
    }

    /// The id of task `name` if the axis is to switch to it, `None` if it is on it already.
    /// Refused: an unknown task, and a switch while the axis is held (a hold keeps the input
    /// it holds).
    pub fn task_to_switch_to(&self, name: &str) -> Result<Option<u32>, Error> {
        let task = self.task_named(name)?;
        if task.id == self.tasks.current {
            return Ok(None);
        }
        if let Some(hold) = &self.stats.held {
            return Err(Error::HoldState(format!(
                "axis {:?} is held ({hold}): resume it before it switches to task {name:?}",
                self.id()
            )));
        }
        Ok(Some(task.id))
    }

    /// Puts the axis on task `name` from the next trial on; `false` if it is on it already.
    /// Refused, changing nothing, as [`Axis::task_to_switch_to`] refuses; any other error is
    /// the law's or the projection's after the switch began, and the caller goes back to the
    /// stored state.
    pub fn switch_task(&mut self, name: &str) -> Result<bool, Error> {
        let Some(id) = self.task_to_switch_to(name)? else {
            return Ok(false);
        };
        let task = self.task_named(name)?;
        let (resumed, best_e_rms) = (task.parked.clone(), task.best_e_rms);
        let target = reference::samples(self.reference_of(task))?;
        let fresh_detector = match &resumed {
            Some(_) => None,
            None => self.config.detector.map(ChangeDetector::new).transpose()?,
        };
        let mut u = vec![0.0; target.len()];
        let start = self.law.switch_task(
            &target,
            resumed.as_ref().map(|p| p.input.as_slice()),
            &mut u,
        )?;
        if let ilc_core::law::TaskStart::Fresh { reason } = &start {
            tracing::info!(
                axis = self.id(),
                task = name,
                "the task starts from u = r: {reason}"
            );
        } else {
            tracing::info!(
                axis = self.id(),
                task = name,
                "switched to the task: {start:?}"
            );
        }
        // A task's input has no previous one on its own trajectory: the trust region is
        // kept below, from the input sent last.
        let clamp = self.envelope.project(&mut u, None)?;
        if let Some(clamp) = &clamp {
            self.stats.clamps.add(clamp);
            self.law.set_input(&u)?;
        }
        let stats = &mut self.stats;
        let leaving = Parked {
            // Mid-way to its start after a reset or a switch, the task's input is the start.
            input: stats.start.take().unwrap_or_else(|| self.current.u.clone()),
            best_input: stats.best_input.take(),
            detector: stats.detector.take(),
            gain_estimate: std::mem::take(&mut stats.gain_estimate),
        };
        self.tasks.current_mut().parked = Some(leaving);
        if let Some(task) = self.tasks.by_id_mut(id) {
            task.parked = None;
        }
        // The guard compares with the task's own best, which its counts keep.
        stats.best_e_rms = best_e_rms;
        (stats.best_input, stats.detector, stats.gain_estimate) = match resumed {
            Some(p) => (p.best_input, p.detector, p.gain_estimate),
            None => (None, fresh_detector, GainEstimate::default()),
        };
        self.tasks.current = id;
        self.tasks.start = Some(start_note(&start));
        self.limited = Limited::default();
        let last = std::mem::replace(&mut self.current.u, u);
        self.current.clamp = clamp;
        self.current.gain = None;
        self.start_from(&last);
        Ok(true)
    }
}

#[cfg(test)]
mod tests {
    use ilc_core::envelope::Envelope;
    use ilc_core::law::testing::circular_plant;
    use ilc_proto::{
        ErrorCode, Limits, StopRule, SweepEnd, TaskStart, TrialOutcome, TrialRecord, TrialReport,
        MAX_TASKS,
    };

    use super::*;
    use crate::axis::tests::{config, learn};

    fn chirp(f1: f64, n: usize, sample_period: f64) -> ReferenceSpec {
        ReferenceSpec::Chirp {
            amplitude: 0.5,
            f0: 0.0,
            f1,
            n,
            sample_period,
            sweep_end: SweepEnd::TrialEnd,
        }
    }

    /// An ag-frf axis (a law with a model of the plant) of N = 64 with a second task "b".
    fn two_tasks(limits: Limits) -> Axis {
        let mut c = config("a", StopRule::default());
        c.law = ilc_core::law::grammar::preset("ag-frf").unwrap();
        c.limits = limits;
        let mut axis = Axis::create(c).unwrap();
        axis.add_task("b", chirp(40.0, 64, 1e-3)).unwrap();
        axis
    }

    fn max_off(a: &[f64], b: &[f64]) -> f64 {
        a.iter()
            .zip(b)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max)
    }

    fn report(axis: &Axis, task: Option<&str>) -> TrialReport {
        TrialReport {
            axis: axis.id().into(),
            iteration: axis.current().iteration,
            y: circular_plant(&axis.current().u),
            y_clean: None,
            drive: None,
            task: task.map(str::to_string),
        }
    }

    fn trial(axis: &mut Axis) -> TrialRecord {
        let task = axis.task().to_string();
        let r = report(axis, Some(&task));
        learn(axis, &r)
    }

    #[test]
    fn each_task_resumes_its_own_input_and_its_records_say_how_it_started() {
        let mut axis = two_tasks(Limits::default());
        for _ in 0..5 {
            assert_eq!(trial(&mut axis).task, 0);
        }
        let a_next = axis.current().u.clone();
        assert!(axis.switch_task("b").unwrap());
        assert!(!axis.switch_task("b").unwrap(), "already on b");
        assert_eq!(axis.status().task, "b");
        // ag-frf inverts its model where b excites the plant: not u = r.
        let r_b = reference::samples(&chirp(40.0, 64, 1e-3)).unwrap();
        assert_ne!(axis.current().u, r_b);
        let first_b = trial(&mut axis);
        assert_eq!(first_b.task, 1);
        assert!(
            matches!(first_b.task_start, Some(TaskStart::Warm { .. })),
            "{:?}",
            first_b.task_start
        );
        assert_eq!(trial(&mut axis).task_start, None);
        axis.switch_task("default").unwrap();
        // a resumes where it left off (through the law's spectra, to within rounding).
        assert!(max_off(&axis.current().u, &a_next) < 1e-12);
        // The guard compares with a's own best again, not b's.
        assert!(axis.stats.best_e_rms.is_some());
        assert_eq!(axis.stats.best_e_rms, axis.tasks.current().best_e_rms);
        let back = trial(&mut axis);
        assert_eq!((back.task, back.task_start), (0, Some(TaskStart::Resumed)));
        let tasks = axis.status().tasks.0;
        assert_eq!(
            tasks
                .iter()
                .map(|t| (t.name.as_str(), t.trials))
                .collect::<Vec<_>>(),
            [("default", 6), ("b", 2)]
        );
        // The switch and every task's own state survive a restart bit for bit.
        let stored = axis.stored().unwrap();
        let restored = Axis::restore(&stored).unwrap();
        assert_eq!(restored.stored().unwrap(), stored);
        assert_eq!(restored.law.reference(), axis.law.reference());
    }

    #[test]
    fn a_law_without_a_model_starts_a_new_task_from_its_reference() {
        let mut axis = Axis::create(config("a", StopRule::default())).unwrap();
        axis.add_task("b", chirp(40.0, 64, 1e-3)).unwrap();
        for _ in 0..3 {
            trial(&mut axis);
        }
        axis.switch_task("b").unwrap();
        let r_b = reference::samples(&chirp(40.0, 64, 1e-3)).unwrap();
        // u = r, as far as the law's round trip through its spectra keeps it.
        assert!(max_off(&axis.current().u, &r_b) < 1e-12);
        assert_eq!(trial(&mut axis).task_start, Some(TaskStart::Fresh));
    }

    #[test]
    fn a_switch_keeps_every_limit_from_the_last_input_sent() {
        let limits = Limits {
            u_max: Some(0.45),
            u_min: Some(-0.45),
            max_change_rms: Some(0.02),
            ..Limits::default()
        };
        let envelope = Envelope::new(&limits).unwrap();
        let mut axis = two_tasks(limits);
        for _ in 0..4 {
            trial(&mut axis);
        }
        let mut previous = axis.current().u.clone();
        axis.switch_task("b").unwrap();
        let mut stepping = 0;
        for _ in 0..60 {
            let u = axis.current().u.clone();
            envelope.check(&u, Some(&previous)).unwrap();
            let record = trial(&mut axis);
            if record.outcome == TrialOutcome::Held {
                stepping += 1;
            }
            previous = u;
        }
        // b is far from a's input: the trust region took it there in steps, not learned.
        assert!(stepping > 1, "{stepping} steps");
        assert!(
            axis.status().tasks.0[1].best_e_rms.is_some(),
            "b learned since"
        );
    }

    #[test]
    fn tightened_limits_reach_every_kept_input_and_a_restore_refuses_one_outside_them() {
        let mut c = config("a", StopRule::default());
        c.law = ilc_core::law::grammar::preset("ag-frf").unwrap();
        // A guard keeps each task's best input, the rollback's target.
        c.guard.diverge_factor = Some(100.0);
        let mut axis = Axis::create(c).unwrap();
        axis.add_task("b", chirp(40.0, 64, 1e-3)).unwrap();
        for task in ["default", "b", "default"] {
            axis.switch_task(task).unwrap();
            for _ in 0..4 {
                trial(&mut axis);
            }
        }
        let tight = Limits {
            u_min: Some(-0.3),
            u_max: Some(0.3),
            ..Limits::default()
        };
        axis.set_limits(tight, axis.config().guard).unwrap();
        let restored = Axis::restore(&axis.stored().unwrap()).unwrap();
        let envelope = Envelope::new(&tight).unwrap();
        let parked = restored.tasks.find("b").unwrap().parked.clone().unwrap();
        envelope.check(&parked.input, None).unwrap();
        envelope.check(&parked.best_input.unwrap().u, None).unwrap();
        envelope
            .check(&restored.stats.best_input.clone().unwrap().u, None)
            .unwrap();
        // A kept input outside the stored limits is damage: the axis is not restored.
        let mut damaged = restored;
        damaged.tasks.tasks[1].parked.as_mut().unwrap().input[3] = 0.5;
        let err = Axis::restore(&damaged.stored().unwrap()).err().unwrap();
        assert!(err.to_string().contains("task \"b\"'s input"), "{err}");
    }

    #[test]
    fn refused_task_changes_change_nothing() {
        let mut axis = two_tasks(Limits::default());
        trial(&mut axis);
        let before = axis.stored().unwrap();
        let code = |e: Error| e.code();
        assert_eq!(
            code(axis.switch_task("c").unwrap_err()),
            ErrorCode::UnknownTask
        );
        assert_eq!(
            code(axis.remove_task("c").unwrap_err()),
            ErrorCode::UnknownTask
        );
        assert_eq!(
            code(axis.remove_task("default").unwrap_err()),
            ErrorCode::AxisInUse
        );
        let other_n = axis.add_task("c", chirp(40.0, 32, 1e-3)).unwrap_err();
        assert!(other_n.to_string().contains("32") && other_n.to_string().contains("64"));
        let other_t = axis.add_task("c", chirp(40.0, 64, 2e-3)).unwrap_err();
        assert!(other_t.to_string().contains("0.002") && other_t.to_string().contains("0.001"));
        for e in [
            other_n,
            other_t,
            axis.add_task("b", chirp(40.0, 64, 1e-3)).unwrap_err(),
            axis.add_task("a/b", chirp(40.0, 64, 1e-3)).unwrap_err(),
        ] {
            assert_eq!(e.code(), ErrorCode::InvalidConfig, "{e}");
        }
        let unknown = axis
            .handle_report(&report(&axis, Some("c")), 1)
            .unwrap_err();
        assert_eq!(unknown.code(), ErrorCode::UnknownTask);
        let not_sent = axis
            .handle_report(&report(&axis, Some("b")), 1)
            .unwrap_err();
        assert_eq!(not_sent.code(), ErrorCode::FutureIteration);
        assert!(not_sent.to_string().contains("\"b\""), "{not_sent}");
        axis.hold(1).unwrap();
        let held = axis.stored().unwrap();
        assert_eq!(
            code(axis.switch_task("b").unwrap_err()),
            ErrorCode::HoldState
        );
        assert_eq!(axis.stored().unwrap(), held);
        axis.resume(2).unwrap();
        assert_eq!(axis.stored().unwrap(), before);
    }

    #[test]
    fn an_axis_holds_at_most_max_tasks() {
        let mut axis = two_tasks(Limits::default());
        for k in 2..MAX_TASKS {
            axis.add_task(&format!("t{k}"), chirp(40.0, 64, 1e-3))
                .unwrap();
        }
        let full = axis
            .add_task("one-more", chirp(40.0, 64, 1e-3))
            .unwrap_err();
        assert!(full.to_string().contains("64 tasks"), "{full}");
        axis.remove_task("t2").unwrap();
        axis.add_task("one-more", chirp(40.0, 64, 1e-3)).unwrap();
        assert_eq!(axis.status().tasks.0.last().unwrap().id, MAX_TASKS as u32);
    }

    #[test]
    fn a_task_not_run_yet_has_no_input_to_export_and_a_reset_keeps_the_tasks() {
        let mut axis = two_tasks(Limits::default());
        assert_eq!(axis.task_input("b").unwrap_err().code(), ErrorCode::NoModel);
        trial(&mut axis);
        let a = axis.current().u.clone();
        axis.switch_task("b").unwrap();
        assert_eq!(axis.task_input("default").unwrap().u, a);
        trial(&mut axis);
        let fresh = axis.reset_state().unwrap();
        assert_eq!(fresh.task(), "b");
        let r_b = reference::samples(&chirp(40.0, 64, 1e-3)).unwrap();
        assert_eq!(fresh.current().u, r_b, "a new run starts b from u = r");
        assert!(fresh.status().tasks.0.iter().all(|t| t.trials == 0));
    }
}
