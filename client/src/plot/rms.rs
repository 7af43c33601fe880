//! E_rms against trial, one or several axes overlaid (colour and marker by axis). When a
//! plant sent the noise-free error (the simulator does), it gets a panel of its own under
//! the measured one: it lies a decade or more below, and on a shared axis it would squash
//! the measured levels, which differ by a few per cent, into one line.
//!
//! The measured panel may break its y axis (the first trials and MFIIC's spikes above the
//! settled levels, see `log_axis`); the noise-free panel never does: its smooth decay is the
//! learning transient the plot is for. Runs of an axis (the one in progress and archived
//! ones) are overlaid like axes, each its own line named in the legend.

use ilc_proto::TrialRecord;
use plotters::coord::Shift;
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
    /// The run these trials are of, when one was asked for (`None`: the run in progress).
    pub run: Option<u64>,
    /// The task these trials are of, when one was asked for (`None`: every trial).
    pub task: Option<String>,
    pub law: String,
    /// The reference, as [`describe_reference`] puts it; empty when it is not known (a
    /// task's own, which the server does not send).
    pub reference: String,
    /// What the axis's r, y and e are measured in, when it says.
    pub units: Option<String>,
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
pub fn check_floor_and_axes(axes: &[String], floor: Option<f64>) -> Result<(), Error> {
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

/// How the E_rms plot is drawn, besides its data.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct RmsOptions {
    /// The noise floor A: a dashed line at E_rms = A.
    pub floor: Option<f64>,
    /// Only these trials, and the x axis spans exactly them.
    pub trials: Option<super::TrialRange>,
    /// Trials on a log scale.
    pub log_x: bool,
}

/// The plot as SVG text. Zero errors cannot sit on a log axis and are left out; a curve with
/// no positive E_rms (in `options.trials`) is an error.
pub fn render_svg(axes: &[AxisTrials], options: &RmsOptions) -> Result<String, Error> {
    let plot = Plot::new(axes, options)?;
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, plot.size()).into_drawing_area();
        plot.draw(&root).map_err(plot_err)?;
        root.present().map_err(plot_err)?;
    }
    Ok(svg)
}

/// The series, legend and title of an E_rms plot, ready to draw on any backend.
pub struct Plot {
    title: String,
    /// "E_rms [mm]" when every curve is in mm, else "E_rms".
    y_desc: String,
    entries: Vec<(String, chart::Look)>,
    measured: Vec<Series>,
    clean: Vec<Series>,
    trials: std::ops::Range<f64>,
    options: RmsOptions,
}

impl Plot {
    pub fn new(axes: &[AxisTrials], options: &RmsOptions) -> Result<Plot, Error> {
        check_request(axes, options)?;
        build(axes, options)
    }

    pub fn size(&self) -> (u32, u32) {
        if self.clean.is_empty() {
            (WIDTH, HEIGHT)
        } else {
            (WIDTH, HEIGHT_TWO_PANELS)
        }
    }

    pub fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> chart::DrawResult<DB> {
        let floor = self.options.floor;
        let log_x = self.options.log_x;
        let measured = panel(
            "measured E_rms (noise included)",
            &self.y_desc,
            &self.measured,
            floor,
            &self.trials,
            log_x,
        );
        let clean = LogPanel {
            may_break: false,
            ..panel(
                "noise-free E_rms (r − G·u, sent by simulators)",
                &self.y_desc,
                &self.clean,
                None,
                &self.trials,
                log_x,
            )
        };
        root.fill(&WHITE)?;
        let root = root.titled(&self.title, ("sans-serif", FONT + 6))?;
        let (legend, body) =
            root.split_vertically(chart::legend_height(&self.entries, WIDTH, FONT));
        chart::draw_legend(&legend, &self.entries, FONT)?;
        if self.clean.is_empty() {
            chart::draw_log_panel(&body, &measured)
        } else {
            let (top, bottom) = body.split_vertically(body.dim_in_pixel().1 * 55 / 100);
            chart::draw_log_panel(&top, &measured)?;
            chart::draw_log_panel(&bottom, &clean)
        }
    }
}

fn check_request(axes: &[AxisTrials], options: &RmsOptions) -> Result<(), Error> {
    let ids: Vec<String> = axes.iter().map(|a| a.axis.clone()).collect();
    let mut distinct = ids.clone();
    distinct.dedup();
    check_floor_and_axes(&distinct, options.floor)?;
    for (i, a) in axes.iter().enumerate() {
        if axes[..i].iter().any(|b| b.axis == a.axis && b.run == a.run) {
            return Err(Error::Input(format!("{} is given twice", name(a))));
        }
    }
    Ok(())
}

/// "axis x", "axis x run 2" or "axis x run 2 task b", for messages.
fn name(a: &AxisTrials) -> String {
    let mut name = format!("axis {}", a.axis);
    if let Some(k) = a.run {
        name.push_str(&format!(" run {k}"));
    }
    if let Some(task) = &a.task {
        name.push_str(&format!(" task {task}"));
    }
    name
}

fn build(axes: &[AxisTrials], options: &RmsOptions) -> Result<Plot, Error> {
    let floor = options.floor;
    let wanted = |r: &&TrialRecord| options.trials.is_none_or(|t| t.contains(r.iteration));
    let (mut measured, mut clean, mut entries) = (Vec::new(), Vec::new(), Vec::new());
    for (i, a) in axes.iter().enumerate() {
        let records: Vec<&TrialRecord> = a.records.iter().filter(wanted).collect();
        let points = positive(records.iter().map(|r| (r.iteration, Some(r.e_rms))));
        if points.is_empty() {
            let within = options
                .trials
                .map(|t| format!(" in trials {t}"))
                .unwrap_or_default();
            return Err(Error::Input(format!(
                "{} has no trials with a positive E_rms{within} yet; nothing to plot",
                name(a)
            )));
        }
        let look = chart::look(i);
        let run = a.run.map(|k| format!(" run {k}")).unwrap_or_default();
        let task = a
            .task
            .as_ref()
            .map(|t| format!(" task {t}"))
            .unwrap_or_default();
        entries.push((format!("{}{run}{task} ({})", a.axis, a.law), look));
        measured.push(Series { points, look });
        let points = positive(records.iter().map(|r| (r.iteration, r.e_rms_noise_free)));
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
    // The trials asked for, as far as they are known: a range past the latest trial ends there.
    let (first, last) = match options.trials {
        Some(t) => (t.first as f64, t.last.map_or(last, |l| l as f64)),
        None => (first, last),
    };
    if let Some(a) = floor {
        entries.push(chart::floor_entry(format!("noise floor A = {a}")));
    }
    let units = axes[0].units.as_deref();
    let y_desc = match units {
        Some(u) if axes.iter().all(|a| a.units.as_deref() == Some(u)) => format!("E_rms [{u}]"),
        _ => "E_rms".to_string(),
    };
    Ok(Plot {
        title: title(axes, options),
        y_desc,
        entries,
        measured,
        clean,
        trials: first..last.max(first + 1.0),
        options: *options,
    })
}

fn panel<'a>(
    caption: &str,
    y_desc: &'a str,
    series: &'a [Series],
    floor: Option<f64>,
    trials: &std::ops::Range<f64>,
    log_x: bool,
) -> LogPanel<'a> {
    LogPanel {
        caption: Some(caption.to_string()),
        x_desc: "trial",
        y_desc,
        x_range: trials.clone(),
        series,
        // The second half of the trials: where the laws have settled.
        fit_x_from: Some((trials.start + trials.end) / 2.0),
        floor,
        may_break: true,
        log_x,
        font: FONT,
    }
}

/// "E_rms per trial: axis x, law ag-mfiic, runs 1, 2, chirp 0–100 Hz, 2000 samples at 1 ms,
/// noise floor A = 0.1"; the law if one axis, the runs if asked for, the reference only if
/// all axes share it.
fn title(axes: &[AxisTrials], options: &RmsOptions) -> String {
    let mut parts = Vec::new();
    let mut ids: Vec<&str> = axes.iter().map(|a| a.axis.as_str()).collect();
    ids.dedup();
    match ids[..] {
        [one] => {
            parts.push(format!("axis {one}"));
            parts.push(format!("law {}", axes[0].law));
        }
        _ => parts.push(format!("axes {}", ids.join(", "))),
    }
    let mut runs: Vec<u64> = axes.iter().filter_map(|a| a.run).collect();
    runs.sort_unstable();
    runs.dedup();
    match runs[..] {
        [] => {}
        [one] => parts.push(format!("run {one}")),
        _ => {
            let runs: Vec<String> = runs.iter().map(u64::to_string).collect();
            parts.push(format!("runs {}", runs.join(", ")));
        }
    }
    let mut tasks: Vec<&str> = axes.iter().filter_map(|a| a.task.as_deref()).collect();
    tasks.dedup();
    if let [task] = tasks[..] {
        parts.push(format!("task {task}"));
    }
    if let Some(t) = options.trials {
        parts.push(format!("trials {t}"));
    }
    let mut references: Vec<&str> = axes.iter().map(|a| a.reference.as_str()).collect();
    references.dedup();
    if let [reference] = references[..] {
        if !reference.is_empty() {
            parts.push(reference.to_string());
        }
    }
    if let Some(a) = options.floor {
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
    use super::super::png_probe::{self, Picture};
    use super::super::svg_probe::{hex, log_pixel, polylines, texts, y_ticks};
    use super::*;
    use crate::history::tests::record;

    fn axis(id: &str, law: &str, records: Vec<TrialRecord>) -> AxisTrials {
        AxisTrials {
            units: None,
            axis: id.into(),
            run: None,
            task: None,
            law: law.into(),
            reference: "chirp 0–100 Hz, 2000 samples at 1 ms".into(),
            records,
        }
    }

    fn render(axes: &[AxisTrials], floor: Option<f64>) -> Result<String, Error> {
        render_svg(
            axes,
            &RmsOptions {
                floor,
                ..RmsOptions::default()
            },
        )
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
        let svg = render(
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
        let none = render(&[axis("x", "mfiic", settling(0.1, 50, false))], None).unwrap();
        assert!(!texts(&none)[0].content.contains("floor"));
        assert!(
            !none.contains(&hex(chart::FLOOR_COLOR)),
            "no floor line when A is unknown"
        );
    }

    /// A task's plot says so in its title and legend; a task's own reference is not known,
    /// so the title names none.
    #[test]
    fn a_tasks_trials_are_named_for_the_task() {
        let of_task = AxisTrials {
            task: Some("place".into()),
            reference: String::new(),
            ..axis("x", "ag-frf", settling(0.1, 30, false))
        };
        let plot = Plot::new(std::slice::from_ref(&of_task), &RmsOptions::default()).unwrap();
        assert_eq!(
            plot.title,
            "E_rms per trial: axis x, law ag-frf, task place"
        );
        assert_eq!(plot.entries[0].0, "x task place (ag-frf)");
        let none = AxisTrials {
            records: Vec::new(),
            ..of_task
        };
        let err = render(&[none], None).unwrap_err().to_string();
        assert!(err.starts_with("axis x task place has no trials"), "{err}");
    }

    /// The y axis says the units when every curve shares them, and nothing it cannot.
    #[test]
    fn the_y_axis_names_the_units_every_curve_shares() {
        let in_mm = |id: &str, units: Option<&str>| AxisTrials {
            units: units.map(str::to_string),
            ..axis(id, "mfiic", settling(0.1, 30, false))
        };
        let has = |svg: &str, label: &str| texts(svg).iter().any(|t| t.content == label);
        let both = render(&[in_mm("x", Some("mm")), in_mm("y", Some("mm"))], None).unwrap();
        assert!(has(&both, "E_rms [mm]"), "{both}");
        let mixed = render(&[in_mm("x", Some("mm")), in_mm("y", Some("µm"))], None).unwrap();
        assert!(has(&mixed, "E_rms") && !mixed.contains("[mm]"), "{mixed}");
        let bare = render(&[in_mm("x", None)], None).unwrap();
        assert!(has(&bare, "E_rms"), "{bare}");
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
            let svg = render(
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
        let svg = render(&[axis("x", "ag-mfiic", settling(0.021, 200, false))], None).unwrap();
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
        let svg = render(&axes, Some(0.02)).unwrap();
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
        let svg = render(&axes, Some(0.1)).unwrap();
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
        let err = render(&[axis("x", "mfiic", vec![])], None)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("axis x") && err.contains("nothing to plot"),
            "{err}"
        );
        let zeros = [axis("x", "mfiic", vec![record(1, 0.0, None)])];
        assert!(render(&zeros, None).is_err());
        let ok = settling(0.1, 10, false);
        for floor in [0.0, -0.1, f64::NAN, f64::INFINITY] {
            let err = render(&[axis("x", "mfiic", ok.clone())], Some(floor)).unwrap_err();
            assert!(err.to_string().contains("--floor"), "{err}");
        }
        let twice = check_floor_and_axes(&["x".into(), "y".into(), "x".into()], None).unwrap_err();
        assert!(
            twice.to_string().contains("axis x is given twice"),
            "{twice}"
        );
        assert!(check_floor_and_axes(&["bad id!".into()], None).is_err());
    }

    /// A smooth learning transient: the noise-free E_rms 1 → 0.03 over some 60 trials, the
    /// measured one on a floor of 0.1 with a spike, as a simulator reports them.
    fn transient(n: u64) -> Vec<TrialRecord> {
        (1..=n)
            .map(|i| {
                let clean = 0.03 + 0.97 * (-(i as f64) / 12.0).exp();
                let wobble = 1.0 + 0.03 * ((i * 7 % 11) as f64 / 5.0 - 1.0);
                let measured = if i == 150 {
                    40.0
                } else {
                    (clean * clean + 0.01).sqrt() * wobble
                };
                record(i, measured, Some(clean))
            })
            .collect()
    }

    fn draw(name: &str, axes: &[AxisTrials], options: &RmsOptions) -> Picture {
        let plot = Plot::new(axes, options).unwrap();
        png_probe::draw(name, plot.size(), |root| plot.draw(root))
    }

    /// The y axes of a picture: (column, top row, bottom row) of every vertical black line
    /// at least 40 px tall in the left third (the charts' left edges).
    fn y_axes(p: &Picture) -> Vec<(u32, u32, u32)> {
        p.vertical_black_runs(40)
            .into_iter()
            .filter(|r| r.0 < p.width / 3)
            .collect()
    }

    /// The noise-free panel spans its whole curve on one scale: one y axis below the split,
    /// the curve's colour in every column from the first trial to the last, and its rows
    /// falling steadily (no plateau, break and jump).
    #[test]
    fn the_noise_free_transient_is_drawn_whole() {
        let p = draw(
            "rms_transient",
            &[axis("x", "ag-mfiic", transient(300))],
            &RmsOptions {
                floor: Some(0.1),
                ..RmsOptions::default()
            },
        );
        let axes = y_axes(&p);
        let split = p.height * 55 / 100;
        let below: Vec<_> = axes.iter().filter(|a| a.1 > split).collect();
        let above: Vec<_> = axes.iter().filter(|a| a.2 < split).collect();
        assert_eq!(below.len(), 1, "one unbroken noise-free axis: {axes:?}");
        assert_eq!(
            above.len(),
            2,
            "the measured axis breaks at its spike: {axes:?}"
        );
        let (axis_x, top, bottom) = *below[0];
        let red = chart::look(0).color;
        let columns: Vec<(u32, f64)> = (axis_x + 2..p.width)
            .filter_map(|x| {
                let rows: Vec<u32> = p
                    .rows_of(x, red)
                    .into_iter()
                    .filter(|y| (top..=bottom).contains(y))
                    .collect();
                (!rows.is_empty()).then(|| (x, rows.iter().sum::<u32>() as f64 / rows.len() as f64))
            })
            .collect();
        let (first, last) = (columns[0].0, columns[columns.len() - 1].0);
        assert!(
            columns.len() as u32 >= (last - first) * 9 / 10,
            "the curve has gaps"
        );
        assert!(
            first <= axis_x + 8,
            "the first trial is at the left edge: {first} vs {axis_x}"
        );
        // Falling by the whole height: from near the top (E_rms 1) to near the bottom (0.03).
        assert!(
            columns[0].1 < (top + (bottom - top) / 10) as f64,
            "{:?} of {top}..{bottom}",
            columns[0]
        );
        assert!(columns[columns.len() - 1].1 > (bottom - (bottom - top) / 10) as f64);
        // The decay is smooth: the row only falls (E_rms only falls; anti-aliasing moves a
        // column's mean row by a pixel or two), never by a tenth of the height at once.
        for w in columns.windows(2) {
            let step = w[1].1 - w[0].1;
            assert!(
                step > -3.0 && step < 0.1 * (bottom - top) as f64,
                "a jump at {w:?}"
            );
        }
    }

    /// Every band of every axis, the compressed one above a break too, has at least two tick
    /// marks, each with its label beside it.
    #[test]
    fn every_band_has_two_labelled_ticks() {
        let axes = [
            axis("x", "ag-mfiic", transient(300)),
            axis("y", "mfiic", settling(0.1, 300, false)),
        ];
        let p = draw("rms_bands", &axes, &RmsOptions::default());
        let bands = y_axes(&p);
        assert!(
            bands.len() >= 3,
            "a broken measured axis and the noise-free one: {bands:?}"
        );
        for (x, top, bottom) in bands {
            let ticks = p.grid_rows(x + 1..p.width - 40, top..=bottom);
            assert!(
                ticks.len() >= 2,
                "band {top}..{bottom}: grid lines at {ticks:?}"
            );
            for y in ticks {
                let labels = p.labels_at(x as i32, y, 3);
                assert!(
                    labels.iter().any(|l| l.text.parse::<f64>().is_ok()),
                    "no label at the tick at row {y}: {labels:?}"
                );
            }
        }
    }

    /// The x position of the x tick label `text` (labels are centred on their tick; the
    /// lowest of the texts so written, below the chart, is the x axis's).
    fn x_label(p: &Picture, text: &str) -> i32 {
        let found = p
            .texts
            .iter()
            .filter(|t| t.text == text)
            .max_by_key(|t| t.y);
        found
            .unwrap_or_else(|| panic!("no label {text}: {:?}", p.texts))
            .x
    }

    /// The columns where `color` is drawn between rows `rows`.
    fn columns_of(p: &Picture, color: RGBColor, rows: std::ops::Range<u32>) -> Vec<u32> {
        (0..p.width)
            .filter(|&x| p.rows_of(x, color).iter().any(|y| rows.contains(y)))
            .collect()
    }

    #[test]
    fn a_range_of_trials_spans_the_x_axis() {
        let trials = Some(super::super::TrialRange {
            first: 20,
            last: Some(60),
        });
        let options = RmsOptions {
            trials,
            ..RmsOptions::default()
        };
        let a = [axis("x", "mfiic", settling(0.1, 100, false))];
        let p = draw("rms_trials", &a, &options);
        let (x20, x60) = (x_label(&p, "20"), x_label(&p, "60"));
        let drawn = columns_of(&p, chart::look(0).color, 60..p.height - 60);
        let (first, last) = (drawn[0] as i32, drawn[drawn.len() - 1] as i32);
        // Within a marker's radius (6 px) of the ticks.
        assert!(
            (first - x20).abs() <= 7 && (last - x60).abs() <= 7,
            "{first}..{last} vs {x20}..{x60}"
        );
        let svg = render_svg(&a, &options).unwrap();
        assert!(
            texts(&svg)[0].content.contains("trials 20–60"),
            "{}",
            texts(&svg)[0].content
        );
        let none = RmsOptions {
            trials: Some(super::super::TrialRange {
                first: 200,
                last: None,
            }),
            ..options
        };
        let err = render_svg(&a, &none).unwrap_err().to_string();
        assert!(
            err.contains("axis x has no trials with a positive E_rms in trials 200 on"),
            "{err}"
        );
    }

    #[test]
    fn log_x_gives_each_decade_the_same_width() {
        let options = RmsOptions {
            log_x: true,
            ..RmsOptions::default()
        };
        let p = draw(
            "rms_log_x",
            &[axis("x", "mfiic", settling(0.1, 1000, false))],
            &options,
        );
        let (x1, x10, x100, x1000) = (
            x_label(&p, "1"),
            x_label(&p, "10"),
            x_label(&p, "100"),
            x_label(&p, "1000"),
        );
        let decade = x10 - x1;
        assert!(decade > 100, "{x1} {x10}");
        assert!(
            (x100 - x10 - decade).abs() <= 2 && (x1000 - x100 - decade).abs() <= 2,
            "{x1} {x10} {x100} {x1000}"
        );
        // 1-2-5 between the decades.
        for label in ["2", "5", "20", "50", "200", "500"] {
            x_label(&p, label);
        }
    }

    /// Runs overlaid: each its own colour along the whole curve, named in the legend.
    #[test]
    fn runs_are_overlaid_each_its_own_line() {
        let mut one = axis("x", "mfiic", settling(0.1, 100, false));
        one.run = Some(1);
        let mut two = axis("x", "mfiic", settling(0.3, 100, false));
        two.run = Some(2);
        let curves = [one, two];
        let p = draw("rms_runs", &curves, &RmsOptions::default());
        let colors = [chart::look(0).color, chart::look(1).color];
        // Columns of the chart's right half (settled, the two levels a factor 3 apart) where
        // both colours are drawn.
        let (lo, hi) = (p.width / 2, p.width - 60);
        let both = (lo..hi)
            .filter(|&x| p.colors_in_column(x, &colors).len() == 2)
            .count();
        assert!(
            both as u32 > (hi - lo) * 8 / 10,
            "two lines in {both} of {} columns",
            hi - lo
        );
        let svg = render_svg(&curves, &RmsOptions::default()).unwrap();
        let texts = texts(&svg);
        assert!(
            texts[0]
                .content
                .starts_with("E_rms per trial: axis x, law mfiic, runs 1, 2"),
            "{}",
            texts[0].content
        );
        for label in ["x run 1 (mfiic)", "x run 2 (mfiic)"] {
            assert!(
                texts.iter().any(|t| t.content == label),
                "legend lacks {label}"
            );
        }
        let twice = render_svg(
            &[curves[0].clone(), curves[0].clone()],
            &RmsOptions::default(),
        );
        assert!(twice
            .unwrap_err()
            .to_string()
            .contains("axis x run 1 is given twice"));
    }
}
