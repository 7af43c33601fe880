//! Plain-text formatting shared by the commands: aligned tables and number cells.

/// An RMS-error cell: four significant digits in scientific notation, `-` when absent.
pub fn rms(value: Option<f64>) -> String {
    value.map_or_else(|| "-".to_string(), |v| format!("{v:.3e}"))
}

/// A number's text with its unit when the axis has one: `2.000e-1 V`, or `2.000e-1`.
pub fn with_units(text: impl std::fmt::Display, units: Option<&str>) -> String {
    match units {
        Some(u) => format!("{text} {u}"),
        None => text.to_string(),
    }
}

/// How long ago `then_ms` was, relative to `now_ms` (both Unix milliseconds).
pub fn age(then_ms: Option<u64>, now_ms: u64) -> String {
    let Some(then) = then_ms else {
        return "-".to_string();
    };
    let secs = now_ms.saturating_sub(then) / 1000;
    match secs {
        0..=59 => format!("{secs}s ago"),
        60..=3599 => format!("{}m{:02}s ago", secs / 60, secs % 60),
        3600..=86_399 => format!("{}h{:02}m ago", secs / 3600, secs % 3600 / 60),
        _ => format!("{}d{:02}h ago", secs / 86_400, secs % 86_400 / 3600),
    }
}

pub use ilc_core::text::table;

/// A Unix-milliseconds instant as UTC to the second, `2023-11-14T22:13:20Z`.
pub fn utc(unix_ms: u64) -> String {
    let secs = unix_ms / 1000;
    let (days, rem) = (secs / 86_400, secs % 86_400);
    // Civil date from days since 1970-01-01 (H. Hinnant's days_from_civil, inverted).
    let z = days as i64 + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!(
        "{year:04}-{month:02}-{day:02}T{:02}:{:02}:{:02}Z",
        rem / 3600,
        rem % 3600 / 60,
        rem % 60
    )
}

/// The lower-case name of what became of a trial, as in tables, CSV and watch lines.
pub fn outcome(outcome: ilc_proto::TrialOutcome) -> &'static str {
    match outcome {
        ilc_proto::TrialOutcome::Learned => "learned",
        ilc_proto::TrialOutcome::Tripped => "tripped",
        ilc_proto::TrialOutcome::Held => "held",
        ilc_proto::TrialOutcome::Restarted => "restarted",
        ilc_proto::TrialOutcome::Failed => "failed",
    }
}

/// A drive's status word as eight hex digits, `-` when the report carried none.
pub fn drive_status(status: Option<u32>) -> String {
    status.map_or_else(|| "-".to_string(), |s| format!("{s:#010x}"))
}

/// Milliseconds since the Unix epoch now.
pub fn now_ms() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_millis() as u64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cells_for_numbers_and_ages() {
        assert_eq!(rms(None), "-");
        assert_eq!(rms(Some(0.012341)), "1.234e-2");
        assert_eq!(age(None, 5), "-");
        assert_eq!(age(Some(10_000), 12_500), "2s ago");
        assert_eq!(age(Some(0), 125_000), "2m05s ago");
        assert_eq!(age(Some(0), 7_260_000), "2h01m ago");
        assert_eq!(age(Some(0), 90_000_000), "1d01h ago");
        // A clock a little behind the server's does not underflow.
        assert_eq!(age(Some(2_000), 1_000), "0s ago");
    }

    #[test]
    fn utc_instants_and_outcome_names() {
        assert_eq!(utc(0), "1970-01-01T00:00:00Z");
        assert_eq!(utc(1_700_000_000_999), "2023-11-14T22:13:20Z");
        // A leap day, and the last second of a year.
        assert_eq!(utc(951_782_400_000), "2000-02-29T00:00:00Z");
        assert_eq!(utc(1_704_067_199_000), "2023-12-31T23:59:59Z");
        use ilc_proto::TrialOutcome::*;
        assert_eq!(
            [Learned, Tripped, Held, Restarted, Failed].map(outcome),
            ["learned", "tripped", "held", "restarted", "failed"]
        );
        assert_eq!(drive_status(Some(0x8001)), "0x00008001");
        assert_eq!(drive_status(None), "-");
    }
}
