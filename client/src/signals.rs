//! `ilc-client signals`: the signals of one recorded trial, sample by sample: the time
//! t = k·T (seconds), the reference r, the input u the trial was driven with, the measured
//! output y and the error e = r − y; or with `--spectrum` the error's amplitude spectrum, bin
//! by bin (`ilc_core::metrics::error_spectrum`: f in Hz, the amplitude of the cosine at f).

use ilc_link::Link;
use ilc_proto::{Signals, SignalsRequest};

use crate::connect;
use crate::format::{drive_status, table};
use crate::Error;

const COLUMNS: [&str; 5] = ["t", "r", "u", "y", "e"];

/// The signals of trial `iteration` of run `run` (`None`: the run in progress) of `axis`.
/// The server refuses with `no-signals` when it does not hold them.
pub async fn fetch_signals(
    link: &Link,
    axis: &str,
    run: Option<u64>,
    iteration: u64,
) -> Result<Signals, Error> {
    ilc_proto::validate_axis_id(axis).map_err(|e| Error::Input(e.to_string()))?;
    let request = SignalsRequest {
        axis: axis.to_string(),
        run,
        iteration,
    };
    let signals: Signals =
        connect::request(link, &link.keys().history(axis), request.into()).await?;
    let n = signals.reference.len();
    if signals.u.len() != n || signals.y.len() != n {
        return Err(Error::Input(format!(
            "the server sent signals of unequal lengths: r {n}, u {}, y {}",
            signals.u.len(),
            signals.y.len()
        )));
    }
    Ok(signals)
}

/// One row per sample: t, r, u, y, e.
fn rows(s: &Signals) -> impl Iterator<Item = [f64; 5]> + '_ {
    s.reference
        .iter()
        .zip(&s.u)
        .zip(&s.y)
        .enumerate()
        .map(|(k, ((&r, &u), &y))| [k as f64 * s.sample_period, r, u, y, r - y])
}

/// CSV with a header row, every number at full precision.
pub fn render_csv(s: &Signals) -> Result<String, Error> {
    let mut writer = csv::Writer::from_writer(Vec::new());
    writer.write_record(COLUMNS).map_err(Error::output)?;
    for row in rows(s) {
        writer
            .write_record(row.map(|v| v.to_string()))
            .map_err(Error::output)?;
    }
    let bytes = writer.into_inner().map_err(Error::output)?;
    String::from_utf8(bytes).map_err(Error::output)
}

/// The error spectrum's rows: (f in Hz, amplitude of e at f).
fn spectrum(s: &Signals) -> Result<Vec<(f64, f64)>, Error> {
    ilc_core::metrics::error_spectrum(&s.reference, &s.y, s.sample_period)
        .map_err(|e| Error::Input(format!("axis {} trial {}: {e}", s.axis, s.iteration)))
}

/// The error spectrum as CSV (`f_hz,e_amplitude`), every number at full precision.
pub fn render_spectrum_csv(s: &Signals) -> Result<String, Error> {
    let mut writer = csv::Writer::from_writer(Vec::new());
    writer
        .write_record(["f_hz", "e_amplitude"])
        .map_err(Error::output)?;
    for (f, a) in spectrum(s)? {
        writer
            .write_record([f.to_string(), a.to_string()])
            .map_err(Error::output)?;
    }
    let bytes = writer.into_inner().map_err(Error::output)?;
    String::from_utf8(bytes).map_err(Error::output)
}

/// The error spectrum as a line naming the trial and its frequency step, then a table.
pub fn render_spectrum_table(s: &Signals) -> Result<String, Error> {
    let bins = spectrum(s)?;
    let step = bins.get(1).map_or(0.0, |b| b.0);
    let mut out = format!(
        "axis {} run {} trial {}: error spectrum, {} bins {} Hz apart (the amplitude of the \
         cosine at each frequency)\n",
        s.axis,
        s.run,
        s.iteration,
        bins.len(),
        step
    );
    let rows: Vec<Vec<String>> = bins
        .iter()
        .map(|(f, a)| vec![format!("{f:.6}"), format!("{a:.6e}")])
        .collect();
    out.push_str(&table(&["F_HZ", "E_AMPLITUDE"], &rows));
    Ok(out)
}

/// A line naming the trial and what its drive said, then an aligned table.
pub fn render_table(s: &Signals) -> String {
    let mut out = format!(
        "axis {} run {} trial {}: {} samples, T = {} s",
        s.axis,
        s.run,
        s.iteration,
        s.reference.len(),
        s.sample_period
    );
    if let Some(d) = &s.drive {
        out.push_str(&format!(", drive status {}", drive_status(Some(d.status))));
        if d.failed {
            out.push_str(", FAILED");
        }
        if !d.message.is_empty() {
            out.push_str(&format!(": {:?}", d.message));
        }
    }
    out.push('\n');
    let rows: Vec<Vec<String>> = rows(s)
        .map(|row| {
            let [t, rest @ ..] = row;
            std::iter::once(format!("{t:.6}"))
                .chain(rest.iter().map(|v| format!("{v:.6e}")))
                .collect()
        })
        .collect();
    out.push_str(&table(&["T_S", "R", "U", "Y", "E"], &rows));
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use ilc_proto::DriveReport;

    fn signals() -> Signals {
        Signals {
            axis: "x".into(),
            run: 2,
            iteration: 7,
            sample_period: 0.5e-3,
            reference: vec![1.0, 0.1, -0.25],
            u: vec![2.0, 0.2, 0.0],
            y: vec![0.75, 0.3, -0.25],
            drive: None,
        }
    }

    #[test]
    fn csv_has_t_in_seconds_and_e_is_r_minus_y() {
        let text = render_csv(&signals()).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(
            lines,
            [
                "t,r,u,y,e",
                "0,1,2,0.75,0.25",
                // 0.1 − 0.3 in f64 is not −0.2 exactly: full precision shows it.
                "0.0005,0.1,0.2,0.3,-0.19999999999999998",
                "0.001,-0.25,0,-0.25,0",
            ]
        );
        assert_eq!(0.1 - 0.3, -0.19999999999999998);
    }

    #[test]
    fn the_spectrum_of_a_constant_error_is_that_error_at_0_hz() {
        // r − y = 0.5 at every one of 4 samples at T = 1 ms: bins at 0, 250 and 500 Hz.
        let s = Signals {
            reference: vec![1.0; 4],
            u: vec![0.0; 4],
            y: vec![0.5; 4],
            sample_period: 1e-3,
            ..signals()
        };
        let text = render_spectrum_csv(&s).unwrap();
        assert_eq!(
            text.lines().collect::<Vec<_>>(),
            ["f_hz,e_amplitude", "0,0.5", "250,0", "500,0"]
        );
        let table = render_spectrum_table(&s).unwrap();
        assert!(
            table.starts_with("axis x run 2 trial 7: error spectrum, 3 bins 250 Hz apart"),
            "{table}"
        );
    }

    #[test]
    fn table_names_the_trial_and_the_drive() {
        let mut s = signals();
        s.drive = Some(DriveReport {
            status: 0x8001,
            failed: true,
            message: "e-stop".into(),
            ..DriveReport::default()
        });
        let text = render_table(&s);
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(
            lines[0],
            "axis x run 2 trial 7: 3 samples, T = 0.0005 s, drive status 0x00008001, FAILED: \"e-stop\""
        );
        assert_eq!(
            lines[1],
            "T_S       R             U            Y             E"
        );
        assert_eq!(
            lines[2],
            "0.000000  1.000000e0    2.000000e0   7.500000e-1   2.500000e-1"
        );
        assert_eq!(
            lines[3],
            "0.000500  1.000000e-1   2.000000e-1  3.000000e-1   -2.000000e-1"
        );
        assert_eq!(lines.len(), 5);
    }
}
