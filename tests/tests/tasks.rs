//! Two tasks on one axis through the real binaries: the server's file gives them, the simulated
//! plant alternates them, the client reads each task's history; the warm start makes the
//! second task's first trial far better than a fresh axis's, and a restart keeps every task.

use std::time::Duration;

use ilc_tests::{run, Rig};

/// An ag-frf axis of two tasks on eq. 19 (N = 500 at 1 kHz): pick is a 0–100 Hz chirp, place a
/// 0–40 Hz one of half the amplitude, inside the band pick excites. `fresh` tracks place alone.
const AXES: &str = r#"
[[axis]]
id = "pp"
law = "ag-frf"
[[axis.task]]
name = "pick"
reference = { kind = "chirp", amplitude = 1.0, f0 = 0.0, f1 = 100.0, n = 500, sample_period = 0.001 }
[[axis.task]]
name = "place"
reference = { kind = "chirp", amplitude = 0.5, f0 = 0.0, f1 = 40.0, n = 500, sample_period = 0.001 }

[[axis]]
id = "fresh"
law = "ag-frf"
reference = { kind = "chirp", amplitude = 0.5, f0 = 0.0, f1 = 40.0, n = 500, sample_period = 0.001 }
"#;

/// One row of `ilc-client history --csv`: iteration, E_rms, task and how it started.
struct Row {
    iteration: u64,
    e_rms: f64,
    task: String,
    task_start: String,
}

fn history(rig: &Rig, args: &[&str]) -> Vec<Row> {
    let mut all = vec!["history", "--csv"];
    all.extend(args);
    let out = rig.client(&all).unwrap();
    let mut reader = csv::Reader::from_reader(out.as_bytes());
    let headers = reader.headers().unwrap().clone();
    let column = |name: &str| {
        headers
            .iter()
            .position(|h| h == name)
            .unwrap_or_else(|| panic!("no {name} column in {headers:?}"))
    };
    let (iteration, e_rms, task, start) = (
        column("iteration"),
        column("e_rms"),
        column("task"),
        column("task_start"),
    );
    reader
        .records()
        .map(|r| {
            let r = r.unwrap();
            Row {
                iteration: r[iteration].parse().unwrap(),
                e_rms: r[e_rms].parse().unwrap(),
                task: r[task].to_string(),
                task_start: r[start].to_string(),
            }
        })
        .collect()
}

fn sim(rig: &Rig, args: &[&str]) {
    let mut all = vec!["sim", "--noise", "0.01"];
    all.extend(args);
    let mut sim = rig.command("ilc-plant-sim", &all);
    sim.env("RUST_LOG", "off");
    let out = run(sim, Duration::from_secs(120)).unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn a_plant_alternating_two_tasks_keeps_a_history_per_task_and_starts_the_second_warm() {
    let rig = Rig::new(AXES).unwrap();
    let server = rig.start_server().unwrap();
    sim(
        &rig,
        &[
            "--axis",
            "pp",
            "--task",
            "pick,place",
            "--switch-every",
            "10",
            "--trials",
            "40",
        ],
    );
    sim(&rig, &["--axis", "fresh", "--trials", "1"]);

    let all = history(&rig, &["--axis", "pp"]);
    assert_eq!(all.len(), 40);
    for row in &all {
        let want = if (row.iteration - 1) / 10 % 2 == 0 {
            "pick"
        } else {
            "place"
        };
        assert_eq!(row.task, want, "trial {}", row.iteration);
    }
    let place = history(&rig, &["--axis", "pp", "--task", "place"]);
    let iterations: Vec<u64> = place.iter().map(|r| r.iteration).collect();
    assert_eq!(iterations, (11..=20).chain(31..=40).collect::<Vec<_>>());
    assert!(
        place[0].task_start.starts_with("warm"),
        "{}",
        place[0].task_start
    );
    assert_eq!(place[10].task_start, "resumed");
    assert!(place[1..10].iter().all(|r| r.task_start.is_empty()));
    // The warm start after 10 trials of pick against u = r on a fresh axis.
    let fresh = history(&rig, &["--axis", "fresh"]);
    let (warm, cold) = (place[0].e_rms, fresh[0].e_rms);
    eprintln!("place's first trial: E_rms {warm:.4} warm, {cold:.4} from u = r");
    assert!(warm < 0.25 * cold, "warm {warm} vs fresh {cold}");
    // Resuming place where it left off is no worse than where it left off.
    assert!(place[10].e_rms < 1.5 * place[9].e_rms + 0.01);

    let tasks = || {
        let status = rig.status("pp").unwrap();
        let tasks: Vec<(String, u64)> = status["tasks"]
            .as_array()
            .unwrap()
            .iter()
            .map(|t| {
                (
                    t["name"].as_str().unwrap().to_string(),
                    t["trials"].as_u64().unwrap(),
                )
            })
            .collect();
        (status["task"].as_str().unwrap().to_string(), tasks)
    };
    let before = tasks();
    assert_eq!(
        before,
        (
            "place".into(),
            vec![("pick".into(), 20), ("place".into(), 20)]
        )
    );
    // A restart keeps every task and which one the axis is on.
    server.terminate(Duration::from_secs(10)).unwrap();
    let _server = rig.start_server().unwrap();
    assert_eq!(tasks(), before);
}

#[test]
fn tasks_added_and_removed_live_and_bad_ones_refused_changing_nothing() {
    let rig = Rig::new(AXES).unwrap();
    let _server = rig.start_server().unwrap();
    let refused = |args: &[&str]| {
        let out = run(rig.command("ilc-client", args), Duration::from_secs(30)).unwrap();
        assert!(!out.status.success(), "{args:?} was taken");
        String::from_utf8_lossy(&out.stderr).to_string()
    };
    let add = |name: &'static str, n: &'static str| {
        [
            "axis",
            "task",
            "add",
            "--axis",
            "pp",
            "--name",
            name,
            "--samples",
            n,
            "--chirp-f1",
            "20",
        ]
    };
    let before = rig.status("pp").unwrap()["tasks"].clone();
    let other_n = refused(&add("slow", "400"));
    assert!(
        other_n.contains("400") && other_n.contains("500"),
        "{other_n}"
    );
    let err = refused(&["axis", "task", "remove", "--axis", "pp", "--name", "pick"]);
    assert!(err.contains("is the one the axis is on"), "{err}");
    let err = refused(&["axis", "task", "remove", "--axis", "pp", "--name", "nope"]);
    assert!(
        err.contains("no task") && err.contains("pick, place"),
        "{err}"
    );
    let err = refused(&["history", "--axis", "pp", "--task", "nope"]);
    assert!(err.contains("nope"), "{err}");
    assert_eq!(
        rig.status("pp").unwrap()["tasks"],
        before,
        "nothing changed"
    );

    rig.client(&add("slow", "500")).unwrap();
    let names = |status: serde_json::Value| -> Vec<String> {
        status["tasks"]
            .as_array()
            .unwrap()
            .iter()
            .map(|t| t["name"].as_str().unwrap().to_string())
            .collect()
    };
    assert_eq!(names(rig.status("pp").unwrap()), ["pick", "place", "slow"]);
    sim(&rig, &["--axis", "pp", "--task", "slow", "--trials", "2"]);
    assert_eq!(rig.status("pp").unwrap()["task"], "slow");
    sim(&rig, &["--axis", "pp", "--task", "pick", "--trials", "3"]);
    rig.client(&["axis", "task", "remove", "--axis", "pp", "--name", "slow"])
        .unwrap();
    assert_eq!(names(rig.status("pp").unwrap()), ["pick", "place"]);
    // Its trials stay, under its id.
    let rows = history(&rig, &["--axis", "pp"]);
    assert_eq!(rows.iter().filter(|r| r.task == "#2").count(), 2);
}
