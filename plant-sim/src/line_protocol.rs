//! The line protocols between [`ExecDrive`](crate::exec_drive::ExecDrive) and an external
//! drive program (plant-sim/README.md has both, with examples).
//!
//! Protocol 1: per trial, one line of N space-separated numbers each way (u in, y out).
//!
//! Protocol 2: the bridge's first line is [`GREETING`]; per trial it writes a [`TrialHeader`]
//! line and the u line, and the program answers the y line, any metadata lines (`status=`,
//! `failed`, `started_unix_ns=`, `timestamps=`, `message=`), then [`END`]. [`AnswerReader`]
//! reads that answer into a [`DriveReport`].
//!
//! Numbers are written with Rust's `{}` for f64, the shortest text that parses back to the
//! same bits, so nothing is lost in either direction. Any decimal or exponent form is read.

use std::fmt::{self, Write};
use std::path::Path;

use ilc_proto::{DriveReport, MAX_DRIVE_MESSAGE_LEN};

/// The first line the bridge sends in protocol 2, before any trial.
pub const GREETING: &str = "ilc-bridge 2";

/// The line that ends a protocol-2 answer.
pub const END: &str = "end";

/// The metadata keys a protocol-2 answer may carry, each at most once.
const KEYS: [&str; 5] = [
    "status",
    "failed",
    "started_unix_ns",
    "timestamps",
    "message",
];

/// The line before each trial's input in protocol 2:
/// `trial axis=x iteration=12 n=2000 t=0.001 reference=/tmp/…/x.reference.csv`, then
/// ` task=b` when the bridge runs a named task. Every field is `key=value` with no spaces in
/// the value (a task name has none: [`ilc_proto::validate_task_name`]), so `line.split()`
/// and one split at `=` read it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrialHeader<'a> {
    pub axis: &'a str,
    pub iteration: u64,
    /// Samples in this trial's input (and in the answer's y and timestamps).
    pub n: usize,
    /// Sample period T in seconds.
    pub sample_period: f64,
    /// The axis's reference as CSV (`t,r`), written once by the bridge.
    pub reference: &'a Path,
    /// The task the bridge runs (`bridge --task`); `None`: the axis's current one, unnamed.
    pub task: Option<&'a str>,
}

impl fmt::Display for TrialHeader<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "trial axis={} iteration={} n={} t={} reference={}",
            self.axis,
            self.iteration,
            self.n,
            self.sample_period,
            self.reference.display()
        )?;
        match self.task {
            Some(task) => write!(f, " task={task}"),
            None => Ok(()),
        }
    }
}

/// `values` as one line of space-separated numbers, without the newline.
pub fn format_line(values: &[f64]) -> String {
    let mut line = String::with_capacity(values.len() * 20);
    for (i, v) in values.iter().enumerate() {
        if i > 0 {
            line.push(' ');
        }
        write!(line, "{v}").expect("writing to a String cannot fail");
    }
    line
}

/// Parses one line of exactly `n` finite numbers separated by whitespace. The error says
/// what was wrong, for the caller to wrap with the trial number.
pub fn parse_line(line: &str, n: usize) -> Result<Vec<f64>, String> {
    let mut values = Vec::with_capacity(n);
    for (i, word) in line.split_whitespace().enumerate() {
        let v: f64 = word
            .parse()
            .map_err(|_| format!("value {} `{}` is not a number", i + 1, shorten(word)))?;
        if !v.is_finite() {
            return Err(format!("value {} is {v}, not a finite number", i + 1));
        }
        values.push(v);
    }
    if values.len() != n {
        return Err(format!(
            "expected {n} numbers on the line, got {}",
            values.len()
        ));
    }
    Ok(values)
}

/// A complete protocol-2 answer.
#[derive(Debug, Clone, PartialEq)]
pub struct Answer {
    pub y: Vec<f64>,
    /// `None` when the program sent no metadata at all, as a protocol-1 drive would.
    pub report: Option<DriveReport>,
}

/// Reads one protocol-2 answer a line at a time: the y line, metadata lines, `end`.
#[derive(Debug)]
pub struct AnswerReader {
    n: usize,
    /// Lines taken so far.
    lines: usize,
    y: Vec<f64>,
    report: DriveReport,
    given: Vec<&'static str>,
}

impl AnswerReader {
    /// A reader for the answer to a trial of `n` samples.
    pub fn new(n: usize) -> Self {
        AnswerReader {
            n,
            lines: 0,
            y: Vec::new(),
            report: DriveReport::default(),
            given: Vec::new(),
        }
    }

    /// Takes the answer's next line (with or without its newline); `Some` once `end`
    /// completes the answer. An error names the line by its number in the answer (the y
    /// line is 1) and quotes its start; after one the answer cannot be completed.
    pub fn take(&mut self, line: &str) -> Result<Option<Answer>, String> {
        self.lines += 1;
        let line = line.trim();
        self.read(line)
            .map_err(|reason| format!("line {} (`{}`): {reason}", self.lines, shorten(line)))
    }

    fn read(&mut self, line: &str) -> Result<Option<Answer>, String> {
        let (key, value) = match line.split_once('=') {
            Some((key, value)) => (key, Some(value)),
            None => (line, None),
        };
        if self.lines == 1 {
            if key == END || KEYS.contains(&key) {
                return Err(format!(
                    "expected the {} output samples before any metadata",
                    self.n
                ));
            }
            self.y = parse_line(line, self.n)?;
            return Ok(None);
        }
        if line.is_empty() {
            return Err(
                "an empty line; metadata is `KEY=VALUE` or `failed`, and `end` ends the answer"
                    .into(),
            );
        }
        if key == END {
            if value.is_some() {
                return Err("`end` takes no value".into());
            }
            let report = (!self.given.is_empty()).then(|| std::mem::take(&mut self.report));
            return Ok(Some(Answer {
                y: std::mem::take(&mut self.y),
                report,
            }));
        }
        let Some(&key) = KEYS.iter().find(|k| **k == key) else {
            return Err(format!(
                "unknown metadata `{}` (known: {}; `{END}` ends the answer)",
                shorten(key),
                KEYS.join(", ")
            ));
        };
        if self.given.contains(&key) {
            return Err(format!("`{key}` given twice"));
        }
        self.given.push(key);
        match (key, value) {
            ("failed", None) => self.report.failed = true,
            ("failed", Some(_)) => return Err("`failed` takes no value".into()),
            (key, None) => return Err(format!("`{key}` needs a value: `{key}=…`")),
            ("status", Some(v)) => self.report.status = parse_status(v)?,
            ("started_unix_ns", Some(v)) => {
                self.report.started_unix_ns = Some(v.parse().map_err(|_| {
                    format!(
                        "started_unix_ns `{}` is not a whole number of nanoseconds",
                        shorten(v)
                    )
                })?)
            }
            ("timestamps", Some(v)) => self.report.timestamps = Some(parse_timestamps(v, self.n)?),
            ("message", Some(v)) => {
                if v.len() > MAX_DRIVE_MESSAGE_LEN {
                    return Err(format!(
                        "message is {} bytes, more than {MAX_DRIVE_MESSAGE_LEN}",
                        v.len()
                    ));
                }
                self.report.message = v.to_string();
            }
            _ => unreachable!("every key in KEYS is handled"),
        }
        Ok(None)
    }
}

/// A status word: a u32 in decimal or, after `0x`, in hex.
fn parse_status(v: &str) -> Result<u32, String> {
    let parsed = match v.strip_prefix("0x").or_else(|| v.strip_prefix("0X")) {
        Some(hex) => u32::from_str_radix(hex, 16),
        None => v.parse(),
    };
    parsed.map_err(|_| {
        format!(
            "status `{}` is not a 32-bit status word (decimal, or hex after 0x)",
            shorten(v)
        )
    })
}

/// `n` finite, non-decreasing seconds since the trigger.
fn parse_timestamps(v: &str, n: usize) -> Result<Vec<f64>, String> {
    let t = parse_line(v, n).map_err(|e| format!("timestamps: {e}"))?;
    if let Some(k) = (1..t.len()).find(|&k| t[k] < t[k - 1]) {
        return Err(format!(
            "timestamps: value {} ({}) is before value {} ({}); they must not decrease",
            k + 1,
            t[k],
            k,
            t[k - 1]
        ));
    }
    Ok(t)
}

/// Enough of a bad word to recognise it without flooding the log.
fn shorten(word: &str) -> String {
    const MAX: usize = 40;
    if word.chars().count() <= MAX {
        word.to_string()
    } else {
        format!("{}…", word.chars().take(MAX).collect::<String>())
    }
}

#[cfg(test)]
mod tests {
    use std::path::PathBuf;

    use super::*;

    #[test]
    fn format_then_parse_is_bit_exact() {
        let values = [
            0.0,
            -0.0,
            1.0 / 3.0,
            -2.5e-300,
            f64::MIN_POSITIVE,
            5e-324,
            f64::MAX,
            f64::MIN,
            std::f64::consts::PI,
            123_456_789.012_345_67,
            0.1 + 0.2,
        ];
        let line = format_line(&values);
        assert!(!line.contains('\n'));
        let back = parse_line(&line, values.len()).unwrap();
        for (a, b) in values.iter().zip(&back) {
            assert_eq!(a.to_bits(), b.to_bits(), "{a} came back as {b}");
        }
    }

    #[test]
    fn parse_accepts_other_spellings_and_surrounding_whitespace() {
        let got = parse_line("  1e-3\t-2.50E+1 7 \r\n", 3).unwrap();
        assert_eq!(got, [1e-3, -25.0, 7.0]);
        assert_eq!(parse_line("", 0).unwrap(), Vec::<f64>::new());
    }

    #[test]
    fn parse_names_what_is_wrong() {
        let err = parse_line("1 2", 3).unwrap_err();
        assert_eq!(err, "expected 3 numbers on the line, got 2");
        let err = parse_line("1 2 3 4", 3).unwrap_err();
        assert_eq!(err, "expected 3 numbers on the line, got 4");
        let err = parse_line("1 abc 3", 3).unwrap_err();
        assert_eq!(err, "value 2 `abc` is not a number");
        let err = parse_line("1 2 NaN", 3).unwrap_err();
        assert_eq!(err, "value 3 is NaN, not a finite number");
        let err = parse_line("inf 2 3", 3).unwrap_err();
        assert_eq!(err, "value 1 is inf, not a finite number");
    }

    /// The text of the fenced block after `<!-- pinned: NAME -->` in plant-sim/README.md.
    fn readme_block(name: &str) -> &'static str {
        let readme = include_str!("../README.md");
        let marker = format!("<!-- pinned: {name} -->");
        let after = &readme[readme
            .find(&marker)
            .unwrap_or_else(|| panic!("no {marker}"))..];
        let start = after.find("```").unwrap();
        let body = &after[start..];
        let body = &body[body.find('\n').unwrap() + 1..];
        &body[..body.find("```").unwrap()]
    }

    /// Feeds `text` line by line; the answer, or the first error.
    fn read_answer(text: &str, n: usize) -> Result<Answer, String> {
        let mut reader = AnswerReader::new(n);
        for line in text.lines() {
            if let Some(answer) = reader.take(line)? {
                return Ok(answer);
            }
        }
        Err("no `end`".into())
    }

    #[test]
    fn the_readme_exchange_is_what_the_bridge_writes_and_reads() {
        let sent: Vec<&str> = readme_block("v2-bridge-sends").lines().collect();
        let reference = PathBuf::from("/tmp/ilc-bridge-Xq3a/x.reference.csv");
        let header = TrialHeader {
            axis: "x",
            iteration: 12,
            n: 4,
            sample_period: 0.001,
            reference: &reference,
            task: None,
        };
        let u = [0.0, 0.25, 0.5, 0.25];
        assert_eq!(
            sent,
            [GREETING, &header.to_string(), &format_line(&u)],
            "README's bridge lines"
        );
        let with_task = readme_block("v2-bridge-header-task");
        let header = TrialHeader {
            task: Some("place"),
            ..header
        };
        assert_eq!(
            with_task.trim_end(),
            header.to_string(),
            "README's task header"
        );

        let answer = read_answer(readme_block("v2-drive-answers"), 4).unwrap();
        assert_eq!(answer.y, [0.0, 0.125, 0.25, 0.125]);
        assert_eq!(
            answer.report,
            Some(DriveReport {
                status: 0x0011,
                failed: true,
                started_unix_ns: Some(1_765_796_400_000_000_000),
                timestamps: Some(vec![0.0, 0.001, 0.002, 0.003]),
                message: "following error 0.8 mm at sample 2".into(),
            })
        );

        let plain = read_answer(readme_block("v2-drive-answers-plain"), 4).unwrap();
        assert_eq!(plain.y, [0.0, 0.125, 0.25, 0.125]);
        assert_eq!(plain.report, None, "no metadata is no report");
    }

    #[test]
    fn status_words_are_decimal_or_hex() {
        for (text, want) in [
            ("status=0x0001", 1),
            ("status=0XfFfF", 0xffff),
            ("status=17", 17),
            ("status=4294967295", u32::MAX),
            ("status=0x0", 0),
        ] {
            let answer = read_answer(&format!("1\n{text}\nend\n"), 1).unwrap();
            assert_eq!(answer.report.unwrap().status, want, "{text}");
        }
    }

    #[test]
    fn bad_metadata_is_an_error_naming_the_line() {
        let cases = [
            (
                "1 2\nstatus=0xZZ\nend",
                "line 2 (`status=0xZZ`): status `0xZZ` is not a 32-bit status word (decimal, or hex after 0x)",
            ),
            (
                "1 2\nstatus=4294967296\nend",
                "line 2 (`status=4294967296`): status `4294967296` is not a 32-bit status word (decimal, or hex after 0x)",
            ),
            (
                "1 2\nfailed\nstatus=-1\nend",
                "line 3 (`status=-1`): status `-1` is not a 32-bit status word (decimal, or hex after 0x)",
            ),
            ("1 2\nfailed\nfailed\nend", "line 3 (`failed`): `failed` given twice"),
            ("1 2\nfailed=yes\nend", "line 2 (`failed=yes`): `failed` takes no value"),
            ("1 2\nstatus\nend", "line 2 (`status`): `status` needs a value: `status=…`"),
            ("1 2\nend=1", "line 2 (`end=1`): `end` takes no value"),
            (
                "1 2\nstatsu=1\nend",
                "line 2 (`statsu=1`): unknown metadata `statsu` (known: status, failed, \
                 started_unix_ns, timestamps, message; `end` ends the answer)",
            ),
            (
                "1 2\n\nend",
                "line 2 (``): an empty line; metadata is `KEY=VALUE` or `failed`, and `end` ends the answer",
            ),
            (
                "1 2\nstarted_unix_ns=1.5e18\nend",
                "line 2 (`started_unix_ns=1.5e18`): started_unix_ns `1.5e18` is not a whole number of nanoseconds",
            ),
            (
                "1 2\ntimestamps=0\nend",
                "line 2 (`timestamps=0`): timestamps: expected 2 numbers on the line, got 1",
            ),
            (
                "1 2\ntimestamps=0 nan\nend",
                "line 2 (`timestamps=0 nan`): timestamps: value 2 is NaN, not a finite number",
            ),
            (
                "1 2\ntimestamps=0.002 0.001\nend",
                "line 2 (`timestamps=0.002 0.001`): timestamps: value 2 (0.001) is before value 1 (0.002); they must not decrease",
            ),
            ("end", "line 1 (`end`): expected the 2 output samples before any metadata"),
            (
                "status=1\n1 2\nend",
                "line 1 (`status=1`): expected the 2 output samples before any metadata",
            ),
            ("1 2 3\nend", "line 1 (`1 2 3`): expected 2 numbers on the line, got 3"),
            ("1 x\nend", "line 1 (`1 x`): value 2 `x` is not a number"),
        ];
        for (text, want) in cases {
            assert_eq!(read_answer(text, 2).unwrap_err(), want, "{text:?}");
        }
    }

    #[test]
    fn a_message_may_hold_anything_up_to_its_limit() {
        let longest = "é".repeat(MAX_DRIVE_MESSAGE_LEN / 2);
        let answer = read_answer(&format!("1\nmessage={longest}\nend"), 1).unwrap();
        assert_eq!(answer.report.unwrap().message, longest);
        let answer = read_answer("1\nmessage=a=b, c \t\nend", 1).unwrap();
        assert_eq!(answer.report.unwrap().message, "a=b, c");
        let answer = read_answer("1\nmessage=\nend", 1).unwrap();
        assert_eq!(answer.report.unwrap(), DriveReport::default());
        let err = read_answer(&format!("1\nmessage={longest}x\nend"), 1).unwrap_err();
        assert!(
            err.starts_with("line 2 (`message=éé")
                && err.ends_with("): message is 257 bytes, more than 256"),
            "{err}"
        );
    }

    #[test]
    fn equal_timestamps_are_allowed_and_crlf_lines_read() {
        let answer = read_answer("1 2\r\ntimestamps=0.5 0.5\r\nend\r\n", 2).unwrap();
        assert_eq!(answer.y, [1.0, 2.0]);
        assert_eq!(answer.report.unwrap().timestamps, Some(vec![0.5, 0.5]));
    }
}
