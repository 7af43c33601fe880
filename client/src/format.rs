//! Plain-text formatting shared by the commands: aligned tables and number cells.

/// An RMS-error cell: four significant digits in scientific notation, `-` when absent.
pub fn rms(value: Option<f64>) -> String {
    value.map_or_else(|| "-".to_string(), |v| format!("{v:.3e}"))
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

/// Columns left-aligned and two spaces apart, with the header first; no trailing spaces.
pub fn table(header: &[&str], rows: &[Vec<String>]) -> String {
    let mut widths: Vec<usize> = header.iter().map(|h| h.chars().count()).collect();
    for row in rows {
        for (w, cell) in widths.iter_mut().zip(row) {
            *w = (*w).max(cell.chars().count());
        }
    }
    let mut out = String::new();
    let header: Vec<String> = header.iter().map(|h| h.to_string()).collect();
    for row in std::iter::once(&header).chain(rows) {
        let mut line = String::new();
        for (i, (cell, w)) in row.iter().zip(&widths).enumerate() {
            if i > 0 {
                line.push_str("  ");
            }
            line.push_str(cell);
            line.extend(std::iter::repeat_n(' ', w - cell.chars().count()));
        }
        out.push_str(line.trim_end());
        out.push('\n');
    }
    out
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
    fn table_aligns_columns_under_the_widest_cell() {
        let rows = vec![
            vec!["x".to_string(), "1".to_string(), "last".to_string()],
            vec![
                "long-axis".to_string(),
                "12345".to_string(),
                "-".to_string(),
            ],
        ];
        let text = table(&["AXIS", "ITER", "E"], &rows);
        assert_eq!(
            text,
            "AXIS       ITER   E\n\
             x          1      last\n\
             long-axis  12345  -\n"
        );
    }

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
}
