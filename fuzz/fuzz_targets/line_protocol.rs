//! The bridge's line protocol: a drive program's output line, parsed for the N samples the
//! bridge expects. The first byte is N (the rest is the line); what is accepted must be N
//! finite numbers that format and parse back to the same bits.

#![no_main]

use ilc_fuzz::LimitedAlloc;
use ilc_plant_sim::line_protocol::{format_line, parse_line};
use ilc_proto::MAX_MESSAGE_BYTES;
use libfuzzer_sys::fuzz_target;

#[global_allocator]
static ALLOC: LimitedAlloc<MAX_MESSAGE_BYTES> = LimitedAlloc;

fuzz_target!(|data: &[u8]| {
    let Some((&n, line)) = data.split_first() else {
        return;
    };
    let Ok(line) = std::str::from_utf8(line) else {
        return;
    };
    let n = usize::from(n);
    let Ok(values) = parse_line(line, n) else {
        return;
    };
    assert_eq!(values.len(), n);
    assert!(values.iter().all(|v| v.is_finite()), "{values:?}");
    let again = parse_line(&format_line(&values), n).expect("a formatted line parses");
    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert_eq!(
        bits(&again),
        bits(&values),
        "format then parse changed a value"
    );
});
