//! Durable state in redb: per axis its [`AxisState`] and its per-trial history.
//!
//! Values are encoded with the wire codec's body encoding ([`ilc_proto::codec::encode_value`]).
//! Every change goes through [`Store::commit`], one write transaction for a whole batch, so
//! the trials of many axes share one fsync (see [`crate::committer`]).
//!
//! A new store is made only where no file exists; an existing file is opened, never made
//! anew, and one that is empty, truncated or not a redb file is refused (`file.rs`). What is
//! stored carries a schema version, and older stores are upgraded on open (`migrate.rs`).
//! After a failed write (a full disk) the database is opened again before its next use, so the
//! store recovers by itself once the cause is gone.

mod file;
mod migrate;

use std::path::{Path, PathBuf};
use std::sync::{PoisonError, RwLock};

use ilc_proto::codec::{decode_value, encode_value};
use ilc_proto::{TrialRecord, MAX_HISTORY_RECORDS};
use redb::{Builder, Database, Durability, ReadableTable, TableDefinition};

pub use migrate::STORE_SCHEMA;

use crate::axis::AxisState;
use crate::Error;

const AXES: TableDefinition<&str, &[u8]> = TableDefinition::new("axes");
const HISTORY: TableDefinition<(&str, u64), &[u8]> = TableDefinition::new("history");

/// redb's page cache. Its default (1 GiB) would let the cache, not the axes, dominate the
/// server's memory; history is read rarely and states are written more than read.
const CACHE_BYTES: usize = 16 << 20;

/// File inside the state directory.
pub const DB_FILE: &str = "ilc-state.redb";

/// One change to the store.
#[derive(Debug, Clone)]
pub enum Write {
    /// Create or overwrite an axis's state.
    Axis(Box<AxisState>),
    /// Append one trial to an axis's history.
    Trial { axis: String, record: TrialRecord },
    /// Drop an axis's whole history (on reset).
    ClearHistory(String),
}

pub struct Store {
    path: PathBuf,
    /// `None` after a failed write until the next use opens the file again: after an I/O
    /// error redb refuses every later transaction ("Previous I/O error occurred").
    db: RwLock<Option<Database>>,
}

impl Store {
    /// Opens the store in `dir`, creating the directory if needed and the store if no file
    /// is there. An existing file that is not a usable store is refused and left untouched;
    /// one with an older schema is upgraded, one with a newer schema refused.
    pub fn open(dir: &Path) -> Result<Store, Error> {
        std::fs::create_dir_all(dir).map_err(|source| Error::StoreFile {
            path: dir.into(),
            what: "cannot create the state directory",
            source,
        })?;
        let path = dir.join(DB_FILE);
        let exists = path.try_exists().map_err(|source| Error::StoreFile {
            path: path.clone(),
            what: "cannot tell whether the store file exists",
            source,
        })?;
        let db = if exists {
            let db = open_existing(&path)?;
            tracing::info!(path = %path.display(), "opened the state store");
            db
        } else {
            let db = file::create(&builder(), &path)?;
            migrate::upgrade(&db, &path)?;
            tracing::info!(
                path = %path.display(),
                schema = STORE_SCHEMA,
                "no store file there: created a new state store"
            );
            db
        };
        Ok(Store {
            path,
            db: RwLock::new(Some(db)),
        })
    }

    /// The store file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The schema version stored in the file.
    pub fn schema(&self) -> Result<u32, Error> {
        self.with_db(|db| {
            migrate::stored_schema(db, &self.path)?.ok_or_else(|| Error::DamagedStore {
                path: self.path.clone(),
                problem: "has no tables".into(),
            })
        })
    }

    /// Applies `writes` in one transaction: all of them or none. `durable = false` skips the
    /// fsync (redb `Durability::None`). After a failure of redb (a full disk, say) the next
    /// use of the store opens the file again, so a later commit can succeed.
    pub fn commit(&self, writes: &[Write], durable: bool) -> Result<(), Error> {
        let result = self.with_db(|db| self.write(db, writes, durable));
        if let Err(e @ Error::Store { .. }) = &result {
            tracing::warn!(
                path = %self.path.display(),
                "closing the store after a failed write, to open it again before its next use: {e}"
            );
            // Dropping the database also releases its lock on the file.
            *self.db.write().unwrap_or_else(PoisonError::into_inner) = None;
        }
        result
    }

    fn write(&self, db: &Database, writes: &[Write], durable: bool) -> Result<(), Error> {
        let mut txn = db
            .begin_write()
            .map_err(failed(&self.path, "begin a write"))?;
        if !durable {
            txn.set_durability(Durability::None);
        }
        {
            let mut axes = txn
                .open_table(AXES)
                .map_err(failed(&self.path, "open the axes table"))?;
            let mut history = txn
                .open_table(HISTORY)
                .map_err(failed(&self.path, "open the history table"))?;
            for write in writes {
                match write {
                    Write::Axis(state) => {
                        let bytes = encode_value(state.as_ref())?;
                        axes.insert(state.config.id.as_str(), bytes.as_slice())
                            .map_err(failed(&self.path, "write an axis state"))?;
                    }
                    Write::Trial { axis, record } => {
                        let bytes = encode_value(record)?;
                        history
                            .insert((axis.as_str(), record.iteration), bytes.as_slice())
                            .map_err(failed(&self.path, "write a trial record"))?;
                    }
                    Write::ClearHistory(axis) => {
                        history
                            .retain_in((axis.as_str(), 0)..=(axis.as_str(), u64::MAX), |_, _| false)
                            .map_err(failed(&self.path, "clear a history"))?;
                    }
                }
            }
        }
        txn.commit().map_err(failed(&self.path, "commit"))
    }

    /// Every stored axis, in id order.
    pub fn axes(&self) -> Result<Vec<AxisState>, Error> {
        self.with_db(|db| {
            let txn = db
                .begin_read()
                .map_err(failed(&self.path, "begin a read"))?;
            let table = txn
                .open_table(AXES)
                .map_err(failed(&self.path, "open the axes table"))?;
            let mut out = Vec::new();
            for entry in table
                .iter()
                .map_err(failed(&self.path, "read the axes table"))?
            {
                let (id, bytes) = entry.map_err(failed(&self.path, "read the axes table"))?;
                let state: AxisState =
                    decode_value(bytes.value()).map_err(|source| Error::StoredValue {
                        path: self.path.clone(),
                        what: format!("stored state of axis {:?}", id.value()),
                        source,
                    })?;
                out.push(state);
            }
            Ok(out)
        })
    }

    /// Records of `axis` for iterations `from..=to`, at most [`MAX_HISTORY_RECORDS`].
    pub fn history(
        &self,
        axis: &str,
        from: u64,
        to: Option<u64>,
    ) -> Result<Vec<TrialRecord>, Error> {
        let to = to.unwrap_or(u64::MAX);
        if from > to {
            return Ok(Vec::new());
        }
        self.with_db(|db| {
            let txn = db
                .begin_read()
                .map_err(failed(&self.path, "begin a read"))?;
            let table = txn
                .open_table(HISTORY)
                .map_err(failed(&self.path, "open the history table"))?;
            let mut out = Vec::new();
            for entry in table
                .range((axis, from)..=(axis, to))
                .map_err(failed(&self.path, "read the history table"))?
                .take(MAX_HISTORY_RECORDS)
            {
                let (key, bytes) = entry.map_err(failed(&self.path, "read the history table"))?;
                let record = decode_value(bytes.value()).map_err(|source| Error::StoredValue {
                    path: self.path.clone(),
                    what: format!("stored trial {} of axis {axis:?}", key.value().1),
                    source,
                })?;
                out.push(record);
            }
            Ok(out)
        })
    }

    /// Runs `f` on the open database, opening the file again first if a failed write closed
    /// it. Readers share the lock; the reopen takes it alone, so no transaction of the old
    /// database is alive when the new one opens.
    fn with_db<T>(&self, f: impl FnOnce(&Database) -> Result<T, Error>) -> Result<T, Error> {
        {
            let db = self.db.read().unwrap_or_else(PoisonError::into_inner);
            if let Some(db) = db.as_ref() {
                return f(db);
            }
        }
        let mut db = self.db.write().unwrap_or_else(PoisonError::into_inner);
        let db = match &mut *db {
            Some(db) => db,
            empty => {
                let reopened = open_existing(&self.path)?;
                tracing::info!(path = %self.path.display(), "state store opened again");
                empty.insert(reopened)
            }
        };
        f(db)
    }
}

fn builder() -> Builder {
    let mut builder = Database::builder();
    builder.set_cache_size(CACHE_BYTES);
    builder
}

/// Opens a store file that exists (checked first, never made anew) and brings it to
/// [`STORE_SCHEMA`].
fn open_existing(path: &Path) -> Result<Database, Error> {
    let db = file::open_existing(&builder(), path)?;
    migrate::upgrade(&db, path)?;
    Ok(db)
}

/// Maps a redb failure to an error naming the file and what was being done.
fn failed<'a, E: Into<redb::Error>>(
    path: &'a Path,
    what: impl Into<String> + 'a,
) -> impl FnOnce(E) -> Error + 'a {
    move |e| Error::Store {
        path: path.into(),
        what: what.into(),
        source: Box::new(e.into()),
    }
}

#[cfg(test)]
mod tests {
    use ilc_proto::StopRule;

    use super::*;
    use crate::axis::tests::{config, learn};
    use crate::axis::Axis;
    use crate::law::testing::circular_plant;

    fn step(axis: &mut Axis) -> TrialRecord {
        let y = circular_plant(&axis.current().u);
        let report = ilc_proto::TrialReport {
            axis: axis.id().into(),
            iteration: axis.current().iteration,
            y,
            y_clean: None,
        };
        learn(axis, &report)
    }

    #[test]
    fn commit_then_reopen_gives_identical_state_and_history() {
        let dir = tempfile::tempdir().unwrap();
        let mut axis = Axis::create(config("a", StopRule::default())).unwrap();
        let mut records = Vec::new();
        {
            let store = Store::open(dir.path()).unwrap();
            store
                .commit(&[Write::Axis(Box::new(axis.state().clone()))], true)
                .unwrap();
            for _ in 0..4 {
                let record = step(&mut axis);
                records.push(record);
                let writes = [
                    Write::Trial {
                        axis: "a".into(),
                        record,
                    },
                    Write::Axis(Box::new(axis.state().clone())),
                ];
                store.commit(&writes, true).unwrap();
            }
        }
        let store = Store::open(dir.path()).unwrap();
        assert_eq!(store.axes().unwrap(), vec![axis.state().clone()]);
        assert_eq!(store.history("a", 1, None).unwrap(), records);
        assert_eq!(store.history("a", 2, Some(3)).unwrap(), records[1..3]);
        assert!(store.history("a", 3, Some(2)).unwrap().is_empty());
        assert!(store.history("b", 1, None).unwrap().is_empty());
    }

    #[test]
    fn one_commit_stores_many_axes_and_clear_history_touches_one() {
        let dir = tempfile::tempdir().unwrap();
        let store = Store::open(dir.path()).unwrap();
        let mut axes: Vec<Axis> = (0..16)
            .map(|i| Axis::create(config(&format!("ax{i:02}"), StopRule::default())).unwrap())
            .collect();
        let mut writes = Vec::new();
        for axis in &mut axes {
            let record = step(axis);
            writes.push(Write::Trial {
                axis: axis.id().into(),
                record,
            });
            writes.push(Write::Axis(Box::new(axis.state().clone())));
        }
        store.commit(&writes, false).unwrap();
        let stored = store.axes().unwrap();
        assert_eq!(stored.len(), 16);
        for (s, a) in stored.iter().zip(&axes) {
            assert_eq!(s, a.state());
            assert_eq!(store.history(a.id(), 1, None).unwrap().len(), 1);
        }
        store
            .commit(&[Write::ClearHistory("ax03".into())], true)
            .unwrap();
        assert!(store.history("ax03", 1, None).unwrap().is_empty());
        assert_eq!(store.history("ax04", 1, None).unwrap().len(), 1);
        assert_eq!(store.history("ax02", 1, None).unwrap().len(), 1);
    }

    #[test]
    fn a_state_larger_than_one_message_round_trips() {
        let dir = tempfile::tempdir().unwrap();
        let store = Store::open(dir.path()).unwrap();
        let mut state = Axis::create(config("a", StopRule::default()))
            .unwrap()
            .state()
            .clone();
        state.current.u = vec![0.25; ilc_proto::MAX_MESSAGE_BYTES / 8 + 1];
        store
            .commit(&[Write::Axis(Box::new(state.clone()))], true)
            .unwrap();
        assert_eq!(store.axes().unwrap(), vec![state]);
    }
}
