//! After criterion has run: each benchmark that has a target, its median beside the target,
//! and MISSED when it misses. Shared by the benches with `#[path = "verdict.rs"] mod verdict;`.

use std::path::{Path, PathBuf};
use std::time::SystemTime;

/// Prints one line per `(bench, target in µs)` of `group`, from the estimates criterion wrote.
/// Silent unless criterion was benchmarking (not under `cargo test` or `--list`).
pub fn report(started: SystemTime, group: &str, targets: &[(&str, f64)]) {
    let args: Vec<String> = std::env::args().collect();
    let has = |flag: &str| args.iter().any(|a| a == flag);
    if !has("--bench") || has("--test") || has("--list") || has("--profile-time") {
        return;
    }
    let root = criterion_dir();
    for &(bench, target_us) in targets {
        let path = root.join(group).join(bench).join("new/estimates.json");
        let line = match median_us(&path, started) {
            Ok(us) => {
                let verdict = if us <= target_us { "met" } else { "MISSED" };
                format!("{us:.1} µs median (target ≤ {target_us} µs) {verdict}")
            }
            Err(why) => format!("no verdict: {why} ({})", path.display()),
        };
        println!("{group}/{bench}: {line}");
    }
}

/// Where criterion writes: $CRITERION_HOME, else $CARGO_TARGET_DIR/criterion, else the target
/// folder this bench runs from (target/<profile>/deps/<bench>).
fn criterion_dir() -> PathBuf {
    if let Some(home) = std::env::var_os("CRITERION_HOME") {
        return home.into();
    }
    let target = std::env::var_os("CARGO_TARGET_DIR")
        .map(PathBuf::from)
        .or_else(|| {
            let exe = std::env::current_exe().ok()?;
            Some(exe.parent()?.parent()?.parent()?.to_path_buf())
        })
        .unwrap_or_else(|| "target".into());
    target.join("criterion")
}

/// The median in µs, if criterion wrote it during this run (an older file is a stale result,
/// e.g. of a bench this run filtered out).
fn median_us(path: &Path, started: SystemTime) -> Result<f64, String> {
    let written = std::fs::metadata(path)
        .and_then(|m| m.modified())
        .map_err(|_| "no estimate file".to_string())?;
    if written < started {
        return Err("not measured in this run".into());
    }
    let text = std::fs::read_to_string(path).map_err(|e| e.to_string())?;
    let json: serde_json::Value = serde_json::from_str(&text).map_err(|e| e.to_string())?;
    json["median"]["point_estimate"]
        .as_f64()
        .map(|ns| ns / 1000.0)
        .ok_or_else(|| "no median in the estimate file".into())
}
