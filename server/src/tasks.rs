//! The tasks of one axis ([`ilc_proto::tasks`]): what each keeps while the axis is on another.
//!
//! An axis is on one task at a time; its law tracks that task's reference, and its input,
//! best trial and change detector are that task's. Switching to another task puts those
//! away in the task being left ([`Parked`]) and takes out the new task's: its own learned input
//! when it has one, else the law's warm start from its model of the plant. The law itself —
//! its model of the plant and its gains' clocks — is one for every task, so that the trials of
//! each feed the others.
//!
//! The first task is the axis configuration's reference (the one `axis create` and the
//! server file give), so it keeps no copy of it; a task added later keeps its own.

use ilc_core::guard::GainEstimate;
use ilc_core::law::change::ChangeDetector;
use ilc_proto::{ReferenceSpec, TaskList, TaskStart, TaskSummary, TrialOutcome, MAX_TASKS};
use serde::{Deserialize, Serialize};

use crate::axis::BestInput;

/// Every task of an axis, and which one it is on.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TaskBook {
    /// In the order they were added; never empty.
    pub tasks: Vec<Task>,
    /// The id of the task the axis is on.
    pub current: u32,
    /// The id the next task added gets: ids are never reused, so a trial record's task id
    /// names one task for good.
    pub next_id: u32,
    /// How the current task's input was made at the last switch, until a trial driven with
    /// it is recorded ([`ilc_proto::TrialRecord::task_start`]).
    pub start: Option<TaskStart>,
}

/// One task.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Task {
    pub id: u32,
    pub name: String,
    /// `None`: the axis configuration's reference.
    pub reference: Option<ReferenceSpec>,
    /// What the task left when the axis switched away from it; `None` for the current task,
    /// and for one that has not run yet in this run.
    pub parked: Option<Parked>,
    /// Trials of the task in this run, and their last and best E_rms.
    pub trials: u64,
    pub last_e_rms: Option<f64>,
    pub best_e_rms: Option<f64>,
}

/// A task's own state, kept while the axis is on another one.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Parked {
    /// The input its next trial is to be driven with.
    pub input: Vec<f64>,
    /// The input of its best learned trial, which the guard rolls back to (its E_rms, which
    /// the guard compares with, is [`Task::best_e_rms`]).
    pub best_input: Option<BestInput>,
    pub detector: Option<ChangeDetector>,
    /// Its apparent plant gain ‖y‖/‖u‖, which depends on the input's spectrum.
    pub gain_estimate: GainEstimate,
}

impl TaskBook {
    /// One task, `name`, tracking the configuration's reference.
    pub fn single(name: &str) -> TaskBook {
        TaskBook {
            tasks: vec![Task::new(0, name.to_string(), None)],
            current: 0,
            next_id: 1,
            start: None,
        }
    }

    /// The same tasks at the start of a new run: nothing learned, nothing counted; the axis
    /// stays on the task it is on.
    pub fn for_new_run(&self) -> TaskBook {
        TaskBook {
            tasks: self
                .tasks
                .iter()
                .map(|t| Task::new(t.id, t.name.clone(), t.reference.clone()))
                .collect(),
            current: self.current,
            next_id: self.next_id,
            start: None,
        }
    }

    pub fn find(&self, name: &str) -> Option<&Task> {
        self.tasks.iter().find(|t| t.name == name)
    }

    pub fn by_id(&self, id: u32) -> Option<&Task> {
        self.tasks.iter().find(|t| t.id == id)
    }

    pub fn by_id_mut(&mut self, id: u32) -> Option<&mut Task> {
        self.tasks.iter_mut().find(|t| t.id == id)
    }

    pub fn current(&self) -> &Task {
        self.by_id(self.current)
            .expect("the current task is in the book")
    }

    pub fn current_mut(&mut self) -> &mut Task {
        let id = self.current;
        self.by_id_mut(id).expect("the current task is in the book")
    }

    /// The names, for an error that lists them.
    pub fn names(&self) -> String {
        let names: Vec<&str> = self.tasks.iter().map(|t| t.name.as_str()).collect();
        names.join(", ")
    }

    /// Room for one more task?
    pub fn full(&self) -> bool {
        self.tasks.len() >= MAX_TASKS
    }

    /// Adds a task the axis has not run yet; the caller has checked its name and reference.
    pub fn add(&mut self, name: String, reference: ReferenceSpec) -> u32 {
        let id = self.next_id;
        self.next_id += 1;
        self.tasks.push(Task::new(id, name, Some(reference)));
        id
    }

    /// Removes a task that is not the current one; its trials keep its id.
    pub fn remove(&mut self, id: u32) {
        self.tasks.retain(|t| t.id != id);
    }

    /// Counts a recorded trial of the current task.
    pub fn account(&mut self, e_rms: f64, outcome: TrialOutcome) {
        let task = self.current_mut();
        task.trials += 1;
        if outcome == TrialOutcome::Failed {
            return;
        }
        task.last_e_rms = Some(e_rms);
        if matches!(outcome, TrialOutcome::Learned | TrialOutcome::Restarted) {
            task.best_e_rms = Some(task.best_e_rms.map_or(e_rms, |b| b.min(e_rms)));
        }
    }

    /// The tasks as a status lists them.
    pub fn summary(&self) -> TaskList {
        TaskList(
            self.tasks
                .iter()
                .map(|t| TaskSummary {
                    id: t.id,
                    name: t.name.clone(),
                    trials: t.trials,
                    last_e_rms: t.last_e_rms,
                    best_e_rms: t.best_e_rms,
                })
                .collect(),
        )
    }
}

impl Task {
    fn new(id: u32, name: String, reference: Option<ReferenceSpec>) -> Task {
        Task {
            id,
            name,
            reference,
            parked: None,
            trials: 0,
            last_e_rms: None,
            best_e_rms: None,
        }
    }
}

/// The wire's account of how a law began a task.
pub fn start_note(start: &ilc_core::law::TaskStart) -> TaskStart {
    match start {
        ilc_core::law::TaskStart::Resumed => TaskStart::Resumed,
        ilc_core::law::TaskStart::Warm { modelled_bins } => {
            let (modelled, excited) = modelled_bins.unwrap_or((0, 0));
            TaskStart::Warm {
                modelled_bins: modelled as u32,
                excited_bins: excited as u32,
            }
        }
        ilc_core::law::TaskStart::Fresh { .. } => TaskStart::Fresh,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ids_are_never_reused_and_a_new_run_keeps_the_tasks_but_nothing_learned() {
        let mut book = TaskBook::single("a");
        let b = book.add("b".into(), ReferenceSpec::paper_chirp(50.0));
        book.remove(b);
        let c = book.add("c".into(), ReferenceSpec::paper_chirp(20.0));
        assert_eq!((b, c), (1, 2));
        book.account(0.5, TrialOutcome::Learned);
        book.account(0.25, TrialOutcome::Held);
        book.account(9.0, TrialOutcome::Failed);
        let a = book.current();
        assert_eq!(
            (a.trials, a.last_e_rms, a.best_e_rms),
            (3, Some(0.25), Some(0.5))
        );
        let fresh = book.for_new_run();
        assert_eq!(fresh.current().trials, 0);
        assert_eq!(fresh.names(), "a, c");
        assert_eq!(fresh.next_id, 3);
    }
}
