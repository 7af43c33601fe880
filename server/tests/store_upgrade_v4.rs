//! A store written by the schema-4 server of commit c645d3b (`fixtures/v4-store`, see its
//! README) opens with this code, upgraded to the current schema, with every stored value as
//! that server stored and reported it, and takes the next trial.

mod common;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use ilc_core::law::upgrade_unversioned_state;
use ilc_proto::codec::decode_value;
use ilc_proto::{AxisConfig, RunSummary, DEFAULT_TASK};
use ilc_server::axis::{Axis, AxisRecord};
use ilc_server::store::schema_v4::Record4;
use ilc_server::store::schema_v6::one_task;
use ilc_server::store::{Store, CHECKSUM_BYTES, DB_FILE, STORE_SCHEMA};
use redb::{ReadableTable, TableDefinition, TableHandle};

const AXES: [&str; 2] = ["rest", "runs"];

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/v4-store")
        .join(name)
}

/// A state directory holding a copy of the fixture store (opening may write to it).
fn copy_of_the_fixture() -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    std::fs::copy(fixture(DB_FILE), dir.path().join(DB_FILE)).unwrap();
    dir
}

/// Every table's raw values, keys as text, read with redb alone.
fn raw(path: &Path) -> BTreeMap<String, BTreeMap<String, Vec<u8>>> {
    let db = redb::Database::open(path).unwrap();
    let txn = db.begin_read().unwrap();
    let mut tables = BTreeMap::new();
    for table in txn.list_tables().unwrap() {
        let name = table.name().to_string();
        let values = match name.as_str() {
            "meta" => continue,
            "axes" | "law_state" | "owners" => {
                let def: TableDefinition<&str, &[u8]> = TableDefinition::new(&name);
                let t = txn.open_table(def).unwrap();
                let rows = t.iter().unwrap().map(|e| {
                    let (k, v) = e.unwrap();
                    (k.value().to_string(), v.value().to_vec())
                });
                rows.collect()
            }
            "runs" => {
                let def: TableDefinition<(&str, u64), &[u8]> = TableDefinition::new(&name);
                let t = txn.open_table(def).unwrap();
                let rows = t.iter().unwrap().map(|e| {
                    let (k, v) = e.unwrap();
                    (format!("{:?}", k.value()), v.value().to_vec())
                });
                rows.collect()
            }
            "trials" | "signals" => {
                let def: TableDefinition<(&str, u64, u64), &[u8]> = TableDefinition::new(&name);
                let t = txn.open_table(def).unwrap();
                let rows = t.iter().unwrap().map(|e| {
                    let (k, v) = e.unwrap();
                    (format!("{:?}", k.value()), v.value().to_vec())
                });
                rows.collect()
            }
            other => panic!("a table this test does not know: {other}"),
        };
        tables.insert(name, values);
    }
    tables
}

fn csv_column(name: &str, column: &str) -> Vec<String> {
    let mut reader = csv::Reader::from_path(fixture(name)).unwrap();
    let at = reader
        .headers()
        .unwrap()
        .iter()
        .position(|h| h == column)
        .unwrap_or_else(|| panic!("{name} has no column {column}"));
    reader
        .records()
        .map(|row| row.unwrap()[at].to_string())
        .collect()
}

#[test]
fn the_fixture_is_a_schema_4_store_with_signals() {
    let dir = copy_of_the_fixture();
    let tables = raw(&dir.path().join(DB_FILE));
    let names: Vec<&String> = tables.keys().collect();
    assert_eq!(
        names,
        ["axes", "law_state", "owners", "runs", "signals", "trials"]
    );
    assert_eq!(tables["trials"].len(), 12 + 8 + 6);
    assert_eq!(tables["signals"].len(), 12 + 8 + 6);
    let db = redb::Database::open(dir.path().join(DB_FILE)).unwrap();
    let txn = db.begin_read().unwrap();
    let meta: TableDefinition<&str, u32> = TableDefinition::new("meta");
    let meta = txn.open_table(meta).unwrap();
    assert_eq!(meta.get("schema").unwrap().unwrap().value(), 4);
}

#[test]
fn a_schema_4_store_opens_upgraded_with_every_value_as_it_was_and_takes_the_next_trial() {
    let dir = copy_of_the_fixture();
    let path = dir.path().join(DB_FILE);
    let before = raw(&path);

    let store = Store::open(dir.path()).unwrap();
    assert_eq!(store.schema().unwrap(), STORE_SCHEMA);
    let status: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(fixture("status.json")).unwrap()).unwrap();
    for (k, (id, stored)) in store.axes().unwrap().into_iter().enumerate() {
        assert_eq!(id, AXES[k]);
        // The record means what it meant, with no units.
        let old: Record4 = decode_value(&before["axes"][&id][CHECKSUM_BYTES..]).unwrap();
        let record: AxisRecord = decode_value(&stored.record).unwrap();
        // The law's state, value for value: its layout byte (schema 6), then the old bytes
        // as they were, and what they left out while it had its default.
        let law = &before["law_state"][&id][CHECKSUM_BYTES..];
        assert!(stored.law[1..].starts_with(law), "law of {id}");
        assert_eq!(
            stored.law,
            upgrade_unversioned_state(&record.config.law, law).unwrap(),
            "law of {id}"
        );
        let config = AxisConfig::from(old.config.clone());
        assert_eq!(
            (config.units.as_ref(), config.input_units.as_ref()),
            (None, None)
        );
        let expected = AxisRecord {
            config,
            current: old.current,
            tasks: one_task(&old.stats),
            stats: old.stats,
        };
        assert_eq!(record, expected, "record of {id}");
        let exported: Vec<f64> = csv_column(&format!("{id}.export.csv"), "u")
            .iter()
            .map(|v| v.parse().unwrap())
            .collect();
        assert_eq!(record.current.u, exported, "input of {id}");
        // What the c645d3b server reported of the axis, said again by this code (both sides
        // as text read back: serde_json parses a float to within an ulp).
        let text = serde_json::to_string(&Axis::restore(&stored).unwrap().status()).unwrap();
        let mut now: serde_json::Value = serde_json::from_str(&text).unwrap();
        let mut then = status[k].clone();
        // What the client adds, and what depends on the moment.
        for key in [
            "answers",
            "refused_by",
            "server_offline",
            "servers",
            "server",
            "plant_online",
            "last_seen_unix_ms",
        ] {
            now.as_object_mut().unwrap().remove(key);
            then.as_object_mut().unwrap().remove(key);
        }
        // No units (schema 4 had none); the disk is the server's, which Axis does not know.
        for key in ["units", "input_units", "store_bytes", "disk_free_bytes"] {
            let removed = now.as_object_mut().unwrap().remove(key);
            assert_eq!(removed, Some(serde_json::Value::Null), "{key} of {id}");
        }
        // Protocol 8's tasks: the one the upgrade gave it, whose trials every trial was.
        let task = now.as_object_mut().unwrap().remove("task");
        assert_eq!(task, Some(serde_json::json!(DEFAULT_TASK)), "task of {id}");
        let tasks = now.as_object_mut().unwrap().remove("tasks").unwrap();
        assert_eq!(tasks.as_array().map(Vec::len), Some(1), "tasks of {id}");
        assert_eq!(tasks[0]["trials"], now["trials_done"], "tasks of {id}");
        assert_eq!(now, then, "status of {id}");
    }
    for (id, run, file) in [
        ("rest", 1, "rest.history.csv"),
        ("runs", 2, "runs.history.csv"),
        ("runs", 1, "runs.run1.history.csv"),
    ] {
        let history = store.history(id, run, 1, None).unwrap();
        let e_rms: Vec<String> = history.iter().map(|r| r.e_rms.to_string()).collect();
        assert_eq!(e_rms, csv_column(file, "e_rms"), "{file}");
    }
    let runs: Vec<RunSummary> =
        serde_json::from_str(&std::fs::read_to_string(fixture("runs.runs.json")).unwrap()).unwrap();
    assert_eq!(store.runs("runs").unwrap(), runs[..1]);

    // Each axis learns on: its next trial is accepted and stored, with its signals.
    for id in AXES {
        common::learns_on(&store, id);
    }
    drop(store);

    // Everything but the axis and trial records is byte for byte as it was, checksums
    // included; each trial record is the one it was, of task 0 (schema 7); each axis has one
    // trial and its signals more.
    let mut after = raw(&path);
    for (table, grew) in [("trials", 2), ("signals", 2)] {
        let old = &before[table];
        let new = after.get_mut(table).unwrap();
        assert_eq!(new.len(), old.len() + grew, "{table}");
        new.retain(|k, _| old.contains_key(k));
    }
    for table in ["runs", "signals", "owners"] {
        assert_eq!(after[table], before[table], "{table}");
    }
    assert_eq!(after["trials"].len(), before["trials"].len());
    for (key, old) in &before["trials"] {
        let old: ilc_proto::v7::TrialRecord = decode_value(&old[CHECKSUM_BYTES..]).unwrap();
        let new: ilc_proto::TrialRecord =
            decode_value(&after["trials"][key][CHECKSUM_BYTES..]).unwrap();
        assert_eq!(new, ilc_proto::TrialRecord::from(old), "trial {key}");
    }
}

/// A record damaged before the upgrade is left as it is, not sealed as sound: its axis stays
/// out of service, and the other axis upgrades and serves on.
#[test]
fn a_damaged_schema_4_record_is_left_damaged_and_the_other_axes_upgrade() {
    let dir = copy_of_the_fixture();
    let path = dir.path().join(DB_FILE);
    let mut damaged = raw(&path)["axes"]["rest"].clone();
    let last = damaged.len() - 1;
    damaged[last] ^= 0x01;
    {
        let db = redb::Database::open(&path).unwrap();
        let txn = db.begin_write().unwrap();
        let def: TableDefinition<&str, &[u8]> = TableDefinition::new("axes");
        txn.open_table(def)
            .unwrap()
            .insert("rest", damaged.as_slice())
            .unwrap();
        txn.commit().unwrap();
    }
    let store = Store::open(dir.path()).unwrap();
    assert_eq!(store.schema().unwrap(), STORE_SCHEMA);
    let entries = store.each_axis().unwrap();
    let (rest, runs) = (&entries[0], &entries[1]);
    let Err(err) = &rest.1 else {
        panic!("rest stays damaged")
    };
    let err = err.to_string();
    assert!(err.contains("checksum"), "{err}");
    Axis::restore(runs.1.as_ref().unwrap()).unwrap();
    drop(store);
    assert_eq!(raw(&path)["axes"]["rest"], damaged);
}
