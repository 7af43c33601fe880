//! The plant's frequency response as an axis's law estimates it (`ilc-client frf -o`), as a
//! Bode plot over a log frequency axis from the first bin above 0 Hz to Nyquist:
//! - the magnitude 20·log₁₀|Ĝ| in dB, with the band |Ĝ| ± 2·√P shaded (P the estimate's
//!   variance; where |Ĝ| − 2√P ≤ 0 the band reaches the bottom of the panel);
//! - the phase in degrees, (−180°, 180°];
//! - the confidence |Ĝ|²/(|Ĝ|² + P), from 0 to 1.
//!
//! Bins no trial excited have no estimate and leave a gap in every line.

use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;

use super::chart;
use super::plot_err;
use crate::frf::{points, Point};
use crate::Error;

pub const SIZE: (u32, u32) = (960, 860);
const FONT: u32 = 16;
/// The line of Ĝ, and its band (the same blue, light).
pub const LINE_COLOR: RGBColor = RGBColor(31, 119, 180);
pub const BAND_COLOR: RGBColor = RGBColor(198, 219, 239);

/// The plot as SVG text, titled with what the estimate rests on.
pub fn render_svg(frf: &ilc_proto::FrequencyResponse) -> Result<String, Error> {
    let points = points(frf)?;
    let shown: Vec<&Point> = points.iter().filter(|p| p.k > 0).collect();
    if !shown.iter().any(|p| p.magnitude.is_some_and(|m| m > 0.0)) {
        return Err(Error::Input(format!(
            "axis {}: no bin above 0 Hz has an estimate yet; nothing to plot",
            frf.axis
        )));
    }
    let title = crate::frf::describe(frf);
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, SIZE).into_drawing_area();
        draw(&root, &title, &shown).map_err(plot_err)?;
        root.present().map_err(plot_err)?;
    }
    Ok(svg)
}

/// Runs of consecutive bins where `has` holds: a bin without it leaves a gap.
fn spans<'a>(
    points: &'a [&'a Point],
    has: impl Fn(&Point) -> bool + 'a,
) -> impl Iterator<Item = &'a [&'a Point]> {
    points.split(move |p| !has(p)).filter(|s| !s.is_empty())
}

fn db(v: f64) -> f64 {
    20.0 * v.log10()
}

/// |Ĝ| in dB where it has one above 0.
fn magnitude_db(p: &Point) -> Option<f64> {
    p.magnitude.filter(|m| *m > 0.0).map(db)
}

type Panel<'a, DB> = ChartContext<'a, DB, Cartesian2d<LogCoord<f64>, RangedCoordf64>>;

/// One panel over the log frequency axis `f`, with its mesh and labels drawn.
fn panel<'a, DB: DrawingBackend>(
    area: &'a DrawingArea<DB, Shift>,
    caption: &str,
    f: std::ops::Range<f64>,
    y: std::ops::Range<f64>,
    y_desc: &str,
) -> Result<Panel<'a, DB>, DrawingAreaErrorKind<DB::ErrorType>> {
    let mut chart = ChartBuilder::on(area)
        .caption(caption, ("sans-serif", FONT))
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(f.log_scale(), y)?;
    chart
        .configure_mesh()
        .x_desc("frequency f [Hz]")
        .y_desc(y_desc)
        .label_style(("sans-serif", FONT - 2))
        .x_label_formatter(&|f| chart::plain(*f))
        .y_label_formatter(&|v| chart::plain(*v))
        .draw()?;
    Ok(chart)
}

fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    points: &[&Point],
) -> chart::DrawResult<DB> {
    let f_lo = points[0].f_hz;
    let f = f_lo..points[points.len() - 1].f_hz.max(f_lo * 1.01);
    let upper = |p: &Point| p.magnitude.map_or(f64::NAN, |m| db(m + 2.0 * p.std_error));
    let (lo, hi) = points
        .iter()
        .filter_map(|p| magnitude_db(p))
        .chain(points.iter().map(|p| upper(p)).filter(|v| v.is_finite()))
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        });
    // The band may fall far below the line where the estimate is poor: the panel keeps the
    // line in view and lets the band run off its bottom.
    let (lo, hi) = (lo - 3.0, hi + 3.0);
    let lower = |p: &Point| {
        p.magnitude
            .map(|m| m - 2.0 * p.std_error)
            .filter(|v| *v > 0.0)
            .map_or(lo, |v| db(v).max(lo))
    };
    let line = LINE_COLOR.stroke_width(2);

    root.fill(&WHITE)?;
    let root = root.titled(title, ("sans-serif", FONT + 4))?;
    let panels = root.split_evenly((3, 1));

    let caption = "magnitude 20·log10|Ĝ(f)|, band ±2 standard errors";
    let mut chart = panel(&panels[0], caption, f.clone(), lo..hi, "|Ĝ| [dB]")?;
    for span in spans(points, |p| p.magnitude.is_some()) {
        // The band's outline: its upper edge forward, then its lower edge back.
        let upper_edge = span.iter().map(|p| (p.f_hz, upper(p).min(hi)));
        let lower_edge = span.iter().rev().map(|p| (p.f_hz, lower(p)));
        let outline: Vec<(f64, f64)> = upper_edge.chain(lower_edge).collect();
        chart.draw_series(std::iter::once(Polygon::new(outline, BAND_COLOR.filled())))?;
    }
    for span in spans(points, |p| magnitude_db(p).is_some()) {
        let values = span.iter().filter_map(|p| Some((p.f_hz, magnitude_db(p)?)));
        chart.draw_series(LineSeries::new(values, line))?;
    }

    let mut chart = panel(
        &panels[1],
        "phase of Ĝ(f)",
        f.clone(),
        -180.0..180.0,
        "phase [deg]",
    )?;
    for span in spans(points, |p| p.phase_deg.is_some()) {
        let values = span.iter().filter_map(|p| Some((p.f_hz, p.phase_deg?)));
        chart.draw_series(LineSeries::new(values, line))?;
    }

    let caption = "confidence |Ĝ|²/(|Ĝ|² + P)";
    let mut chart = panel(&panels[2], caption, f, 0.0..1.05, "confidence")?;
    let confidence = points.iter().map(|p| (p.f_hz, p.confidence));
    chart.draw_series(LineSeries::new(confidence, line))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::super::svg_probe::{hex, polylines, texts};
    use super::*;
    use ilc_proto::{FrequencyResponse, FrfBin};

    /// A first-order low-pass G = 1/(1 + jf/f_c), f_c = 50 Hz, at N = 2000, T = 1 ms, its
    /// variance growing with f; bins above 400 Hz unexcited.
    fn low_pass() -> FrequencyResponse {
        let bins = (0..=1000)
            .map(|k| {
                let f = k as f64 * 0.5;
                let a = f / 50.0;
                FrfBin {
                    response: (f <= 400.0).then_some((1.0 / (1.0 + a * a), -a / (1.0 + a * a))),
                    variance: if f <= 400.0 { 1e-6 * f } else { 0.0 },
                }
            })
            .collect();
        FrequencyResponse {
            axis: "x".into(),
            law: "ag-frf".into(),
            n: 2000,
            sample_period: 1e-3,
            trials: 40.0,
            bins,
        }
    }

    #[test]
    fn the_bode_plot_draws_magnitude_phase_and_confidence_with_a_gap_where_nothing_is_known() {
        let svg = render_svg(&low_pass()).unwrap();
        let shown: Vec<String> = texts(&svg).into_iter().map(|t| t.content).collect();
        for label in [
            "axis x: Ĝ as ag-frf estimates it from 40 trials, 1001 bins 0.5 Hz apart (N = 2000, T = 1 ms)",
            "-10",
            "-150",
            "150",
            "100",
            "|Ĝ| [dB]",
            "phase [deg]",
            "confidence",
            "frequency f [Hz]",
        ] {
            assert!(shown.iter().any(|t| t == label), "{label} not in {shown:?}");
        }
        let lines: Vec<_> = polylines(&svg)
            .into_iter()
            .filter(|l| l.stroke == hex(LINE_COLOR))
            .collect();
        // Magnitude and phase end at 400 Hz (800 bins from 0.5 Hz); the confidence goes on to
        // Nyquist at 0.
        assert_eq!(
            lines.len(),
            3,
            "{:?}",
            lines.iter().map(|l| l.points.len()).collect::<Vec<_>>()
        );
        assert_eq!(lines[0].points.len(), 800);
        assert_eq!(lines[1].points.len(), 800);
        assert_eq!(lines[2].points.len(), 1000);
        // The magnitude falls (−20 dB a decade above f_c): its last point lies below its first.
        let (first, last) = (lines[0].points[0], lines[0].points[799]);
        assert!(last.1 > first.1 + 100, "{first:?} {last:?}");
        // The phase goes from 0 towards −90°: downwards on the page.
        assert!(lines[1].points[799].1 > lines[1].points[0].1);
        // The band is drawn.
        assert!(svg.contains(&hex(BAND_COLOR)), "no band");
    }

    /// In pixels: each panel has the line, the magnitude panel its band around the line, and
    /// the band widens with the variance (at 400 Hz it is wider than at 5 Hz).
    #[test]
    fn in_pixels_the_band_surrounds_the_magnitude_line_and_widens_with_the_variance() {
        let frf = low_pass();
        let all = points(&frf).unwrap();
        let shown: Vec<&Point> = all.iter().filter(|p| p.k > 0).collect();
        let p = super::super::png_probe::draw("frf", SIZE, |root| draw(root, "frf", &shown));
        let third = p.height / 3;
        let band_rows = |x: u32| -> Vec<u32> {
            p.rows_of(x, BAND_COLOR)
                .into_iter()
                .filter(|y| *y < third)
                .collect()
        };
        // Columns of the magnitude panel, left (low f) and right (near 400 Hz, before the gap).
        let columns: Vec<u32> = (0..p.width)
            .filter(|&x| p.rows_of(x, LINE_COLOR).iter().any(|y| *y < third))
            .collect();
        let (left, right) = (columns[5], columns[columns.len() - 5]);
        let (narrow, wide) = (band_rows(left).len(), band_rows(right).len());
        assert!(
            wide > narrow + 5,
            "band {narrow} px at 5 Hz, {wide} px at 400 Hz"
        );
        // Near 5 Hz the band is thinner than the line; near 400 Hz the line runs inside it.
        let line: Vec<u32> = p
            .rows_of(right, LINE_COLOR)
            .into_iter()
            .filter(|y| *y < third)
            .collect();
        let band = band_rows(right);
        let (lo, hi) = (band.iter().min().unwrap(), band.iter().max().unwrap());
        assert!(
            line.iter().all(|y| y >= lo && y <= hi),
            "line {line:?} outside band {lo}..{hi}"
        );
        for panel in 0..3 {
            let rows = (panel * third + 10)..((panel + 1) * third - 10);
            let drawn =
                (0..p.width).any(|x| p.rows_of(x, LINE_COLOR).iter().any(|y| rows.contains(y)));
            assert!(drawn, "panel {panel} has no line");
        }
    }

    #[test]
    fn nothing_known_above_0_hz_is_refused() {
        let mut frf = low_pass();
        for b in &mut frf.bins[1..] {
            b.response = None;
        }
        let err = render_svg(&frf).unwrap_err().to_string();
        assert!(err.contains("no bin above 0 Hz"), "{err}");
    }
}
