//! The line the demo ends each axis with: where E_rms started, where it settled, and how many
//! trials it took to come within 10% of the noise floor A.
//!
//! "Settled" is the median E_rms of the last [`SETTLED_OVER`] trials: one trial's E_rms
//! scatters about the floor by the noise, the median of several much less.

use ilc_proto::TrialRecord;

/// Trials whose median E_rms is the settled figure.
const SETTLED_OVER: usize = 10;

/// Within this factor of the floor counts as reaching it.
const NEAR_FLOOR: f64 = 1.1;

/// `axis frf (ag-frf): E_rms 0.990 → 0.101 (floor A = 0.1) in 12 trials`; `None` without
/// trials.
pub fn line(axis: &str, law: &str, records: &[TrialRecord], floor: Option<f64>) -> Option<String> {
    let first = records.first()?;
    let mut last: Vec<f64> = records
        .iter()
        .rev()
        .take(SETTLED_OVER)
        .map(|r| r.e_rms)
        .collect();
    last.sort_by(f64::total_cmp);
    let settled = last[(last.len() - 1) / 2];
    let head = format!(
        "axis {axis} ({law}): E_rms {} → {}",
        sig3(first.e_rms),
        sig3(settled)
    );
    Some(match floor {
        None => format!("{head} after {} trials (no noise, no floor)", records.len()),
        Some(a) => match records.iter().find(|r| r.e_rms <= NEAR_FLOOR * a) {
            Some(r) => format!("{head} (floor A = {a}) in {} trials", r.iteration),
            None => format!(
                "{head} (floor A = {a}): not within 10% of the floor in {} trials",
                records.len()
            ),
        },
    })
}

/// Three significant digits.
fn sig3(v: f64) -> String {
    if v == 0.0 || !v.is_finite() {
        return format!("{v}");
    }
    let decimals = (2 - v.abs().log10().floor() as i32).max(0) as usize;
    format!("{v:.decimals$}")
}

#[cfg(test)]
mod tests {
    use super::*;
    use ilc_proto::TrialOutcome;

    fn records(e: &[f64]) -> Vec<TrialRecord> {
        e.iter()
            .enumerate()
            .map(|(i, &e_rms)| TrialRecord {
                iteration: i as u64 + 1,
                e_rms,
                e_rms_noise_free: None,
                gain: None,
                unix_ms: 0,
                clamp: None,
                outcome: TrialOutcome::Learned,
                drive_status: None,
                y_hash: None,
                task: 0,
                task_start: None,
            })
            .collect()
    }

    #[test]
    fn the_verdict_names_start_settled_floor_and_trials_to_it() {
        let e = [0.99, 0.5, 0.2, 0.109, 0.12, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1];
        assert_eq!(
            line("frf", "ag-frf", &records(&e), Some(0.1)).unwrap(),
            "axis frf (ag-frf): E_rms 0.990 → 0.100 (floor A = 0.1) in 4 trials"
        );
        assert_eq!(
            line("m", "mfiic", &records(&[0.99, 0.5, 0.3]), Some(0.1)).unwrap(),
            "axis m (mfiic): E_rms 0.990 → 0.500 (floor A = 0.1): not within 10% of the floor in 3 trials"
        );
        assert_eq!(
            line("m", "mfiic", &records(&[0.99, 0.0123]), None).unwrap(),
            "axis m (mfiic): E_rms 0.990 → 0.0123 after 2 trials (no noise, no floor)"
        );
        assert_eq!(line("m", "mfiic", &[], None), None);
    }

    #[test]
    fn three_significant_digits() {
        assert_eq!(sig3(0.99), "0.990");
        assert_eq!(sig3(12.345), "12.3");
        assert_eq!(sig3(0.000123456), "0.000123");
        assert_eq!(sig3(1234.4), "1234");
    }
}
