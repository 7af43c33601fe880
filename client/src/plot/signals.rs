//! One trial's signals on a time axis in seconds (t = k·T):
//! - the input u(t) under the reference r(t), with the axis's limits u_min and u_max as
//!   dashed lines and the samples where a limit binds marked;
//! - the error e(t) = r(t) − y(t) under r(t);
//! - the output y(t) over r(t), in one panel (both in output units).
//!
//! Two panels rather than one with two y axes where the units differ: u is in drive units and
//! r in output units, and e is some hundred times smaller than r, so each gets its own
//! linear scale.
//!
//! A limit binds at sample k when u[k] sits at u_min or u_max, or |u[k] − u[k−1]| at max_slew
//! (both within 10⁻⁹ of the signal's scale: the server's projection puts a clamped sample on
//! its bound exactly, up to rounding). That is what the client can tell from the driven input
//! alone: a sample the projection moved lands on a bound, while a proposal the law made
//! within the limits is sent untouched. The trust region (max_change_rms) binds the input as
//! a whole, not a sample, and is not marked. The limits drawn are those of the axis's
//! definition now; an archived run's may have been others.

use plotters::coord::Shift;
use plotters::element::DashedPathElement;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::chart::{self, plain, Look, Marker};
use super::plot_err;
use crate::Error;

pub const SIZE: (u32, u32) = (960, 620);
const FONT: u32 = 16;
/// Share of the height the reference panel gets.
const REFERENCE_SHARE: f64 = 0.38;
/// The reference's line.
pub const REFERENCE_COLOR: RGBColor = RGBColor(90, 90, 90);
/// The limits' dashed lines and the samples at u_min or u_max.
pub const LIMIT_COLOR: RGBColor = RGBColor(214, 39, 40);
/// The samples where the slew limit binds.
pub const SLEW_COLOR: RGBColor = RGBColor(255, 127, 14);
/// A limit binds within this fraction of the signal's scale.
const BIND_TOLERANCE: f64 = 1e-9;

/// Which signal is shown.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Shown<'a> {
    /// The input u the trial was driven with, and the axis's limits.
    Input(&'a ilc_proto::Limits),
    /// The tracking error e = r − y of the trial.
    Error,
    /// The measured output y, over the reference.
    Output,
}

/// One trial's signals, one value per sample.
#[derive(Debug, Clone, Copy)]
pub struct TrialSignal<'a> {
    pub axis: &'a str,
    /// The axis's law, when known: it goes into the title.
    pub law: Option<&'a str>,
    pub trial: u64,
    pub run: u64,
    pub shown: Shown<'a>,
    pub u: &'a [f64],
    pub y: &'a [f64],
    pub reference: &'a [f64],
    /// T in seconds.
    pub sample_period: f64,
    /// What r, y and e are measured in, and u ([`ilc_proto::AxisConfig::units`]); unset,
    /// the labels say "output units" and "drive units".
    pub units: Option<&'a str>,
    pub input_units: Option<&'a str>,
}

/// The samples where a limit binds (see the module docs), each list ascending.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Binding {
    /// u[k] at u_min or u_max.
    pub at_bound: Vec<usize>,
    /// |u[k] − u[k−1]| at max_slew (k ≥ 1).
    pub at_slew: Vec<usize>,
}

pub fn binding(u: &[f64], limits: &ilc_proto::Limits) -> Binding {
    let scale = u.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let tol = BIND_TOLERANCE * scale.max(f64::MIN_POSITIVE);
    let at = |v: f64, bound: Option<f64>| {
        bound.is_some_and(|b| (v - b).abs() <= tol.max(BIND_TOLERANCE * b.abs()))
    };
    let at_bound = (0..u.len())
        .filter(|&k| at(u[k], limits.u_min) || at(u[k], limits.u_max))
        .collect();
    let at_slew = match limits.max_slew {
        Some(s) => (1..u.len())
            .filter(|&k| (u[k] - u[k - 1]).abs() >= s - tol.max(BIND_TOLERANCE * s))
            .collect(),
        None => Vec::new(),
    };
    Binding { at_bound, at_slew }
}

/// The plot as SVG text; unequal lengths, no samples, non-finite values or a sample
/// period that is not a positive number are errors naming the problem.
pub fn render_svg(s: &TrialSignal) -> Result<String, Error> {
    check(s)?;
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, SIZE).into_drawing_area();
        draw(&root, s).map_err(plot_err)?;
        root.present().map_err(plot_err)?;
    }
    Ok(svg)
}

/// Draws `s` (checked: see [`render_svg`]) on `root`.
pub fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    s: &TrialSignal,
) -> chart::DrawResult<DB> {
    let error: Vec<f64> = s.reference.iter().zip(s.y).map(|(r, y)| r - y).collect();
    let output_units = s.units.unwrap_or("output units");
    let r_unit = format!("r [{output_units}]");
    let (symbol, name, unit, values) = match s.shown {
        Shown::Input(_) => (
            "u",
            "input u(t)",
            format!("u [{}]", s.input_units.unwrap_or("drive units")),
            s.u,
        ),
        Shown::Error => (
            "e",
            "error e(t) = r(t) − y(t)",
            format!("e [{output_units}]"),
            &error[..],
        ),
        Shown::Output => (
            "y",
            "output y(t) over reference r(t)",
            format!("r, y [{output_units}]"),
            s.y,
        ),
    };
    let unit = unit.as_str();
    let law = s.law.map(|l| format!(", law {l}")).unwrap_or_default();
    let title = format!(
        "axis {}{law}, run {}, trial {}: {name}",
        s.axis, s.run, s.trial
    );
    let t_end = values.len() as f64 * s.sample_period;
    let r_caption = format!("reference r(t): max |r| {}", sig(peak(s.reference)));
    let reference = Trace {
        values: s.reference,
        color: REFERENCE_COLOR,
    };
    let signal = Trace {
        values,
        color: chart::look(1).color,
    };
    let line = |color| Look {
        color,
        dashed: false,
        marker: None,
        line: true,
    };

    root.fill(&WHITE)?;
    let root = root.titled(&title, ("sans-serif", FONT + 6))?;
    let (width, _) = root.dim_in_pixel();
    let time = |k: usize| k as f64 * s.sample_period;
    match s.shown {
        Shown::Output => {
            let entries = [
                ("r(t), the reference".to_string(), line(REFERENCE_COLOR)),
                ("y(t), measured".to_string(), line(signal.color)),
            ];
            let (legend, body) = root.split_vertically(chart::legend_height(&entries, width, FONT));
            chart::draw_legend(&legend, &entries, FONT)?;
            let panel = Panel {
                caption: format!(
                    "y(t): RMS {}; e = r − y: RMS {}, max |e| {}",
                    sig(rms(s.y)),
                    sig(rms(&error)),
                    sig(peak(&error))
                ),
                y_desc: unit,
                x_desc: Some("time t [s]"),
                traces: vec![reference, signal],
                levels: Vec::new(),
                marks: Vec::new(),
            };
            trace_chart(&body, &panel, t_end, &time)
        }
        Shown::Error => {
            let (_, h) = root.dim_in_pixel();
            let (top, bottom) = root.split_vertically((h as f64 * REFERENCE_SHARE) as u32);
            trace_chart(
                &top,
                &Panel::alone(&r_caption, &r_unit, reference, None),
                t_end,
                &time,
            )?;
            let caption = format!(
                "{symbol}(t): RMS {}, max |{symbol}| {}",
                sig(rms(values)),
                sig(peak(values))
            );
            trace_chart(
                &bottom,
                &Panel::alone(&caption, unit, signal, Some("time t [s]")),
                t_end,
                &time,
            )
        }
        Shown::Input(limits) => {
            let bound = binding(values, limits);
            let caption = format!(
                "{symbol}(t): RMS {}, max |{symbol}| {}",
                sig(rms(values)),
                sig(peak(values))
            );
            let mut panel = Panel::alone(&caption, unit, signal, Some("time t [s]"));
            let (lo, hi) = span(values);
            let reach = hi - lo;
            // A limit far from the input (more than its own span away) would squash it: it is
            // named in the legend but not drawn.
            let near = |b: f64| b >= lo - reach && b <= hi + reach;
            let mut entries = vec![("u(t)".to_string(), line(signal.color))];
            let named: Vec<(&str, f64)> = [("u_min", limits.u_min), ("u_max", limits.u_max)]
                .into_iter()
                .filter_map(|(n, b)| Some((n, b?)))
                .collect();
            if named.is_empty() {
                entries[0].0 = "u(t); the axis sets no u_min or u_max".into();
            } else {
                let words: Vec<String> = named
                    .iter()
                    .map(|(n, b)| {
                        let off = if near(*b) { "" } else { " (off the chart)" };
                        format!("{n} = {}{off}", plain(*b))
                    })
                    .collect();
                entries.push((
                    format!("limits {}", words.join(", ")),
                    Look {
                        color: LIMIT_COLOR,
                        dashed: true,
                        marker: None,
                        line: true,
                    },
                ));
                panel.levels = named
                    .iter()
                    .filter(|(_, b)| near(*b))
                    .map(|(n, b)| (*b, n.to_string()))
                    .collect();
                entries.push((
                    format!("u at u_min or u_max: {} samples", bound.at_bound.len()),
                    marks_look(LIMIT_COLOR, Marker::Circle),
                ));
            }
            if let Some(rate) = limits.max_slew {
                entries.push((
                    format!(
                        "|u[k] − u[k−1]| at max_slew = {}: {} samples",
                        plain(rate),
                        bound.at_slew.len()
                    ),
                    marks_look(SLEW_COLOR, Marker::Triangle),
                ));
            }
            panel.marks = vec![
                Marks {
                    samples: bound.at_bound,
                    color: LIMIT_COLOR,
                    marker: Marker::Circle,
                },
                Marks {
                    samples: bound.at_slew,
                    color: SLEW_COLOR,
                    marker: Marker::Triangle,
                },
            ];
            let (legend, body) = root.split_vertically(chart::legend_height(&entries, width, FONT));
            chart::draw_legend(&legend, &entries, FONT)?;
            let (_, h) = body.dim_in_pixel();
            let (top, bottom) = body.split_vertically((h as f64 * REFERENCE_SHARE) as u32);
            trace_chart(
                &top,
                &Panel::alone(&r_caption, &r_unit, reference, None),
                t_end,
                &time,
            )?;
            trace_chart(&bottom, &panel, t_end, &time)
        }
    }
}

fn marks_look(color: RGBColor, marker: Marker) -> Look {
    Look {
        color,
        dashed: false,
        marker: Some(marker),
        line: false,
    }
}

fn check(s: &TrialSignal) -> Result<(), Error> {
    let bad = |why: String| Err(Error::Input(format!("cannot plot the signals: {why}")));
    if s.reference.is_empty() {
        return bad("the trial has no samples".into());
    }
    for (name, values) in [("input", s.u), ("output", s.y)] {
        if values.len() != s.reference.len() {
            return bad(format!(
                "{} samples of the {name} but {} of the reference",
                values.len(),
                s.reference.len()
            ));
        }
    }
    if !(s.sample_period.is_finite() && s.sample_period > 0.0) {
        return bad(format!(
            "the sample period must be a positive number of seconds, got {}",
            s.sample_period
        ));
    }
    let which = [("input", s.u), ("output", s.y), ("reference", s.reference)];
    for (name, values) in which {
        if let Some(k) = values.iter().position(|v| !v.is_finite()) {
            return bad(format!("the {name} is not finite at sample {k}"));
        }
    }
    Ok(())
}

/// A signal's line.
#[derive(Clone, Copy)]
struct Trace<'a> {
    values: &'a [f64],
    color: RGBColor,
}

/// Samples of the panel's last trace marked with `marker`.
struct Marks {
    samples: Vec<usize>,
    color: RGBColor,
    marker: Marker,
}

/// One chart: its traces (the last on top), dashed levels named at the right edge, marks.
struct Panel<'a> {
    caption: String,
    y_desc: &'a str,
    x_desc: Option<&'a str>,
    traces: Vec<Trace<'a>>,
    levels: Vec<(f64, String)>,
    marks: Vec<Marks>,
}

impl<'a> Panel<'a> {
    fn alone(
        caption: &str,
        y_desc: &'a str,
        trace: Trace<'a>,
        x_desc: Option<&'a str>,
    ) -> Panel<'a> {
        Panel {
            caption: caption.to_string(),
            y_desc,
            x_desc,
            traces: vec![trace],
            levels: Vec::new(),
            marks: Vec::new(),
        }
    }
}

fn span(values: &[f64]) -> (f64, f64) {
    values
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
            (lo.min(*v), hi.max(*v))
        })
}

fn rms(values: &[f64]) -> f64 {
    (values.iter().map(|v| v * v).sum::<f64>() / values.len() as f64).sqrt()
}

fn peak(values: &[f64]) -> f64 {
    values.iter().fold(0.0f64, |m, v| m.max(v.abs()))
}

fn trace_chart<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    panel: &Panel,
    t_end: f64,
    time: &dyn Fn(usize) -> f64,
) -> chart::DrawResult<DB> {
    let (lo, hi) = panel
        .traces
        .iter()
        .map(|t| span(t.values))
        .chain(panel.levels.iter().map(|l| (l.0, l.0)))
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), (a, b)| {
            (lo.min(a), hi.max(b))
        });
    let pad = ((hi - lo) * 0.06)
        .max(hi.abs().max(lo.abs()) * 1e-3)
        .max(1e-12);
    let mut chart = ChartBuilder::on(area)
        .caption(&panel.caption, ("sans-serif", FONT + 2))
        .margin(8)
        .margin_right(FONT * 4)
        .x_label_area_size(if panel.x_desc.is_some() {
            FONT * 3
        } else {
            FONT * 2
        })
        .y_label_area_size(FONT * 5)
        .build_cartesian_2d(0.0..t_end, (lo - pad)..(hi + pad))?;
    let label = |v: &f64| plain(*v);
    let mut mesh = chart.configure_mesh();
    mesh.bold_line_style(RGBColor(225, 225, 225))
        .light_line_style(TRANSPARENT)
        .label_style(("sans-serif", FONT))
        .axis_desc_style(("sans-serif", FONT))
        .x_label_formatter(&label)
        .y_label_formatter(&label)
        .x_labels(10)
        .y_labels(6)
        .y_desc(panel.y_desc);
    if let Some(x_desc) = panel.x_desc {
        mesh.x_desc(x_desc);
    }
    mesh.draw()?;
    let end = t_end;
    for (value, name) in &panel.levels {
        chart.draw_series(std::iter::once(DashedPathElement::new(
            vec![(0.0, *value), (end, *value)],
            8,
            5,
            LIMIT_COLOR.stroke_width(2),
        )))?;
        let style = TextStyle::from(("sans-serif", FONT).into_font())
            .color(&LIMIT_COLOR)
            .pos(Pos::new(HPos::Left, VPos::Center));
        chart.draw_series(std::iter::once(
            EmptyElement::at((end, *value)) + Text::new(name.clone(), (4, 0), style),
        ))?;
    }
    for trace in &panel.traces {
        chart.draw_series(std::iter::once(PathElement::new(
            trace
                .values
                .iter()
                .enumerate()
                .map(|(k, v)| (time(k), *v))
                .collect::<Vec<_>>(),
            trace.color.stroke_width(1),
        )))?;
    }
    if let Some(last) = panel.traces.last() {
        for marks in &panel.marks {
            let shape = chart::marker_shape(marks.marker, 4);
            chart.draw_series(marks.samples.iter().map(|&k| {
                EmptyElement::at((time(k), last.values[k]))
                    + PathElement::new(shape.clone(), marks.color.stroke_width(1))
            }))?;
        }
    }
    Ok(())
}

/// Four significant digits, trailing zeros dropped: 0.02121, 5.5, 1234.
fn sig(v: f64) -> String {
    if v == 0.0 {
        return "0".into();
    }
    let decimals = (3 - v.abs().log10().floor() as i32).max(0) as usize;
    let text = format!("{v:.decimals$}");
    if text.contains('.') {
        text.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        text
    }
}

#[cfg(test)]
mod tests {
    use super::super::png_probe::{self, Picture};
    use super::super::svg_probe::{polylines, texts, Polyline};
    use super::*;

    fn chirp(n: usize, t: f64) -> Vec<f64> {
        (0..n)
            .map(|k| {
                let time = k as f64 * t;
                (std::f64::consts::PI * 100.0 * time * time / (n as f64 * t)).cos()
            })
            .collect()
    }

    fn signal<'a>(
        shown: Shown<'a>,
        u: &'a [f64],
        y: &'a [f64],
        reference: &'a [f64],
        t: f64,
    ) -> TrialSignal<'a> {
        TrialSignal {
            axis: "x",
            law: Some("ag-mfiic"),
            trial: 25,
            run: 1,
            shown,
            u,
            y,
            reference,
            sample_period: t,
            units: None,
            input_units: None,
        }
    }

    #[test]
    fn the_title_and_captions_say_what_is_shown() {
        let none = ilc_proto::Limits::default();
        let r = chirp(2000, 1e-3);
        let u: Vec<f64> = r.iter().map(|v| 5.5 * v).collect();
        let svg = render_svg(&signal(Shown::Input(&none), &u, &r, &r, 1e-3)).unwrap();
        let shown = texts(&svg);
        assert_eq!(
            shown[0].content,
            "axis x, law ag-mfiic, run 1, trial 25: input u(t)"
        );
        let captions: Vec<&str> = shown.iter().map(|t| t.content.as_str()).collect();
        assert!(
            captions.contains(&"reference r(t): max |r| 1"),
            "{captions:?}"
        );
        assert!(
            captions
                .iter()
                .any(|c| c.starts_with("u(t): RMS ") && c.ends_with("max |u| 5.5")),
            "{captions:?}"
        );
        // e = 0.03·sin over whole periods: RMS 0.03/√2 = 0.02121.
        let e: Vec<f64> = (0..2000)
            .map(|k| 0.03 * (k as f64 * 0.01 * std::f64::consts::TAU).sin())
            .collect();
        let y: Vec<f64> = r.iter().zip(&e).map(|(r, e)| r - e).collect();
        let svg = render_svg(&signal(Shown::Error, &r, &y, &r, 1e-3)).unwrap();
        let shown = texts(&svg);
        assert!(shown[0].content.ends_with("error e(t) = r(t) − y(t)"));
        assert!(
            shown
                .iter()
                .any(|t| t.content == "e(t): RMS 0.02121, max |e| 0.03"),
            "{shown:?}"
        );
    }

    #[test]
    fn time_runs_in_seconds_and_every_sample_is_drawn() {
        // 500 samples at T = 2 ms: one second. Labels in samples would run to ~500.
        let none = ilc_proto::Limits::default();
        let r = chirp(500, 2e-3);
        let svg = render_svg(&signal(Shown::Input(&none), &r, &r, &r, 2e-3)).unwrap();
        let texts = texts(&svg);
        assert!(texts.iter().any(|t| t.content == "time t [s]"));
        let x_ticks: Vec<f64> = texts
            .iter()
            .filter(|t| t.anchor == "middle")
            .filter_map(|t| t.content.parse().ok())
            .collect();
        let last = x_ticks.iter().copied().fold(0.0, f64::max);
        assert!(last > 0.5 && last <= 1.0, "{x_ticks:?}");
        let curves: Vec<_> = polylines(&svg)
            .into_iter()
            .filter(|p| p.points.len() == 500)
            .collect();
        assert_eq!(
            curves.len(),
            2,
            "the reference and the signal, every sample"
        );
        // The two panels are stacked, reference above.
        let mid = |p: &Polyline| p.points.iter().map(|q| q.1).sum::<i32>() / 500;
        assert!(mid(&curves[0]) < mid(&curves[1]));
    }

    #[test]
    fn bad_signals_are_refused() {
        let r = chirp(100, 1e-3);
        let short = &r[..99];
        let none = ilc_proto::Limits::default();
        let input = Shown::Input(&none);
        for (s, why) in [
            (
                signal(input, short, &r, &r, 1e-3),
                "99 samples of the input but 100",
            ),
            (
                signal(Shown::Output, &r, short, &r, 1e-3),
                "99 samples of the output but 100",
            ),
            (signal(input, &[], &[], &[], 1e-3), "no samples"),
            (signal(input, &r, &r, &r, 0.0), "sample period"),
            (signal(input, &r, &r, &r, f64::NAN), "sample period"),
        ] {
            let err = render_svg(&s).unwrap_err().to_string();
            assert!(err.contains(why), "{err}");
        }
        let mut nan = r.clone();
        nan[7] = f64::NAN;
        let err = render_svg(&signal(Shown::Error, &r, &nan, &r, 1e-3))
            .unwrap_err()
            .to_string();
        assert!(err.contains("output is not finite at sample 7"), "{err}");
    }

    fn limits(u_min: f64, u_max: f64, max_slew: Option<f64>) -> ilc_proto::Limits {
        ilc_proto::Limits {
            u_min: Some(u_min),
            u_max: Some(u_max),
            max_slew,
            ..ilc_proto::Limits::default()
        }
    }

    /// 1.5·sin clamped into [−1, 1], then the slew limit 0.0213 applied forward: the samples on
    /// the bounds and those the slew limit holds back are known by construction.
    fn clamped(n: usize) -> (Vec<f64>, Vec<usize>, Vec<usize>) {
        let (s, mut u, mut at_bound, mut at_slew) =
            (0.0213, Vec::<f64>::new(), Vec::new(), Vec::new());
        for k in 0..n {
            let p = (1.5 * (k as f64 * std::f64::consts::TAU / n as f64).sin()).clamp(-1.0, 1.0);
            let v = match u.last() {
                Some(&prev) if (p - prev).abs() > s => {
                    at_slew.push(k);
                    prev + s * (p - prev).signum()
                }
                _ => p,
            };
            if (v.abs() - 1.0).abs() <= 1e-9 {
                at_bound.push(k);
            }
            u.push(v);
        }
        (u, at_bound, at_slew)
    }

    #[test]
    fn a_limit_binds_where_u_sits_on_a_bound_or_the_slew_is_at_max_slew() {
        let (u, at_bound, at_slew) = clamped(400);
        assert!(!at_bound.is_empty() && !at_slew.is_empty());
        let b = binding(&u, &limits(-1.0, 1.0, Some(0.0213)));
        assert_eq!(b.at_bound, at_bound);
        assert_eq!(b.at_slew, at_slew);
        // A step a hair short of the slew limit, or a value a hair inside a bound, does not bind.
        let short = [0.0, 0.0213 * (1.0 - 1e-6)];
        assert_eq!(
            binding(&short, &limits(-1.0, 1.0, Some(0.0213))),
            Binding::default()
        );
        let inside = [-1.0 + 1e-6, 0.5, 1.0 - 1e-6];
        assert_eq!(
            binding(&inside, &limits(-1.0, 1.0, None)),
            Binding::default()
        );
        assert_eq!(
            binding(&u, &ilc_proto::Limits::default()),
            Binding::default()
        );
    }

    fn input_picture(name: &str, u: &[f64], l: &ilc_proto::Limits) -> Picture {
        let r = chirp(u.len(), 1e-3);
        let s = signal(Shown::Input(l), u, &r, &r, 1e-3);
        check(&s).unwrap();
        png_probe::draw(name, SIZE, |root| draw(root, &s))
    }

    /// The u plot draws u_min and u_max as dashed lines where the clamped input runs along
    /// them, and marks the bound and slew-limited samples, counted in the legend.
    #[test]
    fn the_u_plot_draws_the_limits_and_marks_the_clamped_samples() {
        let (u, at_bound, at_slew) = clamped(400);
        let l = limits(-1.0, 1.0, Some(0.0213));
        let p = input_picture("u_limits", &u, &l);
        let lines = p.lines_across(LIMIT_COLOR, 0.3);
        assert_eq!(lines.len(), 2, "u_min and u_max: {lines:?}");
        // The middle row of each 2 px dashed line.
        let rows: Vec<u32> = lines.iter().map(|l| (l.0 + l.1) / 2).collect();
        // The input's own line reaches those rows and no further (it is clamped to them).
        let blue = chart::look(1).color;
        let u_rows: Vec<u32> = (0..p.width)
            .flat_map(|x| p.rows_of(x, blue))
            .filter(|&y| y > rows[0] - 40)
            .collect();
        let (top, bottom) = (*u_rows.iter().min().unwrap(), *u_rows.iter().max().unwrap());
        assert!(
            top.abs_diff(rows[0]) <= 2 && bottom.abs_diff(rows[1]) <= 2,
            "u {top}..{bottom}, limits {lines:?}"
        );
        // Marks: the red of the bound marks off the dashed rows, the orange of slew marks.
        let red_off_lines = (0..p.height)
            .filter(|y| !lines.iter().any(|l| (l.0..=l.1).contains(y)))
            .map(|y| p.count_in_row(y, LIMIT_COLOR))
            .sum::<usize>();
        assert!(
            red_off_lines > at_bound.len(),
            "bound marks drawn: {red_off_lines}"
        );
        let orange = (0..p.height)
            .map(|y| p.count_in_row(y, SLEW_COLOR))
            .sum::<usize>();
        assert!(orange > at_slew.len(), "slew marks drawn: {orange}");
        let svg = render_svg(&signal(Shown::Input(&l), &u, &u, &u, 1e-3)).unwrap();
        let texts: Vec<String> = texts(&svg).into_iter().map(|t| t.content).collect();
        for label in [
            "limits u_min = -1, u_max = 1".to_string(),
            format!("u at u_min or u_max: {} samples", at_bound.len()),
            format!(
                "|u[k] − u[k−1]| at max_slew = 0.0213: {} samples",
                at_slew.len()
            ),
            "u_min".into(),
            "u_max".into(),
        ] {
            assert!(texts.contains(&label), "{label} not in {texts:?}");
        }
    }

    /// A limit far from the input is named, not drawn: it would squash the input into a line.
    #[test]
    fn a_far_limit_is_named_off_the_chart() {
        let u: Vec<f64> = chirp(300, 1e-3).iter().map(|v| 0.5 * v).collect();
        let l = limits(-0.6, 100.0, None);
        let p = input_picture("u_far_limit", &u, &l);
        assert_eq!(
            p.lines_across(LIMIT_COLOR, 0.3).len(),
            1,
            "only u_min is near"
        );
        let svg = render_svg(&signal(Shown::Input(&l), &u, &u, &u, 1e-3)).unwrap();
        assert!(
            svg.contains("limits u_min = -0.6, u_max = 100 (off the chart)"),
            "{svg}"
        );
        let none = ilc_proto::Limits::default();
        let svg = render_svg(&signal(Shown::Input(&none), &u, &u, &u, 1e-3)).unwrap();
        assert!(svg.contains("u(t); the axis sets no u_min or u_max"));
    }

    /// y over r: one panel, the reference and the output both drawn in its columns.
    #[test]
    fn the_y_plot_draws_y_over_r() {
        let r = chirp(500, 1e-3);
        // y lags r by 5 samples: the two lines part where r moves fast.
        let y: Vec<f64> = (0..500usize)
            .map(|k| r[k.saturating_sub(5)] * 0.9)
            .collect();
        let s = signal(Shown::Output, &r, &y, &r, 1e-3);
        let p = png_probe::draw("y_over_r", SIZE, |root| draw(root, &s));
        let colors = [REFERENCE_COLOR, chart::look(1).color];
        let (lo, hi) = (p.width / 5, p.width * 4 / 5);
        let both = (lo..hi)
            .filter(|&x| p.colors_in_column(x, &colors).len() == 2)
            .count();
        assert!(
            both as u32 > (hi - lo) * 9 / 10,
            "both lines in {both} of {} columns",
            hi - lo
        );
        // One panel: one y axis.
        let axes = p.vertical_black_runs(100);
        assert_eq!(axes.len(), 1, "{axes:?}");
        let texts: Vec<String> = p.texts.iter().map(|t| t.text.clone()).collect();
        for label in [
            "r(t), the reference",
            "y(t), measured",
            "r, y [output units]",
        ] {
            assert!(texts.iter().any(|t| t == label), "{label} not in {texts:?}");
        }
    }
}
