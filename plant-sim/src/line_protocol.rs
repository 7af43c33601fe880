//! The line protocol between [`ExecDrive`](crate::exec_drive::ExecDrive) and an external
//! drive program: one line of N space-separated numbers per trial each way.
//!
//! Numbers are written with Rust's `{}` for f64, the shortest text that parses back to the
//! same bits, so nothing is lost in either direction. Any decimal or exponent form is read.

use std::fmt::Write;

/// `values` as one line of space-separated numbers, without the newline.
pub fn format_line(values: &[f64]) -> String {
    let mut line = String::with_capacity(values.len() * 20);
    for (i, v) in values.iter().enumerate() {
        if i > 0 {
            line.push(' ');
        }
        write!(line, "{v}").expect("writing to a String cannot fail");
    }
    line
}

/// Parses one line of exactly `n` finite numbers separated by whitespace. The error says
/// what was wrong, for the caller to wrap with the trial number.
pub fn parse_line(line: &str, n: usize) -> Result<Vec<f64>, String> {
    let mut values = Vec::with_capacity(n);
    for (i, word) in line.split_whitespace().enumerate() {
        let v: f64 = word
            .parse()
            .map_err(|_| format!("value {} `{}` is not a number", i + 1, shorten(word)))?;
        if !v.is_finite() {
            return Err(format!("value {} is {v}, not a finite number", i + 1));
        }
        values.push(v);
    }
    if values.len() != n {
        return Err(format!(
            "expected {n} numbers on the line, got {}",
            values.len()
        ));
    }
    Ok(values)
}

/// Enough of a bad word to recognise it without flooding the log.
fn shorten(word: &str) -> String {
    const MAX: usize = 40;
    if word.chars().count() <= MAX {
        word.to_string()
    } else {
        format!("{}…", word.chars().take(MAX).collect::<String>())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn format_then_parse_is_bit_exact() {
        let values = [
            0.0,
            -0.0,
            1.0 / 3.0,
            -2.5e-300,
            f64::MIN_POSITIVE,
            5e-324,
            f64::MAX,
            f64::MIN,
            std::f64::consts::PI,
            123_456_789.012_345_67,
            0.1 + 0.2,
        ];
        let line = format_line(&values);
        assert!(!line.contains('\n'));
        let back = parse_line(&line, values.len()).unwrap();
        for (a, b) in values.iter().zip(&back) {
            assert_eq!(a.to_bits(), b.to_bits(), "{a} came back as {b}");
        }
    }

    #[test]
    fn parse_accepts_other_spellings_and_surrounding_whitespace() {
        let got = parse_line("  1e-3\t-2.50E+1 7 \r\n", 3).unwrap();
        assert_eq!(got, [1e-3, -25.0, 7.0]);
        assert_eq!(parse_line("", 0).unwrap(), Vec::<f64>::new());
    }

    #[test]
    fn parse_names_what_is_wrong() {
        let err = parse_line("1 2", 3).unwrap_err();
        assert_eq!(err, "expected 3 numbers on the line, got 2");
        let err = parse_line("1 2 3 4", 3).unwrap_err();
        assert_eq!(err, "expected 3 numbers on the line, got 4");
        let err = parse_line("1 abc 3", 3).unwrap_err();
        assert_eq!(err, "value 2 `abc` is not a number");
        let err = parse_line("1 2 NaN", 3).unwrap_err();
        assert_eq!(err, "value 3 is NaN, not a finite number");
        let err = parse_line("inf 2 3", 3).unwrap_err();
        assert_eq!(err, "value 1 is inf, not a finite number");
    }
}
