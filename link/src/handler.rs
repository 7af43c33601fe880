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
        let (sender, receiver) = flume::bounded(CAPACITY);
        let callback = move |t| {
            // Err only when the receiver is gone.
            let _ = sender.send(t);
        };
        (Callback::from(callback), receiver)
    }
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
}
