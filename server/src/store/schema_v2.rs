//! Schema 2: the layout of protocol 3's stored types (up to 6989e1b, before protocol 4 gave
//! trials the drive's status and a hash of y), frozen so that the 2 → 3 step can read it
//! after the live types changed. Public so that tests can read a schema-2 store.
//!
//! The 2 → 3 step writes schema 3's frozen types ([`super::schema_v3`]), which the 3 → 4 step
//! reads. The configuration is schema 3's ([`AxisConfig3`]); `NextInput`, `GainSummary`,
//! `ClampSummary`, `ClampTotals`, `Hold`, `TrialOutcome`, `BestInput` and `ChangeDetector` are
//! still the live types: their layout has not changed since (`TrialOutcome` only gained a
//! variant at the end). Run summaries and law states did not change either: they are kept as
//! they are.

use ilc_core::law::change::ChangeDetector;
use ilc_proto::codec::{decode_value, encode_value};
use ilc_proto::v7::TrialRecord;
use ilc_proto::{ClampSummary, ClampTotals, GainSummary, Hold, NextInput, TrialOutcome};
use serde::{Deserialize, Serialize};

use super::schema_v3::{AxisConfig3, Record3, Stats3};
use crate::axis::BestInput;
use crate::Error;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Record2 {
    pub config: AxisConfig3,
    pub current: NextInput,
    pub stats: Stats2,
}

#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Stats2 {
    pub trials_done: u64,
    pub last_e_rms: Option<f64>,
    pub best_e_rms: Option<f64>,
    pub last_e_rms_noise_free: Option<f64>,
    pub stage_sums: [(f64, u64); 3],
    pub stopped: Option<String>,
    pub held: Option<Hold>,
    pub clamps: ClampTotals,
    pub run: u64,
    pub best_input: Option<BestInput>,
    pub detector: Option<ChangeDetector>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Trial2 {
    pub iteration: u64,
    pub e_rms: f64,
    pub e_rms_noise_free: Option<f64>,
    pub gain: Option<GainSummary>,
    pub unix_ms: u64,
    pub clamp: Option<ClampSummary>,
    pub outcome: TrialOutcome,
}

/// A schema-2 axis record as schema 3 stored it: no conflicts counted, no hash of the last
/// trial's y (so a report for it is taken as a resend, as schema 2 did).
pub fn axis_record(bytes: &[u8]) -> Result<Vec<u8>, Error> {
    let old: Record2 = decode_value(bytes)?;
    let s = old.stats;
    Ok(encode_value(&Record3 {
        config: old.config,
        current: old.current,
        stats: Stats3 {
            trials_done: s.trials_done,
            last_e_rms: s.last_e_rms,
            best_e_rms: s.best_e_rms,
            last_e_rms_noise_free: s.last_e_rms_noise_free,
            stage_sums: s.stage_sums,
            stopped: s.stopped,
            held: s.held,
            clamps: s.clamps,
            run: s.run,
            best_input: s.best_input,
            detector: s.detector,
            conflicts: 0,
            last_y_hash: None,
        },
    })?)
}

/// A schema-2 trial record as schemas 3 to 6 store it (protocol 7's): no drive status, no hash
/// of y.
pub fn record(bytes: &[u8]) -> Result<Vec<u8>, Error> {
    let old: Trial2 = decode_value(bytes)?;
    Ok(encode_value(&TrialRecord {
        iteration: old.iteration,
        e_rms: old.e_rms,
        e_rms_noise_free: old.e_rms_noise_free,
        gain: old.gain,
        unix_ms: old.unix_ms,
        clamp: old.clamp,
        outcome: old.outcome,
        drive_status: None,
        y_hash: None,
    })?)
}
