//! A look at the next input before a real drive gets it: its size, whether it meets the
//! bridge's limits, and what the server says about clamping and holds. Nothing is driven or
//! reported, so an operator can check a new axis or new limits without moving the motor.
//! Figures are printed to six significant digits ([`sig6`]).

use std::fmt;
use std::path::Path;

use ilc_core::envelope::Violation;
use ilc_core::Envelope;
use ilc_proto::{Limits, NextInput};

use crate::Error;

/// The next input and what the bridge's limits make of it.
#[derive(Debug, Clone, PartialEq)]
pub struct DryRun {
    pub input: NextInput,
    /// The input driven before it, if the operator gave one.
    pub previous: Option<Vec<f64>>,
    pub limits: Limits,
    /// `Envelope::check` of the input against `previous`.
    pub verdict: Result<(), Violation>,
}

impl DryRun {
    pub fn new(input: NextInput, envelope: &Envelope, previous: Option<Vec<f64>>) -> Self {
        let verdict = envelope.check(&input.u, previous.as_deref());
        DryRun {
            input,
            previous,
            limits: *envelope.limits(),
            verdict,
        }
    }

    pub fn passes(&self) -> bool {
        self.verdict.is_ok()
    }

    /// Whether any limit was given to check the input against.
    pub fn checked(&self) -> bool {
        let l = &self.limits;
        [l.u_min, l.u_max, l.max_slew, l.max_change_rms]
            .iter()
            .any(Option::is_some)
    }

    /// The largest |u[k]| and its k; `None` for an empty input.
    pub fn max_abs(&self) -> Option<(usize, f64)> {
        self.input
            .u
            .iter()
            .map(|v| v.abs())
            .enumerate()
            .reduce(|best, x| if x.1 > best.1 { x } else { best })
    }

    /// The largest |u[k+1] − u[k]| and its k; `None` below two samples.
    pub fn max_slew(&self) -> Option<(usize, f64)> {
        self.input
            .u
            .windows(2)
            .map(|w| (w[1] - w[0]).abs())
            .enumerate()
            .reduce(|best, x| if x.1 > best.1 { x } else { best })
    }

    /// RMS(u − previous): `None` without a previous input, `Err(len)` when its length differs.
    pub fn rms_change(&self) -> Option<Result<f64, usize>> {
        let prev = self.previous.as_ref()?;
        let u = &self.input.u;
        if prev.len() != u.len() {
            return Some(Err(prev.len()));
        }
        let sum: f64 = u.iter().zip(prev).map(|(a, b)| (a - b) * (a - b)).sum();
        Some(Ok((sum / u.len().max(1) as f64).sqrt()))
    }
}

impl fmt::Display for DryRun {
    /// One `name: value` line per statistic, ending in a newline.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let input = &self.input;
        writeln!(
            f,
            "axis {} trial {}: {} samples",
            input.axis,
            input.iteration,
            input.u.len()
        )?;
        match self.max_abs() {
            Some((k, v)) => writeln!(f, "max |u|: {} at u[{k}]", sig6(v))?,
            None => writeln!(f, "max |u|: none (no samples)")?,
        }
        match self.max_slew() {
            Some((k, v)) => writeln!(f, "max slew: {} from u[{k}] to u[{}]", sig6(v), k + 1)?,
            None => writeln!(f, "max slew: none (fewer than two samples)")?,
        }
        match self.rms_change() {
            None => writeln!(f, "rms change from previous: no previous input given")?,
            Some(Ok(rms)) => writeln!(f, "rms change from previous: {}", sig6(rms))?,
            Some(Err(len)) => writeln!(
                f,
                "rms change from previous: none (the previous input has {len} samples, this one {})",
                input.u.len()
            )?,
        }
        match &self.verdict {
            Ok(()) if !self.checked() => writeln!(
                f,
                "limits: no limits checked (give --u-min, --u-max and --max-slew)"
            )?,
            Ok(()) => writeln!(f, "limits: pass ({})", describe(&self.limits))?,
            Err(violation) => writeln!(f, "limits: violated: {violation}")?,
        }
        match &input.held {
            Some(hold) => writeln!(f, "held: {hold}")?,
            None => writeln!(f, "held: no")?,
        }
        match &input.clamp {
            Some(c) => writeln!(
                f,
                "server clamp: {} samples moved, max shift {}, rms shift {}",
                c.samples,
                sig6(c.max_shift),
                sig6(c.rms_shift)
            ),
            None => writeln!(f, "server clamp: none"),
        }
    }
}

/// `v` rounded to six significant digits, printed in its shortest form (`0.1 + 0.2` as
/// `0.3`, `1.125` as `1.125`).
pub fn sig6(v: f64) -> f64 {
    if !v.is_finite() {
        return v;
    }
    format!("{v:.5e}").parse().unwrap_or(v)
}

/// The limits that are set, as `u_max = 2, max_slew = 0.5`.
fn describe(limits: &Limits) -> String {
    let set: Vec<String> = [
        ("u_min", limits.u_min),
        ("u_max", limits.u_max),
        ("max_slew", limits.max_slew),
        ("max_change_rms", limits.max_change_rms),
    ]
    .into_iter()
    .filter_map(|(name, v)| v.map(|v| format!("{name} = {v}")))
    .chain(limits.boundary.map(|b| format!("boundary = {b}")))
    .chain(limits.rest().map(|r| format!("u_rest = {r}")))
    .collect();
    if set.is_empty() {
        "no limits given".to_string()
    } else {
        set.join(", ")
    }
}

/// Reads an input from a file: `ilc-client export`'s CSV (its `u` column, under a header
/// line), or whitespace-separated numbers, one sample per line or the bridge's own one-line
/// form. Lines starting with `#` are comments (a bridge's state file starts with one).
pub fn read_previous(path: &Path) -> Result<Vec<f64>, Error> {
    let text = std::fs::read_to_string(path).map_err(|source| Error::PreviousRead {
        path: path.to_path_buf(),
        source,
    })?;
    let bad = |line: usize, reason: String| Error::PreviousContent {
        path: path.to_path_buf(),
        line,
        reason,
    };
    let first = text
        .lines()
        .find(|l| !l.starts_with('#') && !l.trim().is_empty());
    if first.is_some_and(|l| l.contains(',')) {
        return read_csv_column(&text, "u", bad);
    }
    let mut values = Vec::new();
    for (i, line) in text.lines().enumerate() {
        if line.starts_with('#') {
            continue;
        }
        for word in line.split_whitespace() {
            values.push(number(word).map_err(|reason| bad(i + 1, reason))?);
        }
    }
    Ok(values)
}

/// The column `name` of a CSV text with a header line.
fn read_csv_column(
    text: &str,
    name: &str,
    bad: impl Fn(usize, String) -> Error,
) -> Result<Vec<f64>, Error> {
    let mut reader = csv::ReaderBuilder::new()
        .comment(Some(b'#'))
        .trim(csv::Trim::All)
        .from_reader(text.as_bytes());
    let line_of = |e: &csv::Error| e.position().map_or(0, |p| p.line() as usize);
    let headers = reader
        .headers()
        .map_err(|e| bad(line_of(&e), e.to_string()))?
        .clone();
    let Some(column) = headers.iter().position(|h| h == name) else {
        return Err(bad(
            1,
            format!(
                "a CSV with no `{name}` column (its columns: {})",
                headers.iter().collect::<Vec<_>>().join(",")
            ),
        ));
    };
    let mut values = Vec::new();
    for record in reader.records() {
        let record = record.map_err(|e| bad(line_of(&e), e.to_string()))?;
        let line = record.position().map_or(0, |p| p.line() as usize);
        let field = record
            .get(column)
            .ok_or_else(|| bad(line, format!("no `{name}` field")))?;
        values.push(number(field).map_err(|reason| bad(line, reason))?);
    }
    Ok(values)
}

fn number(word: &str) -> Result<f64, String> {
    let v: f64 = word
        .parse()
        .map_err(|_| format!("`{word}` is not a number"))?;
    if v.is_finite() {
        Ok(v)
    } else {
        Err(format!("{v} is not a finite number"))
    }
}

#[cfg(test)]
mod tests {
    use ilc_proto::{Boundary, ClampSummary, Hold, HoldReason};

    use super::*;

    fn next(u: Vec<f64>) -> NextInput {
        NextInput {
            axis: "x".into(),
            iteration: 7,
            u,
            gain: None,
            e_rms: None,
            clamp: None,
            held: None,
        }
    }

    #[test]
    fn a_passing_input_is_described_line_by_line() {
        let envelope = Envelope::new(&Limits {
            u_max: Some(2.0),
            max_slew: Some(1.0),
            ..Limits::default()
        })
        .unwrap();
        let mut input = next(vec![0.5, -0.25, -1.125]);
        input.clamp = Some(ClampSummary {
            samples: 2,
            max_shift: 0.25,
            rms_shift: 0.125,
        });
        let run = DryRun::new(input, &envelope, Some(vec![1.0, 0.25, -0.625]));
        assert!(run.passes());
        assert_eq!(
            run.to_string(),
            "axis x trial 7: 3 samples\n\
             max |u|: 1.125 at u[2]\n\
             max slew: 0.875 from u[1] to u[2]\n\
             rms change from previous: 0.5\n\
             limits: pass (u_max = 2, max_slew = 1)\n\
             held: no\n\
             server clamp: 2 samples moved, max shift 0.25, rms shift 0.125\n"
        );
    }

    #[test]
    fn a_violation_a_hold_and_a_missing_previous_input_are_said() {
        let envelope = Envelope::new(&Limits {
            u_max: Some(2.0),
            ..Limits::default()
        })
        .unwrap();
        let mut input = next(vec![1.0, 2.5]);
        input.held = Some(Hold {
            reason: HoldReason::Manual,
            trial: 6,
            rollback_to: None,
            unix_ms: 0,
        });
        let run = DryRun::new(input, &envelope, None);
        assert!(!run.passes());
        let text = run.to_string();
        assert!(
            text.contains("rms change from previous: no previous input given\n")
                && text.contains("limits: violated: u[1] = 2.5 is above u_max = 2\n")
                && text.contains("held: held by hand at trial 6\n")
                && text.contains("server clamp: none\n"),
            "{text}"
        );
        let run = DryRun::new(next(vec![]), &envelope, Some(vec![1.0]));
        assert_eq!(run.max_abs(), None);
        assert_eq!(run.rms_change(), Some(Err(1)));
    }

    /// The ramp, stepping 1.0 from its end back to its start against max_slew 0.01,
    /// and a trial that starts 1.0 away from rest: both refused across the boundary.
    #[test]
    fn the_slew_limit_holds_across_the_trial_boundary() {
        let ramp: Vec<f64> = (0..=100).map(|k| k as f64 / 100.0).collect();
        for (boundary, u_rest, want) in [
            (
                Boundary::Periodic,
                None,
                "u[N−1] − u[0] (periodic trials) = 1",
            ),
            (
                Boundary::FromRest,
                Some(1.0),
                "u[0] − u_rest (from rest) = -1",
            ),
        ] {
            let envelope = Envelope::new(&Limits {
                max_slew: Some(0.01 + 1e-12),
                boundary: Some(boundary),
                u_rest,
                ..Limits::default()
            })
            .unwrap();
            let run = DryRun::new(next(ramp.clone()), &envelope, None);
            assert!(!run.passes(), "{boundary}");
            let text = run.to_string();
            assert!(text.contains(want), "{text}");
        }
        let envelope = Envelope::new(&Limits {
            max_slew: Some(0.01 + 1e-12),
            boundary: Some(Boundary::FromRest),
            ..Limits::default()
        })
        .unwrap();
        let run = DryRun::new(next(vec![0.0, 0.005, 0.0]), &envelope, None);
        assert!(run.passes());
        let text = run.to_string();
        assert!(text.contains("boundary = from-rest, u_rest = 0)"), "{text}");
    }

    #[test]
    fn previous_inputs_are_read_one_per_line_and_bad_ones_named() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("prev.txt");
        std::fs::write(&path, "# from trial 6\n0.5\n-1e-3\n\n2\n").unwrap();
        assert_eq!(read_previous(&path).unwrap(), [0.5, -1e-3, 2.0]);
        std::fs::write(&path, "0.5\n1 oops\n").unwrap();
        let err = read_previous(&path).unwrap_err().to_string();
        assert!(
            err.ends_with("prev.txt, line 2: `oops` is not a number"),
            "{err}"
        );
        std::fs::write(&path, "nan\n").unwrap();
        let err = read_previous(&path).unwrap_err().to_string();
        assert!(err.contains("line 1: NaN is not a finite number"), "{err}");
        let err = read_previous(&dir.path().join("missing")).unwrap_err();
        assert!(matches!(err, Error::PreviousRead { .. }), "{err}");
    }

    #[test]
    fn exports_csv_is_read_by_its_u_column_and_a_bad_row_named() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("last.csv");
        std::fs::write(&path, "k,t_s,u\n0,0,0.5\n1,0.01,-1e-3\n2,0.02,2\n").unwrap();
        assert_eq!(read_previous(&path).unwrap(), [0.5, -1e-3, 2.0]);
        std::fs::write(&path, "k,t_s,u\n0,0,0.5\n1,0.01,oops\n").unwrap();
        let err = read_previous(&path).unwrap_err().to_string();
        assert!(err.ends_with("line 3: `oops` is not a number"), "{err}");
        std::fs::write(&path, "k,t_s,y\n0,0,0.5\n").unwrap();
        let err = read_previous(&path).unwrap_err().to_string();
        assert!(
            err.contains("no `u` column (its columns: k,t_s,y)"),
            "{err}"
        );
    }

    #[test]
    fn figures_have_six_significant_digits_and_no_limits_is_no_check() {
        assert_eq!(sig6(0.1 + 0.2).to_string(), "0.3");
        assert_eq!(sig6(1.23456789).to_string(), "1.23457");
        assert_eq!(sig6(-2.5e-7).to_string(), "-0.00000025");
        let envelope = Envelope::new(&Limits::default()).unwrap();
        let run = DryRun::new(next(vec![0.1 + 0.2]), &envelope, None);
        assert!(run.passes() && !run.checked());
        let text = run.to_string();
        assert!(text.contains("max |u|: 0.3 at u[0]\n"), "{text}");
        assert!(text.contains("limits: no limits checked"), "{text}");
    }
}
