//! The Python package (python/): its pytest suite, handed Rust's sample messages and the real
//! `ilc-server` in the environment, so that `cargo test --workspace` runs it too.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .to_path_buf()
}

/// The version a `name = "…"` package has in Cargo.lock.
fn locked_version(lock: &str, name: &str) -> Option<String> {
    let entry = lock
        .split("[[package]]")
        .find(|p| p.lines().any(|l| l.trim() == format!("name = \"{name}\"")))?;
    let line = entry.lines().find(|l| l.starts_with("version = "))?;
    Some(
        line.trim_start_matches("version = ")
            .trim_matches('"')
            .to_string(),
    )
}

/// The version `python/pyproject.toml` pins eclipse-zenoh to.
fn python_zenoh_pin(root: &Path) -> String {
    let pyproject = std::fs::read_to_string(root.join("python/pyproject.toml")).unwrap();
    let start = pyproject
        .find("\"eclipse-zenoh==")
        .expect("python/pyproject.toml pins eclipse-zenoh with ==")
        + "\"eclipse-zenoh==".len();
    let len = pyproject[start..].find('"').unwrap();
    pyproject[start..start + len].to_string()
}

/// Zenoh promises its wire protocol only between matching releases.
#[test]
fn python_zenoh_is_pinned_to_the_release_cargo_locks() {
    let root = repo_root();
    let lock = std::fs::read_to_string(root.join("Cargo.lock")).unwrap();
    let rust = locked_version(&lock, "zenoh").expect("zenoh is in Cargo.lock");
    assert_eq!(
        python_zenoh_pin(&root),
        rust,
        "python/pyproject.toml must pin eclipse-zenoh to the zenoh of Cargo.lock"
    );
}

#[test]
fn the_python_package_passes_its_tests() {
    let root = repo_root();
    let python = ilc_tests::python_env::ready().unwrap_or_else(|e| panic!("{e:#}"));

    let dir = tempfile::tempdir().unwrap();
    let samples = dir.path().join("samples.json");
    std::fs::write(&samples, ilc_proto::samples::json()).unwrap();
    let mut pytest = Command::new(&python);
    pytest
        .args([
            "-m",
            "pytest",
            "python/tests",
            "-q",
            "-rsxX",
            "-p",
            "no:cacheprovider",
        ])
        .current_dir(&root)
        // The checkout's code, not whatever copy was installed last.
        .env("PYTHONPATH", root.join("python/src"))
        .env("PYTHONDONTWRITEBYTECODE", "1")
        .env("ILC_WIRE_SAMPLES", &samples)
        .env("ILC_SERVER_BIN", ilc_tests::binary("ilc-server"))
        .env("ILC_CLIENT_BIN", ilc_tests::binary("ilc-client"));
    let out = ilc_tests::run(pytest, Duration::from_secs(600)).unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "pytest failed:\n{stdout}\n{stderr}");
    let summary = stdout
        .lines()
        .rev()
        .find(|l| !l.trim().is_empty())
        .unwrap_or("");
    println!("pytest: {summary}");
    assert!(
        summary.contains("passed") && !summary.contains("skipped"),
        "pytest must run every test here, none skipped:\n{stdout}"
    );
}
