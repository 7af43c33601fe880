//! The axis's reference as a file for a protocol-2 drive program: CSV with a header row,
//! `t,r`, one row per sample, t = k·T in seconds. Written once, when the bridge starts.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use ilc_proto::AxisConfig;

use crate::Error;

/// The written file. A file in a directory the bridge made itself is removed with it; one
/// in a directory the operator named stays.
#[derive(Debug)]
pub struct ReferenceFile {
    path: PathBuf,
    sample_period: f64,
    len: usize,
    _made: Option<tempfile::TempDir>,
}

impl ReferenceFile {
    /// Writes `config`'s reference to `DIR/<axis>.reference.csv`, `DIR` being `dir` (made if
    /// missing) or a new directory under the system's temporary directory.
    pub fn write(config: &AxisConfig, dir: Option<&Path>) -> Result<Self, Error> {
        let values = ilc_core::reference::samples(&config.reference)?;
        let sample_period = config.reference.sample_period();
        Self::write_samples(&config.id, sample_period, &values, dir)
    }

    /// [`write`](Self::write) for reference samples at hand.
    pub fn write_samples(
        axis: &str,
        sample_period: f64,
        values: &[f64],
        dir: Option<&Path>,
    ) -> Result<Self, Error> {
        let (dir, made) = match dir {
            Some(dir) => (dir.to_path_buf(), None),
            None => {
                let made = tempfile::Builder::new()
                    .prefix("ilc-bridge-")
                    .tempdir()
                    .map_err(|e| Error::ReferenceFile {
                        path: std::env::temp_dir(),
                        reason: format!("cannot make a directory there: {e}"),
                    })?;
                (made.path().to_path_buf(), Some(made))
            }
        };
        let path = dir.join(format!("{axis}.reference.csv"));
        let bad = |reason: String| Error::ReferenceFile {
            path: path.clone(),
            reason,
        };
        // The header line carries the path as one space-free word.
        match path.to_str() {
            Some(p) if !p.chars().any(char::is_whitespace) => {}
            Some(_) => {
                return Err(bad(
                    "the path has whitespace, which the trial header cannot carry; \
                     choose another --reference-dir"
                        .into(),
                ))
            }
            None => {
                return Err(bad(
                    "the path is not UTF-8; choose another --reference-dir".into()
                ))
            }
        }
        std::fs::create_dir_all(&dir)
            .map_err(|e| bad(format!("cannot make its directory: {e}")))?;
        std::fs::write(&path, format_csv(sample_period, values))
            .map_err(|e| bad(format!("cannot write it: {e}")))?;
        Ok(ReferenceFile {
            path,
            sample_period,
            len: values.len(),
            _made: made,
        })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Sample period T in seconds.
    pub fn sample_period(&self) -> f64 {
        self.sample_period
    }

    /// Samples in the reference, N.
    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }
}

/// `t,r` then one row per sample, in shortest round-trip decimals.
pub fn format_csv(sample_period: f64, values: &[f64]) -> String {
    let mut text = String::with_capacity(16 + values.len() * 40);
    text.push_str("t,r\n");
    for (k, r) in values.iter().enumerate() {
        writeln!(text, "{},{r}", k as f64 * sample_period).expect("writing to a String");
    }
    text
}

#[cfg(test)]
mod tests {
    use ilc_proto::{Guard, LawSpec, Limits, ReferenceSpec, StageBounds, StopRule, SweepEnd};

    use super::*;

    fn config(id: &str, reference: ReferenceSpec) -> AxisConfig {
        let law: LawSpec = ilc_core::law::grammar::preset("mfiic").unwrap();
        AxisConfig {
            id: id.into(),
            law,
            reference,
            stages: StageBounds::default(),
            stop: StopRule::default(),
            limits: Limits::default(),
            guard: Guard::default(),
            detector: None,
            units: None,
            input_units: None,
        }
    }

    #[test]
    fn samples_are_written_as_t_and_r_rows() {
        let dir = tempfile::tempdir().unwrap();
        let values = [1.0, -0.25, 1.0 / 3.0];
        let file =
            ReferenceFile::write_samples("x", 0.5, &values, Some(&dir.path().join("sub"))).unwrap();
        assert_eq!(file.path(), dir.path().join("sub/x.reference.csv"));
        assert_eq!((file.len(), file.sample_period()), (3, 0.5));
        let text = std::fs::read_to_string(file.path()).unwrap();
        assert_eq!(text, "t,r\n0,1\n0.5,-0.25\n1,0.3333333333333333\n");
        drop(file);
        assert!(
            dir.path().join("sub/x.reference.csv").exists(),
            "a file in the operator's directory stays"
        );
    }

    #[test]
    fn a_chirp_is_written_sample_for_sample_and_its_own_directory_goes_with_it() {
        let spec = ReferenceSpec::Chirp {
            amplitude: 1.0,
            f0: 0.0,
            f1: 100.0,
            n: 200,
            sample_period: 1e-3,
            sweep_end: SweepEnd::TrialEnd,
        };
        let file = ReferenceFile::write(&config("axis-1", spec.clone()), None).unwrap();
        let path = file.path().to_path_buf();
        assert!(path.ends_with("axis-1.reference.csv"), "{}", path.display());
        let want = ilc_core::reference::samples(&spec).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        let mut rows = text.lines();
        assert_eq!(rows.next(), Some("t,r"));
        let rows: Vec<(f64, f64)> = rows
            .map(|row| {
                let (t, r) = row.split_once(',').unwrap();
                (t.parse().unwrap(), r.parse().unwrap())
            })
            .collect();
        assert_eq!(rows.len(), 200);
        for (k, ((t, r), want)) in rows.iter().zip(&want).enumerate() {
            assert_eq!(*t, k as f64 * 1e-3);
            assert_eq!(r.to_bits(), want.to_bits(), "sample {k}");
        }
        drop(file);
        assert!(!path.exists(), "the bridge's own directory is removed");
    }

    #[test]
    fn a_directory_with_whitespace_is_refused_naming_it() {
        let dir = tempfile::tempdir().unwrap();
        let spaced = dir.path().join("my drive");
        let err = ReferenceFile::write_samples("x", 1.0, &[0.0, 1.0], Some(&spaced)).unwrap_err();
        let msg = err.to_string();
        assert!(
            msg.contains("my drive/x.reference.csv") && msg.contains("whitespace"),
            "{msg}"
        );
        assert!(!spaced.exists(), "nothing is made for a refused path");
    }
}
