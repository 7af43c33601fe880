//! The last input a bridge drove on an axis, kept on disk (`--state-dir DIR`, file
//! `DIR/<axis>.last-input`) so that its trust region (`--max-change-rms`) is measured from
//! it after a restart too, and not from nothing.
//!
//! The file is a comment line naming the axis and trial, then one sample per line, in the
//! form `--previous` reads. It is replaced atomically (a temporary file in the same
//! directory, synced, renamed over it, the directory synced): a crash leaves the old input
//! or the new one, never a mix.

use std::fmt::Write as _;
use std::io::Write as _;
use std::path::{Path, PathBuf};

use crate::dry_run::read_previous;
use crate::Error;

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct StateFile {
    path: PathBuf,
}

impl StateFile {
    /// The state file of `axis` in `dir`, creating `dir` if need be.
    pub fn in_dir(dir: &Path, axis: &str) -> Result<Self, Error> {
        std::fs::create_dir_all(dir).map_err(|e| Error::StateFile {
            path: dir.to_path_buf(),
            reason: format!("cannot create the state directory: {e}"),
        })?;
        Ok(StateFile {
            path: dir.join(format!("{axis}.last-input")),
        })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The input last driven, or `None` if the file does not exist yet (nothing was driven).
    pub fn load(&self) -> Result<Option<Vec<f64>>, Error> {
        if !self.path.exists() {
            return Ok(None);
        }
        read_previous(&self.path).map(Some)
    }

    /// Replaces the file by `u`, driven as trial `trial` of `axis`.
    pub fn store(&self, axis: &str, trial: u64, u: &[f64]) -> Result<(), Error> {
        let fail = |reason: String| Error::StateFile {
            path: self.path.clone(),
            reason,
        };
        let dir = self.path.parent().unwrap_or(Path::new("."));
        let mut text = format!("# last input driven on axis {axis}: trial {trial}\n");
        for v in u {
            // `{}` is the shortest form that reads back to the same f64.
            writeln!(text, "{v}").expect("writing to a String cannot fail");
        }
        let mut file = tempfile::NamedTempFile::new_in(dir)
            .map_err(|e| fail(format!("cannot create a temporary file beside it: {e}")))?;
        file.write_all(text.as_bytes())
            .and_then(|()| file.as_file().sync_all())
            .map_err(|e| fail(format!("cannot write it: {e}")))?;
        file.persist(&self.path)
            .map_err(|e| fail(format!("cannot replace it: {}", e.error)))?;
        std::fs::File::open(dir)
            .and_then(|d| d.sync_all())
            .map_err(|e| fail(format!("cannot sync its directory: {e}")))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_input_round_trips_bit_for_bit_and_replaces_the_last() {
        let dir = tempfile::tempdir().unwrap();
        let state = StateFile::in_dir(&dir.path().join("new"), "x").unwrap();
        assert_eq!(state.load().unwrap(), None, "nothing driven yet");
        let u = [1.0 / 3.0, -2.5e-300, 0.0, 5e-324];
        state.store("x", 7, &u).unwrap();
        let back = state.load().unwrap().unwrap();
        assert_eq!(
            back.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
            u.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
        );
        let text = std::fs::read_to_string(state.path()).unwrap();
        assert!(
            text.starts_with("# last input driven on axis x: trial 7\n"),
            "{text}"
        );
        state.store("x", 8, &[2.0]).unwrap();
        assert_eq!(state.load().unwrap(), Some(vec![2.0]));
        // Only the state file is left in the directory: no temporary file.
        assert_eq!(
            std::fs::read_dir(dir.path().join("new")).unwrap().count(),
            1
        );
    }

    #[test]
    fn a_damaged_state_file_is_an_error_naming_it() {
        let dir = tempfile::tempdir().unwrap();
        let state = StateFile::in_dir(dir.path(), "x").unwrap();
        std::fs::write(state.path(), "# last input\n0.5\nnan\n").unwrap();
        let err = state.load().unwrap_err().to_string();
        assert!(
            err.contains("x.last-input, line 3: NaN is not a finite number"),
            "{err}"
        );
    }
}
