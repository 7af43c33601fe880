//! Schema 4: the layout of protocol 5's axis record (up to commit c645d3b, before protocol 6
//! gave an axis its units), frozen so that the 4 → 5 step can read it however the live types
//! change. Public so that tests can read a schema-4 (or older) store.
//!
//! Frozen: the configuration, as protocol 5 had it ([`AxisConfig4`]). `Limits`, `Guard`,
//! `NextInput`, `LawSpec`, `ReferenceSpec`, `StageBounds`, `StopRule`, `DetectorConfig` and
//! the statistics are still the live types: their layout has not changed since. Trial records, run summaries, signals
//! and law states did not change either: the step leaves them as they are.

use ilc_proto::codec::{decode_value, encode_value};
use ilc_proto::{
    AxisConfig, DetectorConfig, Guard, LawSpec, Limits, NextInput, ReferenceSpec, StageBounds,
    StopRule,
};
use serde::{Deserialize, Serialize};

use super::schema_v6::Record6;
use crate::axis::Stats;
use crate::Error;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Record4 {
    pub config: AxisConfig4,
    pub current: NextInput,
    pub stats: Stats,
}

/// Protocol 5's configuration, which schema 4 stored: the live one without units.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AxisConfig4 {
    pub id: String,
    pub law: LawSpec,
    pub reference: ReferenceSpec,
    pub stages: StageBounds,
    pub stop: StopRule,
    pub limits: Limits,
    pub guard: Guard,
    pub detector: Option<DetectorConfig>,
}

impl From<AxisConfig4> for AxisConfig {
    /// Every setting it had, and no units.
    fn from(c: AxisConfig4) -> Self {
        AxisConfig {
            id: c.id,
            law: c.law,
            reference: c.reference,
            stages: c.stages,
            stop: c.stop,
            limits: c.limits,
            guard: c.guard,
            detector: c.detector,
            units: None,
            input_units: None,
        }
    }
}

/// A schema-4 axis record (unsealed) as schemas 5 and 6 encode it ([`Record6`]).
pub fn axis_record(bytes: &[u8]) -> Result<Vec<u8>, Error> {
    let old: Record4 = decode_value(bytes)?;
    Ok(encode_value(&Record6 {
        config: old.config.into(),
        current: old.current,
        stats: old.stats,
    })?)
}
