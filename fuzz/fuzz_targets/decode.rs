//! `ilc_proto::decode` on any bytes. What decodes must encode back to the very same bytes
//! (the layout has one spelling per message), and `decode_as` must agree with `decode`. The
//! server's `decode_any` also reads the previous version: what it reads must encode back, in
//! the version it came in, to the same bytes.

#![no_main]

use ilc_fuzz::LimitedAlloc;
use ilc_proto::*;
use libfuzzer_sys::fuzz_target;

#[global_allocator]
static ALLOC: LimitedAlloc<MAX_MESSAGE_BYTES> = LimitedAlloc;

/// `decode_as` for each message type listed (a new message belongs in the list): at most one
/// matches a payload, and that one re-encodes to the payload's bytes.
macro_rules! check_decode_as {
    ($data:expr, $($ty:ty),* $(,)?) => {{
        let mut matched = Vec::new();
        $(
            if let Ok(payload) = decode_as::<$ty>($data) {
                let again = encode(&Message::from(payload)).expect("a decoded payload encodes");
                assert_eq!(again, $data, "decode_as::<{}> round trip", stringify!($ty));
                matched.push(stringify!($ty));
            }
        )*
        assert!(matched.len() <= 1, "decode_as matched {matched:?}");
        matched.len()
    }};
}

fuzz_target!(|data: &[u8]| {
    let decoded = decode(data);
    let matched = check_decode_as!(
        data,
        TrialReport,
        InputRequest,
        NextInput,
        ErrorReply,
        StatusRequest,
        AxisStatus,
        HistoryRequest,
        History,
        ExportRequest,
        AxisConfig,
        ResetAxis,
        Progress,
        HoldAxis,
        ResumeAxis,
        RunsRequest,
        Runs,
        EventNotice,
        SignalsRequest,
        Signals,
        ConfigRequest,
        AxisDefinition,
        SetLimits,
        RemoveAxis,
        HandoverAxis,
        CreateAxisWithInput,
        FrfRequest,
        FrequencyResponse,
        AddTask,
        RemoveTask,
    );
    match codec::decode_any(data) {
        // Compared as bytes: a message holding NaN is not equal to itself.
        Ok((msg, codec::Version::Current)) => {
            assert!(decoded.is_ok(), "decode refused what decode_any read");
            let again = encode(&msg).expect("a decoded message encodes");
            assert_eq!(
                again,
                data,
                "decode_any's {} does not round-trip",
                msg.name()
            );
        }
        Ok((msg, version)) => {
            let name = msg.name();
            let again = codec::encode_as(msg, version).expect("a decoded message encodes");
            assert_eq!(again, data, "{name} does not round-trip in {version:?}");
        }
        Err(_) => assert!(decoded.is_err(), "decode_any refused what decode read"),
    }
    let Ok(msg) = decoded else {
        assert_eq!(matched, 0, "decode_as accepted what decode refused");
        return;
    };
    let again = encode(&msg).expect("a decoded message encodes");
    assert_eq!(again, data, "{} does not round-trip", msg.name());
    if let Message::NextInput(input) = &msg {
        assert_eq!(
            codec::encode_next_input(input).unwrap(),
            data,
            "encode_next_input"
        );
    }
});
