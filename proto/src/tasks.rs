//! The tasks of an axis: named references sharing its plant, N and T ([`AddTask`],
//! [`RemoveTask`]), and what a trial record and a status say of them.
//!
//! Every axis has at least one task; an axis created without any has one named
//! [`DEFAULT_TASK`] tracking its configured reference. A task's id is given when it is added
//! and never reused on its axis, so that a trial record ([`TrialRecord::task`]) names its task
//! for good, even after the task was removed.
//!
//! [`TrialRecord::task`]: crate::TrialRecord::task

use serde::{Deserialize, Serialize};

use crate::limits::{bounded, MAX_TASKS};
use crate::spec::ReferenceSpec;

/// The name of an axis's only task when it was created without any.
pub const DEFAULT_TASK: &str = "default";

/// How the first trial of a task after a switch was driven (see the server's axis docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TaskStart {
    /// The task's own input, learned on its earlier trials.
    Resumed,
    /// The law's warm start from its model of the plant: `modelled_bins` of the
    /// `excited_bins` bins the reference excites were inverted with a confidence of at least ½
    /// (both 0 for a law that does not work per bin).
    Warm {
        modelled_bins: u32,
        excited_bins: u32,
    },
    /// u = r, as a new axis starts: the law's model could not be used (no trials yet, or a
    /// law that keeps none); the server's log says why.
    Fresh,
}

/// One task in an [`AxisStatus`](crate::AxisStatus).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TaskSummary {
    pub id: u32,
    pub name: String,
    /// Trials of this task in the run in progress.
    pub trials: u64,
    pub last_e_rms: Option<f64>,
    pub best_e_rms: Option<f64>,
}

/// The tasks of an axis as a status lists them, at most [`MAX_TASKS`].
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(transparent)]
pub struct TaskList(
    #[serde(deserialize_with = "bounded::deserialize::<_, _, MAX_TASKS>")] pub Vec<TaskSummary>,
);

/// Add a task to an axis (admin key); the reply is an [`AxisStatus`](crate::AxisStatus).
/// Its reference must have the axis's N and T; its first trial starts from the law's model
/// of the plant.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AddTask {
    pub axis: String,
    pub name: String,
    pub reference: ReferenceSpec,
}

/// Remove a task from an axis (admin key); the reply is an [`AxisStatus`](crate::AxisStatus).
/// Refused for the task the axis's plant drives now, and for its last task. Its trials stay
/// in the history under its id.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct RemoveTask {
    pub axis: String,
    pub name: String,
}
