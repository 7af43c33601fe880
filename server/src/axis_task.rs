//! One tokio task per axis owns its [`Axis`]: requests for one axis are handled in order,
//! requests for different axes never wait on each other, except that a trial waits for its
//! share of the bytes that may wait for commits at once ([`crate::in_flight`]).
//!
//! The trial path has two hand-offs. The query arrives on Zenoh's thread and goes straight into
//! this axis's queue (one); the task learns, inline when the step is cheap (tens of µs) and on
//! the bounded learning pool when it is not ([`crate::learning`]), encodes the stored state
//! and the reply, and hands both with the query to the committer (two), which has each reply
//! of its batch sent after the one fsync ([`crate::replies`]). The task waits for that commit
//! before it takes the next request, so what it answers from is always what is stored; if the
//! commit fails it goes back to the stored state and answers with the error.

use ilc_proto::codec::{self, encode_next_input_as, encode_value, Version};
use ilc_proto::TrialReport;
use ilc_proto::{
    AxisConfig, AxisEvent, AxisStatus, ErrorReply, EventNotice, FrequencyResponse, Guard, Keys,
    Limits, Message, NextInput, Progress, ReferenceSpec, RunSummary, TrialRecord,
};
use tokio::sync::{mpsc, oneshot};

use crate::store::retention::Retention;
use tokio::task::JoinHandle;
use zenoh::query::Query;

use crate::axis::{Axis, Outcome};
use crate::blocking::off_worker;
use crate::clock::unix_ms;
use crate::committer::{Committer, Reply};
use crate::learning::LearningPool;
use crate::presence::Presence;
use crate::store::{encode_signals, Store, Write};
use crate::Error;

/// Requests queued per axis; a trial-key request past them is refused as `busy`.
const QUEUE: usize = 64;

enum Command {
    /// A trial report on the trial key, answered with the next input in the version it came
    /// in.
    Trial(TrialReport, Query, Version),
    /// An input request on the trial key, for the current task or the one it names (a switch,
    /// stored before it is answered), answered with that task's input.
    Input(Option<String>, Query, Version),
    Status(oneshot::Sender<AxisStatus>),
    /// The configuration, with the reference of the task named, if one is.
    Config(Option<String>, oneshot::Sender<Result<AxisConfig, Error>>),
    PlantEstimate(oneshot::Sender<Result<FrequencyResponse, Error>>),
    Reset(oneshot::Sender<Result<AxisStatus, Error>>),
    Hold(oneshot::Sender<Result<AxisStatus, Error>>),
    Resume(oneshot::Sender<Result<AxisStatus, Error>>),
    Run(oneshot::Sender<RunSummary>),
    SetLimits(Limits, Guard, oneshot::Sender<Result<AxisStatus, Error>>),
    AddTask(
        String,
        ReferenceSpec,
        oneshot::Sender<Result<AxisStatus, Error>>,
    ),
    RemoveTask(String, oneshot::Sender<Result<AxisStatus, Error>>),
    /// The learned input of a task (the current one when `None`).
    TaskInput(Option<String>, oneshot::Sender<Result<NextInput, Error>>),
    /// The reference of the task whose id is given; `None` once it was removed.
    TaskReference(u32, oneshot::Sender<Option<ReferenceSpec>>),
    /// Archive the run in progress and delete the axis from the store; the task then ends.
    Remove(oneshot::Sender<Result<(), Error>>),
}

/// What every axis task shares.
#[derive(Clone)]
pub struct Shared {
    pub committer: Committer,
    pub presence: Presence,
    pub session: zenoh::Session,
    pub keys: Keys,
    pub store: std::sync::Arc<Store>,
    /// This server's name, as in its `<ns>/alive/server/<name>` token (its Zenoh id).
    pub server: String,
    /// Store each accepted trial's u, y and drive report ([`crate::store::TrialSignals`]).
    pub keep_signals: bool,
    /// Which of each axis's signals stay ([`crate::store::retention`]).
    pub retention: std::sync::Arc<crate::store::retention::Rules>,
    /// Where heavy learning steps run, apart from the async workers.
    pub learning: LearningPool,
    /// The store's disk as last measured ([`crate::disk`]).
    pub disk: crate::disk::Shared,
    /// What the metrics endpoint counts ([`crate::metrics`]).
    pub counters: crate::metrics::Counters,
    /// The bound on trials waiting for their commit ([`crate::in_flight`]).
    pub in_flight: crate::in_flight::InFlight,
}

/// Talks to one axis task; cheap to clone. The task ends when every handle is dropped.
#[derive(Clone)]
pub struct AxisHandle {
    tx: mpsc::Sender<Command>,
    axis: std::sync::Arc<str>,
    counters: crate::metrics::Counters,
}

impl AxisHandle {
    pub fn spawn(axis: Axis, shared: Shared) -> (AxisHandle, JoinHandle<()>) {
        let (tx, rx) = mpsc::channel(QUEUE);
        let handle = AxisHandle {
            tx,
            axis: axis.id().into(),
            counters: shared.counters.clone(),
        };
        let task = tokio::spawn(run(axis, shared, rx));
        (handle, task)
    }

    /// Queues a trial-key query from a thread outside the runtime (Zenoh's). A full queue
    /// answers `busy` at once, changing nothing: a waiter per request would keep each query
    /// (up to 32 MiB) in memory for as long as the axis is behind, and the plant sends the
    /// same request again after a pause.
    pub fn queue_trial(
        &self,
        report: TrialReport,
        query: Query,
        version: Version,
        rt: &tokio::runtime::Handle,
    ) {
        self.queue(Command::Trial(report, query, version), rt);
    }

    /// [`AxisHandle::queue_trial`] for an input request, of `task` when it names one.
    pub fn queue_input(
        &self,
        task: Option<String>,
        query: Query,
        version: Version,
        rt: &tokio::runtime::Handle,
    ) {
        self.queue(Command::Input(task, query, version), rt);
    }

    fn queue(&self, command: Command, rt: &tokio::runtime::Handle) {
        match self.tx.try_send(command) {
            Ok(()) => {}
            Err(mpsc::error::TrySendError::Full(command)) => {
                self.counters.busy(&self.axis);
                let busy = Error::Busy {
                    axis: self.axis.to_string(),
                    queued: QUEUE,
                };
                refuse(command, &busy, rt);
            }
            Err(mpsc::error::TrySendError::Closed(command)) => {
                refuse(command, &Error::ShuttingDown, rt);
            }
        }
    }

    /// Requests waiting in the axis's queue now.
    pub fn queue_depth(&self) -> usize {
        self.tx.max_capacity() - self.tx.capacity()
    }

    pub async fn status(&self) -> Result<AxisStatus, Error> {
        self.ask(Command::Status).await
    }

    /// The configuration the axis was created with, with the reference of `task` when it
    /// names one (the first task's when `None`).
    pub async fn definition(&self, task: Option<String>) -> Result<AxisConfig, Error> {
        self.ask(|reply| Command::Config(task, reply)).await?
    }

    /// The plant's frequency response as the axis's law estimates it.
    pub async fn plant_estimate(&self) -> Result<FrequencyResponse, Error> {
        self.ask(Command::PlantEstimate).await?
    }

    /// Starts the axis again at iteration 1 in a new run; the old run's trials are kept.
    pub async fn reset(&self) -> Result<AxisStatus, Error> {
        self.ask(Command::Reset).await?
    }

    /// Holds the axis by hand, stored before it answers.
    pub async fn hold(&self) -> Result<AxisStatus, Error> {
        self.ask(Command::Hold).await?
    }

    /// Lets a held axis learn again, stored before it answers.
    pub async fn resume(&self) -> Result<AxisStatus, Error> {
        self.ask(Command::Resume).await?
    }

    /// The run in progress.
    pub async fn run_summary(&self) -> Result<RunSummary, Error> {
        self.ask(Command::Run).await
    }

    /// Replaces the limits and guard, the current input projected onto them at once; stored
    /// before it answers.
    pub async fn set_limits(&self, limits: Limits, guard: Guard) -> Result<AxisStatus, Error> {
        self.ask(|reply| Command::SetLimits(limits, guard, reply))
            .await?
    }

    /// Adds a task, stored before it answers.
    pub async fn add_task(
        &self,
        name: String,
        reference: ReferenceSpec,
    ) -> Result<AxisStatus, Error> {
        self.ask(|reply| Command::AddTask(name, reference, reply))
            .await?
    }

    /// Removes a task other than the current one, stored before it answers.
    pub async fn remove_task(&self, name: String) -> Result<AxisStatus, Error> {
        self.ask(|reply| Command::RemoveTask(name, reply)).await?
    }

    /// The input a task learned last (the current input for the task the axis is on).
    pub async fn task_input(&self, task: Option<String>) -> Result<NextInput, Error> {
        self.ask(|reply| Command::TaskInput(task, reply)).await?
    }

    /// The reference of task `id`, `None` for a task removed since.
    pub async fn task_reference(&self, id: u32) -> Result<Option<ReferenceSpec>, Error> {
        self.ask(|reply| Command::TaskReference(id, reply)).await
    }

    /// Archives the run in progress and deletes the axis from the store; the task ends once
    /// that is stored, refusing whatever was queued behind it as `unknown-axis`.
    pub async fn remove(&self) -> Result<(), Error> {
        self.ask(Command::Remove).await?
    }

    async fn ask<T>(
        &self,
        command: impl FnOnce(oneshot::Sender<T>) -> Command,
    ) -> Result<T, Error> {
        let (tx, rx) = oneshot::channel();
        self.tx
            .send(command(tx))
            .await
            .map_err(|_| Error::ShuttingDown)?;
        rx.await.map_err(|_| Error::ShuttingDown)
    }
}

/// Answers a trial-key query with `error`, from `rt`'s blocking threads; any other command's
/// reply channel is dropped, which its asker reads as the task gone.
fn refuse(command: Command, error: &Error, rt: &tokio::runtime::Handle) {
    if let Command::Trial(_, query, version) | Command::Input(_, query, version) = command {
        crate::replies::answer(rt, query, error_bytes(error, version));
    }
}

async fn run(mut axis: Axis, shared: Shared, mut rx: mpsc::Receiver<Command>) {
    while let Some(command) = rx.recv().await {
        // Replies go to queries that may have timed out; a closed channel is no error.
        match command {
            Command::Trial(report, query, version) => {
                let samples = axis.current().u.len();
                // Held until the trial is answered: what it encodes waits for the commit.
                let _share = shared.in_flight.enter(samples).await;
                let now = unix_ms();
                shared.presence.report(axis.id(), now);
                // Without signals there is nothing to prune.
                let signals = shared
                    .keep_signals
                    .then(|| shared.retention.for_axis(axis.id()));
                let ((back, report), stepped) = shared
                    .learning
                    .run(samples, (axis, report), move |(axis, report)| {
                        step(axis, report, now, signals, version)
                    })
                    .await;
                axis = back;
                let asked = (query, version);
                let (record, event) = trial(&mut axis, report, now, stepped, asked, &shared).await;
                if let Some(record) = record {
                    publish(axis.id(), progress(&axis, record), &shared).await;
                }
                if let Some(event) = event {
                    tracing::warn!(axis = axis.id(), "{event}");
                    publish(axis.id(), notice(&axis, event), &shared).await;
                }
            }
            Command::Input(task, query, version) => {
                shared.presence.report(axis.id(), unix_ms());
                let switched = match task {
                    Some(name) => switch_task(&mut axis, &name, &shared).await,
                    None => Ok(()),
                };
                match switched {
                    Ok(()) => reply(query, input_bytes(axis.current(), version)),
                    Err(e) => reply(query, error_bytes(&e, version)),
                }
            }
            Command::Status(reply) => {
                let _ = reply.send(status(&axis, &shared));
            }
            Command::Config(task, reply) => {
                let _ = reply.send(axis.definition(task.as_deref()));
            }
            Command::PlantEstimate(reply) => {
                // O(L³) for a lifted law of L taps (about 0.1 s at L = 1024): off the worker's
                // other tasks while it runs.
                let estimate = tokio::task::block_in_place(|| axis.plant_estimate());
                let _ = reply.send(estimate);
            }
            Command::Reset(reply) => {
                let result = reset(&mut axis, &shared).await;
                let _ = reply.send(result);
            }
            Command::Hold(reply) => {
                let result = change_hold(&mut axis, &shared, Axis::hold).await;
                let _ = reply.send(result);
            }
            Command::Resume(reply) => {
                let result = change_hold(&mut axis, &shared, Axis::resume).await;
                let _ = reply.send(result);
            }
            Command::Run(reply) => {
                let _ = reply.send(axis.run_summary(None));
            }
            Command::SetLimits(limits, guard, reply) => {
                let result = set_limits(&mut axis, limits, guard, &shared).await;
                let _ = reply.send(result);
            }
            Command::AddTask(name, reference, reply) => {
                let result = match axis.add_task(&name, reference) {
                    Ok(()) => store_or_undo(&mut axis, &shared).await,
                    Err(e) => Err(e),
                };
                if result.is_ok() {
                    tracing::info!(axis = axis.id(), task = name, "task added");
                }
                let _ = reply.send(result.map(|()| status(&axis, &shared)));
            }
            Command::RemoveTask(name, reply) => {
                let result = match axis.remove_task(&name) {
                    Ok(()) => store_or_undo(&mut axis, &shared).await,
                    Err(e) => Err(e),
                };
                if result.is_ok() {
                    tracing::info!(axis = axis.id(), task = name, "task removed");
                }
                let _ = reply.send(result.map(|()| status(&axis, &shared)));
            }
            Command::TaskInput(task, reply) => {
                let input = match task {
                    Some(name) => axis.task_input(&name),
                    None => Ok(axis.current().clone()),
                };
                let _ = reply.send(input);
            }
            Command::TaskReference(id, reply) => {
                let _ = reply.send(axis.task_reference(id));
            }
            Command::Remove(reply) => {
                let result = remove(&mut axis, &shared).await;
                let removed = result.is_ok();
                let _ = reply.send(result);
                if removed {
                    rx.close();
                    let gone = Error::UnknownAxis(axis.id().to_string());
                    while let Some(command) = rx.recv().await {
                        refuse(command, &gone, &tokio::runtime::Handle::current());
                    }
                    break;
                }
            }
        }
    }
    tracing::debug!(axis = axis.id(), "axis task finished");
}

/// An accepted trial's writes for the store and its encoded reply.
type Prepared = (Vec<Write>, Vec<u8>);

/// What [`step`] made of a report: the outcome and, for an accepted trial, what it stores
/// and answers.
struct Stepped {
    outcome: Result<Outcome, Error>,
    prepared: Option<Result<Prepared, Error>>,
}

/// The CPU-heavy part of a trial, which may run on the learning pool: learning (with the
/// projection) and encoding what an accepted trial stores and answers.
fn step(
    axis: &mut Axis,
    report: &TrialReport,
    now: u64,
    signals: Option<Retention>,
    version: Version,
) -> Stepped {
    let outcome = axis.handle_report(report, now);
    let prepared = match &outcome {
        Ok(Outcome::Accepted { record, .. }) => {
            let prepared = writes(axis, record, report, signals).and_then(|writes| {
                let bytes = encode_next_input_as(axis.current(), version)?;
                Ok((writes, bytes))
            });
            axis.release_driven_input();
            Some(prepared)
        }
        _ => None,
    };
    Stepped { outcome, prepared }
}

/// Has the trial [`step`] learned from stored and answered; returns the record of a trial
/// that was new and is now stored, and the event it caused (a hold, a plant change, or a
/// conflict that was refused and counted), if it did.
async fn trial(
    axis: &mut Axis,
    report: TrialReport,
    now: u64,
    stepped: Stepped,
    (query, version): (Query, Version),
    shared: &Shared,
) -> (Option<TrialRecord>, Option<AxisEvent>) {
    let Stepped {
        mut outcome,
        prepared,
    } = stepped;
    if let Ok(Outcome::Older { iteration }) = outcome {
        outcome = recorded_hash(shared, axis.id().to_string(), axis.run(), iteration)
            .await
            .map(|recorded| axis.judge_resend(&report, recorded));
    }
    // Learned from and encoded: the samples need not wait for the commit with the trial.
    drop(report);
    let (record, event) = match outcome {
        Ok(Outcome::Current | Outcome::Older { .. }) => {
            reply(query, input_bytes(axis.current(), version));
            return (None, None);
        }
        Ok(Outcome::Conflict { trial, conflicts }) => {
            let event = AxisEvent::Conflict {
                trial,
                conflicts,
                unix_ms: now,
            };
            return (
                None,
                conflict(axis, trial, event, (query, version), shared).await,
            );
        }
        Ok(Outcome::Accepted { record, event }) => (record, event),
        Err(e) => {
            tracing::debug!(axis = axis.id(), "trial refused: {e}");
            reply(query, error_bytes(&e, version));
            return (None, None);
        }
    };
    let prepared = prepared.expect("an accepted trial was prepared by its step");
    let failed = match prepared {
        Ok((writes, bytes)) => match shared
            .committer
            .commit_and_reply(writes, Reply { query, bytes })
            .await
        {
            Ok(()) => {
                shared.counters.trial(axis.id(), record.outcome);
                tracing::debug!(
                    axis = axis.id(),
                    iteration = record.iteration,
                    e_rms = record.e_rms,
                    outcome = ?record.outcome,
                    "trial stored"
                );
                return (Some(record), event);
            }
            Err((e, reply)) => (e, reply.map(|r| r.query)),
        },
        Err(e) => (e, Some(query)),
    };
    let (e, query) = failed;
    tracing::error!(
        axis = axis.id(),
        iteration = record.iteration,
        "trial not stored: {e}"
    );
    back_to_stored(axis, shared).await;
    if let Some(query) = query {
        reply(query, error_bytes(&e, version));
    }
    (None, None)
}

/// The y hash of trial `iteration` of the axis's run as stored: `None` if the record has none
/// (recorded before protocol 4) or is not there.
async fn recorded_hash(
    shared: &Shared,
    id: String,
    run: u64,
    iteration: u64,
) -> Result<Option<u64>, Error> {
    let store = shared.store.clone();
    off_worker("the history read", move || {
        store.history(&id, run, iteration, Some(iteration))
    })
    .await
    .map(|records| records.first().and_then(|r| r.y_hash))
}

/// A conflicting report: the count is stored, then the plant is told `conflict`. If storing
/// fails the axis goes back to the store (the conflict is not counted) and the plant gets the
/// storage error instead, as for a trial. Returns the event to publish once it is stored.
async fn conflict(
    axis: &mut Axis,
    trial: u64,
    event: AxisEvent,
    (query, version): (Query, Version),
    shared: &Shared,
) -> Option<AxisEvent> {
    let refusal = Error::Conflict {
        axis: axis.id().to_string(),
        run: axis.run(),
        iteration: trial,
    };
    let failed = match axis.stored() {
        Ok(stored) => {
            let write = Write::Axis {
                id: axis.id().to_string(),
                stored,
            };
            let bytes = error_bytes(&refusal, version);
            match shared
                .committer
                .commit_and_reply(vec![write], Reply { query, bytes })
                .await
            {
                Ok(()) => {
                    shared.counters.conflict(axis.id());
                    return Some(event);
                }
                Err((e, reply)) => (e, reply.map(|r| r.query)),
            }
        }
        Err(e) => (e, Some(query)),
    };
    let (e, query) = failed;
    tracing::error!(
        axis = axis.id(),
        "conflict at trial {trial} not stored: {e}"
    );
    back_to_stored(axis, shared).await;
    if let Some(query) = query {
        reply(query, error_bytes(&e, version));
    }
    None
}

/// The store's writes for an accepted trial: its record, its signals when they are kept (and
/// the pruning of older ones by `signals`' rule, see [`crate::store::retention`]), and the
/// axis as it is now.
fn writes(
    axis: &Axis,
    record: &TrialRecord,
    report: &TrialReport,
    signals: Option<Retention>,
) -> Result<Vec<Write>, Error> {
    let mut writes = vec![Write::Trial {
        axis: axis.id().to_string(),
        run: axis.run(),
        iteration: record.iteration,
        record: encode_value(record)?,
    }];
    if let Some(rule) = signals {
        writes.push(Write::Signals {
            axis: axis.id().to_string(),
            run: axis.run(),
            iteration: record.iteration,
            signals: encode_signals(axis.driven_input(), &report.y, report.drive.as_ref())?,
        });
        writes.push(Write::Prune {
            axis: axis.id().to_string(),
            run: axis.run(),
            latest: record.iteration,
            best: axis.best_trial(),
            rule,
        });
    }
    writes.push(Write::Axis {
        id: axis.id().to_string(),
        stored: axis.stored()?,
    });
    Ok(writes)
}

/// After a failed commit the axis is ahead of the store: take the stored state again. If the
/// store cannot even be read, the axis stays as it is and the next commit tells.
async fn back_to_stored(axis: &mut Axis, shared: &Shared) {
    let store = shared.store.clone();
    let id = axis.id().to_string();
    let restored = off_worker("going back to the stored state", move || {
        let stored = store.axis(&id)?.ok_or(Error::UnknownAxis(id))?;
        Axis::restore(&stored)
    })
    .await;
    match restored {
        Ok(stored) => *axis = stored,
        Err(e) => tracing::error!(axis = axis.id(), "cannot go back to the stored state: {e}"),
    }
}

/// The reply bytes to a trial-key query that came in `version`.
fn input_bytes(input: &NextInput, version: Version) -> Vec<u8> {
    encode_next_input_as(input, version).unwrap_or_else(|e| error_bytes(&e.into(), version))
}

/// [`input_bytes`] for an error.
fn error_bytes(e: &Error, version: Version) -> Vec<u8> {
    // An ErrorReply is small and always encodes, in either version.
    codec::encode_as(Message::from(ErrorReply::from(e)), version).unwrap_or_default()
}

/// Sent off this task's worker ([`crate::replies`]); the task goes on at once.
fn reply(query: Query, bytes: Vec<u8>) {
    crate::replies::answer(&tokio::runtime::Handle::current(), query, bytes);
}

/// A publication on the axis's progress key; losing one is logged, not an error.
async fn publish(axis: &str, msg: Message, shared: &Shared) {
    let key = shared.keys.progress(axis);
    let result = match codec::encode(&msg) {
        Ok(bytes) => shared
            .session
            .put(&key, bytes)
            .await
            .map_err(|e| e.to_string()),
        Err(e) => Err(e.to_string()),
    };
    if let Err(e) = result {
        tracing::warn!(key, "{} not published: {e}", msg.name());
    }
}

fn notice(axis: &Axis, event: AxisEvent) -> Message {
    EventNotice {
        axis: axis.id().to_string(),
        event,
    }
    .into()
}

fn progress(axis: &Axis, record: TrialRecord) -> Message {
    Progress {
        axis: axis.id().to_string(),
        record,
    }
    .into()
}

/// Archives the run in progress and starts the next one, stored before it answers.
async fn reset(axis: &mut Axis, shared: &Shared) -> Result<AxisStatus, Error> {
    let now = unix_ms();
    let fresh = axis.reset_state()?;
    let writes = vec![
        Write::ArchiveRun {
            axis: axis.id().to_string(),
            run: axis.run(),
            summary: encode_value(&axis.run_summary(Some(now)))?,
        },
        Write::Axis {
            id: fresh.id().to_string(),
            stored: fresh.stored()?,
        },
    ];
    shared.committer.commit(writes).await?;
    let archived = axis.run();
    *axis = fresh;
    tracing::info!(
        axis = axis.id(),
        archived,
        "axis reset: the old trials are run {archived}"
    );
    let event = AxisEvent::Reset {
        archived,
        unix_ms: now,
    };
    publish(axis.id(), notice(axis, event), shared).await;
    Ok(status(axis, shared))
}

/// New limits and guard, stored before they are answered; undone if storing fails. The change
/// is logged old -> new.
async fn set_limits(
    axis: &mut Axis,
    limits: Limits,
    guard: Guard,
    shared: &Shared,
) -> Result<AxisStatus, Error> {
    let old = (axis.config().limits, axis.config().guard);
    axis.set_limits(limits, guard)?;
    store_or_undo(axis, shared).await?;
    tracing::warn!(
        axis = axis.id(),
        "limits changed by an operator: {:?} -> {limits:?}; guard {:?} -> {guard:?}",
        old.0,
        old.1
    );
    Ok(status(axis, shared))
}

/// Archives the run in progress and deletes the axis, in one commit.
async fn remove(axis: &mut Axis, shared: &Shared) -> Result<(), Error> {
    let writes = vec![
        Write::ArchiveRun {
            axis: axis.id().to_string(),
            run: axis.run(),
            summary: encode_value(&axis.run_summary(Some(unix_ms())))?,
        },
        Write::RemoveAxis {
            id: axis.id().to_string(),
        },
    ];
    shared.committer.commit(writes).await?;
    shared.counters.forget(axis.id());
    tracing::warn!(
        axis = axis.id(),
        run = axis.run(),
        "axis removed: its runs 1 to {} stay in the store (history --run)",
        axis.run()
    );
    Ok(())
}

/// Switches the axis to task `name` unless it is on it, stored before the plant is answered;
/// undone if the switch or storing fails.
async fn switch_task(axis: &mut Axis, name: &str, shared: &Shared) -> Result<(), Error> {
    if axis.task_to_switch_to(name)?.is_none() {
        return Ok(());
    }
    let from = axis.task().to_string();
    // Refused above; an error now is the law's or the projection's, after the switch began.
    if let Err(e) = axis.switch_task(name) {
        back_to_stored(axis, shared).await;
        return Err(e);
    }
    store_or_undo(axis, shared).await?;
    tracing::info!(axis = axis.id(), from, to = name, "task switched");
    Ok(())
}

/// Stores the axis as a change just made left it; if that fails, the axis goes back to the
/// stored state, so that what it answers from is always what is stored.
async fn store_or_undo(axis: &mut Axis, shared: &Shared) -> Result<(), Error> {
    let stored = match axis.stored() {
        Ok(stored) => stored,
        Err(e) => {
            back_to_stored(axis, shared).await;
            return Err(e);
        }
    };
    let write = Write::Axis {
        id: axis.id().to_string(),
        stored,
    };
    if let Err(e) = shared.committer.commit(vec![write]).await {
        back_to_stored(axis, shared).await;
        return Err(e);
    }
    Ok(())
}

/// Holds or resumes the axis; the change is stored before it is answered or published, and
/// undone if storing fails.
async fn change_hold(
    axis: &mut Axis,
    shared: &Shared,
    change: fn(&mut Axis, u64) -> Result<AxisEvent, Error>,
) -> Result<AxisStatus, Error> {
    let event = change(axis, unix_ms())?;
    store_or_undo(axis, shared).await?;
    // An operator's own hold or resume: news, not a fault (a guard's hold is a warning).
    tracing::info!(axis = axis.id(), "{event}");
    publish(axis.id(), notice(axis, event), shared).await;
    Ok(status(axis, shared))
}

fn status(axis: &Axis, shared: &Shared) -> AxisStatus {
    let seen = shared.presence.get(axis.id());
    let disk = *shared.disk.lock().unwrap_or_else(|p| p.into_inner());
    AxisStatus {
        plant_online: seen.online,
        last_seen_unix_ms: seen.last_seen_ms,
        server: shared.server.clone(),
        store_bytes: disk.map(|d| d.file_bytes),
        disk_free_bytes: disk.map(|d| d.free_bytes),
        ..axis.status()
    }
}
