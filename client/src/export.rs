//! `ilc-client export`: the learned (current) input of one axis as CSV.

use ilc_link::Link;
use ilc_proto::{AxisConfig, AxisDefinition, ConfigRequest, ExportRequest, NextInput};

use crate::connect;
use crate::Error;

/// The learned input of `task` (`None`: of the task the axis is on); asking for it switches
/// nothing.
pub async fn fetch(link: &Link, axis: &str, task: Option<&str>) -> Result<NextInput, Error> {
    ilc_proto::validate_axis_id(axis).map_err(|e| Error::Input(e.to_string()))?;
    let request = ExportRequest {
        axis: axis.to_string(),
        task: task.map(str::to_string),
    };
    connect::request(link, &link.keys().export(axis), request.into()).await
}

/// The axis's definition on the server (`ConfigRequest`): its reference, law and limits.
pub async fn fetch_config(link: &Link, axis: &str) -> Result<AxisConfig, Error> {
    ilc_proto::validate_axis_id(axis).map_err(|e| Error::Input(e.to_string()))?;
    let request = ConfigRequest {
        axis: axis.to_string(),
        task: None,
    };
    let definition: AxisDefinition =
        connect::request(link, &link.keys().status(axis), request.into()).await?;
    Ok(definition.config)
}

/// The axis's sample period, from its definition on the server.
pub async fn fetch_sample_period(link: &Link, axis: &str) -> Result<f64, Error> {
    let t = fetch_config(link, axis).await?.reference.sample_period();
    check_sample_period(t)?;
    Ok(t)
}

/// A sample period the time column can be computed from: positive and finite.
pub fn check_sample_period(sample_period: f64) -> Result<(), Error> {
    if sample_period.is_finite() && sample_period > 0.0 {
        Ok(())
    } else {
        Err(Error::Input(format!(
            "--sample-period must be a positive number of seconds, got {sample_period}"
        )))
    }
}

/// `k,t_s,u` rows: the sample index from 0, its time t = k·T in seconds, and u in the
/// drive's units at full precision. The last column holds the values, so the file reads
/// back wherever a one-signal CSV is accepted (e.g. as a reference).
pub fn render_csv(input: &NextInput, sample_period: f64) -> Result<String, Error> {
    check_sample_period(sample_period)?;
    let mut writer = csv::Writer::from_writer(Vec::new());
    writer
        .write_record(["k", "t_s", "u"])
        .map_err(Error::output)?;
    for (k, u) in input.u.iter().enumerate() {
        writer
            .write_record([
                k.to_string(),
                seconds(k as f64 * sample_period),
                u.to_string(),
            ])
            .map_err(Error::output)?;
    }
    let bytes = writer.into_inner().map_err(Error::output)?;
    String::from_utf8(bytes).map_err(Error::output)
}

/// t to the picosecond, trailing zeros dropped: k·T in f64 is 0.007000000000000001 for
/// k = 7, T = 1 ms, which is 0.007 written out.
fn seconds(t: f64) -> String {
    let text = format!("{t:.12}");
    text.trim_end_matches('0').trim_end_matches('.').to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn csv_holds_every_sample_bit_exact() {
        let input = NextInput {
            axis: "x".into(),
            iteration: 7,
            u: vec![0.0, 1.0 / 3.0, -2.5e-300],
            gain: None,
            e_rms: Some(0.1),
            clamp: None,
            held: None,
        };
        let text = render_csv(&input, 1e-3).unwrap();
        let mut lines = text.lines();
        assert_eq!(lines.next(), Some("k,t_s,u"));
        let back: Vec<f64> = lines
            .enumerate()
            .map(|(k, line)| {
                let fields: Vec<&str> = line.split(',').collect();
                assert_eq!(fields[0], k.to_string());
                assert!((fields[1].parse::<f64>().unwrap() - k as f64 * 1e-3).abs() < 1e-15);
                fields[2].parse().unwrap()
            })
            .collect();
        assert_eq!(back, input.u);
    }

    #[test]
    fn the_time_column_is_k_times_t_written_short() {
        let input = NextInput {
            axis: "x".into(),
            iteration: 2,
            u: vec![0.5; 8],
            gain: None,
            e_rms: None,
            clamp: None,
            held: None,
        };
        let text = render_csv(&input, 1e-3).unwrap();
        let times: Vec<&str> = text
            .lines()
            .skip(1)
            .map(|l| l.split(',').nth(1).unwrap())
            .collect();
        assert_eq!(
            times,
            ["0", "0.001", "0.002", "0.003", "0.004", "0.005", "0.006", "0.007"]
        );
        let text = render_csv(&input, 0.25).unwrap();
        assert_eq!(text.lines().nth(7), Some("6,1.5,0.5"));
        for bad in [0.0, -1e-3, f64::NAN, f64::INFINITY] {
            let err = render_csv(&input, bad).unwrap_err().to_string();
            assert!(err.contains("--sample-period"), "{err}");
        }
    }
}
