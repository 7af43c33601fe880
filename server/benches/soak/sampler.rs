//! The server process read every few seconds on a thread of its own: its resident memory,
//! the trials answered so far, the CPU its threads took, and the size of its store's file.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use ilc_tests::measure::proc_status_kb;

use crate::schedstat::Schedstat;

pub struct Sample {
    pub at: Duration,
    pub trials: u64,
    pub rss_kb: u64,
    pub store_bytes: u64,
    /// The server's CPU time and its threads' wait for a CPU since the previous sample.
    pub cpu_ns: u64,
    pub waiting_ns: u64,
}

pub struct Sampler {
    stop: Arc<AtomicBool>,
    thread: JoinHandle<anyhow::Result<Vec<Sample>>>,
}

impl Sampler {
    /// Samples `pid` now and then every `period` until [`Sampler::finish`].
    pub fn start(pid: u32, store: PathBuf, period: Duration, trials: Arc<AtomicU64>) -> Sampler {
        let stop = Arc::new(AtomicBool::new(false));
        let stopped = stop.clone();
        let thread = std::thread::spawn(move || {
            let start = Instant::now();
            let pid_text = pid.to_string();
            let mut before = Schedstat::of(&pid_text)?;
            let mut samples = Vec::new();
            loop {
                let now = Schedstat::of(&pid_text)?;
                let spent = now.since(&before);
                before = now;
                samples.push(Sample {
                    at: start.elapsed(),
                    trials: trials.load(Ordering::Relaxed),
                    rss_kb: proc_status_kb(pid, "VmRSS")?,
                    store_bytes: std::fs::metadata(&store).map_or(0, |m| m.len()),
                    cpu_ns: spent.cpu_ns,
                    waiting_ns: spent.waiting_ns,
                });
                // One last sample once the run is over, then stop.
                if stopped.load(Ordering::Relaxed) {
                    return Ok(samples);
                }
                let next = start + period * samples.len() as u32;
                while Instant::now() < next && !stopped.load(Ordering::Relaxed) {
                    std::thread::sleep(Duration::from_millis(10));
                }
            }
        });
        Sampler { stop, thread }
    }

    pub fn finish(self) -> anyhow::Result<Vec<Sample>> {
        self.stop.store(true, Ordering::Relaxed);
        self.thread
            .join()
            .map_err(|_| anyhow::anyhow!("the sampler thread panicked"))?
    }
}
