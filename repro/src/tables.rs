//! Terminal tables laid out like the paper's Tables 1–3, with the paper's values beside ours.

use std::fmt::Write;

use crate::paper;
use crate::scenario::PAPER_F1_HZ;

/// The laws of the paper's Tables 1–3.
const PAPER_TABLE_LAWS: [&str; 3] = ["mfiic", "nliic", "ag-mfiic"];
use crate::study::{lowest_e3_counts, Row, Study};

/// The tables of `study` (one per reference), the E3 win counts, as text.
pub fn render(study: &Study) -> String {
    let rows = study.rows();
    let comparable = paper::comparable(&study.scenario);
    let seeds = study.scenario.seeds;
    let mut out = String::new();
    let mut freqs: Vec<f64> = study.settings.iter().map(|s| s.freq_hz).collect();
    freqs.dedup();
    for freq in freqs {
        let title = match PAPER_F1_HZ.iter().position(|f| *f == freq) {
            Some(t) if comparable => format!("Table {} — chirp to {freq} Hz", t + 1),
            _ if freq == 0.0 => "reference from file".to_string(),
            _ => format!("chirp to {freq} Hz"),
        };
        let _ = writeln!(
            out,
            "\n{title}: M-RMS error, ours | paper | Δ% = (ours − paper)/paper  ({} seed{}{})",
            seeds,
            if seeds == 1 {
                ""
            } else {
                "s, mean; sd = spread over seeds"
            },
            if comparable {
                ""
            } else {
                "; no paper values for these settings"
            },
        );
        let _ = write!(out, "{:>6}  {:<10}", "A", "law");
        for stage in ["E1", "E2", "E3"] {
            let _ = write!(out, " {stage:>9} {:>7} {:>7}", "paper", "Δ%");
        }
        if seeds > 1 {
            let _ = write!(out, " {:>8}", "E3 sd");
        }
        let _ = writeln!(out, " {:>13}", "E3 noise-free");
        let of_freq: Vec<&Row> = rows.iter().filter(|r| r.freq_hz == freq).collect();
        for row in &of_freq {
            let best = of_freq
                .iter()
                .filter(|r| r.setting == row.setting)
                .map(|r| r.spread.mean.e3)
                .fold(f64::INFINITY, f64::min);
            let m = row.spread.mean;
            let theirs = comparable
                .then(|| paper::mrms(row.freq_hz, row.noise_std, &row.law))
                .flatten();
            let _ = write!(out, "{:>6}  {:<10}", row.noise_std, row.law);
            for (stage, ours) in [m.e1, m.e2, m.e3].into_iter().enumerate() {
                let mark = if stage == 2 && ours == best { '*' } else { ' ' };
                let _ = write!(out, " {:>8}{mark}", fmt_value(ours));
                match theirs {
                    Some(p) => {
                        let pct = 100.0 * (ours - p[stage]) / p[stage];
                        let _ = write!(out, " {:>7.4} {:>+7.1}", p[stage], pct);
                    }
                    None => {
                        let _ = write!(out, " {:>7} {:>7}", "—", "—");
                    }
                }
            }
            if seeds > 1 {
                let _ = write!(out, " {:>8}", fmt_value(row.spread.std.e3));
            }
            let _ = writeln!(out, " {:>13}", fmt_value(m.e3_noise_free));
        }
    }
    let settings = study.settings.len();
    let _ = writeln!(
        out,
        "\n* lowest E3 of the setting. Lowest E3 in {settings} settings:"
    );
    for (law, wins) in lowest_e3_counts(&rows) {
        let _ = writeln!(out, "  {law:<10} {wins:>2} of {settings}");
    }
    let papers: Vec<Row> = rows
        .iter()
        .filter(|r| PAPER_TABLE_LAWS.contains(&r.law.as_str()))
        .cloned()
        .collect();
    let all_three = PAPER_TABLE_LAWS
        .iter()
        .all(|law| study.laws.iter().any(|l| l == law));
    if comparable && all_three {
        let _ = writeln!(out, "Among the paper's three laws only:");
        for (law, wins) in lowest_e3_counts(&papers) {
            let theirs = if law == "ag-mfiic" {
                11
            } else if law == "nliic" {
                1
            } else {
                0
            };
            let _ = writeln!(
                out,
                "  {law:<10} {wins:>2} of {settings}  (paper: {theirs} of 12)"
            );
        }
    }
    out
}

/// Four significant digits in a fixed-width-friendly form; huge values in exponent form.
fn fmt_value(v: f64) -> String {
    if v.is_finite() && v.abs() < 1e4 {
        format!("{v:.4}")
    } else {
        format!("{v:.2e}")
    }
}
