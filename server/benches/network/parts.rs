//! What the server does for one trial on its two-hand-off path, each part timed alone on
//! this thread: codec, the axis task's share, and the store commit with either durability.
//! The reply send needs a real query; [`crate::echo::HandoffEcho`] times it.

use std::path::Path;
use std::time::{Duration, Instant};

use anyhow::bail;
use ilc_proto::{codec, Message};
use ilc_server::axis::{Axis, Outcome};
use ilc_server::committer::RELAXED_CHECKPOINT;
use ilc_server::store::Store;
use tempfile::TempDir;

use crate::trial::{axis_config, axis_write, report_of, trial_writes};

/// One axis learning trial after trial, and a store per durability: a durable commit on a
/// file with relaxed commits before it would also pay for theirs.
pub struct Parts {
    axis: Axis,
    immediate: Store,
    relaxed: Store,
    relaxed_commits: u64,
    _dirs: [TempDir; 2],
}

/// The times of one trial's parts, in this order.
pub const NAMES: [&str; 4] = [
    "part: codec (report both ends, reply decode)",
    "part: axis task, learn + encode state, reply",
    "part: store commit, immediate",
    "part: store commit, relaxed",
];

impl Parts {
    pub fn start(scratch: &Path, n: usize) -> anyhow::Result<Parts> {
        let dirs = [
            tempfile::tempdir_in(scratch)?,
            tempfile::tempdir_in(scratch)?,
        ];
        let immediate = Store::open(dirs[0].path())?;
        let relaxed = Store::open(dirs[1].path())?;
        let axis = Axis::create(axis_config("ax0".into(), n))?;
        for store in [&immediate, &relaxed] {
            store.commit(&[axis_write(&axis)?], true)?;
        }
        Ok(Parts {
            axis,
            immediate,
            relaxed,
            relaxed_commits: 0,
            _dirs: dirs,
        })
    }

    pub fn sample(&mut self) -> anyhow::Result<[Duration; 4]> {
        let report = report_of(self.axis.current(), 0.9);
        let start = Instant::now();
        let bytes = codec::encode(&report)?;
        let Message::TrialReport(report) = codec::decode(&bytes)? else {
            bail!("decoded another message");
        };
        let report_coded = start.elapsed();

        let start = Instant::now();
        let Outcome::Accepted { record, .. } = self.axis.handle_report(&report, 0)? else {
            bail!("a fresh report was not learned");
        };
        let writes = trial_writes(&self.axis, &record, &report)?;
        let reply = codec::encode_next_input(self.axis.current())?;
        let axis_task = start.elapsed();

        let start = Instant::now();
        codec::decode(&reply)?;
        let coded = report_coded + start.elapsed();

        let start = Instant::now();
        self.immediate.commit(&writes, true)?;
        let durable = start.elapsed();
        // Every RELAXED_CHECKPOINT-th relaxed commit is durable, as in the committer.
        self.relaxed_commits += 1;
        let checkpoint = self.relaxed_commits.is_multiple_of(RELAXED_CHECKPOINT);
        let start = Instant::now();
        self.relaxed.commit(&writes, checkpoint)?;
        let lazy = start.elapsed();
        Ok([coded, axis_task, durable, lazy])
    }
}
