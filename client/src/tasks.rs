//! The tasks of an axis (`ilc_proto::tasks`): `ilc-client axis task add`, `remove` and `list`,
//! and what `--task NAME` of status, history, plot and export looks up.
//!
//! A task's reference is written in the reference grammar of `axis create` (its flags, or a
//! file's `[reference]` table), resolved by the one axis resolver (`ilc_core::axis`). Trial
//! records name their task by id; a status lists every task's id and name, so the names come
//! from there, and a removed task's records show as `#id`.

use std::collections::BTreeMap;

use ilc_core::axis::ReferenceParams;
use ilc_link::Link;
use ilc_proto::{AddTask, AxisStatus, ReferenceSpec, RemoveTask, TaskStart, TaskSummary};

use crate::connect;
use crate::format::{rms, table};
use crate::Error;

/// Refuses, before anything is sent, a name that cannot name a task.
pub fn check_name(name: &str) -> Result<(), Error> {
    ilc_proto::validate_task_name(name).map_err(|e| Error::Input(e.to_string()))
}

/// The reference `params` describe (the defaults of `axis create`'s, a CSV file read here),
/// checked as the server checks an axis's.
pub fn reference(params: &ReferenceParams) -> Result<ReferenceSpec, Error> {
    Ok(ilc_core::axis::reference_spec(params)?)
}

/// Adds task `name` tracking `reference` to `axis`; the reply is the axis's status.
pub async fn add(
    link: &Link,
    axis: &str,
    name: &str,
    reference: ReferenceSpec,
) -> Result<AxisStatus, Error> {
    ilc_proto::validate_axis_id(axis).map_err(|e| Error::Input(e.to_string()))?;
    check_name(name)?;
    let request = AddTask {
        axis: axis.to_string(),
        name: name.to_string(),
        reference,
    };
    connect::request(link, &link.keys().admin(), request.into()).await
}

/// Removes task `name` from `axis`; its trials stay in the history under its id.
pub async fn remove(link: &Link, axis: &str, name: &str) -> Result<AxisStatus, Error> {
    ilc_proto::validate_axis_id(axis).map_err(|e| Error::Input(e.to_string()))?;
    check_name(name)?;
    let request = RemoveTask {
        axis: axis.to_string(),
        name: name.to_string(),
    };
    connect::request(link, &link.keys().admin(), request.into()).await
}

/// Task `name` of the axis, or [`Error::UnknownTask`] naming the tasks it has.
pub fn find<'s>(status: &'s AxisStatus, name: &str) -> Result<&'s TaskSummary, Error> {
    status
        .tasks
        .0
        .iter()
        .find(|t| t.name == name)
        .ok_or_else(|| Error::UnknownTask {
            axis: status.id.clone(),
            task: name.to_string(),
            tasks: status.tasks.0.iter().map(|t| t.name.clone()).collect(),
        })
}

/// The names of an axis's tasks by id, for records, which carry the id.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct TaskNames(BTreeMap<u32, String>);

impl TaskNames {
    pub fn of(status: &AxisStatus) -> TaskNames {
        TaskNames(
            status
                .tasks
                .0
                .iter()
                .map(|t| (t.id, t.name.clone()))
                .collect(),
        )
    }

    /// The task's name, or `#id` for one the axis no longer has.
    pub fn name(&self, id: u32) -> String {
        self.0.get(&id).cloned().unwrap_or_else(|| format!("#{id}"))
    }
}

/// How a task's first trial after a switch was driven: `resumed`, `warm 90/101` (bins
/// modelled of those excited), `fresh`; empty when the trial was no such first trial.
pub fn start(start: Option<TaskStart>) -> String {
    match start {
        None => String::new(),
        Some(TaskStart::Resumed) => "resumed".into(),
        Some(TaskStart::Warm {
            modelled_bins,
            excited_bins,
        }) => format!("warm {modelled_bins}/{excited_bins}"),
        Some(TaskStart::Fresh) => "fresh".into(),
    }
}

/// One row per task: id, name, trials in this run, last and best E_rms, `*` on the current.
pub fn render(status: &AxisStatus) -> String {
    let rows: Vec<Vec<String>> = status
        .tasks
        .0
        .iter()
        .map(|t| {
            vec![
                t.id.to_string(),
                t.name.clone(),
                t.trials.to_string(),
                rms(t.last_e_rms),
                rms(t.best_e_rms),
                if t.name == status.task { "*" } else { "" }.to_string(),
            ]
        })
        .collect();
    table(
        &[
            "ID",
            "TASK",
            "TRIALS",
            "LAST_E_RMS",
            "BEST_E_RMS",
            "CURRENT",
        ],
        &rows,
    )
}

/// The tasks as a JSON array of task summaries, each with `current`.
pub fn render_json(status: &AxisStatus) -> String {
    let values: Vec<serde_json::Value> = status.tasks.0.iter().map(|t| json(status, t)).collect();
    pretty(&values)
}

/// One task's summary as JSON, with `axis` and `current`.
pub fn render_json_one(status: &AxisStatus, task: &TaskSummary) -> String {
    let mut value = json(status, task);
    value["axis"] = serde_json::json!(status.id);
    pretty(&value)
}

fn json(status: &AxisStatus, task: &TaskSummary) -> serde_json::Value {
    let mut value = serde_json::to_value(task).expect("a task serialises to JSON");
    value["current"] = serde_json::json!(task.name == status.task);
    value
}

fn pretty(value: &impl serde::Serialize) -> String {
    let mut text = serde_json::to_string_pretty(value).expect("tasks serialise to JSON");
    text.push('\n');
    text
}

/// `axis x task place (id 2): 14 trials, last E_rms 2.010e-2, best 1.990e-2; current`, or
/// `; not current (the axis is on pick)`.
pub fn line(status: &AxisStatus, task: &TaskSummary) -> String {
    let current = if task.name == status.task {
        "current".to_string()
    } else {
        format!("not current (the axis is on {})", status.task)
    };
    format!(
        "axis {} task {} (id {}): {} trials, last E_rms {}, best {}; {current}",
        status.id,
        task.name,
        task.id,
        task.trials,
        rms(task.last_e_rms),
        rms(task.best_e_rms)
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use ilc_proto::TaskList;

    fn two_tasks() -> AxisStatus {
        let mut status = crate::status::tests::status("x");
        status.tasks = TaskList(vec![
            TaskSummary {
                id: 0,
                name: "default".into(),
                trials: 30,
                last_e_rms: Some(0.0201),
                best_e_rms: Some(0.0199),
            },
            TaskSummary {
                id: 2,
                name: "place".into(),
                trials: 0,
                last_e_rms: None,
                best_e_rms: None,
            },
        ]);
        status.task = "place".into();
        status
    }

    #[test]
    fn the_list_marks_the_current_task() {
        assert_eq!(
            render(&two_tasks()),
            "ID  TASK     TRIALS  LAST_E_RMS  BEST_E_RMS  CURRENT\n\
             0   default  30      2.010e-2    1.990e-2\n\
             2   place    0       -           -           *\n"
        );
        let json: serde_json::Value = serde_json::from_str(&render_json(&two_tasks())).unwrap();
        assert_eq!(json[0]["name"], "default");
        assert_eq!(json[0]["current"], false);
        assert_eq!(
            (json[1]["id"].as_u64(), json[1]["current"].as_bool()),
            (Some(2), Some(true))
        );
        let status = two_tasks();
        let one: serde_json::Value =
            serde_json::from_str(&render_json_one(&status, &status.tasks.0[0])).unwrap();
        assert_eq!(
            (one["axis"].as_str(), one["current"].as_bool()),
            (Some("x"), Some(false))
        );
    }

    #[test]
    fn a_task_is_found_by_name_and_an_unknown_one_named_with_the_axis_tasks() {
        let status = two_tasks();
        assert_eq!(find(&status, "place").unwrap().id, 2);
        let err = find(&status, "pick").unwrap_err().to_string();
        assert_eq!(err, "axis x has no task pick (its tasks: default, place)");
        assert_eq!(
            line(&status, find(&status, "default").unwrap()),
            "axis x task default (id 0): 30 trials, last E_rms 2.010e-2, best 1.990e-2; \
             not current (the axis is on place)"
        );
        assert!(line(&status, find(&status, "place").unwrap()).ends_with("; current"));
    }

    #[test]
    fn records_name_their_task_or_its_id_once_removed() {
        let names = TaskNames::of(&two_tasks());
        assert_eq!(
            (names.name(0), names.name(2)),
            ("default".into(), "place".into())
        );
        assert_eq!(names.name(1), "#1");
        assert_eq!(start(None), "");
        assert_eq!(start(Some(TaskStart::Resumed)), "resumed");
        let warm = TaskStart::Warm {
            modelled_bins: 90,
            excited_bins: 101,
        };
        assert_eq!(start(Some(warm)), "warm 90/101");
        assert_eq!(start(Some(TaskStart::Fresh)), "fresh");
    }

    #[test]
    fn a_tasks_reference_is_the_axis_grammars_and_checked_here() {
        let chirp = ReferenceParams {
            f1: Some(50.0),
            n: Some(500),
            ..ReferenceParams::default()
        };
        let ReferenceSpec::Chirp { f1, n, .. } = reference(&chirp).unwrap() else {
            panic!("a chirp")
        };
        assert_eq!((f1, n), (50.0, 500));
        let bad = ReferenceParams {
            n: Some(1),
            ..ReferenceParams::default()
        };
        let err = reference(&bad).unwrap_err().to_string();
        assert!(
            err.contains("reference") && err.contains("2 samples"),
            "{err}"
        );
        let err = check_name("a/b").unwrap_err().to_string();
        assert!(err.contains("invalid task name \"a/b\""), "{err}");
    }
}
