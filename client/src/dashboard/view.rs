//! The axis page's JSON: a snapshot of one axis, and the signals of its last trial.
//!
//! The noise floor drawn under the E_rms chart is known only where the plant sends its
//! noise-free output (a simulator): then each trial's measured error splits as
//! E_rms² = E_clean² + A², so A = √(E_rms² − E_clean²), taken as the median over the last
//! [`FLOOR_TRIALS`] trials that have both (the median, so a trial whose noise happened to
//! line up with its error does not move it).

use ilc_proto::{GainSummary, Limits, RunSummary, Signals, TrialRecord};
use serde::Serialize;

use super::board::{FeedEntry, Tile};

/// Trials of the run in progress the E_rms chart shows at most (its latest).
pub const CHART_TRIALS: u64 = 20_000;
/// Trials the noise floor is estimated from.
pub const FLOOR_TRIALS: usize = 200;
/// Fewer trials with a noise-free error than this estimate no floor.
const FLOOR_MIN_TRIALS: usize = 5;

/// E_rms per trial, as columns for the chart.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct HistoryColumns {
    pub iteration: Vec<u64>,
    pub e_rms: Vec<f64>,
    pub e_rms_clean: Vec<Option<f64>>,
}

/// `GET /api/axis/{id}`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AxisView {
    pub tile: Tile,
    pub n: u32,
    pub history: HistoryColumns,
    /// The noise floor A, when the plant's noise-free output tells it.
    pub floor: Option<f64>,
    pub limits: Limits,
    pub gain: Option<GainSummary>,
    /// Oldest first.
    pub events: Vec<FeedEntry>,
    pub runs: Vec<RunSummary>,
}

/// `GET /api/axis/{id}/signals`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SignalsView {
    pub axis: String,
    pub run: u64,
    pub iteration: u64,
    pub sample_period: f64,
    pub t: Vec<f64>,
    pub r: Vec<f64>,
    pub y: Vec<f64>,
    /// e = r − y.
    pub e: Vec<f64>,
    pub u: Vec<f64>,
    pub limits: Limits,
}

/// The history as chart columns.
pub fn columns(records: &[TrialRecord]) -> HistoryColumns {
    HistoryColumns {
        iteration: records.iter().map(|r| r.iteration).collect(),
        e_rms: records.iter().map(|r| r.e_rms).collect(),
        e_rms_clean: records.iter().map(|r| r.e_rms_noise_free).collect(),
    }
}

/// The noise floor A from the last [`FLOOR_TRIALS`] trials with a noise-free error; `None`
/// with fewer than five of them.
pub fn floor(records: &[TrialRecord]) -> Option<f64> {
    let mut noise: Vec<f64> = records
        .iter()
        .rev()
        .filter_map(|r| {
            let clean = r.e_rms_noise_free?;
            let a2 = r.e_rms * r.e_rms - clean * clean;
            (a2.is_finite()).then(|| a2.max(0.0).sqrt())
        })
        .take(FLOOR_TRIALS)
        .collect();
    if noise.len() < FLOOR_MIN_TRIALS {
        return None;
    }
    noise.sort_by(f64::total_cmp);
    let mid = noise.len() / 2;
    Some(if noise.len() % 2 == 1 {
        noise[mid]
    } else {
        (noise[mid - 1] + noise[mid]) / 2.0
    })
}

/// The first trial the chart asks for, to show the latest [`CHART_TRIALS`].
pub fn chart_from(iteration: u64) -> u64 {
    iteration.saturating_sub(CHART_TRIALS - 1).max(1)
}

/// The signals with their time axis and error.
pub fn signals(s: Signals, limits: Limits) -> SignalsView {
    let t = (0..s.reference.len())
        .map(|k| k as f64 * s.sample_period)
        .collect();
    let e = s.reference.iter().zip(&s.y).map(|(r, y)| r - y).collect();
    SignalsView {
        axis: s.axis,
        run: s.run,
        iteration: s.iteration,
        sample_period: s.sample_period,
        t,
        r: s.reference,
        y: s.y,
        e,
        u: s.u,
        limits,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::history::tests::record;

    #[test]
    fn the_floor_is_the_noise_left_when_the_clean_error_is_taken_out() {
        // E_rms² = E_clean² + A² exactly, for A = 0.02 and a clean error falling to zero.
        let a: f64 = 0.02;
        let records: Vec<TrialRecord> = (1..=50)
            .map(|i| {
                let clean = 1.0 / i as f64;
                record(i, (clean * clean + a * a).sqrt(), Some(clean))
            })
            .collect();
        let floor = floor(&records).unwrap();
        assert!((floor - a).abs() < 1e-12, "{floor}");
        // One trial whose noise cancelled its error does not move the median.
        let mut odd = records.clone();
        odd[49] = record(50, 0.0, Some(0.02));
        assert!((super::floor(&odd).unwrap() - a).abs() < 1e-12);
    }

    #[test]
    fn no_floor_without_noise_free_errors() {
        let plain: Vec<TrialRecord> = (1..=50).map(|i| record(i, 0.1, None)).collect();
        assert_eq!(floor(&plain), None);
        let few: Vec<TrialRecord> = (1..=4).map(|i| record(i, 0.1, Some(0.05))).collect();
        assert_eq!(floor(&few), None);
        assert_eq!(floor(&[]), None);
    }

    #[test]
    fn the_chart_asks_for_its_latest_trials() {
        assert_eq!(chart_from(0), 1);
        assert_eq!(chart_from(CHART_TRIALS), 1);
        assert_eq!(chart_from(CHART_TRIALS + 10), 11);
        let records = [record(1, 0.5, None), record(2, 0.25, Some(0.2))];
        let c = columns(&records);
        assert_eq!(c.iteration, [1, 2]);
        assert_eq!(c.e_rms, [0.5, 0.25]);
        assert_eq!(c.e_rms_clean, [None, Some(0.2)]);
    }

    #[test]
    fn signals_get_their_time_axis_and_error() {
        let s = Signals {
            axis: "x".into(),
            run: 2,
            iteration: 7,
            sample_period: 0.5,
            reference: vec![1.0, 2.0, 3.0],
            u: vec![0.1, 0.2, 0.3],
            y: vec![0.5, 2.5, 3.0],
            drive: None,
        };
        let limits = Limits {
            u_max: Some(1.0),
            ..Limits::default()
        };
        let v = signals(s, limits);
        assert_eq!(v.t, [0.0, 0.5, 1.0]);
        assert_eq!(v.e, [0.5, -0.5, 0.0]);
        assert_eq!((v.run, v.iteration, v.limits.u_max), (2, 7, Some(1.0)));
    }
}
