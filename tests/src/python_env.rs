//! A Python environment of the tests' own, so that `cargo test --workspace` runs the Python
//! package's suite on a fresh machine by itself: a virtual environment under the target
//! directory with `./python` and `python/test-requirements.txt` installed from the registry.
//!
//! It is made once and kept while `python/pyproject.toml` and the requirements stay as they
//! were (their hash names the directory). It is built under a temporary name and renamed
//! into place, so a run that dies half-way leaves nothing that looks ready, and two runs
//! never share a half-made one. A venv is no system-wide install, so a distribution whose
//! Python refuses those (PEP 668) takes it too.

use std::collections::hash_map::DefaultHasher;
use std::hash::{Hash, Hasher};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

use anyhow::{bail, Context, Result};

/// Most a fresh install may take (the wheels of eclipse-zenoh and numpy over the network).
const INSTALL_TIMEOUT: Duration = Duration::from_secs(900);

/// The interpreter of the ready environment, making it first where needed.
pub fn ready() -> Result<PathBuf> {
    let root = crate::workspace_root();
    let mut hasher = DefaultHasher::new();
    for file in ["python/pyproject.toml", "python/test-requirements.txt"] {
        let text =
            std::fs::read_to_string(root.join(file)).with_context(|| format!("reading {file}"))?;
        text.hash(&mut hasher);
    }
    let venvs = crate::target_dir().join("python-venv");
    let dir = venvs.join(format!("{:016x}", hasher.finish()));
    let python = dir.join("bin/python");
    if python.exists() {
        return Ok(python);
    }
    std::fs::create_dir_all(&venvs).with_context(|| format!("creating {}", venvs.display()))?;
    let building = venvs.join(format!("building-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&building);
    make(&root, &building).with_context(|| {
        format!(
            "making the Python test environment {} (python3 with its venv module, and the \
             package registry, are needed)",
            dir.display()
        )
    })?;
    match std::fs::rename(&building, &dir) {
        Ok(()) => {}
        // Another run finished one first: use it, drop ours.
        Err(_) if python.exists() => {
            let _ = std::fs::remove_dir_all(&building);
        }
        Err(e) => return Err(e).with_context(|| format!("renaming into {}", dir.display())),
    }
    Ok(python)
}

fn make(root: &Path, dir: &Path) -> Result<()> {
    let mut venv = Command::new("python3");
    venv.arg("-m").arg("venv").arg(dir);
    step(venv, "python3 -m venv")?;
    let mut pip = Command::new(dir.join("bin/python"));
    pip.args([
        "-m",
        "pip",
        "install",
        "--quiet",
        "--disable-pip-version-check",
    ])
    .arg(root.join("python"))
    .arg("-r")
    .arg(root.join("python/test-requirements.txt"));
    step(pip, "pip install ./python -r python/test-requirements.txt")
}

fn step(cmd: Command, what: &str) -> Result<()> {
    let out = crate::run(cmd, INSTALL_TIMEOUT).with_context(|| what.to_string())?;
    if !out.status.success() {
        bail!(
            "{what} failed:\n{}{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
    }
    Ok(())
}
