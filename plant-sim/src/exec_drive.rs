//! A bridge to a real drive: an external program spoken to over a line protocol.
//!
//! The program is started once with `sh -c CMD` and kept running. For every trial it gets
//! the input u on stdin and must answer with the measured output y on stdout: one line of N
//! numbers each way in protocol 1; in protocol 2 a greeting first, then per trial a header
//! line before u, and y, metadata and `end` back (see [`crate::line_protocol`]). Its stderr
//! is passed through for its own logging.

use std::io::{BufRead, BufReader, Write};
use std::process::{Child, ChildStdin, Command, ExitStatus, Stdio};
use std::sync::mpsc::{self, Receiver, RecvTimeoutError};
use std::thread;
use std::time::{Duration, Instant};

use crate::drive::{Drive, Measured};
use crate::line_protocol::{format_line, parse_line, AnswerReader, TrialHeader, GREETING};
use crate::reference_file::ReferenceFile;
use crate::Error;

/// How long a program that closed its stdout gets to exit before it is reported as having
/// closed it, and how long it gets to exit after its stdin is closed before it is killed.
const EXIT_GRACE: Duration = Duration::from_secs(1);

/// The line protocol a drive program speaks.
#[derive(Debug)]
pub enum Protocol {
    /// One line of numbers each way per trial.
    V1,
    /// A greeting, a header before each trial naming this reference file, and answers
    /// with metadata.
    V2(ReferenceFile),
}

pub struct ExecDrive {
    command: String,
    axis: String,
    /// The task the bridge runs, named in protocol 2's header; `None`: the axis's current one.
    task: Option<String>,
    protocol: Protocol,
    child: Child,
    /// `None` once closed on drop.
    stdin: Option<ChildStdin>,
    /// Lines of the program's stdout, read on their own thread so a wait can time out;
    /// `Ok(None)` at end of file.
    lines: Receiver<std::io::Result<Option<String>>>,
    trial_timeout: Option<Duration>,
    /// Set when an answer came too late or broke off: a later line could belong to the old
    /// trial, so no further trial is driven.
    out_of_step: Option<&'static str>,
    /// Whether the program has answered a trial yet.
    answered: bool,
}

impl ExecDrive {
    /// Starts `sh -c command` with `ILC_AXIS` set to `axis` in its environment; in protocol
    /// 2 the greeting goes to it at once.
    pub fn spawn(command: &str, axis: &str, protocol: Protocol) -> Result<Self, Error> {
        let spawn_error = |reason: String| Error::DriveSpawn {
            command: command.to_string(),
            reason,
        };
        let mut child = Command::new("sh")
            .arg("-c")
            .arg(command)
            .env("ILC_AXIS", axis)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .map_err(|e| spawn_error(e.to_string()))?;
        let mut stdin = child.stdin.take().expect("stdin is piped");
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
        if let Protocol::V2(_) = protocol {
            if let Err(e) = writeln!(stdin, "{GREETING}").and_then(|()| stdin.flush()) {
                let _ = child.kill();
                let _ = child.wait();
                return Err(spawn_error(format!("cannot send it `{GREETING}`: {e}")));
            }
        }
        Ok(ExecDrive {
            command: command.to_string(),
            axis: axis.to_string(),
            task: None,
            protocol,
            child,
            stdin: Some(stdin),
            lines,
            trial_timeout: None,
            out_of_step: None,
            answered: false,
        })
    }

    /// Fails a trial whose answer takes longer than `timeout`; `None` waits for ever (the
    /// default, for drives whose trials have no known bound).
    pub fn with_trial_timeout(mut self, timeout: Option<Duration>) -> Self {
        self.trial_timeout = timeout;
        self
    }

    /// Names `task` in each protocol-2 header (`task=NAME`): the task the bridge runs.
    pub fn with_task(mut self, task: Option<String>) -> Self {
        self.task = task;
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

    /// For a program gone before its first answer in protocol 2: the likely reason.
    fn hint(&self) -> String {
        match self.protocol {
            Protocol::V2(_) if !self.answered => format!(
                "; a protocol-1 program takes the greeting `{GREETING}` for an input: run the \
                 bridge with --protocol 1"
            ),
            _ => String::new(),
        }
    }

    /// The trial's header and input, as written to the program.
    fn request(&self, iteration: u64, u: &[f64]) -> Result<String, Error> {
        let mut text = String::new();
        if let Protocol::V2(reference) = &self.protocol {
            if u.len() != reference.len() {
                return Err(self.error(
                    iteration,
                    format!(
                        "the input has {} samples but the axis's reference {} has {}; was the \
                         axis created again? restart the bridge",
                        u.len(),
                        reference.path().display(),
                        reference.len()
                    ),
                ));
            }
            let header = TrialHeader {
                axis: &self.axis,
                iteration,
                n: u.len(),
                sample_period: reference.sample_period(),
                reference: reference.path(),
                task: self.task.as_deref(),
            };
            text = format!("{header}\n");
        }
        text.push_str(&format_line(u));
        text.push('\n');
        Ok(text)
    }

    /// The next line of the answer to trial `iteration`, waiting until `deadline` at most.
    /// `started` says whether part of the answer has come already, for the error.
    fn answer_line(
        &mut self,
        iteration: u64,
        deadline: Option<Instant>,
        started: bool,
    ) -> Result<String, Error> {
        let answer = match deadline {
            Some(deadline) => self
                .lines
                .recv_timeout(deadline.saturating_duration_since(Instant::now())),
            None => self
                .lines
                .recv()
                .map_err(|_| RecvTimeoutError::Disconnected),
        };
        let reason = match answer {
            Ok(Ok(Some(line))) => return Ok(line),
            Ok(Ok(None)) | Err(RecvTimeoutError::Disconnected) => {
                let why = self.gone();
                if started {
                    format!("{why} before ending its answer with `end`")
                } else {
                    format!("{why} before answering{}", self.hint())
                }
            }
            Ok(Err(e)) => format!("cannot read its output: {e}"),
            Err(RecvTimeoutError::Timeout) => {
                self.out_of_step = Some("an earlier trial timed out");
                let ms = self.trial_timeout.unwrap_or_default().as_millis();
                format!("no answer within {ms} ms")
            }
        };
        Err(self.error(iteration, reason))
    }
}

impl Drive for ExecDrive {
    fn run_trial(&mut self, iteration: u64, u: &[f64]) -> Result<Measured, Error> {
        if let Some(why) = self.out_of_step {
            return Err(self.error(iteration, format!("{why}; restart the bridge")));
        }
        let request = self.request(iteration, u)?;
        let stdin = self.stdin.as_mut().expect("stdin is open until drop");
        if let Err(e) = stdin
            .write_all(request.as_bytes())
            .and_then(|()| stdin.flush())
        {
            let why = self.gone();
            let hint = self.hint();
            return Err(self.error(
                iteration,
                format!("cannot send the input ({e}): {why}{hint}"),
            ));
        }
        let deadline = self.trial_timeout.map(|t| Instant::now() + t);
        let measured = match self.protocol {
            Protocol::V1 => {
                let line = self.answer_line(iteration, deadline, false)?;
                match parse_line(&line, u.len()) {
                    Ok(y) => Measured {
                        y,
                        y_clean: None,
                        drive: None,
                    },
                    Err(reason) => {
                        return Err(self.error(iteration, format!("bad output line: {reason}")))
                    }
                }
            }
            Protocol::V2(_) => {
                let mut reader = AnswerReader::new(u.len());
                let mut started = false;
                loop {
                    let line = self.answer_line(iteration, deadline, started)?;
                    started = true;
                    match reader.take(&line) {
                        Ok(None) => continue,
                        Ok(Some(answer)) => {
                            break Measured {
                                y: answer.y,
                                y_clean: None,
                                drive: answer.report,
                            }
                        }
                        Err(reason) => {
                            self.out_of_step = Some("an earlier answer was malformed");
                            return Err(self.error(iteration, format!("bad answer {reason}")));
                        }
                    }
                }
            }
        };
        self.answered = true;
        Ok(measured)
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
    use std::path::Path;

    use ilc_proto::DriveReport;

    use super::*;

    /// A reference of `n` samples at 1 ms in `dir`, for protocol 2.
    fn v2(dir: &Path, n: usize) -> Protocol {
        let values: Vec<f64> = (0..n).map(|k| k as f64).collect();
        Protocol::V2(ReferenceFile::write_samples("x", 1e-3, &values, Some(dir)).unwrap())
    }

    /// Echoes every number times two.
    const DOUBLER: &str = "python3 -u -c 'import sys\nfor line in sys.stdin:\n    print(\" \".join(repr(2 * float(v)) for v in line.split()))'";

    #[test]
    fn a_script_answers_each_trial_with_its_numbers() {
        let mut drive = ExecDrive::spawn(DOUBLER, "x", Protocol::V1).unwrap();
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
        let mut drive = ExecDrive::spawn(
            &format!("ILC_AXIS_NUM=${{#ILC_AXIS}}; {script}"),
            "abc",
            Protocol::V1,
        )
        .unwrap();
        assert_eq!(drive.run_trial(1, &[0.0]).unwrap().y, [3.0]);
    }

    #[test]
    fn wrong_count_is_an_error_naming_the_trial() {
        let mut drive = ExecDrive::spawn(
            r#"while read -r line; do echo "1 2"; done"#,
            "x",
            Protocol::V1,
        )
        .unwrap();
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
        let mut drive = ExecDrive::spawn(
            r#"while read -r line; do echo "1 oops"; done"#,
            "x",
            Protocol::V1,
        )
        .unwrap();
        let err = drive.run_trial(2, &[0.0, 0.0]).unwrap_err().to_string();
        assert!(err.contains("value 2 `oops` is not a number"), "{err}");
        let mut drive = ExecDrive::spawn(
            r#"while read -r line; do echo "nan 1"; done"#,
            "x",
            Protocol::V1,
        )
        .unwrap();
        let err = drive.run_trial(2, &[0.0, 0.0]).unwrap_err().to_string();
        assert!(err.contains("value 1 is NaN"), "{err}");
    }

    #[test]
    fn a_program_that_exits_is_an_error_with_its_status() {
        let mut drive = ExecDrive::spawn("read -r line; exit 3", "x", Protocol::V1).unwrap();
        let err = drive.run_trial(5, &[1.0]).unwrap_err().to_string();
        assert!(err.starts_with("trial 5: "), "{err}");
        assert!(err.contains("exited") && err.contains('3'), "{err}");
        // Later trials keep failing instead of hanging.
        assert!(drive.run_trial(6, &[1.0]).is_err());
    }

    #[test]
    fn a_program_too_slow_to_answer_times_out() {
        let mut drive = ExecDrive::spawn("read -r line; exec sleep 30", "x", Protocol::V1)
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
        let mut drive = ExecDrive::spawn(script, "x", Protocol::V1).unwrap();
        let u = [1.0 / 3.0, -2.5e-300, 0.1 + 0.2, 5e-324];
        let y = drive.run_trial(1, &u).unwrap().y;
        for (a, b) in u.iter().zip(&y) {
            assert_eq!(a.to_bits(), b.to_bits(), "{a} came back as {b}");
        }
    }

    /// A protocol-2 program that logs every line it is given to `log` and answers y = u,
    /// then the metadata lines `meta` (shell words), then `end`.
    fn v2_echo(log: &Path, meta: &str) -> String {
        format!(
            "read -r greeting; printf '%s\\n' \"$greeting\" >> '{log}'; \
             while read -r header; do read -r u; printf '%s\\n%s\\n' \"$header\" \"$u\" >> '{log}'; \
             echo \"$u\"; for m in {meta}; do echo \"$m\"; done; echo end; done",
            log = log.display()
        )
    }

    #[test]
    fn protocol_2_greets_sends_a_header_per_trial_and_reads_the_metadata() {
        let dir = tempfile::tempdir().unwrap();
        let log = dir.path().join("log");
        let protocol = v2(dir.path(), 3);
        let reference = match &protocol {
            Protocol::V2(file) => file.path().display().to_string(),
            Protocol::V1 => unreachable!(),
        };
        let script = v2_echo(&log, "status=0x0101 failed message=fault");
        let mut drive = ExecDrive::spawn(&script, "x", protocol).unwrap();
        for trial in [4, 4, 5] {
            let out = drive.run_trial(trial, &[0.5, -1.0, 0.25]).unwrap();
            assert_eq!(out.y, [0.5, -1.0, 0.25]);
            assert_eq!(
                out.drive,
                Some(DriveReport {
                    status: 0x0101,
                    failed: true,
                    message: "fault".into(),
                    ..DriveReport::default()
                })
            );
        }
        drop(drive);
        let header =
            |i: u64| format!("trial axis=x iteration={i} n=3 t=0.001 reference={reference}");
        let u = "0.5 -1 0.25".to_string();
        assert_eq!(
            std::fs::read_to_string(&log)
                .unwrap()
                .lines()
                .collect::<Vec<_>>(),
            [
                GREETING.to_string(),
                header(4),
                u.clone(),
                header(4),
                u.clone(),
                header(5),
                u
            ]
        );
        assert_eq!(
            std::fs::read_to_string(&reference).unwrap(),
            "t,r\n0,0\n0.001,1\n0.002,2\n"
        );
    }

    #[test]
    fn a_protocol_2_answer_without_metadata_is_no_report() {
        let dir = tempfile::tempdir().unwrap();
        let mut drive = ExecDrive::spawn(
            &v2_echo(&dir.path().join("log"), ""),
            "x",
            v2(dir.path(), 2),
        )
        .unwrap();
        let out = drive.run_trial(1, &[1.0, 2.0]).unwrap();
        assert_eq!((out.y, out.drive), (vec![1.0, 2.0], None));
    }

    #[test]
    fn bad_metadata_names_the_trial_and_line_and_stops_further_trials() {
        let dir = tempfile::tempdir().unwrap();
        let log = dir.path().join("log");
        let mut drive =
            ExecDrive::spawn(&v2_echo(&log, "status=0xZZ"), "x", v2(dir.path(), 2)).unwrap();
        let err = drive.run_trial(7, &[1.0, 2.0]).unwrap_err().to_string();
        assert!(err.starts_with("trial 7: drive program `"), "{err}");
        assert!(
            err.ends_with(
                "`: bad answer line 2 (`status=0xZZ`): status `0xZZ` is not a 32-bit status \
                 word (decimal, or hex after 0x)"
            ),
            "{err}"
        );
        let err = drive.run_trial(8, &[1.0, 2.0]).unwrap_err().to_string();
        assert!(
            err.starts_with("trial 8: ")
                && err.ends_with("an earlier answer was malformed; restart the bridge"),
            "{err}"
        );
        drop(drive);
        let lines = std::fs::read_to_string(&log).unwrap();
        assert_eq!(lines.lines().count(), 3, "trial 8 was sent: {lines}");
    }

    #[test]
    fn an_input_of_another_length_than_the_reference_is_not_sent() {
        let dir = tempfile::tempdir().unwrap();
        let log = dir.path().join("log");
        let mut drive = ExecDrive::spawn(&v2_echo(&log, ""), "x", v2(dir.path(), 3)).unwrap();
        let err = drive.run_trial(2, &[1.0, 2.0]).unwrap_err().to_string();
        assert!(
            err.contains("the input has 2 samples but the axis's reference")
                && err.contains("x.reference.csv has 3"),
            "{err}"
        );
        drop(drive);
        assert_eq!(
            std::fs::read_to_string(&log).unwrap(),
            format!("{GREETING}\n")
        );
    }

    #[test]
    fn a_protocol_1_program_under_protocol_2_is_told_apart() {
        let dir = tempfile::tempdir().unwrap();
        let mut drive = ExecDrive::spawn(DOUBLER, "x", v2(dir.path(), 1)).unwrap();
        let err = drive.run_trial(1, &[1.0]).unwrap_err().to_string();
        assert!(
            // Before answering, or before even taking the input if it was that quick.
            err.contains("exited (exit status: 1)")
                && err.ends_with("for an input: run the bridge with --protocol 1"),
            "{err}"
        );
    }

    #[test]
    fn an_answer_cut_off_before_end_or_too_slow_to_end_is_an_error() {
        let dir = tempfile::tempdir().unwrap();
        let script =
            "read -r greeting; read -r header; read -r u; echo \"$u\"; echo failed; exit 4";
        let mut drive = ExecDrive::spawn(script, "x", v2(dir.path(), 1)).unwrap();
        let err = drive.run_trial(3, &[1.0]).unwrap_err().to_string();
        assert!(
            err.contains("exited (exit status: 4) before ending its answer with `end`"),
            "{err}"
        );

        // The timeout covers the whole answer: every line comes well within it, `end` not.
        let script = "read -r greeting; read -r header; read -r u; echo \"$u\"; \
                      for m in status=1 failed message=slow; do sleep 0.2; echo $m; done; \
                      sleep 0.2; echo end; exec sleep 30";
        let mut drive = ExecDrive::spawn(script, "x", v2(dir.path(), 1))
            .unwrap()
            .with_trial_timeout(Some(Duration::from_millis(500)));
        let err = drive.run_trial(4, &[1.0]).unwrap_err().to_string();
        assert!(err.contains("no answer within 500 ms"), "{err}");
        let err = drive.run_trial(5, &[1.0]).unwrap_err().to_string();
        assert!(err.contains("an earlier trial timed out"), "{err}");
    }
}
