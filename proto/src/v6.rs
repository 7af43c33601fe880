//! Protocol 6, frozen: what a peer of the previous release sends and reads, so that a server of
//! this release answers it in its own version (README.md, "Upgrading a line").
//!
//! What protocol 7 changed: the error code `busy` (index 22) is new. No message's layout
//! changed, so every protocol-6 message is the current one, byte for byte; what is frozen here
//! is the set of error codes protocol 6 has ([`LAST_CODE`]) and what its peers are told in
//! place of the one it lacks. Nothing here may change: a change is a new protocol, and then
//! protocol 7 is frozen beside this one, copying only the types whose layout changes.

use crate::error::ProtoError;
use crate::messages::{ErrorCode, ErrorReply, Message};

/// The version this module is.
pub const VERSION: u16 = 6;

/// Protocol 6's last error code: the codes after it in [`ErrorCode`] are newer.
const LAST_CODE: ErrorCode = ErrorCode::NoModel;

fn known(code: ErrorCode) -> bool {
    code as u32 <= LAST_CODE as u32
}

/// A protocol-6 message read as the current one. Refused: an error code protocol 6 does not
/// have, which the shared enum would otherwise read as a newer code.
pub fn read(msg: Message) -> Result<Message, ProtoError> {
    match &msg {
        Message::ErrorReply(reply) if !known(reply.code) => Err(ProtoError::Malformed(format!(
            "error code {} does not exist in protocol {VERSION}",
            reply.code
        ))),
        _ => Ok(msg),
    }
}

/// What a protocol-6 peer can read of `msg`: a `busy` refusal goes as `storage`, which its
/// plants answer the same way (a pause, then the same request again); its message still says
/// busy.
pub fn write(msg: Message) -> Message {
    match msg {
        Message::ErrorReply(ErrorReply {
            code: ErrorCode::Busy,
            message,
        }) => Message::ErrorReply(ErrorReply {
            code: ErrorCode::Storage,
            message,
        }),
        other => other,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_code_after_the_last_known_one_is_mapped_for_protocol_6() {
        // A new code must be mapped in `write`, or a protocol-6 peer reads a code it lacks.
        for code in crate::messages::tests::all_error_codes() {
            let sent = write(Message::from(ErrorReply {
                code,
                message: "m".into(),
            }));
            let Message::ErrorReply(reply) = sent else {
                panic!("not an ErrorReply");
            };
            assert!(
                known(reply.code),
                "{code} reaches protocol 6 as {}",
                reply.code
            );
            assert_eq!(reply.code == code, known(code), "{code}");
        }
    }
}
