//! The checks every layer makes of a trial's samples (length, finiteness, order) and the
//! E_rms they all report: a leaf that the laws, the envelope, the metrics and the server use
//! alike.

use crate::Error;

/// RMS over a trial of r − y: the E_rms every layer reports (law, server, offline runs).
pub fn rms_error(r: &[f64], y: &[f64]) -> f64 {
    let sq: f64 = r.iter().zip(y).map(|(r, y)| (r - y) * (r - y)).sum();
    (sq / r.len() as f64).sqrt()
}

/// The checks every law makes of a trial before it changes anything: `y` and `u_next` have the
/// law's `n` samples, `y` is finite, and `iteration` comes after `last`, the last trial learned.
pub(crate) fn check_trial(
    y: &[f64],
    u_next: &[f64],
    n: usize,
    iteration: u64,
    last: u64,
) -> Result<(), Error> {
    check_len("y", y, n)?;
    check_len("u_next", u_next, n)?;
    check_finite("y", y)?;
    if iteration == 0 {
        return Err(Error::BadIteration(iteration));
    }
    if iteration <= last {
        return Err(Error::AlreadyLearned { iteration, last });
    }
    Ok(())
}

/// The checks every law makes of a task switch before it changes anything: the task's
/// `reference`, its `input` where it has one, and `u_next` have the law's `n` samples, and
/// the first two are finite.
pub(crate) fn check_task(
    reference: &[f64],
    input: Option<&[f64]>,
    u_next: &[f64],
    n: usize,
) -> Result<(), Error> {
    check_len("the task's reference", reference, n)?;
    check_finite("the task's reference", reference)?;
    if let Some(u) = input {
        check_len("the task's input", u, n)?;
        check_finite("the task's input", u)?;
    }
    check_len("the input buffer", u_next, n)
}

/// `x` has `expected` samples.
pub fn check_len(what: &'static str, x: &[f64], expected: usize) -> Result<(), Error> {
    if x.len() == expected {
        Ok(())
    } else {
        Err(Error::WrongLength {
            what,
            expected,
            got: x.len(),
        })
    }
}

/// Every sample of `x` is finite.
pub fn check_finite(what: &'static str, x: &[f64]) -> Result<(), Error> {
    match x.iter().position(|v| !v.is_finite()) {
        None => Ok(()),
        Some(index) => Err(Error::NonFinite {
            what,
            index,
            value: x[index],
        }),
    }
}
