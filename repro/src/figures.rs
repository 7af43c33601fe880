//! SVG figures like the paper's: E_rms per trial (Figures 2–4) and per-bin gains (Figure 5),
//! one file per reference, one panel per noise level, the laws overlaid.

use std::path::{Path, PathBuf};

use plotters::coord::Shift;
use plotters::prelude::*;

use crate::study::Study;
use crate::Error;

const PANEL: (u32, u32) = (560, 400);
const COLORS: [RGBColor; 6] = [
    RGBColor(214, 39, 40),
    RGBColor(31, 119, 180),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
    RGBColor(23, 190, 207),
];

/// Writes `rms_<ref>.svg` and (when the scenario records gains) `gains_<ref>.svg` for every
/// reference into `dir`; returns their paths.
pub fn write_figures(study: &Study, dir: &Path) -> Result<Vec<PathBuf>, Error> {
    std::fs::create_dir_all(dir).map_err(|e| Error::file(dir, e))?;
    let mut freqs: Vec<f64> = study.settings.iter().map(|s| s.freq_hz).collect();
    freqs.dedup();
    let mut written = Vec::new();
    for freq in freqs {
        let label = if freq == 0.0 {
            "file".to_string()
        } else {
            format!("f{freq}")
        };
        let what = if freq == 0.0 {
            "reference from file".to_string()
        } else {
            format!("chirp to {freq} Hz")
        };
        let settings: Vec<usize> = (0..study.settings.len())
            .filter(|&s| study.settings[s].freq_hz == freq)
            .collect();
        let path = dir.join(format!("rms_{label}.svg"));
        draw(
            &path,
            settings.len(),
            &format!("E_rms per trial, {what}"),
            |area, i| rms_panel(study, settings[i], area),
        )?;
        written.push(path);
        if let Some(trial) = study.scenario.gains_at {
            let path = dir.join(format!("gains_{label}.svg"));
            let title = format!("Gain per DFT bin at trial {trial}, {what} (seed 0)");
            draw(&path, settings.len(), &title, |area, i| {
                gains_panel(study, settings[i], area)
            })?;
            written.push(path);
        }
    }
    Ok(written)
}

type Area<'a> = DrawingArea<SVGBackend<'a>, Shift>;
type DrawResult = Result<(), Box<dyn std::error::Error + 'static>>;

/// One SVG with `panels` panels in a grid under `title`.
fn draw(
    path: &Path,
    panels: usize,
    title: &str,
    mut panel: impl FnMut(&Area, usize) -> DrawResult,
) -> Result<(), Error> {
    let cols = if panels == 4 { 2 } else { panels.min(3) };
    let rows = panels.div_ceil(cols);
    let size = (PANEL.0 * cols as u32, PANEL.1 * rows as u32 + 40);
    let result = (|| -> DrawResult {
        let root = SVGBackend::new(path, size).into_drawing_area();
        root.fill(&WHITE)?;
        let root = root.titled(title, ("sans-serif", 22))?;
        for (i, area) in root
            .split_evenly((rows, cols))
            .iter()
            .enumerate()
            .take(panels)
        {
            panel(area, i)?;
        }
        root.present()?;
        Ok(())
    })();
    result.map_err(|e| Error::Figure {
        path: path.display().to_string(),
        message: e.to_string(),
    })
}

fn rms_panel(study: &Study, setting: usize, area: &Area) -> DrawResult {
    let trials = study.scenario.trials;
    let curves: Vec<Vec<f64>> = (0..study.laws.len())
        .map(|l| study.mean_curve(setting, l))
        .collect();
    // A log axis cannot show zero; a noise-free run can reach it exactly.
    let positive = || curves.iter().flatten().copied().filter(|v| *v > 0.0);
    let lo = positive().fold(f64::INFINITY, f64::min);
    let hi = positive().fold(0.0, f64::max);
    let (lo, hi) = if lo <= hi { (lo, hi) } else { (1e-3, 1.0) };
    let mut chart = ChartBuilder::on(area)
        .caption(
            format!("A = {}", study.settings[setting].noise_std),
            ("sans-serif", 18),
        )
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(64)
        .build_cartesian_2d(1u64..trials.max(2), (lo / 1.25..hi * 1.25).log_scale())?;
    chart
        .configure_mesh()
        .x_desc("trial")
        .y_desc("E_rms")
        .y_label_formatter(&|v| format!("{v:.3}"))
        .draw()?;
    for (l, curve) in curves.iter().enumerate() {
        let color = COLORS[l % COLORS.len()];
        let points = curve
            .iter()
            .enumerate()
            .filter(|(_, v)| **v > 0.0)
            .map(|(i, v)| (i as u64 + 1, *v));
        chart
            .draw_series(LineSeries::new(points, color.stroke_width(1)))?
            .label(study.laws[l].as_str())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], color));
    }
    legend(&mut chart)
}

fn gains_panel(study: &Study, setting: usize, area: &Area) -> DrawResult {
    let s = &study.settings[setting];
    let df = 1.0 / (s.reference.len() as f64 * s.sample_period);
    let nyquist = 0.5 / s.sample_period;
    let gains: Vec<Option<&Vec<f64>>> = (0..study.laws.len())
        .map(|l| study.seed_runs(setting, l)[0].run.gains.as_ref())
        .collect();
    let top = gains
        .iter()
        .flatten()
        .flat_map(|g| g.iter().copied())
        .fold(1.0, f64::max);
    let mut chart = ChartBuilder::on(area)
        .caption(format!("A = {}", s.noise_std), ("sans-serif", 18))
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(52)
        .build_cartesian_2d(0.0..nyquist, 0.0..top * 1.05)?;
    chart
        .configure_mesh()
        .x_desc("bin frequency (Hz)")
        .y_desc("gain ρ(k)")
        .draw()?;
    for (l, g) in gains.iter().enumerate() {
        let Some(g) = g else { continue };
        let color = COLORS[l % COLORS.len()];
        let points = g.iter().enumerate().map(|(k, v)| (k as f64 * df, *v));
        chart
            .draw_series(LineSeries::new(points, color.stroke_width(1)))?
            .label(study.laws[l].as_str())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], color));
    }
    legend(&mut chart)
}

fn legend<'a, X: Ranged, Y: Ranged>(
    chart: &mut ChartContext<'a, SVGBackend<'a>, Cartesian2d<X, Y>>,
) -> DrawResult {
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()?;
    Ok(())
}
