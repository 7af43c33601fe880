//! Task switches in the study: the scenario's `[[task]]` and `[[task_switch]]`, their
//! refusals, and a short run of `scenarios/task-switch.toml` against the targets.

use std::path::Path;

use ilc_repro::scenario::Scenario;
use ilc_repro::study::{run_study, TaskFigures};
use ilc_repro::tables;

fn task_switch_toml() -> String {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios");
    std::fs::read_to_string(dir.join("task-switch.toml")).unwrap()
}

#[test]
fn bad_tasks_and_switches_are_refused_with_a_reason() {
    let base = task_switch_toml();
    let cases = [
        ("name = \"wide\"", "name = \"in-band\"", "listed twice"),
        (
            "name = \"wide\"",
            "name = \"default\"",
            "a name other than `default`",
        ),
        ("at = 751", "at = 400", "must be after trial 501"),
        ("at = 751", "at = 1001", "at most trials (1000)"),
        ("task = \"wide\"", "task = \"fast\"", "unknown task `fast`"),
        ("f1 = 300.0, n = 2000", "f1 = 300.0, n = 1", "task `wide`"),
    ];
    for (from, to, expect) in cases {
        assert!(base.contains(from), "{from}");
        let text = base.replacen(from, to, 1);
        let err = Scenario::from_toml(&text, Path::new("."))
            .map(drop)
            .unwrap_err();
        let err = format!("{:#}", anyhow::Error::new(err));
        assert!(err.contains(expect), "{to}: {err}");
    }
}

#[test]
fn a_task_cycle_spells_out_its_switches_and_bad_cycles_are_refused() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios");
    let s = Scenario::load(&dir.join("task-alternate.toml")).unwrap();
    let switches = s.switches();
    assert_eq!(switches.len(), 99);
    assert_eq!(switches[..3], [(11, "b"), (21, "default"), (31, "b")]);
    assert_eq!(switches[98], (991, "b"));
    let base = std::fs::read_to_string(dir.join("task-alternate.toml")).unwrap();
    for (from, to, expect) in [
        ("every = 10", "every = 0", "`every` >= 1"),
        (
            "tasks = [\"default\", \"b\"]",
            "tasks = [\"b\", \"default\"]",
            "start with `default`",
        ),
        (
            "tasks = [\"default\", \"b\"]",
            "tasks = [\"default\", \"c\"]",
            "unknown task `c`",
        ),
        (
            "every = 10",
            "every = 10\n\n[[task_switch]]\nat = 5\ntask = \"b\"",
            "not both",
        ),
    ] {
        assert!(base.contains(from), "{from}");
        let err = Scenario::from_toml(&base.replacen(from, to, 1), Path::new("."))
            .map(drop)
            .unwrap_err();
        let err = format!("{:#}", anyhow::Error::new(err));
        assert!(err.contains(expect), "{to}: {err}");
    }
}

#[test]
fn a_task_of_another_length_is_refused_naming_both() {
    let text = task_switch_toml().replacen("f1 = 300.0, n = 2000", "f1 = 300.0, n = 1000", 1);
    let mut s = Scenario::from_toml(&text, Path::new(".")).unwrap();
    s.select_laws(&["ag-frf".to_string()]).unwrap();
    let err = run_study(&s, &|_| {}).unwrap_err().to_string();
    assert!(
        err.contains("1000 samples") && err.contains("2000"),
        "{err}"
    );
}

#[test]
fn task_figures_are_on_the_tasks_own_trials() {
    let stages = ilc_proto::StageBounds {
        e1: (1, 2),
        e2: (3, 3),
        e3: (3, 10),
    };
    let f = TaskFigures::of(&[4.0, 2.0, 1.0, 1.0], &stages).unwrap();
    assert_eq!((f.first, f.e1, f.e3), (4.0, 3.0, 1.0));
    let short = TaskFigures::of(&[4.0, 2.0], &stages).unwrap();
    assert!(short.e3.is_nan(), "too few trials for E3");
    assert_eq!(TaskFigures::of(&[], &stages), None);
}

#[test]
fn ag_frf_starts_a_task_in_the_learned_band_at_the_floor_and_one_outside_as_fresh() {
    // The scenario at one seed and A = 0.02, 600 trials: 300 of the chirp to 100 Hz, 150 of
    // the in-band task, 150 of the wide one.
    let text = task_switch_toml()
        .replace("seeds = 5", "seeds = 1")
        .replace("trials = 1000", "trials = 600")
        .replace("noise_std = [0.02, 0.1]", "noise_std = [0.02]")
        .replace("at = 501", "at = 301")
        .replace("at = 751", "at = 451")
        + "\n[stages]\ne1 = [1, 20]\ne2 = [21, 100]\ne3 = [101, 150]\n";
    let mut s = Scenario::from_toml(&text, Path::new(".")).unwrap();
    s.select_laws(&["ag-frf".to_string()]).unwrap();
    let study = run_study(&s, &|_| {}).unwrap();
    let run = &study.seed_runs(0, 0)[0];
    let rec = run.tasks.as_ref().unwrap();
    assert_eq!(rec.task[299..302], [0, 1, 1]);
    assert_eq!(rec.starts.len(), 2);
    let own = |task: usize| run.task_e_rms(task).unwrap();
    let figures = |e: &[f64]| TaskFigures::of(e, &s.stages).unwrap();
    let a = 0.02;
    let in_band = figures(&own(1));
    let fresh_in_band = figures(&rec.fresh[1].as_ref().unwrap().e_rms);
    assert!(in_band.first <= 1.5 * a, "{in_band:?}");
    assert!(in_band.e1 <= 1.05 * a, "{in_band:?}");
    assert!(
        in_band.e3 <= 1.02 * fresh_in_band.e3,
        "{in_band:?} {fresh_in_band:?}"
    );
    let wide = figures(&own(2));
    let fresh_wide = figures(&rec.fresh[2].as_ref().unwrap().e_rms);
    assert!(wide.first < fresh_wide.first, "{wide:?} {fresh_wide:?}");
    assert!(wide.e3 <= 1.05 * fresh_wide.e3, "{wide:?} {fresh_wide:?}");
    let table = tables::render(&study);
    assert!(
        table.contains("Task switches: in-band at 301, wide at 451"),
        "{table}"
    );
}
