//! The offline trial loop: one law against one simulated plant.
//!
//! Trial i = 1, 2, … drives the plant with u_i (u_1 = r), measures y_i, and hands (y_i, i) to the
//! law for u_{i+1} (like IterativeLearningControl2.jl's `ilc(prob, alg; iters, actual)`). The
//! networked server runs the same steps, so its E_rms sequence must equal this one bit for bit.
//!
//! With [`RunOptions::limits`] every input is first projected onto them (u_1 = P(r)), and the
//! law is told what was sent ([`Law::set_input`]) whenever the projection changed its proposal,
//! as the server does.
//!
//! With [`RunOptions::detector`] every trial's E_rms goes to a [`ChangeDetector`]; when it calls
//! a change the law is restarted ([`Law::restart`]) and the trial is recorded in
//! [`Run::restarts`]. [`run_changing`] switches to other plants at given trials, to study that.
//!
//! [`run_tasks`] switches between tasks, references of the same length, at given trials, as a
//! machine does between part programs: the law is switched ([`Law::switch_task`]) with the
//! task's own input when it has run before, and otherwise starts it from its model. A task's
//! first input is projected onto the limits like u_1 (no previous input: it is another
//! trajectory), and the input each task had reached is kept for when it comes back.

use ilc_proto::{ClampTotals, Limits, StageBounds};

use crate::envelope::Envelope;
use crate::law::change::{ChangeDetector, DetectorConfig};
use crate::law::{Law, TaskStart};
use crate::metrics::Mrms;
use crate::plant::SimulatedPlant;
use crate::samples::rms_error;

use crate::Error;

/// What one run records.
#[derive(Debug, Clone, PartialEq)]
pub struct Run {
    /// E_rms,i of the measured error r − y_i (noise included), i = 1…trials.
    pub e_rms: Vec<f64>,
    /// E_rms,i of the noise-free error r − G·u_i.
    pub e_rms_noise_free: Vec<f64>,
    /// ρ(k) per non-negative-frequency bin as applied at trial [`RunOptions::gains_at`].
    pub gains: Option<Vec<f64>>,
    /// How often the projection onto the limits changed an input.
    pub clamps: ClampTotals,
    /// Trials after whose step the detector called a change and the law was restarted.
    pub restarts: Vec<u64>,
}

impl Run {
    /// The run's M-RMS stage means (eq. 20).
    pub fn mrms(&self, stages: &StageBounds) -> Mrms {
        Mrms::of(&self.e_rms, &self.e_rms_noise_free, stages)
    }
}

/// Optional recording in [`run_with`].
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct RunOptions {
    /// Trial whose per-bin gains are kept in [`Run::gains`] (none if `None` or past the run).
    pub gains_at: Option<u64>,
    /// Limits every input meets; the default has none.
    pub limits: Limits,
    /// Detects plant changes and restarts the law on each; off by default, since a stationary
    /// plant can in principle raise a false alarm.
    pub detector: Option<DetectorConfig>,
}

/// Runs `trials` trials of `law` on `plant` tracking `reference`, starting from u_1 = r.
pub fn run(
    law: &mut dyn Law,
    plant: &SimulatedPlant,
    reference: &[f64],
    trials: u64,
) -> Result<Run, Error> {
    run_with(law, plant, reference, trials, RunOptions::default())
}

/// [`run`] with the per-bin gains of one trial recorded.
pub fn run_with(
    law: &mut dyn Law,
    plant: &SimulatedPlant,
    reference: &[f64],
    trials: u64,
    options: RunOptions,
) -> Result<Run, Error> {
    run_changing(law, plant, &[], reference, trials, options)
}

/// [`run_with`] on a plant that changes: from trial `at` of each `(at, plant)` in `changes`
/// (ascending) that plant runs the trials.
pub fn run_changing(
    law: &mut dyn Law,
    plant: &SimulatedPlant,
    changes: &[(u64, SimulatedPlant)],
    reference: &[f64],
    trials: u64,
    options: RunOptions,
) -> Result<Run, Error> {
    let tasks = Tasks {
        references: std::slice::from_ref(&reference),
        switches: &[],
    };
    run_tasks(law, plant, changes, tasks, trials, options).map(|t| t.run)
}

/// From trial `at` (> 1) the run tracks task `task`, an index into [`Tasks::references`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TaskSwitch {
    pub at: u64,
    pub task: usize,
}

/// The tasks of a run: task 0 runs from trial 1, then each switch (ascending `at`) in turn.
#[derive(Debug, Clone, Copy)]
pub struct Tasks<'a> {
    pub references: &'a [&'a [f64]],
    pub switches: &'a [TaskSwitch],
}

impl<'a> Tasks<'a> {
    /// The first task's reference, once every reference has the law's `n` samples and the
    /// switches come after trial 1 in ascending order, each to a task there is.
    fn check(&self, n: usize) -> Result<&'a [f64], Error> {
        let Some(first) = self.references.first() else {
            return Err(Error::InvalidReference(
                "a run needs at least one task".into(),
            ));
        };
        if let Some(r) = self.references.iter().find(|r| r.len() != n) {
            return Err(Error::LengthMismatch {
                reference: r.len(),
                law: n,
            });
        }
        let mut previous_at = 1;
        for s in self.switches {
            if s.at <= previous_at || s.task >= self.references.len() {
                return Err(Error::InvalidReference(format!(
                    "task switch at trial {} to task {}: switches must come after trial 1 in \
                     ascending order and name one of the {} tasks",
                    s.at,
                    s.task,
                    self.references.len()
                )));
            }
            previous_at = s.at;
        }
        Ok(first)
    }
}

/// What [`run_tasks`] records: the [`Run`] (each trial's E_rms against its own task's
/// reference), the task of every trial, and how the law began each switch.
#[derive(Debug, Clone, PartialEq)]
pub struct TaskRun {
    pub run: Run,
    /// The task of trial i at index i − 1.
    pub task: Vec<usize>,
    /// Per switch, in order: its first trial and how the law started it.
    pub starts: Vec<(u64, TaskStart)>,
}

/// [`run_changing`] over several tasks (see the module docs). `law` was built for task 0.
pub fn run_tasks(
    law: &mut dyn Law,
    plant: &SimulatedPlant,
    changes: &[(u64, SimulatedPlant)],
    tasks: Tasks<'_>,
    trials: u64,
    options: RunOptions,
) -> Result<TaskRun, Error> {
    if trials == 0 {
        return Err(Error::NoTrials);
    }
    let first = tasks.check(law.len())?;
    let mut reference: &[f64] = first;
    let mut current = 0;
    let mut saved: Vec<Option<Vec<f64>>> = vec![None; tasks.references.len()];
    let mut task_of = Vec::with_capacity(usize::try_from(trials).unwrap_or(usize::MAX));
    let mut starts = Vec::new();
    let capacity = usize::try_from(trials).unwrap_or(usize::MAX);
    let mut out = Run {
        e_rms: Vec::with_capacity(capacity),
        e_rms_noise_free: Vec::with_capacity(capacity),
        gains: None,
        clamps: ClampTotals::default(),
        restarts: Vec::new(),
    };
    let mut detector = options.detector.map(ChangeDetector::new).transpose()?;
    let mut envelope = Envelope::new(&options.limits)?;
    let mut u = reference.to_vec();
    if let Some(clamp) = envelope.project(&mut u, None)? {
        out.clamps.add(&clamp);
        law.set_input(&u)?;
    }
    let mut u_next = vec![0.0; u.len()];
    for trial in 1..=trials {
        if let Some(switch) = tasks.switches.iter().find(|s| s.at == trial) {
            if switch.task != current {
                saved[current] = Some(u.clone());
                reference = tasks.references[switch.task];
                let start = law.switch_task(reference, saved[switch.task].as_deref(), &mut u)?;
                // A task's first input has no previous one on its own trajectory.
                if let Some(clamp) = envelope.project(&mut u, None)? {
                    out.clamps.add(&clamp);
                    law.set_input(&u)?;
                }
                starts.push((trial, start));
                current = switch.task;
            }
        }
        task_of.push(current);
        let plant_now = changes
            .iter()
            .rev()
            .find(|(at, _)| *at <= trial)
            .map_or(plant, |(_, p)| p);
        let measured = plant_now.run(trial, &u)?;
        // The law computes E_rms from r − y itself (the figure the server reports); the
        // last trial's step is kept too so that the law ends in the same state as a server's.
        let info = law
            .step(&measured.y, trial, &mut u_next)
            .map_err(|source| Error::Trial {
                law: law.name().to_string(),
                trial,
                source: Box::new(source),
            })?;
        out.e_rms.push(info.e_rms);
        out.e_rms_noise_free
            .push(rms_error(reference, &measured.y_clean));
        if options.gains_at == Some(trial) {
            out.gains = law.bin_gains().map(<[f64]>::to_vec);
        }
        if let Some(d) = detector.as_mut() {
            if d.observe(info.e_rms, reference.len(), law.noise_std()) {
                law.restart();
                out.restarts.push(trial);
            }
        }
        if let Some(clamp) = envelope.project(&mut u_next, Some(&u))? {
            out.clamps.add(&clamp);
            law.set_input(&u_next)?;
        }
        std::mem::swap(&mut u, &mut u_next);
    }
    Ok(TaskRun {
        run: out,
        task: task_of,
        starts,
    })
}
