//! One tokio task per axis owns its [`Axis`]: requests for one axis are handled in order,
//! requests for different axes never wait on each other. The FFT work runs on the blocking
//! pool; each accepted trial is committed before its reply leaves.

use ilc_proto::{codec, AxisStatus, Keys, Message, NextInput, Progress, TrialRecord, TrialReport};
use tokio::sync::{mpsc, oneshot};
use tokio::task::JoinHandle;

use crate::axis::{Axis, Outcome};
use crate::clock::unix_ms;
use crate::committer::Committer;
use crate::presence::Presence;
use crate::store::Write;
use crate::Error;

/// Requests queued per axis before senders wait.
const QUEUE: usize = 64;

enum Command {
    Trial(TrialReport, oneshot::Sender<Result<NextInput, Error>>),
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

    /// Learns from a trial report (or answers a resend); see [`Axis::handle_report`].
    pub async fn trial(&self, report: TrialReport) -> Result<NextInput, Error> {
        self.ask(|tx| Command::Trial(report, tx)).await?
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

async fn run(mut axis: Axis, shared: Shared, mut rx: mpsc::Receiver<Command>) {
    while let Some(command) = rx.recv().await {
        // Replies go to queries that may have timed out; a closed channel is no error.
        match command {
            Command::Trial(report, reply) => {
                let (back, result) = trial(axis, report, &shared).await;
                axis = back;
                // The plant waits for the reply, watchers for progress: reply first.
                let learned = result.as_ref().ok().and_then(|(_, record)| *record);
                let _ = reply.send(result.map(|(next, _)| next));
                if let Some(record) = learned {
                    publish_progress(axis.id().to_string(), record, &shared).await;
                }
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

/// Takes the axis by value so the FFT work can move to the blocking pool, and hands it back
/// with the next input and, when the trial was new and is now stored, its record.
async fn trial(
    mut axis: Axis,
    report: TrialReport,
    shared: &Shared,
) -> (Axis, Result<(NextInput, Option<TrialRecord>), Error>) {
    let now = unix_ms();
    shared.presence.report(axis.id(), now);
    let work = tokio::task::spawn_blocking(move || {
        let outcome = axis.handle_report(&report, now);
        (axis, outcome)
    });
    let (mut axis, outcome) = match work.await {
        Ok(done) => done,
        // A panic inside the law loses the axis; the stored state is intact.
        Err(e) => panic!("learning step panicked: {e}"),
    };
    let prepared = match outcome {
        Ok(Outcome::Current(input)) => return (axis, Ok((input, None))),
        Ok(Outcome::Update(prepared)) => *prepared,
        Err(e) => return (axis, Err(e)),
    };
    let record = prepared.record;
    let writes = vec![
        Write::Trial {
            axis: axis.id().to_string(),
            record,
        },
        Write::Axis(Box::new(prepared.state.clone())),
    ];
    if let Err(e) = shared.committer.commit(writes).await {
        tracing::error!(
            axis = axis.id(),
            iteration = record.iteration,
            "trial not stored: {e}"
        );
        if let Err(e) = axis.rollback(prepared) {
            tracing::error!(axis = axis.id(), "law state not restored: {e}");
        }
        return (axis, Err(e));
    }
    axis.apply(prepared);
    tracing::debug!(
        axis = axis.id(),
        iteration = record.iteration,
        e_rms = record.e_rms,
        "trial learned"
    );
    let next = axis.current().clone();
    (axis, Ok((next, Some(record))))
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
        Write::Axis(Box::new(fresh.state().clone())),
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
