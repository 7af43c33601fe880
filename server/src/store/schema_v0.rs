//! Schema 0: the layout written before stored values were versioned (up to ef185b1), frozen.
//!
//! `axes` held one value per axis, the whole axis state with its law's state inside; `history`
//! held trial records whose gain was not optional. Nothing here may change: these types read
//! stores that exist. [`axis`] and [`record`] turn their bytes into schema 1's
//! ([`super::schema_v1`]).

use ilc_core::law::frf::State as FrfState;
use ilc_core::law::spectrum::Spectrum;
use ilc_core::law::BinsState;
use ilc_proto::codec::{decode_value, encode_value};
use ilc_proto::{
    FrfSpec, GainSpec, GainSummary, InversionSpec, LawSpec, ReferenceSpec, Schedule, StageBounds,
    StopRule, SweepEnd,
};
use serde::Deserialize;

use super::schema_v1::{self, Record1, Stats1, Trial1};
use crate::axis::StoredAxis;
use crate::Error;

#[derive(Deserialize)]
struct AxisState {
    config: Config,
    current: Input,
    law: LawState,
    stats: Stats0,
}

#[derive(Deserialize)]
struct Config {
    id: String,
    law: Law,
    reference: Reference,
    stages: StageBounds,
    stop: StopRule,
}

#[derive(Deserialize)]
struct Law {
    name: String,
    inverse: Inverse,
    schedule: Schedule,
    floor: f64,
    raised_cosine_eps: Option<f64>,
    threshold_rel: f64,
}

#[derive(Deserialize)]
enum Inverse {
    SingleTrial,
    Frf { forgetting: f64 },
}

#[derive(Deserialize)]
enum Reference {
    /// Swept to f1 at t_end = (N − 1)·T.
    Chirp {
        amplitude: f64,
        f0: f64,
        f1: f64,
        n: usize,
        sample_period: f64,
    },
    Samples {
        sample_period: f64,
        values: Vec<f64>,
    },
}

#[derive(Deserialize)]
struct Input {
    axis: String,
    iteration: u64,
    u: Vec<f64>,
    gain: GainSummary,
    e_rms: Option<f64>,
}

#[derive(Deserialize)]
enum LawState {
    Stateless,
    Frf {
        last_iteration: u64,
        weight: f64,
        s_uu: Vec<f64>,
        s_uu2: Vec<f64>,
        s_yu: Vec<[f64; 2]>,
        rss: Vec<f64>,
        learned: Vec<f64>,
    },
}

#[derive(Deserialize)]
struct Stats0 {
    trials_done: u64,
    last_e_rms: Option<f64>,
    best_e_rms: Option<f64>,
    last_e_rms_noise_free: Option<f64>,
    stage_sums: [(f64, u64); 3],
    stopped: Option<String>,
}

#[derive(Deserialize)]
struct Record {
    iteration: u64,
    e_rms: f64,
    e_rms_noise_free: Option<f64>,
    gain: GainSummary,
    unix_ms: u64,
}

/// A schema-0 history record as schema 1 stores it.
pub fn record(bytes: &[u8]) -> Result<Vec<u8>, Error> {
    let r: Record = decode_value(bytes)?;
    Ok(encode_value(&Trial1 {
        iteration: r.iteration,
        e_rms: r.e_rms,
        e_rms_noise_free: r.e_rms_noise_free,
        gain: Some(r.gain),
        unix_ms: r.unix_ms,
    })?)
}

/// A schema-0 axis as schema 1 stores it: the same reference samples (a chirp keeps its old
/// sweep end), the same input, and the law's state with the input spectrum it now carries.
pub fn axis(bytes: &[u8]) -> Result<StoredAxis, Error> {
    let old: AxisState = decode_value(bytes)?;
    let gain = GainSpec {
        schedule: old.config.law.schedule,
        floor: old.config.law.floor,
        raised_cosine_eps: old.config.law.raised_cosine_eps,
        threshold_rel: old.config.law.threshold_rel,
    };
    let name = old.config.law.name;
    let law = match old.config.law.inverse {
        Inverse::SingleTrial => LawSpec::Inversion(InversionSpec { name, gain }),
        Inverse::Frf { forgetting } => LawSpec::Frf(FrfSpec {
            name,
            gain,
            forgetting,
        }),
    };
    let reference = match old.config.reference {
        Reference::Chirp {
            amplitude,
            f0,
            f1,
            n,
            sample_period,
        } => ReferenceSpec::Chirp {
            amplitude,
            f0,
            f1,
            n,
            sample_period,
            sweep_end: SweepEnd::LastSample,
        },
        Reference::Samples {
            sample_period,
            values,
        } => ReferenceSpec::Samples {
            sample_period,
            values,
        },
    };
    let current = old.current;
    // Schema 0 recomputed U_i from u_i every trial; schema 1 keeps it, so it starts as DFT(u_i).
    let spectrum = Spectrum::new(current.u.len());
    let mut u_spectrum = vec![Default::default(); spectrum.bins()];
    spectrum.forward(&current.u, &mut u_spectrum)?;
    let u_pairs: Vec<(f64, f64)> = u_spectrum.iter().map(|c| (c.re, c.im)).collect();
    let learned_trials = current.iteration - 1;
    let law_state = match old.law {
        LawState::Stateless => encode_value(&BinsState {
            last_iteration: learned_trials,
            u: u_pairs,
        })?,
        LawState::Frf {
            last_iteration,
            weight,
            s_uu,
            s_uu2,
            s_yu,
            rss,
            learned,
        } => encode_value(&FrfState {
            bins: BinsState {
                last_iteration,
                u: u_pairs,
            },
            weight,
            s_uu,
            s_uu2,
            s_yu: s_yu.iter().map(|c| (c[0], c[1])).collect(),
            rss,
            learned,
        })?,
    };
    let record = Record1 {
        config: schema_v1::Config {
            id: old.config.id,
            law,
            reference,
            stages: old.config.stages,
            stop: old.config.stop,
        },
        current: schema_v1::Input {
            axis: current.axis,
            iteration: current.iteration,
            u: current.u,
            // Schema 0 wrote an all-zero summary for the first input.
            gain: (current.iteration > 1).then_some(current.gain),
            e_rms: current.e_rms,
        },
        stats: Stats1 {
            trials_done: old.stats.trials_done,
            last_e_rms: old.stats.last_e_rms,
            best_e_rms: old.stats.best_e_rms,
            last_e_rms_noise_free: old.stats.last_e_rms_noise_free,
            stage_sums: old.stats.stage_sums,
            stopped: old.stats.stopped,
        },
    };
    Ok(StoredAxis {
        record: encode_value(&record)?,
        law: law_state,
    })
}
