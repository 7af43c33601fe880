//! The previous protocol, held to the payloads its own release wrote (fixtures/README.md):
//! every one of them reads as the message it meant, and writes back to the same bytes.

use ilc_proto::codec::{self, Version, PREVIOUS_VERSION};
use ilc_proto::{Message, ProtoError};

struct Sample {
    name: String,
    bytes: Vec<u8>,
}

fn previous_samples() -> Vec<Sample> {
    ilc_proto::samples::previous_release()
        .into_iter()
        .map(|(name, bytes)| Sample { name, bytes })
        .collect()
}

#[test]
fn every_payload_of_the_previous_release_reads_and_writes_back_byte_for_byte() {
    let samples = previous_samples();
    assert!(samples.len() > 30, "{} samples", samples.len());
    for sample in &samples {
        assert_eq!(
            u16::from_le_bytes([sample.bytes[4], sample.bytes[5]]),
            PREVIOUS_VERSION
        );
        let (msg, version) =
            codec::decode_any(&sample.bytes).unwrap_or_else(|e| panic!("{}: {e}", sample.name));
        assert_eq!(version, Version::Previous, "{}", sample.name);
        assert_eq!(msg.name(), sample.name);
        let again = codec::encode_as(msg, Version::Previous).unwrap();
        assert_eq!(again, sample.bytes, "{} does not write back", sample.name);
        // The strict decoder, which plants and clients use, still says which version it is.
        assert!(matches!(
            codec::decode(&sample.bytes),
            Err(ProtoError::Version { theirs: 7, .. })
        ));
    }
}

/// What protocol 8 added to the messages protocol 7 has.
const CHANGED: [&str; 7] = [
    "TrialReport",
    "InputRequest",
    "ExportRequest",
    "ConfigRequest",
    "AxisStatus",
    "History",
    "Progress",
];

#[test]
fn every_message_of_this_version_goes_to_the_previous_one_without_its_tasks() {
    for msg in ilc_proto::samples::messages() {
        let name = msg.name();
        if matches!(msg, Message::AddTask(_) | Message::RemoveTask(_)) {
            assert!(
                matches!(
                    codec::encode_as(msg, Version::Previous),
                    Err(ProtoError::NotInVersion { version: 7, .. })
                ),
                "{name}"
            );
            continue;
        }
        let bytes = codec::encode_as(msg.clone(), Version::Previous).unwrap();
        let (back, version) = codec::decode_any(&bytes).unwrap();
        assert_eq!(version, Version::Previous);
        if CHANGED.contains(&name) {
            // What is left of it reads back as the same protocol-7 message.
            assert_eq!(
                codec::encode_as(back, Version::Previous).unwrap(),
                bytes,
                "{name}"
            );
        } else {
            assert_eq!(bytes[6..], codec::encode(&msg).unwrap()[6..], "{name}");
            assert_eq!(back, msg);
        }
    }
}

#[test]
fn a_protocol_7_report_and_request_are_for_the_axis_s_current_task() {
    for msg in ilc_proto::samples::messages() {
        let bytes = codec::encode_as(msg.clone(), Version::Previous);
        match codec::decode_any(&bytes.unwrap_or_default()) {
            Ok((Message::TrialReport(r), _)) => assert_eq!(r.task, None),
            Ok((Message::InputRequest(r), _)) => assert_eq!(r.task, None),
            Ok((Message::History(h), _)) => {
                assert!(h
                    .records
                    .iter()
                    .all(|r| r.task == 0 && r.task_start.is_none()))
            }
            Ok((Message::AxisStatus(s), _)) => {
                assert_eq!(s.task, ilc_proto::DEFAULT_TASK);
                assert!(s.tasks.0.is_empty());
            }
            _ => {}
        }
    }
}

#[test]
fn an_unknown_task_reaches_the_previous_version_as_invalid_config_with_its_message() {
    let reply = ilc_proto::ErrorReply {
        code: ilc_proto::ErrorCode::UnknownTask,
        message: "axis \"x\" has no task \"b\"".into(),
    };
    let bytes = codec::encode_as(reply.clone().into(), Version::Previous).unwrap();
    let Ok((Message::ErrorReply(old), Version::Previous)) = codec::decode_any(&bytes) else {
        panic!("not an ErrorReply");
    };
    assert_eq!(old.code, ilc_proto::ErrorCode::InvalidConfig);
    assert_eq!(old.message, reply.message);
}

#[test]
fn an_error_code_the_previous_version_lacks_is_refused_from_it() {
    let reply = |code| {
        Message::from(ilc_proto::ErrorReply {
            code,
            message: "m".into(),
        })
    };
    // The code's index (after the 6-byte header and the 4-byte message tag).
    let new_code =
        codec::encode(&reply(ilc_proto::ErrorCode::UnknownTask)).unwrap()[10..14].to_vec();
    let mut bytes =
        codec::encode_as(reply(ilc_proto::ErrorCode::Internal), Version::Previous).unwrap();
    bytes[10..14].copy_from_slice(&new_code);
    match codec::decode_any(&bytes) {
        Err(ProtoError::Malformed(m)) => assert!(m.contains("unknown-task"), "{m}"),
        other => panic!("{other:?}"),
    }
}

#[test]
fn versions_other_than_these_two_are_refused_naming_both() {
    for theirs in [6u16, 9, 0xffff] {
        let mut bytes =
            codec::encode(&Message::from(ilc_proto::StatusRequest { axis: None })).unwrap();
        bytes[4..6].copy_from_slice(&theirs.to_le_bytes());
        match codec::decode_any(&bytes) {
            Err(ProtoError::Version { ours: 8, theirs: t }) => assert_eq!(t, theirs),
            other => panic!("version {theirs}: {other:?}"),
        }
    }
}
