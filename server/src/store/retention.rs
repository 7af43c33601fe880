//! Which trials' signals the store keeps, so that its file stops growing.
//!
//! A trial's record (its E_rms, gain, clamp, outcome, hash of y) is a hundred bytes and is
//! kept for ever: history, `runs` and the conflict check read it. Its signals (u, y and the
//! drive's report, 16·N bytes: 32 KB at N = 2000) are what fills a disk, so only these are
//! pruned. Of the run in progress the store keeps the signals of
//!
//! - the last `signals_last` trials, and every `signals_every`-th of the last
//!   `signals_every_for` (0: of all);
//! - trial 1, the best trial (the rollback's target), and every trial that was not simply
//!   learned: held, tripped, failed or restarted (what an engineer looks at after a fault).
//!
//! An archived run keeps what it had when it was archived while it is among the newest
//! `archived_runs` archived runs; the signals of older runs go, their history stays.
//!
//! At most `2 + signals_last + signals_every_for/signals_every + faults` trials of a run keep
//! their signals, however long it runs: with the defaults some 2000 of them, 66 MB at
//! N = 2000. The records stay (about 120 bytes a trial, 10 MB a day at one trial a second).
//!
//! Pruning is incremental ([`Pruner`]): each trial's commit examines at most [`BUDGET`] signals
//! of its axis, in key order from where the last one stopped, and deletes those the rule no
//! longer keeps, in the same transaction. One trial enters the prunable range per commit, so
//! the pruner keeps pace and works off a backlog (a store written before retention, or a run
//! that has just fallen out of `archived_runs`) at `BUDGET − 1` a commit. redb reuses the
//! freed pages, so the file stops growing once retention engages; `ilc-server store compact`
//! gives the space back to the file system.

use std::collections::{BTreeMap, HashMap};
use std::sync::Mutex;

use ilc_proto::codec::decode_value;
use ilc_proto::{TrialOutcome, TrialRecord};
use redb::{ReadableTable, Table, TableHandle};
use serde::Deserialize;

use super::checksum::{unseal, Key};
use super::{failed, TRIALS};
use crate::Error;

/// `[retention]` in the server's file; see the module docs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Retention {
    #[serde(default = "default_last")]
    pub signals_last: u64,
    /// 0: no trial is kept for its number alone.
    #[serde(default = "default_every")]
    pub signals_every: u64,
    /// How far back `signals_every` reaches, in trials; 0: to trial 1 (the store then grows
    /// by one trial's signals every `signals_every` trials).
    #[serde(default = "default_every_for")]
    pub signals_every_for: u64,
    #[serde(default = "default_archived_runs")]
    pub archived_runs: u64,
}

fn default_last() -> u64 {
    1000
}

fn default_every() -> u64 {
    100
}

fn default_every_for() -> u64 {
    100_000
}

fn default_archived_runs() -> u64 {
    20
}

impl Default for Retention {
    fn default() -> Self {
        Retention {
            signals_last: default_last(),
            signals_every: default_every(),
            signals_every_for: default_every_for(),
            archived_runs: default_archived_runs(),
        }
    }
}

/// What an axis's own `retention = { … }` in the server's file changes of the server's rule.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Overrides {
    pub signals_last: Option<u64>,
    pub signals_every: Option<u64>,
    pub signals_every_for: Option<u64>,
    pub archived_runs: Option<u64>,
}

impl Overrides {
    /// `base` with these settings put over it.
    pub fn over(self, base: Retention) -> Retention {
        Retention {
            signals_last: self.signals_last.unwrap_or(base.signals_last),
            signals_every: self.signals_every.unwrap_or(base.signals_every),
            signals_every_for: self.signals_every_for.unwrap_or(base.signals_every_for),
            archived_runs: self.archived_runs.unwrap_or(base.archived_runs),
        }
    }
}

/// Each axis's rule: the server's `[retention]`, or what an axis's own table makes of it.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Rules {
    pub default: Retention,
    pub axes: BTreeMap<String, Retention>,
}

impl Rules {
    pub fn for_axis(&self, id: &str) -> Retention {
        self.axes.get(id).copied().unwrap_or(self.default)
    }
}

/// Signals examined per commit of a trial, at most.
pub const BUDGET: usize = 64;

/// What the rule needs to know of the run in progress.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RunNow {
    pub run: u64,
    /// The trial just committed.
    pub latest: u64,
    /// The best trial so far, if any.
    pub best: Option<u64>,
}

impl Retention {
    /// Refuses, naming the setting, a rule that keeps nothing of the last trial.
    pub fn validate(&self) -> Result<(), String> {
        if self.signals_last == 0 {
            return Err(
                "retention.signals_last must be at least 1: the last trial's signals are the \
                 ones an engineer reads first after a fault"
                    .into(),
            );
        }
        Ok(())
    }

    /// Whether the signals of trial `iteration` of `run`, recorded with `outcome` (`None`:
    /// its record is unreadable, so it is kept), stay while the axis is at `now`.
    pub fn keeps(
        &self,
        now: RunNow,
        run: u64,
        iteration: u64,
        outcome: Option<TrialOutcome>,
    ) -> bool {
        if run < now.run {
            return now.run - run <= self.archived_runs;
        }
        iteration == 1
            || iteration + self.signals_last > now.latest
            || (self.signals_every > 0
                && iteration.is_multiple_of(self.signals_every)
                && (self.signals_every_for == 0 || iteration + self.signals_every_for > now.latest))
            || Some(iteration) == now.best
            || outcome != Some(TrialOutcome::Learned)
    }
}

/// Where each axis's pruning has got to: the last signals key it examined, and the best
/// trial it was told of (a best that moves on leaves the old one to prune).
#[derive(Default)]
pub struct Pruner {
    at: Mutex<HashMap<String, Place>>,
}

#[derive(Debug, Clone, Copy, Default)]
struct Place {
    last: Option<(u64, u64)>,
    best: Option<(u64, u64)>,
}

impl Pruner {
    /// Starts `axis` again from its first signals: after a reset, a run may have fallen out
    /// of `archived_runs`.
    pub fn restart(&self, axis: &str) {
        self.at
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .remove(axis);
    }

    /// Deletes, in the open transaction, up to [`BUDGET`] examined signals of `axis` that
    /// `rule` no longer keeps, and the old best trial's once the best has moved on. Returns
    /// how many were deleted. What the pruner has reached is remembered only once the
    /// transaction's caller says it committed ([`Pruner::advance`]).
    pub fn prune(
        &self,
        rule: &Retention,
        signals: &mut Table<(&str, u64, u64), &[u8]>,
        trials: &Table<(&str, u64, u64), &[u8]>,
        axis: &str,
        now: RunNow,
        path: &std::path::Path,
    ) -> Result<Pending, Error> {
        let place = self
            .at
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .get(axis)
            .copied()
            .unwrap_or_default();
        let outcome = |run: u64, iteration: u64| -> Result<Option<TrialOutcome>, Error> {
            let Some(stored) = trials
                .get((axis, run, iteration))
                .map_err(failed(path, "read a trial record"))?
            else {
                return Ok(None);
            };
            let key = Key::Trial(axis, run, iteration);
            let record = unseal(TRIALS.name(), key, stored.value())
                .ok()
                .and_then(|bytes| decode_value::<TrialRecord>(bytes).ok());
            Ok(record.map(|r| r.outcome))
        };
        // Candidates end before the window of the last trials: those are kept whatever else.
        let end = (now.run, (now.latest + 1).saturating_sub(rule.signals_last));
        let from = match place.last {
            Some((run, iteration)) => std::ops::Bound::Excluded((axis, run, iteration)),
            None => std::ops::Bound::Included((axis, 0, 0)),
        };
        let range = signals
            .range::<(&str, u64, u64)>((from, std::ops::Bound::Excluded((axis, end.0, end.1))))
            .map_err(failed(path, "read the signals table"))?;
        let mut examined = Vec::with_capacity(BUDGET);
        for entry in range.take(BUDGET) {
            let (key, _) = entry.map_err(failed(path, "read the signals table"))?;
            let (_, run, iteration) = key.value();
            examined.push((run, iteration));
        }
        let mut doomed = Vec::new();
        for &(run, iteration) in &examined {
            let outcome = if run < now.run {
                None
            } else {
                outcome(run, iteration)?
            };
            if !rule.keeps(now, run, iteration, outcome) {
                doomed.push((run, iteration));
            }
        }
        // Two trials behind the cursor can lose what kept them: the old best once the best
        // has moved on, and the trial that has just aged out of `signals_every_for`.
        let reached = examined.last().copied().or(place.last);
        let best_now = now.best.map(|b| (now.run, b));
        let old_best = place.best.filter(|old| Some(*old) != best_now);
        let aged = (rule.signals_every > 0 && rule.signals_every_for > 0)
            .then(|| now.latest.checked_sub(rule.signals_every_for))
            .flatten()
            .filter(|&i| i >= 1 && i.is_multiple_of(rule.signals_every))
            .map(|i| (now.run, i));
        for trial in [old_best, aged].into_iter().flatten() {
            let behind = reached.is_some_and(|r| r >= trial) && trial.0 == now.run;
            if behind
                && !doomed.contains(&trial)
                && !rule.keeps(now, trial.0, trial.1, outcome(trial.0, trial.1)?)
            {
                doomed.push(trial);
            }
        }
        for &(run, iteration) in &doomed {
            signals
                .remove((axis, run, iteration))
                .map_err(failed(path, "delete a trial's signals"))?;
        }
        Ok(Pending {
            axis: axis.to_string(),
            place: Place {
                last: reached,
                best: best_now,
            },
            deleted: doomed.len(),
        })
    }

    /// Remembers what a committed [`Pruner::prune`] reached.
    pub fn advance(&self, pending: Pending) {
        self.at
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .insert(pending.axis, pending.place);
    }
}

/// What a [`Pruner::prune`] reached, to remember once its transaction has committed.
#[derive(Debug)]
pub struct Pending {
    axis: String,
    place: Place,
    pub deleted: usize,
}

#[cfg(test)]
mod tests {
    use super::*;

    fn now(latest: u64, best: Option<u64>) -> RunNow {
        RunNow {
            run: 3,
            latest,
            best,
        }
    }

    #[test]
    fn the_rule_keeps_the_window_every_kth_the_first_the_best_and_every_fault() {
        let rule = Retention {
            signals_last: 10,
            signals_every: 100,
            signals_every_for: 0,
            archived_runs: 2,
        };
        let learned = Some(TrialOutcome::Learned);
        let at = now(1000, Some(437));
        let kept: Vec<u64> = (1..=1000)
            .filter(|&i| rule.keeps(at, 3, i, learned))
            .collect();
        let mut want = vec![1];
        want.extend((1..=10).map(|k| 100 * k).filter(|&i| i <= 990));
        want.push(437);
        want.extend(991..=1000);
        want.sort();
        assert_eq!(kept, want);
        for outcome in [
            TrialOutcome::Held,
            TrialOutcome::Tripped,
            TrialOutcome::Failed,
            TrialOutcome::Restarted,
        ] {
            assert!(rule.keeps(at, 3, 555, Some(outcome)), "{outcome:?}");
        }
        assert!(
            rule.keeps(at, 3, 555, None),
            "an unreadable record keeps its signals"
        );
        // Archived runs 1 and 2 before run 3: the newest two stay, older ones go.
        assert!(rule.keeps(at, 2, 555, learned) && rule.keeps(at, 1, 555, learned));
        assert!(!rule.keeps(at, 0, 555, learned));
        let never = Retention {
            signals_every: 0,
            ..rule
        };
        assert!(!never.keeps(at, 3, 500, learned));
        // Every 100th of the last 450 only: 600 and on, not 500.
        let recent = Retention {
            signals_every_for: 450,
            ..rule
        };
        assert!(recent.keeps(at, 3, 600, learned) && !recent.keeps(at, 3, 500, learned));
    }

    use crate::store::{encode_signals, Store, Write, SIGNALS};
    use ilc_proto::codec::encode_value;
    use redb::ReadableTableMetadata;

    /// Trial `i`'s record: held every 37th trial, failed every 211th, else learned.
    fn record(i: u64) -> TrialRecord {
        let outcome = match i {
            _ if i.is_multiple_of(211) => TrialOutcome::Failed,
            _ if i.is_multiple_of(37) => TrialOutcome::Held,
            _ => TrialOutcome::Learned,
        };
        TrialRecord {
            iteration: i,
            e_rms: 1.0 / i as f64,
            e_rms_noise_free: None,
            gain: None,
            unix_ms: i,
            clamp: None,
            outcome,
            drive_status: None,
            y_hash: None,
            task: 0,
            task_start: None,
        }
    }

    /// The best trial: falls every 97 trials, so old bests must be pruned after they lose.
    fn best_at(i: u64) -> u64 {
        (i - i % 97).max(1)
    }

    fn trial_writes(run: u64, i: u64, rule: Option<Retention>) -> Vec<Write> {
        let best = best_at(i);
        let mut writes = vec![
            Write::Trial {
                axis: "x".into(),
                run,
                iteration: i,
                record: encode_value(&record(i)).unwrap(),
            },
            Write::Signals {
                axis: "x".into(),
                run,
                iteration: i,
                signals: encode_signals(&[i as f64], &[0.5], None).unwrap(),
            },
        ];
        if let Some(rule) = rule {
            writes.push(Write::Prune {
                axis: "x".into(),
                run,
                latest: i,
                best: Some(best),
                rule,
            });
        }
        writes
    }

    /// Every (run, iteration) with signals in the store, read with redb alone.
    fn kept(dir: &std::path::Path, store: Store) -> (Store, Vec<(u64, u64)>) {
        let path = dir.join(crate::store::DB_FILE);
        drop(store);
        let keys = {
            let db = redb::Database::open(&path).unwrap();
            let txn = db.begin_read().unwrap();
            let table = txn.open_table(SIGNALS).unwrap();
            assert!(table.len().unwrap() < 10_000);
            table
                .iter()
                .unwrap()
                .map(|e| {
                    let (k, _) = e.unwrap();
                    let (_, run, i) = k.value();
                    (run, i)
                })
                .collect()
        };
        (Store::open(dir).unwrap(), keys)
    }

    /// What the rule keeps of run `run` at trial `latest`, trial by trial.
    fn wanted(rule: &Retention, run: u64, latest: u64) -> Vec<(u64, u64)> {
        let now = RunNow {
            run,
            latest,
            best: Some(best_at(latest)),
        };
        (1..=latest)
            .filter(|&i| rule.keeps(now, run, i, Some(record(i).outcome)))
            .map(|i| (run, i))
            .collect()
    }

    /// Trial by trial, the store holds the signals the rule keeps and no others: the window
    /// slides, every k-th, trial 1, the best (which moves on) and every fault stay.
    #[test]
    fn trial_by_trial_the_store_keeps_what_the_rule_keeps() {
        let dir = tempfile::tempdir().unwrap();
        let rule = Retention {
            signals_last: 25,
            signals_every: 100,
            signals_every_for: 700,
            archived_runs: 1,
        };
        let mut store = Store::open(dir.path()).unwrap();
        for i in 1..=1200 {
            store
                .commit(&trial_writes(1, i, Some(rule)), false)
                .unwrap();
            if i % 150 == 0 || i < 40 {
                // Reopening forgets where pruning had got to: it starts over and catches up.
                let (s, keys) = kept(dir.path(), store);
                store = s;
                assert_eq!(keys, wanted(&rule, 1, i), "after trial {i}");
            }
        }
        let (_, keys) = kept(dir.path(), store);
        assert_eq!(keys, wanted(&rule, 1, 1200));
    }

    /// A store written with no rule (every trial's signals) is worked off within a bounded
    /// number of commits once the rule applies, and archived runs beyond `archived_runs` lose
    /// their signals after a reset.
    #[test]
    fn a_backlog_and_runs_beyond_archived_runs_are_worked_off_in_bounded_steps() {
        let dir = tempfile::tempdir().unwrap();
        let rule = Retention {
            signals_last: 10,
            signals_every: 0,
            signals_every_for: 0,
            archived_runs: 1,
        };
        let store = Store::open(dir.path()).unwrap();
        for i in 1..=2000 {
            store.commit(&trial_writes(1, i, None), false).unwrap();
        }
        let (store, keys) = kept(dir.path(), store);
        assert_eq!(keys.len(), 2000, "no rule keeps everything");
        // Each commit examines BUDGET signals, one of them new: (2000 − 10) / (BUDGET − 1)
        // commits work off the backlog.
        let steps = 2000 / (BUDGET as u64 - 1) + 2;
        for i in 2001..=2000 + steps {
            store
                .commit(&trial_writes(1, i, Some(rule)), false)
                .unwrap();
        }
        let (store, keys) = kept(dir.path(), store);
        assert_eq!(keys, wanted(&rule, 1, 2000 + steps));
        // Runs 2 and 3: run 1 is then two archived runs back, and its signals go.
        let mut store = store;
        for run in 2..=3 {
            let summary = encode_value(&run).unwrap();
            store
                .commit(
                    &[Write::ArchiveRun {
                        axis: "x".into(),
                        run: run - 1,
                        summary,
                    }],
                    false,
                )
                .unwrap();
            for i in 1..=40 {
                store
                    .commit(&trial_writes(run, i, Some(rule)), false)
                    .unwrap();
            }
            let (s, keys) = kept(dir.path(), store);
            store = s;
            let runs: Vec<u64> = keys.iter().map(|k| k.0).collect();
            assert!(
                runs.contains(&(run - 1)),
                "the newest archived run keeps its signals"
            );
            if run == 3 {
                assert!(!runs.contains(&1), "run 1 is beyond archived_runs = 1");
            }
        }
    }

    #[test]
    fn an_axis_overrides_what_it_names_of_the_servers_rule() {
        let base = Retention::default();
        let own = Overrides {
            signals_last: Some(50),
            archived_runs: Some(2),
            ..Overrides::default()
        }
        .over(base);
        assert_eq!((own.signals_last, own.archived_runs), (50, 2));
        assert_eq!((own.signals_every, own.signals_every_for), (100, 100_000));
        let rules = Rules {
            default: base,
            axes: [("x".to_string(), own)].into(),
        };
        assert_eq!((rules.for_axis("x"), rules.for_axis("y")), (own, base));
    }

    #[test]
    fn a_rule_that_keeps_no_last_trial_is_refused_naming_it() {
        let err = Retention {
            signals_last: 0,
            ..Retention::default()
        }
        .validate()
        .unwrap_err();
        assert!(err.contains("retention.signals_last"), "{err}");
        assert_eq!(Retention::default().validate(), Ok(()));
    }
}
