//! What a drive says about a trial besides its output y: when it ran, a status word, and
//! whether the trial failed at the drive. The server records it with the trial; a failed
//! trial is recorded and never learned from, and its input is sent again for the next
//! iteration.

use serde::{Deserialize, Serialize};

/// Longest [`DriveReport::message`], in bytes.
pub const MAX_DRIVE_MESSAGE_LEN: usize = 256;

/// Metadata from the drive for one trial; every field is optional in spirit (zero, `false`,
/// `None`, empty), so a plant that knows nothing sends `DriveReport::default()` or no report.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct DriveReport {
    /// The drive's own status word, recorded as sent and never interpreted.
    pub status: u32,
    /// The trial failed at the drive (a fault, an emergency stop, a missed trigger): the
    /// server records it with outcome `Failed`, does not learn from it, and answers with the
    /// same input for the next iteration (iteration numbers, and so history keys, stay
    /// unique).
    pub failed: bool,
    /// When the drive started the trial (its trigger), in nanoseconds since the Unix epoch.
    pub started_unix_ns: Option<u64>,
    /// When each sample of y was taken, in seconds since the trigger: one per sample, finite
    /// and non-decreasing.
    pub timestamps: Option<Vec<f64>>,
    /// Free text for the record, at most [`MAX_DRIVE_MESSAGE_LEN`] bytes.
    pub message: String,
}
