//! The plain text the binaries print: byte counts as people read them, and aligned tables
//! (the client's commands, the server's `store info`).

/// A byte count in decimal units to three significant digits: `4.31 GB`, `66.0 MB`, `512 B`.
pub fn bytes(n: u64) -> String {
    let units = ["B", "kB", "MB", "GB", "TB", "PB"];
    let mut v = n as f64;
    let mut unit = 0;
    while v >= 999.5 && unit + 1 < units.len() {
        v /= 1000.0;
        unit += 1;
    }
    match unit {
        0 => format!("{n} B"),
        _ if v >= 99.95 => format!("{v:.0} {}", units[unit]),
        _ if v >= 9.995 => format!("{v:.1} {}", units[unit]),
        _ => format!("{v:.2} {}", units[unit]),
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

#[cfg(test)]
mod tests {
    use super::{bytes, table};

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
    fn sizes_read_at_three_digits() {
        assert_eq!(bytes(0), "0 B");
        assert_eq!(bytes(512), "512 B");
        assert_eq!(bytes(999), "999 B");
        assert_eq!(bytes(1000), "1.00 kB");
        assert_eq!(bytes(150_400), "150 kB");
        assert_eq!(bytes(66_000_000), "66.0 MB");
        assert_eq!(bytes(4_310_000_000), "4.31 GB");
        // Rounding never prints 1000 of a unit.
        assert_eq!(bytes(999_999), "1.00 MB");
    }
}
