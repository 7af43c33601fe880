//! Test helpers: read back what plotters' SVG backend wrote (texts, polylines), so tests
//! can pin a plot's elements by position. Shared with repro's figure tests (included by path).

/// A `<text>` element: its anchor's y, `text-anchor` and content.
#[derive(Debug, Clone, PartialEq)]
pub struct Text {
    pub y: i32,
    pub anchor: String,
    pub content: String,
}

/// A `<polyline>`: its stroke colour (`#rrggbb`) and points.
#[derive(Debug, Clone, PartialEq)]
pub struct Polyline {
    pub stroke: String,
    pub points: Vec<(i32, i32)>,
}

fn attr<'a>(tag: &'a str, name: &str) -> Option<&'a str> {
    let start = tag.find(&format!(" {name}=\""))? + name.len() + 3;
    let len = tag[start..].find('"')?;
    Some(&tag[start..start + len])
}

pub fn texts(svg: &str) -> Vec<Text> {
    svg.split("<text ")
        .skip(1)
        .filter_map(|rest| {
            let (tag, body) = rest.split_once('>')?;
            let (content, _) = body.split_once("</text>")?;
            Some(Text {
                y: attr(tag, "y")?.parse().ok()?,
                anchor: attr(tag, "text-anchor")?.to_string(),
                content: content.trim().to_string(),
            })
        })
        .collect()
}

pub fn polylines(svg: &str) -> Vec<Polyline> {
    svg.split("<polyline ")
        .skip(1)
        .filter_map(|rest| {
            let tag = rest.split_once("/>")?.0;
            let points = attr(tag, "points")?
                .split_whitespace()
                .filter_map(|p| {
                    let (x, y) = p.split_once(',')?;
                    Some((x.parse().ok()?, y.parse().ok()?))
                })
                .collect();
            Some(Polyline {
                stroke: attr(tag, "stroke")?.to_string(),
                points,
            })
        })
        .collect()
}

/// The y-axis tick labels (numbers anchored at their end), as (value, label, y pixel).
pub fn y_ticks(svg: &str) -> Vec<(f64, String, i32)> {
    texts(svg)
        .into_iter()
        .filter(|t| t.anchor == "end")
        .filter_map(|t| Some((t.content.parse().ok()?, t.content, t.y)))
        .collect()
}

/// The y pixel of `v` on a log axis, interpolated between the ticks just below and above
/// it (the two nearest when it lies outside them all). On a broken axis the scale changes
/// at the break: when the bracketing pair spans it (its pixels per decade differ from the
/// pair below), `v` is taken to lie in the lower band and extrapolated from the pair below.
pub fn log_pixel(ticks: &[(f64, String, i32)], v: f64) -> f64 {
    let mut sorted: Vec<(f64, i32)> = ticks.iter().map(|t| (t.0, t.2)).collect();
    sorted.sort_by(|a, b| a.0.total_cmp(&b.0));
    sorted.dedup_by(|a, b| a.0 == b.0);
    let slope = |i: usize| {
        let ((a, ya), (b, yb)) = (sorted[i], sorted[i + 1]);
        (yb - ya) as f64 / (b / a).ln()
    };
    let mut i = sorted
        .windows(2)
        .position(|w| w[1].0 >= v)
        .unwrap_or(sorted.len() - 2);
    if i > 0 && (slope(i) / slope(i - 1) - 1.0).abs() > 0.05 {
        i -= 1;
    }
    let (a, ya) = sorted[i];
    ya as f64 + slope(i) * (v / a).ln()
}

/// `#rrggbb` of a plotters colour.
pub fn hex(c: plotters::style::RGBColor) -> String {
    format!("#{:02X}{:02X}{:02X}", c.0, c.1, c.2)
}
