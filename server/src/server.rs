//! The running server: store, committer, axis tasks, presence, axis ownership and the Zenoh
//! front, started and stopped as one. Usable in-process (`Server::start` … `shutdown`) as
//! well as from the `ilc-server` binary.

use std::collections::{HashMap, HashSet};
use std::sync::Arc;
use std::time::Duration;

use ilc_link::{Exposure, Link, LinkConfig};
use ilc_proto::Keys;
use tokio::sync::watch;
use tokio::task::JoinHandle;

use crate::axis::Axis;
use crate::axis_task::Shared;
use crate::blocking::off_worker;
use crate::committer::Committer;
use crate::config::ServerConfig;
use crate::error::zenoh_err;
use crate::learning::LearningPool;
use crate::owners::{Claimed, Owners};
use crate::presence::Presence;
use crate::registry::Registry;
use crate::store::{Store, Write};
use crate::{front, Error};

pub struct Server {
    link: Link,
    registry: Arc<Registry>,
    owners: Arc<Owners>,
    stop: watch::Sender<bool>,
    front: Vec<JoinHandle<()>>,
    presence_task: JoinHandle<()>,
    disk_task: JoinHandle<()>,
    metrics: Option<crate::metrics::Endpoint>,
    committer_thread: std::thread::JoinHandle<()>,
    token: zenoh::liveliness::LivelinessToken,
}

impl Server {
    /// Opens the store and reads every stored axis, opens the Zenoh session and starts the
    /// front, then claims the stored and configured axes (see [`crate::owners`]): it resumes
    /// the stored ones it wins, keeps those whose stored state is damaged out of service (see
    /// [`crate::registry`]), creates the configured ones it wins that the store lacks, and
    /// leaves the others, each logged as an error naming the server that serves it (or
    /// served it, and has not released it). Its alive token follows its claims, so that no
    /// other server takes it for one that released its axes.
    pub async fn start(config: ServerConfig) -> Result<Server, Error> {
        let dir = config.state_dir.clone();
        let store = off_worker("opening the store", move || Store::open(&dir)).await?;
        let store = Arc::new(store);
        let store_path = store.path().to_path_buf();
        let disk: crate::disk::Shared =
            Arc::new(std::sync::Mutex::new(crate::disk::at_start(&store_path)));
        let loaded = load_axes(&store, &config).await?;
        let remembered = {
            let store = store.clone();
            off_worker("reading the owners", move || store.owners()).await?
        };
        let listener = match config.metrics_listen {
            Some(addr) => Some(crate::metrics::bind(addr).await?),
            None => None,
        };
        let counters = crate::metrics::Counters::default();
        let (committer, committer_thread) =
            Committer::start(store.clone(), config.durability, counters.clone());

        let link = Link::open(guarded(config.link.clone())).await?;
        let session = link.session().clone();
        let keys: Keys = link.keys().clone();
        let presence = Presence::default();
        let presence_task = presence.watch(&session, &keys).await?;
        wait_connected(&link).await;
        let owners = Owners::start(
            &session,
            &keys,
            &config.name,
            link.config().timeout,
            remembered,
            Some(committer.clone()),
        )
        .await?;
        let shared = Shared {
            committer,
            presence,
            session: session.clone(),
            keys: keys.clone(),
            store,
            server: config.name.clone(),
            keep_signals: config.keep_signals,
            retention: Arc::new(config.retention.clone()),
            learning: LearningPool::for_cores(),
            disk: disk.clone(),
            counters: counters.clone(),
            in_flight: Default::default(),
        };
        let registry = Arc::new(Registry::new(
            shared,
            config.max_axes,
            owners.clone(),
            config.configured(),
        ));
        // Queries on the axes being claimed get no reply until they are served.
        let (stop, stop_rx) = watch::channel(false);
        let metrics = match listener {
            Some(listener) => Some(crate::metrics::serve(
                listener,
                registry.clone(),
                counters,
                disk.clone(),
                stop_rx.clone(),
            )?),
            None => None,
        };
        let disk_task = tokio::spawn(crate::disk::monitor(store_path, disk, stop_rx.clone()));
        let front = front::start(&session, registry.clone(), stop_rx).await?;
        let axes = claim_axes(&registry, loaded).await?;
        // Declared after the claims and before the owner tokens replace them: a server seen
        // alive without a token for an axis has released it (see [`crate::owners`]).
        let token = session
            .liveliness()
            .declare_token(keys.server_token(&config.name))
            .await
            .map_err(|e| zenoh_err("declare the server token", e))?;
        if axes.len() > config.max_axes {
            // Stored axes are served whatever the setting: refusing them would lose them.
            tracing::warn!(
                stored = axes.len(),
                max_axes = config.max_axes,
                "the store holds more axes than max_axes: no axis can be created"
            );
        }
        let mut won = Vec::with_capacity(axes.len());
        for (axis, claim) in axes {
            match axis {
                Ok(axis) => registry.insert(axis),
                Err((id, e)) => registry.insert_out_of_service(&id, &e),
            }
            won.push(claim);
        }
        // Served first, then owned: a visible owner token means the axis is answered.
        for claim in won {
            owners.own(claim).await?;
        }
        tracing::info!(
            name = config.name,
            namespace = keys.namespace(),
            locators = ?link.locators(),
            axes = registry.all().len(),
            refused = owners.refused().len(),
            "ilc-server started"
        );
        Ok(Server {
            link,
            registry,
            owners,
            stop,
            front,
            presence_task,
            disk_task,
            metrics,
            committer_thread,
            token,
        })
    }

    /// Where the server listens, with real ports.
    pub fn locators(&self) -> Vec<String> {
        self.link.locators()
    }

    /// Where the metrics endpoint listens, with its real port; `None` when it is off.
    pub fn metrics_addr(&self) -> Option<std::net::SocketAddr> {
        self.metrics.as_ref().map(crate::metrics::Endpoint::addr)
    }

    /// The endpoints the server was told to connect to (its routers').
    pub fn connect_endpoints(&self) -> Vec<String> {
        self.link.config().connect.clone()
    }

    pub fn keys(&self) -> &Keys {
        self.link.keys()
    }

    /// The axes of this server's file or store that another server serves, each with that
    /// server's name, by axis id.
    pub fn refused(&self) -> Vec<(String, String)> {
        self.refusals()
            .into_iter()
            .map(|(a, o, _)| (a, o))
            .collect()
    }

    /// [`Server::refused`], each with whether its owner serves it now (`false`: it is
    /// remembered as serving it, and was not seen to release it; see [`crate::owners`]).
    pub fn refusals(&self) -> Vec<(String, String, bool)> {
        self.owners.refused()
    }

    /// The axes this server serves, by id.
    pub fn axes(&self) -> Vec<String> {
        self.registry.all().into_iter().map(|(id, _)| id).collect()
    }

    /// The axes this server owns but keeps out of service, by id.
    pub fn out_of_service(&self) -> Vec<String> {
        let serving = self.axes();
        let mut ids = self.registry.ids();
        ids.retain(|id| !serving.contains(id));
        ids
    }

    /// Stops taking queries, answers those in flight, finishes every pending commit,
    /// undeclares everything and closes the session.
    pub async fn shutdown(self) -> Result<(), Error> {
        self.owners.release().await;
        self.owners.stop();
        let _ = self.stop.send(true);
        for task in self.front {
            let _ = task.await;
        }
        let _ = self.disk_task.await;
        if let Some(metrics) = self.metrics {
            metrics.stopped().await;
        }
        self.registry.close().await;
        // The axis tasks are gone; dropping the last registry drops the last committer handle.
        drop(self.registry);
        let thread = self.committer_thread;
        off_worker("joining the committer thread", move || {
            thread
                .join()
                .map_err(|_| Error::Storage("the committer thread panicked".into()))
        })
        .await?;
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

/// An axis loaded for claiming: resumed or made, or the id of a stored one that cannot be
/// served, with why.
type LoadedAxis = Result<Axis, (String, Error)>;

/// The axes [`load_axes`] made: every stored and configured one, which of them the store
/// holds, and which stored ones the file's limits or guard changed (to be stored again).
struct Loaded {
    axes: Vec<LoadedAxis>,
    stored: HashSet<String>,
    changed: HashSet<String>,
}

/// Stored axes with the file's limits and guard applied (the operator's file wins over the
/// store at every start, each change logged old -> new), or why each cannot be served, and
/// the configured axes the store lacks, made but not stored yet: made before anything is
/// claimed, so that an axis that cannot be made stops the server before it touches the
/// network. A store that redb repaired has every record checked first, each damaged one
/// logged.
async fn load_axes(store: &Arc<Store>, config: &ServerConfig) -> Result<Loaded, Error> {
    let store = store.clone();
    let configured = config.configured();
    off_worker("loading axes", move || {
        if store.recovery().repaired {
            check_repaired(&store)?;
        }
        let mut axes = Vec::new();
        let mut stored = HashSet::new();
        let mut changed = HashSet::new();
        for (id, loaded) in store.each_axis()? {
            stored.insert(id.clone());
            let resume = |source| Error::Resume {
                axis: id.clone(),
                source: Box::new(source),
            };
            let mut axis = match loaded.and_then(|s| Axis::restore(&s)) {
                Ok(axis) => axis,
                Err(e) => {
                    axes.push(Err((id.clone(), resume(e))));
                    continue;
                }
            };
            if let Some((c, tasks)) = configured.iter().find(|(c, _)| c.id == id) {
                if apply_file_limits(&mut axis, c).map_err(resume)? {
                    changed.insert(id.clone());
                }
                if let Some(tasks) = tasks {
                    let added = tasks.add_missing(&mut axis).map_err(resume)?;
                    if added > 0 {
                        tracing::info!(axis = id, added, "the file's new tasks added");
                        changed.insert(id.clone());
                    }
                }
            }
            axes.push(Ok(axis));
        }
        for (c, tasks) in configured {
            if !stored.contains(&c.id) {
                let run = crate::registry::next_run(&store, &c.id)?;
                axes.push(Ok(crate::config::new_axis(c, tasks.as_ref(), run)?));
            }
        }
        Ok(Loaded {
            axes,
            stored,
            changed,
        })
    })
    .await
}

/// Gives a stored axis the limits and guard its `[[axis]]` table has, if they differ, and says
/// so; returns whether they did. The rest of the table applies only to a new run (a reset).
fn apply_file_limits(axis: &mut Axis, file: &ilc_proto::AxisConfig) -> Result<bool, Error> {
    let stored = axis.config().clone();
    let changed = (stored.limits, stored.guard) != (file.limits, file.guard);
    if changed {
        axis.set_limits(file.limits, file.guard)?;
        tracing::warn!(
            axis = axis.id(),
            "the file's limits and guard replace the stored ones: limits {:?} -> {:?}; guard \
             {:?} -> {:?}",
            stored.limits,
            file.limits,
            stored.guard,
            file.guard
        );
    }
    let rest_differs = ilc_proto::AxisConfig {
        limits: file.limits,
        guard: file.guard,
        ..stored
    } != *file;
    if rest_differs {
        tracing::warn!(
            axis = axis.id(),
            "configuration differs from the stored axis; continuing with the stored one but \
             for its limits and guard (reset the axis to apply the file's)"
        );
    }
    Ok(changed)
}

/// After redb repaired the store: every record of every table checked, the damaged ones
/// logged at ERROR (a damaged axis is then out of service, a damaged trial answered as an
/// error when read).
fn check_repaired(store: &Store) -> Result<(), Error> {
    let (checked, damaged) = store.verify()?;
    for e in &damaged {
        tracing::error!("after the repair: {e}");
    }
    let path = store.path().display();
    if damaged.is_empty() {
        tracing::warn!(%path, checked, "after the repair every stored record passed its checksum");
    } else {
        tracing::error!(
            %path,
            checked,
            damaged = damaged.len(),
            "after the repair some stored records fail their checksums (each logged above)"
        );
    }
    Ok(())
}

/// Claims the axes [`load_axes`] gave. Returns those won, each with its claim, the ones
/// the store lacked (or whose limits the file changed) stored now; refuses the others.
async fn claim_axes(
    registry: &Registry,
    loaded: Loaded,
) -> Result<Vec<(LoadedAxis, crate::owners::Won)>, Error> {
    let Loaded {
        axes,
        stored,
        changed,
    } = loaded;
    let id_of = |a: &LoadedAxis| match a {
        Ok(axis) => axis.id().to_string(),
        Err((id, _)) => id.clone(),
    };
    let ids: Vec<String> = axes.iter().map(id_of).collect();
    let mut axes: HashMap<String, LoadedAxis> = axes.into_iter().map(|a| (id_of(&a), a)).collect();
    let owners = &registry.owners;
    let mut out = Vec::new();
    // The axes new to the store go in one commit: one fsync, not one per axis (a file of
    // 1000 axes took longer than 30 s to start, committing them one by one).
    let mut writes = Vec::new();
    for claimed in owners.claim(&ids).await? {
        match claimed {
            Claimed::Refused {
                axis,
                owner,
                serving,
            } => owners.refuse(&axis, &owner, serving).await?,
            Claimed::Won(won) => {
                let axis = axes
                    .remove(&won.axis)
                    .expect("every claimed axis was loaded");
                if let Ok(axis) = &axis {
                    if stored.contains(axis.id()) {
                        tracing::info!(axis = axis.id(), "resumed from the store");
                    } else {
                        tracing::info!(axis = axis.id(), "created from the configuration");
                    }
                    if !stored.contains(axis.id()) || changed.contains(axis.id()) {
                        writes.push(Write::Axis {
                            id: axis.id().to_string(),
                            stored: axis.stored()?,
                        });
                    }
                }
                out.push((axis, won));
            }
        }
    }
    if !writes.is_empty() {
        registry.shared.committer.commit(writes).await?;
    }
    Ok(out)
}

/// A server is always checked for endpoints nobody authenticates on: a configuration built
/// by hand (not from a file) is refused there unless it says [`Exposure::Allowed`].
fn guarded(mut link: LinkConfig) -> LinkConfig {
    if link.exposure != Exposure::Allowed {
        link.exposure = Exposure::Refused {
            setting: crate::config::ALLOW_UNAUTHENTICATED,
        };
    }
    link
}

/// With endpoints to connect to, waits up to the link timeout for the first connection, so
/// that the claims see the servers behind it.
async fn wait_connected(link: &Link) {
    if link.config().connect.is_empty() {
        return;
    }
    let deadline = tokio::time::Instant::now() + link.config().timeout;
    loop {
        let info = link.session().info();
        if info.routers_zid().await.next().is_some() || info.peers_zid().await.next().is_some() {
            return;
        }
        if tokio::time::Instant::now() >= deadline {
            tracing::warn!(
                connect = ?link.config().connect,
                "no connection yet: claiming axes without seeing the servers behind these \
                 endpoints; another server may already serve them"
            );
            return;
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

#[cfg(test)]
mod tests {
    use std::path::Path;

    use ilc_core::Envelope;

    use super::*;

    fn file(limits: &str) -> ServerConfig {
        let text = format!(
            "state_dir = \"s\"\n[[axis]]\nid = \"x\"\nlaw = \"mfiic\"\n\
             reference = {{ kind = \"chirp\", amplitude = 3.0, f0 = 0.0, f1 = 10.0, n = 64, \
             sample_period = 0.001 }}\nlimits = {limits}\n"
        );
        ServerConfig::parse(&text, Path::new(".")).unwrap()
    }

    /// The issue's: limits tightened from ±3 to ±1 in the file, the stored axis still sent
    /// |u| = 3. The file's limits now apply at start, and the current input meets them.
    #[tokio::test]
    async fn the_files_limits_apply_to_a_stored_axis_at_every_start() {
        let dir = tempfile::tempdir().unwrap();
        let store = Arc::new(Store::open(dir.path()).unwrap());
        let wide = file("{ u_min = -3.0, u_max = 3.0 }");
        let axis = Axis::create(wide.axes[0].clone()).unwrap();
        assert!(axis.current().u.iter().any(|v| v.abs() > 2.0));
        let write = Write::Axis {
            id: "x".into(),
            stored: axis.stored().unwrap(),
        };
        store.commit(&[write], true).unwrap();

        let tight = file("{ u_min = -1.0, u_max = 1.0, max_change_rms = 0.1 }");
        let loaded = load_axes(&store, &tight).await.unwrap();
        assert!(loaded.stored.contains("x") && loaded.changed.contains("x"));
        let axis = loaded.axes[0].as_ref().unwrap();
        assert_eq!(axis.config().limits, tight.axes[0].limits);
        let envelope = Envelope::new(&tight.axes[0].limits).unwrap();
        assert_eq!(envelope.check(&axis.current().u, None), Ok(()));

        // Stored with them, the next start with the same file changes nothing.
        let write = Write::Axis {
            id: "x".into(),
            stored: axis.stored().unwrap(),
        };
        store.commit(&[write], true).unwrap();
        let same = load_axes(&store, &tight).await.unwrap();
        assert!(same.changed.is_empty());
        assert_eq!(same.axes[0].as_ref().unwrap().current(), axis.current());
    }

    /// An axis removed (its runs archived, its record gone) but still in the file is created
    /// again in the run after its last, so its old trials are not overwritten.
    #[tokio::test]
    async fn a_removed_axis_listed_in_the_file_comes_back_in_a_new_run() {
        let dir = tempfile::tempdir().unwrap();
        let store = Arc::new(Store::open(dir.path()).unwrap());
        let config = file("{ u_max = 5.0 }");
        let axis = Axis::create(config.axes[0].clone()).unwrap();
        let summary = ilc_proto::codec::encode_value(&axis.run_summary(Some(1))).unwrap();
        store
            .commit(
                &[Write::ArchiveRun {
                    axis: "x".into(),
                    run: 1,
                    summary,
                }],
                true,
            )
            .unwrap();
        let loaded = load_axes(&store, &config).await.unwrap();
        assert!(!loaded.stored.contains("x"));
        assert_eq!(
            loaded.axes[0].as_ref().unwrap().run(),
            2,
            "run 1's trials would be overwritten"
        );
    }
}
