//! The plant-side loop shared by the simulator and the bridges: fetch the current input,
//! run the trial, report it, take the next input, repeat.

use std::fmt;
use std::time::Duration;

use ilc_link::Link;
use ilc_proto::{
    validate_axis_id, validate_task_name, AxisConfig, AxisDefinition, ConfigRequest, ErrorCode,
    Hold, InputRequest, Message, NextInput, ProtoError, TrialReport,
};
use tokio::time::{interval, MissedTickBehavior};

use crate::drive::Drive;
use crate::Error;

/// Waits between resends of a request nobody answered: doubling from `initial` to `max`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Backoff {
    pub initial: Duration,
    pub max: Duration,
}

impl Backoff {
    /// Sleeps for `wait`, then doubles it up to `max` for the next time.
    async fn pause(&self, wait: &mut Duration) {
        tokio::time::sleep(*wait).await;
        *wait = (*wait * 2).min(self.max);
    }
}

impl Default for Backoff {
    fn default() -> Self {
        Backoff {
            initial: Duration::from_millis(100),
            max: Duration::from_secs(5),
        }
    }
}

/// Which of its axis's tasks a plant runs (`ilc_proto::tasks`).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub enum TaskPlan {
    /// The task the axis is on: requests and reports name none, as a plant of protocol 7 did.
    #[default]
    Current,
    /// This task, named in every request and report (the first request switches the axis
    /// to it).
    One(String),
    /// These tasks in turn, `every` trials of each, from the first: after the `every`-th
    /// trial of one the plant asks for the next one's input, which switches the axis to it.
    Alternate { tasks: Vec<String>, every: u64 },
}

impl TaskPlan {
    /// The plan `tasks` and `switch_every` describe (`sim --task a,b --switch-every 10`),
    /// refused naming what is wrong: a bad or repeated task name, `switch_every` without two
    /// tasks to switch between, or two tasks without it, or 0.
    pub fn new(tasks: Vec<String>, switch_every: Option<u64>) -> Result<TaskPlan, Error> {
        for (i, name) in tasks.iter().enumerate() {
            validate_task_name(name).map_err(|e| Error::Tasks(e.to_string()))?;
            if tasks[..i].contains(name) {
                return Err(Error::Tasks(format!("task {name} is given twice")));
            }
        }
        match (tasks.len(), switch_every) {
            (0, None) => Ok(TaskPlan::Current),
            (1, None) => Ok(TaskPlan::One(tasks.into_iter().next().expect("one task"))),
            (0 | 1, Some(_)) => Err(Error::Tasks(
                "switching every K trials needs two or more tasks to switch between (e.g. \
                 --task a,b --switch-every 10)"
                    .into(),
            )),
            (_, None) => Err(Error::Tasks(format!(
                "{} tasks given ({}): say how many trials of each to run before switching \
                 to the next (--switch-every K)",
                tasks.len(),
                tasks.join(",")
            ))),
            (_, Some(0)) => Err(Error::Tasks(
                "switching every 0 trials would run no task: K must be 1 or more".into(),
            )),
            (_, Some(every)) => Ok(TaskPlan::Alternate { tasks, every }),
        }
    }

    /// The task the plant runs first.
    fn first(&self) -> Option<&str> {
        self.at(0)
    }

    /// The `i`-th task of the plan (`None`: the axis's current one).
    fn at(&self, i: usize) -> Option<&str> {
        match self {
            TaskPlan::Current => None,
            TaskPlan::One(task) => Some(task),
            TaskPlan::Alternate { tasks, .. } => Some(&tasks[i % tasks.len()]),
        }
    }

    /// Whether the plant moves on to the next task after `done` trials of one.
    fn switch_after(&self, done: u64) -> bool {
        matches!(self, TaskPlan::Alternate { every, .. } if done >= *every)
    }
}

impl fmt::Display for TaskPlan {
    /// ` task b`, ` tasks a,b every 10 trials`, or nothing for the current task.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            TaskPlan::Current => Ok(()),
            TaskPlan::One(task) => write!(f, " task {task}"),
            TaskPlan::Alternate { tasks, every } => {
                write!(f, " tasks {} every {every} trials", tasks.join(","))
            }
        }
    }
}

#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct LoopOptions {
    /// Stop once this trial number has been reported and answered; `None` runs forever.
    /// Absolute, so a restarted plant does not overrun.
    pub until_trial: Option<u64>,
    /// Start trials this far apart (a real trial period); `None` runs as fast as possible.
    pub pace: Option<Duration>,
    pub backoff: Backoff,
    /// The task or tasks to run; every request and report names the one running.
    pub tasks: TaskPlan,
}

/// What one [`run_axis`] did.
#[derive(Debug, Clone, PartialEq)]
pub struct Summary {
    pub axis: String,
    /// The tasks the run was told to run.
    pub tasks: TaskPlan,
    /// First and last trial reported and answered by this run; `None` if it ran none.
    pub trials: Option<(u64, u64)>,
    /// The server's current iteration when the loop stopped.
    pub next_iteration: u64,
    /// Measured RMS error of the last trial, as reported back by the server.
    pub last_e_rms: Option<f64>,
    /// Trials the drive reported failed; the server sent each one's input again.
    pub failed: u64,
    /// Trials driven with a held axis's held input (learning paused), and the last hold.
    pub held: u64,
    pub last_hold: Option<Hold>,
}

impl fmt::Display for Summary {
    /// The stable one-line report, e.g. `axis x: trials 1..=50 done`.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.trials {
            Some((first, last)) => write!(
                f,
                "axis {}{}: trials {first}..={last} done",
                self.axis, self.tasks
            )?,
            None => write!(
                f,
                "axis {}{}: no trials run (server is at iteration {})",
                self.axis, self.tasks, self.next_iteration
            )?,
        }
        if self.failed > 0 {
            write!(f, ", {} failed at the drive", self.failed)?;
        }
        if let Some(hold) = &self.last_hold {
            write!(
                f,
                ", {} driven with the held input (axis held: {hold}; learning paused until \
                 `ilc-client axis resume`)",
                self.held
            )?;
        }
        if let Some(e) = self.last_e_rms {
            write!(f, ", last e_rms {e:.6e}")?;
        }
        Ok(())
    }
}

/// Drives `axis` through trials until `options.until_trial` or forever, holding the plant's
/// liveliness token meanwhile. Only replies from the session holding the axis's owner token
/// are taken ([`Link::request_from_owner`]), and only a `NextInput` for this axis; the reply
/// to the report of trial k must be the input for k + 1, else it is not driven and the
/// current input is fetched instead. Requests nobody (or only a stranger) answers, and
/// `storage` refusals, are resent unchanged after a backoff (the server answers a repeated
/// report with the same input); any other `ErrorReply` stops the loop with
/// [`Error::Refused`] ([`Error::Conflict`] when another plant's trial stands in its place),
/// except that a report the server calls a future iteration (the axis was reset meanwhile)
/// makes the loop fetch the current input once and go on.
///
/// Every request and report names the task `options.tasks` runs at the time (none for
/// [`TaskPlan::Current`]); a plan that alternates asks for the next task's input after the
/// last trial of one, which switches the axis to it. After a `future-iteration` refusal the
/// input asked for is the running task's again: another plant or client that switched the
/// axis meanwhile is switched back.
pub async fn run_axis<D: Drive>(
    link: &Link,
    axis: &str,
    drive: D,
    options: &LoopOptions,
) -> Result<Summary, Error> {
    validate_axis_id(axis).map_err(Error::AxisId)?;
    let keys = link.keys();
    let token_key = keys.plant_token(axis);
    let _token = link
        .session()
        .liveliness()
        .declare_token(&token_key)
        .await
        .map_err(|e| Error::Liveliness {
            axis: axis.to_string(),
            key: token_key.clone(),
            reason: ilc_link::zenoh_reason(e),
        })?;
    let client = AxisClient {
        link,
        axis,
        key: keys.trial(axis),
        backoff: options.backoff,
    };

    let plan = &options.tasks;
    // The plan's task running now, and its trials answered since the plant switched to it.
    let (mut task_index, mut task_trials) = (0, 0);
    let mut next = client.fetch_input(plan.first()).await?;
    let mut summary = Summary {
        axis: axis.to_string(),
        tasks: plan.clone(),
        trials: None,
        next_iteration: next.iteration,
        last_e_rms: None,
        failed: 0,
        held: 0,
        last_hold: None,
    };
    let mut ticker = options.pace.map(|period| {
        let mut ticker = interval(period);
        ticker.set_missed_tick_behavior(MissedTickBehavior::Delay);
        ticker
    });
    let mut drive = Some(drive);
    while options
        .until_trial
        .is_none_or(|last| next.iteration <= last)
    {
        if plan.switch_after(task_trials) {
            (task_index, task_trials) = (task_index + 1, 0);
            let task = plan.at(task_index);
            tracing::info!(axis, task, trial = next.iteration, "switching task");
            next = client.fetch_input(task).await?;
            // The switched-to task's input may start another iteration: check it again.
            continue;
        }
        let task = plan.at(task_index);
        if let Some(ticker) = ticker.as_mut() {
            ticker.tick().await;
        }
        let iteration = next.iteration;
        if let Some(hold) = &next.held {
            if summary.last_hold.as_ref() != Some(hold) {
                tracing::warn!(axis, trial = iteration, %hold, "the axis is held: driving its held input, learning paused until `ilc-client axis resume`");
            }
            summary.held += 1;
            summary.last_hold = Some(*hold);
        }
        let (returned, measured) = run_off_reactor(drive.take().expect("drive is back"), next)
            .await
            .map_err(|e| {
                let reason = match e {
                    // Already names the axis and trial, and keeps the violation.
                    e @ Error::Unsafe { .. } => return e,
                    Error::Drive { reason, .. } => reason,
                    other => other.to_string(),
                };
                Error::Trial {
                    axis: axis.to_string(),
                    trial: iteration,
                    reason,
                }
            })?;
        drive = Some(returned);
        let failed = measured.drive.as_ref().is_some_and(|d| d.failed);
        let report = TrialReport {
            axis: axis.to_string(),
            iteration,
            y: measured.y,
            y_clean: measured.y_clean,
            drive: measured.drive,
            task: task.map(str::to_string),
        };
        next = match client.report(&report).await {
            Err(Error::Refused {
                code: ErrorCode::FutureIteration,
                message,
                ..
            }) => {
                tracing::warn!(axis, iteration, %message, "server is behind this trial (axis reset, or switched to another task?); fetching its current input");
                client.fetch_input(task).await?
            }
            // Another plant drives this axis and its trial stands: this one must stop, not
            // retry (a retry would be refused the same way).
            Err(Error::Refused {
                code: ErrorCode::Conflict,
                message,
                ..
            }) => {
                return Err(Error::Conflict {
                    axis: axis.to_string(),
                    trial: iteration,
                    message,
                })
            }
            Ok(reply) if reply.iteration != iteration + 1 => {
                // Not what was asked for: not driven. The server's current input is.
                tracing::warn!(
                    axis,
                    trial = iteration,
                    got = reply.iteration,
                    "refusing the reply to the report of trial {iteration}: it is the input \
                     for iteration {}, not {}; asking for the current input",
                    reply.iteration,
                    iteration + 1
                );
                client.fetch_input(task).await?
            }
            other => other?,
        };
        if next.iteration == iteration + 1 {
            task_trials += 1;
            summary.trials = Some(
                summary
                    .trials
                    .map_or((iteration, iteration), |(f, _)| (f, iteration)),
            );
            summary.last_e_rms = next.e_rms;
            // A failed trial keeps its own iteration in the history; the server sends the
            // same input again as the next one.
            if failed {
                summary.failed += 1;
                tracing::warn!(
                    axis,
                    trial = iteration,
                    "the drive failed the trial; its input comes back for the next"
                );
            }
        }
        summary.next_iteration = next.iteration;
        tracing::info!(
            axis,
            task,
            trial = iteration,
            e_rms = next.e_rms,
            "trial reported"
        );
    }
    Ok(summary)
}

/// Runs one trial on a blocking thread, checking the output length; hands the drive back.
async fn run_off_reactor<D: Drive>(
    mut drive: D,
    input: NextInput,
) -> Result<(D, crate::drive::Measured), Error> {
    let iteration = input.iteration;
    let joined = tokio::task::spawn_blocking(move || {
        let result = drive.run_trial(input.iteration, &input.u).and_then(|m| {
            let n = input.u.len();
            let bad = |what: &str, len: usize| Error::Drive {
                trial: input.iteration,
                reason: format!("the drive returned {len} {what} samples for an input of {n}"),
            };
            if m.y.len() != n {
                return Err(bad("measured", m.y.len()));
            }
            if let Some(clean) = m.y_clean.as_ref().filter(|c| c.len() != n) {
                return Err(bad("noise-free", clean.len()));
            }
            Ok(m)
        });
        (drive, result)
    })
    .await;
    match joined {
        Ok((drive, result)) => result.map(|measured| (drive, measured)),
        Err(e) => Err(Error::Drive {
            trial: iteration,
            reason: format!("the drive panicked: {e}"),
        }),
    }
}

/// Asks the trial key for `axis`'s current input (an `InputRequest`), resending after each
/// silence, without declaring the plant's liveliness token: for a look that drives nothing.
pub async fn fetch_input(link: &Link, axis: &str, backoff: Backoff) -> Result<NextInput, Error> {
    validate_axis_id(axis).map_err(Error::AxisId)?;
    AxisClient {
        link,
        axis,
        key: link.keys().trial(axis),
        backoff,
    }
    .fetch_input(None)
    .await
}

/// Asks `axis`'s status key for the configuration the axis was created with (a
/// `ConfigRequest`), resending after each silence: its reference (`task`'s, when it names one)
/// and sample period, for a drive program to arm its trigger and log against.
pub async fn fetch_definition(
    link: &Link,
    axis: &str,
    task: Option<&str>,
    backoff: Backoff,
) -> Result<AxisConfig, Error> {
    validate_axis_id(axis).map_err(Error::AxisId)?;
    let client = AxisClient {
        link,
        axis,
        key: link.keys().status(axis),
        backoff,
    };
    let msg = Message::from(ConfigRequest {
        axis: axis.to_string(),
        task: task.map(str::to_string),
    });
    let mut wait = backoff.initial;
    loop {
        let definition: AxisDefinition = client.until_answered(&msg).await?;
        if definition.config.id == axis {
            return Ok(definition.config);
        }
        tracing::warn!(
            axis,
            got = definition.config.id,
            retry_in_ms = wait.as_millis() as u64,
            "refusing the definition of another axis; asking again"
        );
        backoff.pause(&mut wait).await;
    }
}

/// Requests on one of an axis's keys, resent until answered.
struct AxisClient<'a> {
    link: &'a Link,
    axis: &'a str,
    key: String,
    backoff: Backoff,
}

impl AxisClient<'_> {
    /// The input of `task` (`None`: of the axis's current task); naming another task than
    /// the axis's switches it.
    async fn fetch_input(&self, task: Option<&str>) -> Result<NextInput, Error> {
        let msg = Message::from(InputRequest {
            axis: self.axis.to_string(),
            task: task.map(str::to_string),
        });
        self.next_input(&msg).await
    }

    async fn report(&self, report: &TrialReport) -> Result<NextInput, Error> {
        self.next_input(&Message::from(report.clone())).await
    }

    /// The `NextInput` answering `msg`, which must be for this axis: one for another axis
    /// is refused (logged, not driven) and `msg` sent again after a backoff.
    async fn next_input(&self, msg: &Message) -> Result<NextInput, Error> {
        let mut wait = self.backoff.initial;
        loop {
            let next: NextInput = self.until_answered(msg).await?;
            if next.axis == self.axis {
                return Ok(next);
            }
            tracing::warn!(
                axis = self.axis,
                got = next.axis,
                request = msg.name(),
                retry_in_ms = wait.as_millis() as u64,
                "refusing an input for another axis; asking again"
            );
            self.backoff.pause(&mut wait).await;
        }
    }

    /// Sends `msg` until the axis's owner replies, waiting longer after each silence; the
    /// message is never changed, so the server can recognise a resend. A `storage` refusal
    /// (the server could not commit, a full disk say) and a `busy` one (the axis's queue was
    /// full) are resent the same way: the server changed nothing and takes the resend once it
    /// can. The reply must be a `T`.
    async fn until_answered<T>(&self, msg: &Message) -> Result<T, Error>
    where
        T: TryFrom<Message, Error = ProtoError>,
    {
        let mut wait = self.backoff.initial;
        loop {
            match self
                .link
                .request_from_owner(self.axis, &self.key, msg)
                .await
            {
                Ok(reply) => {
                    let got = reply.name();
                    return T::try_from(reply).map_err(|e| match e {
                        ProtoError::Unexpected { expected, .. } => Error::Unexpected {
                            axis: self.axis.to_string(),
                            expected,
                            got,
                        },
                        other => Error::Link {
                            axis: self.axis.to_string(),
                            source: other.into(),
                        },
                    });
                }
                Err(ilc_link::Error::Refused {
                    code: code @ (ErrorCode::Storage | ErrorCode::Busy),
                    message,
                }) => {
                    let why = if code == ErrorCode::Busy {
                        "the axis is busy"
                    } else {
                        "the server could not store"
                    };
                    tracing::warn!(axis = self.axis, request = msg.name(), %message, retry_in_ms = wait.as_millis() as u64, "{why}; resending");
                }
                Err(ilc_link::Error::Refused { code, message }) => {
                    return Err(Error::Refused {
                        axis: self.axis.to_string(),
                        code,
                        message,
                    })
                }
                Err(
                    e @ (ilc_link::Error::NoReply { .. }
                    | ilc_link::Error::NotOwner { .. }
                    | ilc_link::Error::Zenoh { .. }),
                ) => {
                    tracing::warn!(axis = self.axis, request = msg.name(), error = %e, retry_in_ms = wait.as_millis() as u64, "no answer; resending");
                }
                Err(source) => {
                    return Err(Error::Link {
                        axis: self.axis.to_string(),
                        source,
                    })
                }
            }
            self.backoff.pause(&mut wait).await;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plan(tasks: &[&str], every: Option<u64>) -> Result<TaskPlan, String> {
        let tasks = tasks.iter().map(|t| t.to_string()).collect();
        TaskPlan::new(tasks, every).map_err(|e| e.to_string())
    }

    #[test]
    fn a_task_plan_is_none_one_or_several_switched_every_k_trials() {
        assert_eq!(plan(&[], None), Ok(TaskPlan::Current));
        assert_eq!(plan(&["b"], None), Ok(TaskPlan::One("b".into())));
        let both = plan(&["a", "b"], Some(10)).unwrap();
        assert_eq!(
            both,
            TaskPlan::Alternate {
                tasks: vec!["a".into(), "b".into()],
                every: 10
            }
        );
        assert_eq!(
            (both.at(0), both.at(1), both.at(2)),
            (Some("a"), Some("b"), Some("a"))
        );
        assert!(!both.switch_after(9) && both.switch_after(10));
        assert!(!TaskPlan::One("b".into()).switch_after(1_000));
        assert_eq!(TaskPlan::Current.first(), None);
    }

    #[test]
    fn a_bad_task_plan_is_refused_naming_what_is_wrong() {
        for (tasks, every, says) in [
            (&["a/b"][..], None, "invalid task name \"a/b\""),
            (&[""], None, "is empty"),
            (&["a", "a"], Some(3), "task a is given twice"),
            (&["a", "b"], None, "2 tasks given (a,b)"),
            (&["a", "b"], Some(0), "K must be 1 or more"),
            (&["a"], Some(5), "two or more tasks"),
            (&[], Some(5), "two or more tasks"),
        ] {
            let err = plan(tasks, every).unwrap_err();
            assert!(err.contains(says), "{tasks:?} {every:?}: {err}");
        }
    }
}
