//! Durable state in redb: per axis its record, its law's state, its per-trial history by run
//! with each trial's signals (`signals.rs`), a summary of each archived run, and which other
//! server was last seen serving it (`owners`, see [`crate::owners`]).
//!
//! Values arrive encoded (the axis task encodes them, with the wire codec's body encoding
//! [`ilc_proto::codec::encode_value`]); the store seals each with a checksum over its table,
//! key and bytes (`checksum.rs`) and checks it on every read, so a value changed in the file
//! is refused naming its table and key, never taken. Every change goes through
//! [`Store::commit`], one write transaction for a whole batch, so the trials of many axes
//! share one fsync (see [`crate::committer`]).
//!
//! A new store is made only where no file exists; an existing file is opened, never made
//! anew, and one that is empty, truncated or not a redb file is refused (`file.rs`). What is
//! stored carries a schema version, and older stores are upgraded on open (`migrate.rs`).
//! After a failed write (a full disk) the database is opened again before its next use, so the
//! store recovers by itself once the cause is gone.
//!
//! **Crash recovery.** redb commits in one phase by default: the new commit's header goes out
//! with its pages in one fsync, and on the next open after an unclean shutdown a commit whose
//! pages fail redb's own checksums is taken for a torn write and silently dropped, falling
//! back to the commit before it. A commit damaged *after* it was acknowledged (a flipped byte
//! in its pages, say) is then dropped the same way: the last acknowledged trial is lost
//! without a word. Durable commits here are therefore two-phase
//! (`WriteTransaction::set_two_phase_commit`): pages first, fsync, then the header, fsync
//! again. A primary commit that fails its checksums after that is damage, and redb refuses the
//! file instead of falling back. The cost is a second fsync per durable commit (one commit
//! carries every trial pending at that moment, see [`crate::committer`]). Every repair redb does on open
//! is logged ([`Recovery`]), a fall-back to the previous commit (of a file last written by
//! one-phase commits) at ERROR, and after any repair every record of every table is checked
//! before the server serves.

mod checksum;
mod file;
mod info;
mod migrate;
pub mod retention;
mod schema_v0;
mod schema_v1;
pub mod schema_v2;
pub mod schema_v3;
pub mod schema_v4;
pub mod schema_v6;
mod signals;

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, PoisonError, RwLock};

use ilc_proto::codec::decode_value;
use ilc_proto::{RunSummary, TrialRecord, MAX_HISTORY_RECORDS};
use redb::{
    Builder, Database, Durability, ReadableTable, RepairSession, TableDefinition, TableHandle,
};

pub use checksum::CHECKSUM_BYTES;
use checksum::{seal, unseal, Key};
pub use info::{AxisBytes, Info};
pub use migrate::STORE_SCHEMA;
pub use signals::{encode as encode_signals, TrialSignals};

use crate::axis::StoredAxis;
use crate::Error;

/// Axis id → encoded [`crate::axis::AxisRecord`].
const AXES: TableDefinition<&str, &[u8]> = TableDefinition::new("axes");
/// Axis id → the law's encoded state.
const LAW_STATE: TableDefinition<&str, &[u8]> = TableDefinition::new("law_state");
/// Axis id → the name of the other server last seen serving it (UTF-8).
const OWNERS: TableDefinition<&str, &[u8]> = TableDefinition::new("owners");

/// A table keyed by axis id, open for reading.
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

/// One stored item by its axis id: the item, or what is wrong with its record.
pub type Entry<T> = (String, Result<T, Error>);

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
    /// Remember `server` as the one serving `axis` (`Some`), or forget who did (`None`).
    Owner {
        axis: String,
        server: Option<String>,
    },
    /// Delete some of the axis's signals that its retention `rule` no longer keeps (see
    /// [`retention`]), now that it is at trial `latest` of `run` with `best` its best trial.
    Prune {
        axis: String,
        run: u64,
        latest: u64,
        best: Option<u64>,
        rule: retention::Retention,
    },
}

/// What redb did to the file on open, after an unclean shutdown (see the module docs).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Recovery {
    /// redb repaired the file: rebuilt its allocator state, checking every page's checksum.
    pub repaired: bool,
    /// The last commit failed its checksums and redb fell back to the one before it.
    pub fell_back: bool,
}

pub struct Store {
    path: PathBuf,
    /// `None` after a failed write until the next use opens the file again: after an I/O
    /// error redb refuses every later transaction ("Previous I/O error occurred").
    db: RwLock<Option<Database>>,
    recovery: Recovery,
    pruner: retention::Pruner,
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
        let (db, recovery) = if exists {
            let (db, recovery) = open_existing(&path)?;
            tracing::info!(path = %path.display(), "opened the state store");
            (db, recovery)
        } else {
            let db = file::create(&builder(&Arc::default()), &path)?;
            migrate::upgrade(&db, &path)?;
            tracing::info!(
                path = %path.display(),
                schema = STORE_SCHEMA,
                "no store file there: created a new state store"
            );
            (db, Recovery::default())
        };
        Ok(Store {
            path,
            db: RwLock::new(Some(db)),
            recovery,
            pruner: retention::Pruner::default(),
        })
    }

    /// The store file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// What redb's recovery did when this store was opened.
    pub fn recovery(&self) -> Recovery {
        self.recovery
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
    /// fsync (redb `Durability::None`); a durable commit is two-phase (module docs). After a
    /// failure of redb (a full disk, say) the next use of the store opens the file again, so
    /// a later commit can succeed.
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
        let mut pruned = Vec::new();
        if durable {
            txn.set_two_phase_commit(true);
        } else {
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
            let mut owners = txn
                .open_table(OWNERS)
                .map_err(failed(&self.path, "open the owners table"))?;
            let mut buf = Vec::new();
            for write in writes {
                match write {
                    Write::Prune {
                        axis,
                        run,
                        latest,
                        best,
                        rule,
                    } => {
                        let now = retention::RunNow {
                            run: *run,
                            latest: *latest,
                            best: *best,
                        };
                        let reached = self.pruner.prune(
                            rule,
                            &mut signals,
                            &trials,
                            axis,
                            now,
                            &self.path,
                        )?;
                        pruned.push(reached);
                    }
                    Write::Axis { id, stored } => {
                        seal(AXES.name(), Key::Axis(id), &stored.record, &mut buf);
                        axes.insert(id.as_str(), buf.as_slice())
                            .map_err(failed(&self.path, "write an axis record"))?;
                        seal(LAW_STATE.name(), Key::Axis(id), &stored.law, &mut buf);
                        laws.insert(id.as_str(), buf.as_slice())
                            .map_err(failed(&self.path, "write a law state"))?;
                    }
                    Write::Trial {
                        axis,
                        run,
                        iteration,
                        record,
                    } => {
                        let key = Key::Trial(axis, *run, *iteration);
                        seal(TRIALS.name(), key, record, &mut buf);
                        trials
                            .insert((axis.as_str(), *run, *iteration), buf.as_slice())
                            .map_err(failed(&self.path, "write a trial record"))?;
                    }
                    Write::Signals {
                        axis,
                        run,
                        iteration,
                        signals: value,
                    } => {
                        let key = Key::Trial(axis, *run, *iteration);
                        seal(SIGNALS.name(), key, value, &mut buf);
                        signals
                            .insert((axis.as_str(), *run, *iteration), buf.as_slice())
                            .map_err(failed(&self.path, "write a trial's signals"))?;
                    }
                    Write::ArchiveRun { axis, run, summary } => {
                        seal(RUNS.name(), Key::Run(axis, *run), summary, &mut buf);
                        runs.insert((axis.as_str(), *run), buf.as_slice())
                            .map_err(failed(&self.path, "write a run summary"))?;
                    }
                    Write::RemoveAxis { id } => {
                        axes.remove(id.as_str())
                            .map_err(failed(&self.path, "delete an axis record"))?;
                        laws.remove(id.as_str())
                            .map_err(failed(&self.path, "delete a law state"))?;
                    }
                    Write::Owner {
                        axis,
                        server: Some(server),
                    } => {
                        seal(OWNERS.name(), Key::Axis(axis), server.as_bytes(), &mut buf);
                        owners
                            .insert(axis.as_str(), buf.as_slice())
                            .map_err(failed(&self.path, "write an axis's owner"))?;
                    }
                    Write::Owner { axis, server: None } => {
                        owners
                            .remove(axis.as_str())
                            .map_err(failed(&self.path, "forget an axis's owner"))?;
                    }
                }
            }
        }
        txn.commit().map_err(failed(&self.path, "commit"))?;
        for reached in pruned {
            self.pruner.advance(reached);
        }
        for write in writes {
            if let Write::ArchiveRun { axis, .. } = write {
                self.pruner.restart(axis);
            }
        }
        Ok(())
    }

    /// Every stored axis, in id order; the first damaged one fails the call, naming it.
    pub fn axes(&self) -> Result<Vec<(String, StoredAxis)>, Error> {
        self.each_axis()?
            .into_iter()
            .map(|(id, stored)| stored.map(|s| (id, s)))
            .collect()
    }

    /// Every stored axis, in id order, each as stored or with the error that takes it out of
    /// service: a record or law state that fails its checksum, or one of the two missing.
    /// Only a table that cannot be read at all fails the whole call.
    pub fn each_axis(&self) -> Result<Vec<Entry<StoredAxis>>, Error> {
        self.with_db(|db| {
            let (axes, laws) = self.axis_tables(db)?;
            let mut ids = self.ids(&axes, "axes")?;
            ids.extend(self.ids(&laws, "law state")?);
            ids.sort();
            ids.dedup();
            Ok(ids
                .into_iter()
                .map(|id| {
                    let stored = self.stored_axis(&axes, &laws, &id).and_then(|stored| {
                        stored.ok_or_else(|| Error::Unexpected("listed, then gone".into()))
                    });
                    (id, stored)
                })
                .collect())
        })
    }

    /// The stored axis `id`, if there is one; an error if its record or law state is damaged.
    pub fn axis(&self, id: &str) -> Result<Option<StoredAxis>, Error> {
        self.with_db(|db| {
            let (axes, laws) = self.axis_tables(db)?;
            self.stored_axis(&axes, &laws, id)
        })
    }

    /// Every axis whose owner this server remembers, each with the server's name or what is
    /// wrong with the record.
    pub fn owners(&self) -> Result<Vec<Entry<String>>, Error> {
        self.with_db(|db| {
            let txn = db
                .begin_read()
                .map_err(failed(&self.path, "begin a read"))?;
            let table = txn
                .open_table(OWNERS)
                .map_err(failed(&self.path, "open the owners table"))?;
            let mut out = Vec::new();
            for entry in table
                .iter()
                .map_err(failed(&self.path, "read the owners table"))?
            {
                let (id, bytes) = entry.map_err(failed(&self.path, "read the owners table"))?;
                let id = id.value().to_string();
                let name = self
                    .payload(OWNERS.name(), Key::Axis(&id), bytes.value())
                    .and_then(|p| {
                        String::from_utf8(p.to_vec()).map_err(|_| {
                            self.damaged(OWNERS.name(), Key::Axis(&id), "is not UTF-8")
                        })
                    });
                out.push((id, name));
            }
            Ok(out)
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

    fn ids(&self, table: &AxisTable, what: &str) -> Result<Vec<String>, Error> {
        let read = format!("read the {what} table");
        table
            .iter()
            .map_err(failed(&self.path, read.clone()))?
            .map(|entry| {
                let (id, _) = entry.map_err(failed(&self.path, read.clone()))?;
                Ok(id.value().to_string())
            })
            .collect()
    }

    /// Axis `id`'s record with its law's state, both checked. One without the other is
    /// damage: a record is never written without its law's state, nor a state without its
    /// record.
    fn stored_axis(
        &self,
        axes: &AxisTable,
        laws: &AxisTable,
        id: &str,
    ) -> Result<Option<StoredAxis>, Error> {
        let record = axes
            .get(id)
            .map_err(failed(&self.path, "read the axes table"))?;
        let law = laws
            .get(id)
            .map_err(failed(&self.path, "read the law state table"))?;
        let key = Key::Axis(id);
        match (record, law) {
            (None, None) => Ok(None),
            (Some(_), None) => Err(self.damaged(LAW_STATE.name(), key, "is missing")),
            (None, Some(_)) => Err(self.damaged(AXES.name(), key, "is missing")),
            (Some(record), Some(law)) => Ok(Some(StoredAxis {
                record: self.payload(AXES.name(), key, record.value())?.to_vec(),
                law: self.payload(LAW_STATE.name(), key, law.value())?.to_vec(),
            })),
        }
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
                let key = Key::Trial(axis, run, iteration);
                out.push(self.decode(TRIALS.name(), key, bytes.value())?);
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
            let key = Key::Trial(axis, run, iteration);
            bytes
                .map(|b| self.decode(SIGNALS.name(), key, b.value()))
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
                let key = Key::Run(axis, key.value().1);
                out.push(self.decode(RUNS.name(), key, bytes.value())?);
            }
            Ok(out)
        })
    }

    /// Checks every value of every table: how many were checked, and the error of each that
    /// fails its checksum. Reads the whole file: run after redb repaired it.
    pub fn verify(&self) -> Result<(u64, Vec<Error>), Error> {
        self.with_db(|db| {
            let txn = db
                .begin_read()
                .map_err(failed(&self.path, "begin a read"))?;
            let mut checked = 0;
            let mut damaged = Vec::new();
            let mut check = |table: &str, key: Key<'_>, bytes: &[u8]| {
                checked += 1;
                if let Err(e) = self.payload(table, key, bytes) {
                    damaged.push(e);
                }
            };
            for def in [AXES, LAW_STATE, OWNERS] {
                let read = format!("read the {} table", def.name());
                let table = txn
                    .open_table(def)
                    .map_err(failed(&self.path, read.clone()))?;
                for entry in table.iter().map_err(failed(&self.path, read.clone()))? {
                    let (k, v) = entry.map_err(failed(&self.path, read.clone()))?;
                    check(def.name(), Key::Axis(k.value()), v.value());
                }
            }
            let runs = txn
                .open_table(RUNS)
                .map_err(failed(&self.path, "read the runs table"))?;
            for entry in runs
                .iter()
                .map_err(failed(&self.path, "read the runs table"))?
            {
                let (k, v) = entry.map_err(failed(&self.path, "read the runs table"))?;
                let (id, run) = k.value();
                check(RUNS.name(), Key::Run(id, run), v.value());
            }
            for def in [TRIALS, SIGNALS] {
                let read = format!("read the {} table", def.name());
                let table = txn
                    .open_table(def)
                    .map_err(failed(&self.path, read.clone()))?;
                for entry in table.iter().map_err(failed(&self.path, read.clone()))? {
                    let (k, v) = entry.map_err(failed(&self.path, read.clone()))?;
                    let (id, run, iteration) = k.value();
                    check(def.name(), Key::Trial(id, run, iteration), v.value());
                }
            }
            Ok((checked, damaged))
        })
    }

    /// The payload of a value of `table` under `key`, or the error naming the record.
    fn payload<'v>(&self, table: &str, key: Key<'_>, stored: &'v [u8]) -> Result<&'v [u8], Error> {
        unseal(table, key, stored).map_err(|problem| self.damaged(table, key, &problem))
    }

    fn damaged(&self, table: &str, key: Key<'_>, problem: &str) -> Error {
        Error::DamagedRecord {
            path: self.path.clone(),
            table: table.to_string(),
            key: key.to_string(),
            problem: problem.to_string(),
        }
    }

    fn decode<T: serde::de::DeserializeOwned>(
        &self,
        table: &str,
        key: Key<'_>,
        stored: &[u8],
    ) -> Result<T, Error> {
        decode_value(self.payload(table, key, stored)?)
            .map_err(|source| self.damaged(table, key, &format!("does not decode ({source})")))
    }

    /// Runs `f` on the open database, opening the file again first if a failed write closed
    /// it. Readers share the lock; the reopen takes it alone, so no transaction of the old
    /// database is alive when the new one opens. A panic of redb on a damaged page is an error
    /// naming the file, not a crash of the server.
    fn with_db<T>(&self, f: impl FnOnce(&Database) -> Result<T, Error>) -> Result<T, Error> {
        let guarded = |db: &Database| {
            catch_unwind(AssertUnwindSafe(|| f(db))).unwrap_or_else(|panic| {
                Err(Error::DamagedStore {
                    path: self.path.clone(),
                    problem: format!(
                        "made redb fail while reading it ({})",
                        file::panic_text(&panic)
                    ),
                })
            })
        };
        {
            let db = self.db.read().unwrap_or_else(PoisonError::into_inner);
            if let Some(db) = db.as_ref() {
                return guarded(db);
            }
        }
        let mut db = self.db.write().unwrap_or_else(PoisonError::into_inner);
        let db = match &mut *db {
            Some(db) => db,
            empty => {
                let (reopened, _) = open_existing(&self.path)?;
                tracing::info!(path = %self.path.display(), "state store opened again");
                empty.insert(reopened)
            }
        };
        guarded(db)
    }
}

impl Drop for Store {
    /// redb writes its allocator state on close and asserts on some damaged pages then too: a
    /// panic there is logged, not carried into whoever dropped the store.
    fn drop(&mut self) {
        let db = self
            .db
            .get_mut()
            .unwrap_or_else(PoisonError::into_inner)
            .take();
        if let Err(panic) = catch_unwind(AssertUnwindSafe(move || drop(db))) {
            tracing::error!(
                path = %self.path.display(),
                "redb failed closing the state store, which is damaged ({})",
                file::panic_text(&panic)
            );
        }
    }
}

/// The repair progress redb reports once it has found the last commit damaged and before it
/// falls back to the previous one (redb 2.6's `Database::do_repair`); a plain repair reports
/// 0.0, 0.6 and 0.9.
const FALL_BACK_PROGRESS: f64 = 0.3;

/// A builder whose repair callback notes what redb's recovery did into `seen`.
fn builder(seen: &Arc<Mutex<Recovery>>) -> Builder {
    let mut builder = Database::builder();
    builder.set_cache_size(CACHE_BYTES);
    let seen = seen.clone();
    builder.set_repair_callback(move |session: &mut RepairSession| {
        let mut seen = seen.lock().unwrap_or_else(PoisonError::into_inner);
        if !seen.repaired {
            tracing::warn!(
                "the state store was not closed cleanly: redb is checking every page and \
                 rebuilding its allocator state"
            );
        }
        seen.repaired = true;
        if session.progress() == FALL_BACK_PROGRESS {
            seen.fell_back = true;
        }
    });
    builder
}

/// Opens a store file that exists (checked first, never made anew), logs what redb's recovery
/// did, and brings it to [`STORE_SCHEMA`].
fn open_existing(path: &Path) -> Result<(Database, Recovery), Error> {
    let seen = Arc::new(Mutex::new(Recovery::default()));
    let db = file::open_existing(&builder(&seen), path)?;
    let recovery = *seen.lock().unwrap_or_else(PoisonError::into_inner);
    if recovery.fell_back {
        tracing::error!(
            path = %path.display(),
            "redb found the last commit of the state store damaged and fell back to the commit \
             before it: what was acknowledged in that last commit (a trial, say) is lost; the \
             plants' next reports show which"
        );
    } else if recovery.repaired {
        tracing::warn!(path = %path.display(), "redb repaired the state store: no commit lost");
    }
    // redb asserts on some damaged pages it meets only now, reading the tables.
    catch_unwind(AssertUnwindSafe(|| migrate::upgrade(&db, path))).unwrap_or_else(|panic| {
        Err(Error::DamagedStore {
            path: path.into(),
            problem: format!(
                "made redb fail while reading it ({})",
                file::panic_text(&panic)
            ),
        })
    })?;
    Ok((db, recovery))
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
            task: None,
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
