//! SVG figures like the paper's: E_rms per trial (Figures 2–4) and per-bin gains (Figure 5),
//! one file per reference, one panel per noise level A, the laws overlaid.
//!
//! Both are log-y, drawn by the same chart code as `ilc-client plot` (the files are
//! included by path from client/src/plot/): 1-2-5 tick labels; the noise floor A dashed in
//! each E_rms panel; the y range fitted to the second half of the run, with the first
//! trials and MFIIC's spikes on a broken axis above the settled levels; each law its own
//! colour and marker; one legend above the panels.

use std::ops::Range;
use std::path::{Path, PathBuf};

use plotters::prelude::*;

use crate::study::Study;
use crate::Error;

#[path = "../../client/src/plot/chart.rs"]
mod chart;
#[path = "../../client/src/plot/log_axis.rs"]
mod log_axis;
#[cfg(test)]
#[path = "../../client/src/plot/svg_probe.rs"]
mod svg_probe;

use chart::{LogPanel, Look, Series};

const PANEL: (u32, u32) = (600, 430);
const FONT: u32 = 15;

/// Writes `rms_<ref>.svg` and (when the scenario records gains) `gains_<ref>.svg` for every
/// reference into `dir`; returns their paths.
pub fn write_figures(study: &Study, dir: &Path) -> Result<Vec<PathBuf>, Error> {
    std::fs::create_dir_all(dir).map_err(|e| Error::file(dir, e))?;
    let mut freqs: Vec<f64> = study.settings.iter().map(|s| s.freq_hz).collect();
    freqs.dedup();
    let mut written = Vec::new();
    for freq in freqs {
        let settings: Vec<usize> = (0..study.settings.len())
            .filter(|&s| study.settings[s].freq_hz == freq)
            .collect();
        let first = &study.settings[settings[0]];
        let label = if freq == 0.0 {
            "file".to_string()
        } else {
            format!("f{freq}")
        };
        let reference = format!(
            "{}, N = {}, T = {} s",
            if freq == 0.0 {
                "reference from file".to_string()
            } else {
                format!("chirp to {freq} Hz")
            },
            first.reference.len(),
            first.sample_period
        );
        let seeds = match study.scenario.seeds {
            1 => "one noise seed".to_string(),
            k => format!("mean over {k} noise seeds"),
        };
        let figure = Figure {
            title: format!("E_rms per trial ({seeds}), {reference}"),
            legend: &legend(&study.laws, true),
            x_desc: "trial",
            y_desc: "E_rms",
            panels: settings.iter().map(|&s| rms_panel(study, s)).collect(),
        };
        let path = dir.join(format!("rms_{label}.svg"));
        write(&path, &figure)?;
        written.push(path);
        if let Some(trial) = study.scenario.gains_at {
            let figure = Figure {
                title: format!("Gain ρ(k) per DFT bin at trial {trial} (seed 0), {reference}"),
                legend: &legend(&study.laws, false),
                x_desc: "bin frequency [Hz]",
                y_desc: "gain ρ(k)",
                panels: settings.iter().map(|&s| gains_panel(study, s)).collect(),
            };
            let path = dir.join(format!("gains_{label}.svg"));
            write(&path, &figure)?;
            written.push(path);
        }
    }
    Ok(written)
}

/// The legend: each law's look (by its place in the study), and the floor line's.
fn legend(laws: &[String], floor: bool) -> Vec<(String, Look)> {
    let mut entries: Vec<(String, Look)> = laws
        .iter()
        .enumerate()
        .map(|(l, name)| (name.clone(), chart::look(l)))
        .collect();
    if floor {
        entries.push(chart::floor_entry("noise floor A".into()));
    }
    entries
}

/// A figure: a title, one legend, panels in a grid.
struct Figure<'a> {
    title: String,
    legend: &'a [(String, Look)],
    x_desc: &'a str,
    y_desc: &'a str,
    panels: Vec<Panel>,
}

/// One panel's data.
struct Panel {
    caption: String,
    x_range: Range<f64>,
    series: Vec<Series>,
    /// The y range is fitted to x ≥ this (see `chart::LogPanel`).
    fit_x_from: Option<f64>,
    floor: Option<f64>,
}

/// The seed-mean E_rms of every law in one setting, the floor at A.
fn rms_panel(study: &Study, setting: usize) -> Panel {
    let a = study.settings[setting].noise_std;
    let series = (0..study.laws.len())
        .map(|l| Series {
            points: study
                .mean_curve(setting, l)
                .iter()
                .enumerate()
                .map(|(i, v)| (i as f64 + 1.0, *v))
                .collect(),
            look: chart::look(l),
        })
        .collect();
    Panel {
        caption: format!("A = {a}"),
        x_range: 1.0..(study.scenario.trials as f64).max(2.0),
        series,
        // The second half of the run, where the laws have settled.
        fit_x_from: Some(study.scenario.trials as f64 / 2.0),
        // Without noise there is no floor to draw (and 0 has no place on a log axis).
        floor: (a > 0.0).then_some(a),
    }
}

/// The per-bin gains of seed 0 of every law that records them, against bin frequency.
fn gains_panel(study: &Study, setting: usize) -> Panel {
    let s = &study.settings[setting];
    let df = 1.0 / (s.reference.len() as f64 * s.sample_period);
    let series = (0..study.laws.len())
        .filter_map(|l| {
            let gains = study.seed_runs(setting, l)[0].run.gains.as_ref()?;
            Some(Series {
                points: gains
                    .iter()
                    .enumerate()
                    .map(|(k, g)| (k as f64 * df, *g))
                    .collect(),
                look: chart::look(l),
            })
        })
        .collect();
    Panel {
        caption: format!("A = {}", s.noise_std),
        x_range: 0.0..0.5 / s.sample_period,
        series,
        fit_x_from: None,
        floor: None,
    }
}

fn write(path: &Path, figure: &Figure) -> Result<(), Error> {
    let svg = render(figure).map_err(|message| Error::Figure {
        path: path.display().to_string(),
        message,
    })?;
    std::fs::write(path, svg).map_err(|e| Error::file(path, e))
}

/// The figure as SVG text: title, legend, then the panels two or three to a row.
fn render(figure: &Figure) -> Result<String, String> {
    let count = figure.panels.len().max(1);
    let cols = if count == 4 { 2 } else { count.min(3) };
    let rows = count.div_ceil(cols);
    let width = PANEL.0 * cols as u32;
    let legend_h = chart::legend_height(figure.legend, width, FONT);
    let size = (width, PANEL.1 * rows as u32 + 40 + legend_h);
    let mut svg = String::new();
    let result = (|| -> Result<(), Box<dyn std::error::Error + '_>> {
        let root = SVGBackend::with_string(&mut svg, size).into_drawing_area();
        root.fill(&WHITE)?;
        let root = root.titled(&figure.title, ("sans-serif", FONT + 7))?;
        let (legend, body) = root.split_vertically(legend_h);
        chart::draw_legend(&legend, figure.legend, FONT)?;
        for (panel, area) in figure.panels.iter().zip(body.split_evenly((rows, cols))) {
            chart::draw_log_panel(
                &area,
                &LogPanel {
                    caption: Some(panel.caption.clone()),
                    x_desc: figure.x_desc,
                    y_desc: figure.y_desc,
                    x_range: panel.x_range.clone(),
                    series: &panel.series,
                    fit_x_from: panel.fit_x_from,
                    floor: panel.floor,
                    may_break: true,
                    log_x: false,
                    font: FONT,
                },
            )?;
        }
        root.present()?;
        Ok(())
    })();
    result.map_err(|e| e.to_string())?;
    Ok(svg)
}

#[cfg(test)]
mod tests {
    use super::svg_probe::{hex, log_pixel, polylines, texts, y_ticks};
    use super::*;

    fn laws() -> Vec<String> {
        ["mfiic", "nliic", "ag-mfiic", "ag-frf"]
            .map(String::from)
            .to_vec()
    }

    /// Figure 5's shape: MFIIC at 1, NLIIC spread over 0.003 … 1, AG-MFIIC at 0.01 and
    /// AG-FRF scattered around it, over 1001 bins.
    fn gains() -> Vec<Series> {
        let wiggle =
            |k: usize, depth: f64| 10f64.powf(depth * (((k * 37) % 101) as f64 / 50.0 - 1.0));
        let curves: [Box<dyn Fn(usize) -> f64>; 4] = [
            Box::new(|_| 1.0),
            Box::new(move |k| 0.05 * wiggle(k, 1.2)),
            Box::new(|_| 0.01),
            Box::new(move |k| 0.01 * wiggle(k, 0.3)),
        ];
        curves
            .iter()
            .enumerate()
            .map(|(l, f)| Series {
                points: (0..=1000).map(|k| (k as f64 * 0.5, f(k))).collect(),
                look: chart::look(l),
            })
            .collect()
    }

    #[test]
    fn the_gain_axis_is_logarithmic_and_the_laws_are_told_apart() {
        let figure = Figure {
            title: "Gain ρ(k) per DFT bin at trial 100 (seed 0), chirp to 100 Hz".into(),
            legend: &legend(&laws(), false),
            x_desc: "bin frequency [Hz]",
            y_desc: "gain ρ(k)",
            panels: vec![Panel {
                caption: "A = 0.1".into(),
                x_range: 0.0..500.0,
                series: gains(),
                fit_x_from: None,
                floor: None,
            }],
        };
        let svg = render(&figure).unwrap();
        let ticks = y_ticks(&svg);
        let at = |label: &str| ticks.iter().find(|t| t.1 == label).map(|t| t.2 as f64);
        let (y001, y01, y1) = (at("0.01").unwrap(), at("0.1").unwrap(), at("1").unwrap());
        // Log: equal steps per decade. On a linear axis 0 … 1, 0.01 and 0.1 sit 9 % apart.
        assert!((y001 - y01) > 80.0, "{ticks:?}");
        assert!(((y001 - y01) - (y01 - y1)).abs() <= 2.0, "{ticks:?}");
        // AG-MFIIC's flat 0.01 lies on the 0.01 tick, distinct in colour from its neighbours.
        let green = hex(chart::look(2).color);
        let flat = polylines(&svg)
            .into_iter()
            .find(|p| p.stroke == green && p.points.len() > 100)
            .unwrap();
        assert!(flat
            .points
            .iter()
            .all(|p| (p.1 as f64 - log_pixel(&ticks, 0.01)).abs() <= 1.0));
        let colors: Vec<String> = (0..4).map(|l| hex(chart::look(l).color)).collect();
        let markers: Vec<Option<chart::Marker>> = (0..4).map(|l| chart::look(l).marker).collect();
        for i in 0..4 {
            for j in 0..i {
                assert!(colors[i] != colors[j] && markers[i] != markers[j]);
            }
        }
        let names: Vec<String> = texts(&svg).into_iter().map(|t| t.content).collect();
        for law in [
            "mfiic",
            "nliic",
            "ag-mfiic",
            "ag-frf",
            "gain ρ(k)",
            "A = 0.1",
        ] {
            assert!(names.iter().any(|n| n == law), "{law} missing: {names:?}");
        }
    }

    #[test]
    fn rms_panels_show_the_floor_and_keep_the_settled_levels_apart() {
        let settle = |level: f64, spikes: bool| -> Vec<(f64, f64)> {
            (1..=1000)
                .map(|i| {
                    let v = level + (0.98 - level) * (-(i as f64) / 10.0).exp();
                    (i as f64, if spikes && i % 53 == 0 { 180.0 } else { v })
                })
                .collect()
        };
        let series: Vec<Series> = [
            (0.024, true),
            (0.024, false),
            (0.0213, false),
            (0.0201, false),
        ]
        .iter()
        .enumerate()
        .map(|(l, (level, spikes))| Series {
            points: settle(*level, *spikes),
            look: chart::look(l),
        })
        .collect();
        let figure = Figure {
            title: "E_rms per trial (one noise seed), chirp to 100 Hz, N = 2000, T = 0.001 s"
                .into(),
            legend: &legend(&laws(), true),
            x_desc: "trial",
            y_desc: "E_rms",
            panels: vec![Panel {
                caption: "A = 0.02".into(),
                x_range: 1.0..1000.0,
                series,
                fit_x_from: Some(500.0),
                floor: Some(0.02),
            }],
        };
        let svg = render(&figure).unwrap();
        let ticks = y_ticks(&svg);
        // 0.0201 and 0.0213 (E3 of ag-frf and ag-mfiic) must be readable apart.
        let gap = log_pixel(&ticks, 0.0201) - log_pixel(&ticks, 0.0213);
        assert!(gap > 12.0, "{gap}: {ticks:?}");
        let near = |v: f64| ticks.iter().any(|t| t.0 / v <= 2.5 && v / t.0 <= 2.5);
        assert!(
            near(0.0213) && ticks.iter().any(|t| t.0 >= 100.0),
            "{ticks:?}"
        );
        // The floor's dashes (the legend's swatch aside) lie on the pixel row of 0.02.
        let y = log_pixel(&ticks, 0.02);
        let floor: Vec<_> = polylines(&svg)
            .into_iter()
            .filter(|p| {
                p.stroke == hex(chart::FLOOR_COLOR) && (p.points[0].1 as f64 - y).abs() <= 1.0
            })
            .collect();
        assert!(floor.len() >= 20, "{} dashes at y = {y}", floor.len());
        let texts = texts(&svg);
        assert!(
            texts.iter().any(|t| t.content == "noise floor A"),
            "in the legend"
        );
        assert!(
            texts.iter().any(|t| t.content == "A = 0.02"),
            "the panel's caption"
        );
    }
}
