//! The `ilc-repro` binary end to end, on a small study.

use std::process::Command;

fn repro() -> Command {
    Command::new(env!("CARGO_BIN_EXE_ilc-repro"))
}

#[test]
fn a_short_run_writes_its_files_and_prints_tables() {
    let dir = tempfile::tempdir().unwrap();
    let out = repro()
        .args([
            "--trials",
            "120",
            "--laws",
            "mfiic,ag-mfiic",
            "--seeds",
            "2",
            "--out",
        ])
        .arg(dir.path())
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(stderr.contains("E3 averages trials 101–120"), "{stderr}");
    assert!(
        stdout.contains("E3 sd") && stdout.contains("wall time"),
        "{stdout}"
    );
    let mrms = std::fs::read_to_string(dir.path().join("mrms.csv")).unwrap();
    assert_eq!(mrms.lines().count(), 1 + 12 * 2);
    let seeds = std::fs::read_to_string(dir.path().join("mrms_seeds.csv")).unwrap();
    assert_eq!(seeds.lines().count(), 1 + 12 * 2 * 2);
    assert!(dir.path().join("rms_f100.svg").exists());

    // The scenario as run (flags applied) replays the same study.
    let again = tempfile::tempdir().unwrap();
    let out = repro()
        .arg("--scenario")
        .arg(dir.path().join("scenario.toml"))
        .arg("--out")
        .arg(again.path())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let replay = std::fs::read_to_string(again.path().join("mrms.csv")).unwrap();
    assert_eq!(replay, mrms);
}

#[test]
fn bad_arguments_fail_with_a_message_and_write_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let out_dir = dir.path().join("out");
    let out = repro()
        .args(["--laws", "mfiic,nope", "--out"])
        .arg(&out_dir)
        .output()
        .unwrap();
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("unknown law `nope`"), "{stderr}");
    let out = repro()
        .args(["--scenario", "/no/such/file.toml", "--out"])
        .arg(&out_dir)
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("/no/such/file.toml"));
    assert!(!out_dir.exists());
}

#[test]
fn a_closed_stdout_ends_the_run_quietly_with_its_files_written() {
    let dir = tempfile::tempdir().unwrap();
    let mut child = repro()
        .args(["--trials", "120", "--laws", "mfiic", "--out"])
        .arg(dir.path())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(141), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert!(dir.path().join("mrms.csv").exists());
}

#[test]
fn every_flag_has_a_description_in_help() {
    let out = repro().arg("-h").output().unwrap();
    let help = String::from_utf8_lossy(&out.stdout);
    let flags: Vec<&str> = help
        .lines()
        .map(str::trim_start)
        .filter(|l| l.starts_with('-'))
        .collect();
    assert!(flags.len() >= 5, "{help}");
    for line in flags {
        // clap puts the description two or more spaces after the flag on the same line.
        assert!(line.contains("  "), "no description: `{line}` in\n{help}");
    }
}
