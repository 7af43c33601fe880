//! Printing: latency samples and their quantiles, table rows, targets met or MISSED, and the
//! machine's state.

use std::path::Path;
use std::time::Duration;

/// Durations in milliseconds, sorted.
pub struct Samples(Vec<f64>);

impl Samples {
    pub fn new(mut durations: Vec<Duration>) -> Samples {
        durations.sort();
        Samples(durations.iter().map(|d| d.as_secs_f64() * 1e3).collect())
    }

    fn quantile(&self, q: f64) -> f64 {
        self.0[((self.0.len() - 1) as f64 * q).round() as usize]
    }

    pub fn p50(&self) -> f64 {
        self.quantile(0.5)
    }

    pub fn p99(&self) -> f64 {
        self.quantile(0.99)
    }

    fn mean(&self) -> f64 {
        self.0.iter().sum::<f64>() / self.0.len() as f64
    }
}

pub fn latency_header(title: &str) {
    println!(
        "{title:<44} {:>9} {:>9} {:>9} {:>7}",
        "p50", "p99", "mean", "samples"
    );
}

pub fn latency_row(label: &str, s: &Samples) {
    println!(
        "{label:<44} {:>9.3} {:>9.3} {:>9.3} {:>7}",
        s.p50(),
        s.p99(),
        s.mean(),
        s.0.len()
    );
}

pub fn target_header(title: &str) {
    println!("{title:<44} {:>9} {:>9}", "measured", "target");
}

/// A figure beside its target, met or MISSED.
pub fn target_row(label: &str, measured: &str, target: &str, met: bool) {
    let verdict = if met { "met" } else { "MISSED" };
    println!("{label:<44} {measured:>9} {target:>9} {verdict}");
}

/// A figure with no target.
pub fn figure_row(label: &str, measured: &str) {
    println!("{label:<44} {measured:>9}");
}

/// The 1, 5 and 15 minute load averages.
pub fn load_average() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .unwrap_or_default()
        .split_whitespace()
        .take(3)
        .collect::<Vec<_>>()
        .join(" ")
}

/// "device (fstype) at mountpoint" of the filesystem holding `path`.
pub fn mount_of(path: &Path) -> String {
    let path = path.canonicalize().unwrap_or_else(|_| path.to_path_buf());
    let mounts = std::fs::read_to_string("/proc/self/mounts").unwrap_or_default();
    mounts
        .lines()
        .filter_map(|l| {
            let mut f = l.split_whitespace();
            Some((f.next()?, f.next()?, f.next()?))
        })
        .filter(|(_, at, _)| path.starts_with(at))
        .max_by_key(|(_, at, _)| at.len())
        .map_or("?".into(), |(dev, at, fs)| format!("{dev} ({fs}) at {at}"))
}
