//! The store's disk: the file's size, the space left beside it, and how long that lasts.
//!
//! At start-up the server logs the store's size and the free space. A monitor samples both
//! every [`SAMPLE_EVERY`]; while the free space is low (under [`LOW_FREE_BYTES`] or
//! [`LOW_FREE_SHARE`] of the file system) it warns, at most once every [`WARN_EVERY`], how
//! many days of trials are left at the rate the file has grown since the server started.
//! `status` carries the last sample (`AxisStatus.store_bytes`, `disk_free_bytes`).

use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// How often the monitor samples the disk.
pub const SAMPLE_EVERY: Duration = Duration::from_secs(60);
/// Free space under which the server warns, whatever the file system's size.
pub const LOW_FREE_BYTES: u64 = 2_000_000_000;
/// Share of the file system under which the server warns.
pub const LOW_FREE_SHARE: f64 = 0.05;
/// Least time between two warnings.
pub const WARN_EVERY: Duration = Duration::from_secs(3600);

/// One sample of the store's disk.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Usage {
    pub file_bytes: u64,
    /// Bytes an unprivileged writer may still use on the store's file system.
    pub free_bytes: u64,
    pub total_bytes: u64,
}

impl Usage {
    /// The store file at `path` and its file system.
    pub fn of(path: &Path) -> std::io::Result<Usage> {
        let file_bytes = std::fs::metadata(path)?.len();
        let dir = path.parent().unwrap_or(Path::new("."));
        let fs = rustix::fs::statvfs(dir)?;
        Ok(Usage {
            file_bytes,
            free_bytes: fs.f_bavail.saturating_mul(fs.f_frsize),
            total_bytes: fs.f_blocks.saturating_mul(fs.f_frsize),
        })
    }

    pub fn is_low(&self) -> bool {
        self.free_bytes < LOW_FREE_BYTES
            || (self.free_bytes as f64) < LOW_FREE_SHARE * self.total_bytes as f64
    }
}

/// Days until `free` bytes are gone at `bytes_per_day`; `None` while the store is not growing.
pub fn days_left(free: u64, bytes_per_day: f64) -> Option<f64> {
    (bytes_per_day > 0.0).then(|| free as f64 / bytes_per_day)
}

/// The last sample, shared with the status replies.
pub type Shared = Arc<Mutex<Option<Usage>>>;

/// Samples the store file at `path` into `last` every [`SAMPLE_EVERY`], warning while the
/// disk is low, until `stop` turns true.
pub async fn monitor(path: PathBuf, last: Shared, mut stop: tokio::sync::watch::Receiver<bool>) {
    let started = Instant::now();
    let first = *last.lock().unwrap_or_else(|p| p.into_inner());
    let mut warned: Option<Instant> = None;
    loop {
        tokio::select! {
            _ = tokio::time::sleep(SAMPLE_EVERY) => {}
            _ = stop.changed() => return,
        }
        let now = match Usage::of(&path) {
            Ok(now) => now,
            Err(e) => {
                tracing::warn!(path = %path.display(), "cannot measure the state store's disk: {e}");
                continue;
            }
        };
        *last.lock().unwrap_or_else(|p| p.into_inner()) = Some(now);
        let due = warned.is_none_or(|at| at.elapsed() >= WARN_EVERY);
        if let (true, Some(text)) = (due, warning(first.unwrap_or(now), now, started.elapsed())) {
            tracing::warn!(path = %path.display(), "{text}");
            warned = Some(Instant::now());
        }
    }
}

/// Logs the store's size and the free space at start-up (a warning when it is low), and
/// returns the sample.
pub fn at_start(path: &Path) -> Option<Usage> {
    match Usage::of(path) {
        Ok(u) => {
            match warning(u, u, Duration::ZERO) {
                Some(text) => tracing::warn!(path = %path.display(), "{text}"),
                None => tracing::info!(
                    path = %path.display(),
                    "state store {}, {} free on its disk",
                    ilc_core::text::bytes(u.file_bytes),
                    ilc_core::text::bytes(u.free_bytes)
                ),
            }
            Some(u)
        }
        Err(e) => {
            tracing::warn!(path = %path.display(), "cannot measure the state store's disk: {e}");
            None
        }
    }
}

/// The warning for a low disk, `elapsed` after `start` with `now`: how much is left, and how
/// many days that lasts at the rate the file grew in between. `None` while space is ample.
pub fn warning(start: Usage, now: Usage, elapsed: Duration) -> Option<String> {
    if !now.is_low() {
        return None;
    }
    let left = format!(
        "free space on the state store's disk is low: {} of {} left (the store is {})",
        ilc_core::text::bytes(now.free_bytes),
        ilc_core::text::bytes(now.total_bytes),
        ilc_core::text::bytes(now.file_bytes)
    );
    let days = elapsed.as_secs_f64() / 86_400.0;
    let grown = now.file_bytes.saturating_sub(start.file_bytes) as f64;
    if days * 86_400.0 < SAMPLE_EVERY.as_secs_f64() {
        return Some(format!(
            "{left}; how fast it fills is known once the server has run a while"
        ));
    }
    let per_day = grown / days;
    Some(match days_left(now.free_bytes, per_day) {
        Some(d) => format!(
            "{left}: {d:.1} days of trials at the rate the store has grown since start-up ({} a day)",
            ilc_core::text::bytes(per_day as u64)
        ),
        None => format!("{left}; the store has not grown since start-up (retention holds it), so something else fills the disk"),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const GB: u64 = 1_000_000_000;

    fn usage(file: u64, free: u64, total: u64) -> Usage {
        Usage {
            file_bytes: file,
            free_bytes: free,
            total_bytes: total,
        }
    }

    #[test]
    fn a_low_disk_says_how_many_days_are_left_at_the_rate_the_store_grew() {
        let day = Duration::from_secs(86_400);
        // Ample: 40 GB of 100 GB free.
        assert_eq!(
            warning(
                usage(GB, 40 * GB, 100 * GB),
                usage(GB, 40 * GB, 100 * GB),
                day
            ),
            None
        );
        // 1 GB left; the store grew by 500 MB in two days: 250 MB a day, 4.0 days.
        let text = warning(
            usage(GB, 2 * GB, 100 * GB),
            usage(GB + GB / 2, GB, 100 * GB),
            2 * day,
        )
        .unwrap();
        assert!(text.contains("1.00 GB of 100 GB left"), "{text}");
        assert!(
            text.contains("4.0 days of trials") && text.contains("250 MB a day"),
            "{text}"
        );
        // Low by share alone: 3 GB of 100 GB is under 5%.
        assert!(usage(GB, 3 * GB, 100 * GB).is_low() && !usage(GB, 6 * GB, 100 * GB).is_low());
        let flat = warning(usage(GB, GB, 100 * GB), usage(GB, GB, 100 * GB), day).unwrap();
        assert!(flat.contains("has not grown since start-up"), "{flat}");
        let early = warning(
            usage(GB, GB, 100 * GB),
            usage(GB, GB, 100 * GB),
            Duration::ZERO,
        )
        .unwrap();
        assert!(
            early.contains("known once the server has run a while"),
            "{early}"
        );
        assert_eq!(days_left(GB, 0.0), None);
    }

    #[test]
    fn the_store_file_and_its_disk_are_measured() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("f");
        std::fs::write(&path, vec![0u8; 12_345]).unwrap();
        let u = Usage::of(&path).unwrap();
        assert_eq!(u.file_bytes, 12_345);
        assert!(u.free_bytes > 0 && u.total_bytes >= u.free_bytes, "{u:?}");
        assert!(Usage::of(&dir.path().join("none")).is_err());
    }
}
