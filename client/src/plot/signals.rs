//! One trial's signals: the reference r(t) above, the input u(t) or the error
//! e(t) = r(t) − y(t) below, on a shared time axis in seconds (t = k·T).
//!
//! Two panels rather than one with two y axes: u is in drive units and r in output units,
//! and e is some hundred times smaller than r, so each gets its own linear scale.

use plotters::coord::Shift;
use plotters::prelude::*;

use super::chart::{self, plain};
use super::plot_err;
use crate::Error;

const SIZE: (u32, u32) = (960, 620);
const FONT: u32 = 16;
/// Share of the height the reference panel gets.
const REFERENCE_SHARE: f64 = 0.38;

/// Which signal the lower panel shows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Shown {
    /// The input u the trial was driven with.
    Input,
    /// The tracking error e = r − y of the trial.
    Error,
}

/// One trial's signal and its reference, one value per sample.
#[derive(Debug, Clone, Copy)]
pub struct TrialSignal<'a> {
    pub axis: &'a str,
    /// The axis's law, when known: it goes into the title.
    pub law: Option<&'a str>,
    pub trial: u64,
    pub shown: Shown,
    /// u(kT) or e(kT).
    pub values: &'a [f64],
    pub reference: &'a [f64],
    /// T in seconds.
    pub sample_period: f64,
}

/// The plot as SVG text; unequal lengths, no samples, non-finite values or a sample
/// period that is not a positive number are errors naming the problem.
pub fn render_svg(s: &TrialSignal) -> Result<String, Error> {
    check(s)?;
    let (symbol, name, unit) = match s.shown {
        Shown::Input => ("u", "input u(t)", "u [drive units]"),
        Shown::Error => ("e", "error e(t) = r(t) − y(t)", "e [output units]"),
    };
    let law = s.law.map(|l| format!(", law {l}")).unwrap_or_default();
    let title = format!("axis {}{law}, trial {}: {name}", s.axis, s.trial);
    let n = s.values.len();
    let t_end = n as f64 * s.sample_period;
    let rms = (s.values.iter().map(|v| v * v).sum::<f64>() / n as f64).sqrt();
    let peak = s.values.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let caption = format!(
        "{symbol}(t): RMS {}, max |{symbol}| {}",
        sig(rms),
        sig(peak)
    );
    let r_peak = s.reference.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let r_caption = format!("reference r(t): max |r| {}", sig(r_peak));

    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, SIZE).into_drawing_area();
        root.fill(&WHITE).map_err(plot_err)?;
        let root = root
            .titled(&title, ("sans-serif", FONT + 6))
            .map_err(plot_err)?;
        let (_, h) = root.dim_in_pixel();
        let (top, bottom) = root.split_vertically((h as f64 * REFERENCE_SHARE) as u32);
        let time = |k: usize| k as f64 * s.sample_period;
        let reference = Trace {
            caption: &r_caption,
            y_desc: "r [output units]",
            values: s.reference,
            color: RGBColor(90, 90, 90),
            x_desc: None,
        };
        trace_chart(&top, &reference, t_end, &time).map_err(plot_err)?;
        let signal = Trace {
            caption: &caption,
            y_desc: unit,
            values: s.values,
            color: chart::look(1).color,
            x_desc: Some("time t [s]"),
        };
        trace_chart(&bottom, &signal, t_end, &time).map_err(plot_err)?;
        root.present().map_err(plot_err)?;
    }
    Ok(svg)
}

fn check(s: &TrialSignal) -> Result<(), Error> {
    let bad = |why: String| Err(Error::Input(format!("cannot plot the signals: {why}")));
    if s.values.is_empty() {
        return bad("the trial has no samples".into());
    }
    if s.values.len() != s.reference.len() {
        return bad(format!(
            "{} samples of the signal but {} of the reference",
            s.values.len(),
            s.reference.len()
        ));
    }
    if !(s.sample_period.is_finite() && s.sample_period > 0.0) {
        return bad(format!(
            "the sample period must be a positive number of seconds, got {}",
            s.sample_period
        ));
    }
    let which = [("signal", s.values), ("reference", s.reference)];
    for (name, values) in which {
        if let Some(k) = values.iter().position(|v| !v.is_finite()) {
            return bad(format!("the {name} is not finite at sample {k}"));
        }
    }
    Ok(())
}

struct Trace<'a> {
    caption: &'a str,
    y_desc: &'a str,
    values: &'a [f64],
    color: RGBColor,
    x_desc: Option<&'a str>,
}

fn trace_chart<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    trace: &Trace,
    t_end: f64,
    time: &dyn Fn(usize) -> f64,
) -> chart::DrawResult<DB> {
    let (lo, hi) = trace
        .values
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
            (lo.min(*v), hi.max(*v))
        });
    let pad = ((hi - lo) * 0.06)
        .max(hi.abs().max(lo.abs()) * 1e-3)
        .max(1e-12);
    let mut chart = ChartBuilder::on(area)
        .caption(trace.caption, ("sans-serif", FONT + 2))
        .margin(8)
        .margin_right(FONT * 2)
        .x_label_area_size(if trace.x_desc.is_some() {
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
        .y_desc(trace.y_desc);
    if let Some(x_desc) = trace.x_desc {
        mesh.x_desc(x_desc);
    }
    mesh.draw()?;
    chart.draw_series(std::iter::once(PathElement::new(
        trace
            .values
            .iter()
            .enumerate()
            .map(|(k, v)| (time(k), *v))
            .collect::<Vec<_>>(),
        trace.color.stroke_width(1),
    )))?;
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
        shown: Shown,
        values: &'a [f64],
        reference: &'a [f64],
        t: f64,
    ) -> TrialSignal<'a> {
        TrialSignal {
            axis: "x",
            law: Some("ag-mfiic"),
            trial: 25,
            shown,
            values,
            reference,
            sample_period: t,
        }
    }

    #[test]
    fn the_title_and_captions_say_what_is_shown() {
        let r = chirp(2000, 1e-3);
        let u: Vec<f64> = r.iter().map(|v| 5.5 * v).collect();
        let svg = render_svg(&signal(Shown::Input, &u, &r, 1e-3)).unwrap();
        let shown = texts(&svg);
        assert_eq!(
            shown[0].content,
            "axis x, law ag-mfiic, trial 25: input u(t)"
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
        let svg = render_svg(&signal(Shown::Error, &e, &r, 1e-3)).unwrap();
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
        let r = chirp(500, 2e-3);
        let svg = render_svg(&signal(Shown::Input, &r, &r, 2e-3)).unwrap();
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
        for (s, why) in [
            (
                signal(Shown::Input, short, &r, 1e-3),
                "99 samples of the signal but 100",
            ),
            (signal(Shown::Input, &[], &[], 1e-3), "no samples"),
            (signal(Shown::Input, &r, &r, 0.0), "sample period"),
            (signal(Shown::Input, &r, &r, f64::NAN), "sample period"),
        ] {
            let err = render_svg(&s).unwrap_err().to_string();
            assert!(err.contains(why), "{err}");
        }
        let mut nan = r.clone();
        nan[7] = f64::NAN;
        let err = render_svg(&signal(Shown::Error, &nan, &r, 1e-3))
            .unwrap_err()
            .to_string();
        assert!(err.contains("signal is not finite at sample 7"), "{err}");
    }
}
