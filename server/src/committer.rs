//! Group commit: one thread owns the store's writes and commits every batch pending at that
//! moment in a single transaction (one fsync), then answers each waiter.

use std::sync::Arc;
use std::thread::JoinHandle;

use serde::Deserialize;
use tokio::sync::{mpsc, oneshot};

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

struct Job {
    writes: Vec<Write>,
    done: oneshot::Sender<Result<(), Arc<Error>>>,
}

/// Handle for submitting writes; cheap to clone. The thread ends when every handle is gone.
#[derive(Clone)]
pub struct Committer {
    tx: mpsc::UnboundedSender<Job>,
}

impl Committer {
    pub fn start(store: Arc<Store>, durability: Durability) -> (Committer, JoinHandle<()>) {
        let (tx, rx) = mpsc::unbounded_channel();
        let thread = std::thread::Builder::new()
            .name("ilc-committer".into())
            .spawn(move || run(&store, durability, rx))
            .expect("spawn the committer thread");
        (Committer { tx }, thread)
    }

    /// Resolves once `writes` are committed (all of them, atomically) or failed.
    pub async fn commit(&self, writes: Vec<Write>) -> Result<(), Error> {
        let (done, wait) = oneshot::channel();
        self.tx
            .send(Job { writes, done })
            .map_err(|_| Error::ShuttingDown)?;
        match wait.await {
            Ok(result) => result.map_err(Error::Batch),
            Err(_) => Err(Error::ShuttingDown),
        }
    }
}

fn run(store: &Store, durability: Durability, mut rx: mpsc::UnboundedReceiver<Job>) {
    let mut commits: u64 = 0;
    while let Some(first) = rx.blocking_recv() {
        let mut batch = vec![first];
        while let Ok(job) = rx.try_recv() {
            batch.push(job);
        }
        let writes: Vec<Write> = batch
            .iter()
            .flat_map(|j| j.writes.iter().cloned())
            .collect();
        commits += 1;
        let durable =
            durability == Durability::Immediate || commits.is_multiple_of(RELAXED_CHECKPOINT);
        // A failed commit closes the store; the next batch opens it again (Store::commit).
        let result = store.commit(&writes, durable).map_err(Arc::new);
        if let Err(e) = &result {
            tracing::error!(jobs = batch.len(), "commit failed: {e}");
        } else {
            tracing::trace!(jobs = batch.len(), writes = writes.len(), "committed");
        }
        for job in batch {
            // A waiter that went away (its query was dropped) needs no answer.
            let _ = job.done.send(result.clone());
        }
    }
}
