//! `ilc-server store info` and `store compact`, offline: what the file holds per axis and
//! what retention would free of it, and giving the pages redb has freed back to the file
//! system (redb reuses them, but the file never shrinks by itself).

use std::collections::BTreeMap;

use ilc_proto::codec::decode_value;
use ilc_proto::TrialRecord;
use redb::{ReadableTable, TableHandle};

use super::checksum::{unseal, Key};
use super::retention::{Rules, RunNow};
use super::{failed, Store, AXES, SIGNALS, TRIALS};
use crate::axis::AxisRecord;
use crate::Error;

/// What one axis (or a removed axis's runs) holds in the store.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct AxisBytes {
    pub axis: String,
    pub trials: u64,
    pub trial_bytes: u64,
    pub signals: u64,
    pub signal_bytes: u64,
    /// The signals the retention rule does not keep, which pruning will delete.
    pub prunable: u64,
    pub prunable_bytes: u64,
}

/// The file's size and what each axis holds, in axis order.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Info {
    pub file_bytes: u64,
    pub axes: Vec<AxisBytes>,
}

impl Store {
    /// What the store holds per axis, and what each axis's rule would free.
    pub fn info(&self, rules: &Rules) -> Result<Info, Error> {
        let file_bytes = std::fs::metadata(&self.path)
            .map(|m| m.len())
            .map_err(|source| Error::StoreFile {
                path: self.path.clone(),
                what: "cannot read the store file's size",
                source,
            })?;
        let path = &self.path;
        let axes = self.with_db(|db| {
            let txn = db.begin_read().map_err(failed(path, "begin a read"))?;
            let records = txn
                .open_table(AXES)
                .map_err(failed(path, "open the axes table"))?;
            let trials = txn
                .open_table(TRIALS)
                .map_err(failed(path, "open the trials table"))?;
            let signals = txn
                .open_table(SIGNALS)
                .map_err(failed(path, "open the signals table"))?;
            let mut by_axis: BTreeMap<String, AxisBytes> = BTreeMap::new();
            let mut last_run: BTreeMap<String, u64> = BTreeMap::new();
            for entry in trials
                .iter()
                .map_err(failed(path, "read the trials table"))?
            {
                let (key, value) = entry.map_err(failed(path, "read the trials table"))?;
                let (axis, run, _) = key.value();
                let a = by_axis.entry(axis.to_string()).or_default();
                a.trials += 1;
                a.trial_bytes += value.value().len() as u64;
                let r = last_run.entry(axis.to_string()).or_default();
                *r = (*r).max(run);
            }
            // Where each axis is now; a removed axis's runs are all archived.
            let mut now: BTreeMap<String, RunNow> = BTreeMap::new();
            for entry in records
                .iter()
                .map_err(failed(path, "read the axes table"))?
            {
                let (key, value) = entry.map_err(failed(path, "read the axes table"))?;
                let id = key.value();
                let record = unseal(AXES.name(), Key::Axis(id), value.value())
                    .ok()
                    .and_then(|bytes| decode_value::<AxisRecord>(bytes).ok());
                if let Some(r) = record {
                    now.insert(
                        id.to_string(),
                        RunNow {
                            run: r.stats.run,
                            latest: r.current.iteration.saturating_sub(1),
                            best: r.stats.best_input.map(|b| b.iteration),
                        },
                    );
                }
            }
            for entry in signals
                .iter()
                .map_err(failed(path, "read the signals table"))?
            {
                let (key, value) = entry.map_err(failed(path, "read the signals table"))?;
                let (axis, run, iteration) = key.value();
                let bytes = value.value().len() as u64;
                let a = by_axis.entry(axis.to_string()).or_default();
                a.signals += 1;
                a.signal_bytes += bytes;
                let at = now.get(axis).copied().unwrap_or(RunNow {
                    run: last_run.get(axis).copied().unwrap_or(run) + 1,
                    latest: 0,
                    best: None,
                });
                let outcome = trials
                    .get((axis, run, iteration))
                    .map_err(failed(path, "read a trial record"))?
                    .and_then(|stored| {
                        let key = Key::Trial(axis, run, iteration);
                        let bytes = unseal(TRIALS.name(), key, stored.value()).ok()?;
                        decode_value::<TrialRecord>(bytes).ok()
                    })
                    .map(|r| r.outcome);
                if !rules.for_axis(axis).keeps(at, run, iteration, outcome) {
                    a.prunable += 1;
                    a.prunable_bytes += bytes;
                }
            }
            Ok(by_axis
                .into_iter()
                .map(|(axis, bytes)| AxisBytes { axis, ..bytes })
                .collect())
        })?;
        Ok(Info { file_bytes, axes })
    }

    /// Gives the pages redb has freed back to the file system; returns the file's size
    /// before and after. Run it while no server has the store open.
    pub fn compact(&self) -> Result<(u64, u64), Error> {
        let size = || {
            std::fs::metadata(&self.path)
                .map(|m| m.len())
                .map_err(|source| Error::StoreFile {
                    path: self.path.clone(),
                    what: "cannot read the store file's size",
                    source,
                })
        };
        let before = size()?;
        {
            let mut db = self.db.write().unwrap_or_else(|p| p.into_inner());
            let db = db
                .as_mut()
                .ok_or_else(|| Error::Storage("the store is closed".into()))?;
            // redb compacts only what durable commits have made final: one before it makes
            // the last relaxed ones so.
            let txn = db
                .begin_write()
                .map_err(failed(&self.path, "begin a write"))?;
            txn.commit().map_err(failed(&self.path, "commit"))?;
            db.compact()
                .map_err(failed(&self.path, "compact the file"))?;
        }
        Ok((before, size()?))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::axis::{Axis, Outcome};
    use crate::store::retention::Retention;
    use crate::store::{encode_signals, Write};
    use ilc_core::law::testing::circular_plant;
    use ilc_proto::codec::encode_value;
    use ilc_proto::{StopRule, TrialReport};

    /// The store's writes for `axis`'s next trial through the FIR test plant.
    fn next_trial(axis: &mut Axis, prune: Option<Retention>) -> Vec<Write> {
        let y = circular_plant(&axis.current().u);
        let report = TrialReport {
            axis: "x".into(),
            iteration: axis.current().iteration,
            y,
            y_clean: None,
            drive: None,
            task: None,
        };
        let Ok(Outcome::Accepted { record, .. }) = axis.handle_report(&report, 1) else {
            panic!("trial {} not accepted", report.iteration)
        };
        let mut writes = vec![
            Write::Trial {
                axis: "x".into(),
                run: 1,
                iteration: record.iteration,
                record: encode_value(&record).unwrap(),
            },
            Write::Signals {
                axis: "x".into(),
                run: 1,
                iteration: record.iteration,
                signals: encode_signals(axis.driven_input(), &report.y, None).unwrap(),
            },
            Write::Axis {
                id: "x".into(),
                stored: axis.stored().unwrap(),
            },
        ];
        if let Some(rule) = prune {
            writes.push(Write::Prune {
                axis: "x".into(),
                run: 1,
                latest: record.iteration,
                best: axis.best_trial(),
                rule,
            });
        }
        writes
    }

    /// Info counts what is there and what the rule would free; once pruning has freed it,
    /// compacting gives the space back.
    #[test]
    fn info_says_what_retention_frees_and_compact_gives_it_back() {
        let dir = tempfile::tempdir().unwrap();
        let rule = Retention {
            signals_last: 10,
            signals_every: 50,
            signals_every_for: 0,
            archived_runs: 1,
        };
        let mut axis = Axis::create(crate::axis::tests::config("x", StopRule::default())).unwrap();
        let store = Store::open(dir.path()).unwrap();
        for _ in 1..=400 {
            store.commit(&next_trial(&mut axis, None), false).unwrap();
        }
        let rules = Rules {
            default: rule,
            ..Rules::default()
        };
        let info = store.info(&rules).unwrap();
        let x = &info.axes[0];
        assert_eq!((x.axis.as_str(), x.trials, x.signals), ("x", 400, 400));
        // Kept: trial 1, every 50th, the last 10 and the best (when the guard tracks one).
        let kept = |latest: u64, best: Option<u64>| {
            (1..=latest)
                .filter(|&i| i == 1 || i % 50 == 0 || i + 10 > latest || Some(i) == best)
                .count() as u64
        };
        assert_eq!(kept(400, None), 1 + 8 + 9);
        assert_eq!(x.prunable, 400 - kept(400, axis.best_trial()));
        let each = x.signal_bytes / 400;
        assert_eq!(x.prunable_bytes, x.prunable * each);
        assert!(info.file_bytes > x.signal_bytes);
        drop(store);
        let store = Store::open(dir.path()).unwrap();
        for _ in 1..=10 {
            store
                .commit(&next_trial(&mut axis, Some(rule)), false)
                .unwrap();
        }
        let after = store.info(&rules).unwrap();
        assert_eq!(after.axes[0].prunable, 0, "pruning has caught up");
        assert_eq!(after.axes[0].signals, kept(410, axis.best_trial()));
        let (before, compacted) = store.compact().unwrap();
        assert!(
            compacted < before,
            "compacting took the file from {before} to {compacted} bytes"
        );
        assert_eq!(store.info(&rules).unwrap().axes, after.axes);
    }
}
