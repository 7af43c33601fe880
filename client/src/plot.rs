//! `ilc-client plot`: E_rms against trial as an SVG, log y, the noise-free error too when
//! the plant sent it.

use std::path::Path;

use ilc_proto::TrialRecord;
use plotters::prelude::*;

use crate::Error;

const SIZE: (u32, u32) = (900, 540);

/// The plot as SVG text. Zero errors cannot sit on a log axis and are left out.
pub fn render_svg(axis: &str, records: &[TrialRecord]) -> Result<String, Error> {
    let measured: Vec<(u64, f64)> = positive(records.iter().map(|r| (r.iteration, Some(r.e_rms))));
    let clean: Vec<(u64, f64)> =
        positive(records.iter().map(|r| (r.iteration, r.e_rms_noise_free)));
    if measured.is_empty() {
        return Err(Error::Input(format!(
            "axis {axis} has no trials with a positive E_rms yet; nothing to plot"
        )));
    }
    let (first, last) = measured
        .iter()
        .chain(&clean)
        .fold((u64::MAX, 0), |(lo, hi), (i, _)| (lo.min(*i), hi.max(*i)));
    let (low, high) = measured
        .iter()
        .chain(&clean)
        .fold((f64::INFINITY, 0.0f64), |(lo, hi), (_, v)| {
            (lo.min(*v), hi.max(*v))
        });
    // Whole decades around the data keep the log axis readable.
    let y_range = 10f64.powf(low.log10().floor())
        ..10f64.powf(high.log10().ceil().max(low.log10().floor() + 1.0));
    let x_range = first..last.max(first + 1);

    let mut svg = String::new();
    {
        let plot_err = |e: &dyn std::fmt::Display| Error::Plot(e.to_string());
        let root = SVGBackend::with_string(&mut svg, SIZE).into_drawing_area();
        root.fill(&WHITE).map_err(|e| plot_err(&e))?;
        let mut chart = ChartBuilder::on(&root)
            .caption(
                format!("axis {axis}: RMS tracking error"),
                ("sans-serif", 22),
            )
            .margin(15)
            .x_label_area_size(45)
            .y_label_area_size(80)
            .build_cartesian_2d(x_range, y_range.log_scale())
            .map_err(|e| plot_err(&e))?;
        chart
            .configure_mesh()
            .x_desc("trial")
            .y_desc("E_rms")
            .y_label_formatter(&|v| format!("{v:.0e}"))
            .draw()
            .map_err(|e| plot_err(&e))?;
        for (label, points, color) in [("measured", &measured, BLUE), ("noise-free", &clean, RED)] {
            if points.is_empty() {
                continue;
            }
            chart
                .draw_series(LineSeries::new(
                    points.iter().copied(),
                    color.stroke_width(2),
                ))
                .map_err(|e| plot_err(&e))?
                .label(label)
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
                });
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()
            .map_err(|e| plot_err(&e))?;
        root.present().map_err(|e| plot_err(&e))?;
    }
    Ok(svg)
}

pub fn write_svg(path: &Path, svg: &str) -> Result<(), Error> {
    std::fs::write(path, svg).map_err(|e| Error::file(path, e))
}

fn positive(points: impl Iterator<Item = (u64, Option<f64>)>) -> Vec<(u64, f64)> {
    points
        .filter_map(|(i, v)| v.filter(|v| v.is_finite() && *v > 0.0).map(|v| (i, v)))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::history::tests::record;

    #[test]
    fn svg_has_a_curve_per_series_present() {
        let noisy: Vec<TrialRecord> = (1..=50).map(|i| record(i, 1.0 / i as f64, None)).collect();
        let svg = render_svg("x", &noisy).unwrap();
        assert!(svg.starts_with("<svg"), "{}", &svg[..80]);
        assert!(svg.contains("axis x: RMS tracking error"));
        assert!(svg.contains("measured") && !svg.contains("noise-free"));

        let both: Vec<TrialRecord> = (1..=50)
            .map(|i| record(i, 1.0 / i as f64, Some(0.5 / i as f64)))
            .collect();
        let svg_both = render_svg("x", &both).unwrap();
        assert!(svg_both.contains("noise-free"));
        let lines = |s: &str| s.matches("<polyline").count();
        assert!(lines(&svg_both) > lines(&svg), "no second curve drawn");
    }

    #[test]
    fn nothing_to_plot_is_an_error() {
        let err = render_svg("x", &[]).unwrap_err().to_string();
        assert!(err.contains("nothing to plot"), "{err}");
        let zeros = [record(1, 0.0, None)];
        assert!(render_svg("x", &zeros).is_err());
    }
}
