//! The running axes by id, and the operations that add to them.

use std::collections::HashMap;
use std::sync::{Arc, Mutex, RwLock};

use ilc_proto::{
    AxisConfig, AxisStatus, HistoryRequest, ReferenceSpec, RunSummary, Signals, SignalsRequest,
    TrialRecord,
};
use tokio::task::JoinHandle;

use crate::axis::Axis;
use crate::axis_task::{AxisHandle, Shared};
use crate::owners::{Claimed, Owners};
use crate::store::Write;
use crate::Error;

pub struct Registry {
    axes: RwLock<HashMap<String, AxisHandle>>,
    tasks: Mutex<Vec<JoinHandle<()>>>,
    /// Serialises axis creation so two creates of one id cannot both succeed.
    admin: tokio::sync::Mutex<()>,
    max_axes: usize,
    pub shared: Shared,
    pub owners: Arc<Owners>,
}

impl Registry {
    pub fn new(shared: Shared, max_axes: usize, owners: Arc<Owners>) -> Registry {
        Registry {
            axes: RwLock::default(),
            tasks: Mutex::default(),
            admin: tokio::sync::Mutex::new(()),
            max_axes,
            shared,
            owners,
        }
    }

    /// Whether this server leaves `axis` to another: it does not serve it, and another
    /// server serves it (or did), or this one is still claiming it (see [`Owners::defers`]).
    /// A query on such an axis gets no reply from here rather than `unknown-axis`.
    pub fn defers(&self, axis: &str) -> bool {
        self.get(axis).is_err() && self.owners.defers(axis)
    }

    /// Starts the task of an axis that is already stored.
    pub fn insert(&self, axis: Axis) {
        let id = axis.id().to_string();
        let (handle, task) = AxisHandle::spawn(axis, self.shared.clone());
        self.tasks
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .push(task);
        self.axes
            .write()
            .unwrap_or_else(|p| p.into_inner())
            .insert(id, handle);
    }

    pub fn get(&self, id: &str) -> Result<AxisHandle, Error> {
        self.axes
            .read()
            .unwrap_or_else(|p| p.into_inner())
            .get(id)
            .cloned()
            .ok_or_else(|| Error::UnknownAxis(id.to_string()))
    }

    /// Every axis, in id order.
    pub fn all(&self) -> Vec<(String, AxisHandle)> {
        let axes = self.axes.read().unwrap_or_else(|p| p.into_inner());
        let mut all: Vec<_> = axes.iter().map(|(k, v)| (k.clone(), v.clone())).collect();
        all.sort_by(|a, b| a.0.cmp(&b.0));
        all
    }

    /// Creates, claims (see [`crate::owners`]), stores and starts a new axis.
    pub async fn create(&self, config: AxisConfig) -> Result<AxisStatus, Error> {
        let _admin = self.admin.lock().await;
        if self.get(&config.id).is_ok() {
            return Err(Error::AxisExists(config.id));
        }
        let held = self.axes.read().unwrap_or_else(|p| p.into_inner()).len();
        if held >= self.max_axes {
            return Err(Error::TooManyAxes {
                axis: config.id,
                max: self.max_axes,
            });
        }
        let store = self.shared.store.clone();
        let axis = tokio::task::spawn_blocking(move || {
            Axis::create_in_run(config.clone(), next_run(&store, &config.id)?)
        })
        .await
        .map_err(|e| Error::Storage(format!("axis creation panicked: {e}")))??;
        let claim = self.owners.claim(&[axis.id().to_string()]).await?;
        let won = match claim.into_iter().next() {
            Some(Claimed::Won(won)) => won,
            Some(Claimed::Refused { axis, owner }) => {
                return Err(Error::OwnedElsewhere { axis, owner })
            }
            None => return Err(Error::Unexpected("a claim of one axis ended empty".into())),
        };
        let write = Write::Axis {
            id: axis.id().to_string(),
            stored: axis.stored()?,
        };
        self.shared.committer.commit(vec![write]).await?;
        tracing::info!(
            axis = axis.id(),
            law = axis.config().law.name(),
            "axis created"
        );
        let status = axis.status();
        self.insert(axis);
        self.owners.own(won).await?;
        Ok(status)
    }

    /// Takes axis `id` out of the server and its store, archiving the run in progress; its
    /// runs stay readable. Refused while its plant is online; nothing changes then, nor when
    /// the store refuses the change. Returns the axis's runs, all archived now.
    pub async fn remove(&self, id: &str) -> Result<Vec<RunSummary>, Error> {
        let _admin = self.admin.lock().await;
        let handle = self.get(id)?;
        if self.shared.presence.get(id).online {
            return Err(Error::AxisInUse(id.to_string()));
        }
        // Out of the map first, so nothing new is routed to it; back in if the store refuses.
        self.axes
            .write()
            .unwrap_or_else(|p| p.into_inner())
            .remove(id);
        if let Err(e) = handle.remove().await {
            self.axes
                .write()
                .unwrap_or_else(|p| p.into_inner())
                .insert(id.to_string(), handle);
            return Err(e);
        }
        self.owners.disown(id).await;
        self.archived_runs(id.to_string()).await
    }

    /// The archived runs of an axis as stored.
    async fn archived_runs(&self, axis: String) -> Result<Vec<RunSummary>, Error> {
        let store = self.shared.store.clone();
        tokio::task::spawn_blocking(move || store.runs(&axis))
            .await
            .map_err(|e| Error::Storage(format!("runs read panicked: {e}")))?
    }

    /// Trials of the run in progress, or of the archived run the request names.
    pub async fn history(&self, request: HistoryRequest) -> Result<Vec<TrialRecord>, Error> {
        let run = self.run_of(&request.axis, request.run).await?;
        let store = self.shared.store.clone();
        tokio::task::spawn_blocking(move || {
            store.history(&request.axis, run, request.from, request.to)
        })
        .await
        .map_err(|e| Error::Storage(format!("history read panicked: {e}")))?
    }

    /// Run `run` of `axis` (`None`: the run in progress), if the axis has it. A removed axis
    /// (one not served whose runs are stored) has its archived runs and none in progress.
    async fn run_of(&self, axis: &str, run: Option<u64>) -> Result<u64, Error> {
        let handle = match self.get(axis) {
            Ok(handle) => handle,
            Err(unknown) => {
                let last = self
                    .archived_runs(axis.to_string())
                    .await?
                    .last()
                    .map(|r| r.run);
                return match (last, run) {
                    (Some(current), Some(run)) if run == 0 || run > current => {
                        Err(Error::UnknownRun {
                            axis: axis.to_string(),
                            run,
                            current,
                        })
                    }
                    (Some(_), Some(run)) => Ok(run),
                    _ => Err(unknown),
                };
            }
        };
        let current = handle.run_summary().await?.run;
        let run = run.unwrap_or(current);
        if run == 0 || run > current {
            return Err(Error::UnknownRun {
                axis: axis.to_string(),
                run,
                current,
            });
        }
        Ok(run)
    }

    /// The stored signals of one trial, with the axis's reference (the same in every run: a
    /// reset keeps the configuration) and sample period.
    pub async fn signals(&self, request: SignalsRequest) -> Result<Signals, Error> {
        let SignalsRequest {
            axis,
            run,
            iteration,
        } = request;
        let run = self.run_of(&axis, run).await?;
        let no_signals = |why: &str| Error::NoSignals {
            axis: axis.clone(),
            run,
            iteration,
            why: why.to_string(),
        };
        if !self.shared.keep_signals {
            return Err(no_signals(
                "this server does not keep signals (keep_signals = false in its configuration)",
            ));
        }
        let config = self.get(&axis)?.config().await?;
        let store = self.shared.store.clone();
        let id = axis.clone();
        let (stored, recorded) = tokio::task::spawn_blocking(move || {
            let stored = store.signals(&id, run, iteration)?;
            let recorded = match stored {
                Some(_) => true,
                None => !store
                    .history(&id, run, iteration, Some(iteration))?
                    .is_empty(),
            };
            Ok::<_, Error>((stored, recorded))
        })
        .await
        .map_err(|e| Error::Storage(format!("signals read panicked: {e}")))??;
        let Some(stored) = stored else {
            return Err(no_signals(if recorded {
                "the trial was recorded without them (before this server kept signals, or \
                 while keep_signals was false)"
            } else {
                "no such trial was recorded"
            }));
        };
        Ok(Signals {
            axis,
            run,
            iteration,
            sample_period: match config.reference {
                ReferenceSpec::Chirp { sample_period, .. }
                | ReferenceSpec::Samples { sample_period, .. } => sample_period,
            },
            reference: ilc_core::reference::samples(&config.reference)?,
            u: stored.u,
            y: stored.y,
            drive: stored.drive,
        })
    }

    /// The archived runs of an axis, then the run in progress; a removed axis's archived
    /// runs alone.
    pub async fn runs(&self, axis: String) -> Result<Vec<RunSummary>, Error> {
        let current = match self.get(&axis) {
            Ok(handle) => Some(handle.run_summary().await?),
            Err(unknown) => {
                let runs = self.archived_runs(axis).await?;
                return if runs.is_empty() {
                    Err(unknown)
                } else {
                    Ok(runs)
                };
            }
        };
        let mut runs = self.archived_runs(axis).await?;
        runs.extend(current);
        Ok(runs)
    }

    /// Drops every handle and waits for the axis tasks to finish what they have queued.
    pub async fn close(&self) {
        self.axes.write().unwrap_or_else(|p| p.into_inner()).clear();
        let tasks = std::mem::take(&mut *self.tasks.lock().unwrap_or_else(|p| p.into_inner()));
        for task in tasks {
            let _ = task.await;
        }
    }
}

/// The run a new axis `id` starts in: 1, or the one after the last run a removed axis of that
/// id left in the store, so its trials are never overwritten.
pub fn next_run(store: &crate::store::Store, id: &str) -> Result<u64, Error> {
    Ok(store.runs(id)?.last().map_or(1, |r| r.run + 1))
}
