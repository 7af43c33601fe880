//! The axis file `ilc-client axis create --file` reads, then the configuration built from it:
//! whatever is accepted must also survive the wire as the `CreateAxis` the client sends, and
//! be the same axis as the same table in a server's file (one grammar, `ilc_core::axis`).

#![no_main]

use std::path::Path;

use ilc_client::axis::{build_config, parse_file};
use ilc_fuzz::LimitedAlloc;
use ilc_proto::{decode, encode, Message, MAX_MESSAGE_BYTES};
use ilc_server::config::ServerConfig;
use libfuzzer_sys::fuzz_target;

#[global_allocator]
static ALLOC: LimitedAlloc<MAX_MESSAGE_BYTES> = LimitedAlloc;

/// `table` as the one `[[axis]]` of a server's file.
fn server_file(table: toml::Table) -> String {
    let mut file = toml::Table::new();
    file.insert("state_dir".into(), "s".into());
    file.insert("axis".into(), vec![toml::Value::Table(table)].into());
    toml::to_string(&file).expect("a parsed table prints")
}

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
    let bytes = encode(&Message::CreateAxis(config.clone())).expect("an accepted axis encodes");
    let back = decode(&bytes).expect("an encoded axis decodes");
    assert_eq!(encode(&back).unwrap(), bytes, "CreateAxis round trip");
    let table = text
        .parse::<toml::Table>()
        .expect("an accepted file is a table");
    let server = ServerConfig::parse(&server_file(table), Path::new("/nonexistent"))
        .expect("an accepted axis file is a server's [[axis]] table");
    assert_eq!(server.axes, [config], "the server's reading of the table");
});
