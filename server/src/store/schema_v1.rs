//! Schema 1: the layout of protocol 2's types (up to 00f94f7, before the safety envelope),
//! frozen so that the 1 → 2 step can read it after the live types changed. That step writes
//! schema 2's frozen types ([`super::schema_v2`]), which the 2 → 3 step reads.
//!
//! `LawSpec`, `ReferenceSpec`, `StageBounds`, `StopRule` and `GainSummary` are still the live
//! types: their layout has not changed since (new variants are only ever appended).

use ilc_proto::codec::{decode_value, encode_value};
use ilc_proto::{
    GainSummary, LawSpec, NextInput, ReferenceSpec, StageBounds, StopRule, TrialOutcome,
};
use serde::{Deserialize, Serialize};

use super::schema_v2::{Record2, Stats2, Trial2};
use super::schema_v3::{AxisConfig3, Guard3, Limits3};
use crate::Error;

#[derive(Serialize, Deserialize)]
pub struct Record1 {
    pub config: Config,
    pub current: Input,
    pub stats: Stats1,
}

#[derive(Serialize, Deserialize)]
pub struct Config {
    pub id: String,
    pub law: LawSpec,
    pub reference: ReferenceSpec,
    pub stages: StageBounds,
    pub stop: StopRule,
}

#[derive(Serialize, Deserialize)]
pub struct Input {
    pub axis: String,
    pub iteration: u64,
    pub u: Vec<f64>,
    pub gain: Option<GainSummary>,
    pub e_rms: Option<f64>,
}

#[derive(Serialize, Deserialize)]
pub struct Stats1 {
    pub trials_done: u64,
    pub last_e_rms: Option<f64>,
    pub best_e_rms: Option<f64>,
    pub last_e_rms_noise_free: Option<f64>,
    pub stage_sums: [(f64, u64); 3],
    pub stopped: Option<String>,
}

#[derive(Serialize, Deserialize)]
pub struct Trial1 {
    pub iteration: u64,
    pub e_rms: f64,
    pub e_rms_noise_free: Option<f64>,
    pub gain: Option<GainSummary>,
    pub unix_ms: u64,
}

/// A schema-1 axis record as schema 2 stored it: no limits, no guard, not held, run 1.
pub fn axis_record(bytes: &[u8]) -> Result<Vec<u8>, Error> {
    let old: Record1 = decode_value(bytes)?;
    let s = old.stats;
    Ok(encode_value(&Record2 {
        config: AxisConfig3 {
            id: old.config.id,
            law: old.config.law,
            reference: old.config.reference,
            stages: old.config.stages,
            stop: old.config.stop,
            limits: Limits3::default(),
            guard: Guard3::default(),
            detector: None,
        },
        current: NextInput {
            axis: old.current.axis,
            iteration: old.current.iteration,
            u: old.current.u,
            gain: old.current.gain,
            e_rms: old.current.e_rms,
            clamp: None,
            held: None,
        },
        stats: Stats2 {
            trials_done: s.trials_done,
            last_e_rms: s.last_e_rms,
            best_e_rms: s.best_e_rms,
            last_e_rms_noise_free: s.last_e_rms_noise_free,
            stage_sums: s.stage_sums,
            stopped: s.stopped,
            run: 1,
            ..Stats2::default()
        },
    })?)
}

/// A schema-1 trial record as schema 2 stored it: learned, nothing clamped.
pub fn record(bytes: &[u8]) -> Result<Vec<u8>, Error> {
    let old: Trial1 = decode_value(bytes)?;
    Ok(encode_value(&Trial2 {
        iteration: old.iteration,
        e_rms: old.e_rms,
        e_rms_noise_free: old.e_rms_noise_free,
        gain: old.gain,
        unix_ms: old.unix_ms,
        clamp: None,
        outcome: TrialOutcome::Learned,
    })?)
}
