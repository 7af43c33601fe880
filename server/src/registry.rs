//! The running axes by id, the axes out of service, and the operations that add to them or
//! hand them to another server.
//!
//! An axis is **out of service** when its stored state cannot be served: a record that fails
//! its checksum or does not decode, a law state that does not fit, a stored input that breaks
//! the limits. The server still claims and owns it, so no other server takes it with fresh
//! state, but it sends no input: every query on it is answered with `out-of-service` and the
//! reason naming the record, and the status of all axes lists it with the reason in place of
//! why it stopped. The other axes serve on.

use std::collections::{BTreeMap, HashMap};
use std::sync::{Arc, Mutex, RwLock};

use ilc_proto::{
    AxisConfig, AxisStatus, ClampTotals, Guard, HandoverAxis, HistoryRequest, Limits, RunSummary,
    Signals, SignalsRequest, StageMeans, TrialRecord,
};
use tokio::task::JoinHandle;

use crate::axis::Axis;
use crate::axis_task::{AxisHandle, Shared};
use crate::blocking::off_worker;
use crate::config::FileTasks;
use crate::owners::{Claimed, Owners};
use crate::store::Write;
use crate::Error;

pub struct Registry {
    axes: RwLock<HashMap<String, AxisHandle>>,
    /// Axes owned but out of service (module docs), with why.
    out_of_service: RwLock<BTreeMap<String, String>>,
    /// The axes of the server's file, for a handover of one the store lacks.
    configured: Vec<(AxisConfig, Option<FileTasks>)>,
    tasks: Mutex<Vec<JoinHandle<()>>>,
    /// Serialises axis creation so two creates of one id cannot both succeed.
    admin: tokio::sync::Mutex<()>,
    max_axes: usize,
    pub shared: Shared,
    pub owners: Arc<Owners>,
}

impl Registry {
    pub fn new(
        shared: Shared,
        max_axes: usize,
        owners: Arc<Owners>,
        configured: Vec<(AxisConfig, Option<FileTasks>)>,
    ) -> Registry {
        Registry {
            axes: RwLock::default(),
            out_of_service: RwLock::default(),
            configured,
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
        self.get(axis).is_err() && !self.is_out_of_service(axis) && self.owners.defers(axis)
    }

    fn is_out_of_service(&self, axis: &str) -> bool {
        read(&self.out_of_service).contains_key(axis)
    }

    /// Keeps `axis` out of service (module docs) for `reason`, logged at ERROR.
    pub fn insert_out_of_service(&self, axis: &str, reason: &Error) {
        let reason = crate::chain(reason);
        tracing::error!(
            axis,
            "axis {axis:?} is out of service: {reason}; it sends no input, and the other axes \
             serve on (restore the state store from a backup)"
        );
        write(&self.out_of_service).insert(axis.to_string(), reason);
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

    /// The handle of a served axis; an out-of-service one is refused with its reason.
    pub fn get(&self, id: &str) -> Result<AxisHandle, Error> {
        if let Some(reason) = read(&self.out_of_service).get(id) {
            return Err(Error::OutOfService {
                axis: id.to_string(),
                reason: reason.clone(),
            });
        }
        self.axes
            .read()
            .unwrap_or_else(|p| p.into_inner())
            .get(id)
            .cloned()
            .ok_or_else(|| Error::UnknownAxis(id.to_string()))
    }

    /// Every served axis, in id order.
    pub fn all(&self) -> Vec<(String, AxisHandle)> {
        let axes = self.axes.read().unwrap_or_else(|p| p.into_inner());
        let mut all: Vec<_> = axes.iter().map(|(k, v)| (k.clone(), v.clone())).collect();
        all.sort_by(|a, b| a.0.cmp(&b.0));
        all
    }

    /// Every axis this server owns, served or out of service, in id order.
    pub fn ids(&self) -> Vec<String> {
        let mut ids: Vec<String> = self.all().into_iter().map(|(id, _)| id).collect();
        ids.extend(read(&self.out_of_service).keys().cloned());
        ids.sort();
        ids
    }

    /// The status of an axis this server owns. Out of service, it says so and why in place
    /// of why it stopped, and nothing else (its record may not even decode).
    pub async fn status(&self, id: &str) -> Result<AxisStatus, Error> {
        let reason = read(&self.out_of_service).get(id).cloned();
        let Some(reason) = reason else {
            return self.get(id)?.status().await;
        };
        let seen = self.shared.presence.get(id);
        let disk = *self.shared.disk.lock().unwrap_or_else(|p| p.into_inner());
        Ok(AxisStatus {
            id: id.to_string(),
            law: "-".into(),
            n: 0,
            iteration: 0,
            trials_done: 0,
            last_e_rms: None,
            best_e_rms: None,
            last_e_rms_noise_free: None,
            stages: StageMeans::default(),
            plant_online: seen.online,
            last_seen_unix_ms: seen.last_seen_ms,
            stopped: Some(format!("OUT OF SERVICE: {reason}")),
            held: None,
            clamps: ClampTotals::default(),
            run: 0,
            limits: Limits::default(),
            guard: Guard::default(),
            conflicts: 0,
            server: self.shared.server.clone(),
            limited: None,
            units: None,
            input_units: None,
            store_bytes: disk.map(|d| d.file_bytes),
            disk_free_bytes: disk.map(|d| d.free_bytes),
            task: "-".into(),
            tasks: Default::default(),
        })
    }

    /// Creates, claims (see [`crate::owners`]), stores and starts a new axis; its first input
    /// is `initial_input` when given (see [`Axis::create_with_input`]), else the reference.
    pub async fn create(
        &self,
        config: AxisConfig,
        initial_input: Option<Vec<f64>>,
    ) -> Result<AxisStatus, Error> {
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
        let axis = off_worker("axis creation", move || {
            let run = next_run(&store, &config.id)?;
            match initial_input {
                Some(u) => Axis::create_with_input(config, run, u),
                None => Axis::create_in_run(config, run),
            }
        })
        .await?;
        let claim = self.owners.claim(&[axis.id().to_string()]).await?;
        let won = match claim.into_iter().next() {
            Some(Claimed::Won(won)) => won,
            Some(Claimed::Refused { axis, owner, .. }) => {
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
        off_worker("the runs read", move || store.runs(&axis)).await
    }

    /// Trials of the run in progress, or of the archived run the request names.
    pub async fn history(&self, request: HistoryRequest) -> Result<Vec<TrialRecord>, Error> {
        let run = self.run_of(&request.axis, request.run).await?;
        let store = self.shared.store.clone();
        off_worker("the history read", move || {
            store.history(&request.axis, run, request.from, request.to)
        })
        .await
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

    /// The stored signals of one trial, with the reference of the trial's task (the same in
    /// every run: a reset keeps the tasks) and the sample period.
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
        let handle = self.get(&axis)?;
        let store = self.shared.store.clone();
        let id = axis.clone();
        let (stored, record) = off_worker("the signals read", move || {
            let stored = store.signals(&id, run, iteration)?;
            let record = store.history(&id, run, iteration, Some(iteration))?;
            Ok((stored, record.first().copied()))
        })
        .await?;
        let recorded = record.is_some();
        let Some(stored) = stored else {
            return Err(no_signals(if recorded {
                "the trial was recorded without them (before this server kept signals, or \
                 while keep_signals was false)"
            } else {
                "no such trial was recorded"
            }));
        };
        let task = record.map_or(0, |r| r.task);
        let reference = handle.task_reference(task).await?.ok_or_else(|| {
            no_signals(&format!(
                "the trial's task (#{task}) was removed since, and its reference with it"
            ))
        })?;
        Ok(Signals {
            axis,
            run,
            iteration,
            // Every task of an axis has its T.
            sample_period: reference.sample_period(),
            reference: ilc_core::reference::samples(&reference)?,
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

    /// Hands `axis` over to server `to` (see [`crate::owners`]). On `to`: takes the axis, from
    /// the store or else the file, and returns its status. On any other server: stops serving
    /// it if it does, remembers `to` as its owner, and returns `None` (no reply).
    pub async fn handover(&self, request: HandoverAxis) -> Result<Option<AxisStatus>, Error> {
        let HandoverAxis { axis, to } = request;
        ilc_proto::validate_axis_id(&axis)?;
        ilc_proto::keys::validate_server_name(&to)?;
        let _admin = self.admin.lock().await;
        if to != self.owners.name() {
            let removed = write(&self.axes).remove(&axis).is_some()
                | write(&self.out_of_service).remove(&axis).is_some();
            let owned = self.owners.hand_over(&axis, &to).await;
            if removed || owned {
                tracing::warn!(
                    axis,
                    to,
                    "axis {axis:?} handed over to server {to:?}: this server no longer serves it"
                );
            }
            return Ok(None);
        }
        if self.get(&axis).is_ok() || self.is_out_of_service(&axis) {
            return self.status(&axis).await.map(Some);
        }
        if let Some(owner) = self.owners.take_over(&axis).await? {
            self.owners.refuse(&axis, &owner, true).await?;
            return Err(Error::OwnedElsewhere { axis, owner });
        }
        let store = self.shared.store.clone();
        let configured = self.configured.iter().find(|(c, _)| c.id == axis).cloned();
        let id = axis.clone();
        let loaded = off_worker("loading a handed-over axis", move || {
            match store.axis(&id) {
                Ok(Some(stored)) => Ok(Loaded::Stored(Axis::restore(&stored))),
                Err(e) => Ok(Loaded::Stored(Err(e))),
                Ok(None) => match configured {
                    Some((config, tasks)) => {
                        crate::config::new_axis(config, tasks.as_ref(), 1).map(Loaded::Created)
                    }
                    None => Err(Error::InvalidAxis(format!(
                        "cannot take axis {id:?}: this server has it neither in its store nor in \
                     its file"
                    ))),
                },
            }
        })
        .await?;
        let won = match self.owners.claim(std::slice::from_ref(&axis)).await?.pop() {
            Some(Claimed::Won(won)) => won,
            Some(Claimed::Refused {
                axis,
                owner,
                serving,
            }) => {
                self.owners.refuse(&axis, &owner, serving).await?;
                return Err(Error::OwnedElsewhere { axis, owner });
            }
            None => return Err(Error::Unexpected("a claim of one axis ended empty".into())),
        };
        match loaded {
            Loaded::Stored(Ok(axis)) => {
                tracing::info!(axis = axis.id(), "taken over, resumed from the store");
                self.insert(axis);
            }
            Loaded::Stored(Err(e)) => self.insert_out_of_service(&axis, &e),
            Loaded::Created(axis) => {
                let write = Write::Axis {
                    id: axis.id().to_string(),
                    stored: axis.stored()?,
                };
                self.shared.committer.commit(vec![write]).await?;
                tracing::info!(
                    axis = axis.id(),
                    "taken over, created from the configuration"
                );
                self.insert(axis);
            }
        }
        self.owners.own(won).await?;
        self.status(&axis).await.map(Some)
    }

    /// Drops every handle and waits for the axis tasks to finish what they have queued.
    pub async fn close(&self) {
        write(&self.axes).clear();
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

/// A handed-over axis as this server has it: stored (resumed, or why it is out of service),
/// or made from the file.
enum Loaded {
    Stored(Result<Axis, Error>),
    Created(Axis),
}

// Plain maps: a panic elsewhere cannot leave them inconsistent.
fn read<T>(lock: &RwLock<T>) -> std::sync::RwLockReadGuard<'_, T> {
    lock.read().unwrap_or_else(|p| p.into_inner())
}

fn write<T>(lock: &RwLock<T>) -> std::sync::RwLockWriteGuard<'_, T> {
    lock.write().unwrap_or_else(|p| p.into_inner())
}
