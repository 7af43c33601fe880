//! `ilc-client history`: per-trial records of one axis, as a table or CSV.
//!
//! Columns added since the first protocol go at the end, so scripts that read the CSV by
//! position keep working.

use ilc_link::Link;
use ilc_proto::{GainSummary, History, HistoryRequest, TrialRecord, MAX_HISTORY_RECORDS};

use crate::connect;
use crate::format::{drive_status, outcome, rms, table};
use crate::tasks::{self, TaskNames};
use crate::Error;

/// Records of iterations `from..=to` (to the latest when `to` is `None`) of the run in
/// progress.
pub async fn fetch(
    link: &Link,
    axis: &str,
    from: u64,
    to: Option<u64>,
) -> Result<Vec<TrialRecord>, Error> {
    fetch_run(link, axis, None, from, to).await
}

/// Records of iterations `from..=to` of run `run` (`None`: the run in progress), fetched in
/// pages of at most [`MAX_HISTORY_RECORDS`].
pub async fn fetch_run(
    link: &Link,
    axis: &str,
    run: Option<u64>,
    from: u64,
    to: Option<u64>,
) -> Result<Vec<TrialRecord>, Error> {
    ilc_proto::validate_axis_id(axis).map_err(|e| Error::Input(e.to_string()))?;
    let key = link.keys().history(axis);
    let mut records: Vec<TrialRecord> = Vec::new();
    let mut next = from;
    loop {
        let request = HistoryRequest {
            axis: axis.to_string(),
            from: next,
            to,
            run,
        };
        let page: History = connect::request(link, &key, request.into()).await?;
        let full = page.records.len() >= MAX_HISTORY_RECORDS;
        // A page must move forward; a server that repeats itself would loop us forever.
        let fresh = page.records.into_iter().filter(|r| r.iteration >= next);
        records.extend(fresh);
        match records.last() {
            Some(last)
                if full && last.iteration >= next && to.is_none_or(|t| last.iteration < t) =>
            {
                next = last.iteration + 1;
            }
            _ => return Ok(records),
        }
    }
}

const COLUMNS: [&str; 15] = [
    "iteration",
    "e_rms",
    "e_rms_noise_free",
    "iteration_gain",
    "gain_min",
    "gain_mean",
    "gain_max",
    "bins_updated",
    "unix_ms",
    "outcome",
    "clamp_samples",
    "clamp_max_shift",
    "drive_status",
    "task",
    "task_start",
];

/// CSV with a header row; numbers at full precision, an absent noise-free error left empty,
/// as are the clamp columns of an input the limits did not change and the drive's status
/// word (decimal) of a trial whose report carried none. `outcome` is `learned`, `tripped`,
/// `held`, `restarted` or `failed`; `task` is the trial's task by name (`#id` for a task
/// removed since), `task_start` how a task's first trial after a switch was driven
/// (`resumed`, `warm M/E`, `fresh`), empty on every other trial.
pub fn render_csv(records: &[TrialRecord], names: &TaskNames) -> Result<String, Error> {
    let mut writer = csv::Writer::from_writer(Vec::new());
    writer.write_record(COLUMNS).map_err(Error::output)?;
    for r in records {
        // A law that is not per-bin reports no gain: its columns stay empty.
        let gain = |f: fn(&GainSummary) -> String| r.gain.as_ref().map_or_else(String::new, f);
        writer
            .write_record([
                r.iteration.to_string(),
                r.e_rms.to_string(),
                r.e_rms_noise_free
                    .map_or_else(String::new, |v| v.to_string()),
                gain(|g| g.iteration_gain.to_string()),
                gain(|g| g.min.to_string()),
                gain(|g| g.mean.to_string()),
                gain(|g| g.max.to_string()),
                gain(|g| g.bins_updated.to_string()),
                r.unix_ms.to_string(),
                outcome(r.outcome).to_string(),
                r.clamp.map_or_else(String::new, |c| c.samples.to_string()),
                r.clamp
                    .map_or_else(String::new, |c| c.max_shift.to_string()),
                r.drive_status.map_or_else(String::new, |d| d.to_string()),
                names.name(r.task),
                tasks::start(r.task_start),
            ])
            .map_err(Error::output)?;
    }
    let bytes = writer.into_inner().map_err(Error::output)?;
    String::from_utf8(bytes).map_err(Error::output)
}

/// An aligned table for reading at a terminal.
pub fn render_table(records: &[TrialRecord], names: &TaskNames) -> String {
    if records.is_empty() {
        return "no trials\n".to_string();
    }
    let rows: Vec<Vec<String>> = records
        .iter()
        .map(|r| {
            let gain = |f: fn(&GainSummary) -> String| r.gain.as_ref().map_or("-".into(), f);
            let start = tasks::start(r.task_start);
            vec![
                r.iteration.to_string(),
                names.name(r.task),
                rms(Some(r.e_rms)),
                rms(r.e_rms_noise_free),
                gain(|g| format!("{:.4}", g.iteration_gain)),
                gain(|g| format!("{:.4}", g.mean)),
                gain(|g| g.bins_updated.to_string()),
                outcome(r.outcome).to_string(),
                r.clamp.map_or("-".into(), |c| c.samples.to_string()),
                r.clamp
                    .map_or("-".into(), |c| format!("{:.3e}", c.max_shift)),
                drive_status(r.drive_status),
                if start.is_empty() { "-".into() } else { start },
            ]
        })
        .collect();
    table(
        &[
            "TRIAL",
            "TASK",
            "E_RMS",
            "E_RMS_CLEAN",
            "GAIN",
            "BIN_GAIN_MEAN",
            "BINS",
            "OUTCOME",
            "CLAMPED",
            "MAX_SHIFT",
            "DRIVE",
            "TASK_START",
        ],
        &rows,
    )
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use ilc_proto::{ClampSummary, TrialOutcome};

    pub(crate) fn record(iteration: u64, e_rms: f64, clean: Option<f64>) -> TrialRecord {
        TrialRecord {
            iteration,
            e_rms,
            e_rms_noise_free: clean,
            gain: Some(GainSummary {
                iteration_gain: 1.0 / iteration as f64,
                min: 0.25,
                mean: 0.5,
                max: 1.0,
                bins_updated: 999,
            }),
            unix_ms: 1_700_000_000_000 + iteration,
            clamp: None,
            outcome: TrialOutcome::Learned,
            drive_status: None,
            y_hash: None,
            task: 0,
            task_start: None,
        }
    }

    #[test]
    fn csv_has_a_header_and_full_precision_values() {
        let mut held = record(2, 0.02, None);
        held.outcome = TrialOutcome::Held;
        held.clamp = Some(ClampSummary {
            samples: 7,
            max_shift: 0.1 + 0.2,
            rms_shift: 0.01,
        });
        let mut failed = record(3, 0.5, None);
        failed.outcome = TrialOutcome::Failed;
        failed.drive_status = Some(0x8001);
        failed.task = 3;
        failed.task_start = Some(ilc_proto::TaskStart::Warm {
            modelled_bins: 90,
            excited_bins: 101,
        });
        let records = [record(1, 1.0 / 3.0, Some(0.1 + 0.2)), held, failed];
        let names = TaskNames::of(&crate::status::tests::status("x"));
        let text = render_csv(&records, &names).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines[0], COLUMNS.join(","));
        // The columns scripts read by position stay first and in order.
        assert!(lines[0].starts_with(
            "iteration,e_rms,e_rms_noise_free,iteration_gain,gain_min,gain_mean,gain_max,\
             bins_updated,unix_ms,"
        ));
        assert_eq!(
            lines[1],
            "1,0.3333333333333333,0.30000000000000004,1,0.25,0.5,1,999,1700000000001,learned,,,,default,"
        );
        assert_eq!(
            lines[2],
            "2,0.02,,0.5,0.25,0.5,1,999,1700000000002,held,7,0.30000000000000004,,default,"
        );
        assert_eq!(
            lines[3],
            "3,0.5,,0.3333333333333333,0.25,0.5,1,999,1700000000003,failed,,,32769,#3,warm 90/101"
        );
        assert_eq!(lines.len(), 4);
        // Every value reads back to the same bits.
        let mut reader = csv::Reader::from_reader(text.as_bytes());
        let first = reader.records().next().unwrap().unwrap();
        assert_eq!(first[1].parse::<f64>().unwrap(), 1.0 / 3.0);
    }

    #[test]
    fn table_shows_one_row_per_trial() {
        let mut tripped = record(10, 0.02, Some(0.01));
        tripped.outcome = TrialOutcome::Tripped;
        tripped.clamp = Some(ClampSummary {
            samples: 12,
            max_shift: 0.25,
            rms_shift: 0.1,
        });
        let mut failed = record(11, 0.5, None);
        failed.outcome = TrialOutcome::Failed;
        failed.drive_status = Some(0x8001);
        failed.task = 7;
        failed.task_start = Some(ilc_proto::TaskStart::Fresh);
        let names = TaskNames::of(&crate::status::tests::status("x"));
        let text = render_table(&[record(1, 0.5, None), tripped, failed], &names);
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(
            lines[0],
            "TRIAL  TASK     E_RMS     E_RMS_CLEAN  GAIN    BIN_GAIN_MEAN  BINS  OUTCOME  CLAMPED  MAX_SHIFT  DRIVE       TASK_START"
        );
        assert_eq!(
            lines[1],
            "1      default  5.000e-1  -            1.0000  0.5000         999   learned  -        -          -           -"
        );
        assert_eq!(
            lines[2],
            "10     default  2.000e-2  1.000e-2     0.1000  0.5000         999   tripped  12       2.500e-1   -           -"
        );
        assert_eq!(
            lines[3],
            "11     #7       5.000e-1  -            0.0909  0.5000         999   failed   -        -          0x00008001  fresh"
        );
        assert_eq!(render_table(&[], &names), "no trials\n");
    }
}
