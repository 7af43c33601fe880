//! Schema 3: the layout of protocol 4's axis record (up to the checksummed schema 4), frozen
//! so that the 3 → 4 step can read it however the live types change. Public so that tests can
//! read a schema-3 (or older) store. The step writes schema 4's frozen record
//! ([`super::schema_v4`]), which the 4 → 5 step reads.
//!
//! Frozen here: the configuration with its limits and guard (protocol 5 adds fields to both)
//! and the statistics. `NextInput`, `LawSpec`, `ReferenceSpec`, `StageBounds`, `StopRule`,
//! `DetectorConfig`, `Hold`, `ClampTotals`, `BestInput` and `ChangeDetector` are still the
//! live types: their layout has not changed since (enums only gain variants at the end).
//! Trial records, run summaries, signals and law states did not change either: the step
//! only seals them ([`super::checksum`]).

use ilc_core::law::change::ChangeDetector;
use ilc_proto::codec::{decode_value, encode_value};
use ilc_proto::{
    ClampTotals, DetectorConfig, Guard, Hold, LawSpec, Limits, NextInput, ReferenceSpec,
    StageBounds, StopRule,
};
use serde::{Deserialize, Serialize};

use super::schema_v4::{AxisConfig4, Record4};
use crate::axis::{BestInput, Stats};
use crate::Error;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Record3 {
    pub config: AxisConfig3,
    pub current: NextInput,
    pub stats: Stats3,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AxisConfig3 {
    pub id: String,
    pub law: LawSpec,
    pub reference: ReferenceSpec,
    pub stages: StageBounds,
    pub stop: StopRule,
    pub limits: Limits3,
    pub guard: Guard3,
    pub detector: Option<DetectorConfig>,
}

#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Limits3 {
    pub u_min: Option<f64>,
    pub u_max: Option<f64>,
    pub max_slew: Option<f64>,
    pub max_change_rms: Option<f64>,
}

#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Guard3 {
    pub diverge_factor: Option<f64>,
    pub abort_rms: Option<f64>,
}

#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Stats3 {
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
    pub conflicts: u64,
    pub last_y_hash: Option<u64>,
}

/// A schema-3 configuration as schema 4 holds it: every setting it had, the ones protocol 5
/// added at their defaults.
impl From<AxisConfig3> for AxisConfig4 {
    // `..Default::default()` holds the fields protocol 5 adds, and none before it.
    #[allow(clippy::needless_update)]
    fn from(c: AxisConfig3) -> AxisConfig4 {
        let l = c.limits;
        let g = c.guard;
        AxisConfig4 {
            id: c.id,
            law: c.law,
            reference: c.reference,
            stages: c.stages,
            stop: c.stop,
            limits: Limits {
                u_min: l.u_min,
                u_max: l.u_max,
                max_slew: l.max_slew,
                max_change_rms: l.max_change_rms,
                ..Default::default()
            },
            guard: Guard {
                diverge_factor: g.diverge_factor,
                abort_rms: g.abort_rms,
                ..Default::default()
            },
            detector: c.detector,
        }
    }
}

impl From<Stats3> for Stats {
    #[allow(clippy::needless_update)]
    fn from(s: Stats3) -> Stats {
        Stats {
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
            conflicts: s.conflicts,
            last_y_hash: s.last_y_hash,
            ..Default::default()
        }
    }
}

/// A schema-3 axis record as schema 4 encodes it (unsealed).
pub fn axis_record(bytes: &[u8]) -> Result<Vec<u8>, Error> {
    let old: Record3 = decode_value(bytes)?;
    Ok(encode_value(&Record4 {
        config: old.config.into(),
        current: old.current,
        stats: old.stats.into(),
    })?)
}
