//! The study's CSV files.

use std::path::{Path, PathBuf};

use crate::scenario::Scenario;
use crate::study::{Row, Study};
use crate::Error;

/// Writes the scenario as run (flags applied) to `dir/scenario.toml`, so that
/// `--scenario DIR/scenario.toml` runs the same study again.
pub fn write_scenario(scenario: &Scenario, dir: &Path) -> Result<PathBuf, Error> {
    std::fs::create_dir_all(dir).map_err(|e| Error::file(dir, e))?;
    let path = dir.join("scenario.toml");
    let text = toml::to_string(scenario).map_err(|e| Error::file(&path, e))?;
    let text = format!(
        "# The study as run by ilc-repro; rerun with --scenario {}\n{text}",
        path.display()
    );
    std::fs::write(&path, text).map_err(|e| Error::file(&path, e))?;
    Ok(path)
}

/// Header of `mrms.csv`: one row per setting × law, seed means.
pub const MRMS_HEADER: [&str; 7] = [
    "freq_hz",
    "noise_std",
    "law",
    "e1",
    "e2",
    "e3",
    "e3_noise_free",
];

/// Writes `mrms.csv`, `mrms_seeds.csv`, `rms.csv` and `gains.csv` into `dir` (created if
/// needed); returns their paths.
pub fn write_csvs(study: &Study, rows: &[Row], dir: &Path) -> Result<Vec<PathBuf>, Error> {
    std::fs::create_dir_all(dir).map_err(|e| Error::file(dir, e))?;
    let mut written = Vec::new();

    let path = dir.join("mrms.csv");
    let mut w = writer(&path)?;
    record(&mut w, &path, MRMS_HEADER.iter().map(|s| s.to_string()))?;
    for row in rows {
        let m = row.spread.mean;
        let mut fields = setting_fields(row.freq_hz, row.noise_std, &row.law);
        fields.extend([m.e1, m.e2, m.e3, m.e3_noise_free].map(|v| v.to_string()));
        record(&mut w, &path, fields)?;
    }
    finish(w, &path)?;
    written.push(path);

    let path = dir.join("mrms_seeds.csv");
    let mut w = writer(&path)?;
    let header = [
        "freq_hz",
        "noise_std",
        "law",
        "seed_index",
        "noise_seed",
        "e1",
        "e2",
        "e3",
        "e3_noise_free",
    ];
    record(&mut w, &path, header.iter().map(|s| s.to_string()))?;
    for row in rows {
        let l = study.laws.iter().position(|n| *n == row.law).unwrap_or(0);
        for (run, m) in study.seed_runs(row.setting, l).iter().zip(&row.per_seed) {
            let mut fields = setting_fields(row.freq_hz, row.noise_std, &row.law);
            fields.extend([run.seed_index.to_string(), run.noise_seed.to_string()]);
            fields.extend([m.e1, m.e2, m.e3, m.e3_noise_free].map(|v| v.to_string()));
            record(&mut w, &path, fields)?;
        }
    }
    finish(w, &path)?;
    written.push(path);

    let path = dir.join("rms.csv");
    let mut w = writer(&path)?;
    let header = [
        "freq_hz",
        "noise_std",
        "law",
        "seed_index",
        "noise_seed",
        "trial",
        "e_rms",
        "e_rms_noise_free",
    ];
    record(&mut w, &path, header.iter().map(|s| s.to_string()))?;
    for r in &study.runs {
        let setting = &study.settings[r.setting];
        let prefix = setting_fields(setting.freq_hz, setting.noise_std, &study.laws[r.law]);
        for (i, (e, clean)) in r.run.e_rms.iter().zip(&r.run.e_rms_noise_free).enumerate() {
            let mut fields = prefix.clone();
            fields.extend([
                r.seed_index.to_string(),
                r.noise_seed.to_string(),
                (i + 1).to_string(),
                e.to_string(),
                clean.to_string(),
            ]);
            record(&mut w, &path, fields)?;
        }
    }
    finish(w, &path)?;
    written.push(path);

    if let Some(trial) = study.scenario.gains_at {
        let path = dir.join("gains.csv");
        let mut w = writer(&path)?;
        let header = [
            "freq_hz",
            "noise_std",
            "law",
            "trial",
            "bin",
            "bin_freq_hz",
            "gain",
        ];
        record(&mut w, &path, header.iter().map(|s| s.to_string()))?;
        // Seed index 0 only: per-bin gains are a snapshot of one run, not a statistic.
        for r in study.runs.iter().filter(|r| r.seed_index == 0) {
            let setting = &study.settings[r.setting];
            let Some(gains) = &r.run.gains else { continue };
            let prefix = setting_fields(setting.freq_hz, setting.noise_std, &study.laws[r.law]);
            let df = 1.0 / (setting.reference.len() as f64 * setting.sample_period);
            for (k, g) in gains.iter().enumerate() {
                let mut fields = prefix.clone();
                fields.extend([
                    trial.to_string(),
                    k.to_string(),
                    (k as f64 * df).to_string(),
                    g.to_string(),
                ]);
                record(&mut w, &path, fields)?;
            }
        }
        finish(w, &path)?;
        written.push(path);
    }
    Ok(written)
}

fn setting_fields(freq_hz: f64, noise_std: f64, law: &str) -> Vec<String> {
    vec![freq_hz.to_string(), noise_std.to_string(), law.to_string()]
}

fn writer(path: &Path) -> Result<csv::Writer<std::fs::File>, Error> {
    csv::Writer::from_path(path).map_err(|e| Error::file(path, e))
}

fn record(
    w: &mut csv::Writer<std::fs::File>,
    path: &Path,
    fields: impl IntoIterator<Item = String>,
) -> Result<(), Error> {
    w.write_record(fields).map_err(|e| Error::file(path, e))
}

fn finish(mut w: csv::Writer<std::fs::File>, path: &Path) -> Result<(), Error> {
    w.flush().map_err(|e| Error::file(path, e))
}
