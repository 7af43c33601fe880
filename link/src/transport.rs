//! Zenoh transport settings that keep one peer from stalling, flooding or locking out the
//! others, set on every binary's session (server, router, plants, client).
//!
//! - `transport/link/rx/max_message_size`: Zenoh reassembles a fragmented message in a buffer
//!   of at most this size and drops the message once its fragments pass it, before the
//!   application sees it. Zenoh's default is 1 GiB, so a 900 MB payload was buffered whole
//!   before the server could refuse it as `oversize`; here it is [`MAX_MESSAGE_BYTES`] plus
//!   [`ENVELOPE_BYTES`] for the key and Zenoh's own headers. Such a message is dropped
//!   without a reply (its sender sees a timeout); one below this but above
//!   `MAX_MESSAGE_BYTES` still gets `oversize`.
//! - `transport/link/tx/queue/congestion_control/block/wait_before_close`: how long a message
//!   that must not be dropped (a reply to this project's requests, a declaration) waits for
//!   room in a peer's queue before Zenoh closes that peer's session. Zenoh waits 5 s, and
//!   whoever sends waits with it, Zenoh's routing included; here [`WAIT_BEFORE_CLOSE_US`].
//! - `transport/unicast/accept_timeout` and `accept_pending`: Zenoh admits this many
//!   connections in their handshake at once and refuses the rest until one finishes or times
//!   out. Zenoh's 100 for 10 s let 100 connections that send nothing lock out every new
//!   session for 10 s; here [`ACCEPT_PENDING`] for [`ACCEPT_TIMEOUT_MS`].
//!
//! A Zenoh file's own value of any of these stands, except that the message size is never
//! set above ours (nothing larger can be a message of the protocol); `--cfg` goes in last and
//! may set anything.

use ilc_proto::MAX_MESSAGE_BYTES;

use crate::error::Error;

/// Room for a message's key expression, parameters and Zenoh's headers on top of its payload.
pub const ENVELOPE_BYTES: usize = 64 * 1024;

/// The largest message Zenoh reassembles for us.
pub const MAX_RX_MESSAGE_BYTES: usize = MAX_MESSAGE_BYTES + ENVELOPE_BYTES;

/// A healthy link frees a batch (64 KiB) in well under a millisecond on a LAN and in tens of
/// ms on a slow one; a peer whose queue stays full for this long has stopped reading. Zenoh's
/// own routing may wait this long once for such a peer (2 s here stalled a healthy axis's
/// round trip by 2.0 s); half a second closed the session of a client that was only starved
/// of CPU, at a load of 14 on two cores, while it took an 8 MB reply.
pub const WAIT_BEFORE_CLOSE_US: u64 = 1_000_000;

/// A handshake on a LAN or loopback takes milliseconds, a TLS one across a WAN well under a
/// second.
pub const ACCEPT_TIMEOUT_MS: u64 = 2_000;

/// Handshakes in progress at once.
pub const ACCEPT_PENDING: usize = 512;

const MAX_MESSAGE_SIZE: &str = "transport/link/rx/max_message_size";

/// Where `z` still has Zenoh's default for a setting above, ours; a larger message size than
/// ours comes down to it.
pub(crate) fn apply(z: &mut zenoh::Config) -> Result<(), Error> {
    let zenoh_default = zenoh::Config::default();
    for (key, ours) in [
        (
            "transport/link/tx/queue/congestion_control/block/wait_before_close",
            WAIT_BEFORE_CLOSE_US.to_string(),
        ),
        (
            "transport/unicast/accept_timeout",
            ACCEPT_TIMEOUT_MS.to_string(),
        ),
        (
            "transport/unicast/accept_pending",
            ACCEPT_PENDING.to_string(),
        ),
        (MAX_MESSAGE_SIZE, MAX_RX_MESSAGE_BYTES.to_string()),
    ] {
        if z.get_json(key).ok() == zenoh_default.get_json(key).ok() {
            insert(z, key, &ours)?;
        }
    }
    let size = z
        .get_json(MAX_MESSAGE_SIZE)
        .ok()
        .and_then(|v| v.parse::<usize>().ok());
    if size.is_none_or(|size| size > MAX_RX_MESSAGE_BYTES) {
        insert(z, MAX_MESSAGE_SIZE, &MAX_RX_MESSAGE_BYTES.to_string())?;
    }
    Ok(())
}

fn insert(z: &mut zenoh::Config, key: &str, value: &str) -> Result<(), Error> {
    z.insert_json5(key, value)
        .map_err(|e| Error::Config(format!("zenoh `{key}` = {value}: {e}")))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn get(z: &zenoh::Config, key: &str) -> String {
        z.get_json(key).unwrap()
    }

    #[test]
    fn zenoh_defaults_become_ours_and_a_files_own_values_stand() {
        let mut z = zenoh::Config::default();
        apply(&mut z).unwrap();
        assert_eq!(get(&z, MAX_MESSAGE_SIZE), MAX_RX_MESSAGE_BYTES.to_string());
        assert_eq!(get(&z, "transport/unicast/accept_timeout"), "2000");
        assert_eq!(get(&z, "transport/unicast/accept_pending"), "512");
        assert_eq!(
            get(
                &z,
                "transport/link/tx/queue/congestion_control/block/wait_before_close"
            ),
            "1000000"
        );

        let mut z = zenoh::Config::default();
        z.insert_json5("transport/unicast/accept_timeout", "7000")
            .unwrap();
        z.insert_json5(MAX_MESSAGE_SIZE, "1000000").unwrap();
        apply(&mut z).unwrap();
        assert_eq!(get(&z, "transport/unicast/accept_timeout"), "7000");
        assert_eq!(
            get(&z, MAX_MESSAGE_SIZE),
            "1000000",
            "a smaller limit stands"
        );

        let mut z = zenoh::Config::default();
        z.insert_json5(MAX_MESSAGE_SIZE, "2000000000").unwrap();
        apply(&mut z).unwrap();
        assert_eq!(
            get(&z, MAX_MESSAGE_SIZE),
            MAX_RX_MESSAGE_BYTES.to_string(),
            "no larger limit than the protocol's"
        );
    }
}
