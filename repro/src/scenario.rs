//! A study described in TOML: plant, reference, trial mode, noise levels, laws, stages.
//!
//! [`Scenario::paper`] is the paper's study; `scenarios/paper.toml` spells out the same.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use ilc_plant_sim::model::PlantSpec;
use ilc_plant_sim::sim::TrialMode;
use ilc_proto::{InverseSpec, LawSpec, ReferenceSpec, Schedule, StageBounds};
use ilc_server::law::noise_bin_rms;
use serde::{Deserialize, Serialize};

use crate::Error;

/// The laws of the default study, in table order: the paper's three and our AG-FRF.
pub const PAPER_LAWS: &[&str] = &["mfiic", "nliic", "ag-mfiic", "ag-frf"];

/// NLIIC's ε in units of the RMS magnitude A·√N of one noise DFT bin. The paper gives no value;
/// three times the noise level puts ε above almost every pure-noise bin, so the raised cosine
/// damps bins that the noise dominates and leaves the well-excited ones at gain ≈ 1.
pub const NLIIC_EPS_NOISE_BINS: f64 = 3.0;

/// The paper's chirp end frequencies (Tables 1–3) and noise levels.
pub const PAPER_F1_HZ: [f64; 3] = [100.0, 1000.0, 10000.0];
pub const PAPER_NOISE_STD: [f64; 4] = [0.02, 0.1, 0.5, 1.0];

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Shown in the terminal report.
    pub name: String,
    /// Trials per run.
    pub trials: u64,
    /// Independent noise realisations per setting; the tables show their mean and spread.
    #[serde(default = "one")]
    pub seeds: u32,
    /// Root of every noise seed (see [`crate::study::noise_seed`]).
    #[serde(default)]
    pub base_seed: u64,
    /// `periodic` (Y = G·U exactly) or `transient` (each trial from rest).
    #[serde(default)]
    pub mode: TrialMode,
    /// Standard deviations A of the output noise, one setting each.
    pub noise_std: Vec<f64>,
    /// Trial whose per-bin gains are plotted (the paper's Figure 5 uses 100).
    #[serde(default)]
    pub gains_at: Option<u64>,
    pub plant: PlantSpec,
    pub reference: ReferenceSource,
    /// M-RMS stages (eq. 20), 1-based inclusive trial ranges.
    #[serde(default)]
    pub stages: StageBounds,
    pub laws: Vec<LawEntry>,
}

fn one() -> u32 {
    1
}

/// Where the reference comes from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum ReferenceSource {
    /// One chirp setting per end frequency in `f1` (see `ReferenceSpec::Chirp`).
    Chirp {
        amplitude: f64,
        f0: f64,
        f1: Vec<f64>,
        n: usize,
        sample_period: f64,
    },
    /// Samples from a CSV file, one per row in the last column; a relative path is taken
    /// from the scenario file's folder. Its settings report freq_hz = 0.
    Csv { path: PathBuf, sample_period: f64 },
}

/// One law of the study: a preset, optionally with parameters overridden.
///
/// `preset` defaults to `name`; presets are `mfiic`, `nliic`, `ag-mfiic` and `ag-frf`. A name
/// that is no preset must give `inverse` and `schedule`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LawEntry {
    pub name: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub preset: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub inverse: Option<InverseSpec>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub schedule: Option<Schedule>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub floor: Option<f64>,
    /// ε of the NLIIC raised cosine in absolute units of |Y(k)|.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub raised_cosine_eps: Option<f64>,
    /// ε as a multiple of A·√N, the RMS magnitude of one noise DFT bin (so it follows A).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub eps_noise_bins: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub threshold_rel: Option<f64>,
}

impl LawEntry {
    /// The preset `name` as the paper's study runs it, or `None` for an unknown name.
    pub fn preset(name: &str) -> Option<LawEntry> {
        preset_spec(name)?;
        let eps_noise_bins = (name == "nliic").then_some(NLIIC_EPS_NOISE_BINS);
        Some(LawEntry {
            name: name.to_string(),
            eps_noise_bins,
            ..LawEntry::default()
        })
    }

    /// The law's spec in a setting with noise level `noise_std` and `n` samples per trial.
    pub fn spec(&self, noise_std: f64, n: usize) -> Result<LawSpec, Error> {
        let bad = |m: String| Error::Scenario(format!("law `{}`: {m}", self.name));
        let preset_name = self.preset.as_deref().unwrap_or(&self.name);
        let mut spec = match preset_spec(preset_name) {
            Some(spec) => spec,
            None if self.preset.is_some() => {
                return Err(bad(format!(
                    "unknown preset `{preset_name}` (known: {})",
                    PRESETS.join(", ")
                )))
            }
            None => match (self.inverse, self.schedule) {
                (Some(inverse), Some(schedule)) => LawSpec {
                    inverse,
                    schedule,
                    ..LawSpec::mfiic()
                },
                _ => {
                    return Err(bad(format!(
                        "not a preset ({}), so it needs `inverse` and `schedule`",
                        PRESETS.join(", ")
                    )))
                }
            },
        };
        spec.name = self.name.clone();
        if let Some(inverse) = self.inverse {
            spec.inverse = inverse;
        }
        if let Some(schedule) = self.schedule {
            spec.schedule = schedule;
        }
        if let Some(floor) = self.floor {
            spec.floor = floor;
        }
        if let Some(tau) = self.threshold_rel {
            spec.threshold_rel = tau;
        }
        // An nliic preset with no ε of its own uses the study's choice.
        let eps_bins = match (self.raised_cosine_eps, self.eps_noise_bins) {
            (Some(_), Some(_)) => {
                return Err(bad(
                    "give raised_cosine_eps or eps_noise_bins, not both".into()
                ))
            }
            (None, None) if preset_name == "nliic" => Some(NLIIC_EPS_NOISE_BINS),
            (_, bins) => bins,
        };
        if let Some(eps) = self.raised_cosine_eps {
            spec.raised_cosine_eps = Some(eps);
        }
        if let Some(k) = eps_bins {
            if noise_std == 0.0 {
                return Err(bad(
                    "eps_noise_bins needs noise (A > 0); give raised_cosine_eps instead".into(),
                ));
            }
            spec.raised_cosine_eps = Some(k * noise_bin_rms(noise_std, n));
        }
        Ok(spec)
    }
}

const PRESETS: [&str; 4] = ["mfiic", "nliic", "ag-mfiic", "ag-frf"];

fn preset_spec(name: &str) -> Option<LawSpec> {
    match name {
        "mfiic" => Some(LawSpec::mfiic()),
        // ε is filled in per setting by LawEntry::spec.
        "nliic" => Some(LawSpec::nliic(1.0)),
        "ag-mfiic" => Some(LawSpec::ag_mfiic()),
        "ag-frf" => Some(LawSpec::ag_frf()),
        _ => None,
    }
}

/// One point of the study grid: a reference and a noise level.
#[derive(Debug, Clone, PartialEq)]
pub struct Setting {
    /// The chirp's f1, or 0 for a reference read from a file.
    pub freq_hz: f64,
    pub noise_std: f64,
    pub sample_period: f64,
    pub reference: Arc<[f64]>,
}

impl Scenario {
    /// The paper's study: eq. 19 in periodic mode, chirps to 100, 1000 and 10000 Hz at
    /// N = 2000, T = 1 ms, A ∈ {0.02, 0.1, 0.5, 1}, 1000 trials, stages 1–20, 21–100, 101–1000.
    pub fn paper() -> Self {
        Scenario {
            name: "paper".into(),
            trials: 1000,
            seeds: 1,
            base_seed: 0,
            mode: TrialMode::Periodic,
            noise_std: PAPER_NOISE_STD.to_vec(),
            gains_at: Some(100),
            plant: PlantSpec::LinearMotor,
            reference: ReferenceSource::Chirp {
                amplitude: 1.0,
                f0: 0.0,
                f1: PAPER_F1_HZ.to_vec(),
                n: 2000,
                sample_period: 1e-3,
            },
            stages: StageBounds::default(),
            laws: PAPER_LAWS
                .iter()
                .map(|name| LawEntry::preset(name).expect("paper laws are presets"))
                .collect(),
        }
    }

    /// Parses a scenario; relative CSV paths are taken from `base_dir`.
    pub fn from_toml(text: &str, base_dir: &Path) -> Result<Self, Error> {
        let mut scenario: Scenario =
            toml::from_str(text).map_err(|e| Error::Scenario(e.to_string()))?;
        if let ReferenceSource::Csv { path, .. } = &mut scenario.reference {
            if path.is_relative() {
                *path = base_dir.join(&*path);
            }
        }
        scenario.validate()?;
        Ok(scenario)
    }

    /// Reads and checks a scenario file.
    pub fn load(path: &Path) -> Result<Self, Error> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::file(path, e))?;
        let dir = path.parent().unwrap_or(Path::new("."));
        Self::from_toml(&text, dir).map_err(|e| Error::file(path, e))
    }

    /// Runs only the laws `names`: the scenario's own entries by name, else the presets.
    pub fn select_laws(&mut self, names: &[String]) -> Result<(), Error> {
        let mut chosen = Vec::with_capacity(names.len());
        for name in names {
            let entry = self
                .laws
                .iter()
                .find(|l| &l.name == name)
                .cloned()
                .or_else(|| LawEntry::preset(name))
                .ok_or_else(|| {
                    let own: Vec<&str> = self.laws.iter().map(|l| l.name.as_str()).collect();
                    Error::Scenario(format!(
                        "unknown law `{name}` (scenario: {}; presets: {})",
                        own.join(", "),
                        PRESETS.join(", ")
                    ))
                })?;
            chosen.push(entry);
        }
        self.laws = chosen;
        self.validate()
    }

    /// Sets the number of trials; stages that reach past it are cut back to end there, and a
    /// gain snapshot past it is dropped. Returns a note for each such change.
    pub fn set_trials(&mut self, trials: u64) -> Result<Vec<String>, Error> {
        self.trials = trials;
        let mut notes = Vec::new();
        for (label, stage) in [
            ("E1", &mut self.stages.e1),
            ("E2", &mut self.stages.e2),
            ("E3", &mut self.stages.e3),
        ] {
            if stage.1 > trials && stage.0 <= trials {
                notes.push(format!(
                    "{label} averages trials {}–{trials} (not {}–{}): only {trials} trials run",
                    stage.0, stage.0, stage.1
                ));
                stage.1 = trials;
            }
        }
        if let Some(g) = self.gains_at.filter(|g| *g > trials) {
            notes.push(format!(
                "no per-bin gains: gains_at = {g} is past the last trial {trials}"
            ));
            self.gains_at = None;
        }
        self.validate()?;
        Ok(notes)
    }

    /// Checks everything that can be checked without running.
    pub fn validate(&self) -> Result<(), Error> {
        let bad = |m: String| Err(Error::Scenario(m));
        if self.trials == 0 {
            return bad("trials must be at least 1".into());
        }
        if self.seeds == 0 {
            return bad("seeds must be at least 1".into());
        }
        if self.noise_std.is_empty() {
            return bad("noise_std lists no noise level".into());
        }
        if let Some(a) = self
            .noise_std
            .iter()
            .find(|a| !(a.is_finite() && **a >= 0.0))
        {
            return bad(format!("noise_std {a} must be finite and >= 0"));
        }
        if self.laws.is_empty() {
            return bad("no law to run".into());
        }
        for (i, law) in self.laws.iter().enumerate() {
            if self.laws[..i].iter().any(|l| l.name == law.name) {
                return bad(format!("law `{}` is listed twice", law.name));
            }
        }
        for (label, (from, to)) in [
            ("e1", self.stages.e1),
            ("e2", self.stages.e2),
            ("e3", self.stages.e3),
        ] {
            if from == 0 || from > to || to > self.trials {
                return bad(format!(
                    "stage {label} = [{from}, {to}] must satisfy 1 <= from <= to <= trials ({})",
                    self.trials
                ));
            }
        }
        if let Some(g) = self.gains_at {
            if g == 0 || g > self.trials {
                return bad(format!(
                    "gains_at = {g} must be a trial in 1..={}",
                    self.trials
                ));
            }
        }
        if let ReferenceSource::Chirp { f1, .. } = &self.reference {
            if f1.is_empty() {
                return bad("the chirp lists no f1".into());
            }
        }
        self.plant.build()?;
        Ok(())
    }

    /// The settings, reference-major: every reference with every noise level.
    pub fn settings(&self) -> Result<Vec<Setting>, Error> {
        let references: Vec<(f64, f64, Arc<[f64]>)> = match &self.reference {
            ReferenceSource::Chirp {
                amplitude,
                f0,
                f1,
                n,
                sample_period,
            } => f1
                .iter()
                .map(|&f1| {
                    let spec = ReferenceSpec::Chirp {
                        amplitude: *amplitude,
                        f0: *f0,
                        f1,
                        n: *n,
                        sample_period: *sample_period,
                    };
                    let r = ilc_server::reference::samples(&spec).map_err(Error::reference)?;
                    Ok((f1, *sample_period, r.into()))
                })
                .collect::<Result<_, Error>>()?,
            ReferenceSource::Csv {
                path,
                sample_period,
            } => {
                let spec = ilc_server::reference::read_csv(path, *sample_period)
                    .map_err(Error::reference)?;
                let r = ilc_server::reference::samples(&spec).map_err(Error::reference)?;
                vec![(0.0, *sample_period, r.into())]
            }
        };
        Ok(references
            .into_iter()
            .flat_map(|(freq_hz, sample_period, reference)| {
                self.noise_std.iter().map(move |&noise_std| Setting {
                    freq_hz,
                    noise_std,
                    sample_period,
                    reference: reference.clone(),
                })
            })
            .collect())
    }
}
