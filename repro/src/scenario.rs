//! A study described in TOML: plant, reference, trial mode, noise levels, laws, stages.
//!
//! [`Scenario::paper`] is the paper's study; `scenarios/paper.toml` spells out the same.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use ilc_core::axis::StageParams;
use ilc_core::law::change::DetectorConfig;
use ilc_core::law::grammar::{self, Context, LawParams};
use ilc_core::plant::{PlantSpec, TrialMode};
use ilc_core::reference;
use ilc_proto::{LawSpec, Limits, ReferenceSpec, StageBounds, SweepEnd};
use serde::{Deserialize, Deserializer, Serialize};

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
    /// Limits every input meets: |u| ≤ u_max_rel·max|r|. None: no limits. In transient mode
    /// the table then shows e*, the least RMS error from rest within them.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub u_max_rel: Option<f64>,
    /// Standard deviations A of the output noise, one setting each.
    pub noise_std: Vec<f64>,
    /// Trial whose per-bin gains are plotted (the paper's Figure 5 uses 100).
    #[serde(default)]
    pub gains_at: Option<u64>,
    pub plant: PlantSpec,
    pub reference: ReferenceSource,
    /// M-RMS stages (eq. 20), 1-based inclusive trial ranges, written as an axis's (each
    /// optional, the paper's elsewhere).
    #[serde(default, deserialize_with = "axis_stages")]
    pub stages: StageBounds,
    /// Limits every input meets, as an axis's (`limits = { u_max = 10.0, ... }`, the axis
    /// grammar's type); none by default.
    #[serde(default)]
    pub limits: Limits,
    pub laws: Vec<LawEntry>,
    /// Detect plant changes from E_rms and restart the law on each (`[detector]`, its fields
    /// optional); off when absent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub detector: Option<DetectorConfig>,
    /// Plants that take over at given trials (`[[plant_change]]` with `at` and `plant`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub plant_change: Vec<PlantChange>,
    /// The axis's other tasks (`[[task]]` with `name` and `reference`, of the scenario's N);
    /// the scenario's own reference is task [`DEFAULT_TASK`], run from trial 1.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub task: Vec<TaskEntry>,
    /// From trial `at` the axis runs task `task` (`[[task_switch]]`), its law switched to it
    /// ([`ilc_core::law::Law::switch_task`]).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub task_switch: Vec<TaskSwitchEntry>,
    /// Tasks in turn (`[task_cycle]`), instead of `[[task_switch]]`: from trial 1, each of
    /// `tasks` for `every` trials, then the next, round and round. The first is
    /// [`DEFAULT_TASK`], which the law starts on.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub task_cycle: Option<TaskCycle>,
}

/// `stages` in the axis grammar (`ilc_core::axis`), so that a scenario's stages read as a
/// server's or `axis create`'s do.
fn axis_stages<'de, D: Deserializer<'de>>(d: D) -> Result<StageBounds, D::Error> {
    StageParams::deserialize(d).map(|stages| stages.bounds())
}

/// Tasks in turn, `every` trials each, from trial 1.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TaskCycle {
    pub tasks: Vec<String>,
    pub every: u64,
}

/// The name of the task the scenario's own reference is.
pub const DEFAULT_TASK: &str = "default";

/// Another task of the axis: a named reference.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TaskEntry {
    pub name: String,
    pub reference: ReferenceSpec,
}

/// From trial `at` on, the axis runs task `task`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TaskSwitchEntry {
    pub at: u64,
    pub task: String,
}

/// From trial `at` on, `plant` runs the trials.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlantChange {
    pub at: u64,
    pub plant: PlantSpec,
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
        #[serde(default)]
        sweep_end: SweepEnd,
    },
    /// Samples from a CSV file, one per row in the last column; a relative path is taken
    /// from the scenario file's folder. Its settings report freq_hz = 0.
    Csv { path: PathBuf, sample_period: f64 },
}

/// One law of the study, in the one law grammar (`ilc_core::law::grammar`); `name` (or
/// `preset`) names it in tables and files.
///
/// The study's own default: an `nliic` with neither `eps` nor `eps_noise_bins` gets
/// `eps_noise_bins` = [`NLIIC_EPS_NOISE_BINS`], since the paper gives no ε.
pub type LawEntry = LawParams;

/// The preset `name` as the paper's study runs it, or `None` for an unknown name.
pub fn preset_entry(name: &str) -> Option<LawEntry> {
    grammar::PRESETS.contains(&name).then(|| LawParams {
        name: Some(name.to_string()),
        eps_noise_bins: (name == "nliic").then_some(NLIIC_EPS_NOISE_BINS),
        ..LawParams::default()
    })
}

/// The spec of `entry` in a setting with noise level `noise_std` and `n` samples per trial.
pub fn law_spec(entry: &LawEntry, noise_std: f64, n: usize) -> Result<LawSpec, Error> {
    let mut params = entry.clone();
    let is_nliic = params.preset.as_deref().or(params.name.as_deref()) == Some("nliic");
    if is_nliic && params.eps.is_none() && params.eps_noise_bins.is_none() {
        params.eps_noise_bins = Some(NLIIC_EPS_NOISE_BINS);
    }
    let ctx = Context {
        n,
        noise_std: Some(noise_std),
    };
    grammar::resolve(&params, &ctx).map_err(|source| Error::BuildLaw {
        law: entry.law_name().unwrap_or_default().to_string(),
        source: Box::new(source),
    })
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
            u_max_rel: None,
            noise_std: PAPER_NOISE_STD.to_vec(),
            gains_at: Some(100),
            plant: PlantSpec::LinearMotor,
            reference: ReferenceSource::Chirp {
                amplitude: 1.0,
                f0: 0.0,
                f1: PAPER_F1_HZ.to_vec(),
                n: 2000,
                sample_period: 1e-3,
                sweep_end: SweepEnd::TrialEnd,
            },
            stages: StageBounds::default(),
            limits: Limits::default(),
            laws: PAPER_LAWS
                .iter()
                .map(|name| preset_entry(name).expect("paper laws are presets"))
                .collect(),
            detector: None,
            plant_change: Vec::new(),
            task: Vec::new(),
            task_switch: Vec::new(),
            task_cycle: None,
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
                .find(|l| l.law_name() == Some(name.as_str()))
                .cloned()
                .or_else(|| preset_entry(name))
                .ok_or_else(|| {
                    let own: Vec<&str> = self.law_names().collect();
                    Error::Scenario(format!(
                        "unknown law `{name}` (scenario: {}; presets: {})",
                        own.join(", "),
                        grammar::PRESETS.join(", ")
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

    /// The laws' names, in table order (each has one once [`Scenario::validate`] passed).
    pub fn law_names(&self) -> impl Iterator<Item = &str> {
        self.laws.iter().map(|l| l.law_name().unwrap_or_default())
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
            let Some(name) = law.law_name() else {
                return bad(format!("law {} has neither `name` nor `preset`", i + 1));
            };
            if self.laws[..i].iter().any(|l| l.law_name() == Some(name)) {
                return bad(format!("law `{name}` is listed twice"));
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
        if let Err(e) = ilc_core::Envelope::new(&self.limits) {
            return bad(format!("limits: {e}"));
        }
        if let ReferenceSource::Chirp { f1, .. } = &self.reference {
            if f1.is_empty() {
                return bad("the chirp lists no f1".into());
            }
        }
        self.plant.build()?;
        if self.u_max_rel.is_some() && (self.limits.u_min.is_some() || self.limits.u_max.is_some())
        {
            return bad("give `u_max_rel` or `limits.u_min`/`limits.u_max`, not both".into());
        }
        if let Some(rel) = self.u_max_rel {
            if !(rel.is_finite() && rel > 0.0) {
                return bad(format!("u_max_rel = {rel} must be finite and > 0"));
            }
        }
        if let Some(d) = &self.detector {
            ilc_core::law::change::validate(d)?;
        }
        let mut after = 1;
        for change in &self.plant_change {
            if change.at <= after || change.at > self.trials {
                return bad(format!(
                    "plant_change at = {} must be after trial {after} and at most trials ({})",
                    change.at, self.trials
                ));
            }
            after = change.at;
            change.plant.build()?;
        }
        self.validate_tasks()
    }

    /// Task names are unique and not [`DEFAULT_TASK`]; switches come after trial 1 in
    /// ascending order, within the run, to a task that exists.
    fn validate_tasks(&self) -> Result<(), Error> {
        let bad = |m: String| Err(Error::Scenario(m));
        for (i, t) in self.task.iter().enumerate() {
            if t.name.is_empty() || t.name == DEFAULT_TASK {
                return bad(format!(
                    "task {}: a task needs a name other than `{DEFAULT_TASK}` (the scenario's \
                     own reference)",
                    i + 1
                ));
            }
            if self.task[..i].iter().any(|o| o.name == t.name) {
                return bad(format!("task `{}` is listed twice", t.name));
            }
            reference::samples(&t.reference)
                .map_err(|e| Error::Scenario(format!("task `{}`: {e}", t.name)))?;
        }
        if let Some(cycle) = &self.task_cycle {
            if !self.task_switch.is_empty() {
                return bad("give `[[task_switch]]` or `[task_cycle]`, not both".into());
            }
            if cycle.every == 0 || cycle.tasks.first().map(String::as_str) != Some(DEFAULT_TASK) {
                return bad(format!(
                    "task_cycle needs `every` >= 1 and its tasks to start with `{DEFAULT_TASK}` \
                     (the scenario's own reference, which trial 1 runs)"
                ));
            }
            for name in &cycle.tasks {
                self.task_index(name)?;
            }
        }
        let mut after = 1;
        for s in &self.task_switch {
            if s.at <= after || s.at > self.trials {
                return bad(format!(
                    "task_switch at = {} must be after trial {after} and at most trials ({})",
                    s.at, self.trials
                ));
            }
            after = s.at;
            self.task_index(&s.task)?;
        }
        Ok(())
    }

    /// The index of task `name` in the run's tasks: 0 for [`DEFAULT_TASK`], then `[[task]]`
    /// in order.
    pub fn task_index(&self, name: &str) -> Result<usize, Error> {
        if name == DEFAULT_TASK {
            return Ok(0);
        }
        self.task
            .iter()
            .position(|t| t.name == name)
            .map(|i| i + 1)
            .ok_or_else(|| {
                let names: Vec<&str> = std::iter::once(DEFAULT_TASK)
                    .chain(self.task.iter().map(|t| t.name.as_str()))
                    .collect();
                Error::Scenario(format!(
                    "task_switch names unknown task `{name}` (tasks: {})",
                    names.join(", ")
                ))
            })
    }

    /// The run's task switches, `[[task_switch]]` or `[task_cycle]` spelt out: (first trial,
    /// task name), ascending.
    pub fn switches(&self) -> Vec<(u64, &str)> {
        match &self.task_cycle {
            None => self
                .task_switch
                .iter()
                .map(|s| (s.at, s.task.as_str()))
                .collect(),
            Some(cycle) => (1..)
                .map(|k| (k * cycle.every + 1, k as usize))
                .take_while(|(at, _)| *at <= self.trials)
                .map(|(at, k)| (at, cycle.tasks[k % cycle.tasks.len()].as_str()))
                .collect(),
        }
    }

    /// The names of the run's tasks, by index (see [`Scenario::task_index`]).
    pub fn task_names(&self) -> Vec<&str> {
        std::iter::once(DEFAULT_TASK)
            .chain(self.task.iter().map(|t| t.name.as_str()))
            .collect()
    }

    /// The limits of a setting with reference `r`: [`Scenario::limits`], with the amplitude
    /// bounds ±u_max_rel·max|r| when `u_max_rel` is given.
    pub fn limits(&self, r: &[f64]) -> Limits {
        let peak = r.iter().map(|v| v.abs()).fold(0.0, f64::max);
        match self.u_max_rel {
            Some(rel) => Limits {
                u_min: Some(-rel * peak),
                u_max: Some(rel * peak),
                ..self.limits
            },
            None => self.limits,
        }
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
                sweep_end,
            } => f1
                .iter()
                .map(|&f1| {
                    let spec = ReferenceSpec::Chirp {
                        amplitude: *amplitude,
                        f0: *f0,
                        f1,
                        n: *n,
                        sample_period: *sample_period,
                        sweep_end: *sweep_end,
                    };
                    let r = reference::samples(&spec).map_err(Error::reference)?;
                    Ok((f1, *sample_period, r.into()))
                })
                .collect::<Result<_, Error>>()?,
            ReferenceSource::Csv {
                path,
                sample_period,
            } => {
                let spec = reference::read_csv(path, *sample_period).map_err(Error::reference)?;
                let r = reference::samples(&spec).map_err(Error::reference)?;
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
