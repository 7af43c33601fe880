//! Configuration carried on the wire: which learning law an axis runs and what it tracks.
//!
//! These are plain data. `ilc-core` resolves a law's configuration into a [`LawSpec`] and turns
//! it into a running law, and a [`ReferenceSpec`] into samples.

use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// Gives an enum a `kind`-tagged form in human-readable formats (TOML, JSON) and a plain
/// variant-indexed form in binary ones. bincode cannot decode internally tagged enums (they
/// need `deserialize_any`), so the wire uses the indexed mirror `$indexed`.
macro_rules! tagged_or_indexed {
    ($ty:ident, $indexed:ident) => {
        impl Serialize for $ty {
            fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
                if s.is_human_readable() {
                    $ty::serialize(self, s)
                } else {
                    $indexed::serialize(self, s)
                }
            }
        }

        impl<'de> Deserialize<'de> for $ty {
            fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
                if d.is_human_readable() {
                    $ty::deserialize(d)
                } else {
                    $indexed::deserialize(d)
                }
            }
        }
    };
}

/// Iteration-axis part of the learning gain ρ_i.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(remote = "Self", tag = "kind", rename_all = "kebab-case")]
pub enum Schedule {
    /// ρ_i = c.
    Constant { c: f64 },
    /// ρ_i = 1/i (the paper's AG-MFIIC).
    Harmonic,
    /// ρ_i = 1/i^alpha.
    Power { alpha: f64 },
}

/// Binary form of [`Schedule`]; variant order is the wire index.
#[derive(Serialize, Deserialize)]
#[serde(remote = "Schedule")]
enum ScheduleIndexed {
    Constant { c: f64 },
    Harmonic,
    Power { alpha: f64 },
}

tagged_or_indexed!(Schedule, ScheduleIndexed);

/// The per-bin gain every per-bin law shares: ρ_i(k) = max(schedule(i), floor), times the NLIIC
/// raised cosine in |Y_i(k)| when `raised_cosine_eps` is set; bins with |Y(k)| ≤ τ or |R(k)| ≤ τ,
/// τ = `threshold_rel`·max|R|, are not updated.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GainSpec {
    pub schedule: Schedule,
    /// Lower bound of the iteration-axis gain; 0 means none.
    pub floor: f64,
    /// ε of the NLIIC frequency-axis factor; `None` leaves the factor out.
    pub raised_cosine_eps: Option<f64>,
    pub threshold_rel: f64,
}

/// A single-trial inversion law: U_{i+1} = U_i + ρ·(U_i/Y_i)·E_i (MFIIC, NLIIC, AG-MFIIC).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct InversionSpec {
    /// Name shown in status, tables and files.
    pub name: String,
    pub gain: GainSpec,
}

/// A least-squares frequency-response law (`ag-frf`): U_{i+1} = U_i + ρ·E_i/Ĝ_i.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrfSpec {
    pub name: String,
    pub gain: GainSpec,
    /// Forgetting factor λ ∈ (0, 1] of the estimate.
    pub forgetting: f64,
}

/// A lifted, time-domain law (`ag-lifted`): u_{i+1} = u_i + ρ·(ĜᵀĜ + μI)⁻¹Ĝᵀê_i, with Ĝ the
/// lower-triangular Toeplitz matrix of an impulse response of `taps` samples fitted by least
/// squares to every trial so far, μ = `regularisation`·max|Ĝ(e^{jω})|², and ê_i the error
/// r − y_i with the residual y_i − Ĝu_i shrunk per bin to what stands out of the noise
/// (`ilc_core::law::lifted`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LiftedSpec {
    pub name: String,
    /// The iteration-axis schedule and floor; the frequency-axis fields must be unset.
    pub gain: GainSpec,
    /// Length of the impulse-response estimate, in samples.
    pub taps: u32,
    /// μ relative to the peak of |Ĝ|², > 0.
    pub regularisation: f64,
}

/// A learning law, resolved: one variant per law family. Front ends do not build these by
/// hand; they resolve their own syntax through `ilc_core::law::grammar`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum LawSpec {
    Inversion(InversionSpec),
    Frf(FrfSpec),
    Lifted(LiftedSpec),
}

impl LawSpec {
    /// Name shown in status, tables and files (`mfiic`, `nliic`, `ag-mfiic`, `ag-frf`, …).
    pub fn name(&self) -> &str {
        match self {
            LawSpec::Inversion(s) => &s.name,
            LawSpec::Frf(s) => &s.name,
            LawSpec::Lifted(s) => &s.name,
        }
    }
}

/// Where a chirp's sweep ends.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SweepEnd {
    /// t_end = N·T: the sweep reaches f1 at the end of the trial, where the next period begins.
    #[default]
    TrialEnd,
    /// t_end = (N − 1)·T: the sweep reaches f1 at the last sample (the layout before protocol 2).
    LastSample,
}

impl std::str::FromStr for SweepEnd {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "trial-end" => Ok(SweepEnd::TrialEnd),
            "last-sample" => Ok(SweepEnd::LastSample),
            other => Err(format!(
                "unknown sweep end `{other}` (expected trial-end or last-sample)"
            )),
        }
    }
}

/// What an axis tracks.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(remote = "Self", tag = "kind", rename_all = "kebab-case")]
pub enum ReferenceSpec {
    /// r(t) = a·cos(2π(f0·t + (f1 − f0)·t²/(2·t_end))), t = kT, k = 0…n−1, t_end as `sweep_end`
    /// says (N·T unless told otherwise).
    Chirp {
        amplitude: f64,
        f0: f64,
        f1: f64,
        n: usize,
        sample_period: f64,
        #[serde(default)]
        sweep_end: SweepEnd,
    },
    /// Explicit samples (for example read from a CSV file).
    Samples {
        sample_period: f64,
        values: Vec<f64>,
    },
}

/// Binary form of [`ReferenceSpec`]; variant order is the wire index.
#[derive(Serialize, Deserialize)]
#[serde(remote = "ReferenceSpec")]
enum ReferenceSpecIndexed {
    Chirp {
        amplitude: f64,
        f0: f64,
        f1: f64,
        n: usize,
        sample_period: f64,
        sweep_end: SweepEnd,
    },
    Samples {
        sample_period: f64,
        values: Vec<f64>,
    },
}

tagged_or_indexed!(ReferenceSpec, ReferenceSpecIndexed);

impl ReferenceSpec {
    /// The paper's chirp: N = 2000, T = 1 ms, a = 1, f0 = 0, the sweep ending with the trial.
    pub fn paper_chirp(f1: f64) -> Self {
        ReferenceSpec::Chirp {
            amplitude: 1.0,
            f0: 0.0,
            f1,
            n: 2000,
            sample_period: 1e-3,
            sweep_end: SweepEnd::TrialEnd,
        }
    }

    /// Number of samples in one trial.
    pub fn len(&self) -> usize {
        match self {
            ReferenceSpec::Chirp { n, .. } => *n,
            ReferenceSpec::Samples { values, .. } => values.len(),
        }
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// T, in seconds.
    pub fn sample_period(&self) -> f64 {
        match self {
            ReferenceSpec::Chirp { sample_period, .. }
            | ReferenceSpec::Samples { sample_period, .. } => *sample_period,
        }
    }
}

/// How an axis tells from its own E_rms that the plant has changed (`ilc_core::law::change`
/// has the rule): on a change the law forgets its estimate and restarts its schedule.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DetectorConfig {
    /// E_rms over the settled level that counts as changed (> 1).
    pub ratio: f64,
    /// Trials in a row above it before a change is called (≥ 1).
    pub persist: u32,
    /// Trials after a start or change that are not tested.
    pub warmup: u32,
    /// Weight of a new trial in the settled level, in (0, 1].
    pub smoothing: f64,
    /// Standard deviations of a white-noise trial's E_rms² a change must stand out by.
    pub z: f64,
}

impl Default for DetectorConfig {
    fn default() -> Self {
        DetectorConfig {
            ratio: 1.5,
            persist: 3,
            warmup: 5,
            smoothing: 0.1,
            z: 8.0,
        }
    }
}

/// Trial ranges (1-based, inclusive) over which the M-RMS stages E1, E2, E3 are averaged.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct StageBounds {
    pub e1: (u64, u64),
    pub e2: (u64, u64),
    pub e3: (u64, u64),
}

impl Default for StageBounds {
    /// The paper's stages: trials 1–20, 21–100, 101–1000.
    fn default() -> Self {
        StageBounds {
            e1: (1, 20),
            e2: (21, 100),
            e3: (101, 1000),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn enums_keep_their_kind_tag_in_human_readable_formats() {
        let reference = ReferenceSpec::paper_chirp(10.0);
        let json = serde_json::to_value(&reference).unwrap();
        assert_eq!(json["kind"], "chirp");
        assert_eq!(json["n"], 2000);
        assert_eq!(json["sweep_end"], "trial-end");
        assert_eq!(
            serde_json::from_value::<ReferenceSpec>(json).unwrap(),
            reference
        );
        let schedule = serde_json::to_value(Schedule::Power { alpha: 0.5 }).unwrap();
        assert_eq!(schedule["kind"], "power");
    }

    #[test]
    fn a_chirp_without_sweep_end_ends_with_the_trial() {
        let json =
            r#"{"kind":"chirp","amplitude":1.0,"f0":0.0,"f1":5.0,"n":8,"sample_period":0.1}"#;
        let spec: ReferenceSpec = serde_json::from_str(json).unwrap();
        assert!(matches!(
            spec,
            ReferenceSpec::Chirp {
                sweep_end: SweepEnd::TrialEnd,
                ..
            }
        ));
    }
}
