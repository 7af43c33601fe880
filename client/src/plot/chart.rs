//! Drawing a log-y line chart that reads well ([`draw_log_panel`]) and a legend strip
//! ([`draw_legend`]), on any plotters backend. The axis arithmetic is in `log_axis`.
//!
//! Both `ilc-client plot` and `ilc-repro`'s figures draw with this module (repro includes
//! the file by path: the two crates share no library that could hold it), so a law looks
//! the same in the client's plot and the study's figures.
//!
//! A series is told apart by colour and marker, so the plot survives grey-scale printing;
//! the roughest series are drawn first, so a smooth one is never buried under a noisy one.
//! The legend sits above the chart, never on the data; the noise floor is a dashed line over
//! the curves, named in the legend and marked `A` at the right edge. Only labelled ticks get
//! grid lines (no minor grid). A broken axis (see `log_axis`) is drawn as two charts sharing
//! the x axis, with `//` marks at the break; a panel may refuse the break (`may_break`) and
//! show all its points on one scale. The x axis is linear, or logarithmic with 1-2-5 ticks.

use std::ops::Range;

use plotters::coord::ranged1d::{Ranged, ValueFormatter};
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::element::DashedPathElement;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::log_axis::{self, Band, Tick};

pub type DrawResult<DB> = Result<(), DrawingAreaErrorKind<<DB as DrawingBackend>::ErrorType>>;

const PALETTE: [RGBColor; 8] = [
    RGBColor(214, 39, 40),   // red
    RGBColor(31, 119, 180),  // blue
    RGBColor(44, 160, 44),   // green
    RGBColor(148, 103, 189), // purple
    RGBColor(255, 127, 14),  // orange
    RGBColor(23, 190, 207),  // cyan
    RGBColor(140, 86, 75),   // brown
    RGBColor(227, 119, 194), // pink
];
/// The noise-floor line and its label.
pub const FLOOR_COLOR: RGBColor = RGBColor(64, 64, 64);
const GRID: RGBColor = RGBColor(225, 225, 225);
/// Markers along a series: about this many over its length.
const MARKERS_PER_SERIES: usize = 12;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Marker {
    Circle,
    Triangle,
    Square,
    Diamond,
    Cross,
}

const MARKERS: [Marker; 5] = [
    Marker::Circle,
    Marker::Triangle,
    Marker::Square,
    Marker::Diamond,
    Marker::Cross,
];

/// How a series (or a legend entry) is drawn.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Look {
    pub color: RGBColor,
    pub dashed: bool,
    pub marker: Option<Marker>,
    /// The legend draws a line swatch (else the marker alone: marked samples).
    pub line: bool,
}

/// The look of the `i`-th series: its own colour and marker, solid.
pub fn look(i: usize) -> Look {
    Look {
        color: PALETTE[i % PALETTE.len()],
        dashed: false,
        marker: Some(MARKERS[i % MARKERS.len()]),
        line: true,
    }
}

/// The legend entry of the noise-floor line.
pub fn floor_entry(label: String) -> (String, Look) {
    let look = Look {
        color: FLOOR_COLOR,
        dashed: true,
        marker: None,
        line: true,
    };
    (label, look)
}

/// One curve: points (x, y), y > 0 drawn (others break the line). Its name is in the
/// legend entries the caller draws with the same look.
#[derive(Debug, Clone)]
pub struct Series {
    pub points: Vec<(f64, f64)>,
    pub look: Look,
}

/// A log-y chart of several series.
pub struct LogPanel<'a> {
    /// Drawn centred above the chart.
    pub caption: Option<String>,
    pub x_desc: &'a str,
    pub y_desc: &'a str,
    pub x_range: Range<f64>,
    pub series: &'a [Series],
    /// Fit the y range to the points at x ≥ this (a learning curve's settled part; see
    /// `log_axis`), or to all points.
    pub fit_x_from: Option<f64>,
    /// The noise floor: a dashed horizontal line at y = A, labelled.
    pub floor: Option<f64>,
    /// Spikes far above the fitted range may break the y axis (see `log_axis`); `false`:
    /// one band from the smallest point to the largest, fitted to all of them.
    pub may_break: bool,
    /// x on a log scale (every x > 0), ticks 1-2-5 per decade.
    pub log_x: bool,
    /// Label font size in pixels; captions are a little larger.
    pub font: u32,
}

/// Which part of a (possibly broken) y axis a chart is.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Part {
    Whole,
    Upper,
    Lower,
}

pub fn draw_log_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    panel: &LogPanel,
) -> DrawResult<DB> {
    let font = panel.font;
    let area = match &panel.caption {
        Some(caption) => area.titled(caption, ("sans-serif", font + 4))?,
        None => area.clone(),
    };
    let floor: Vec<f64> = panel.floor.into_iter().collect();
    let points = || panel.series.iter().flat_map(|s| s.points.iter());
    let largest = points()
        .map(|p| p.1)
        .filter(|v| v.is_finite())
        .fold(0.0, f64::max);
    let from = panel.fit_x_from.unwrap_or(f64::NEG_INFINITY);
    let bands = if panel.may_break {
        let fitted = log_axis::bands(
            points().filter(|p| p.0 >= from).map(|p| p.1),
            largest,
            &floor,
        );
        // A curve that is zero where it is fitted still has its earlier points to show.
        fitted.or_else(|| log_axis::bands(points().map(|p| p.1), largest, &floor))
    } else {
        log_axis::whole(points().map(|p| p.1), &floor)
    };
    let Some(bands) = bands else {
        let (w, h) = area.dim_in_pixel();
        let style = TextStyle::from(("sans-serif", font).into_font())
            .pos(Pos::new(HPos::Center, VPos::Center));
        return area.draw_text(
            "no positive values to show",
            &style,
            (w as i32 / 2, h as i32 / 2),
        );
    };
    let Some(upper) = bands.upper else {
        return band_chart(&area, panel, bands.main, Part::Whole);
    };
    let (_, h) = area.dim_in_pixel();
    let plot_h = h.saturating_sub(x_label_area(font) + 2 * GAP);
    let top_h = (plot_h as f64 * log_axis::UPPER_SHARE) as u32 + GAP;
    let (top, bottom) = area.split_vertically(top_h);
    band_chart(&top, panel, upper, Part::Upper)?;
    band_chart(&bottom, panel, bands.main, Part::Lower)
}

/// Half the gap between the bands of a broken axis, in pixels.
const GAP: u32 = 6;

fn x_label_area(font: u32) -> u32 {
    font * 3 + 4
}

/// The x axis runs this share of the x range past the first and last x.
const X_MARGIN: f64 = 0.015;

/// Pixels between x tick labels at least, on a log x axis.
fn x_label_gap(font: u32) -> f64 {
    font as f64 * 4.0
}

fn band_chart<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    panel: &LogPanel,
    band: Band,
    part: Part,
) -> DrawResult<DB> {
    // A margin of 1.5 % each side keeps the first and last markers off the axes.
    let (start, end) = (panel.x_range.start, panel.x_range.end);
    if !panel.log_x {
        let pad = X_MARGIN * (end - start);
        let x: RangedCoordf64 = ((start - pad)..(end + pad)).into();
        return band_chart_on(area, panel, band, part, x, &|v: &f64| plain(*v));
    }
    let (w, _) = area.dim_in_pixel();
    let width = w.saturating_sub(panel.font * 7).max(1) as f64;
    let factor = (end / start).powf(X_MARGIN);
    let range = (start / factor)..(end * factor);
    let ticks = log_axis::ticks(
        Band {
            lo: range.start,
            hi: range.end,
        },
        width,
        x_label_gap(panel.font),
    );
    let keys: Vec<f64> = ticks.iter().map(|t| t.value).collect();
    let x = range.log_scale().with_key_points(keys);
    band_chart_on(area, panel, band, part, x, &|v: &f64| {
        nearest_label(&ticks, *v)
    })
}

fn band_chart_on<DB: DrawingBackend, X: Ranged<ValueType = f64> + ValueFormatter<f64>>(
    area: &DrawingArea<DB, Shift>,
    panel: &LogPanel,
    band: Band,
    part: Part,
    x: X,
    x_label: &dyn Fn(&f64) -> String,
) -> DrawResult<DB> {
    let font = panel.font;
    let (margin_top, margin_bottom) = match part {
        Part::Whole => (GAP, 0),
        Part::Upper => (GAP, GAP),
        Part::Lower => (GAP, 0),
    };
    let x_area = if part == Part::Upper {
        0
    } else {
        x_label_area(font)
    };
    let (_, h) = area.dim_in_pixel();
    let plot_h = h.saturating_sub(margin_top + margin_bottom + x_area).max(1);
    let ticks = log_axis::ticks(band, plot_h as f64, 2.2 * font as f64);
    let tick_values: Vec<f64> = ticks.iter().map(|t| t.value).collect();
    let mut chart = ChartBuilder::on(area)
        .margin_top(margin_top)
        .margin_bottom(margin_bottom)
        .margin_right(font * 2)
        .x_label_area_size(x_area)
        .y_label_area_size(font * 5)
        .build_cartesian_2d(
            x,
            (band.lo..band.hi).log_scale().with_key_points(tick_values),
        )?;
    let y_label = |v: &f64| nearest_label(&ticks, *v);
    let mut mesh = chart.configure_mesh();
    mesh.bold_line_style(GRID)
        .light_line_style(TRANSPARENT)
        .label_style(("sans-serif", font))
        .axis_desc_style(("sans-serif", font))
        .y_label_formatter(&y_label)
        .x_label_formatter(x_label)
        .x_labels(8);
    if part == Part::Upper {
        mesh.disable_x_axis();
    } else {
        mesh.x_desc(panel.x_desc).y_desc(panel.y_desc);
    }
    mesh.draw()?;

    let (x0, x1) = (panel.x_range.start, panel.x_range.end);
    let count = panel.series.len().max(1);
    let mut order: Vec<usize> = (0..panel.series.len()).collect();
    order.sort_by(|&a, &b| roughness(&panel.series[b]).total_cmp(&roughness(&panel.series[a])));
    for i in order {
        let s = &panel.series[i];
        let style = s.look.color.stroke_width(1);
        for piece in log_axis::clip(&s.points, band) {
            if s.look.dashed {
                chart.draw_series(std::iter::once(DashedPathElement::new(piece, 6, 4, style)))?;
            } else {
                chart.draw_series(std::iter::once(PathElement::new(piece, style)))?;
            }
        }
        if let Some(m) = s.look.marker {
            let shape = marker_shape(m, font as i32 / 3 + 1);
            let stride = (s.points.len() / MARKERS_PER_SERIES).max(1);
            let phase = i * stride / count;
            let marked = s
                .points
                .iter()
                .enumerate()
                .filter(|(k, p)| (k + stride - phase).is_multiple_of(stride) && band.contains(p.1))
                .map(|(_, p)| EmptyElement::at(*p) + PathElement::new(shape.clone(), style));
            chart.draw_series(marked)?;
        }
        if part != Part::Upper {
            // Below the main band: clipped to its bottom edge, marked with a ▼.
            let below = s
                .points
                .iter()
                .filter(|p| p.1 > 0.0 && p.1 < band.lo)
                .map(|p| EmptyElement::at((p.0, band.lo)) + down_triangle(s.look.color));
            chart.draw_series(below)?;
        }
    }
    if let Some(a) = panel.floor.filter(|a| band.contains(*a)) {
        chart.draw_series(std::iter::once(DashedPathElement::new(
            vec![(x0, a), (x1, a)],
            8,
            5,
            FLOOR_COLOR.stroke_width(2),
        )))?;
        let style = TextStyle::from(("sans-serif", font).into_font())
            .color(&FLOOR_COLOR)
            .pos(Pos::new(HPos::Left, VPos::Center));
        chart.draw_series(std::iter::once(
            EmptyElement::at((x1, a)) + Text::new("A", (4, 0), style),
        ))?;
    }
    // `//` on both sides of the break.
    let at = match part {
        Part::Whole => return Ok(()),
        Part::Upper => band.lo,
        Part::Lower => band.hi,
    };
    let slash = |x| {
        EmptyElement::at((x, at)) + PathElement::new(vec![(-5, 3), (5, -3)], BLACK.stroke_width(1))
    };
    chart.draw_series([slash(x0), slash(x1)])?;
    Ok(())
}

fn down_triangle(color: RGBColor) -> Polygon<(i32, i32)> {
    Polygon::new(vec![(-4, -7), (4, -7), (0, 0)], color.filled())
}

/// The outline of marker `m`, `r` pixels in radius, as one path in pixel offsets (the
/// cross retraces its centre), so every kind draws as the same element type.
pub fn marker_shape(m: Marker, r: i32) -> Vec<(i32, i32)> {
    match m {
        Marker::Circle => (0..=8)
            .map(|k| {
                let phi = k as f64 * std::f64::consts::TAU / 8.0;
                let at = |v: f64| (r as f64 * v).round() as i32;
                (at(phi.cos()), at(phi.sin()))
            })
            .collect(),
        Marker::Triangle => vec![(-r, r), (r, r), (0, -r), (-r, r)],
        Marker::Square => vec![(-r, -r), (r, -r), (r, r), (-r, r), (-r, -r)],
        Marker::Diamond => vec![(0, -r), (r, 0), (0, r), (-r, 0), (0, -r)],
        Marker::Cross => vec![(-r, -r), (r, r), (0, 0), (-r, r), (r, -r)],
    }
}

/// Σ |Δ ln y| over the series: how much it wanders up and down.
fn roughness(s: &Series) -> f64 {
    s.points
        .windows(2)
        .filter(|w| w[0].1 > 0.0 && w[1].1 > 0.0)
        .map(|w| (w[1].1 / w[0].1).ln().abs())
        .filter(|d| d.is_finite())
        .sum()
}

/// The label of the tick nearest `v` in log distance (plotters asks by value).
fn nearest_label(ticks: &[Tick], v: f64) -> String {
    ticks
        .iter()
        .min_by(|a, b| {
            let d = |t: &Tick| (t.value / v).ln().abs();
            d(a).total_cmp(&d(b))
        })
        .map(|t| t.label.clone())
        .unwrap_or_default()
}

/// A linear-axis value without float noise: 300 not 300.0, 0.3 not 0.30000000000000004.
pub fn plain(v: f64) -> String {
    let r = (v * 1e9).round() / 1e9;
    if r == 0.0 {
        "0".into()
    } else {
        format!("{r}")
    }
}

/// Pixel width of `text` at `font` (plotters' SVG backend measures no fonts: an estimate).
fn text_width(text: &str, font: u32) -> u32 {
    (text.chars().count() as f64 * font as f64 * 0.56) as u32
}

const SWATCH: u32 = 30;

/// Rows of legend entries that fit `width`: indices into `entries`.
fn legend_rows(entries: &[(String, Look)], width: u32, font: u32) -> Vec<Vec<usize>> {
    let mut rows: Vec<Vec<usize>> = Vec::new();
    let mut used = 0;
    for (i, (label, _)) in entries.iter().enumerate() {
        let w = SWATCH + 6 + text_width(label, font) + 2 * font;
        match rows.last_mut() {
            Some(row) if used + w <= width => row.push(i),
            _ => {
                rows.push(vec![i]);
                used = 0;
            }
        }
        used += w;
    }
    rows
}

/// The height [`draw_legend`] needs for `entries` across `width` pixels.
pub fn legend_height(entries: &[(String, Look)], width: u32, font: u32) -> u32 {
    legend_rows(entries, width, font).len() as u32 * (font * 2) + font / 2
}

/// One centred row (or more) of line swatch, marker and label per entry.
pub fn draw_legend<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    entries: &[(String, Look)],
    font: u32,
) -> DrawResult<DB> {
    let (width, _) = area.dim_in_pixel();
    let text =
        TextStyle::from(("sans-serif", font).into_font()).pos(Pos::new(HPos::Left, VPos::Center));
    for (r, row) in legend_rows(entries, width, font).iter().enumerate() {
        let widths: Vec<u32> = row
            .iter()
            .map(|&i| SWATCH + 6 + text_width(&entries[i].0, font) + 2 * font)
            .collect();
        let mut x = (width.saturating_sub(widths.iter().sum::<u32>()) / 2) as i32;
        let y = (r as u32 * font * 2 + font) as i32;
        for (&i, w) in row.iter().zip(&widths) {
            let (label, look) = &entries[i];
            let line = vec![(x, y), (x + SWATCH as i32, y)];
            let style = look.color.stroke_width(2);
            match (look.line, look.dashed) {
                (false, _) => {}
                (true, true) => area.draw(&DashedPathElement::new(line, 6, 4, style))?,
                (true, false) => area.draw(&PathElement::new(line, style))?,
            }
            if let Some(m) = look.marker {
                let centre = (x + SWATCH as i32 / 2, y);
                let shape = marker_shape(m, font as i32 / 3 + 1);
                area.draw(&(EmptyElement::at(centre) + PathElement::new(shape, look.color)))?;
            }
            area.draw_text(label, &text, (x + SWATCH as i32 + 6, y))?;
            x += *w as i32;
        }
    }
    Ok(())
}
