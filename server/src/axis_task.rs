//! One tokio task per axis owns its [`Axis`]: requests for one axis are handled in order,
//! requests for different axes never wait on each other.
//!
//! The trial path has two hand-offs. The query arrives on Zenoh's thread and goes straight into
//! this axis's queue (one); the task learns inline (the step takes tens of µs), encodes the
//! stored state and the reply, and hands both with the query to the committer (two), which
//! replies to its whole batch itself after the one fsync. The task waits for that commit
//! before it takes the next request, so what it answers from is always what is stored; if the
//! commit fails it goes back to the stored state and answers with the error.

use ilc_proto::codec::{self, encode_next_input, encode_value};
use ilc_proto::TrialReport;
use ilc_proto::{AxisStatus, ErrorReply, Keys, Message, NextInput, Progress, TrialRecord};
use tokio::sync::{mpsc, oneshot};
use tokio::task::JoinHandle;
use zenoh::query::Query;

use crate::axis::{Axis, Outcome};
use crate::clock::unix_ms;
use crate::committer::{Committer, Reply};
use crate::presence::Presence;
use crate::store::{Store, Write};
use crate::Error;

/// Requests queued per axis before senders wait.
const QUEUE: usize = 64;

enum Command {
    /// A trial report on the trial key, answered with the next input.
    Trial(TrialReport, Query),
    /// An input request on the trial key, answered with the current input.
    Input(Query),
    Current(oneshot::Sender<NextInput>),
    Status(oneshot::Sender<AxisStatus>),
    Reset(oneshot::Sender<Result<AxisStatus, Error>>),
}

/// What every axis task shares.
#[derive(Clone)]
pub struct Shared {
    pub committer: Committer,
    pub presence: Presence,
    pub session: zenoh::Session,
    pub keys: Keys,
    pub store: std::sync::Arc<Store>,
}

/// Talks to one axis task; cheap to clone. The task ends when every handle is dropped.
#[derive(Clone)]
pub struct AxisHandle {
    tx: mpsc::Sender<Command>,
}

impl AxisHandle {
    pub fn spawn(axis: Axis, shared: Shared) -> (AxisHandle, JoinHandle<()>) {
        let (tx, rx) = mpsc::channel(QUEUE);
        let task = tokio::spawn(run(axis, shared, rx));
        (AxisHandle { tx }, task)
    }

    /// Queues a trial-key query from a thread outside the runtime (Zenoh's). A full queue
    /// does not drop it: the send then waits on a task of its own.
    pub fn queue_trial(&self, report: TrialReport, query: Query, rt: &tokio::runtime::Handle) {
        self.queue(Command::Trial(report, query), rt);
    }

    /// [`AxisHandle::queue_trial`] for an input request.
    pub fn queue_input(&self, query: Query, rt: &tokio::runtime::Handle) {
        self.queue(Command::Input(query), rt);
    }

    fn queue(&self, command: Command, rt: &tokio::runtime::Handle) {
        match self.tx.try_send(command) {
            Ok(()) => {}
            Err(mpsc::error::TrySendError::Full(command)) => {
                let tx = self.tx.clone();
                rt.spawn(async move {
                    if let Err(mpsc::error::SendError(command)) = tx.send(command).await {
                        refuse_closed(command).await;
                    }
                });
            }
            Err(mpsc::error::TrySendError::Closed(command)) => {
                rt.spawn(refuse_closed(command));
            }
        }
    }

    /// The input for the next trial.
    pub async fn current(&self) -> Result<NextInput, Error> {
        self.ask(Command::Current).await
    }

    pub async fn status(&self) -> Result<AxisStatus, Error> {
        self.ask(Command::Status).await
    }

    /// Forgets the learning and the history; the axis starts again at iteration 1.
    pub async fn reset(&self) -> Result<AxisStatus, Error> {
        self.ask(Command::Reset).await?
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

/// A queued query whose axis task has gone (shutdown) still gets an answer.
async fn refuse_closed(command: Command) {
    if let Command::Trial(_, query) | Command::Input(query) = command {
        reply(&query, error_bytes(&Error::ShuttingDown)).await;
    }
}

async fn run(mut axis: Axis, shared: Shared, mut rx: mpsc::Receiver<Command>) {
    while let Some(command) = rx.recv().await {
        // Replies go to queries that may have timed out; a closed channel is no error.
        match command {
            Command::Trial(report, query) => {
                if let Some(record) = trial(&mut axis, &report, query, &shared).await {
                    publish_progress(axis.id().to_string(), record, &shared).await;
                }
            }
            Command::Input(query) => {
                shared.presence.report(axis.id(), unix_ms());
                reply(&query, input_bytes(axis.current())).await;
            }
            Command::Current(reply) => {
                let _ = reply.send(axis.current().clone());
            }
            Command::Status(reply) => {
                let _ = reply.send(status(&axis, &shared));
            }
            Command::Reset(reply) => {
                let result = reset(&mut axis, &shared).await;
                let _ = reply.send(result);
            }
        }
    }
    tracing::debug!(axis = axis.id(), "axis task finished");
}

/// Learns from `report` and has it stored and answered; returns the record of a trial that
/// was new and is now stored.
async fn trial(
    axis: &mut Axis,
    report: &TrialReport,
    query: Query,
    shared: &Shared,
) -> Option<TrialRecord> {
    let now = unix_ms();
    shared.presence.report(axis.id(), now);
    let record = match axis.handle_report(report, now) {
        Ok(Outcome::Current) => {
            reply(&query, input_bytes(axis.current())).await;
            return None;
        }
        Ok(Outcome::Learned(record)) => record,
        Err(e) => {
            tracing::debug!(axis = axis.id(), "trial refused: {e}");
            reply(&query, error_bytes(&e)).await;
            return None;
        }
    };
    let prepared = writes(axis, &record).and_then(|writes| {
        let bytes = encode_next_input(axis.current())?;
        Ok((writes, bytes))
    });
    let failed = match prepared {
        Ok((writes, bytes)) => match shared
            .committer
            .commit_and_reply(writes, Reply { query, bytes })
            .await
        {
            Ok(()) => {
                tracing::debug!(
                    axis = axis.id(),
                    iteration = record.iteration,
                    e_rms = record.e_rms,
                    "trial learned"
                );
                return Some(record);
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
    back_to_stored(axis, shared);
    if let Some(query) = query {
        reply(&query, error_bytes(&e)).await;
    }
    None
}

/// The store's writes for a learned trial: its record and the axis as it is now.
fn writes(axis: &Axis, record: &TrialRecord) -> Result<Vec<Write>, Error> {
    Ok(vec![
        Write::Trial {
            axis: axis.id().to_string(),
            iteration: record.iteration,
            record: encode_value(record)?,
        },
        Write::Axis {
            id: axis.id().to_string(),
            stored: axis.stored()?,
        },
    ])
}

/// After a failed commit the axis is ahead of the store: take the stored state again. If the
/// store cannot even be read, the axis stays as it is and the next commit tells.
fn back_to_stored(axis: &mut Axis, shared: &Shared) {
    let restored = shared
        .store
        .axis(axis.id())
        .and_then(|stored| stored.ok_or_else(|| Error::UnknownAxis(axis.id().to_string())))
        .and_then(|stored| Axis::restore(&stored));
    match restored {
        Ok(stored) => *axis = stored,
        Err(e) => tracing::error!(axis = axis.id(), "cannot go back to the stored state: {e}"),
    }
}

fn input_bytes(input: &NextInput) -> Vec<u8> {
    encode_next_input(input).unwrap_or_else(|e| error_bytes(&e.into()))
}

fn error_bytes(e: &Error) -> Vec<u8> {
    // An ErrorReply is small and always encodes.
    codec::encode(&Message::from(ErrorReply::from(e))).unwrap_or_default()
}

async fn reply(query: &Query, bytes: Vec<u8>) {
    if let Err(e) = query.reply(query.key_expr().clone(), bytes).await {
        tracing::debug!(key = %query.key_expr(), "reply not sent: {e}");
    }
}

async fn publish_progress(axis: String, record: TrialRecord, shared: &Shared) {
    let key = shared.keys.progress(&axis);
    let msg = Message::from(Progress { axis, record });
    let result = match codec::encode(&msg) {
        Ok(bytes) => shared
            .session
            .put(&key, bytes)
            .await
            .map_err(|e| e.to_string()),
        Err(e) => Err(e.to_string()),
    };
    if let Err(e) = result {
        tracing::warn!(key, "progress not published: {e}");
    }
}

async fn reset(axis: &mut Axis, shared: &Shared) -> Result<AxisStatus, Error> {
    let fresh = axis.reset_state()?;
    let writes = vec![
        Write::ClearHistory(axis.id().to_string()),
        Write::Axis {
            id: fresh.id().to_string(),
            stored: fresh.stored()?,
        },
    ];
    shared.committer.commit(writes).await?;
    *axis = fresh;
    tracing::info!(axis = axis.id(), "axis reset");
    Ok(status(axis, shared))
}

fn status(axis: &Axis, shared: &Shared) -> AxisStatus {
    let seen = shared.presence.get(axis.id());
    AxisStatus {
        plant_online: seen.online,
        last_seen_unix_ms: seen.last_seen_ms,
        ..axis.status()
    }
}
