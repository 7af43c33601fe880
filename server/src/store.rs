//! Durable state in redb: per axis its record, its law's state and its per-trial history.
//!
//! Values arrive encoded (the axis task encodes them, with the wire codec's body encoding
//! [`ilc_proto::codec::encode_value`]), so a commit copies nothing.
//! Every change goes through [`Store::commit`], one write transaction for a whole batch, so
//! the trials of many axes share one fsync (see [`crate::committer`]).

use std::path::Path;

use ilc_proto::codec::decode_value;
use ilc_proto::{TrialRecord, MAX_HISTORY_RECORDS};
use redb::{Database, Durability, ReadableTable, TableDefinition};

use crate::axis::StoredAxis;
use crate::Error;

/// Axis id → encoded [`crate::axis::AxisRecord`].
const AXES: TableDefinition<&str, &[u8]> = TableDefinition::new("axes");
/// Axis id → the law's encoded state.
const LAW_STATE: TableDefinition<&str, &[u8]> = TableDefinition::new("law_state");
const HISTORY: TableDefinition<(&str, u64), &[u8]> = TableDefinition::new("history");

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
    /// Append one trial, an encoded [`TrialRecord`], to an axis's history.
    Trial {
        axis: String,
        iteration: u64,
        record: Vec<u8>,
    },
    /// Drop an axis's whole history (on reset).
    ClearHistory(String),
}

pub struct Store {
    db: Database,
}

impl Store {
    /// Opens (or creates) the database in `dir`, creating the directory if needed.
    pub fn open(dir: &Path) -> Result<Store, Error> {
        let file_err = |message: String| Error::File {
            path: dir.display().to_string(),
            message,
        };
        std::fs::create_dir_all(dir).map_err(|e| file_err(e.to_string()))?;
        let path = dir.join(DB_FILE);
        let db = Database::builder()
            .set_cache_size(CACHE_BYTES)
            .create(&path)
            .map_err(|e| Error::File {
                path: path.display().to_string(),
                message: e.to_string(),
            })?;
        let txn = db.begin_write().map_err(Error::storage)?;
        txn.open_table(AXES).map_err(Error::storage)?;
        txn.open_table(LAW_STATE).map_err(Error::storage)?;
        txn.open_table(HISTORY).map_err(Error::storage)?;
        txn.commit().map_err(Error::storage)?;
        Ok(Store { db })
    }

    /// Applies `writes` in one transaction: all of them or none. `durable = false` skips the
    /// fsync (redb `Durability::None`).
    pub fn commit(&self, writes: &[Write], durable: bool) -> Result<(), Error> {
        let mut txn = self.db.begin_write().map_err(Error::storage)?;
        if !durable {
            txn.set_durability(Durability::None);
        }
        {
            let mut axes = txn.open_table(AXES).map_err(Error::storage)?;
            let mut laws = txn.open_table(LAW_STATE).map_err(Error::storage)?;
            let mut history = txn.open_table(HISTORY).map_err(Error::storage)?;
            for write in writes {
                match write {
                    Write::Axis { id, stored } => {
                        axes.insert(id.as_str(), stored.record.as_slice())
                            .map_err(Error::storage)?;
                        laws.insert(id.as_str(), stored.law.as_slice())
                            .map_err(Error::storage)?;
                    }
                    Write::Trial {
                        axis,
                        iteration,
                        record,
                    } => {
                        history
                            .insert((axis.as_str(), *iteration), record.as_slice())
                            .map_err(Error::storage)?;
                    }
                    Write::ClearHistory(axis) => {
                        history
                            .retain_in((axis.as_str(), 0)..=(axis.as_str(), u64::MAX), |_, _| false)
                            .map_err(Error::storage)?;
                    }
                }
            }
        }
        txn.commit().map_err(Error::storage)
    }

    /// Every stored axis, in id order.
    pub fn axes(&self) -> Result<Vec<(String, StoredAxis)>, Error> {
        let txn = self.db.begin_read().map_err(Error::storage)?;
        let axes = txn.open_table(AXES).map_err(Error::storage)?;
        let laws = txn.open_table(LAW_STATE).map_err(Error::storage)?;
        let mut out = Vec::new();
        for entry in axes.iter().map_err(Error::storage)? {
            let (id, record) = entry.map_err(Error::storage)?;
            let id = id.value().to_string();
            let law = laws
                .get(id.as_str())
                .map_err(Error::storage)?
                .ok_or_else(|| Error::Storage(format!("axis {id:?} has no stored law state")))?;
            let stored = StoredAxis {
                record: record.value().to_vec(),
                law: law.value().to_vec(),
            };
            out.push((id, stored));
        }
        Ok(out)
    }

    /// The stored axis `id`, if there is one.
    pub fn axis(&self, id: &str) -> Result<Option<StoredAxis>, Error> {
        let txn = self.db.begin_read().map_err(Error::storage)?;
        let axes = txn.open_table(AXES).map_err(Error::storage)?;
        let laws = txn.open_table(LAW_STATE).map_err(Error::storage)?;
        let (Some(record), Some(law)) = (
            axes.get(id).map_err(Error::storage)?,
            laws.get(id).map_err(Error::storage)?,
        ) else {
            return Ok(None);
        };
        Ok(Some(StoredAxis {
            record: record.value().to_vec(),
            law: law.value().to_vec(),
        }))
    }

    /// Records of `axis` for iterations `from..=to`, at most [`MAX_HISTORY_RECORDS`].
    pub fn history(
        &self,
        axis: &str,
        from: u64,
        to: Option<u64>,
    ) -> Result<Vec<TrialRecord>, Error> {
        let txn = self.db.begin_read().map_err(Error::storage)?;
        let table = txn.open_table(HISTORY).map_err(Error::storage)?;
        let to = to.unwrap_or(u64::MAX);
        let mut out = Vec::new();
        if from > to {
            return Ok(out);
        }
        for entry in table
            .range((axis, from)..=(axis, to))
            .map_err(Error::storage)?
            .take(MAX_HISTORY_RECORDS)
        {
            let (_, bytes) = entry.map_err(Error::storage)?;
            out.push(decode_value(bytes.value())?);
        }
        Ok(out)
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
            writes.push(trial_write(axis, &record));
            writes.push(axis_write(axis));
        }
        store.commit(&writes, false).unwrap();
        let stored = store.axes().unwrap();
        assert_eq!(stored.len(), 16);
        for ((id, s), a) in stored.iter().zip(&axes) {
            assert_eq!((id.as_str(), s), (a.id(), &a.stored().unwrap()));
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
