//! `ilc-client export`: the learned (current) input of one axis as CSV.

use ilc_link::Link;
use ilc_proto::{ExportRequest, NextInput};

use crate::connect;
use crate::Error;

pub async fn fetch(link: &Link, axis: &str) -> Result<NextInput, Error> {
    ilc_proto::validate_axis_id(axis).map_err(|e| Error::Input(e.to_string()))?;
    let request = ExportRequest {
        axis: axis.to_string(),
    };
    connect::request(link, &link.keys().export(axis), request.into()).await
}

/// `k,u` rows, k from 0, u at full precision. The last column holds the values, so the file
/// reads back wherever a one-signal CSV is accepted (e.g. as a reference).
pub fn render_csv(input: &NextInput) -> Result<String, Error> {
    let mut writer = csv::Writer::from_writer(Vec::new());
    writer.write_record(["k", "u"]).map_err(Error::output)?;
    for (k, u) in input.u.iter().enumerate() {
        writer
            .write_record([k.to_string(), u.to_string()])
            .map_err(Error::output)?;
    }
    let bytes = writer.into_inner().map_err(Error::output)?;
    String::from_utf8(bytes).map_err(Error::output)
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
        let text = render_csv(&input).unwrap();
        let mut lines = text.lines();
        assert_eq!(lines.next(), Some("k,u"));
        let back: Vec<f64> = lines
            .enumerate()
            .map(|(k, line)| {
                let (index, value) = line.split_once(',').unwrap();
                assert_eq!(index, k.to_string());
                value.parse().unwrap()
            })
            .collect();
        assert_eq!(back, input.u);
    }
}
