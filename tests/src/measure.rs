//! What a long run of a real process is judged by: its memory as the kernel counts it, and
//! the trend of a series.
//!
//! The trend is the least-squares line through points (x_i, y_i), i = 1..n:
//!
//! ```text
//! slope     b = S_xy / S_xx,   S_xx = Σ (x_i − x̄)²,   S_xy = Σ (x_i − x̄)(y_i − ȳ)
//! intercept a = ȳ − b·x̄
//! se(b)       = sqrt( Σ (y_i − a − b·x_i)² / (n − 2) / S_xx )
//! ```
//!
//! se(b) is the slope's standard error: a slope within two of it of zero is no trend the
//! series can show.

use anyhow::{Context, Result};

/// A field of `/proc/<pid>/status` given in kB, e.g. `VmRSS` or `VmHWM`.
pub fn proc_status_kb(pid: u32, field: &str) -> Result<u64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status"))
        .with_context(|| format!("reading /proc/{pid}/status"))?;
    status
        .lines()
        .find_map(|l| l.strip_prefix(field)?.strip_prefix(':'))
        .and_then(|v| v.split_whitespace().next()?.parse().ok())
        .with_context(|| format!("no {field} in /proc/{pid}/status"))
}

/// A field of `/proc/<pid>/io` in bytes, e.g. `write_bytes`: what the process had the kernel
/// write to storage for it (its pages, fsynced or flushed).
pub fn proc_io_bytes(pid: u32, field: &str) -> Result<u64> {
    let io = std::fs::read_to_string(format!("/proc/{pid}/io"))
        .with_context(|| format!("reading /proc/{pid}/io"))?;
    io.lines()
        .find_map(|l| l.strip_prefix(field)?.strip_prefix(':'))
        .and_then(|v| v.trim().parse().ok())
        .with_context(|| format!("no {field} in /proc/{pid}/io"))
}

/// The size of a file in MB (10^6 bytes); 0 if it is not there.
pub fn file_mb(path: &std::path::Path) -> f64 {
    std::fs::metadata(path).map_or(0.0, |m| m.len() as f64 / 1e6)
}

/// The least-squares line through a series.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Line {
    pub slope: f64,
    pub intercept: f64,
    /// Standard error of the slope; NaN with only two points (nothing is left to judge by).
    pub slope_se: f64,
}

impl Line {
    /// The fit through `points`; `None` unless at least two distinct x are given.
    pub fn fit(points: &[(f64, f64)]) -> Option<Line> {
        if points.len() < 2 {
            return None;
        }
        let n = points.len() as f64;
        let x_mean = points.iter().map(|p| p.0).sum::<f64>() / n;
        let y_mean = points.iter().map(|p| p.1).sum::<f64>() / n;
        let sxx: f64 = points.iter().map(|p| (p.0 - x_mean).powi(2)).sum();
        if sxx == 0.0 {
            return None;
        }
        let sxy: f64 = points.iter().map(|p| (p.0 - x_mean) * (p.1 - y_mean)).sum();
        let slope = sxy / sxx;
        let intercept = y_mean - slope * x_mean;
        let residuals: f64 = points
            .iter()
            .map(|p| (p.1 - intercept - slope * p.0).powi(2))
            .sum();
        let slope_se = if points.len() > 2 {
            (residuals / (n - 2.0) / sxx).sqrt()
        } else {
            f64::NAN
        };
        Some(Line {
            slope,
            intercept,
            slope_se,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn points_on_a_line_give_that_line_with_no_error() {
        let points: Vec<(f64, f64)> = (0..5).map(|i| (i as f64, 3.0 * i as f64 + 2.0)).collect();
        let line = Line::fit(&points).unwrap();
        assert!((line.slope - 3.0).abs() < 1e-12, "{line:?}");
        assert!((line.intercept - 2.0).abs() < 1e-12, "{line:?}");
        assert!(line.slope_se.abs() < 1e-12, "{line:?}");
    }

    #[test]
    fn a_tent_has_no_slope_and_the_closed_form_error() {
        // x̄ = 1, ȳ = 1/3, S_xx = 2, S_xy = 0; residuals −1/3, 2/3, −1/3 sum to 2/3 squared,
        // so se = sqrt((2/3) / 1 / 2) = sqrt(1/3).
        let line = Line::fit(&[(0.0, 0.0), (1.0, 1.0), (2.0, 0.0)]).unwrap();
        assert_eq!(line.slope, 0.0);
        assert!((line.intercept - 1.0 / 3.0).abs() < 1e-15, "{line:?}");
        assert!(
            (line.slope_se - (1.0f64 / 3.0).sqrt()).abs() < 1e-15,
            "{line:?}"
        );
    }

    #[test]
    fn one_x_is_no_line() {
        assert_eq!(Line::fit(&[]), None);
        assert_eq!(Line::fit(&[(1.0, 2.0)]), None);
        assert_eq!(Line::fit(&[(1.0, 2.0), (1.0, 5.0)]), None);
        assert!(Line::fit(&[(1.0, 2.0), (2.0, 5.0)])
            .unwrap()
            .slope_se
            .is_nan());
    }

    #[test]
    fn this_process_has_a_resident_size() {
        let kb = proc_status_kb(std::process::id(), "VmRSS").unwrap();
        assert!(kb > 0);
        let err = proc_status_kb(std::process::id(), "NoSuchField").unwrap_err();
        assert!(err.to_string().contains("NoSuchField"), "{err}");
    }
}
