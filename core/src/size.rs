//! Byte counts as people read them, for the server's store reports and the client's status.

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

#[cfg(test)]
mod tests {
    use super::bytes;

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
