//! The study: every setting × law × seed, run in parallel.
//!
//! Noise is common across laws: within a setting and seed index every law sees the same noise
//! realisation (common random numbers), so law differences are not noise luck. Each setting
//! and seed index has its own seed, derived from the setting's values rather than its position,
//! so a scenario with fewer settings reproduces the same runs as the full study.

use ilc_core::law;
use ilc_core::law::TaskStart;
use ilc_core::metrics::{across_seeds, stage_mean, Mrms, Spread};
use ilc_core::plant::{OutputNoise, SimulatedPlant, TrialMode};
use ilc_core::{run_changing, run_tasks, Run, RunOptions, TaskSwitch, Tasks};
use ilc_proto::LawSpec;
use rayon::prelude::*;

use crate::optimum;
use crate::scenario::{law_spec, Scenario, Setting};
use crate::Error;

/// One run of the study.
#[derive(Debug, Clone, PartialEq)]
pub struct SeedRun {
    pub setting: usize,
    pub law: usize,
    pub seed_index: u32,
    /// The noise seed the plant used: `OutputNoise::new(A, noise_seed)` replays the run.
    pub noise_seed: u64,
    pub run: Run,
    /// With task switches: which task each trial ran, and the fresh runs to compare with.
    pub tasks: Option<TaskRecord>,
}

impl SeedRun {
    /// E_rms of the trials that ran task `task`, in order; `None` without task switches.
    pub fn task_e_rms(&self, task: usize) -> Option<Vec<f64>> {
        let rec = self.tasks.as_ref()?;
        Some(
            self.run
                .e_rms
                .iter()
                .zip(&rec.task)
                .filter(|(_, t)| **t == task)
                .map(|(e, _)| *e)
                .collect(),
        )
    }
}

/// What a run with task switches records besides its [`Run`].
#[derive(Debug, Clone, PartialEq)]
pub struct TaskRecord {
    /// The task of trial i at index i − 1 (see [`Scenario::task_index`]).
    pub task: Vec<usize>,
    /// Per switch: its first trial and how the law started it.
    pub starts: Vec<(u64, TaskStart)>,
    /// Per task index: a fresh axis (a new law, u_1 = r) running that task alone for as
    /// many trials as it had in the run, on the same noise seed; `None` for a task the run
    /// never reached, and for the default task unless the run comes back to it.
    pub fresh: Vec<Option<Run>>,
}

/// A finished study.
#[derive(Debug, Clone)]
pub struct Study {
    pub scenario: Scenario,
    pub settings: Vec<Setting>,
    /// Law names in scenario order.
    pub laws: Vec<String>,
    /// Setting-major, then law, then seed index.
    pub runs: Vec<SeedRun>,
    /// e* per setting (transient mode with limits only): see [`crate::optimum`].
    pub e_star: Vec<Option<f64>>,
    /// e* per setting and task index, within the setting's limits (transient mode with
    /// limits only; index 0 is the setting's own).
    pub task_e_star: Vec<Vec<Option<f64>>>,
}

/// One task of one run, on its own trials (its k-th trial is its trial k).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TaskFigures {
    /// E_rms of the task's first trial.
    pub first: f64,
    /// Mean E_rms over the task's trials of stage E1, cut at the trials it had.
    pub e1: f64,
    /// Mean E_rms over the task's trials of stage E3, cut at the trials it had; NaN when it
    /// had fewer than the stage's first trial.
    pub e3: f64,
}

impl TaskFigures {
    /// The figures of an E_rms sequence (one task's trials, in order); `None` if empty.
    pub fn of(e_rms: &[f64], stages: &ilc_proto::StageBounds) -> Option<Self> {
        let first = *e_rms.first()?;
        let had = e_rms.len() as u64;
        let mean = |(from, to): (u64, u64)| {
            if from > had {
                f64::NAN
            } else {
                stage_mean(e_rms, (from, to.min(had)))
            }
        };
        Some(TaskFigures {
            first,
            e1: mean(stages.e1),
            e3: mean(stages.e3),
        })
    }
}

/// The M-RMS of one setting × law: per seed and over seeds.
#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    pub setting: usize,
    pub freq_hz: f64,
    pub noise_std: f64,
    pub law: String,
    pub per_seed: Vec<Mrms>,
    pub spread: Spread,
    /// e* of the setting, where the study computed it.
    pub e_star: Option<f64>,
}

/// The noise seed of seed index `seed_index` in the setting (`freq_hz`, `noise_std`).
pub fn noise_seed(base_seed: u64, seed_index: u32, freq_hz: f64, noise_std: f64) -> u64 {
    [
        u64::from(seed_index),
        freq_hz.to_bits(),
        noise_std.to_bits(),
    ]
    .iter()
    .fold(splitmix64(base_seed), |h, v| splitmix64(h ^ v))
}

/// SplitMix64's finaliser: a cheap bijective mix so nearby inputs give unrelated seeds.
fn splitmix64(x: u64) -> u64 {
    let mut z = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Runs `scenario` on all cores. `progress` is called with the trial count of each finished run.
pub fn run_study(scenario: &Scenario, progress: &(dyn Fn(u64) + Sync)) -> Result<Study, Error> {
    scenario.validate()?;
    let settings = scenario.settings()?;
    let plant = scenario.plant.build()?;
    let changes = scenario
        .plant_change
        .iter()
        .map(|c| Ok((c.at, c.plant.build()?)))
        .collect::<Result<Vec<_>, Error>>()?;
    // Specs depend on the setting (NLIIC's ε follows A); build each law once up front so a
    // law that cannot run fails before any work is done.
    let specs: Vec<Vec<LawSpec>> = settings
        .iter()
        .map(|s| {
            scenario
                .laws
                .iter()
                .map(|entry| {
                    let spec = law_spec(entry, s.noise_std, s.reference.len())?;
                    build(&spec, &s.reference)?;
                    Ok(spec)
                })
                .collect::<Result<_, Error>>()
        })
        .collect::<Result<_, Error>>()?;
    let task_refs = task_references(scenario, &settings)?;
    let switches = scenario
        .switches()
        .into_iter()
        .map(|(at, task)| {
            Ok(TaskSwitch {
                at,
                task: scenario.task_index(task)?,
            })
        })
        .collect::<Result<Vec<_>, Error>>()?;
    let jobs: Vec<(usize, usize, u32)> = (0..settings.len())
        .flat_map(|s| {
            (0..scenario.laws.len()).flat_map(move |l| (0..scenario.seeds).map(move |k| (s, l, k)))
        })
        .collect();
    let runs = jobs
        .par_iter()
        .map(|&(s, l, seed_index)| {
            let setting = &settings[s];
            let seed = noise_seed(
                scenario.base_seed,
                seed_index,
                setting.freq_hz,
                setting.noise_std,
            );
            let sim = SimulatedPlant::new(
                plant.clone(),
                scenario.mode,
                OutputNoise::new(setting.noise_std, seed),
                setting.reference.len(),
            )?;
            let mut law = build(&specs[s][l], &setting.reference)?;
            let options = RunOptions {
                gains_at: scenario.gains_at,
                limits: scenario.limits(&setting.reference),
                detector: scenario.detector,
            };
            let changed = changes
                .iter()
                .map(|(at, g)| {
                    let noise = OutputNoise::new(setting.noise_std, seed);
                    let n = setting.reference.len();
                    Ok((
                        *at,
                        SimulatedPlant::new(g.clone(), scenario.mode, noise, n)?,
                    ))
                })
                .collect::<Result<Vec<_>, Error>>()?;
            let (run, tasks) = if switches.is_empty() {
                let run = run_changing(
                    law.as_mut(),
                    &sim,
                    &changed,
                    &setting.reference,
                    scenario.trials,
                    options,
                )
                .map_err(|e| in_setting(e.into(), setting))?;
                (run, None)
            } else {
                let references: Vec<&[f64]> = std::iter::once(&*setting.reference)
                    .chain(task_refs.iter().map(|r| &**r))
                    .collect();
                let tasks = Tasks {
                    references: &references,
                    switches: &switches,
                };
                let out = run_tasks(
                    law.as_mut(),
                    &sim,
                    &changed,
                    tasks,
                    scenario.trials,
                    options,
                )
                .map_err(|e| in_setting(e.into(), setting))?;
                let fresh = (0..references.len())
                    .map(|task| {
                        let trials = out.task.iter().filter(|t| **t == task).count() as u64;
                        // The default task's trials before any switch are a fresh axis's.
                        let returns = switches.iter().any(|s| s.task == task);
                        if (task == 0 && !returns) || trials == 0 {
                            return Ok(None);
                        }
                        let mut law = build(&specs[s][l], references[task])?;
                        let run = run_changing(
                            law.as_mut(),
                            &sim,
                            &changed,
                            references[task],
                            trials,
                            options,
                        )
                        .map_err(|e| in_setting(e.into(), setting))?;
                        Ok(Some(run))
                    })
                    .collect::<Result<Vec<_>, Error>>()?;
                let record = TaskRecord {
                    task: out.task,
                    starts: out.starts,
                    fresh,
                };
                (out.run, Some(record))
            };
            progress(scenario.trials);
            Ok(SeedRun {
                setting: s,
                law: l,
                seed_index,
                noise_seed: seed,
                run,
                tasks,
            })
        })
        .collect::<Result<Vec<_>, Error>>()?;
    let task_e_star = floors(scenario, &plant, &settings, &task_refs);
    let e_star = task_e_star.iter().map(|floors| floors[0]).collect();
    Ok(Study {
        scenario: scenario.clone(),
        settings,
        laws: scenario.law_names().map(str::to_string).collect(),
        runs,
        e_star,
        task_e_star,
    })
}

/// The samples of every `[[task]]`, each of the settings' length.
fn task_references(scenario: &Scenario, settings: &[Setting]) -> Result<Vec<Vec<f64>>, Error> {
    let n = settings.first().map_or(0, |s| s.reference.len());
    scenario
        .task
        .iter()
        .map(|t| {
            let r = ilc_core::reference::samples(&t.reference).map_err(Error::reference)?;
            if r.len() != n {
                return Err(Error::Scenario(format!(
                    "task `{}` has {} samples, the scenario's reference {n}: all tasks of an \
                     axis share N",
                    t.name,
                    r.len()
                )));
            }
            Ok(r)
        })
        .collect()
}

/// e* of each setting and task index (transient mode with limits only): index 0 is the
/// setting's own reference, then each `[[task]]` under the same limits, which are the
/// axis's, set by its own reference, whatever task it runs. One computation per reference.
fn floors(
    scenario: &Scenario,
    plant: &ilc_core::plant::TransferFunction,
    settings: &[Setting],
    task_refs: &[Vec<f64>],
) -> Vec<Vec<Option<f64>>> {
    if scenario.mode != TrialMode::Transient || scenario.u_max_rel.is_none() {
        return vec![vec![None; task_refs.len() + 1]; settings.len()];
    }
    let mut refs: Vec<&Setting> = Vec::new();
    for s in settings {
        if !refs.iter().any(|r| r.reference == s.reference) {
            refs.push(s);
        }
    }
    let values: Vec<Vec<Option<f64>>> = refs
        .par_iter()
        .map(|s| {
            let limits = scenario.limits(&s.reference);
            let (lo, hi) = (limits.u_min.unwrap_or(-1e9), limits.u_max.unwrap_or(1e9));
            std::iter::once(&*s.reference)
                .chain(task_refs.iter().map(Vec::as_slice))
                .map(|r| Some(optimum::floor_from_rest(plant, r, lo, hi, optimum::ITERATIONS).0))
                .collect()
        })
        .collect();
    settings
        .iter()
        .map(|s| {
            let i = refs
                .iter()
                .position(|r| r.reference == s.reference)
                .expect("every setting's reference is among refs");
            values[i].clone()
        })
        .collect()
}

fn build(spec: &LawSpec, reference: &[f64]) -> Result<Box<dyn law::Law>, Error> {
    law::build(spec, reference).map_err(|source| Error::BuildLaw {
        law: spec.name().to_string(),
        source: Box::new(source),
    })
}

/// Names the study point in a run's error: which setting did the law fail in?
fn in_setting(e: Error, setting: &Setting) -> Error {
    Error::InSetting {
        freq_hz: setting.freq_hz,
        noise_std: setting.noise_std,
        source: Box::new(e),
    }
}

impl Study {
    /// The runs of one setting × law, by seed index.
    pub fn seed_runs(&self, setting: usize, law: usize) -> &[SeedRun] {
        let k = self.scenario.seeds as usize;
        let start = (setting * self.laws.len() + law) * k;
        &self.runs[start..start + k]
    }

    /// M-RMS rows, setting-major then law.
    pub fn rows(&self) -> Vec<Row> {
        let stages = &self.scenario.stages;
        let mut rows = Vec::with_capacity(self.settings.len() * self.laws.len());
        for (s, setting) in self.settings.iter().enumerate() {
            for (l, law) in self.laws.iter().enumerate() {
                let per_seed: Vec<Mrms> = self
                    .seed_runs(s, l)
                    .iter()
                    .map(|r| r.run.mrms(stages))
                    .collect();
                rows.push(Row {
                    setting: s,
                    freq_hz: setting.freq_hz,
                    noise_std: setting.noise_std,
                    law: law.clone(),
                    spread: across_seeds(&per_seed),
                    per_seed,
                    e_star: self.e_star[s],
                });
            }
        }
        rows
    }

    /// E_rms per trial of one setting × law, averaged over seeds.
    pub fn mean_curve(&self, setting: usize, law: usize) -> Vec<f64> {
        let runs = self.seed_runs(setting, law);
        let mut mean = vec![0.0; self.scenario.trials as usize];
        for r in runs {
            for (m, v) in mean.iter_mut().zip(&r.run.e_rms) {
                *m += v;
            }
        }
        mean.iter_mut().for_each(|m| *m /= runs.len() as f64);
        mean
    }
}

/// Trials after `at` until a run's E_rms is back within `tolerance` (0.05: 5%) of its level
/// before: the mean over trials at − 50 … at − 1. Recovered at the first trial k ≥ at from
/// which the mean over k … k + 9 is within it; `None` if the run ends first.
pub fn trials_to_recover(e_rms: &[f64], at: u64, tolerance: f64) -> Option<u64> {
    let at = at as usize;
    let before = &e_rms[at.saturating_sub(51)..at - 1];
    let level = before.iter().sum::<f64>() / before.len() as f64;
    (at..=e_rms.len().saturating_sub(9)).find_map(|k| {
        let window = &e_rms[k - 1..k + 9];
        let mean = window.iter().sum::<f64>() / window.len() as f64;
        (mean <= (1.0 + tolerance) * level).then(|| (k - at) as u64)
    })
}

/// For each law, the number of settings in which its seed-mean E3 is the lowest (ties count
/// for none).
pub fn lowest_e3_counts(rows: &[Row]) -> Vec<(String, usize)> {
    let mut laws: Vec<(String, usize)> = Vec::new();
    for row in rows {
        if !laws.iter().any(|(n, _)| *n == row.law) {
            laws.push((row.law.clone(), 0));
        }
    }
    let mut settings: Vec<usize> = rows.iter().map(|r| r.setting).collect();
    settings.dedup();
    for s in settings {
        let of_setting: Vec<&Row> = rows.iter().filter(|r| r.setting == s).collect();
        let best = of_setting
            .iter()
            .map(|r| r.spread.mean.e3)
            .fold(f64::INFINITY, f64::min);
        let winners: Vec<&&Row> = of_setting
            .iter()
            .filter(|r| r.spread.mean.e3 == best)
            .collect();
        if let [winner] = winners.as_slice() {
            if let Some(entry) = laws.iter_mut().find(|(n, _)| *n == winner.law) {
                entry.1 += 1;
            }
        }
    }
    laws
}
