//! E_rms against trial, one or several axes overlaid (colour and marker by axis). When a
//! plant sent the noise-free error (the simulator does), it gets a panel of its own under
//! the measured one: it lies a decade or more below, and on a shared axis it would squash
//! the measured levels, which differ by a few per cent, into one line.

use ilc_proto::TrialRecord;
use plotters::prelude::*;

use super::chart::{self, LogPanel, Series};
use super::plot_err;
use crate::Error;

const WIDTH: u32 = 960;
/// Height of a plot of the measured error alone, and with the noise-free panel under it.
const HEIGHT: u32 = 600;
const HEIGHT_TWO_PANELS: u32 = 860;
const FONT: u32 = 16;

/// One axis's trials and what the title says about it.
#[derive(Debug, Clone)]
pub struct AxisTrials {
    pub axis: String,
    pub law: String,
    /// The reference, as [`describe_reference`] puts it.
    pub reference: String,
    pub records: Vec<TrialRecord>,
}

/// A reference in a few words for a title: "chirp 0–100 Hz, 2000 samples at 1 ms", or
/// "2000 samples at 1 ms" for one given sample by sample.
pub fn describe_reference(spec: &ilc_proto::ReferenceSpec) -> String {
    use ilc_proto::ReferenceSpec::*;
    let at = |n: usize, t: f64| format!("{n} samples at {} ms", t * 1e3);
    match spec {
        Chirp {
            f0,
            f1,
            n,
            sample_period,
            ..
        } => format!("chirp {f0}–{f1} Hz, {}", at(*n, *sample_period)),
        Samples {
            sample_period,
            values,
        } => at(values.len(), *sample_period),
    }
}

/// Refuses, before anything is fetched, a floor that cannot be drawn and an axis asked for twice.
pub fn check_request(axes: &[String], floor: Option<f64>) -> Result<(), Error> {
    if let Some(a) = floor.filter(|a| !(a.is_finite() && *a > 0.0)) {
        return Err(Error::Input(format!(
            "--floor must be a positive E_rms (the noise's standard deviation A), got {a}"
        )));
    }
    if axes.is_empty() {
        return Err(Error::Input("--axis names no axis".into()));
    }
    for (i, axis) in axes.iter().enumerate() {
        ilc_proto::validate_axis_id(axis).map_err(|e| Error::Input(e.to_string()))?;
        if axes[..i].contains(axis) {
            return Err(Error::Input(format!(
                "axis {axis} is given twice in --axis"
            )));
        }
    }
    Ok(())
}

/// The plot as SVG text. `floor` is the noise floor A (drawn when given). Zero errors
/// cannot sit on a log axis and are left out; an axis with no positive E_rms is an error.
pub fn render_svg(axes: &[AxisTrials], floor: Option<f64>) -> Result<String, Error> {
    let ids: Vec<String> = axes.iter().map(|a| a.axis.clone()).collect();
    check_request(&ids, floor)?;
    let (mut measured, mut clean, mut entries) = (Vec::new(), Vec::new(), Vec::new());
    for (i, a) in axes.iter().enumerate() {
        let points = positive(a.records.iter().map(|r| (r.iteration, Some(r.e_rms))));
        if points.is_empty() {
            return Err(Error::Input(format!(
                "axis {} has no trials with a positive E_rms yet; nothing to plot",
                a.axis
            )));
        }
        let look = chart::look(i);
        entries.push((format!("{} ({})", a.axis, a.law), look));
        measured.push(Series { points, look });
        let points = positive(a.records.iter().map(|r| (r.iteration, r.e_rms_noise_free)));
        if !points.is_empty() {
            clean.push(Series { points, look });
        }
    }
    let (first, last) = measured
        .iter()
        .chain(&clean)
        .flat_map(|s| s.points.iter().map(|p| p.0))
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), x| {
            (lo.min(x), hi.max(x))
        });
    if let Some(a) = floor {
        entries.push(chart::floor_entry(format!("noise floor A = {a}")));
    }
    let trials = first..last.max(first + 1.0);
    let measured = panel("measured E_rms (noise included)", &measured, floor, &trials);
    let clean = panel(
        "noise-free E_rms (r − G·u, sent by simulators)",
        &clean,
        None,
        &trials,
    );
    let height = if clean.series.is_empty() {
        HEIGHT
    } else {
        HEIGHT_TWO_PANELS
    };

    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (WIDTH, height)).into_drawing_area();
        root.fill(&WHITE).map_err(plot_err)?;
        let root = root
            .titled(&title(axes, floor), ("sans-serif", FONT + 6))
            .map_err(plot_err)?;
        let (legend, body) = root.split_vertically(chart::legend_height(&entries, WIDTH, FONT));
        chart::draw_legend(&legend, &entries, FONT).map_err(plot_err)?;
        if clean.series.is_empty() {
            chart::draw_log_panel(&body, &measured).map_err(plot_err)?;
        } else {
            let (top, bottom) = body.split_vertically(body.dim_in_pixel().1 * 55 / 100);
            chart::draw_log_panel(&top, &measured).map_err(plot_err)?;
            chart::draw_log_panel(&bottom, &clean).map_err(plot_err)?;
        }
        root.present().map_err(plot_err)?;
    }
    Ok(svg)
}

fn panel<'a>(
    caption: &str,
    series: &'a [Series],
    floor: Option<f64>,
    trials: &std::ops::Range<f64>,
) -> LogPanel<'a> {
    LogPanel {
        caption: Some(caption.to_string()),
        x_desc: "trial",
        y_desc: "E_rms",
        x_range: trials.clone(),
        series,
        // The second half of the trials: where the laws have settled.
        fit_x_from: Some((trials.start + trials.end) / 2.0),
        floor,
        font: FONT,
    }
}

/// "E_rms per trial: axis x, law ag-mfiic, chirp 0–100 Hz, 2000 samples at 1 ms, noise floor
/// A = 0.1"; the reference only if all axes share it.
fn title(axes: &[AxisTrials], floor: Option<f64>) -> String {
    let mut parts = Vec::new();
    match axes {
        [one] => {
            parts.push(format!("axis {}", one.axis));
            parts.push(format!("law {}", one.law));
        }
        _ => {
            let ids: Vec<&str> = axes.iter().map(|a| a.axis.as_str()).collect();
            parts.push(format!("axes {}", ids.join(", ")));
        }
    }
    let mut references: Vec<&str> = axes.iter().map(|a| a.reference.as_str()).collect();
    references.dedup();
    if let [reference] = references[..] {
        parts.push(reference.to_string());
    }
    if let Some(a) = floor {
        parts.push(format!("noise floor A = {a}"));
    }
    format!("E_rms per trial: {}", parts.join(", "))
}

fn positive(points: impl Iterator<Item = (u64, Option<f64>)>) -> Vec<(f64, f64)> {
    points
        .filter_map(|(i, v)| {
            v.filter(|v| v.is_finite() && *v > 0.0)
                .map(|v| (i as f64, v))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::super::svg_probe::{hex, log_pixel, polylines, texts, y_ticks};
    use super::*;
    use crate::history::tests::record;

    fn axis(id: &str, law: &str, records: Vec<TrialRecord>) -> AxisTrials {
        AxisTrials {
            axis: id.into(),
            law: law.into(),
            reference: "chirp 0–100 Hz, 2000 samples at 1 ms".into(),
            records,
        }
    }

    #[test]
    fn a_reference_is_described_by_its_band_samples_and_period() {
        let chirp = ilc_proto::ReferenceSpec::paper_chirp(100.0);
        assert_eq!(
            describe_reference(&chirp),
            "chirp 0–100 Hz, 2000 samples at 1 ms"
        );
        let samples = ilc_proto::ReferenceSpec::Samples {
            sample_period: 5e-4,
            values: vec![0.0; 3],
        };
        assert_eq!(describe_reference(&samples), "3 samples at 0.5 ms");
    }

    /// E_rms falling from 1 to `level` with a little wobble, over `n` trials.
    fn settling(level: f64, n: u64, clean: bool) -> Vec<TrialRecord> {
        (1..=n)
            .map(|i| {
                let wobble = 1.0 + 0.02 * ((i % 5) as f64 - 2.0);
                let e = level * wobble + (1.0 - level) * (-(i as f64) / 8.0).exp();
                record(i, e, clean.then_some(0.3 * level * wobble))
            })
            .collect()
    }

    #[test]
    fn the_title_names_axis_law_samples_and_floor() {
        let svg = render_svg(
            &[axis("x", "ag-mfiic", settling(0.1, 50, false))],
            Some(0.1),
        )
        .unwrap();
        assert!(svg.starts_with("<svg"), "{}", &svg[..80]);
        let title = &texts(&svg)[0].content;
        assert_eq!(
            title,
            "E_rms per trial: axis x, law ag-mfiic, chirp 0–100 Hz, 2000 samples at 1 ms, noise \
             floor A = 0.1"
        );
        let none = render_svg(&[axis("x", "mfiic", settling(0.1, 50, false))], None).unwrap();
        assert!(!texts(&none)[0].content.contains("floor"));
        assert!(
            !none.contains(&hex(chart::FLOOR_COLOR)),
            "no floor line when A is unknown"
        );
    }

    /// The floor line: the one group of ≥ 20 dashes of the floor colour on one pixel row
    /// (the legend's swatch has three).
    fn floor_row(svg: &str) -> i32 {
        let dashes: Vec<_> = polylines(svg)
            .into_iter()
            .filter(|p| p.stroke == hex(chart::FLOOR_COLOR))
            .collect();
        let mut rows: Vec<(i32, usize)> = Vec::new();
        for d in &dashes {
            let y = d.points[0].1;
            assert!(
                d.points.iter().all(|p| p.1 == y),
                "a floor dash is not level: {d:?}"
            );
            match rows.iter_mut().find(|r| r.0 == y) {
                Some(r) => r.1 += 1,
                None => rows.push((y, 1)),
            }
        }
        let long: Vec<_> = rows.iter().filter(|r| r.1 >= 20).collect();
        assert_eq!(long.len(), 1, "one dashed floor line: {rows:?}");
        long[0].0
    }

    #[test]
    fn the_floor_is_a_dashed_line_at_the_pixel_of_a() {
        for a in [0.02, 0.033] {
            let svg = render_svg(
                &[axis("x", "ag-mfiic", settling(0.021, 200, false))],
                Some(a),
            )
            .unwrap();
            let expect = log_pixel(&y_ticks(&svg), a);
            let row = floor_row(&svg);
            assert!(
                (row as f64 - expect).abs() <= 1.0,
                "floor at {row}, A = {a} at {expect}: {:?}",
                y_ticks(&svg)
            );
            let texts = texts(&svg);
            let label = format!("noise floor A = {a}");
            assert!(texts.iter().any(|t| t.content == label), "{label}");
            assert!(texts
                .iter()
                .any(|t| t.content == "A" && (t.y - row).abs() <= 1));
        }
    }

    #[test]
    fn tick_labels_sit_near_the_data_and_are_short() {
        let svg = render_svg(&[axis("x", "ag-mfiic", settling(0.021, 200, false))], None).unwrap();
        let ticks = y_ticks(&svg);
        let near = |v: f64| ticks.iter().any(|t| t.0 / v <= 2.5 && v / t.0 <= 2.5);
        assert!(near(0.021), "{ticks:?}");
        for (_, label, _) in &ticks {
            let trailing = label.contains('.') && label.ends_with('0');
            assert!(!trailing && label.len() <= 6, "crowded label {label}");
        }
        // The curve itself lies where the labels say: its last point's pixel matches 0.021·wobble.
        let curve = polylines(&svg)
            .into_iter()
            .filter(|p| p.stroke == hex(chart::look(0).color))
            .flat_map(|p| p.points)
            .max_by_key(|p| p.0)
            .unwrap();
        let last = settling(0.021, 200, false)[199].e_rms;
        assert!((curve.1 as f64 - log_pixel(&ticks, last)).abs() <= 2.0);
    }

    #[test]
    fn spikes_do_not_squash_the_settled_laws() {
        let mut spiky = settling(0.1, 1000, false);
        for r in spiky.iter_mut().filter(|r| r.iteration % 97 == 0) {
            r.e_rms = 180.0;
        }
        let axes = [
            axis("ag", "ag-mfiic", settling(0.021, 1000, false)),
            axis("nl", "nliic", settling(0.041, 1000, false)),
            axis("mf", "mfiic", spiky),
        ];
        let svg = render_svg(&axes, Some(0.02)).unwrap();
        let ticks = y_ticks(&svg);
        let (y021, y041) = (log_pixel(&ticks, 0.021), log_pixel(&ticks, 0.041));
        // On one log axis 0.021 … 180 the two levels would lie 0.29 decades of 3.9 apart,
        // about 35 px of the 480; the broken axis gives them over 100.
        assert!(y021 - y041 > 100.0, "{y041} {y021}: {ticks:?}");
        assert!(
            ticks.iter().any(|t| t.0 >= 100.0),
            "the spikes stay in view: {ticks:?}"
        );
    }

    #[test]
    fn several_axes_share_a_plot_with_a_legend_by_axis() {
        let axes = [
            axis("frf", "ag-frf", settling(0.1, 100, true)),
            axis("ag", "ag-mfiic", settling(0.11, 100, true)),
            axis("mf", "mfiic", settling(0.12, 100, false)),
        ];
        let svg = render_svg(&axes, Some(0.1)).unwrap();
        let texts = texts(&svg);
        assert_eq!(
            texts[0].content,
            "E_rms per trial: axes frf, ag, mf, chirp 0–100 Hz, 2000 samples at 1 ms, noise \
             floor A = 0.1"
        );
        for label in [
            "frf (ag-frf)",
            "ag (ag-mfiic)",
            "mf (mfiic)",
            "noise floor A = 0.1",
        ] {
            assert!(
                texts.iter().any(|t| t.content == label),
                "legend lacks {label}"
            );
        }
        // The noise-free errors sit in a panel of their own, below the measured ones.
        let caption = |start: &str| {
            texts
                .iter()
                .find(|t| t.content.starts_with(start))
                .unwrap()
                .y
        };
        let split = caption("noise-free E_rms");
        assert!(caption("measured E_rms") < split);
        let below = |i: usize| {
            polylines(&svg)
                .into_iter()
                .filter(|p| p.stroke == hex(chart::look(i).color) && p.points.len() > 20)
                .map(|p| p.points.iter().map(|q| q.1).sum::<i32>() / p.points.len() as i32 > split)
                .collect::<Vec<bool>>()
        };
        for i in 0..3 {
            assert!(below(i).contains(&false), "no measured curve of axis {i}");
            assert_eq!(
                below(i).contains(&true),
                i < 2,
                "noise-free curve of axis {i}"
            );
        }
    }

    #[test]
    fn bad_requests_and_nothing_to_plot_are_errors() {
        let err = render_svg(&[axis("x", "mfiic", vec![])], None)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("axis x") && err.contains("nothing to plot"),
            "{err}"
        );
        let zeros = [axis("x", "mfiic", vec![record(1, 0.0, None)])];
        assert!(render_svg(&zeros, None).is_err());
        let ok = settling(0.1, 10, false);
        for floor in [0.0, -0.1, f64::NAN, f64::INFINITY] {
            let err = render_svg(&[axis("x", "mfiic", ok.clone())], Some(floor)).unwrap_err();
            assert!(err.to_string().contains("--floor"), "{err}");
        }
        let twice = check_request(&["x".into(), "y".into(), "x".into()], None).unwrap_err();
        assert!(
            twice.to_string().contains("axis x is given twice"),
            "{twice}"
        );
        assert!(check_request(&["bad id!".into()], None).is_err());
    }
}
