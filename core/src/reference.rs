//! Reference trajectories: the chirp of the paper's study, explicit samples, or a CSV file (one
//! reader, used by the server's configuration, the client and the study).

use std::path::Path;

use ilc_proto::{ReferenceSpec, SweepEnd, MAX_SAMPLES};

use crate::samples::check_finite;
use crate::Error;

/// Highest chirp frequency accepted (the paper's highest is 10 kHz at 1 kHz sampling).
pub const MAX_FREQUENCY_HZ: f64 = 1e6;

/// The samples r(0…N−1) a reference spec describes.
pub fn samples(spec: &ReferenceSpec) -> Result<Vec<f64>, Error> {
    let bad = |m: String| Err(Error::InvalidReference(m));
    match spec {
        ReferenceSpec::Chirp {
            amplitude,
            f0,
            f1,
            n,
            sample_period,
            sweep_end,
        } => {
            if *n < 2 {
                return bad(format!("a chirp needs at least 2 samples, got {n}"));
            }
            // Checked before a single sample is allocated: n comes from the wire.
            if *n > MAX_SAMPLES {
                return bad(format!(
                    "a chirp of {n} samples is more than the limit of {MAX_SAMPLES}"
                ));
            }
            if !(sample_period.is_finite() && *sample_period > 0.0) {
                return bad(format!("sample period must be > 0, got {sample_period}"));
            }
            if ![amplitude, f0, f1].iter().all(|v| v.is_finite()) {
                return bad("chirp amplitude and frequencies must be finite".into());
            }
            for (name, f) in [("f0", f0), ("f1", f1)] {
                if !(0.0..=MAX_FREQUENCY_HZ).contains(f) {
                    return bad(format!(
                        "chirp {name} = {f} Hz is outside 0..={MAX_FREQUENCY_HZ:e} Hz"
                    ));
                }
            }
            Ok(chirp_ending(
                *amplitude,
                *f0,
                *f1,
                *n,
                *sample_period,
                *sweep_end,
            ))
        }
        ReferenceSpec::Samples {
            sample_period,
            values,
        } => {
            if values.len() < 2 {
                return bad(format!(
                    "a reference needs at least 2 samples, got {}",
                    values.len()
                ));
            }
            if !(sample_period.is_finite() && *sample_period > 0.0) {
                return bad(format!("sample period must be > 0, got {sample_period}"));
            }
            check_finite("reference", values)?;
            Ok(values.clone())
        }
    }
}

/// r(t) = a·cos(2π(f0·t + (f1 − f0)·t²/(2·t_end))) at t = kT, t_end = N·T.
///
/// The instantaneous frequency sweeps linearly from f0 at t = 0 to f1 at t_end, the end of the
/// trial, where the next period starts. Nothing here guards against f1 above the Nyquist rate:
/// the paper's 1 and 10 kHz chirps at 1 kHz alias, and are reproduced as stated.
pub fn chirp(amplitude: f64, f0: f64, f1: f64, n: usize, sample_period: f64) -> Vec<f64> {
    chirp_ending(amplitude, f0, f1, n, sample_period, SweepEnd::TrialEnd)
}

/// [`chirp`] with the sweep ending where `end` says: t_end = N·T or (N − 1)·T.
pub fn chirp_ending(
    amplitude: f64,
    f0: f64,
    f1: f64,
    n: usize,
    sample_period: f64,
    end: SweepEnd,
) -> Vec<f64> {
    let periods = match end {
        SweepEnd::TrialEnd => n,
        SweepEnd::LastSample => n - 1,
    };
    let t_end = periods as f64 * sample_period;
    (0..n)
        .map(|k| {
            let t = k as f64 * sample_period;
            let phase = f0 * t + (f1 - f0) * t * t / (2.0 * t_end);
            amplitude * (2.0 * std::f64::consts::PI * phase).cos()
        })
        .collect()
}

/// The finite numbers in the last column of a CSV file, one per row; a first row that does not
/// parse (a header, such as `export`'s `k,t_s,u`) is skipped. What is not a finite number
/// is an error naming its row.
pub fn read_last_column(path: &Path) -> Result<Vec<f64>, Error> {
    let csv_err = |source| Error::Csv {
        path: path.to_path_buf(),
        source,
    };
    let file_err = |message: String| Error::CsvContent {
        path: path.to_path_buf(),
        message,
    };
    let mut reader = csv::ReaderBuilder::new()
        .has_headers(false)
        .trim(csv::Trim::All)
        .flexible(true)
        .from_path(path)
        .map_err(csv_err)?;
    let mut values = Vec::new();
    for (row, record) in reader.records().enumerate() {
        let record = record.map_err(csv_err)?;
        let Some(cell) = record.iter().next_back() else {
            continue;
        };
        match cell.parse::<f64>() {
            Ok(v) if v.is_finite() => values.push(v),
            Ok(v) => return Err(file_err(format!("row {}: {v} is not finite", row + 1))),
            Err(_) if row == 0 => continue,
            Err(_) => {
                return Err(file_err(format!(
                    "row {}: `{cell}` is not a number",
                    row + 1
                )))
            }
        }
    }
    Ok(values)
}

/// Reads a reference from CSV: one value per row, in the last column (so both `r` and
/// `t,r` files work). A first row that does not parse as numbers is taken as a header.
pub fn read_csv(path: &Path, sample_period: f64) -> Result<ReferenceSpec, Error> {
    let values = read_last_column(path)?;
    let spec = ReferenceSpec::Samples {
        sample_period,
        values,
    };
    samples(&spec).map_err(|source| Error::InFile {
        path: path.to_path_buf(),
        source: Box::new(source),
    })?;
    Ok(spec)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn chirp_starts_at_amplitude_and_sweeps_linearly() {
        let r = chirp(2.0, 0.0, 100.0, 2000, 1e-3);
        assert_eq!(r.len(), 2000);
        assert!((r[0] - 2.0).abs() < 1e-15);
        // Phase at t: f1·t²/(2·t_end) cycles with t_end = N·T = 2 s.
        let t = 1.999;
        let expect = 2.0 * (2.0 * std::f64::consts::PI * 100.0 * t * t / 4.0).cos();
        assert!((r[1999] - expect).abs() < 1e-9);
        // Sweeping to f1 at t_end = N·T, the phase there is f1·N·T/2 = 100 cycles: the
        // next period would start in phase.
        let old = chirp_ending(2.0, 0.0, 100.0, 2000, 1e-3, SweepEnd::LastSample);
        let expect = 2.0 * (2.0 * std::f64::consts::PI * 100.0 * t / 2.0).cos();
        assert!((old[1999] - expect).abs() < 1e-9);
        assert_ne!(old, r);
    }

    #[test]
    fn bad_specs_are_refused() {
        let c = |n, t| ReferenceSpec::Chirp {
            amplitude: 1.0,
            f0: 0.0,
            f1: 10.0,
            n,
            sample_period: t,
            sweep_end: SweepEnd::TrialEnd,
        };
        assert!(samples(&c(1, 1e-3)).is_err());
        assert!(samples(&c(10, 0.0)).is_err());
        let nan = ReferenceSpec::Samples {
            sample_period: 1e-3,
            values: vec![0.0, f64::NAN, 1.0],
        };
        assert!(matches!(
            samples(&nan),
            Err(Error::NonFinite { index: 1, .. })
        ));
    }

    #[test]
    fn csv_with_header_and_time_column() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("r.csv");
        std::fs::write(&path, "t,r\n0,1.5\n0.001,-2\n0.002,0.25\n").unwrap();
        let spec = read_csv(&path, 1e-3).unwrap();
        assert_eq!(samples(&spec).unwrap(), vec![1.5, -2.0, 0.25]);
        std::fs::write(&path, "1\n2\nx\n").unwrap();
        let err = read_csv(&path, 1e-3).unwrap_err().to_string();
        assert!(err.contains("row 3"), "{err}");
    }
}
