//! The running server: store, committer, axis tasks, presence and the Zenoh front, started
//! and stopped as one. Usable in-process (`Server::start` … `shutdown`) as well as from the
//! `ilc-server` binary.

use std::sync::Arc;

use ilc_link::Link;
use ilc_proto::Keys;
use tokio::sync::watch;
use tokio::task::JoinHandle;

use crate::axis::Axis;
use crate::axis_task::Shared;
use crate::committer::Committer;
use crate::config::ServerConfig;
use crate::presence::Presence;
use crate::registry::Registry;
use crate::store::{Store, Write};
use crate::{front, Error};

pub struct Server {
    link: Link,
    registry: Arc<Registry>,
    stop: watch::Sender<bool>,
    front: Vec<JoinHandle<()>>,
    presence_task: JoinHandle<()>,
    committer_thread: std::thread::JoinHandle<()>,
    token: zenoh::liveliness::LivelinessToken,
}

impl Server {
    /// Opens the store, resumes every stored axis, creates the configured axes the store does
    /// not have yet, then opens the Zenoh session and starts serving.
    pub async fn start(config: ServerConfig) -> Result<Server, Error> {
        let dir = config.state_dir.clone();
        let store = tokio::task::spawn_blocking(move || Store::open(&dir))
            .await
            .map_err(|e| Error::Storage(format!("opening the store panicked: {e}")))??;
        let store = Arc::new(store);
        let axes = load_axes(&store, &config).await?;
        let (committer, committer_thread) = Committer::start(store.clone(), config.durability);

        let link = Link::open(config.link.clone()).await?;
        let session = link.session().clone();
        let keys: Keys = link.keys().clone();
        let presence = Presence::default();
        let presence_task = presence.watch(&session, &keys).await?;
        let shared = Shared {
            committer,
            presence,
            session: session.clone(),
            keys: keys.clone(),
            store,
            server: session.zid().to_string(),
            keep_signals: config.keep_signals,
        };
        let registry = Arc::new(Registry::new(shared, config.max_axes));
        if axes.len() > config.max_axes {
            // Stored axes are served whatever the setting: refusing them would lose them.
            tracing::warn!(
                stored = axes.len(),
                max_axes = config.max_axes,
                "the store holds more axes than max_axes: no axis can be created"
            );
        }
        for axis in axes {
            registry.insert(axis);
        }
        let (stop, stop_rx) = watch::channel(false);
        let front = front::start(&session, registry.clone(), stop_rx).await?;
        let token = session
            .liveliness()
            .declare_token(keys.server_token(&registry.shared.server))
            .await
            .map_err(|e| zenoh_err("declare the server token", e))?;
        tracing::info!(
            namespace = keys.namespace(),
            locators = ?link.locators(),
            axes = registry.all().len(),
            "ilc-server started"
        );
        Ok(Server {
            link,
            registry,
            stop,
            front,
            presence_task,
            committer_thread,
            token,
        })
    }

    /// Where the server listens, with real ports.
    pub fn locators(&self) -> Vec<String> {
        self.link.locators()
    }

    pub fn keys(&self) -> &Keys {
        self.link.keys()
    }

    /// Stops taking queries, answers those in flight, finishes every pending commit,
    /// undeclares everything and closes the session.
    pub async fn shutdown(self) -> Result<(), Error> {
        let _ = self.stop.send(true);
        for task in self.front {
            let _ = task.await;
        }
        self.registry.close().await;
        // The axis tasks are gone; dropping the last registry drops the last committer handle.
        drop(self.registry);
        let thread = self.committer_thread;
        tokio::task::spawn_blocking(move || thread.join())
            .await
            .map_err(|e| Error::Storage(e.to_string()))?
            .map_err(|_| Error::Storage("the committer thread panicked".into()))?;
        self.presence_task.abort();
        self.token
            .undeclare()
            .await
            .map_err(|e| zenoh_err("undeclare the server token", e))?;
        self.link.close().await?;
        tracing::info!("ilc-server stopped");
        Ok(())
    }
}

/// Stored axes as they were; configured axes the store lacks are created and stored now.
async fn load_axes(store: &Arc<Store>, config: &ServerConfig) -> Result<Vec<Axis>, Error> {
    let store = store.clone();
    let configured = config.axes.clone();
    tokio::task::spawn_blocking(move || {
        let mut axes = Vec::new();
        for (id, stored) in store.axes()? {
            let axis = Axis::restore(&stored).map_err(|source| Error::Resume {
                axis: id.clone(),
                source: Box::new(source),
            })?;
            if let Some(c) = configured.iter().find(|c| c.id == id) {
                if c != axis.config() {
                    tracing::warn!(
                        axis = id,
                        "configuration differs from the stored axis; continuing with the stored \
                         one (reset the axis to apply the file's)"
                    );
                }
            }
            axes.push(axis);
            tracing::info!(axis = id, "resumed from the store");
        }
        let mut fresh = Vec::new();
        for c in configured {
            if !axes.iter().any(|a: &Axis| a.id() == c.id) {
                fresh.push(Axis::create(c)?);
            }
        }
        let writes = fresh
            .iter()
            .map(|a| {
                Ok(Write::Axis {
                    id: a.id().to_string(),
                    stored: a.stored()?,
                })
            })
            .collect::<Result<Vec<_>, Error>>()?;
        if !writes.is_empty() {
            store.commit(&writes, true)?;
        }
        axes.extend(fresh);
        Ok(axes)
    })
    .await
    .map_err(|e| Error::Storage(format!("loading axes panicked: {e}")))?
}

fn zenoh_err(what: &str, e: impl std::fmt::Display) -> Error {
    Error::Link(ilc_link::Error::Zenoh {
        what: what.into(),
        reason: e.to_string(),
    })
}
