//! Durable state in redb: per axis its record, its law's state, its per-trial history by run
//! with each trial's signals (`signals.rs`), and a summary of each archived run.
//!
//! Values arrive encoded (the axis task encodes them, with the wire codec's body encoding
//! [`ilc_proto::codec::encode_value`]), so a commit copies nothing.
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
mod schema_v0;
mod schema_v1;
pub mod schema_v2;
mod signals;

use std::path::{Path, PathBuf};
use std::sync::{PoisonError, RwLock};

use ilc_proto::codec::decode_value;
use ilc_proto::{RunSummary, TrialRecord, MAX_HISTORY_RECORDS};
use redb::{Builder, Database, Durability, ReadableTable, TableDefinition};

pub use migrate::STORE_SCHEMA;
pub use signals::{encode as encode_signals, TrialSignals};

use crate::axis::StoredAxis;
use crate::Error;

/// Axis id → encoded [`crate::axis::AxisRecord`].
const AXES: TableDefinition<&str, &[u8]> = TableDefinition::new("axes");
/// Axis id → the law's encoded state.
const LAW_STATE: TableDefinition<&str, &[u8]> = TableDefinition::new("law_state");

/// Either of the two tables above, open for reading.
type AxisTable = redb::ReadOnlyTable<&'static str, &'static [u8]>;
/// (axis id, run, iteration) → encoded [`TrialRecord`]. A reset starts a new run; the old
/// run's trials stay.
const TRIALS: TableDefinition<(&str, u64, u64), &[u8]> = TableDefinition::new("trials");
/// (axis id, run) → encoded [`RunSummary`] of an archived run.
const RUNS: TableDefinition<(&str, u64), &[u8]> = TableDefinition::new("runs");
/// (axis id, run, iteration) → encoded [`TrialSignals`] of that trial, written with its record.
const SIGNALS: TableDefinition<(&str, u64, u64), &[u8]> = TableDefinition::new("signals");

/// redb's page cache. Its default (1 GiB) would let the cache, not the axes, dominate the
/// server's memory; history is read rarely and states are written more than read.
const CACHE_BYTES: usize = 16 << 20;

/// File inside the state directory.
pub const DB_FILE: &str = "ilc-state.redb";

/// One change to the store.
#[derive(Debug, Clone)]
pub enum Write {
    /// Create or overwrite an axis: its record and its law's state.
    Axis { id: String, stored: StoredAxis },
    /// Append one trial, an encoded [`TrialRecord`], to a run of an axis's history.
    Trial {
        axis: String,
        run: u64,
        iteration: u64,
        record: Vec<u8>,
    },
    /// The signals of one trial, encoded by [`encode_signals`]; written in the same commit as
    /// the trial's record.
    Signals {
        axis: String,
        run: u64,
        iteration: u64,
        signals: Vec<u8>,
    },
    /// Archive a run (on reset): its trials stay, under its number, beside this encoded
    /// [`RunSummary`].
    ArchiveRun {
        axis: String,
        run: u64,
        summary: Vec<u8>,
    },
    /// Delete an axis's record and law state (`axis remove`); its runs' trials, signals and
    /// summaries stay.
    RemoveAxis { id: String },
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
            let mut laws = txn
                .open_table(LAW_STATE)
                .map_err(failed(&self.path, "open the law state table"))?;
            let mut trials = txn
                .open_table(TRIALS)
                .map_err(failed(&self.path, "open the trials table"))?;
            let mut runs = txn
                .open_table(RUNS)
                .map_err(failed(&self.path, "open the runs table"))?;
            let mut signals = txn
                .open_table(SIGNALS)
                .map_err(failed(&self.path, "open the signals table"))?;
            for write in writes {
                match write {
                    Write::Axis { id, stored } => {
                        axes.insert(id.as_str(), stored.record.as_slice())
                            .map_err(failed(&self.path, "write an axis record"))?;
                        laws.insert(id.as_str(), stored.law.as_slice())
                            .map_err(failed(&self.path, "write a law state"))?;
                    }
                    Write::Trial {
                        axis,
                        run,
                        iteration,
                        record,
                    } => {
                        trials
                            .insert((axis.as_str(), *run, *iteration), record.as_slice())
                            .map_err(failed(&self.path, "write a trial record"))?;
                    }
                    Write::Signals {
                        axis,
                        run,
                        iteration,
                        signals: value,
                    } => {
                        signals
                            .insert((axis.as_str(), *run, *iteration), value.as_slice())
                            .map_err(failed(&self.path, "write a trial's signals"))?;
                    }
                    Write::ArchiveRun { axis, run, summary } => {
                        runs.insert((axis.as_str(), *run), summary.as_slice())
                            .map_err(failed(&self.path, "write a run summary"))?;
                    }
                    Write::RemoveAxis { id } => {
                        axes.remove(id.as_str())
                            .map_err(failed(&self.path, "delete an axis record"))?;
                        laws.remove(id.as_str())
                            .map_err(failed(&self.path, "delete a law state"))?;
                    }
                }
            }
        }
        txn.commit().map_err(failed(&self.path, "commit"))
    }

    /// Every stored axis, in id order.
    pub fn axes(&self) -> Result<Vec<(String, StoredAxis)>, Error> {
        self.with_db(|db| {
            let (axes, laws) = self.axis_tables(db)?;
            let mut out = Vec::new();
            for entry in axes
                .iter()
                .map_err(failed(&self.path, "read the axes table"))?
            {
                let (id, record) = entry.map_err(failed(&self.path, "read the axes table"))?;
                let id = id.value().to_string();
                let stored = self.with_law(&laws, &id, record.value())?;
                out.push((id, stored));
            }
            Ok(out)
        })
    }

    /// The stored axis `id`, if there is one.
    pub fn axis(&self, id: &str) -> Result<Option<StoredAxis>, Error> {
        self.with_db(|db| {
            let (axes, laws) = self.axis_tables(db)?;
            let record = axes
                .get(id)
                .map_err(failed(&self.path, "read the axes table"))?;
            record
                .map(|record| self.with_law(&laws, id, record.value()))
                .transpose()
        })
    }

    /// The axes and law state tables, read in one transaction.
    fn axis_tables(&self, db: &Database) -> Result<(AxisTable, AxisTable), Error> {
        let txn = db
            .begin_read()
            .map_err(failed(&self.path, "begin a read"))?;
        let axes = txn
            .open_table(AXES)
            .map_err(failed(&self.path, "open the axes table"))?;
        let laws = txn
            .open_table(LAW_STATE)
            .map_err(failed(&self.path, "open the law state table"))?;
        Ok((axes, laws))
    }

    /// Axis `id`'s record with its law's state; an axis without one is a damaged store.
    fn with_law(&self, laws: &AxisTable, id: &str, record: &[u8]) -> Result<StoredAxis, Error> {
        let law = laws
            .get(id)
            .map_err(failed(&self.path, "read the law state table"))?
            .ok_or_else(|| Error::DamagedStore {
                path: self.path.clone(),
                problem: format!("has axis {id:?} without its law state"),
            })?;
        Ok(StoredAxis {
            record: record.to_vec(),
            law: law.value().to_vec(),
        })
    }

    /// Records of run `run` of `axis` for iterations `from..=to`, at most
    /// [`MAX_HISTORY_RECORDS`].
    pub fn history(
        &self,
        axis: &str,
        run: u64,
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
                .open_table(TRIALS)
                .map_err(failed(&self.path, "open the trials table"))?;
            let mut out = Vec::new();
            for entry in table
                .range((axis, run, from)..=(axis, run, to))
                .map_err(failed(&self.path, "read the trials table"))?
                .take(MAX_HISTORY_RECORDS)
            {
                let (key, bytes) = entry.map_err(failed(&self.path, "read the trials table"))?;
                let (_, run, iteration) = key.value();
                out.push(self.decode(
                    bytes.value(),
                    format!("stored trial {iteration} of run {run} of axis {axis:?}"),
                )?);
            }
            Ok(out)
        })
    }

    /// The signals of trial `iteration` of run `run` of `axis`, if they were stored.
    pub fn signals(
        &self,
        axis: &str,
        run: u64,
        iteration: u64,
    ) -> Result<Option<TrialSignals>, Error> {
        self.with_db(|db| {
            let txn = db
                .begin_read()
                .map_err(failed(&self.path, "begin a read"))?;
            let table = txn
                .open_table(SIGNALS)
                .map_err(failed(&self.path, "open the signals table"))?;
            let bytes = table
                .get((axis, run, iteration))
                .map_err(failed(&self.path, "read the signals table"))?;
            bytes
                .map(|b| {
                    let what =
                        format!("signals of trial {iteration} of run {run} of axis {axis:?}");
                    self.decode(b.value(), what)
                })
                .transpose()
        })
    }

    /// The archived runs of `axis`, in order.
    pub fn runs(&self, axis: &str) -> Result<Vec<RunSummary>, Error> {
        self.with_db(|db| {
            let txn = db
                .begin_read()
                .map_err(failed(&self.path, "begin a read"))?;
            let table = txn
                .open_table(RUNS)
                .map_err(failed(&self.path, "open the runs table"))?;
            let mut out = Vec::new();
            for entry in table
                .range((axis, 0)..=(axis, u64::MAX))
                .map_err(failed(&self.path, "read the runs table"))?
            {
                let (key, bytes) = entry.map_err(failed(&self.path, "read the runs table"))?;
                let what = format!("run {} of axis {axis:?}", key.value().1);
                out.push(self.decode(bytes.value(), what)?);
            }
            Ok(out)
        })
    }

    fn decode<T: serde::de::DeserializeOwned>(
        &self,
        bytes: &[u8],
        what: String,
    ) -> Result<T, Error> {
        decode_value(bytes).map_err(|source| Error::StoredValue {
            path: self.path.clone(),
            what,
            source,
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
    use ilc_core::law::testing::circular_plant;
    use ilc_proto::codec::encode_value;
    use ilc_proto::StopRule;

    use super::*;
    use crate::axis::tests::{config, learn};
    use crate::axis::Axis;

    fn step(axis: &mut Axis) -> TrialRecord {
        let y = circular_plant(&axis.current().u);
        let report = ilc_proto::TrialReport {
            axis: axis.id().into(),
            iteration: axis.current().iteration,
            y,
            y_clean: None,
            drive: None,
        };
        learn(axis, &report)
    }

    fn axis_write(axis: &Axis) -> Write {
        Write::Axis {
            id: axis.id().into(),
            stored: axis.stored().unwrap(),
        }
    }

    fn trial_write(axis: &Axis, record: &TrialRecord) -> Write {
        Write::Trial {
            axis: axis.id().into(),
            run: axis.run(),
            iteration: record.iteration,
            record: encode_value(record).unwrap(),
        }
    }

    #[test]
    fn commit_then_reopen_gives_identical_state_and_history() {
        let dir = tempfile::tempdir().unwrap();
        let mut axis = Axis::create(config("a", StopRule::default())).unwrap();
        let mut records = Vec::new();
        {
            let store = Store::open(dir.path()).unwrap();
            store.commit(&[axis_write(&axis)], true).unwrap();
            for _ in 0..4 {
                let record = step(&mut axis);
                records.push(record);
                store
                    .commit(&[trial_write(&axis, &record), axis_write(&axis)], true)
                    .unwrap();
            }
        }
        let store = Store::open(dir.path()).unwrap();
        let stored = axis.stored().unwrap();
        assert_eq!(
            store.axes().unwrap(),
            vec![("a".to_string(), stored.clone())]
        );
        assert_eq!(store.axis("a").unwrap(), Some(stored));
        assert_eq!(store.axis("b").unwrap(), None);
        assert_eq!(store.history("a", 1, 1, None).unwrap(), records);
        assert_eq!(store.history("a", 1, 2, Some(3)).unwrap(), records[1..3]);
        assert!(store.history("a", 1, 3, Some(2)).unwrap().is_empty());
        assert!(store.history("a", 2, 1, None).unwrap().is_empty());
        assert!(store.history("b", 1, 1, None).unwrap().is_empty());
    }

    #[test]
    fn one_commit_stores_many_axes_and_a_new_run_touches_one() {
        let dir = tempfile::tempdir().unwrap();
        let store = Store::open(dir.path()).unwrap();
        let mut axes: Vec<Axis> = (0..16)
            .map(|i| Axis::create(config(&format!("ax{i:02}"), StopRule::default())).unwrap())
            .collect();
        let mut writes = Vec::new();
        for axis in &mut axes {
            let record = step(axis);
            writes.push(trial_write(axis, &record));
            writes.push(axis_write(axis));
        }
        store.commit(&writes, false).unwrap();
        let stored = store.axes().unwrap();
        assert_eq!(stored.len(), 16);
        for ((id, s), a) in stored.iter().zip(&axes) {
            assert_eq!((id.as_str(), s), (a.id(), &a.stored().unwrap()));
            assert_eq!(store.history(a.id(), 1, 1, None).unwrap().len(), 1);
        }
        let summary = axes[3].run_summary(Some(99));
        let mut fresh = axes[3].reset_state().unwrap();
        let record = step(&mut fresh);
        store
            .commit(
                &[
                    Write::ArchiveRun {
                        axis: "ax03".into(),
                        run: 1,
                        summary: encode_value(&summary).unwrap(),
                    },
                    trial_write(&fresh, &record),
                    axis_write(&fresh),
                ],
                true,
            )
            .unwrap();
        assert_eq!(store.runs("ax03").unwrap(), vec![summary]);
        assert!(store.runs("ax04").unwrap().is_empty());
        // The old run's trial is still there beside the new run's.
        assert_eq!(store.history("ax03", 1, 1, None).unwrap().len(), 1);
        assert_eq!(store.history("ax03", 2, 1, None).unwrap(), vec![record]);
        assert_eq!(store.history("ax04", 2, 1, None).unwrap().len(), 0);
    }

    #[test]
    fn signals_are_stored_beside_their_trial_in_one_commit_and_kept_by_run() {
        let dir = tempfile::tempdir().unwrap();
        let store = Store::open(dir.path()).unwrap();
        let mut axis = Axis::create(config("a", StopRule::default())).unwrap();
        let u1 = axis.current().u.clone();
        let y = circular_plant(&u1);
        let drive = ilc_proto::DriveReport {
            status: 3,
            ..ilc_proto::DriveReport::default()
        };
        let record = step(&mut axis);
        let writes = [
            trial_write(&axis, &record),
            Write::Signals {
                axis: "a".into(),
                run: 1,
                iteration: 1,
                signals: encode_signals(&u1, &y, Some(&drive)).unwrap(),
            },
            axis_write(&axis),
        ];
        store.commit(&writes, true).unwrap();
        let expected = TrialSignals {
            u: u1,
            y,
            drive: Some(drive),
        };
        assert_eq!(store.signals("a", 1, 1).unwrap(), Some(expected.clone()));
        assert_eq!(store.signals("a", 1, 2).unwrap(), None);
        assert_eq!(store.signals("a", 2, 1).unwrap(), None);
        assert_eq!(store.signals("b", 1, 1).unwrap(), None);
        drop(store);
        let store = Store::open(dir.path()).unwrap();
        assert_eq!(store.signals("a", 1, 1).unwrap(), Some(expected));
    }

    #[test]
    fn a_state_larger_than_one_message_round_trips() {
        let dir = tempfile::tempdir().unwrap();
        let store = Store::open(dir.path()).unwrap();
        let axis = Axis::create(config("a", StopRule::default())).unwrap();
        let mut stored = axis.stored().unwrap();
        stored.law = vec![7; ilc_proto::MAX_MESSAGE_BYTES + 1];
        let write = Write::Axis {
            id: "a".into(),
            stored: stored.clone(),
        };
        store.commit(&[write], true).unwrap();
        assert_eq!(store.axis("a").unwrap(), Some(stored));
    }
}
