//! Terminal tables laid out like the paper's Tables 1–3, with the paper's values beside ours.

use std::fmt::Write;

use crate::paper;
use crate::scenario::PAPER_F1_HZ;

/// The laws of the paper's Tables 1–3.
const PAPER_TABLE_LAWS: [&str; 3] = ["mfiic", "nliic", "ag-mfiic"];
use crate::study::{lowest_e3_counts, trials_to_recover, Row, Study, TaskFigures};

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
        let with_floor = study.e_star.iter().any(Option::is_some);
        let _ = write!(out, " {:>13}", "E3 noise-free");
        if with_floor {
            let _ = write!(out, " {:>8} {:>8}", "e*", "nf/e*");
        }
        let _ = writeln!(out);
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
            let _ = write!(out, " {:>13}", fmt_value(m.e3_noise_free));
            if let Some(e) = row.e_star {
                let _ = write!(out, " {:>8} {:>8.3}", fmt_value(e), m.e3_noise_free / e);
            }
            let _ = writeln!(out);
        }
    }
    render_changes(study, &mut out);
    render_tasks(study, &mut out);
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

/// Restarts the detector called, and how many trials each run took to recover from each
/// plant change.
fn render_changes(study: &Study, out: &mut String) {
    let scenario = &study.scenario;
    if scenario.detector.is_none() && scenario.plant_change.is_empty() {
        return;
    }
    let changes: Vec<u64> = scenario.plant_change.iter().map(|c| c.at).collect();
    let _ = writeln!(
        out,
        "\nPlant changes at {changes:?}; detector {}. Per setting and law: runs with a restart, \
         restarts in all, the first restart after each change, and trials until E_rms is \
         within 5% of its level before the change (worst seed):",
        if scenario.detector.is_some() {
            "on"
        } else {
            "off"
        }
    );
    for (s, setting) in study.settings.iter().enumerate() {
        for (l, law) in study.laws.iter().enumerate() {
            let runs = study.seed_runs(s, l);
            let with = runs.iter().filter(|r| !r.run.restarts.is_empty()).count();
            let total: usize = runs.iter().map(|r| r.run.restarts.len()).sum();
            let _ = write!(
                out,
                "  f1 {:>6} A {:>5} {law:<10} restarts: {with} of {} runs, {total} in all",
                setting.freq_hz,
                setting.noise_std,
                runs.len()
            );
            for &at in &changes {
                let first: Vec<String> = runs
                    .iter()
                    .map(|r| {
                        r.run
                            .restarts
                            .iter()
                            .find(|t| **t >= at)
                            .map_or("—".into(), |t| t.to_string())
                    })
                    .collect();
                let worst = runs
                    .iter()
                    .map(|r| trials_to_recover(&r.run.e_rms, at, 0.05))
                    .try_fold(0, |w: u64, k| k.map(|k| w.max(k)));
                let _ = write!(
                    out,
                    "; at {at}: restarted after {}, recovered in {}",
                    first.join("/"),
                    worst.map_or("not within the run".into(), |k| format!("{k} trials"))
                );
            }
            let _ = writeln!(out);
        }
    }
}

/// Per setting, law and task a switch went to: the task's first trial, E1 and E3 on its
/// own trials, each beside a fresh axis's on the same task, and the task's floor
/// √(A² + e*²) (A alone in periodic mode, where e* = 0; unknown from rest without limits).
fn render_tasks(study: &Study, out: &mut String) {
    let scenario = &study.scenario;
    let switches: Vec<String> = match &scenario.task_cycle {
        Some(cycle) => vec![format!(
            "{} in turn, {} trials each",
            cycle.tasks.join(", "),
            cycle.every
        )],
        None => scenario
            .task_switch
            .iter()
            .map(|s| format!("{} at {}", s.task, s.at))
            .collect(),
    };
    if switches.is_empty() {
        return;
    }
    let names = scenario.task_names();
    let _ = writeln!(
        out,
        "\nTask switches: {}. Per task, on its own trials (seed means): its first trial, E1 \
         and E3 (stages {:?} and {:?} of its trials), each beside a fresh axis's on that task; \
         floor = √(A² + e*²):",
        switches.join(", "),
        scenario.stages.e1,
        scenario.stages.e3
    );
    let _ = writeln!(
        out,
        "  {:>6} {:>5}  {:<10} {:<10} {:>7} {:>9} {:>9} {:>7} {:>9} {:>9} {:>9} {:>9} {:>8}",
        "f1",
        "A",
        "law",
        "task",
        "floor",
        "first",
        "fresh",
        "÷floor",
        "E1",
        "fresh E1",
        "E3",
        "fresh E3",
        "E3÷fresh"
    );
    for (s, setting) in study.settings.iter().enumerate() {
        for (l, law) in study.laws.iter().enumerate() {
            let runs = study.seed_runs(s, l);
            for (task, name) in names.iter().enumerate() {
                let (mut warm, mut fresh) = (Vec::new(), Vec::new());
                for r in runs {
                    let (Some(rec), Some(own)) = (&r.tasks, r.task_e_rms(task)) else {
                        continue;
                    };
                    let stages = &scenario.stages;
                    if let Some(w) = TaskFigures::of(&own, stages) {
                        warm.push(w);
                    }
                    if let Some(f) = rec.fresh[task]
                        .as_ref()
                        .and_then(|f| TaskFigures::of(&f.e_rms, stages))
                    {
                        fresh.push(f);
                    }
                }
                if warm.is_empty() || fresh.is_empty() {
                    continue;
                }
                let mean = |v: &[TaskFigures], f: fn(&TaskFigures) -> f64| {
                    v.iter().map(f).sum::<f64>() / v.len() as f64
                };
                let floor = match (scenario.mode, study.task_e_star[s][task]) {
                    (ilc_core::plant::TrialMode::Periodic, _) => Some(setting.noise_std),
                    (_, Some(e)) => Some(setting.noise_std.hypot(e)),
                    _ => None,
                };
                let first = mean(&warm, |t| t.first);
                let (e3, fresh_e3) = (mean(&warm, |t| t.e3), mean(&fresh, |t| t.e3));
                let _ = writeln!(
                    out,
                    "  {:>6} {:>5}  {law:<10} {name:<10} {:>7} {:>9} {:>9} {:>7} {:>9} {:>9} {:>9} {:>9} {:>8}",
                    setting.freq_hz,
                    setting.noise_std,
                    floor.map_or("—".into(), fmt_value),
                    fmt_value(first),
                    fmt_value(mean(&fresh, |t| t.first)),
                    floor.map_or("—".into(), |f| format!("{:.2}", first / f)),
                    fmt_value(mean(&warm, |t| t.e1)),
                    fmt_value(mean(&fresh, |t| t.e1)),
                    fmt_value(e3),
                    fmt_value(fresh_e3),
                    if e3.is_nan() { "—".into() } else { format!("{:.3}", e3 / fresh_e3) },
                );
            }
        }
    }
}

/// Four significant digits in a fixed-width-friendly form; huge values in exponent form.
fn fmt_value(v: f64) -> String {
    if v.is_finite() && v.abs() < 1e4 {
        format!("{v:.4}")
    } else {
        format!("{v:.2e}")
    }
}
