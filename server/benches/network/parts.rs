//! What the server does for one trial, each part timed alone on this thread.

use std::path::Path;
use std::time::Instant;

use anyhow::bail;
use ilc_proto::{codec, Message};
use ilc_server::axis::{Axis, Outcome};
use ilc_server::store::Store;

use crate::report::Samples;
use crate::trial::{axis_config, axis_write, report_of, trial_writes};
use crate::Args;

pub struct Parts {
    pub learn: Samples,
    pub codec: Samples,
    pub commit_immediate: Samples,
    pub commit_relaxed: Samples,
}

pub fn server_parts(args: &Args, scratch: &Path) -> anyhow::Result<Parts> {
    // One store per durability: a durable commit after relaxed ones on the same file would
    // also pay for theirs.
    let dirs = [
        tempfile::tempdir_in(scratch)?,
        tempfile::tempdir_in(scratch)?,
    ];
    let stores = [Store::open(dirs[0].path())?, Store::open(dirs[1].path())?];
    let mut axis = Axis::create(axis_config("ax0".into(), args.n))?;
    for store in &stores {
        store.commit(&[axis_write(&axis)?], true)?;
    }
    let (mut learn, mut codec_t, mut immediate, mut relaxed) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for i in 0..args.warmup + args.samples {
        let report = report_of(axis.current(), 0.9);
        let start = Instant::now();
        let bytes = codec::encode(&report)?;
        let Message::TrialReport(report) = codec::decode(&bytes)? else {
            bail!("decoded another message");
        };
        let reply = codec::encode(&axis.current().clone().into())?;
        codec::decode(&reply)?;
        let coded = start.elapsed();
        let start = Instant::now();
        // The axis task's share: learn, then encode the stored state and the reply.
        let Outcome::Learned(record) = axis.handle_report(&report, 0)? else {
            bail!("a fresh report was not learned");
        };
        let writes = trial_writes(&axis, &record)?;
        codec::encode_next_input(axis.current())?;
        let learned = start.elapsed();
        let start = Instant::now();
        stores[0].commit(&writes, true)?;
        let durable = start.elapsed();
        let start = Instant::now();
        stores[1].commit(&writes, false)?;
        let lazy = start.elapsed();
        if i >= args.warmup {
            learn.push(learned);
            codec_t.push(coded);
            immediate.push(durable);
            relaxed.push(lazy);
        }
    }
    Ok(Parts {
        learn: Samples::new(learn),
        codec: Samples::new(codec_t),
        commit_immediate: Samples::new(immediate),
        commit_relaxed: Samples::new(relaxed),
    })
}
