//! A Zenoh handler for receivers that may go away while Zenoh still delivers to them.

use zenoh::handlers::{Callback, IntoHandler};

/// Zenoh's default channel capacity.
const CAPACITY: usize = 256;

/// Zenoh's default FIFO handler (bounded; when it is full Zenoh waits), except that a sample
/// or reply whose receiver is gone is dropped silently.
///
/// Zenoh calls the callbacks it looked up before an undeclaration, so a sample can still
/// arrive after a subscriber was dropped, and a reply after a `get` stopped listening; its own
/// FIFO handler then logs `ERROR zenoh::api::handlers::fifo: sending on a closed channel`.
/// Our receivers do stop early on purpose (`watch --count`, Ctrl-C, a request that has its
/// reply), so nobody is left to miss that sample.
#[derive(Debug, Clone, Copy, Default)]
pub struct QuietFifo;

impl<T: Send + 'static> IntoHandler<T> for QuietFifo {
    type Handler = flume::Receiver<T>;

    fn into_handler(self) -> (Callback<T>, Self::Handler) {
        quiet(flume::bounded(CAPACITY))
    }
}

/// [`QuietFifo`] without a bound, for a query whose replies may come before its `get`
/// returns: Zenoh answers a liveliness query for the session's own tokens inline, and a
/// bounded channel then fills before anyone reads it and holds the query to its timeout (a
/// server claiming 1000 axes took 60 s to start).
#[derive(Debug, Clone, Copy, Default)]
pub struct QuietUnbounded;

impl<T: Send + 'static> IntoHandler<T> for QuietUnbounded {
    type Handler = flume::Receiver<T>;

    fn into_handler(self) -> (Callback<T>, Self::Handler) {
        quiet(flume::unbounded())
    }
}

fn quiet<T: Send + 'static>(
    (sender, receiver): (flume::Sender<T>, flume::Receiver<T>),
) -> (Callback<T>, flume::Receiver<T>) {
    let callback = move |t| {
        // Err only when the receiver is gone.
        let _ = sender.send(t);
    };
    (Callback::from(callback), receiver)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn delivers_in_order_and_drops_quietly_once_the_receiver_is_gone() {
        let (callback, receiver) = IntoHandler::<u32>::into_handler(QuietFifo);
        callback.call(1);
        callback.call(2);
        assert_eq!(receiver.try_recv(), Ok(1));
        assert_eq!(receiver.try_recv(), Ok(2));
        drop(receiver);
        callback.call(3);
    }

    #[test]
    fn unbounded_takes_more_than_the_bound_before_anyone_reads() {
        let (callback, receiver) = IntoHandler::<usize>::into_handler(QuietUnbounded);
        for i in 0..4 * CAPACITY {
            callback.call(i);
        }
        assert_eq!(receiver.len(), 4 * CAPACITY);
        assert_eq!(receiver.try_recv(), Ok(0));
    }
}
