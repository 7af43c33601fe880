//! Replies leave on tokio's blocking threads, each on its own, never on an async worker or the
//! committer's thread.
//!
//! A reply inherits its query's congestion control, `Block` for this project's requests (so
//! that a burst loses none), and Zenoh then holds the sending thread until the querier's
//! queue has room: for a peer that stopped reading, until Zenoh gives up on it and closes its
//! session (`wait_before_close`, see [`ilc_link::transport`]). Sent from a shared thread,
//! that wait was every axis's: the committer answers its whole batch, and a worker blocked
//! in a reply runs no other axis task. Ending a query (dropping it, which sends Zenoh's final
//! response) is a send too, and goes the same way.

use tokio::runtime::Handle;
use tokio::task::JoinHandle;
use zenoh::query::Query;
use zenoh::Wait;

/// Sends `replies` (key, bytes) to `query`, then ends it, on a blocking thread of `rt`; the
/// handle tells when that is done (dropping it does not stop the sending).
pub fn send(rt: &Handle, query: Query, replies: Vec<(String, Vec<u8>)>) -> JoinHandle<()> {
    rt.spawn_blocking(move || {
        for (key, bytes) in replies {
            if let Err(e) = query.reply(&key, bytes).wait() {
                tracing::debug!(key, "reply not sent: {e}");
            }
        }
        drop(query);
    })
}

/// Sends `bytes` on the query's own key, then ends it.
pub fn answer(rt: &Handle, query: Query, bytes: Vec<u8>) -> JoinHandle<()> {
    let key = query.key_expr().to_string();
    send(rt, query, vec![(key, bytes)])
}

/// Ends `query` unanswered.
pub fn end(rt: &Handle, query: Query) -> JoinHandle<()> {
    send(rt, query, Vec::new())
}
