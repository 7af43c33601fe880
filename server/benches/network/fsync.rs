//! The disk's own cost: one write + fsync of the bytes one trial stores.

use std::os::unix::fs::FileExt;
use std::path::Path;
use std::time::{Duration, Instant};

/// Overwrites `bytes` bytes of a file in `dir` and fsyncs it, as a store commit of that size
/// would (redb rewrites pages of a file whose size has settled).
pub struct Fsync {
    _dir: tempfile::TempDir,
    file: std::fs::File,
    data: Vec<u8>,
}

impl Fsync {
    pub fn start(dir: &Path, bytes: usize) -> anyhow::Result<Fsync> {
        let dir = tempfile::tempdir_in(dir)?;
        let file = std::fs::File::create(dir.path().join("fsync.bin"))?;
        Ok(Fsync {
            _dir: dir,
            file,
            data: vec![3u8; bytes],
        })
    }

    pub fn sample(&self) -> anyhow::Result<Duration> {
        let start = Instant::now();
        self.file.write_all_at(&self.data, 0)?;
        self.file.sync_all()?;
        Ok(start.elapsed())
    }
}
