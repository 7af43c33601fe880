//! `ilc-client frf`: the plant's frequency response as an axis's law has learned it.
//!
//! `ag-frf` estimates Ĝ(k) bin by bin by least squares over its trials, `ag-lifted` an
//! impulse response ĝ whose DFT is Ĝ(k) (see `ilc_core::law`). Either comes with its variance
//! P(k) = E|Ĝ(k) − G(k)|² as the residuals measure it, and the confidence
//! c(k) = |Ĝ|²/(|Ĝ|² + P) that `ag-frf` weighs its step with: 1 for an exact estimate, ½
//! where the estimate is as large as its own standard error, 0 where no trial excited the bin.
//! The inversion laws keep no model: the server answers `no-model`.

use ilc_link::Link;
use ilc_proto::{FrequencyResponse, FrfBin, FrfRequest};

use crate::connect;
use crate::format::table;
use crate::Error;

pub async fn fetch(link: &Link, axis: &str) -> Result<FrequencyResponse, Error> {
    ilc_proto::validate_axis_id(axis).map_err(|e| Error::Input(e.to_string()))?;
    let request = FrfRequest {
        axis: axis.to_string(),
    };
    connect::request(link, &link.keys().status(axis), request.into()).await
}

/// One bin as the commands print it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Point {
    pub k: usize,
    pub f_hz: f64,
    /// Ĝ(k) as (re, im), `None` where no trial excited the bin.
    pub response: Option<(f64, f64)>,
    /// |Ĝ(k)| and its phase in degrees, (−180, 180].
    pub magnitude: Option<f64>,
    pub phase_deg: Option<f64>,
    /// √P(k): the standard error of Ĝ(k).
    pub std_error: f64,
    pub confidence: f64,
}

/// The response's bins at f_k = k/(N·T), refused when the server's reply does not fit
/// together (not one bin per k = 0…N/2, a sample period that is not positive, values that
/// are not finite).
pub fn points(frf: &FrequencyResponse) -> Result<Vec<Point>, Error> {
    let bad = |why: String| {
        Err(Error::Input(format!(
            "axis {}: the frequency response {why}",
            frf.axis
        )))
    };
    let n = frf.n as usize;
    if frf.bins.len() != n / 2 + 1 {
        return bad(format!(
            "has {} bins for N = {n}, not N/2 + 1",
            frf.bins.len()
        ));
    }
    if !(frf.sample_period.is_finite() && frf.sample_period > 0.0) {
        return bad(format!("has sample period {}", frf.sample_period));
    }
    let finite = |b: &FrfBin| {
        b.variance.is_finite()
            && b.variance >= 0.0
            && b.response
                .is_none_or(|(re, im)| re.is_finite() && im.is_finite())
    };
    if let Some(k) = frf.bins.iter().position(|b| !finite(b)) {
        return bad(format!("is not finite at bin {k}"));
    }
    let step = 1.0 / (n as f64 * frf.sample_period);
    Ok(frf
        .bins
        .iter()
        .enumerate()
        .map(|(k, b)| Point {
            k,
            f_hz: k as f64 * step,
            response: b.response,
            magnitude: b.response.map(|(re, im)| re.hypot(im)),
            phase_deg: b.response.map(|(re, im)| im.atan2(re).to_degrees()),
            std_error: b.variance.sqrt(),
            confidence: b.confidence(),
        })
        .collect())
}

/// A line naming the axis, its law and how much it rests on, then one row per bin.
pub fn render_table(frf: &FrequencyResponse) -> Result<String, Error> {
    let points = points(frf)?;
    let mut out = format!("{}\n", describe(frf));
    let cell =
        |v: Option<f64>, digits: usize| v.map_or_else(|| "-".into(), |v| format!("{v:.digits$e}"));
    let rows: Vec<Vec<String>> = points
        .iter()
        .map(|p| {
            vec![
                p.k.to_string(),
                format!("{:.6}", p.f_hz),
                cell(p.magnitude, 4),
                p.phase_deg
                    .map_or_else(|| "-".into(), |v| format!("{v:.2}")),
                format!("{:.3e}", p.std_error),
                format!("{:.4}", p.confidence),
            ]
        })
        .collect();
    out.push_str(&table(
        &[
            "K",
            "F_HZ",
            "MAGNITUDE",
            "PHASE_DEG",
            "STD_ERROR",
            "CONFIDENCE",
        ],
        &rows,
    ));
    Ok(out)
}

/// `k,f_hz,re,im,magnitude,phase_deg,variance,confidence` at full precision; the response
/// columns are empty where no trial excited the bin.
pub fn render_csv(frf: &FrequencyResponse) -> Result<String, Error> {
    let points = points(frf)?;
    let mut writer = csv::Writer::from_writer(Vec::new());
    writer
        .write_record([
            "k",
            "f_hz",
            "re",
            "im",
            "magnitude",
            "phase_deg",
            "variance",
            "confidence",
        ])
        .map_err(Error::output)?;
    let text = |v: Option<f64>| v.map(|v| v.to_string()).unwrap_or_default();
    for (p, b) in points.iter().zip(&frf.bins) {
        writer
            .write_record([
                p.k.to_string(),
                p.f_hz.to_string(),
                text(p.response.map(|r| r.0)),
                text(p.response.map(|r| r.1)),
                text(p.magnitude),
                text(p.phase_deg),
                b.variance.to_string(),
                p.confidence.to_string(),
            ])
            .map_err(Error::output)?;
    }
    let bytes = writer.into_inner().map_err(Error::output)?;
    String::from_utf8(bytes).map_err(Error::output)
}

/// "axis x: Ĝ as ag-frf estimates it from 40 trials, 1001 bins 0.5 Hz apart (N = 2000,
/// T = 1 ms)"
pub fn describe(frf: &FrequencyResponse) -> String {
    let n = frf.n as f64;
    format!(
        "axis {}: Ĝ as {} estimates it from {} trials, {} bins {} Hz apart (N = {}, T = {} ms)",
        frf.axis,
        frf.law,
        trials(frf.trials),
        frf.bins.len(),
        1.0 / (n * frf.sample_period),
        frf.n,
        frf.sample_period * 1e3
    )
}

/// A whole count as a whole number, a forgetting-weighted one to three digits.
fn trials(t: f64) -> String {
    if t.fract() == 0.0 {
        format!("{t}")
    } else {
        format!("{t:.3}")
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// G = 0.5·e^{−jπk/4} sampled at N = 8: 5 bins, the third unexcited.
    pub(crate) fn response() -> FrequencyResponse {
        let bins = (0..5)
            .map(|k| FrfBin {
                response: (k != 2).then(|| {
                    let w = -std::f64::consts::PI * k as f64 / 4.0;
                    (0.5 * w.cos(), 0.5 * w.sin())
                }),
                variance: if k == 4 { 0.25 } else { 0.0 },
            })
            .collect();
        FrequencyResponse {
            axis: "x".into(),
            law: "ag-frf".into(),
            n: 8,
            sample_period: 1e-3,
            trials: 12.0,
            bins,
        }
    }

    #[test]
    fn the_points_are_magnitude_phase_and_confidence_at_each_bins_frequency() {
        let p = points(&response()).unwrap();
        assert_eq!(p.len(), 5);
        assert_eq!(p[1].f_hz, 125.0);
        assert!((p[1].magnitude.unwrap() - 0.5).abs() < 1e-15);
        assert!((p[1].phase_deg.unwrap() + 45.0).abs() < 1e-12);
        assert_eq!((p[1].confidence, p[1].std_error), (1.0, 0.0));
        assert_eq!((p[2].magnitude, p[2].confidence), (None, 0.0));
        // |Ĝ|² = 0.25 against a variance of 0.25: half the confidence, a standard error of ½.
        assert_eq!((p[4].confidence, p[4].std_error), (0.5, 0.5));
    }

    #[test]
    fn the_table_and_csv_say_the_same_bins() {
        let text = render_table(&response()).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(
            lines[0],
            "axis x: Ĝ as ag-frf estimates it from 12 trials, 5 bins 125 Hz apart (N = 8, T = 1 ms)"
        );
        assert!(lines[1].starts_with("K  F_HZ"), "{}", lines[1]);
        assert_eq!(lines.len(), 2 + 5);
        assert!(lines[4].contains(" -  "), "{}", lines[4]);
        let csv = render_csv(&response()).unwrap();
        let rows: Vec<&str> = csv.lines().collect();
        assert_eq!(
            rows[0],
            "k,f_hz,re,im,magnitude,phase_deg,variance,confidence"
        );
        assert_eq!(rows[3], "2,250,,,,,0,0");
        assert!(rows[5].ends_with(",0.25,0.5"), "{}", rows[5]);
    }

    #[test]
    fn a_reply_that_does_not_fit_together_is_refused() {
        let mut short = response();
        short.bins.pop();
        let err = points(&short).unwrap_err().to_string();
        assert!(err.contains("4 bins for N = 8"), "{err}");
        let mut nan = response();
        nan.bins[3].variance = f64::NAN;
        assert!(points(&nan).unwrap_err().to_string().contains("bin 3"));
    }
}
