//! Fault injection: the server is killed (SIGKILL) again and again at random moments of a
//! running three-axis study and restarted on the same state directory and port, while one
//! plant process keeps driving all three axes. The run must end exactly as the same study run
//! without a fault: every trial recorded once, with the same numbers to the last bit, and
//! the same learned inputs.
//!
//! The kills are drawn from a seeded generator, so a failure replays with the same schedule
//! (the machine's timing still moves where each kill lands). Most kills wait until the plant
//! is answered again and then a random while, so they land anywhere in a trial's path: while
//! a report is learned or committed, while its reply is on its way, or between trials; the
//! others come at a random moment after the server listens, before or while the plant
//! reconnects and resends.

use std::collections::VecDeque;
use std::io::{BufRead, BufReader};
use std::process::{Child, Stdio};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use ilc_tests::{axis_toml, Proc, Rig};

/// (axis, law); the plant's i-th axis gets noise seed `NOISE_SEED + i`.
const AXES: [(&str, &str); 3] = [("frf", "ag-frf"), ("agm", "ag-mfiic"), ("mf", "mfiic")];
const N: usize = 256;
const TRIALS: u64 = 240;
const NOISE: &str = "0.05";
const NOISE_SEED: &str = "11";
/// Trials start this far apart: the server is busy part of the time, not all of it.
const PACE_MS: &str = "8";
const KILLS: usize = 20;
const KILL_SEED: u64 = 0x005e_ed0f_c4a5;
/// Longest wait before a kill, once the plant is answered again (several trial periods,
/// so the kill's place in a trial is spread evenly).
const MAX_DELAY_US: u64 = 100_000;

fn rig() -> Rig {
    let axes: String = AXES.iter().map(|(id, law)| axis_toml(id, law, N)).collect();
    Rig::new(&axes).unwrap()
}

/// `ilc-plant-sim sim` on all three axes, with its log read to count the answered trials.
struct Plant {
    child: Child,
    answered: Arc<AtomicU64>,
    /// The last lines of its log, for a failure's message.
    tail: Arc<Mutex<VecDeque<String>>>,
}

impl Plant {
    fn start(rig: &Rig) -> Plant {
        let mut args = vec!["sim"];
        for (id, _) in AXES {
            args.extend(["--axis", id]);
        }
        args.extend(["--noise", NOISE, "--seed", NOISE_SEED]);
        let trials = TRIALS.to_string();
        args.extend(["--trials", trials.as_str(), "--period-ms", PACE_MS]);
        // Resend soon: a restarted server is up within a second, and its store decides.
        args.extend(["--retry-initial-ms", "20", "--retry-max-ms", "200"]);
        args.extend(["--timeout-ms", "2000"]);
        let mut cmd = rig.command("ilc-plant-sim", &args);
        cmd.env("RUST_LOG", "info")
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .stdin(Stdio::null());
        let mut child = cmd.spawn().expect("ilc-plant-sim starts");
        let stderr = child.stderr.take().expect("piped stderr");
        let answered = Arc::new(AtomicU64::new(0));
        let tail = Arc::new(Mutex::new(VecDeque::new()));
        let (count, lines) = (answered.clone(), tail.clone());
        std::thread::spawn(move || {
            for line in BufReader::new(stderr).lines().map_while(|l| l.ok()) {
                if line.contains("trial reported") {
                    count.fetch_add(1, Ordering::Relaxed);
                }
                let mut lines = lines.lock().unwrap();
                if lines.len() == 40 {
                    lines.pop_front();
                }
                lines.push_back(line);
            }
        });
        Plant {
            child,
            answered,
            tail,
        }
    }

    fn answered(&self) -> u64 {
        self.answered.load(Ordering::Relaxed)
    }

    fn running(&mut self) -> bool {
        self.child.try_wait().unwrap().is_none()
    }

    fn log(&self) -> String {
        let tail = self.tail.lock().unwrap();
        tail.iter().cloned().collect::<Vec<_>>().join("\n")
    }

    /// Waits for it to finish, and for it to have succeeded.
    fn finish(mut self, timeout: Duration) {
        let deadline = Instant::now() + timeout;
        let status = loop {
            if let Some(status) = self.child.try_wait().unwrap() {
                break status;
            }
            assert!(
                Instant::now() < deadline,
                "plant still running after {timeout:?}; its log:\n{}",
                self.log()
            );
            std::thread::sleep(Duration::from_millis(20));
        };
        // The reader thread holds the last lines until the pipe closes.
        std::thread::sleep(Duration::from_millis(50));
        assert!(
            status.success(),
            "plant failed ({status}); its log:\n{}",
            self.log()
        );
    }

    /// Waits until more than `seen` trials were answered.
    fn wait_answered_beyond(&mut self, seen: u64, timeout: Duration) {
        let deadline = Instant::now() + timeout;
        while self.answered() <= seen {
            assert!(
                Instant::now() < deadline && self.running(),
                "no trial answered within {timeout:?} of a restart; plant log:\n{}",
                self.log()
            );
            std::thread::sleep(Duration::from_millis(2));
        }
    }
}

impl Drop for Plant {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// The history CSV without its `unix_ms` column (the wall clock differs between runs).
fn history_without_clock(rig: &Rig, axis: &str) -> Vec<String> {
    let csv = rig.client(&["history", "--axis", axis, "--csv"]).unwrap();
    let mut reader = csv::Reader::from_reader(csv.as_bytes());
    let header = reader.headers().unwrap().clone();
    let clock = header.iter().position(|h| h == "unix_ms").expect("unix_ms");
    let keep = |record: &csv::StringRecord| -> String {
        let fields: Vec<&str> = (0..record.len())
            .filter(|&i| i != clock)
            .map(|i| &record[i])
            .collect();
        fields.join(",")
    };
    let mut rows = vec![keep(&header)];
    for record in reader.records() {
        rows.push(keep(&record.unwrap()));
    }
    rows
}

fn assert_same_rows(what: &str, got: &[String], want: &[String]) {
    if let Some(i) = (0..got.len().max(want.len())).find(|&i| got.get(i) != want.get(i)) {
        panic!(
            "{what}: row {i} differs from the run without faults\n  got:  {:?}\n  want: {:?}\n\
             ({} rows against {})",
            got.get(i),
            want.get(i),
            got.len(),
            want.len()
        );
    }
}

#[test]
fn a_server_killed_twenty_times_ends_exactly_as_a_run_without_faults() {
    let reference = rig();
    let faulty = rig();
    let _reference_server = reference.start_server().unwrap();
    let reference_plant = Plant::start(&reference);
    let mut server: Proc = faulty.start_server().unwrap();
    let mut plant = Plant::start(&faulty);

    let mut rng = ChaCha8Rng::seed_from_u64(KILL_SEED);
    let started = Instant::now();
    for kill in 1..=KILLS {
        let after_progress = rng.gen_bool(0.8);
        if after_progress {
            let seen = plant.answered();
            plant.wait_answered_beyond(seen, Duration::from_secs(60));
        }
        let delay = Duration::from_micros(rng.gen_range(0..=MAX_DELAY_US));
        std::thread::sleep(delay);
        assert!(
            plant.running(),
            "the plant finished before kill {kill}: raise TRIALS so every kill hits a live run"
        );
        server.kill();
        eprintln!(
            "kill {kill:>2} at {:>6} ms: {} µs after {}; {} trials answered so far",
            started.elapsed().as_millis(),
            delay.as_micros(),
            if after_progress {
                "an answered trial"
            } else {
                "listening"
            },
            plant.answered()
        );
        server = faulty.start_server().unwrap();
    }

    plant.finish(Duration::from_secs(180));
    reference_plant.finish(Duration::from_secs(60));
    for (axis, _) in AXES {
        let want = history_without_clock(&reference, axis);
        let iterations: Vec<String> = want[1..]
            .iter()
            .map(|row| row.split(',').next().unwrap().to_string())
            .collect();
        let every: Vec<String> = (1..=TRIALS).map(|i| i.to_string()).collect();
        assert_eq!(
            iterations, every,
            "reference run of {axis}: trials 1..=TRIALS once each"
        );
        assert_same_rows(
            &format!("history of {axis}"),
            &history_without_clock(&faulty, axis),
            &want,
        );
        let export = |rig: &Rig| -> Vec<String> {
            let csv = rig.client(&["export", "--axis", axis]).unwrap();
            csv.lines().map(String::from).collect()
        };
        let want = export(&reference);
        assert_eq!(want.len(), N + 1, "header and N samples");
        assert_same_rows(&format!("export of {axis}"), &export(&faulty), &want);
    }
}
