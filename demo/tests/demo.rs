//! The README's main job, as printed but shorter: `cargo run -p ilc-demo` ends with a verdict
//! per axis and writes its plots.

use std::process::Command;

#[test]
fn the_demo_learns_and_ends_with_a_verdict_per_axis() {
    let out_dir = tempfile::tempdir().unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_ilc-demo"))
        .args(["--trials", "40", "--period-ms", "0", "--out"])
        .arg(out_dir.path())
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let verdicts: Vec<&str> = stdout
        .lines()
        .filter(|l| l.starts_with("axis ") && l.contains("E_rms") && l.contains(" → "))
        .collect();
    assert_eq!(verdicts.len(), 3, "{stdout}");
    for axis in ["frf", "ag", "mf"] {
        assert!(
            verdicts
                .iter()
                .any(|l| l.starts_with(&format!("axis {axis} (")) && l.contains("floor A = 0.1")),
            "no verdict for {axis}:\n{stdout}"
        );
        assert!(out_dir.path().join(format!("{axis}.svg")).exists());
    }
    // The watch was there before the plants: each plant's online line comes before its first
    // trial, its last trial before its offline line, and no trial is missing.
    let lines: Vec<&str> = stdout.lines().collect();
    for axis in ["frf", "ag", "mf"] {
        let at = |needle: String| {
            lines
                .iter()
                .position(|l| *l == needle || l.starts_with(&format!("{needle} ")))
                .unwrap_or_else(|| panic!("no `{needle}` line:\n{stdout}"))
        };
        let online = at(format!("axis={axis} plant=online"));
        let first = at(format!("axis={axis} trial=1"));
        let last = at(format!("axis={axis} trial=40"));
        let offline = at(format!("axis={axis} plant=offline"));
        assert!(
            online < first && last < offline,
            "{axis}: {online} {first} {last} {offline}"
        );
        let trials = lines
            .iter()
            .filter(|l| l.starts_with(&format!("axis={axis} trial=")))
            .count();
        assert_eq!(trials, 40, "{axis}");
    }
    // The last lines of the output are the verdicts.
    let tail: Vec<&str> = stdout.lines().rev().take(3).collect();
    assert!(tail.iter().all(|l| l.starts_with("axis ")), "{stdout}");
}
