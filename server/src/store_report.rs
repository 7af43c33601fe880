//! The text of `ilc-server store info`.

use std::path::Path;

use crate::store::retention::Retention;
use crate::store::Info;

use ilc_core::text::{bytes, table};

/// A line for the file, one row per axis, and the retention rule the figures assume.
pub fn render(dir: &Path, info: &Info, rule: &Retention) -> String {
    let mut out = format!(
        "state store {}: {}\nretention: signals of the last {} trials, every {}th of the last \
         {}, trial 1, the best and every fault; the newest {} archived runs\n",
        dir.display(),
        bytes(info.file_bytes),
        rule.signals_last,
        rule.signals_every,
        rule.signals_every_for,
        rule.archived_runs
    );
    let header = [
        "AXIS",
        "TRIALS",
        "TRIAL_BYTES",
        "SIGNALS",
        "SIGNAL_BYTES",
        "RETENTION_FREES",
    ];
    let rows: Vec<Vec<String>> = info
        .axes
        .iter()
        .map(|a| {
            vec![
                a.axis.clone(),
                a.trials.to_string(),
                bytes(a.trial_bytes),
                a.signals.to_string(),
                bytes(a.signal_bytes),
                format!("{} signals, {}", a.prunable, bytes(a.prunable_bytes)),
            ]
        })
        .collect();
    out.push_str(&table(&header, &rows));
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::store::AxisBytes;

    #[test]
    fn the_report_names_the_file_the_rule_and_each_axis() {
        let info = Info {
            file_bytes: 4_300_000_000,
            axes: vec![AxisBytes {
                axis: "x".into(),
                trials: 128_000,
                trial_bytes: 12_800_000,
                signals: 128_000,
                signal_bytes: 4_280_000_000,
                prunable: 126_000,
                prunable_bytes: 4_210_000_000,
            }],
        };
        let text = render(Path::new("s"), &info, &Retention::default());
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines[0], "state store s: 4.30 GB");
        assert!(
            lines[1].contains("last 1000 trials, every 100th"),
            "{}",
            lines[1]
        );
        assert_eq!(
            lines[3],
            "x     128000  12.8 MB      128000   4.28 GB       126000 signals, 4.21 GB"
        );
    }
}
