//! Scenario files: the shipped ones, and what is refused.

use std::path::Path;

use ilc_core::plant::{TransferFunction, TrialMode};
use ilc_proto::{GainSpec, LawSpec, Schedule};
use ilc_repro::scenario::{law_spec, LawEntry, ReferenceSource, Scenario};
use ilc_repro::Error;

fn gain_of(entry: &LawEntry, noise_std: f64) -> GainSpec {
    match law_spec(entry, noise_std, 2000).unwrap() {
        LawSpec::Inversion(s) => s.gain,
        LawSpec::Frf(s) => s.gain,
        LawSpec::Lifted(s) => s.gain,
    }
}

fn law<'a>(s: &'a Scenario, name: &str) -> &'a LawEntry {
    s.laws.iter().find(|l| l.law_name() == Some(name)).unwrap()
}

fn scenarios_dir() -> &'static Path {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/scenarios"))
}

#[test]
fn paper_toml_is_the_built_in_default() {
    let file = Scenario::load(&scenarios_dir().join("paper.toml")).unwrap();
    assert_eq!(file, Scenario::paper());
}

#[test]
fn nliic_epsilon_is_three_noise_bins() {
    let s = Scenario::paper();
    let nliic = gain_of(law(&s, "nliic"), 0.5);
    assert_eq!(nliic.raised_cosine_eps, Some(3.0 * 0.5 * 2000f64.sqrt()));
    assert_eq!(gain_of(law(&s, "mfiic"), 0.5).raised_cosine_eps, None);
}

#[test]
fn transient_example_parses_and_its_plant_is_eq_19() {
    let s = Scenario::load(&scenarios_dir().join("transient.toml")).unwrap();
    assert_eq!(s.mode, TrialMode::Transient);
    assert_eq!(s.settings().unwrap().len(), 2);
    let g = s.plant.build().unwrap();
    let motor = TransferFunction::linear_motor();
    for w in [0.0, 0.1, 0.7, 2.0, 3.1] {
        let d = (g.frequency_response(w) - motor.frequency_response(w)).norm();
        assert!(
            d < 1e-9 * motor.frequency_response(w).norm(),
            "ω = {w}: {d}"
        );
    }
    let slow = law(&s, "ag-slow");
    let spec = law_spec(slow, 0.02, 2000).unwrap();
    assert_eq!(spec.name(), "ag-slow");
    let gain = gain_of(slow, 0.02);
    assert_eq!(gain.schedule, Schedule::Power { alpha: 0.7 });
    assert_eq!(gain.floor, 0.02);
}

#[test]
fn a_csv_reference_is_read_relative_to_the_scenario() {
    let dir = tempfile::tempdir().unwrap();
    let values: Vec<String> = (0..64)
        .map(|k| format!("{}", (k as f64 * 0.2).sin()))
        .collect();
    std::fs::write(
        dir.path().join("r.csv"),
        format!("r\n{}\n", values.join("\n")),
    )
    .unwrap();
    let text = r#"
        name = "csv"
        trials = 30
        noise_std = [0.01]
        plant = { kind = "linear-motor" }
        reference = { kind = "csv", path = "r.csv", sample_period = 0.001 }
        stages = { e1 = [1, 5], e2 = [6, 10], e3 = [11, 30] }
        laws = [{ name = "ag-mfiic" }]
    "#;
    let path = dir.path().join("s.toml");
    std::fs::write(&path, text).unwrap();
    let s = Scenario::load(&path).unwrap();
    assert!(matches!(&s.reference, ReferenceSource::Csv { path, .. } if path.is_absolute()));
    let settings = s.settings().unwrap();
    assert_eq!(settings.len(), 1);
    assert_eq!(settings[0].freq_hz, 0.0);
    assert_eq!(settings[0].reference.len(), 64);
}

#[test]
fn bad_scenarios_are_refused_with_a_reason() {
    let base = std::fs::read_to_string(scenarios_dir().join("paper.toml")).unwrap();
    let cases = [
        ("trials = 1000", "trials = 0", "trials must be at least 1"),
        ("e3 = [101, 1000]", "e3 = [101, 2000]", "stage e3"),
        (
            "noise_std = [0.02, 0.1, 0.5, 1.0]",
            "noise_std = [0.1, nan]",
            "noise_std",
        ),
        (
            "gains_at = 100",
            "gains_at = 100\ncolour = \"red\"",
            "unknown field",
        ),
        (
            "{ name = \"ag-mfiic\" }",
            "{ name = \"mystery\" }",
            "needs `family`",
        ),
        (
            "{ name = \"mfiic\" }",
            "{ name = \"nliic\" }",
            "listed twice",
        ),
    ];
    for (from, to, expect) in cases {
        assert!(base.contains(from), "{from}");
        let text = base.replacen(from, to, 1);
        let err = Scenario::from_toml(&text, Path::new("."))
            .and_then(|s| {
                s.laws
                    .iter()
                    .try_for_each(|l| law_spec(l, 0.1, 2000).map(drop))
                    .map(|_| s)
            })
            .unwrap_err();
        // What a user reads: the error and its causes, as anyhow prints them.
        let err = format!("{:#}", anyhow::Error::new(err));
        assert!(err.contains(expect), "{to}: {err}");
    }
}

#[test]
fn laws_are_selected_by_name_and_unknown_ones_refused() {
    let mut s = Scenario::paper();
    s.select_laws(&["ag-mfiic".into(), "mfiic".into()]).unwrap();
    let names: Vec<&str> = s.law_names().collect();
    assert_eq!(names, ["ag-mfiic", "mfiic"]);
    // Presets outside the scenario can be asked for too.
    s.select_laws(&["nliic".into()]).unwrap();
    assert_eq!(s.laws[0].eps_noise_bins, Some(3.0));
    assert!(gain_of(&s.laws[0], 1.0).raised_cosine_eps.is_some());
    let err = s.select_laws(&["bogus".into()]).unwrap_err();
    assert!(
        matches!(err, Error::Scenario(ref m) if m.contains("bogus")),
        "{err}"
    );
}

#[test]
fn fewer_trials_cut_the_stages_that_reach_past_them_and_say_so() {
    let mut s = Scenario::paper();
    let notes = s.set_trials(300).unwrap();
    assert_eq!(s.stages.e3, (101, 300));
    assert_eq!(s.stages.e2, (21, 100));
    assert_eq!(notes.len(), 1);
    assert!(notes[0].contains("E3"), "{notes:?}");
    let mut short = Scenario::paper();
    let notes = short.set_trials(100).unwrap_err().to_string();
    assert!(notes.contains("stage e3"), "E3 would be empty: {notes}");
    let mut s = Scenario::paper();
    s.stages.e3 = (50, 80);
    let notes = s.set_trials(80).unwrap();
    assert_eq!(s.gains_at, None);
    assert!(notes.iter().any(|n| n.contains("gains_at")), "{notes:?}");
}

#[test]
fn every_scenario_file_parses() {
    let mut seen = 0;
    for entry in std::fs::read_dir(scenarios_dir()).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "toml") {
            Scenario::load(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            seen += 1;
        }
    }
    assert!(seen >= 12, "{seen} scenario files");
}
