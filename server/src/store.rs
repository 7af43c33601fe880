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
        let db = Database::create(&path).map_err(|e| Error::File {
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
