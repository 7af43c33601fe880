//! Configuration carried on the wire: which learning law an axis runs and what it tracks.
//!
//! These are plain data. The server turns a [`LawSpec`] into a running law and a
//! [`ReferenceSpec`] into samples; the same types appear in the server's TOML configuration.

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

/// How a law estimates the plant inverse in each DFT bin.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(remote = "Self", tag = "kind", rename_all = "kebab-case")]
pub enum InverseSpec {
    /// U_i/Y_i from the last trial alone (MFIIC, NLIIC, AG-MFIIC).
    SingleTrial,
    /// Least-squares frequency response over all trials so far, with forgetting factor λ ∈ (0, 1].
    Frf { forgetting: f64 },
}

/// Binary form of [`InverseSpec`]; variant order is the wire index.
#[derive(Serialize, Deserialize)]
#[serde(remote = "InverseSpec")]
enum InverseSpecIndexed {
    SingleTrial,
    Frf { forgetting: f64 },
}

tagged_or_indexed!(InverseSpec, InverseSpecIndexed);

/// A learning law: an inverse estimate times a gain.
///
/// The gain is `max(schedule(i), floor)`, times the NLIIC raised cosine in |Y(k)| when
/// `raised_cosine_eps` is set.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LawSpec {
    /// Name shown in status, tables and files (`mfiic`, `nliic`, `ag-mfiic`, `ag-frf`, …).
    pub name: String,
    pub inverse: InverseSpec,
    pub schedule: Schedule,
    /// Lower bound of the iteration-axis gain; 0 means none.
    #[serde(default)]
    pub floor: f64,
    /// ε of the NLIIC frequency-axis factor; `None` leaves the factor out.
    #[serde(default)]
    pub raised_cosine_eps: Option<f64>,
    /// τ relative to max|R(k)|: bins with |Y(k)| ≤ τ or |R(k)| ≤ τ are not updated.
    #[serde(default = "default_threshold_rel")]
    pub threshold_rel: f64,
}

/// Default τ / max|R|: small enough to leave every bin with real content in play.
pub const DEFAULT_THRESHOLD_REL: f64 = 1e-9;

fn default_threshold_rel() -> f64 {
    DEFAULT_THRESHOLD_REL
}

impl LawSpec {
    fn preset(name: &str, inverse: InverseSpec, schedule: Schedule, eps: Option<f64>) -> Self {
        LawSpec {
            name: name.to_string(),
            inverse,
            schedule,
            floor: 0.0,
            raised_cosine_eps: eps,
            threshold_rel: DEFAULT_THRESHOLD_REL,
        }
    }

    /// MFIIC (paper eq. 2): ρ = 1.
    pub fn mfiic() -> Self {
        Self::preset(
            "mfiic",
            InverseSpec::SingleTrial,
            Schedule::Constant { c: 1.0 },
            None,
        )
    }

    /// NLIIC (paper eq. 3): ρ(k) = raised cosine of |Y_i(k)| below ε.
    pub fn nliic(eps: f64) -> Self {
        Self::preset(
            "nliic",
            InverseSpec::SingleTrial,
            Schedule::Constant { c: 1.0 },
            Some(eps),
        )
    }

    /// AG-MFIIC (paper eq. 10): ρ_i = 1/i.
    pub fn ag_mfiic() -> Self {
        Self::preset(
            "ag-mfiic",
            InverseSpec::SingleTrial,
            Schedule::Harmonic,
            None,
        )
    }

    /// AG-FRF: least-squares frequency response over all trials, ρ_i = 1/i.
    pub fn ag_frf() -> Self {
        Self::preset(
            "ag-frf",
            InverseSpec::Frf { forgetting: 1.0 },
            Schedule::Harmonic,
            None,
        )
    }
}

/// What an axis tracks.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(remote = "Self", tag = "kind", rename_all = "kebab-case")]
pub enum ReferenceSpec {
    /// r(t) = a·cos(2π(f0·t + (f1 − f0)·t²/(2·t_end))), t = kT, k = 0…n−1, t_end = (n−1)T.
    Chirp {
        amplitude: f64,
        f0: f64,
        f1: f64,
        n: usize,
        sample_period: f64,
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
    },
    Samples {
        sample_period: f64,
        values: Vec<f64>,
    },
}

tagged_or_indexed!(ReferenceSpec, ReferenceSpecIndexed);

impl ReferenceSpec {
    /// The paper's chirp: N = 2000, T = 1 ms, a = 1, f0 = 0.
    pub fn paper_chirp(f1: f64) -> Self {
        ReferenceSpec::Chirp {
            amplitude: 1.0,
            f0: 0.0,
            f1,
            n: 2000,
            sample_period: 1e-3,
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
        let law = LawSpec::ag_frf();
        let json = serde_json::to_value(&law).unwrap();
        assert_eq!(json["inverse"]["kind"], "frf");
        assert_eq!(json["inverse"]["forgetting"], 1.0);
        assert_eq!(json["schedule"]["kind"], "harmonic");
        assert_eq!(serde_json::from_value::<LawSpec>(json).unwrap(), law);

        let reference = ReferenceSpec::paper_chirp(10.0);
        let json = serde_json::to_value(&reference).unwrap();
        assert_eq!(json["kind"], "chirp");
        assert_eq!(json["n"], 2000);
        assert_eq!(
            serde_json::from_value::<ReferenceSpec>(json).unwrap(),
            reference
        );
    }

    #[test]
    fn law_fields_default_when_absent() {
        let json = r#"{"name":"x","inverse":{"kind":"single-trial"},"schedule":{"kind":"power","alpha":0.5}}"#;
        let law: LawSpec = serde_json::from_str(json).unwrap();
        assert_eq!(law.schedule, Schedule::Power { alpha: 0.5 });
        assert_eq!(law.threshold_rel, DEFAULT_THRESHOLD_REL);
        assert_eq!(law.raised_cosine_eps, None);
    }
}
