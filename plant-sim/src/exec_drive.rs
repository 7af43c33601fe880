//! A bridge to a real drive: an external program spoken to over the line protocol.
//!
//! The program is started once with `sh -c CMD` and kept running. For every trial it gets one
//! line of N numbers (the input u) on stdin and must answer with one line of N numbers (the
//! measured output y) on stdout. Its stderr is passed through for its own logging.

use std::io::{BufRead, BufReader, Write};
use std::process::{Child, ChildStdin, Command, ExitStatus, Stdio};
use std::sync::mpsc::{self, Receiver, RecvTimeoutError};
use std::thread;
use std::time::{Duration, Instant};

use crate::drive::{Drive, Measured};
use crate::line_protocol::{format_line, parse_line};
use crate::Error;

/// How long a program that closed its stdout gets to exit before it is reported as having
/// closed it, and how long it gets to exit after its stdin is closed before it is killed.
const EXIT_GRACE: Duration = Duration::from_secs(1);

pub struct ExecDrive {
    command: String,
    child: Child,
    /// `None` once closed on drop.
    stdin: Option<ChildStdin>,
    /// Lines of the program's stdout, read on their own thread so a wait can time out;
    /// `Ok(None)` at end of file.
    lines: Receiver<std::io::Result<Option<String>>>,
    trial_timeout: Option<Duration>,
    /// Set when an answer came too late: a later line could belong to the old trial.
    timed_out: bool,
}

impl ExecDrive {
    /// Starts `sh -c command` with `ILC_AXIS` set to `axis` in its environment.
    pub fn spawn(command: &str, axis: &str) -> Result<Self, Error> {
        let mut child = Command::new("sh")
            .arg("-c")
            .arg(command)
            .env("ILC_AXIS", axis)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .map_err(|e| Error::DriveSpawn {
                command: command.to_string(),
                reason: e.to_string(),
            })?;
        let stdin = child.stdin.take().expect("stdin is piped");
        let mut stdout = BufReader::new(child.stdout.take().expect("stdout is piped"));
        let (tx, lines) = mpsc::channel();
        thread::spawn(move || loop {
            let mut line = String::new();
            let read = stdout.read_line(&mut line).map(|n| (n > 0).then_some(line));
            let last = !matches!(read, Ok(Some(_)));
            if tx.send(read).is_err() || last {
                return;
            }
        });
        Ok(ExecDrive {
            command: command.to_string(),
            child,
            stdin: Some(stdin),
            lines,
            trial_timeout: None,
            timed_out: false,
        })
    }

    /// Fails a trial whose answer takes longer than `timeout`; `None` waits for ever (the
    /// default, for drives whose trials have no known bound).
    pub fn with_trial_timeout(mut self, timeout: Option<Duration>) -> Self {
        self.trial_timeout = timeout;
        self
    }

    fn error(&self, trial: u64, reason: impl std::fmt::Display) -> Error {
        Error::Drive {
            trial,
            reason: format!("drive program `{}`: {reason}", self.command),
        }
    }

    /// Why the program stopped talking: its exit status if it has exited.
    fn gone(&mut self) -> String {
        match wait_for_exit(&mut self.child, EXIT_GRACE) {
            Some(status) => format!("exited ({status})"),
            None => "closed its stdout".to_string(),
        }
    }
}

impl Drive for ExecDrive {
    fn run_trial(&mut self, iteration: u64, u: &[f64]) -> Result<Measured, Error> {
        let mut line = format_line(u);
        line.push('\n');
        let stdin = self.stdin.as_mut().expect("stdin is open until drop");
        if let Err(e) = stdin
            .write_all(line.as_bytes())
            .and_then(|()| stdin.flush())
        {
            let why = self.gone();
            return Err(self.error(iteration, format!("cannot send the input ({e}): {why}")));
        }
        let answer = match self.trial_timeout {
            _ if self.timed_out => {
                return Err(self.error(iteration, "an earlier trial timed out; restart the bridge"))
            }
            Some(timeout) => self.lines.recv_timeout(timeout),
            None => self
                .lines
                .recv()
                .map_err(|_| RecvTimeoutError::Disconnected),
        };
        match answer {
            Ok(Ok(Some(line))) => match parse_line(&line, u.len()) {
                Ok(y) => Ok(Measured { y, y_clean: None }),
                Err(reason) => Err(self.error(iteration, format!("bad output line: {reason}"))),
            },
            Ok(Ok(None)) | Err(RecvTimeoutError::Disconnected) => {
                let why = self.gone();
                Err(self.error(iteration, format!("{why} before answering")))
            }
            Ok(Err(e)) => Err(self.error(iteration, format!("cannot read its output: {e}"))),
            Err(RecvTimeoutError::Timeout) => {
                self.timed_out = true;
                let ms = self.trial_timeout.unwrap_or_default().as_millis();
                Err(self.error(iteration, format!("no answer within {ms} ms")))
            }
        }
    }
}

impl Drop for ExecDrive {
    /// Closing stdin asks the program to finish; one that does not is killed.
    fn drop(&mut self) {
        drop(self.stdin.take());
        if wait_for_exit(&mut self.child, EXIT_GRACE).is_none() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

fn wait_for_exit(child: &mut Child, grace: Duration) -> Option<ExitStatus> {
    let deadline = Instant::now() + grace;
    loop {
        match child.try_wait() {
            Ok(Some(status)) => return Some(status),
            Ok(None) if Instant::now() < deadline => thread::sleep(Duration::from_millis(10)),
            _ => return None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Echoes every number times two.
    const DOUBLER: &str = "python3 -u -c 'import sys\nfor line in sys.stdin:\n    print(\" \".join(repr(2 * float(v)) for v in line.split()))'";

    #[test]
    fn a_script_answers_each_trial_with_its_numbers() {
        let mut drive = ExecDrive::spawn(DOUBLER, "x").unwrap();
        for trial in 1..=3 {
            let u = [0.5, -1.25, trial as f64, 1e-3];
            let out = drive.run_trial(trial, &u).unwrap();
            let expect: Vec<f64> = u.iter().map(|v| 2.0 * v).collect();
            assert_eq!(out.y, expect);
            assert_eq!(out.y_clean, None);
        }
    }

    #[test]
    fn the_program_sees_its_axis_in_the_environment() {
        let script = r#"while read -r line; do echo "$ILC_AXIS_NUM"; done"#;
        let mut drive =
            ExecDrive::spawn(&format!("ILC_AXIS_NUM=${{#ILC_AXIS}}; {script}"), "abc").unwrap();
        assert_eq!(drive.run_trial(1, &[0.0]).unwrap().y, [3.0]);
    }

    #[test]
    fn wrong_count_is_an_error_naming_the_trial() {
        let mut drive =
            ExecDrive::spawn(r#"while read -r line; do echo "1 2"; done"#, "x").unwrap();
        let err = drive
            .run_trial(7, &[0.0, 0.0, 0.0])
            .unwrap_err()
            .to_string();
        assert!(err.starts_with("trial 7: "), "{err}");
        assert!(
            err.contains("expected 3 numbers on the line, got 2"),
            "{err}"
        );
    }

    #[test]
    fn unparsable_or_nan_output_is_an_error() {
        let mut drive =
            ExecDrive::spawn(r#"while read -r line; do echo "1 oops"; done"#, "x").unwrap();
        let err = drive.run_trial(2, &[0.0, 0.0]).unwrap_err().to_string();
        assert!(err.contains("value 2 `oops` is not a number"), "{err}");
        let mut drive =
            ExecDrive::spawn(r#"while read -r line; do echo "nan 1"; done"#, "x").unwrap();
        let err = drive.run_trial(2, &[0.0, 0.0]).unwrap_err().to_string();
        assert!(err.contains("value 1 is NaN"), "{err}");
    }

    #[test]
    fn a_program_that_exits_is_an_error_with_its_status() {
        let mut drive = ExecDrive::spawn("read -r line; exit 3", "x").unwrap();
        let err = drive.run_trial(5, &[1.0]).unwrap_err().to_string();
        assert!(err.starts_with("trial 5: "), "{err}");
        assert!(err.contains("exited") && err.contains('3'), "{err}");
        // Later trials keep failing instead of hanging.
        assert!(drive.run_trial(6, &[1.0]).is_err());
    }

    #[test]
    fn a_program_too_slow_to_answer_times_out() {
        let mut drive = ExecDrive::spawn("read -r line; exec sleep 30", "x")
            .unwrap()
            .with_trial_timeout(Some(Duration::from_millis(200)));
        let err = drive.run_trial(4, &[1.0]).unwrap_err().to_string();
        assert!(
            err.starts_with("trial 4: ") && err.contains("no answer within 200 ms"),
            "{err}"
        );
        let err = drive.run_trial(5, &[1.0]).unwrap_err().to_string();
        assert!(err.contains("an earlier trial timed out"), "{err}");
    }

    #[test]
    fn a_python_drive_round_trips_full_precision() {
        let script = "python3 -u -c 'import sys\nfor line in sys.stdin:\n    print(\" \".join(repr(float(v)) for v in line.split()))'";
        let mut drive = ExecDrive::spawn(script, "x").unwrap();
        let u = [1.0 / 3.0, -2.5e-300, 0.1 + 0.2, 5e-324];
        let y = drive.run_trial(1, &u).unwrap().y;
        for (a, b) in u.iter().zip(&y) {
            assert_eq!(a.to_bits(), b.to_bits(), "{a} came back as {b}");
        }
    }
}
