//! What the store keeps of a trial besides its record: the input it was driven with, what
//! was measured and what the drive said, so that a trial can be looked at (and plotted) later.
//!
//! One value per trial in the `signals` table, (axis id, run, iteration) → the encoded
//! [`TrialSignals`]: two arrays of N f64 (16·N bytes plus 16 of lengths), then the drive's
//! report if it sent one (its timestamps another 8·N bytes, its message up to 256). At
//! N = 2000 that is some 32 KB a trial, 1000 trials 32 MB: `keep_signals = false` in the
//! server's configuration keeps none.

use ilc_proto::codec::encode_value;
use ilc_proto::DriveReport;
use serde::{Deserialize, Serialize};

use crate::Error;

/// One trial's signals as stored.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct TrialSignals {
    /// The input the trial was driven with.
    pub u: Vec<f64>,
    /// The measured output.
    pub y: Vec<f64>,
    pub drive: Option<DriveReport>,
}

/// [`TrialSignals`] borrowed, for encoding without a copy (the same layout: a slice encodes
/// as a `Vec`, an `Option<&T>` as an `Option<T>`).
#[derive(Serialize)]
struct TrialSignalsRef<'a> {
    u: &'a [f64],
    y: &'a [f64],
    drive: Option<&'a DriveReport>,
}

/// The stored value of one trial's signals.
pub fn encode(u: &[f64], y: &[f64], drive: Option<&DriveReport>) -> Result<Vec<u8>, Error> {
    Ok(encode_value(&TrialSignalsRef { u, y, drive })?)
}

#[cfg(test)]
mod tests {
    use ilc_proto::codec::decode_value;

    use super::*;

    #[test]
    fn signals_round_trip_and_cost_16_n_bytes_plus_the_drive_report() {
        let (u, y) = (vec![0.5, -1.0, 2.0], vec![0.25, 0.0, -0.125]);
        let bare = encode(&u, &y, None).unwrap();
        // Two lengths, 2·N samples, the drive's None.
        assert_eq!(bare.len(), 16 + 16 * u.len() + 1);
        let back: TrialSignals = decode_value(&bare).unwrap();
        assert_eq!(
            back,
            TrialSignals {
                u: u.clone(),
                y: y.clone(),
                drive: None
            }
        );

        let drive = DriveReport {
            status: 7,
            failed: true,
            started_unix_ns: Some(1),
            timestamps: Some(vec![0.0, 1e-3, 2e-3]),
            message: "e-stop".into(),
        };
        let full = encode(&u, &y, Some(&drive)).unwrap();
        // status 4, failed 1, Some(u64) 9, Some(Vec) 1 + 8 + 8·N, the message 8 + its bytes.
        let drive_bytes = 4 + 1 + 9 + 1 + 8 + 8 * u.len() + 8 + drive.message.len();
        assert_eq!(full.len(), 16 + 16 * u.len() + 1 + drive_bytes);
        let back: TrialSignals = decode_value(&full).unwrap();
        assert_eq!(back.drive, Some(drive));
    }
}
