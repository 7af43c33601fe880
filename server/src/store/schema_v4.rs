//! Schema 4: the layout of protocol 5's axis record (up to commit c645d3b, before protocol 6
//! gave an axis its units), frozen so that the 4 → 5 step can read it however the live types
//! change. Public so that tests can read a schema-4 (or older) store.
//!
//! Frozen: the configuration, as protocol 5's ([`ilc_proto::v5::AxisConfig`]). `Limits`, `Guard`, `NextInput`, `LawSpec`,
//! `ReferenceSpec`, `StageBounds`, `StopRule`, `DetectorConfig` and the statistics are still
//! the live types: their layout has not changed since. Trial records, run summaries, signals
//! and law states did not change either: the step leaves them as they are.

use ilc_proto::codec::{decode_value, encode_value};
use ilc_proto::NextInput;
use serde::{Deserialize, Serialize};

use crate::axis::{AxisRecord, Stats};
use crate::Error;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Record4 {
    pub config: AxisConfig4,
    pub current: NextInput,
    pub stats: Stats,
}

/// Protocol 5's configuration, which schema 4 stored: it is frozen once, in the wire contract
/// (where the server reads protocol-5 peers with it), with its conversion to the live type
/// (every setting it had, and no units).
pub use ilc_proto::v5::AxisConfig as AxisConfig4;

/// A schema-4 axis record (unsealed) as the live [`AxisRecord`] encodes it.
pub fn axis_record(bytes: &[u8]) -> Result<Vec<u8>, Error> {
    let old: Record4 = decode_value(bytes)?;
    Ok(encode_value(&AxisRecord {
        config: old.config.into(),
        current: old.current,
        stats: old.stats,
    })?)
}
