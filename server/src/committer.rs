//! Group commit: one thread owns the store's writes and commits every batch pending at that
//! moment in a single transaction (one fsync), then answers each waiter. A trial's reply
//! travels with its writes, and this thread hands it to its own sending thread as soon as the
//! batch is durable: the second and last hand-off of the trial path (see
//! [`crate::axis_task`]). It never sends itself, so a querier that stopped reading holds up no
//! commit ([`crate::replies`]).

use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Instant;

use serde::Deserialize;
use tokio::runtime::Handle;
use tokio::sync::{mpsc, oneshot};
use zenoh::query::Query;

use crate::metrics::Counters;
use crate::store::{Store, Write};
use crate::Error;

/// How hard each commit is pushed to disk.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Durability {
    /// Every reply waits for an fsync: nothing acknowledged is lost on power failure.
    #[default]
    Immediate,
    /// For simulation studies: no fsync per commit (redb `Durability::None`); a crash of the
    /// machine may lose recent trials. Every [`RELAXED_CHECKPOINT`]th commit is durable,
    /// which also lets redb reclaim pages.
    Relaxed,
}

/// See [`Durability::Relaxed`].
pub const RELAXED_CHECKPOINT: u64 = 256;

/// A reply to send once the writes it came with are committed.
pub struct Reply {
    pub query: Query,
    pub bytes: Vec<u8>,
}

/// A failed commit's error, shared by its batch, and the reply that was not sent.
type Failed = (Arc<Error>, Option<Reply>);

struct Job {
    writes: Vec<Write>,
    reply: Option<Reply>,
    /// On failure the reply comes back unsent, for the waiter to answer with the error.
    done: oneshot::Sender<Result<(), Failed>>,
}

/// Handle for submitting writes; cheap to clone. The thread ends when every handle is gone.
#[derive(Clone)]
pub struct Committer {
    tx: mpsc::UnboundedSender<Job>,
}

impl Committer {
    /// Starts the thread; replies are sent on the blocking threads of the runtime it is
    /// started in.
    /// Each commit's duration goes to `counters`.
    pub fn start(
        store: Arc<Store>,
        durability: Durability,
        counters: Counters,
    ) -> (Committer, JoinHandle<()>) {
        let (tx, rx) = mpsc::unbounded_channel();
        let rt = Handle::current();
        let thread = std::thread::Builder::new()
            .name("ilc-committer".into())
            .spawn(move || run(&store, durability, &counters, rx, &rt))
            .expect("spawn the committer thread");
        (Committer { tx }, thread)
    }

    /// Resolves once `writes` are committed (all of them, atomically) or failed.
    pub async fn commit(&self, writes: Vec<Write>) -> Result<(), Error> {
        self.submit(writes, None).await.map_err(|(e, _)| e)
    }

    /// Commits `writes`, then sends `reply` from the committer thread. On failure nothing is
    /// sent and the reply comes back with the error (unless the thread itself has gone).
    pub async fn commit_and_reply(
        &self,
        writes: Vec<Write>,
        reply: Reply,
    ) -> Result<(), (Error, Option<Reply>)> {
        self.submit(writes, Some(reply)).await
    }

    async fn submit(
        &self,
        writes: Vec<Write>,
        reply: Option<Reply>,
    ) -> Result<(), (Error, Option<Reply>)> {
        let (done, wait) = oneshot::channel();
        if let Err(mpsc::error::SendError(job)) = self.tx.send(Job {
            writes,
            reply,
            done,
        }) {
            return Err((Error::ShuttingDown, job.reply));
        }
        match wait.await {
            Ok(result) => result.map_err(|(e, reply)| (Error::Batch(e), reply)),
            // The thread is gone, and the reply with it: the query times out at the peer.
            Err(_) => Err((Error::ShuttingDown, None)),
        }
    }
}

fn run(
    store: &Store,
    durability: Durability,
    counters: &Counters,
    mut rx: mpsc::UnboundedReceiver<Job>,
    rt: &Handle,
) {
    let mut commits: u64 = 0;
    // Replies still being sent; the thread ends only once they are.
    let mut sending: Vec<tokio::task::JoinHandle<()>> = Vec::new();
    while let Some(first) = rx.blocking_recv() {
        sending.retain(|s| !s.is_finished());
        let mut batch = vec![first];
        while let Ok(job) = rx.try_recv() {
            batch.push(job);
        }
        let writes: Vec<Write> = batch
            .iter_mut()
            .flat_map(|j| std::mem::take(&mut j.writes))
            .collect();
        commits += 1;
        let durable =
            durability == Durability::Immediate || commits.is_multiple_of(RELAXED_CHECKPOINT);
        // A failed commit closes the store; the next batch opens it again (Store::commit).
        let started = Instant::now();
        let result = store.commit(&writes, durable).map_err(Arc::new);
        counters.commit(started.elapsed());
        if let Err(e) = &result {
            tracing::error!(jobs = batch.len(), "commit failed: {e}");
        } else {
            tracing::trace!(jobs = batch.len(), writes = writes.len(), "committed");
        }
        for job in batch {
            // A waiter that went away (its query was dropped) needs no answer.
            match &result {
                Ok(()) => {
                    if let Some(reply) = job.reply {
                        sending.push(crate::replies::answer(rt, reply.query, reply.bytes));
                    }
                    let _ = job.done.send(Ok(()));
                }
                Err(e) => {
                    let _ = job.done.send(Err((e.clone(), job.reply)));
                }
            }
        }
    }
    for reply in sending {
        // A reply that panicked was logged by tokio; nothing is left to wait for.
        let _ = rt.block_on(reply);
    }
}
