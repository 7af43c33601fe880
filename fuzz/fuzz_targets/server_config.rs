//! The server's TOML configuration (`ilc-server --config FILE`). Every axis it accepts must
//! survive the wire as a `CreateAxis`, and be the same axis as its table read as an
//! `axis create --file` (one grammar, `ilc_core::axis`); creating axes is the `create_axis`
//! target's.

#![no_main]

use std::path::Path;

use ilc_client::axis::{build_config, parse_file};
use ilc_fuzz::LimitedAlloc;
use ilc_proto::{decode, encode, Message, MAX_MESSAGE_BYTES};
use ilc_server::config::ServerConfig;
use libfuzzer_sys::fuzz_target;

#[global_allocator]
static ALLOC: LimitedAlloc<MAX_MESSAGE_BYTES> = LimitedAlloc;

/// The `[[axis]]` tables of a file that parses as TOML.
fn axis_tables(text: &str) -> Vec<toml::Table> {
    let Ok(table) = text.parse::<toml::Table>() else {
        return Vec::new();
    };
    let Some(axes) = table.get("axis").and_then(toml::Value::as_array) else {
        return Vec::new();
    };
    axes.iter().filter_map(|a| a.as_table().cloned()).collect()
}

/// Whether an `[[axis]]` or `[[axis.task]]` reference is a CSV file, which the parser reads
/// from disk: the file system's business, and an input naming `/dev/zero` would only measure
/// that.
fn reads_a_file(tables: &[toml::Table]) -> bool {
    let tasks = tables
        .iter()
        .filter_map(|a| a.get("task")?.as_array())
        .flatten()
        .filter_map(toml::Value::as_table);
    tables
        .iter()
        .chain(tasks)
        .filter_map(|a| a.get("reference")?.as_table())
        .any(|r| r.contains_key("csv"))
}

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let tables = axis_tables(text);
    if reads_a_file(&tables) {
        return;
    }
    let Ok(config) = ServerConfig::parse(text, Path::new("/nonexistent")) else {
        return;
    };
    for (axis, mut table) in config.axes.into_iter().zip(tables) {
        let bytes = encode(&Message::CreateAxis(axis.clone())).expect("an accepted axis encodes");
        let back = decode(&bytes).expect("an encoded axis decodes");
        assert_eq!(encode(&back).unwrap(), bytes, "CreateAxis round trip");
        // Retention and tasks are the server's own; the rest is the axis file's grammar, with
        // the first task's reference the axis's.
        table.remove("retention");
        let first_task = table
            .remove("task")
            .and_then(|t| t.as_array()?.first()?.get("reference").cloned());
        if let Some(reference) = first_task {
            table.insert("reference".into(), reference);
        }
        let file = toml::to_string(&table).expect("a parsed table prints");
        let params = parse_file(&file, Path::new("/nonexistent"))
            .expect("a server's [[axis]] table is an axis file");
        let client = build_config(&params).expect("the axis file resolves as the server's did");
        assert_eq!(client, axis, "axis create --file's reading of the table");
    }
});
