//! The schema version of what is stored, and the upgrade of older stores.
//!
//! The `meta` table holds the version under [`SCHEMA_KEY`]. A store with no `meta` table but
//! with the `axes`/`history` tables was written before versions existed: schema 0. On open:
//!
//! - a store newer than [`STORE_SCHEMA`] is refused, naming both versions, and not touched;
//! - an older one is taken step by step (0 → 1 → …, one function per step in [`STEPS`]) to
//!   [`STORE_SCHEMA`] inside one write transaction, which also writes the new version: it is
//!   upgraded completely or not at all;
//! - a store with no tables at all (just made) gets the tables and the current version.
//!
//! A change to a stored type (`AxisRecord`, `TrialRecord`, the stored signals or anything
//! inside them) or to the tables' layout bumps [`STORE_SCHEMA`], freezes the old types in a
//! `schema_vN.rs`, and adds the step that converts the old values.

use std::path::Path;

use redb::{Database, ReadableTable, TableDefinition, TableHandle, WriteTransaction};

use ilc_proto::codec::decode_value;

use super::checksum::{seal, unseal, Key};
use super::{
    failed, schema_v0, schema_v1, schema_v2, schema_v3, schema_v4, schema_v6, AXES, LAW_STATE,
    OWNERS, RUNS, SIGNALS, TRIALS,
};
use crate::Error;

/// The schema this server writes.
///
/// 0. `axes`: axis id → the whole axis state, law state inside; `history`: (axis id,
///    iteration) → trial record with a gain that is always there. Values in the wire codec's
///    body encoding (ef185b1 and before; no `meta` table). Frozen in [`schema_v0`].
/// 1. `axes`: axis id → `AxisRecord` (configuration with `LawSpec` families and a chirp's
///    sweep end, current input, statistics); `law_state`: axis id → the law's own encoding of
///    its state, U_i included; `history`: records whose gain is optional; `meta`. Frozen in
///    [`schema_v1`].
/// 2. The safety envelope: an `AxisRecord`'s configuration has limits and a guard, its input
///    and statistics say what was clamped and whether it is held, and which run it is in;
///    `trials`: (axis id, run, iteration) → trial record with its clamp and outcome, in
///    place of `history`; `runs`: (axis id, run) → summary of an archived run. Frozen in
///    [`schema_v2`].
/// 3. Protocol 4: a trial record has the drive's status word and a hash of y; an axis's
///    statistics count the conflicting reports refused in its run and keep the hash of its
///    last trial's y; `signals`: (axis id, run, iteration) → the trial's u, y and drive
///    report. Frozen in [`schema_v3`].
/// 4. Every value sealed with a checksum over its table, key and bytes
///    ([`super::checksum`]); the axis record's configuration in the live layout (protocol 5's
///    limits and guard); `owners`: axis id → the server last seen serving it (see
///    [`crate::owners`]). Frozen in [`schema_v4`].
/// 5. Protocol 6: an axis record's configuration has `units` and `input_units`.
/// 6. Every law state starts with its layout byte (`ilc_core::law::Law::save_state`): the
///    states of schema 5 and before had none, and cannot be told from versioned ones by
///    looking, so they are rewritten here, once, and the laws read only versioned states.
///    Frozen in [`schema_v6`].
/// 7. Protocol 8's tasks: an axis record keeps its tasks (one, `default`, for an axis of
///    schema 6), a trial record the id of its task (0) and how the task started.
pub const STORE_SCHEMA: u32 = 7;

/// Schemas 0 and 1 kept trials here, keyed (axis id, iteration).
const HISTORY: TableDefinition<(&str, u64), &[u8]> = TableDefinition::new("history");

pub(super) const META: TableDefinition<&str, u32> = TableDefinition::new("meta");
pub(super) const SCHEMA_KEY: &str = "schema";

/// One upgrade step: `STEPS[v]` takes a store from schema `v` to `v + 1`, inside the open
/// transaction. It converts values only; the version is written once, after the last step.
type Step = fn(&WriteTransaction, &Path) -> Result<(), Error>;

const STEPS: [Step; STORE_SCHEMA as usize] = [
    v0_to_v1, v1_to_v2, v2_to_v3, v3_to_v4, v4_to_v5, v5_to_v6, v6_to_v7,
];

/// Every (id, value) of the axes table, copied out so the table can be written.
fn every_axis(
    axes: &redb::Table<&str, &[u8]>,
    path: &Path,
) -> Result<Vec<(String, Vec<u8>)>, Error> {
    axes.iter()
        .map_err(failed(path, "read the axes table"))?
        .map(|entry| {
            let (id, bytes) = entry.map_err(failed(path, "read the axes table"))?;
            Ok((id.value().to_string(), bytes.value().to_vec()))
        })
        .collect()
}

/// The error for a value `what` that does not convert.
fn cannot_upgrade(path: &Path, what: String) -> impl FnOnce(Error) -> Error + '_ {
    move |source| Error::Upgrade {
        path: path.into(),
        what,
        source: Box::new(source),
    }
}

/// Schema 0 → 1: every axis split into its record and its law's state, every trial record's
/// gain made optional. A value that does not convert stops the upgrade, naming it.
fn v0_to_v1(txn: &WriteTransaction, path: &Path) -> Result<(), Error> {
    let bad = |what: String| cannot_upgrade(path, what);
    let mut axes = txn
        .open_table(AXES)
        .map_err(failed(path, "open the axes table"))?;
    let old = every_axis(&axes, path)?;
    let mut laws = txn
        .open_table(LAW_STATE)
        .map_err(failed(path, "create the law state table"))?;
    for (id, bytes) in old {
        let stored = schema_v0::axis(&bytes).map_err(bad(format!("axis {id:?}")))?;
        axes.insert(id.as_str(), stored.record.as_slice())
            .map_err(failed(path, "write an axis record"))?;
        laws.insert(id.as_str(), stored.law.as_slice())
            .map_err(failed(path, "write a law state"))?;
    }
    let mut history = txn
        .open_table(HISTORY)
        .map_err(failed(path, "open the history table"))?;
    let old: Vec<((String, u64), Vec<u8>)> = history
        .iter()
        .map_err(failed(path, "read the history table"))?
        .map(|entry| {
            let (key, bytes) = entry.map_err(failed(path, "read the history table"))?;
            let (id, iteration) = key.value();
            Ok(((id.to_string(), iteration), bytes.value().to_vec()))
        })
        .collect::<Result<_, Error>>()?;
    for ((id, iteration), bytes) in old {
        let record =
            schema_v0::record(&bytes).map_err(bad(format!("trial {iteration} of axis {id:?}")))?;
        history
            .insert((id.as_str(), iteration), record.as_slice())
            .map_err(failed(path, "write a trial record"))?;
    }
    Ok(())
}

/// Schema 1 → 2: every axis record gains empty limits and guard and run 1; every trial moves
/// from `history` to run 1 of `trials`, learned and unclamped; `history` is dropped.
fn v1_to_v2(txn: &WriteTransaction, path: &Path) -> Result<(), Error> {
    let bad = |what: String| cannot_upgrade(path, what);
    let mut axes = txn
        .open_table(AXES)
        .map_err(failed(path, "open the axes table"))?;
    let old = every_axis(&axes, path)?;
    for (id, bytes) in old {
        let record = schema_v1::axis_record(&bytes).map_err(bad(format!("axis {id:?}")))?;
        axes.insert(id.as_str(), record.as_slice())
            .map_err(failed(path, "write an axis record"))?;
    }
    let history = txn
        .open_table(HISTORY)
        .map_err(failed(path, "open the history table"))?;
    let mut trials = txn
        .open_table(TRIALS)
        .map_err(failed(path, "create the trials table"))?;
    for entry in history
        .iter()
        .map_err(failed(path, "read the history table"))?
    {
        let (key, bytes) = entry.map_err(failed(path, "read the history table"))?;
        let (id, iteration) = key.value();
        let record = schema_v1::record(bytes.value())
            .map_err(bad(format!("trial {iteration} of axis {id:?}")))?;
        trials
            .insert((id, 1, iteration), record.as_slice())
            .map_err(failed(path, "write a trial record"))?;
    }
    drop((history, trials));
    txn.delete_table(HISTORY)
        .map_err(failed(path, "drop the history table"))?;
    Ok(())
}

/// Schema 2 → 3: every axis record gains a conflict count of 0 and no hash of its last y;
/// every trial record (of every run) gains no drive status and no hash of y. Law states and
/// run summaries stay as they are; the `signals` table starts empty (made by [`upgrade`]).
fn v2_to_v3(txn: &WriteTransaction, path: &Path) -> Result<(), Error> {
    let bad = |what: String| cannot_upgrade(path, what);
    let mut axes = txn
        .open_table(AXES)
        .map_err(failed(path, "open the axes table"))?;
    let old = every_axis(&axes, path)?;
    for (id, bytes) in old {
        let record = schema_v2::axis_record(&bytes).map_err(bad(format!("axis {id:?}")))?;
        axes.insert(id.as_str(), record.as_slice())
            .map_err(failed(path, "write an axis record"))?;
    }
    let mut trials = txn
        .open_table(TRIALS)
        .map_err(failed(path, "open the trials table"))?;
    let old: Vec<((String, u64, u64), Vec<u8>)> = trials
        .iter()
        .map_err(failed(path, "read the trials table"))?
        .map(|entry| {
            let (key, bytes) = entry.map_err(failed(path, "read the trials table"))?;
            let (id, run, iteration) = key.value();
            Ok(((id.to_string(), run, iteration), bytes.value().to_vec()))
        })
        .collect::<Result<_, Error>>()?;
    for ((id, run, iteration), bytes) in old {
        let record = schema_v2::record(&bytes).map_err(bad(format!(
            "trial {iteration} of run {run} of axis {id:?}"
        )))?;
        trials
            .insert((id.as_str(), run, iteration), record.as_slice())
            .map_err(failed(path, "write a trial record"))?;
    }
    Ok(())
}

/// Schema 3 → 4: every axis record converted to the live layout and sealed; every law state,
/// trial record, run summary and trial's signals sealed as it is. The `owners` table starts
/// empty (made by [`upgrade`]). A value already damaged before the upgrade is sealed as it
/// is: the checks of what is restored ([`crate::axis::Axis::restore`]) still apply to it.
fn v3_to_v4(txn: &WriteTransaction, path: &Path) -> Result<(), Error> {
    let bad = |what: String| cannot_upgrade(path, what);
    let mut buf = Vec::new();
    let mut axes = txn
        .open_table(AXES)
        .map_err(failed(path, "open the axes table"))?;
    for (id, bytes) in every_axis(&axes, path)? {
        let record = schema_v3::axis_record(&bytes).map_err(bad(format!("axis {id:?}")))?;
        seal(AXES.name(), Key::Axis(&id), &record, &mut buf);
        axes.insert(id.as_str(), buf.as_slice())
            .map_err(failed(path, "write an axis record"))?;
    }
    let mut laws = txn
        .open_table(LAW_STATE)
        .map_err(failed(path, "open the law state table"))?;
    for (id, bytes) in every_axis(&laws, path)? {
        seal(LAW_STATE.name(), Key::Axis(&id), &bytes, &mut buf);
        laws.insert(id.as_str(), buf.as_slice())
            .map_err(failed(path, "write a law state"))?;
    }
    let mut runs = txn
        .open_table(RUNS)
        .map_err(failed(path, "open the runs table"))?;
    let old: Vec<((String, u64), Vec<u8>)> = runs
        .iter()
        .map_err(failed(path, "read the runs table"))?
        .map(|entry| {
            let (key, bytes) = entry.map_err(failed(path, "read the runs table"))?;
            let (id, run) = key.value();
            Ok(((id.to_string(), run), bytes.value().to_vec()))
        })
        .collect::<Result<_, Error>>()?;
    for ((id, run), bytes) in old {
        seal(RUNS.name(), Key::Run(&id, run), &bytes, &mut buf);
        runs.insert((id.as_str(), run), buf.as_slice())
            .map_err(failed(path, "write a run summary"))?;
    }
    let seal_as_it_is = |table: &str, key: Key<'_>, bytes: &[u8], buf: &mut Vec<u8>| {
        seal(table, key, bytes, buf);
        true
    };
    rewrite_by_trial(txn, TRIALS, path, seal_as_it_is)?;
    rewrite_by_trial(txn, SIGNALS, path, seal_as_it_is)
}

/// Schema 4 → 5: every axis record unsealed, given no units, and sealed again. Nothing else
/// changes. A record that fails its checksum, or does not decode, is left as it is: it stays
/// unreadable, so its axis is out of service (as it was) while the others serve on.
fn v4_to_v5(txn: &WriteTransaction, path: &Path) -> Result<(), Error> {
    rewrite_axes(txn, path, schema_v4::axis_record)
}

/// Unseals, converts and seals again every axis record; one that fails its checksum or does
/// not convert is left as it is.
fn rewrite_axes(
    txn: &WriteTransaction,
    path: &Path,
    convert: fn(&[u8]) -> Result<Vec<u8>, Error>,
) -> Result<(), Error> {
    let mut buf = Vec::new();
    let mut axes = txn
        .open_table(AXES)
        .map_err(failed(path, "open the axes table"))?;
    for (id, stored) in every_axis(&axes, path)? {
        let key = Key::Axis(&id);
        let Some(record) = unseal(AXES.name(), key, &stored)
            .ok()
            .and_then(|old| convert(old).ok())
        else {
            continue;
        };
        seal(AXES.name(), key, &record, &mut buf);
        axes.insert(id.as_str(), buf.as_slice())
            .map_err(failed(path, "write an axis record"))?;
    }
    Ok(())
}

/// Schema 5 → 6: every law state rewritten in its family's current layout, behind its layout
/// byte (`ilc_core::law::upgrade_unversioned_state`, value for value), and sealed again; the
/// axis record says which family the state is of. Nothing else changes. A state that fails
/// its checksum or is no state of its law, or whose record is missing, fails its checksum or
/// does not decode, is left as it is and logged: its axis could not be restored before and
/// cannot now, so it stays out of service while the others serve on.
fn v5_to_v6(txn: &WriteTransaction, path: &Path) -> Result<(), Error> {
    let mut buf = Vec::new();
    let axes = txn
        .open_table(AXES)
        .map_err(failed(path, "open the axes table"))?;
    let mut laws = txn
        .open_table(LAW_STATE)
        .map_err(failed(path, "open the law state table"))?;
    for (id, stored) in every_axis(&laws, path)? {
        let key = Key::Axis(&id);
        let record = axes
            .get(id.as_str())
            .map_err(failed(path, "read the axes table"))?
            .map(|r| r.value().to_vec());
        match versioned(record.as_deref(), &stored, key) {
            Ok(law) => {
                seal(LAW_STATE.name(), key, &law, &mut buf);
                laws.insert(id.as_str(), buf.as_slice())
                    .map_err(failed(path, "write a law state"))?;
            }
            Err(why) => tracing::warn!(
                path = %path.display(),
                axis = %id,
                "law state left as it was by the upgrade to schema 6: {why}"
            ),
        }
    }
    Ok(())
}

/// The law state `stored` (sealed, of schema 5) of the axis whose sealed record is `record`,
/// in its current layout.
fn versioned(record: Option<&[u8]>, stored: &[u8], key: Key<'_>) -> Result<Vec<u8>, String> {
    let record = record.ok_or("its axis record is missing")?;
    let record = unseal(AXES.name(), key, record).map_err(|e| format!("its axis record {e}"))?;
    let record: schema_v6::Record6 =
        decode_value(record).map_err(|e| format!("its axis record: {e}"))?;
    let old = unseal(LAW_STATE.name(), key, stored)?;
    ilc_core::law::upgrade_unversioned_state(&record.config.law, old).map_err(|e| crate::chain(&e))
}

/// Schema 6 → 7: every axis record given its one task, every trial record the id of that task;
/// each unsealed, converted and sealed again. Nothing else changes. A value that fails its
/// checksum, or does not decode, is left as it is: it stays unreadable, as it was, and says so
/// when it is read.
fn v6_to_v7(txn: &WriteTransaction, path: &Path) -> Result<(), Error> {
    rewrite_axes(txn, path, schema_v6::axis_record)?;
    rewrite_by_trial(txn, TRIALS, path, |table, key, sealed, buf| {
        let Some(record) = unseal(table, key, sealed)
            .ok()
            .and_then(|old| schema_v6::trial_record(old).ok())
        else {
            return false;
        };
        seal(table, key, &record, buf);
        true
    })
}

/// Values read and rewritten at a time from a table keyed by trial: the signals of 256 trials
/// of N = 2000 are some 8 MB.
const SEAL_CHUNK: usize = 256;

/// Rewrites every value of a table keyed (axis id, run, iteration), a chunk at a time so that a
/// large signals table is never all in memory: `rewrite(table, key, value, buf)` puts the new
/// value in `buf`, or says `false` to leave the value as it is.
fn rewrite_by_trial(
    txn: &WriteTransaction,
    def: TableDefinition<(&str, u64, u64), &[u8]>,
    path: &Path,
    rewrite: impl Fn(&str, Key<'_>, &[u8], &mut Vec<u8>) -> bool,
) -> Result<(), Error> {
    let what = format!("the {} table", def.name());
    let mut table = txn
        .open_table(def)
        .map_err(failed(path, format!("open {what}")))?;
    let mut buf = Vec::new();
    let mut after: Option<(String, u64, u64)> = None;
    loop {
        let range = match &after {
            None => table.range::<(&str, u64, u64)>(..),
            Some((id, run, iteration)) => table.range::<(&str, u64, u64)>((
                std::ops::Bound::Excluded((id.as_str(), *run, *iteration)),
                std::ops::Bound::Unbounded,
            )),
        }
        .map_err(failed(path, format!("read {what}")))?;
        let chunk: Vec<((String, u64, u64), Vec<u8>)> = range
            .take(SEAL_CHUNK)
            .map(|entry| {
                let (key, bytes) = entry.map_err(failed(path, format!("read {what}")))?;
                let (id, run, iteration) = key.value();
                Ok(((id.to_string(), run, iteration), bytes.value().to_vec()))
            })
            .collect::<Result<_, Error>>()?;
        let Some((last, _)) = chunk.last() else {
            return Ok(());
        };
        after = Some(last.clone());
        for ((id, run, iteration), bytes) in &chunk {
            let key = Key::Trial(id, *run, *iteration);
            if !rewrite(def.name(), key, bytes, &mut buf) {
                continue;
            }
            table
                .insert((id.as_str(), *run, *iteration), buf.as_slice())
                .map_err(failed(path, format!("write {what}")))?;
        }
    }
}

/// Brings the store at `path` to [`STORE_SCHEMA`], or refuses it unchanged if it is newer.
pub(super) fn upgrade(db: &Database, path: &Path) -> Result<(), Error> {
    let found = stored_schema(db, path)?;
    match found {
        Some(found) if found > STORE_SCHEMA => {
            return Err(Error::StoreTooNew {
                path: path.into(),
                found,
                supported: STORE_SCHEMA,
            })
        }
        Some(STORE_SCHEMA) => return Ok(()),
        _ => {}
    }
    let mut txn = db
        .begin_write()
        .map_err(failed(path, "begin the upgrade"))?;
    txn.set_two_phase_commit(true);
    if let Some(from) = found {
        for step in &STEPS[from as usize..] {
            step(&txn, path)?;
        }
    }
    txn.open_table(AXES)
        .map_err(failed(path, "create the axes table"))?;
    txn.open_table(LAW_STATE)
        .map_err(failed(path, "create the law state table"))?;
    txn.open_table(TRIALS)
        .map_err(failed(path, "create the trials table"))?;
    txn.open_table(RUNS)
        .map_err(failed(path, "create the runs table"))?;
    txn.open_table(SIGNALS)
        .map_err(failed(path, "create the signals table"))?;
    txn.open_table(OWNERS)
        .map_err(failed(path, "create the owners table"))?;
    txn.open_table(META)
        .map_err(failed(path, "create the meta table"))?
        .insert(SCHEMA_KEY, STORE_SCHEMA)
        .map_err(failed(path, format!("write schema version {STORE_SCHEMA}")))?;
    txn.commit().map_err(failed(
        path,
        format!("commit the upgrade to schema {STORE_SCHEMA}"),
    ))?;
    if let Some(from) = found {
        tracing::info!(
            path = %path.display(),
            "state store upgraded from schema {from} to {STORE_SCHEMA}"
        );
    }
    Ok(())
}

/// The version stored, schema 0 for a store from before versions, `None` for one with no
/// tables at all.
pub(super) fn stored_schema(db: &Database, path: &Path) -> Result<Option<u32>, Error> {
    let txn = db
        .begin_read()
        .map_err(failed(path, "begin reading the schema version"))?;
    let tables: Vec<String> = txn
        .list_tables()
        .map_err(failed(path, "list the tables"))?
        .map(|t| t.name().to_string())
        .collect();
    if !tables.iter().any(|t| t == META.name()) {
        let old = [AXES.name(), "history"];
        return Ok(tables
            .iter()
            .any(|t| old.contains(&t.as_str()))
            .then_some(0));
    }
    let meta = txn
        .open_table(META)
        .map_err(failed(path, "open the meta table"))?;
    let version = meta
        .get(SCHEMA_KEY)
        .map_err(failed(path, "read the schema version"))?;
    match version {
        Some(v) => Ok(Some(v.value())),
        None => Err(Error::DamagedStore {
            path: path.into(),
            problem: format!("has a meta table without a {SCHEMA_KEY:?} entry"),
        }),
    }
}

#[cfg(test)]
mod tests {
    use ilc_proto::StopRule;
    use redb::{Database, ReadableTableMetadata};

    use super::*;
    use crate::axis::tests::config;
    use crate::axis::Axis;
    use crate::store::{Store, Write, DB_FILE};

    /// A store holding one axis, closed.
    fn store_with_one_axis(dir: &Path) -> Axis {
        let axis = Axis::create(config("a", StopRule::default())).unwrap();
        let store = Store::open(dir).unwrap();
        store
            .commit(
                &[Write::Axis {
                    id: "a".into(),
                    stored: axis.stored().unwrap(),
                }],
                true,
            )
            .unwrap();
        axis
    }

    fn stamp(path: &Path, version: u32) {
        let db = Database::open(path).unwrap();
        let txn = db.begin_write().unwrap();
        txn.open_table(META)
            .unwrap()
            .insert(SCHEMA_KEY, version)
            .unwrap();
        txn.commit().unwrap();
    }

    #[test]
    fn a_new_store_is_written_with_the_current_schema() {
        let dir = tempfile::tempdir().unwrap();
        store_with_one_axis(dir.path());
        let db = Database::open(dir.path().join(DB_FILE)).unwrap();
        let txn = db.begin_read().unwrap();
        let meta = txn.open_table(META).unwrap();
        assert_eq!(meta.get(SCHEMA_KEY).unwrap().unwrap().value(), STORE_SCHEMA);
    }

    #[test]
    fn a_store_from_a_newer_server_is_refused_naming_both_versions_and_left_as_it_is() {
        let dir = tempfile::tempdir().unwrap();
        let axis = store_with_one_axis(dir.path());
        let path = dir.path().join(DB_FILE);
        let future = STORE_SCHEMA + 1;
        stamp(&path, future);
        let before = std::fs::read(&path).unwrap();

        let err = Store::open(dir.path())
            .err()
            .expect("a future schema was opened");
        match &err {
            Error::StoreTooNew {
                found, supported, ..
            } => assert_eq!((*found, *supported), (future, STORE_SCHEMA)),
            other => panic!("expected StoreTooNew, got {other:?}"),
        }
        let msg = err.to_string();
        assert!(msg.contains(&format!("schema version {future}")), "{msg}");
        assert!(
            msg.contains(&format!("this server's {STORE_SCHEMA}")),
            "{msg}"
        );
        assert!(msg.contains(&path.display().to_string()), "{msg}");
        assert!(std::fs::read(&path).unwrap() == before, "the file changed");

        // Still the future stamp and the same axis, read without our code.
        let db = Database::open(&path).unwrap();
        let txn = db.begin_read().unwrap();
        let meta = txn.open_table(META).unwrap();
        assert_eq!(meta.get(SCHEMA_KEY).unwrap().unwrap().value(), future);
        assert_eq!(txn.open_table(AXES).unwrap().len().unwrap(), 1);
        drop((meta, txn, db));
        stamp(&path, STORE_SCHEMA);
        let store = Store::open(dir.path()).unwrap();
        assert_eq!(
            store.axes().unwrap(),
            vec![("a".to_string(), axis.stored().unwrap())]
        );
    }

    /// Schema 5 held law states without their layout byte: each gets its byte, in its law's
    /// current layout, and one that fails its checksum is left as it was.
    #[test]
    fn the_upgrade_to_schema_6_gives_every_law_state_its_layout_byte() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join(DB_FILE);
        let axes = ["a", "b"].map(|id| Axis::create(config(id, StopRule::default())).unwrap());
        let writes = axes.each_ref().map(|axis| Write::Axis {
            id: axis.id().into(),
            stored: axis.stored().unwrap(),
        });
        Store::open(dir.path())
            .unwrap()
            .commit(&writes, true)
            .unwrap();
        // What schema 5 held for a never-restarted ag-mfiic: its plain BinsState.
        let saved = axes[0].stored().unwrap().law;
        let state: ilc_core::law::inversion::State = decode_value(&saved[1..]).unwrap();
        let unversioned = ilc_proto::codec::encode_value(&state.bins).unwrap();
        let mut damaged = Vec::new();
        seal(LAW_STATE.name(), Key::Axis("b"), &unversioned, &mut damaged);
        *damaged.last_mut().unwrap() ^= 1;
        {
            let db = Database::open(&path).unwrap();
            let txn = db.begin_write().unwrap();
            // The axis records as schema 5 held them: without tasks.
            let mut records = txn.open_table(AXES).unwrap();
            for axis in &axes {
                let live: crate::axis::AxisRecord =
                    decode_value(&axis.stored().unwrap().record).unwrap();
                let old = ilc_proto::codec::encode_value(&schema_v6::Record6 {
                    config: live.config,
                    current: live.current,
                    stats: live.stats,
                })
                .unwrap();
                let mut sealed = Vec::new();
                seal(AXES.name(), Key::Axis(axis.id()), &old, &mut sealed);
                records.insert(axis.id(), sealed.as_slice()).unwrap();
            }
            drop(records);
            let mut laws = txn.open_table(LAW_STATE).unwrap();
            let mut sealed = Vec::new();
            seal(LAW_STATE.name(), Key::Axis("a"), &unversioned, &mut sealed);
            laws.insert("a", sealed.as_slice()).unwrap();
            laws.insert("b", damaged.as_slice()).unwrap();
            drop(laws);
            txn.commit().unwrap();
        }
        stamp(&path, 5);

        let store = Store::open(dir.path()).unwrap();
        assert_eq!(store.schema().unwrap(), STORE_SCHEMA);
        let entries = store.each_axis().unwrap();
        let stored = entries[0].1.as_ref().unwrap();
        assert_eq!(stored.law, saved);
        Axis::restore(stored).unwrap();
        let err = entries[1].1.as_ref().expect_err("b stays damaged");
        assert!(err.to_string().contains("checksum"), "{err}");
        drop(store);
        let db = Database::open(&path).unwrap();
        let txn = db.begin_read().unwrap();
        let laws = txn.open_table(LAW_STATE).unwrap();
        assert_eq!(laws.get("b").unwrap().unwrap().value(), damaged.as_slice());
    }

    /// Schema 6 had no tasks: each axis gets its one task, each trial record task 0, and a
    /// trial record that fails its checksum is left as it was.
    #[test]
    fn the_upgrade_to_schema_7_gives_every_axis_one_task_and_every_trial_task_0() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join(DB_FILE);
        let mut axis = Axis::create(config("a", StopRule::default())).unwrap();
        let records: Vec<ilc_proto::TrialRecord> = (0..2)
            .map(|_| {
                let y = ilc_core::law::testing::circular_plant(&axis.current().u);
                let report = ilc_proto::TrialReport {
                    axis: "a".into(),
                    iteration: axis.current().iteration,
                    y,
                    y_clean: None,
                    drive: None,
                    task: None,
                };
                crate::axis::tests::learn(&mut axis, &report)
            })
            .collect();
        let live: crate::axis::AxisRecord = decode_value(&axis.stored().unwrap().record).unwrap();
        Store::open(dir.path())
            .unwrap()
            .commit(
                &[Write::Axis {
                    id: "a".into(),
                    stored: axis.stored().unwrap(),
                }],
                true,
            )
            .unwrap();
        {
            let db = Database::open(&path).unwrap();
            let txn = db.begin_write().unwrap();
            let mut sealed = Vec::new();
            let old = ilc_proto::codec::encode_value(&schema_v6::Record6 {
                config: live.config,
                current: live.current,
                stats: live.stats,
            })
            .unwrap();
            seal(AXES.name(), Key::Axis("a"), &old, &mut sealed);
            txn.open_table(AXES)
                .unwrap()
                .insert("a", sealed.as_slice())
                .unwrap();
            let mut trials = txn.open_table(TRIALS).unwrap();
            for r in &records {
                let old =
                    ilc_proto::codec::encode_value(&ilc_proto::v7::TrialRecord::from(*r)).unwrap();
                seal(
                    TRIALS.name(),
                    Key::Trial("a", 1, r.iteration),
                    &old,
                    &mut sealed,
                );
                if r.iteration == 2 {
                    *sealed.last_mut().unwrap() ^= 1;
                }
                trials
                    .insert(("a", 1, r.iteration), sealed.as_slice())
                    .unwrap();
            }
            drop(trials);
            txn.commit().unwrap();
        }
        let damaged = {
            let db = Database::open(&path).unwrap();
            let txn = db.begin_read().unwrap();
            let trials = txn.open_table(TRIALS).unwrap();
            let bytes = trials.get(("a", 1, 2)).unwrap().unwrap().value().to_vec();
            bytes
        };
        stamp(&path, 6);

        let store = Store::open(dir.path()).unwrap();
        assert_eq!(store.schema().unwrap(), STORE_SCHEMA);
        let restored = Axis::restore(store.each_axis().unwrap()[0].1.as_ref().unwrap()).unwrap();
        let status = restored.status();
        assert_eq!(status.task, ilc_proto::DEFAULT_TASK);
        assert_eq!(status.tasks.0.len(), 1);
        assert_eq!(status.tasks.0[0].trials, 2);
        assert_eq!(store.history("a", 1, 1, Some(1)).unwrap(), records[..1]);
        assert!(
            store.history("a", 1, 2, Some(2)).is_err(),
            "trial 2 stays damaged"
        );
        drop(store);
        let db = Database::open(&path).unwrap();
        let txn = db.begin_read().unwrap();
        let trials = txn.open_table(TRIALS).unwrap();
        assert_eq!(trials.get(("a", 1, 2)).unwrap().unwrap().value(), damaged);
    }

    #[test]
    fn a_store_without_a_version_whose_values_are_not_schema_0_is_refused_and_left_as_it_is() {
        // Schema 1 values with the meta table gone look like schema 0 but do not convert.
        // (tests/store_upgrade.rs upgrades a real schema-0 store.)
        let dir = tempfile::tempdir().unwrap();
        store_with_one_axis(dir.path());
        let path = dir.path().join(DB_FILE);
        {
            let db = Database::open(&path).unwrap();
            let txn = db.begin_write().unwrap();
            assert!(txn.delete_table(META).unwrap());
            txn.commit().unwrap();
            assert_eq!(stored_schema(&db, &path).unwrap(), Some(0));
        }
        let before = std::fs::read(&path).unwrap();
        let err = Store::open(dir.path()).err().expect("garbage was upgraded");
        assert!(
            matches!(&err, Error::Upgrade { what, .. } if what.contains("axis \"a\"")),
            "{err:?}"
        );
        assert!(
            err.to_string().contains(&path.display().to_string()),
            "{err}"
        );
        assert!(std::fs::read(&path).unwrap() == before, "the file changed");
    }
}
