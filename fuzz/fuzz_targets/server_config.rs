//! The server's TOML configuration (`ilc-server --config FILE`). Every axis it accepts must
//! survive the wire as a `CreateAxis`; creating axes is the `create_axis` target's.

#![no_main]

use std::path::Path;

use ilc_fuzz::LimitedAlloc;
use ilc_proto::{decode, encode, Message, MAX_MESSAGE_BYTES};
use ilc_server::config::ServerConfig;
use libfuzzer_sys::fuzz_target;

#[global_allocator]
static ALLOC: LimitedAlloc<MAX_MESSAGE_BYTES> = LimitedAlloc;

/// Whether an `[[axis]]` reference is a CSV file, which the parser reads from disk: the file
/// system's business, and an input naming `/dev/zero` would only measure that.
fn reads_a_file(text: &str) -> bool {
    let Ok(table) = text.parse::<toml::Table>() else {
        return false;
    };
    let Some(axes) = table.get("axis").and_then(toml::Value::as_array) else {
        return false;
    };
    axes.iter()
        .filter_map(|a| a.get("reference")?.as_table())
        .any(|r| r.contains_key("csv"))
}

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if reads_a_file(text) {
        return;
    }
    let Ok(config) = ServerConfig::parse(text, Path::new("/nonexistent")) else {
        return;
    };
    for axis in config.axes {
        let bytes = encode(&Message::CreateAxis(axis)).expect("an accepted axis encodes");
        let back = decode(&bytes).expect("an encoded axis decodes");
        assert_eq!(encode(&back).unwrap(), bytes, "CreateAxis round trip");
    }
});
