//! The axis file `ilc-client axis create --file` reads, then the configuration built from it:
//! whatever is accepted must also survive the wire as the `CreateAxis` the client sends.

#![no_main]

use std::path::Path;

use ilc_client::axis::{build_config, parse_file};
use ilc_fuzz::LimitedAlloc;
use ilc_proto::{decode, encode, Message, MAX_MESSAGE_BYTES};
use libfuzzer_sys::fuzz_target;

#[global_allocator]
static ALLOC: LimitedAlloc<MAX_MESSAGE_BYTES> = LimitedAlloc;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let Ok(params) = parse_file(text, Path::new("/nonexistent")) else {
        return;
    };
    // A CSV reference is read from disk: that is the file system's business, not the parser's.
    if params.reference.csv.is_some() {
        return;
    }
    let Ok(config) = build_config(&params) else {
        return;
    };
    let bytes = encode(&Message::CreateAxis(config)).expect("an accepted axis encodes");
    let back = decode(&bytes).expect("an encoded axis decodes");
    assert_eq!(encode(&back).unwrap(), bytes, "CreateAxis round trip");
});
