//! Bytes ⇄ [`Message`]. The only module that knows about bincode.
//!
//! Layout of every payload (all integers little-endian):
//!
//! | offset | size | content                                                   |
//! |--------|------|-----------------------------------------------------------|
//! | 0      | 4    | [`MAGIC`] `49 4c 43 00` (`"ILC\0"`)                       |
//! | 4      | 2    | [`PROTOCOL_VERSION`] as u16                                |
//! | 6      | …    | bincode 2 body, standard config, fixed-width ints          |
//!
//! README.md spells out the body encoding for non-Rust peers.

use bincode::config::{self, Config};
use bincode::error::DecodeError;

use crate::error::ProtoError;
use crate::limits::MAX_MESSAGE_BYTES;
use crate::messages::{Message, NextInput};

/// First four bytes of every payload.
pub const MAGIC: [u8; 4] = *b"ILC\0";

/// Bumped on any change to the layout of any message.
pub const PROTOCOL_VERSION: u16 = 8;

/// The version before [`PROTOCOL_VERSION`], frozen in [`crate::v7`]: a server answers a peer
/// of the previous release in its own version ([`decode_any`], [`encode_as`]).
pub const PREVIOUS_VERSION: u16 = crate::v7::VERSION;

/// A protocol version this crate speaks, as a peer's payload said.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Version {
    /// [`PROTOCOL_VERSION`].
    Current,
    /// [`PREVIOUS_VERSION`].
    Previous,
}

impl Version {
    /// Its number in the header.
    pub fn number(self) -> u16 {
        match self {
            Version::Current => PROTOCOL_VERSION,
            Version::Previous => PREVIOUS_VERSION,
        }
    }
}

/// Magic plus version.
pub const HEADER_LEN: usize = 6;

/// Fixed-width ints keep the layout easy to write by hand in other languages; the limit
/// stops a forged length prefix from allocating more than a whole payload could hold.
fn bincode_config() -> impl Config {
    config::standard()
        .with_little_endian()
        .with_fixed_int_encoding()
        .with_limit::<MAX_MESSAGE_BYTES>()
}

/// Header plus body. Fails with [`ProtoError::Oversize`] past [`MAX_MESSAGE_BYTES`], since
/// the peer would reject it anyway.
pub fn encode(msg: &Message) -> Result<Vec<u8>, ProtoError> {
    encode_body(PROTOCOL_VERSION, 64, &[], msg, msg.name())
}

/// [`encode`] in `version`: for the previous one, what its peer can read of `msg`
/// ([`crate::v7`]), or [`ProtoError::NotInVersion`] for a message it does not have.
pub fn encode_as(msg: Message, version: Version) -> Result<Vec<u8>, ProtoError> {
    match version {
        Version::Current => encode(&msg),
        Version::Previous => {
            let name = msg.name();
            let old = crate::v7::Message::try_from(msg)?;
            encode_body(PREVIOUS_VERSION, 64, &[], &old, name)
        }
    }
}

/// The bytes [`encode`] gives for `Message::NextInput(input.clone())`, without the clone: the
/// server answers every trial with one, and u can hold 2^20 samples.
pub fn encode_next_input(input: &NextInput) -> Result<Vec<u8>, ProtoError> {
    encode_next_input_as(input, Version::Current)
}

/// [`encode_next_input`] in `version`: `NextInput` has the same tag and layout in both.
pub fn encode_next_input_as(input: &NextInput, version: Version) -> Result<Vec<u8>, ProtoError> {
    /// `Message::NextInput`'s wire index (README.md, pinned by the tests).
    const NEXT_INPUT: u32 = 2;
    let capacity = 4 + 64 + 8 * input.u.len();
    encode_body(
        version.number(),
        capacity,
        &NEXT_INPUT.to_le_bytes(),
        input,
        "NextInput",
    )
}

/// The header of `version`, then `tag` (a variant index written by hand), then `value`;
/// refused past [`MAX_MESSAGE_BYTES`]. `capacity` is the expected body size.
fn encode_body<T: serde::Serialize>(
    version: u16,
    capacity: usize,
    tag: &[u8],
    value: &T,
    message: &'static str,
) -> Result<Vec<u8>, ProtoError> {
    let mut out = Vec::with_capacity(HEADER_LEN + capacity);
    out.extend_from_slice(&MAGIC);
    out.extend_from_slice(&version.to_le_bytes());
    out.extend_from_slice(tag);
    bincode::serde::encode_into_std_write(value, &mut out, bincode_config()).map_err(|e| {
        ProtoError::Encode {
            message,
            reason: e.to_string(),
        }
    })?;
    if out.len() > MAX_MESSAGE_BYTES {
        return Err(ProtoError::Oversize {
            len: out.len(),
            max: MAX_MESSAGE_BYTES,
        });
    }
    Ok(out)
}

/// Checks size, magic and version, then decodes the body, which must use every byte.
pub fn decode(bytes: &[u8]) -> Result<Message, ProtoError> {
    let (theirs, body) = split(bytes)?;
    if theirs != PROTOCOL_VERSION {
        return Err(ProtoError::Version {
            ours: PROTOCOL_VERSION,
            theirs,
        });
    }
    decode_body(body, Message::name)
}

/// [`decode`] of a payload in this version or the previous one, which is read as the
/// current message it means ([`crate::v7`]); with the version it came in, to answer in.
pub fn decode_any(bytes: &[u8]) -> Result<(Message, Version), ProtoError> {
    match split(bytes)? {
        (PROTOCOL_VERSION, body) => Ok((decode_body(body, Message::name)?, Version::Current)),
        (PREVIOUS_VERSION, body) => {
            let old: crate::v7::Message = decode_body(body, |_| "protocol-7 message")?;
            Ok((old.try_into()?, Version::Previous))
        }
        (theirs, _) => Err(ProtoError::Version {
            ours: PROTOCOL_VERSION,
            theirs,
        }),
    }
}

/// The version a payload's header names, and its body: after the size and the magic are
/// checked.
fn split(bytes: &[u8]) -> Result<(u16, &[u8]), ProtoError> {
    if bytes.len() > MAX_MESSAGE_BYTES {
        return Err(ProtoError::Oversize {
            len: bytes.len(),
            max: MAX_MESSAGE_BYTES,
        });
    }
    if bytes.len() < HEADER_LEN {
        return Err(ProtoError::Malformed(format!(
            "payload of {} bytes is shorter than the {HEADER_LEN}-byte header",
            bytes.len()
        )));
    }
    let (header, body) = bytes.split_at(HEADER_LEN);
    if header[..4] != MAGIC {
        return Err(ProtoError::BadMagic {
            found: [header[0], header[1], header[2], header[3]],
            expected: MAGIC,
        });
    }
    Ok((u16::from_le_bytes([header[4], header[5]]), body))
}

/// A message body, which must use every byte; `name` says what it was, for the error.
fn decode_body<T: serde::de::DeserializeOwned>(
    body: &[u8],
    name: fn(&T) -> &'static str,
) -> Result<T, ProtoError> {
    let (msg, used): (T, usize) = bincode::serde::decode_from_slice(body, bincode_config())
        .map_err(|e| ProtoError::Malformed(describe(&e)))?;
    if used != body.len() {
        return Err(ProtoError::Malformed(format!(
            "{} trailing bytes after a {}",
            body.len() - used,
            name(&msg)
        )));
    }
    Ok(msg)
}

/// [`decode`], then insist on one message type: `decode_as::<NextInput>(reply)`.
/// An [`ErrorReply`](crate::messages::ErrorReply) comes back as [`ProtoError::Remote`].
pub fn decode_as<T: TryFrom<Message, Error = ProtoError>>(bytes: &[u8]) -> Result<T, ProtoError> {
    T::try_from(decode(bytes)?)
}

/// The body encoding with a far larger size limit, for trusted local data: a stored axis state
/// (reference, input and law state together) can outgrow one message.
fn value_config() -> impl Config {
    config::standard()
        .with_little_endian()
        .with_fixed_int_encoding()
        .with_limit::<MAX_VALUE_BYTES>()
}

/// The most a stored value may claim: far above any real axis (an axis of 2^20 samples stores
/// about 100 MB), and low enough that a damaged length prefix is refused instead of
/// allocated.
pub const MAX_VALUE_BYTES: usize = 1 << 30;

/// Any serde value in the body encoding, without header or message tag: lets the server's
/// state store persist wire types without a second serialisation library.
pub fn encode_value<T: serde::Serialize>(value: &T) -> Result<Vec<u8>, ProtoError> {
    bincode::serde::encode_to_vec(value, value_config()).map_err(|e| ProtoError::Encode {
        message: std::any::type_name::<T>(),
        reason: e.to_string(),
    })
}

/// Inverse of [`encode_value`]; the bytes must be used up exactly.
pub fn decode_value<T: serde::de::DeserializeOwned>(bytes: &[u8]) -> Result<T, ProtoError> {
    let (value, used): (T, usize) = bincode::serde::decode_from_slice(bytes, value_config())
        .map_err(|e| ProtoError::Malformed(describe(&e)))?;
    if used != bytes.len() {
        return Err(ProtoError::Malformed(format!(
            "{} trailing bytes after a {}",
            bytes.len() - used,
            std::any::type_name::<T>()
        )));
    }
    Ok(value)
}

/// bincode's own Display is its Debug output; say the common cases in words.
fn describe(err: &DecodeError) -> String {
    match err {
        DecodeError::UnexpectedEnd { additional } => {
            format!("body ends early, at least {additional} more bytes needed")
        }
        DecodeError::LimitExceeded => {
            format!("a length prefix claims more than {MAX_MESSAGE_BYTES} bytes")
        }
        DecodeError::Utf8 { inner } => format!("string is not UTF-8: {inner}"),
        DecodeError::InvalidBooleanValue(v) => format!("bool byte is {v}, not 0 or 1"),
        DecodeError::UnexpectedVariant {
            found, type_name, ..
        } => format!("unknown variant {found} of {type_name}"),
        DecodeError::OtherString(s) => s.clone(),
        other => other.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::drive::DriveReport;
    use crate::limits::{MAX_AXIS_ID_LEN, MAX_HISTORY_RECORDS, MAX_SAMPLES};
    use crate::messages::tests::all_error_codes;
    use crate::messages::*;
    use crate::safety::{Boundary, Guard, Limits};
    use crate::samples::{config, drive, frf, messages as samples, record};
    use crate::spec::{FrfSpec, GainSpec, LawSpec, ReferenceSpec, Schedule, StageBounds};

    const README: &str = include_str!("../README.md");

    /// Wire index of each variant. Exhaustive, so a new variant does not compile until it
    /// is given an index here (and a sample in samples.rs, and a row in README.md).
    fn variant_index(msg: &Message) -> u32 {
        match msg {
            Message::TrialReport(_) => 0,
            Message::InputRequest(_) => 1,
            Message::NextInput(_) => 2,
            Message::ErrorReply(_) => 3,
            Message::StatusRequest(_) => 4,
            Message::AxisStatus(_) => 5,
            Message::HistoryRequest(_) => 6,
            Message::History(_) => 7,
            Message::ExportRequest(_) => 8,
            Message::CreateAxis(_) => 9,
            Message::ResetAxis(_) => 10,
            Message::Progress(_) => 11,
            Message::HoldAxis(_) => 12,
            Message::ResumeAxis(_) => 13,
            Message::RunsRequest(_) => 14,
            Message::Runs(_) => 15,
            Message::EventNotice(_) => 16,
            Message::SignalsRequest(_) => 17,
            Message::Signals(_) => 18,
            Message::ConfigRequest(_) => 19,
            Message::AxisDefinition(_) => 20,
            Message::SetLimits(_) => 21,
            Message::RemoveAxis(_) => 22,
            Message::HandoverAxis(_) => 23,
            Message::CreateAxisWithInput(_) => 24,
            Message::FrfRequest(_) => 25,
            Message::FrequencyResponse(_) => 26,
            Message::AddTask(_) => 27,
            Message::RemoveTask(_) => 28,
        }
    }

    #[test]
    fn every_message_round_trips() {
        for msg in samples() {
            let bytes = encode(&msg).unwrap();
            assert_eq!(decode(&bytes).unwrap(), msg);
        }
    }

    #[test]
    fn body_starts_with_variant_index_listed_in_readme() {
        let samples = samples();
        let mut seen: Vec<u32> = samples.iter().map(variant_index).collect();
        seen.dedup();
        assert_eq!(seen, (0..=28).collect::<Vec<_>>(), "samples miss a variant");
        for msg in &samples {
            let bytes = encode(msg).unwrap();
            let index = variant_index(msg);
            assert_eq!(bytes[6..10], index.to_le_bytes(), "{}", msg.name());
            let row = format!("| {index} | `{}` |", msg.name());
            assert!(README.contains(&row), "README lacks {row:?}");
        }
    }

    #[test]
    fn error_codes_have_indices_listed_in_readme() {
        for (index, code) in all_error_codes().into_iter().enumerate() {
            let reply = Message::from(ErrorReply {
                code,
                message: String::new(),
            });
            let bytes = encode(&reply).unwrap();
            assert_eq!(bytes[10..14], (index as u32).to_le_bytes(), "{code}");
            let row = format!("| {index} | `{code}` |");
            assert!(README.contains(&row), "README lacks {row:?}");
        }
    }

    /// Pins the layout documented in README.md, byte by byte.
    #[test]
    fn trial_report_layout() {
        let msg = Message::from(TrialReport {
            axis: "x".into(),
            iteration: 3,
            y: vec![0.5, -1.0],
            y_clean: None,
            drive: None,
            task: None,
        });
        #[rustfmt::skip]
        let expected: Vec<u8> = vec![
            0x49, 0x4c, 0x43, 0x00,                         // magic "ILC\0"
            0x08, 0x00,                                     // version 8
            0x00, 0x00, 0x00, 0x00,                         // variant 0 = TrialReport
            0x01, 0, 0, 0, 0, 0, 0, 0,                      // axis: length 1
            b'x',                                           //       "x"
            0x03, 0, 0, 0, 0, 0, 0, 0,                      // iteration 3
            0x02, 0, 0, 0, 0, 0, 0, 0,                      // y: length 2
            0, 0, 0, 0, 0, 0, 0xe0, 0x3f,                   //    0.5
            0, 0, 0, 0, 0, 0, 0xf0, 0xbf,                   //    -1.0
            0x00,                                           // y_clean: None
            0x00,                                           // drive: None
            0x00,                                           // task: None
        ];
        let bytes = encode(&msg).unwrap();
        assert_eq!(bytes, expected);
        let dump = hex_dump(&bytes);
        assert!(
            README.contains(&dump),
            "README hex example is stale; want:\n{dump}"
        );
    }

    fn hex_dump(bytes: &[u8]) -> String {
        bytes
            .chunks(16)
            .map(hex_line)
            .collect::<Vec<_>>()
            .join("\n")
    }

    /// The reply example in README.md, which its Python snippet parses.
    #[test]
    fn next_input_example_in_readme() {
        let msg = Message::from(NextInput {
            axis: "x".into(),
            iteration: 4,
            u: vec![0.25],
            gain: Some(GainSummary {
                iteration_gain: 0.5,
                min: 0.5,
                mean: 0.5,
                max: 0.5,
                bins_updated: 1,
            }),
            e_rms: Some(0.75),
            clamp: None,
            held: None,
        });
        let bytes = encode(&msg).unwrap();
        assert_eq!(
            bytes.len(),
            HEADER_LEN + 4 + 9 + 8 + 16 + 1 + 36 + 9 + 1 + 1
        );
        let dump = hex_dump(&bytes);
        assert!(
            README.contains(&dump),
            "README NextInput example is stale; want:\n{dump}"
        );
    }

    /// The README's Python parser, run on every NextInput sample, reads what Rust wrote.
    #[test]
    fn readme_python_parses_next_input() {
        let start = README
            .find("```python\n")
            .expect("README has a Python block")
            + 10;
        let code = &README[start..start + README[start..].find("```").unwrap()];
        for msg in samples() {
            let Message::NextInput(input) = &msg else {
                continue;
            };
            let hex: String = encode(&msg)
                .unwrap()
                .iter()
                .map(|b| format!("{b:02x}"))
                .collect();
            let script = format!(
                "{code}\nimport json, sys\nprint(json.dumps(parse_next_input(bytes.fromhex(sys.argv[1]))))"
            );
            let out = std::process::Command::new("python3")
                .args(["-c", &script, &hex])
                .output()
                .expect("python3 runs");
            assert!(
                out.status.success(),
                "{}",
                String::from_utf8_lossy(&out.stderr)
            );
            let parsed: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
            assert_eq!(parsed["iteration"], input.iteration);
            assert_eq!(parsed["u"], serde_json::json!(input.u));
            assert_eq!(parsed["e_rms"], serde_json::json!(input.e_rms));
            assert_eq!(
                parsed["clamp"]["samples"],
                serde_json::json!(input.clamp.map(|c| c.samples))
            );
            assert_eq!(
                parsed["held"]["trial"],
                serde_json::json!(input.held.map(|h| h.trial))
            );
            assert_eq!(
                parsed["held"]["rollback_to"],
                serde_json::json!(input.held.and_then(|h| h.rollback_to))
            );
        }
    }

    #[test]
    fn next_input_encodes_by_reference_as_its_message_does() {
        for msg in samples() {
            if let Message::NextInput(input) = &msg {
                assert_eq!(encode_next_input(input).unwrap(), encode(&msg).unwrap());
            }
        }
    }

    #[test]
    fn readme_states_the_message_limit() {
        assert_eq!(MAX_MESSAGE_BYTES, 33_619_968);
        assert!(README.contains("`MAX_MESSAGE_BYTES` = 33,619,968"));
    }

    /// Pins the spec enums' binary form (variant index, not the `kind` tag).
    #[test]
    fn create_axis_layout() {
        let msg = Message::from(AxisConfig {
            id: "a".into(),
            law: LawSpec::Frf(FrfSpec {
                name: "l".into(),
                gain: GainSpec {
                    schedule: Schedule::Power { alpha: 2.0 },
                    floor: 0.0,
                    raised_cosine_eps: None,
                    threshold_rel: 1.0,
                },
                forgetting: 0.5,
            }),
            reference: ReferenceSpec::Samples {
                sample_period: 0.5,
                values: vec![1.0],
            },
            stages: StageBounds {
                e1: (1, 2),
                e2: (3, 4),
                e3: (5, 6),
            },
            stop: StopRule {
                max_trials: Some(9),
                target_rms: None,
            },
            limits: Limits {
                u_min: None,
                u_max: Some(2.0),
                max_slew: None,
                max_change_rms: None,
                boundary: Some(Boundary::FromRest),
                u_rest: Some(0.5),
            },
            guard: Guard {
                diverge_factor: Some(3.0),
                abort_rms: None,
                gain_drop: Some(10.0),
            },
            detector: None,
            units: None,
            input_units: None,
        });
        let u64le = |v: u64| v.to_le_bytes().to_vec();
        let f64le = |v: f64| v.to_le_bytes().to_vec();
        let expected: Vec<u8> = [
            vec![0x49, 0x4c, 0x43, 0x00, 0x08, 0x00],
            vec![9, 0, 0, 0], // CreateAxis
            u64le(1),
            b"a".to_vec(),
            vec![1, 0, 0, 0], // LawSpec::Frf
            u64le(1),
            b"l".to_vec(),
            vec![2, 0, 0, 0], // Schedule::Power
            f64le(2.0),
            f64le(0.0),
            vec![0], // raised_cosine_eps: None
            f64le(1.0),
            f64le(0.5),       // forgetting
            vec![1, 0, 0, 0], // ReferenceSpec::Samples
            f64le(0.5),
            u64le(1),
            f64le(1.0),
            [1, 2, 3, 4, 5, 6].into_iter().flat_map(u64le).collect(),
            vec![1],
            u64le(9),
            vec![0],
            vec![0, 1],       // limits: u_min None, u_max Some(
            f64le(2.0),       //   2.0)
            vec![0, 0],       // max_slew None, max_change_rms None
            vec![1],          // boundary Some(
            vec![1, 0, 0, 0], // Boundary::FromRest)
            vec![1],          // u_rest Some(
            f64le(0.5),       //   0.5)
            vec![1],          // guard: diverge_factor Some(
            f64le(3.0),       //   3.0)
            vec![0],          // abort_rms None
            vec![1],          // gain_drop Some(
            f64le(10.0),      //   10.0)
            vec![0],          // detector None
            vec![0, 0],       // units None, input_units None
        ]
        .concat();
        assert_eq!(encode(&msg).unwrap(), expected);
    }

    fn hex_line(chunk: &[u8]) -> String {
        chunk
            .iter()
            .map(|b| format!("{b:02x}"))
            .collect::<Vec<_>>()
            .join(" ")
    }

    #[test]
    fn version_mismatch_names_both_versions() {
        let mut bytes = encode(
            &InputRequest {
                axis: "x".into(),
                task: None,
            }
            .into(),
        )
        .unwrap();
        bytes[4..6].copy_from_slice(&9u16.to_le_bytes());
        let err = decode(&bytes).unwrap_err();
        assert_eq!(err, ProtoError::Version { ours: 8, theirs: 9 });
        assert_eq!(err.code(), ErrorCode::BadVersion);
        let text = err.to_string();
        assert!(
            text.contains("ours is 8") && text.contains("theirs is 9"),
            "{text}"
        );
    }

    #[test]
    fn garbage_is_bad_magic() {
        let err = decode(b"hello world").unwrap_err();
        assert_eq!(
            err,
            ProtoError::BadMagic {
                found: *b"hell",
                expected: MAGIC
            }
        );
    }

    #[test]
    fn short_payloads_are_malformed() {
        for bytes in [&b""[..], b"I", b"ILC\0\x01"] {
            let err = decode(bytes).unwrap_err();
            assert!(
                matches!(&err, ProtoError::Malformed(m) if m.contains("header")),
                "{err}"
            );
        }
    }

    #[test]
    fn every_truncation_fails() {
        for msg in samples() {
            let bytes = encode(&msg).unwrap();
            for cut in 0..bytes.len() {
                assert!(
                    decode(&bytes[..cut]).is_err(),
                    "{} cut at {cut} decoded",
                    msg.name()
                );
            }
        }
    }

    #[test]
    fn truncated_body_says_so() {
        let bytes = encode(
            &InputRequest {
                axis: "x".into(),
                task: None,
            }
            .into(),
        )
        .unwrap();
        let err = decode(&bytes[..bytes.len() - 1]).unwrap_err();
        assert!(
            matches!(&err, ProtoError::Malformed(m) if m.contains("ends early")),
            "{err}"
        );
    }

    #[test]
    fn trailing_bytes_are_rejected() {
        let mut bytes = encode(
            &InputRequest {
                axis: "x".into(),
                task: None,
            }
            .into(),
        )
        .unwrap();
        bytes.extend_from_slice(&[0, 0]);
        let err = decode(&bytes).unwrap_err();
        assert_eq!(
            err,
            ProtoError::Malformed("2 trailing bytes after a InputRequest".into())
        );
    }

    #[test]
    fn unknown_variant_is_malformed() {
        let mut bytes = encode(
            &InputRequest {
                axis: "x".into(),
                task: None,
            }
            .into(),
        )
        .unwrap();
        bytes[6..10].copy_from_slice(&99u32.to_le_bytes());
        let err = decode(&bytes).unwrap_err();
        assert!(
            matches!(&err, ProtoError::Malformed(m) if m.contains("99")),
            "{err}"
        );
    }

    #[test]
    fn bad_bool_and_utf8_are_malformed() {
        let status = samples()
            .into_iter()
            .find(|m| matches!(m, Message::AxisStatus(_)))
            .unwrap();
        let mut bytes = encode(&status).unwrap();
        // plant_online follows header, tag, id "x", law "ag-mfiic", n, iteration, trials_done,
        // last_e_rms Some, best_e_rms Some, last_e_rms_noise_free None and the stage means.
        let at = HEADER_LEN + 4 + 9 + 16 + 4 + 8 + 8 + 9 + 9 + 1 + (9 + 1 + 1);
        assert_eq!(bytes[at], 1);
        bytes[at] = 2;
        assert!(matches!(decode(&bytes), Err(ProtoError::Malformed(m)) if m.contains("bool")));

        let mut bytes = encode(
            &InputRequest {
                axis: "x".into(),
                task: None,
            }
            .into(),
        )
        .unwrap();
        let at = bytes.len() - 2; // the axis's last byte, before the task's None
        bytes[at] = 0xff;
        assert!(matches!(decode(&bytes), Err(ProtoError::Malformed(m)) if m.contains("UTF-8")));
    }

    #[test]
    fn oversize_payload_is_rejected_before_decoding() {
        let mut bytes = vec![0u8; MAX_MESSAGE_BYTES + 1];
        bytes[..4].copy_from_slice(&MAGIC);
        let err = decode(&bytes).unwrap_err();
        assert_eq!(
            err,
            ProtoError::Oversize {
                len: MAX_MESSAGE_BYTES + 1,
                max: MAX_MESSAGE_BYTES
            }
        );
    }

    #[test]
    fn huge_length_prefixes_fail_without_allocating() {
        // InputRequest whose axis string claims u64::MAX and then 2^40 bytes.
        for len in [u64::MAX, 1 << 40, MAX_MESSAGE_BYTES as u64 + 1] {
            let mut bytes = encode(
                &InputRequest {
                    axis: "".into(),
                    task: None,
                }
                .into(),
            )
            .unwrap();
            bytes[10..18].copy_from_slice(&len.to_le_bytes());
            assert!(
                matches!(decode(&bytes), Err(ProtoError::Malformed(_))),
                "{len}"
            );
        }
        // TrialReport whose y claims 2^40 samples but carries one.
        let mut bytes = encode(
            &TrialReport {
                axis: String::new(),
                iteration: 1,
                y: vec![1.0],
                y_clean: None,
                drive: None,
                task: None,
            }
            .into(),
        )
        .unwrap();
        bytes[26..34].copy_from_slice(&(1u64 << 40).to_le_bytes());
        assert!(matches!(decode(&bytes), Err(ProtoError::Malformed(m)) if m.contains("early")));
    }

    #[test]
    fn encode_refuses_oversize() {
        let msg = Message::from(TrialReport {
            axis: "x".into(),
            iteration: 1,
            y: vec![0.0; MAX_MESSAGE_BYTES / 8],
            y_clean: None,
            drive: None,
            task: None,
        });
        assert!(matches!(encode(&msg), Err(ProtoError::Oversize { .. })));
    }

    #[test]
    fn largest_legal_messages_fit() {
        let id = "a".repeat(MAX_AXIS_ID_LEN);
        let full = vec![1.0; MAX_SAMPLES];
        let report = TrialReport {
            axis: id.clone(),
            iteration: u64::MAX,
            y: full.clone(),
            y_clean: Some(full.clone()),
            drive: Some(DriveReport {
                timestamps: Some(full.clone()),
                message: "m".repeat(crate::MAX_DRIVE_MESSAGE_LEN),
                ..drive()
            }),
            task: Some("t".repeat(MAX_AXIS_ID_LEN)),
        };
        let signals = Signals {
            axis: id.clone(),
            run: u64::MAX,
            iteration: u64::MAX,
            sample_period: 1e-3,
            reference: full.clone(),
            u: full.clone(),
            y: full.clone(),
            drive: Some(DriveReport {
                timestamps: Some(full.clone()),
                message: "m".repeat(crate::MAX_DRIVE_MESSAGE_LEN),
                ..drive()
            }),
        };
        let history = History {
            axis: id.clone(),
            records: vec![record(1); MAX_HISTORY_RECORDS],
        };
        let mut cfg = config(
            frf(&id),
            ReferenceSpec::Samples {
                sample_period: 1e-3,
                values: full,
            },
        );
        cfg.id = id;
        for msg in [report.into(), signals.into(), history.into(), cfg.into()] {
            let bytes = encode(&msg).unwrap();
            assert_eq!(decode(&bytes).unwrap(), msg);
        }
    }

    /// One record or run past the limit is refused by its count, before any item is read:
    /// the payload ends right after the count, so reading an item would fail differently.
    #[test]
    fn lists_past_their_limit_are_refused_by_their_count() {
        let cases: [(Message, usize); 2] = [
            (
                History {
                    axis: "x".into(),
                    records: vec![],
                }
                .into(),
                MAX_HISTORY_RECORDS,
            ),
            (
                Runs {
                    axis: "x".into(),
                    runs: vec![],
                }
                .into(),
                crate::MAX_RUNS,
            ),
        ];
        for (empty, max) in cases {
            let mut bytes = encode(&empty).unwrap();
            // The empty list's count is its last byte (varint 0).
            assert_eq!(bytes.pop(), Some(0));
            for count in [max + 1, 543_313, usize::MAX] {
                let mut payload = bytes.clone();
                payload.push(253);
                payload.extend_from_slice(&(count as u64).to_le_bytes());
                let err = decode(&payload).unwrap_err();
                assert!(
                    err.to_string().contains(&format!("at most {max} items")),
                    "{}: {err}",
                    empty.name()
                );
            }
        }
    }

    #[test]
    fn decode_as_checks_the_type() {
        let bytes = encode(&StatusRequest { axis: None }.into()).unwrap();
        assert_eq!(
            decode_as::<StatusRequest>(&bytes),
            Ok(StatusRequest { axis: None })
        );
        assert_eq!(
            decode_as::<TrialReport>(&bytes),
            Err(ProtoError::Unexpected {
                expected: "TrialReport",
                got: "StatusRequest"
            })
        );
    }

    /// xorshift64*, so the test needs no RNG crate and is reproducible.
    struct Rng(u64);

    impl Rng {
        fn next(&mut self) -> u64 {
            self.0 ^= self.0 >> 12;
            self.0 ^= self.0 << 25;
            self.0 ^= self.0 >> 27;
            self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
        }
    }

    #[test]
    fn random_and_mutated_bytes_never_panic() {
        let mut rng = Rng(0x9e37_79b9_7f4a_7c15);
        let encoded: Vec<Vec<u8>> = samples().iter().map(|m| encode(m).unwrap()).collect();
        let mut decoded_mutants = 0;
        for round in 0..20_000 {
            let mut bytes = if round % 4 == 0 {
                // Pure noise behind a valid header, so it reaches the body decoder.
                let len = (rng.next() % 200) as usize;
                let mut b = MAGIC.to_vec();
                b.extend_from_slice(&PROTOCOL_VERSION.to_le_bytes());
                b.extend((0..len).map(|_| rng.next() as u8));
                b
            } else {
                encoded[(rng.next() as usize) % encoded.len()].clone()
            };
            for _ in 0..1 + rng.next() % 4 {
                let i = (rng.next() as usize) % bytes.len();
                bytes[i] = rng.next() as u8;
            }
            if decode(&bytes).is_ok() {
                decoded_mutants += 1;
            }
        }
        // Most single-byte flips inside f64s still decode; the point is that nothing panicked
        // and that errors are actually being produced.
        assert!(
            decoded_mutants > 0 && decoded_mutants < 20_000,
            "{decoded_mutants}"
        );
    }
}
