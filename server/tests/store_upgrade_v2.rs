//! A store written by the schema-2 server of commit 6989e1b (`fixtures/v2-store`, see its
//! README) opens with this code, upgraded to the current schema, with every stored value as
//! that server stored and reported it, and takes the next trial.

mod common;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use ilc_core::law::upgrade_unversioned_state;
use ilc_proto::codec::decode_value;
use ilc_proto::{ClampSummary, GainSummary, RunSummary, TrialOutcome, TrialRecord, DEFAULT_TASK};
use ilc_server::axis::{Axis, AxisRecord, Stats};
use ilc_server::store::schema_v2::{Record2, Trial2};
use ilc_server::store::schema_v4::AxisConfig4;
use ilc_server::store::schema_v6::one_task;
use ilc_server::store::{Store, CHECKSUM_BYTES, DB_FILE, STORE_SCHEMA};
use redb::{ReadableTable, TableDefinition, TableHandle};

const AXES_TABLE: TableDefinition<&str, &[u8]> = TableDefinition::new("axes");
const LAW_TABLE: TableDefinition<&str, &[u8]> = TableDefinition::new("law_state");
const TRIALS_TABLE: TableDefinition<(&str, u64, u64), &[u8]> = TableDefinition::new("trials");
const RUNS_TABLE: TableDefinition<(&str, u64), &[u8]> = TableDefinition::new("runs");
const SIGNALS_TABLE: TableDefinition<(&str, u64, u64), &[u8]> = TableDefinition::new("signals");

const AXES: [&str; 3] = ["env", "runs", "trip"];

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/v2-store")
        .join(name)
}

/// A state directory holding a copy of the fixture store (opening may write to it).
fn copy_of_the_fixture() -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    std::fs::copy(fixture(DB_FILE), dir.path().join(DB_FILE)).unwrap();
    dir
}

/// Every table's raw values, read with redb alone.
#[derive(Debug, PartialEq)]
struct Raw {
    axes: BTreeMap<String, Vec<u8>>,
    laws: BTreeMap<String, Vec<u8>>,
    trials: BTreeMap<(String, u64, u64), Vec<u8>>,
    runs: BTreeMap<(String, u64), Vec<u8>>,
}

/// Every (id, value) of a table keyed by axis id.
fn by_id(
    txn: &redb::ReadTransaction,
    def: TableDefinition<&'static str, &'static [u8]>,
) -> BTreeMap<String, Vec<u8>> {
    let table = txn.open_table(def).unwrap();
    table
        .iter()
        .unwrap()
        .map(|e| {
            let (k, v) = e.unwrap();
            (k.value().to_string(), v.value().to_vec())
        })
        .collect()
}

fn raw(path: &Path) -> Raw {
    let db = redb::Database::open(path).unwrap();
    let txn = db.begin_read().unwrap();
    let (axes, laws) = (by_id(&txn, AXES_TABLE), by_id(&txn, LAW_TABLE));
    let trials = txn.open_table(TRIALS_TABLE).unwrap();
    let trials = trials
        .iter()
        .unwrap()
        .map(|e| {
            let (k, v) = e.unwrap();
            let (id, run, i) = k.value();
            ((id.to_string(), run, i), v.value().to_vec())
        })
        .collect();
    let runs = txn.open_table(RUNS_TABLE).unwrap();
    let runs = runs
        .iter()
        .unwrap()
        .map(|e| {
            let (k, v) = e.unwrap();
            let (id, run) = k.value();
            ((id.to_string(), run), v.value().to_vec())
        })
        .collect();
    Raw {
        axes,
        laws,
        trials,
        runs,
    }
}

fn csv_rows(name: &str) -> Vec<csv::StringRecord> {
    csv::Reader::from_path(fixture(name))
        .unwrap()
        .records()
        .map(Result::unwrap)
        .collect()
}

/// `ilc-client history --csv` of 6989e1b, read back as the records it printed.
fn saved_history(name: &str) -> Vec<TrialRecord> {
    csv_rows(name)
        .iter()
        .map(|row| {
            let f = |i: usize| row[i].parse::<f64>().unwrap();
            let outcome = match &row[9] {
                "learned" => TrialOutcome::Learned,
                "tripped" => TrialOutcome::Tripped,
                "held" => TrialOutcome::Held,
                "restarted" => TrialOutcome::Restarted,
                other => panic!("outcome {other:?}"),
            };
            TrialRecord {
                iteration: row[0].parse().unwrap(),
                e_rms: f(1),
                e_rms_noise_free: (!row[2].is_empty()).then(|| f(2)),
                gain: (!row[3].is_empty()).then(|| GainSummary {
                    iteration_gain: f(3),
                    min: f(4),
                    mean: f(5),
                    max: f(6),
                    bins_updated: row[7].parse().unwrap(),
                }),
                unix_ms: row[8].parse().unwrap(),
                // The CSV has no RMS shift; it is taken from the store and checked apart.
                clamp: (!row[10].is_empty()).then(|| ClampSummary {
                    samples: row[10].parse().unwrap(),
                    max_shift: f(11),
                    rms_shift: f64::NAN,
                }),
                outcome,
                drive_status: None,
                y_hash: None,
                task: 0,
                task_start: None,
            }
        })
        .collect()
}

/// `ilc-client export` of 6989e1b (`k,u`), read back.
fn saved_input(axis: &str) -> Vec<f64> {
    csv_rows(&format!("{axis}.export.csv"))
        .iter()
        .enumerate()
        .map(|(k, row)| {
            assert_eq!(row[0].parse::<usize>().unwrap(), k);
            row[1].parse().unwrap()
        })
        .collect()
}

/// The saved record with the stored clamp's RMS shift, which the CSV does not print.
fn with_rms_shift(mut saved: TrialRecord, stored: &TrialRecord) -> TrialRecord {
    if let (Some(s), Some(t)) = (saved.clamp.as_mut(), stored.clamp) {
        s.rms_shift = t.rms_shift;
    }
    saved
}

#[test]
fn the_fixture_is_a_schema_2_store() {
    let dir = copy_of_the_fixture();
    let db = redb::Database::open(dir.path().join(DB_FILE)).unwrap();
    let txn = db.begin_read().unwrap();
    let mut tables: Vec<String> = txn
        .list_tables()
        .unwrap()
        .map(|t| t.name().to_string())
        .collect();
    tables.sort();
    assert_eq!(tables, ["axes", "law_state", "meta", "runs", "trials"]);
    let meta: TableDefinition<&str, u32> = TableDefinition::new("meta");
    let meta = txn.open_table(meta).unwrap();
    assert_eq!(meta.get("schema").unwrap().unwrap().value(), 2);
}

#[test]
fn a_schema_2_store_opens_upgraded_with_every_value_as_it_was_and_takes_the_next_trial() {
    let dir = copy_of_the_fixture();
    let path = dir.path().join(DB_FILE);
    let before = raw(&path);
    assert_eq!(before.axes.keys().collect::<Vec<_>>(), AXES);
    assert_eq!(before.trials.len(), 30 + 5 + 10 + 12);

    let store = Store::open(dir.path()).unwrap();
    assert_eq!(store.schema().unwrap(), STORE_SCHEMA);
    let status: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(fixture("status.json")).unwrap()).unwrap();
    for (k, (id, stored)) in store.axes().unwrap().into_iter().enumerate() {
        assert_eq!(id, AXES[k]);
        // The record means what it meant: everything as stored, no conflicts, no hash.
        let old: Record2 = decode_value(&before.axes[&id]).unwrap();
        let record: AxisRecord = decode_value(&stored.record).unwrap();
        // The law's state, value for value: its layout byte (schema 6), then the old bytes
        // as they were, and what they left out while it had its default.
        let law = &before.laws[&id];
        assert!(stored.law[1..].starts_with(law), "law state of {id}");
        assert_eq!(
            stored.law,
            upgrade_unversioned_state(&record.config.law, law).unwrap(),
            "law state of {id}"
        );
        let s = old.stats;
        let expected = AxisRecord {
            config: AxisConfig4::from(old.config).into(),
            current: old.current,
            stats: Stats {
                trials_done: s.trials_done,
                last_e_rms: s.last_e_rms,
                best_e_rms: s.best_e_rms,
                last_e_rms_noise_free: s.last_e_rms_noise_free,
                stage_sums: s.stage_sums,
                stopped: s.stopped,
                held: s.held,
                clamps: s.clamps,
                run: s.run,
                best_input: s.best_input,
                detector: s.detector,
                conflicts: 0,
                last_y_hash: None,
                // What protocol 5 added: as a fresh axis has them.
                ..Stats::default()
            },
            tasks: one_task(&record.stats),
        };
        assert_eq!(record, expected, "record of {id}");
        assert_eq!(record.current.u, saved_input(&id), "input of {id}");
        // What the 6989e1b server reported of the axis, said again by this code.
        // Both sides as text read back: serde_json parses a float to within an ulp (it is
        // built without float_roundtrip), and equal f64s print the same text.
        let text = serde_json::to_string(&Axis::restore(&stored).unwrap().status()).unwrap();
        let mut now: serde_json::Value = serde_json::from_str(&text).unwrap();
        let mut then = status[k].clone();
        for key in ["conflicts", "server", "plant_online", "last_seen_unix_ms"] {
            now.as_object_mut().unwrap().remove(key);
            then.as_object_mut().unwrap().remove(key);
        }
        // Not limited: that counts trials learned since the server started. No units: the
        // 6989e1b server had none; the disk is the server's, which Axis does not know.
        for key in [
            "limited",
            "units",
            "input_units",
            "store_bytes",
            "disk_free_bytes",
        ] {
            let removed = now.as_object_mut().unwrap().remove(key);
            assert_eq!(removed, Some(serde_json::Value::Null), "{key} of {id}");
        }
        // Protocol 8's tasks: the one task the upgrade gave it.
        let task = now.as_object_mut().unwrap().remove("task");
        assert_eq!(task, Some(serde_json::json!(DEFAULT_TASK)), "task of {id}");
        let tasks = now.as_object_mut().unwrap().remove("tasks").unwrap();
        assert_eq!(tasks[0]["name"], DEFAULT_TASK, "tasks of {id}");
        assert_eq!(tasks[0]["trials"], now["trials_done"], "tasks of {id}");
        // Protocol 5's settings, unset on an upgraded axis: the 6989e1b status had none.
        for (part, key) in [
            ("limits", "boundary"),
            ("limits", "u_rest"),
            ("guard", "gain_drop"),
        ] {
            let removed = now[part].as_object_mut().unwrap().remove(key);
            assert_eq!(
                removed,
                Some(serde_json::Value::Null),
                "{part}.{key} of {id}"
            );
        }
        assert_eq!(now, then, "status of {id}");
    }

    // Every trial of every run: as stored, with no drive status and no hash, and as that
    // server printed it.
    for ((id, run, iteration), bytes) in &before.trials {
        let old: Trial2 = decode_value(bytes).unwrap();
        let stored = store
            .history(id, *run, *iteration, Some(*iteration))
            .unwrap();
        let expected = TrialRecord {
            iteration: old.iteration,
            e_rms: old.e_rms,
            e_rms_noise_free: old.e_rms_noise_free,
            gain: old.gain,
            unix_ms: old.unix_ms,
            clamp: old.clamp,
            outcome: old.outcome,
            drive_status: None,
            y_hash: None,
            task: 0,
            task_start: None,
        };
        assert_eq!(stored, [expected], "trial {iteration} of run {run} of {id}");
    }
    for (id, run, file) in [
        ("env", 1, "env.history.csv"),
        ("trip", 1, "trip.history.csv"),
        ("runs", 2, "runs.history.csv"),
        ("runs", 1, "runs.run1.history.csv"),
    ] {
        let history = store.history(id, run, 1, None).unwrap();
        let saved: Vec<TrialRecord> = saved_history(file)
            .into_iter()
            .zip(&history)
            .map(|(saved, stored)| with_rms_shift(saved, stored))
            .collect();
        assert_eq!(history, saved, "{file}");
    }
    let outcomes: Vec<TrialOutcome> = store
        .history("trip", 1, 1, None)
        .unwrap()
        .iter()
        .map(|r| r.outcome)
        .collect();
    assert_eq!(outcomes[..2], [TrialOutcome::Tripped, TrialOutcome::Held]);
    let runs: Vec<RunSummary> =
        serde_json::from_str(&std::fs::read_to_string(fixture("runs.runs.json")).unwrap()).unwrap();
    assert_eq!(store.runs("runs").unwrap(), runs[..1]);
    assert!(store.runs("env").unwrap().is_empty());

    // And each axis learns on: its next trial is accepted and stored, with its signals.
    for id in AXES {
        common::learns_on(&store, id);
    }
    drop(store);

    // The run summaries, which the upgrade does not convert, byte for byte behind their
    // checksums; one new trial and its signals per axis.
    let after = raw(&path);
    let unsealed: BTreeMap<_, Vec<u8>> = after
        .runs
        .iter()
        .map(|(k, v)| (k.clone(), v[CHECKSUM_BYTES..].to_vec()))
        .collect();
    assert_eq!(unsealed, before.runs);
    let db = redb::Database::open(&path).unwrap();
    let txn = db.begin_read().unwrap();
    let signals = txn.open_table(SIGNALS_TABLE).unwrap();
    assert_eq!(signals.iter().unwrap().count(), AXES.len());
    assert_eq!(after.trials.len(), before.trials.len() + AXES.len());
}
