//! Durable state in redb: per axis its [`AxisState`] and its per-trial history.
//!
//! Values are encoded with the wire codec's body encoding ([`ilc_proto::codec::encode_value`]).
//! Every change goes through [`Store::commit`], one write transaction for a whole batch, so
//! the trials of many axes share one fsync (see [`crate::committer`]).

use std::path::Path;

use ilc_proto::codec::{decode_value, encode_value};
use ilc_proto::{TrialRecord, MAX_HISTORY_RECORDS};
use redb::{Database, Durability, ReadableTable, TableDefinition};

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
            let mut history = txn.open_table(HISTORY).map_err(Error::storage)?;
            for write in writes {
                match write {
                    Write::Axis(state) => {
                        let bytes = encode_value(state.as_ref())?;
                        axes.insert(state.config.id.as_str(), bytes.as_slice())
                            .map_err(Error::storage)?;
                    }
                    Write::Trial { axis, record } => {
                        let bytes = encode_value(record)?;
                        history
                            .insert((axis.as_str(), record.iteration), bytes.as_slice())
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
    pub fn axes(&self) -> Result<Vec<AxisState>, Error> {
        let txn = self.db.begin_read().map_err(Error::storage)?;
        let table = txn.open_table(AXES).map_err(Error::storage)?;
        let mut out = Vec::new();
        for entry in table.iter().map_err(Error::storage)? {
            let (id, bytes) = entry.map_err(Error::storage)?;
            let state: AxisState = decode_value(bytes.value()).map_err(|e| {
                Error::Storage(format!("stored state of axis {:?}: {e}", id.value()))
            })?;
            out.push(state);
        }
        Ok(out)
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
