//! Schema 6: the layout of protocol 7's stored records (up to commit 947c0c8, before protocol 8
//! gave an axis its tasks), frozen so that the 6 → 7 step can read them however the live types
//! change. Public so that tests can read a schema-6 (or older) store.
//!
//! Frozen: the axis record without its tasks ([`Record6`]) and the trial record without its
//! task ([`ilc_proto::v7::TrialRecord`]). The configuration, `NextInput` and the statistics
//! are still the live types: their layout has not changed since. Run summaries, signals and
//! law states did not change either: the step leaves them as they are.

use ilc_proto::codec::{decode_value, encode_value};
use ilc_proto::{AxisConfig, NextInput, DEFAULT_TASK};
use serde::{Deserialize, Serialize};

use crate::axis::{AxisRecord, Stats};
use crate::tasks::TaskBook;
use crate::Error;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Record6 {
    pub config: AxisConfig,
    pub current: NextInput,
    pub stats: Stats,
}

/// A schema-6 axis record (unsealed) as the live [`AxisRecord`] encodes it: one task,
/// `default`, tracking the configured reference, which every trial so far ran.
pub fn axis_record(bytes: &[u8]) -> Result<Vec<u8>, Error> {
    let old: Record6 = decode_value(bytes)?;
    Ok(encode_value(&AxisRecord {
        tasks: one_task(&old.stats),
        config: old.config,
        current: old.current,
        stats: old.stats,
    })?)
}

/// The tasks of an axis of schema 6: `default`, whose trials every trial so far was.
pub fn one_task(stats: &Stats) -> TaskBook {
    let mut tasks = TaskBook::single(DEFAULT_TASK);
    let task = tasks.current_mut();
    task.trials = stats.trials_done;
    task.last_e_rms = stats.last_e_rms;
    task.best_e_rms = stats.best_e_rms;
    tasks
}

/// A schema-6 trial record (unsealed) as the live one encodes it: of task 0.
pub fn trial_record(bytes: &[u8]) -> Result<Vec<u8>, Error> {
    let old: ilc_proto::v7::TrialRecord = decode_value(bytes)?;
    Ok(encode_value(&ilc_proto::TrialRecord::from(old))?)
}
