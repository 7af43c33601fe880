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
//! A change to a stored type (`AxisState`, `TrialRecord` or anything inside them) or to the
//! tables' layout bumps [`STORE_SCHEMA`] and adds the step that converts the old values.

use std::path::Path;

use redb::{Database, TableDefinition, TableHandle, WriteTransaction};

use super::{failed, AXES, HISTORY};
use crate::Error;

/// The schema this server writes.
///
/// 0. `axes`: axis id → `AxisState`, `history`: (axis id, iteration) → `TrialRecord`, values in
///    the wire codec's body encoding (ef185b1 and before; no `meta` table).
/// 1. Schema 0 plus the `meta` table.
pub const STORE_SCHEMA: u32 = 1;

pub(super) const META: TableDefinition<&str, u32> = TableDefinition::new("meta");
pub(super) const SCHEMA_KEY: &str = "schema";

/// One upgrade step: `STEPS[v]` takes a store from schema `v` to `v + 1`, inside the open
/// transaction. It converts values only; the version is written once, after the last step.
type Step = fn(&WriteTransaction, &Path) -> Result<(), Error>;

const STEPS: [Step; STORE_SCHEMA as usize] = [v0_to_v1];

/// Schema 0 → 1: the stored types did not change, schema 1 only adds the `meta` table.
fn v0_to_v1(_txn: &WriteTransaction, _path: &Path) -> Result<(), Error> {
    Ok(())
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
    let txn = db
        .begin_write()
        .map_err(failed(path, "begin the upgrade"))?;
    if let Some(from) = found {
        for step in &STEPS[from as usize..] {
            step(&txn, path)?;
        }
    }
    txn.open_table(AXES)
        .map_err(failed(path, "create the axes table"))?;
    txn.open_table(HISTORY)
        .map_err(failed(path, "create the history table"))?;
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
        let old = [AXES.name(), HISTORY.name()];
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
            .commit(&[Write::Axis(Box::new(axis.state().clone()))], true)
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
        assert_eq!(store.axes().unwrap(), vec![axis.state().clone()]);
    }

    #[test]
    fn a_store_without_a_version_is_schema_0_and_is_upgraded_keeping_its_data() {
        let dir = tempfile::tempdir().unwrap();
        let axis = store_with_one_axis(dir.path());
        let path = dir.path().join(DB_FILE);
        {
            let db = Database::open(&path).unwrap();
            let txn = db.begin_write().unwrap();
            assert!(txn.delete_table(META).unwrap());
            txn.commit().unwrap();
            assert_eq!(stored_schema(&db, &path).unwrap(), Some(0));
        }
        let store = Store::open(dir.path()).unwrap();
        assert_eq!(store.schema().unwrap(), STORE_SCHEMA);
        assert_eq!(store.axes().unwrap(), vec![axis.state().clone()]);
    }
}
