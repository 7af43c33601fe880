//! The fields of a law as every front end writes them ([`LawParams`]), apart from the
//! grammar that resolves them ([`super::grammar`]), so that each family's resolver arm can
//! read its own fields without depending on the grammar that calls it.

use serde::{Deserialize, Serialize};

/// A law family: one variant of [`ilc_proto::LawSpec`], one module of [`crate::law`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Family {
    /// U_i/Y_i from the last trial alone (MFIIC, NLIIC, AG-MFIIC).
    Inversion,
    /// Least-squares frequency response over all trials so far (`ag-frf`).
    Frf,
    /// Least-squares impulse response and a norm-optimal lifted update (`ag-lifted`).
    Lifted,
}

impl Family {
    /// Every family, by the name each front end writes.
    pub const ALL: [(&'static str, Family); 3] = [
        ("inversion", Family::Inversion),
        ("frf", Family::Frf),
        ("lifted", Family::Lifted),
    ];

    /// The families' names, for help and error texts: `inversion, frf, lifted`.
    pub fn names() -> String {
        let names: Vec<&str> = Family::ALL.iter().map(|(name, _)| *name).collect();
        names.join(", ")
    }
}

impl std::str::FromStr for Family {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Family::ALL
            .iter()
            .find(|(name, _)| *name == s)
            .map(|(_, family)| *family)
            .ok_or_else(|| {
                format!(
                    "unknown law family `{s}` (expected one of {})",
                    Family::names()
                )
            })
    }
}

/// The kind of iteration-axis schedule; its parameter comes from `gain` or `alpha`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ScheduleKind {
    Constant,
    Harmonic,
    Power,
}

impl std::str::FromStr for ScheduleKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "constant" => Ok(ScheduleKind::Constant),
            "harmonic" => Ok(ScheduleKind::Harmonic),
            "power" => Ok(ScheduleKind::Power),
            other => Err(format!(
                "unknown schedule `{other}` (expected constant, harmonic or power)"
            )),
        }
    }
}

/// A law as every front end writes it; see [`super::grammar`] for the fields and rules.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LawParams {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub preset: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub name: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub family: Option<Family>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub schedule: Option<ScheduleKind>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gain: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub alpha: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub floor: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub eps: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub eps_noise_bins: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub forgetting: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub threshold_rel: Option<f64>,
}

impl LawParams {
    /// The preset `name`, with nothing overridden.
    pub fn preset(name: &str) -> Self {
        LawParams {
            preset: Some(name.to_string()),
            ..LawParams::default()
        }
    }

    /// The name the resolved law will carry: `name`, else the preset.
    pub fn law_name(&self) -> Option<&str> {
        self.name.as_deref().or(self.preset.as_deref())
    }

    /// `over`'s fields where it has them, this one's elsewhere (for flags over a file).
    pub fn overridden_by(self, over: LawParams) -> LawParams {
        LawParams {
            preset: over.preset.or(self.preset),
            name: over.name.or(self.name),
            family: over.family.or(self.family),
            schedule: over.schedule.or(self.schedule),
            gain: over.gain.or(self.gain),
            alpha: over.alpha.or(self.alpha),
            floor: over.floor.or(self.floor),
            eps: over.eps.or(self.eps),
            eps_noise_bins: over.eps_noise_bins.or(self.eps_noise_bins),
            forgetting: over.forgetting.or(self.forgetting),
            threshold_rel: over.threshold_rel.or(self.threshold_rel),
        }
    }
}
