//! The running axes by id, and the operations that add to them.

use std::collections::HashMap;
use std::sync::{Mutex, RwLock};

use ilc_proto::{AxisConfig, AxisStatus, HistoryRequest, TrialRecord};
use tokio::task::JoinHandle;

use crate::axis::Axis;
use crate::axis_task::{AxisHandle, Shared};
use crate::store::Write;
use crate::Error;

pub struct Registry {
    axes: RwLock<HashMap<String, AxisHandle>>,
    tasks: Mutex<Vec<JoinHandle<()>>>,
    /// Serialises axis creation so two creates of one id cannot both succeed.
    admin: tokio::sync::Mutex<()>,
    pub shared: Shared,
}

impl Registry {
    pub fn new(shared: Shared) -> Registry {
        Registry {
            axes: RwLock::default(),
            tasks: Mutex::default(),
            admin: tokio::sync::Mutex::new(()),
            shared,
        }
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

    /// Creates, stores and starts a new axis.
    pub async fn create(&self, config: AxisConfig) -> Result<AxisStatus, Error> {
        let _admin = self.admin.lock().await;
        if self.get(&config.id).is_ok() {
            return Err(Error::AxisExists(config.id));
        }
        let axis = tokio::task::spawn_blocking(move || Axis::create(config))
            .await
            .map_err(|e| Error::Storage(format!("axis creation panicked: {e}")))??;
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
        Ok(status)
    }

    pub async fn history(&self, request: HistoryRequest) -> Result<Vec<TrialRecord>, Error> {
        self.get(&request.axis)?;
        let store = self.shared.store.clone();
        tokio::task::spawn_blocking(move || store.history(&request.axis, request.from, request.to))
            .await
            .map_err(|e| Error::Storage(format!("history read panicked: {e}")))?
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
