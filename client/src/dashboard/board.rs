//! What the dashboard knows of every axis, kept from status surveys and the watch
//! subscriptions, and the updates it pushes to browsers when that changes.
//!
//! Pure: no Zenoh and no HTTP, so every rule is tested on its own. A survey's rows are the
//! truth about an axis; progress and events between surveys move the same fields the next
//! survey would, so the page does not wait for it.

use std::collections::{BTreeMap, VecDeque};

use ilc_proto::{AxisEvent, AxisStatus, GainSummary, TrialOutcome};
use serde::Serialize;

use crate::format::outcome;
use crate::status::{self, Row};
use crate::watch::{event_line, plant_line, Seen};

/// E_rms values of the last trials a tile's sparkline shows.
pub const SPARK: usize = 60;
/// Events an axis page's feed keeps.
pub const FEED: usize = 200;

/// One axis of the overview.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Tile {
    pub id: String,
    pub law: String,
    /// The task the axis is on (`-` while no server answers for it).
    pub task: String,
    pub run: u64,
    pub trials: u64,
    pub last_e_rms: Option<f64>,
    pub best_e_rms: Option<f64>,
    /// E_rms of the last [`SPARK`] trials, oldest first.
    pub spark: Vec<f64>,
    pub plant_online: bool,
    /// Why the axis is held, while it is.
    pub held: Option<String>,
    pub stopped: Option<String>,
    pub conflicts: u64,
    pub servers: Vec<String>,
    pub refused_by: Vec<String>,
    pub duplicate: bool,
    pub server_offline: bool,
    /// The STATE column of `ilc-client status`.
    pub state: String,
    pub units: Option<String>,
    pub input_units: Option<String>,
}

/// One trial, as the page appends it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TrialPoint {
    pub axis: String,
    pub run: u64,
    pub iteration: u64,
    pub e_rms: f64,
    pub e_rms_clean: Option<f64>,
    pub best_e_rms: Option<f64>,
    pub outcome: &'static str,
    pub gain: Option<GainSummary>,
}

/// One line of an axis's event feed.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FeedEntry {
    pub axis: String,
    /// `held`, `resumed`, `reset`, `plant-changed`, `conflict`, `online` or `offline`.
    pub kind: &'static str,
    /// The `ilc-client watch` line of it.
    pub text: String,
    pub unix_ms: u64,
}

/// A change pushed to every browser.
#[derive(Debug, Clone, PartialEq)]
pub enum Update {
    Tile(Tile),
    Trial(TrialPoint),
    Feed(FeedEntry),
    /// The axis is no longer on the namespace.
    Gone(String),
}

impl Update {
    /// The Server-Sent Events name.
    pub fn name(&self) -> &'static str {
        match self {
            Update::Tile(_) => "tile",
            Update::Trial(_) => "trial",
            Update::Feed(_) => "feed",
            Update::Gone(_) => "gone",
        }
    }

    /// The event's data: one line of JSON.
    pub fn data(&self) -> String {
        let json = match self {
            Update::Tile(t) => serde_json::to_string(t),
            Update::Trial(p) => serde_json::to_string(p),
            Update::Feed(f) => serde_json::to_string(f),
            Update::Gone(axis) => serde_json::to_string(&serde_json::json!({ "axis": axis })),
        };
        json.expect("dashboard updates serialise to JSON")
    }
}

struct Entry {
    row: Row,
    spark: VecDeque<f64>,
    gain: Option<GainSummary>,
    feed: VecDeque<FeedEntry>,
}

/// Every axis the dashboard shows, by id.
#[derive(Default)]
pub struct Board {
    axes: BTreeMap<String, Entry>,
}

impl Board {
    /// Takes a survey's rows (the first of duplicates: each row says how many answered).
    /// `asked` is the axis surveyed, `None` for every axis: an axis the survey asked about
    /// and has no row for is gone.
    pub fn survey(&mut self, rows: Vec<Row>, asked: Option<&str>) -> Vec<Update> {
        let mut updates = Vec::new();
        let mut seen = std::collections::BTreeSet::new();
        for row in rows {
            if !seen.insert(row.id.clone()) {
                continue;
            }
            let id = row.id.clone();
            let before = self.tile(&id);
            let entry = self.axes.entry(id.clone()).or_insert_with(|| Entry {
                row: row.clone(),
                spark: VecDeque::new(),
                gain: None,
                feed: VecDeque::new(),
            });
            if entry.row.status.as_ref().map(|s| s.run) != row.status.as_ref().map(|s| s.run) {
                entry.spark.clear();
            }
            entry.row = row;
            let after = tile(entry);
            if before.as_ref() != Some(&after) {
                updates.push(Update::Tile(after));
            }
        }
        let gone: Vec<String> = match asked {
            None => self
                .axes
                .keys()
                .filter(|id| !seen.contains(*id))
                .cloned()
                .collect(),
            Some(id) if !seen.contains(id) && self.axes.contains_key(id) => vec![id.to_string()],
            Some(_) => Vec::new(),
        };
        for id in gone {
            self.axes.remove(&id);
            updates.push(Update::Gone(id));
        }
        updates
    }

    /// Takes a status a hold or resume replied with.
    pub fn status(&mut self, status: AxisStatus) -> Vec<Update> {
        let Some(entry) = self.axes.get_mut(&status.id) else {
            return Vec::new();
        };
        entry.row.status = Some(status);
        vec![Update::Tile(tile(entry))]
    }

    /// Fills an axis's sparkline from its history (oldest first), unless trials came since.
    pub fn history(&mut self, axis: &str, e_rms: &[f64]) -> Vec<Update> {
        let Some(entry) = self.axes.get_mut(axis) else {
            return Vec::new();
        };
        if !entry.spark.is_empty() {
            return Vec::new();
        }
        entry.spark = e_rms[e_rms.len().saturating_sub(SPARK)..]
            .iter()
            .copied()
            .collect();
        vec![Update::Tile(tile(entry))]
    }

    /// Takes what the watch saw. Returns the updates, and whether the axis must be surveyed
    /// again: it is new, or an event changed what only its status tells (a hold's rollback,
    /// a reset's run).
    pub fn seen(&mut self, seen: Seen, now_ms: u64) -> (Vec<Update>, Option<String>) {
        let axis = match &seen {
            Seen::Progress(p) => p.axis.clone(),
            Seen::Event(n) => n.axis.clone(),
            Seen::Plant { axis, .. } => axis.clone(),
        };
        let Some(entry) = self.axes.get_mut(&axis) else {
            return (Vec::new(), Some(axis));
        };
        let mut updates = Vec::new();
        let mut refresh = false;
        match seen {
            Seen::Progress(p) => {
                let r = p.record;
                let run = match entry.row.status.as_mut() {
                    Some(s) => {
                        s.iteration = r.iteration;
                        s.trials_done = r.iteration;
                        s.last_e_rms = Some(r.e_rms);
                        s.last_e_rms_noise_free = r.e_rms_noise_free;
                        if matches!(r.outcome, TrialOutcome::Learned | TrialOutcome::Restarted) {
                            s.best_e_rms = Some(s.best_e_rms.map_or(r.e_rms, |b| b.min(r.e_rms)));
                        }
                        s.run
                    }
                    None => {
                        // A server answers for it again: its status says the rest.
                        refresh = true;
                        0
                    }
                };
                entry.spark.push_back(r.e_rms);
                if entry.spark.len() > SPARK {
                    entry.spark.pop_front();
                }
                entry.gain = r.gain;
                updates.push(Update::Trial(TrialPoint {
                    axis: axis.clone(),
                    run,
                    iteration: r.iteration,
                    e_rms: r.e_rms,
                    e_rms_clean: r.e_rms_noise_free,
                    best_e_rms: entry.row.status.as_ref().and_then(|s| s.best_e_rms),
                    outcome: outcome(r.outcome),
                    gain: r.gain,
                }));
            }
            Seen::Event(notice) => {
                let text = event_line(&notice);
                let kind = match &notice.event {
                    AxisEvent::Held(_) => "held",
                    AxisEvent::Resumed { .. } => "resumed",
                    AxisEvent::Reset { .. } => "reset",
                    AxisEvent::PlantChanged { .. } => "plant-changed",
                    AxisEvent::Conflict { .. } => "conflict",
                };
                if let Some(s) = entry.row.status.as_mut() {
                    match notice.event {
                        AxisEvent::Held(hold) => s.held = Some(hold),
                        AxisEvent::Resumed { .. } => s.held = None,
                        AxisEvent::Reset { archived, .. } => {
                            s.held = None;
                            s.run = archived + 1;
                            (s.iteration, s.trials_done) = (0, 0);
                            (s.last_e_rms, s.best_e_rms) = (None, None);
                            entry.spark.clear();
                        }
                        AxisEvent::Conflict { conflicts, .. } => s.conflicts = conflicts,
                        AxisEvent::PlantChanged { .. } => {}
                    }
                }
                refresh = true;
                updates.push(Update::Feed(entry.push_feed(kind, text, now_ms)));
                updates.push(Update::Tile(tile(entry)));
            }
            Seen::Plant { online, .. } => {
                match entry.row.status.as_mut() {
                    Some(s) => s.plant_online = online,
                    // A plant no server answers for: its row goes with it.
                    None => refresh = true,
                }
                let kind = if online { "online" } else { "offline" };
                let text = plant_line(&axis, online);
                updates.push(Update::Feed(entry.push_feed(kind, text, now_ms)));
                updates.push(Update::Tile(tile(entry)));
            }
        }
        (updates, refresh.then_some(axis))
    }

    /// Every tile, sorted by id.
    pub fn tiles(&self) -> Vec<Tile> {
        self.axes.values().map(tile).collect()
    }

    pub fn tile(&self, id: &str) -> Option<Tile> {
        self.axes.get(id).map(tile)
    }

    pub fn contains(&self, id: &str) -> bool {
        self.axes.contains_key(id)
    }

    /// The axis's status, when a server answers for it.
    pub fn axis_status(&self, id: &str) -> Option<&AxisStatus> {
        self.axes.get(id)?.row.status.as_ref()
    }

    /// The last trial's gain summary.
    pub fn gain(&self, id: &str) -> Option<GainSummary> {
        self.axes.get(id)?.gain
    }

    /// The axis's event feed, oldest first.
    pub fn feed(&self, id: &str) -> Vec<FeedEntry> {
        self.axes
            .get(id)
            .map(|e| e.feed.iter().cloned().collect())
            .unwrap_or_default()
    }
}

impl Entry {
    fn push_feed(&mut self, kind: &'static str, text: String, unix_ms: u64) -> FeedEntry {
        let entry = FeedEntry {
            axis: self.row.id.clone(),
            kind,
            text,
            unix_ms,
        };
        self.feed.push_back(entry.clone());
        if self.feed.len() > FEED {
            self.feed.pop_front();
        }
        entry
    }
}

fn tile(entry: &Entry) -> Tile {
    let row = &entry.row;
    let s = row.status.as_ref();
    Tile {
        id: row.id.clone(),
        law: s.map_or_else(|| "-".to_string(), |s| s.law.clone()),
        task: s.map_or_else(|| "-".to_string(), |s| s.task.clone()),
        run: s.map_or(0, |s| s.run),
        trials: s.map_or(0, |s| s.trials_done),
        last_e_rms: s.and_then(|s| s.last_e_rms),
        best_e_rms: s.and_then(|s| s.best_e_rms),
        spark: entry.spark.iter().copied().collect(),
        plant_online: s.is_none_or(|s| s.plant_online),
        held: s.and_then(|s| s.held).map(|h| h.reason.to_string()),
        stopped: s.and_then(|s| s.stopped.clone()),
        conflicts: s.map_or(0, |s| s.conflicts),
        servers: row.servers.clone(),
        refused_by: row.refused_by.clone(),
        duplicate: row.answers > 1,
        server_offline: s.is_none(),
        state: status::state(row),
        units: s.and_then(|s| s.units.clone()),
        input_units: s.and_then(|s| s.input_units.clone()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::history::tests::record;
    use crate::status::tests::status;
    use ilc_proto::{EventNotice, Hold, HoldReason, Progress};

    fn row(id: &str) -> Row {
        Row {
            id: id.into(),
            status: Some(status(id)),
            servers: vec!["main".into()],
            refused_by: Vec::new(),
            answers: 1,
        }
    }

    fn progress(axis: &str, iteration: u64, e_rms: f64) -> Seen {
        Seen::Progress(Progress {
            axis: axis.into(),
            record: record(iteration, e_rms, None),
        })
    }

    fn names(updates: &[Update]) -> Vec<&'static str> {
        updates.iter().map(Update::name).collect()
    }

    #[test]
    fn a_survey_adds_changed_tiles_once_and_a_full_one_removes_what_it_lacks() {
        let mut board = Board::default();
        let first = board.survey(vec![row("a"), row("b"), row("b")], None);
        assert_eq!(names(&first), ["tile", "tile"]);
        // The same rows again change nothing, so nothing is pushed.
        assert!(board.survey(vec![row("a"), row("b")], None).is_empty());
        // One axis asked for and missing is gone; the others stay.
        let gone = board.survey(Vec::new(), Some("a"));
        assert_eq!(gone, [Update::Gone("a".into())]);
        assert_eq!(board.tiles().len(), 1);
        assert_eq!(board.survey(Vec::new(), None), [Update::Gone("b".into())]);
        assert!(board.tiles().is_empty());
    }

    #[test]
    fn a_trial_moves_the_tile_as_the_next_survey_would() {
        let mut board = Board::default();
        board.survey(vec![row("a")], None);
        // status("a") has best 0.0199; a worse trial keeps it, a better one takes its place.
        let (updates, refresh) = board.seen(progress("a", 32, 0.5), 7);
        assert_eq!(refresh, None);
        let Update::Trial(point) = &updates[0] else {
            panic!("{updates:?}")
        };
        assert_eq!(
            (point.iteration, point.e_rms, point.best_e_rms, point.run),
            (32, 0.5, Some(0.0199), 1)
        );
        board.seen(progress("a", 33, 0.01), 8);
        let tile = board.tile("a").unwrap();
        assert_eq!(
            (tile.trials, tile.last_e_rms, tile.best_e_rms),
            (33, Some(0.01), Some(0.01))
        );
        assert_eq!(tile.spark, [0.5, 0.01]);
        assert_eq!(tile.task, "default", "the task the axis is on");
        // The sparkline keeps the last SPARK trials.
        for i in 0..2 * SPARK as u64 {
            board.seen(progress("a", 34 + i, 1.0 + i as f64), 9);
        }
        let spark = board.tile("a").unwrap().spark;
        assert_eq!(spark.len(), SPARK);
        assert_eq!(spark[SPARK - 1], 1.0 + (2 * SPARK - 1) as f64);
        // History does not overwrite a sparkline trials have filled.
        assert!(board.history("a", &[9.0]).is_empty());
    }

    #[test]
    fn an_unknown_axis_is_surveyed_not_invented() {
        let mut board = Board::default();
        let (updates, refresh) = board.seen(progress("new", 1, 0.5), 0);
        assert!(updates.is_empty());
        assert_eq!(refresh.as_deref(), Some("new"));
        assert!(!board.contains("new"));
    }

    #[test]
    fn a_hold_a_reset_and_a_plant_going_show_at_once_and_in_the_feed() {
        let mut board = Board::default();
        board.survey(vec![row("a")], None);
        board.history("a", &[0.9, 0.5]);
        let hold = Hold {
            reason: HoldReason::Manual,
            trial: 31,
            rollback_to: None,
            unix_ms: 0,
        };
        let notice = |event| {
            Seen::Event(EventNotice {
                axis: "a".into(),
                event,
            })
        };
        let (updates, refresh) = board.seen(notice(AxisEvent::Held(hold)), 5);
        assert_eq!(names(&updates), ["feed", "tile"]);
        assert_eq!(refresh.as_deref(), Some("a"));
        let tile = board.tile("a").unwrap();
        assert_eq!(tile.held.as_deref(), Some("held by hand"));
        assert_eq!(tile.state, "held");
        let (updates, _) = board.seen(
            notice(AxisEvent::Reset {
                archived: 1,
                unix_ms: 0,
            }),
            6,
        );
        let Update::Tile(tile) = &updates[1] else {
            panic!("{updates:?}")
        };
        assert_eq!((tile.run, tile.trials, tile.held.clone()), (2, 0, None));
        assert!(tile.spark.is_empty());
        board.seen(
            Seen::Plant {
                axis: "a".into(),
                online: false,
            },
            7,
        );
        assert!(!board.tile("a").unwrap().plant_online);
        let feed = board.feed("a");
        let kinds: Vec<&str> = feed.iter().map(|f| f.kind).collect();
        assert_eq!(kinds, ["held", "reset", "offline"]);
        assert_eq!(feed[2].text, "axis=a plant=offline");
        assert_eq!(feed[0].unix_ms, 5);
    }

    #[test]
    fn the_feed_keeps_its_last_entries_and_updates_are_one_json_line() {
        let mut board = Board::default();
        board.survey(vec![row("a")], None);
        for i in 0..FEED + 5 {
            let online = i % 2 == 0;
            board.seen(
                Seen::Plant {
                    axis: "a".into(),
                    online,
                },
                i as u64,
            );
        }
        let feed = board.feed("a");
        assert_eq!(feed.len(), FEED);
        assert_eq!(feed[0].unix_ms, 5);
        let (updates, _) = board.seen(progress("a", 40, 0.25), 0);
        let data = updates[0].data();
        assert!(!data.contains('\n'), "{data}");
        let json: serde_json::Value = serde_json::from_str(&data).unwrap();
        assert_eq!(
            (json["axis"].as_str(), json["iteration"].as_u64()),
            (Some("a"), Some(40))
        );
        assert_eq!(json["outcome"], "learned");
        let gone: serde_json::Value =
            serde_json::from_str(&Update::Gone("a".into()).data()).unwrap();
        assert_eq!(gone["axis"], "a");
    }

    #[test]
    fn a_plant_no_server_answers_for_is_a_server_offline_tile() {
        let mut board = Board::default();
        let lost = Row {
            id: "lost".into(),
            status: None,
            servers: Vec::new(),
            refused_by: Vec::new(),
            answers: 0,
        };
        board.survey(vec![lost], None);
        let tile = board.tile("lost").unwrap();
        assert!(tile.server_offline && tile.plant_online);
        assert_eq!(tile.state, "server offline");
        let (_, refresh) = board.seen(
            Seen::Plant {
                axis: "lost".into(),
                online: false,
            },
            0,
        );
        assert_eq!(refresh.as_deref(), Some("lost"));
    }
}
