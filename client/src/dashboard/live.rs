//! The dashboard's side of Zenoh: one watch of every axis's progress and plants, status
//! surveys, and the updates pushed to every open page.
//!
//! The server is asked once per change, not once per browser: a trial moves the board from
//! its progress sample alone; an event or a new axis asks for that axis's status (at most
//! every [`DEBOUNCE`]); every [`RESURVEY`] one survey of all axes catches what no sample
//! tells (a new server, a handover, a removed axis). Pages read the board, and the axis page
//! the last trial's signals, fetched once per trial however many pages ask.

use std::collections::{BTreeSet, HashMap};
use std::sync::{Arc, Mutex, PoisonError};
use std::time::Duration;

use axum::body::Bytes;
use ilc_link::Link;
use ilc_proto::{Message, ResumeAxis};
use tokio::sync::{broadcast, Notify};

use super::board::{Board, Tile, Update};
use super::view::{self, AxisView};
use crate::format::now_ms;
use crate::watch::Watch;
use crate::{axis, history, signals, status, Error};

/// How long changes to one axis gather before its status is asked for.
pub const DEBOUNCE: Duration = Duration::from_millis(200);
/// How often every axis's status is asked for.
pub const RESURVEY: Duration = Duration::from_secs(5);
/// Updates an event stream may fall behind by before it is dropped (its page reconnects and
/// reloads): a slow browser costs its own stream, never the others or the board.
pub const BACKLOG: usize = 4096;

/// One update as pushed: its Server-Sent Events name and JSON, encoded once for every page.
#[derive(Debug)]
pub struct Pushed {
    pub name: &'static str,
    pub data: String,
}

/// What every page reads.
pub struct Live {
    link: Arc<Link>,
    board: Mutex<Board>,
    updates: broadcast::Sender<Arc<Pushed>>,
    dirty: Mutex<BTreeSet<String>>,
    wake: Notify,
    admin: bool,
    /// The last signals served per axis.
    signals: tokio::sync::Mutex<HashMap<String, Served>>,
}

/// One trial's signals as served: (run, iteration, JSON).
/// The run, trial and JSON of an axis's last signals; `Bytes` so each response shares them.
type Served = (u64, u64, Bytes);

impl Live {
    /// Subscribes, surveys every axis, and keeps the board from then on. `admin`: the hold
    /// and resume buttons were asked for; they are on only if access control lets this
    /// identity use `<ns>/admin`.
    pub async fn start(link: Arc<Link>, admin: bool) -> Result<Arc<Live>, Error> {
        let watch = crate::watch::subscribe(&link, None).await?;
        let admin = admin && may_administer(&link).await;
        let (updates, _) = broadcast::channel(BACKLOG);
        let live = Arc::new(Live {
            link,
            board: Mutex::default(),
            updates,
            dirty: Mutex::default(),
            wake: Notify::new(),
            admin,
            signals: tokio::sync::Mutex::default(),
        });
        live.refresh(None).await?;
        tokio::spawn(follow(live.clone(), watch));
        tokio::spawn(refresher(live.clone()));
        Ok(live)
    }

    pub fn namespace(&self) -> &str {
        self.link.keys().namespace()
    }

    pub fn admin(&self) -> bool {
        self.admin
    }

    /// A stream of every update from now on.
    pub fn subscribe(&self) -> broadcast::Receiver<Arc<Pushed>> {
        self.updates.subscribe()
    }

    fn board(&self) -> std::sync::MutexGuard<'_, Board> {
        // The board is plain data; a panic while it was held cannot leave it half-written in
        // a way a later survey does not mend.
        self.board.lock().unwrap_or_else(PoisonError::into_inner)
    }

    pub fn tiles(&self) -> Vec<Tile> {
        self.board().tiles()
    }

    pub fn contains(&self, id: &str) -> bool {
        self.board().contains(id)
    }

    fn publish(&self, updates: Vec<Update>) {
        for update in updates {
            let pushed = Pushed {
                name: update.name(),
                data: update.data(),
            };
            // No page open: nobody to tell.
            let _ = self.updates.send(Arc::new(pushed));
        }
    }

    /// Surveys one axis (`None`: every axis) into the board; an axis seen for the first time
    /// gets its sparkline from its history.
    async fn refresh(&self, axis: Option<&str>) -> Result<(), Error> {
        let rows = match status::survey(&self.link, axis).await {
            Ok(rows) => rows,
            // No server answers for it and no plant of it is online: it is gone.
            Err(Error::Input(_)) if axis.is_some() => Vec::new(),
            Err(e) => return Err(e),
        };
        let new: Vec<(String, u64)> = {
            let board = self.board();
            rows.iter()
                .filter(|r| !board.contains(&r.id))
                .filter_map(|r| Some((r.id.clone(), r.status.as_ref()?.iteration)))
                .collect()
        };
        let updates = self.board().survey(rows, axis);
        self.publish(updates);
        for (id, iteration) in new.into_iter().filter(|(_, i)| *i > 0) {
            let from = iteration
                .saturating_sub(super::board::SPARK as u64 - 1)
                .max(1);
            match history::fetch(&self.link, &id, from, Some(iteration)).await {
                Ok(records) => {
                    let e_rms: Vec<f64> = records.iter().map(|r| r.e_rms).collect();
                    let updates = self.board().history(&id, &e_rms);
                    self.publish(updates);
                }
                Err(e) => tracing::warn!(axis = %id, "no history for its sparkline: {e}"),
            }
        }
        Ok(())
    }

    /// The axis page's snapshot.
    pub async fn axis_view(&self, id: &str) -> Result<AxisView, Error> {
        let (tile, status, gain, events) = {
            let board = self.board();
            let tile = board
                .tile(id)
                .ok_or_else(|| Error::NoSuchAxis(id.to_string()))?;
            (
                tile,
                board.axis_status(id).cloned(),
                board.gain(id),
                board.feed(id),
            )
        };
        let Some(status) = status else {
            // No server answers for it: only what the board has.
            return Ok(AxisView {
                tile,
                n: 0,
                history: view::columns(&[]),
                floor: None,
                limits: Default::default(),
                gain,
                events,
                runs: Vec::new(),
            });
        };
        let records =
            history::fetch(&self.link, id, view::chart_from(status.iteration), None).await?;
        let runs = axis::runs(&self.link, id).await?;
        Ok(AxisView {
            tile,
            n: status.n,
            floor: view::floor(&records),
            gain: gain.or_else(|| records.last().and_then(|r| r.gain)),
            history: view::columns(&records),
            limits: status.limits,
            events,
            runs,
        })
    }

    /// The signals of the axis's last recorded trial, as JSON.
    pub async fn last_signals(&self, id: &str) -> Result<Bytes, Error> {
        let (run, iteration, limits) = {
            let board = self.board();
            if !board.contains(id) {
                return Err(Error::NoSuchAxis(id.to_string()));
            }
            let status = board
                .axis_status(id)
                .ok_or_else(|| Error::Input(format!("no server answers for axis {id}")))?;
            (status.run, status.iteration, status.limits)
        };
        if iteration == 0 {
            return Err(Error::NoSignals(format!(
                "axis {id} has no recorded trial yet"
            )));
        }
        // One fetch at a time: pages asking together for the same trial share it.
        let mut cache = self.signals.lock().await;
        if let Some((r, i, json)) = cache.get(id) {
            if (*r, *i) == (run, iteration) {
                return Ok(json.clone());
            }
        }
        let s = signals::fetch_signals(&self.link, id, None, iteration)
            .await
            .map_err(|e| match e {
                Error::Link(ilc_link::Error::Refused { message, .. }) => Error::NoSignals(message),
                other => other,
            })?;
        let json = Bytes::from(
            serde_json::to_vec(&view::signals(s, limits)).expect("signals serialise to JSON"),
        );
        cache.insert(id.to_string(), (run, iteration, json.clone()));
        Ok(json)
    }

    /// Holds (or resumes) an axis, and shows it at once.
    pub async fn hold(&self, id: &str, resume: bool) -> Result<Tile, Error> {
        if !self.admin {
            return Err(Error::AdminOff);
        }
        if !self.contains(id) {
            return Err(Error::NoSuchAxis(id.to_string()));
        }
        let status = if resume {
            axis::resume(&self.link, id).await?
        } else {
            axis::hold(&self.link, id).await?
        };
        let updates = self.board().status(status);
        self.publish(updates);
        self.board()
            .tile(id)
            .ok_or_else(|| Error::NoSuchAxis(id.to_string()))
    }
}

/// Whether access control lets this identity use `<ns>/admin`: a resume of an axis id that
/// cannot exist (the empty one) is refused by the server, or denied before it gets there.
async fn may_administer(link: &Link) -> bool {
    let probe = Message::from(ResumeAxis {
        axis: String::new(),
    });
    match link.request(&link.keys().admin(), &probe).await {
        Err(ilc_link::Error::Denied { key, .. }) => {
            tracing::warn!(
                "--allow-admin: access control denies this identity {key}; the hold and \
                 resume buttons stay off"
            );
            false
        }
        _ => true,
    }
}

/// Moves the board with every sample the watch sees, until the session closes.
async fn follow(live: Arc<Live>, mut watch: Watch) {
    while let Some(seen) = watch.next_seen().await {
        let (updates, refresh) = live.board().seen(seen, now_ms());
        live.publish(updates);
        if let Some(axis) = refresh {
            live.dirty
                .lock()
                .unwrap_or_else(PoisonError::into_inner)
                .insert(axis);
            live.wake.notify_one();
        }
    }
    tracing::warn!("the watch of every axis ended: the dashboard no longer updates");
}

/// Surveys the axes changes named, and every axis every [`RESURVEY`].
async fn refresher(live: Arc<Live>) {
    let mut every = tokio::time::interval(RESURVEY);
    every.tick().await;
    loop {
        let asked: Vec<Option<String>> = tokio::select! {
            _ = live.wake.notified() => {
                tokio::time::sleep(DEBOUNCE).await;
                std::mem::take(&mut *live.dirty.lock().unwrap_or_else(PoisonError::into_inner))
                    .into_iter()
                    .map(Some)
                    .collect()
            }
            _ = every.tick() => vec![None],
        };
        for axis in asked {
            if let Err(e) = live.refresh(axis.as_deref()).await {
                tracing::warn!(axis = axis.as_deref().unwrap_or("*"), "survey failed: {e}");
            }
        }
    }
}
