//! `ilc-client status`: a table of every axis (or one), or the same as JSON.
//!
//! Each server of a namespace answers for the axes it serves, so the rows come from every
//! status reply, beside the tokens under `<ns>/owner/` (which server serves or refused each
//! axis) and the plants' liveliness tokens. Two replies for one axis are a duplicate: two
//! servers answer its plant. A plant whose axis no server answers for is a row too, with the
//! server offline.

use std::collections::{BTreeMap, BTreeSet};

use ilc_link::Link;
use ilc_proto::{AxisStatus, HoldReason, Keys, Message, Ownership, StatusRequest};

use crate::connect::{self, require_server};
use crate::format::{age, rms, table};
use crate::Error;

const HEADER: [&str; 16] = [
    "AXIS",
    "SERVER",
    "LAW",
    "TASK",
    "RUN",
    "ITER",
    "UNITS",
    "LAST_E_RMS",
    "BEST_E_RMS",
    "E1",
    "E2",
    "E3",
    "PLANT",
    "LAST_SEEN",
    "CLAMPS",
    "STATE",
];

/// One row of the table: a status reply, or a plant no server answers for.
#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    pub id: String,
    /// `None`: no server answers for the axis, whose plant is alive.
    pub status: Option<AxisStatus>,
    /// The servers holding the axis's owner token.
    pub servers: Vec<String>,
    /// Servers that have the axis but leave it to the one that serves it.
    pub refused_by: Vec<String>,
    /// How many servers answered for the axis; more than one is a duplicate.
    pub answers: usize,
}

/// What the liveliness tokens say: who serves and who refused each axis, which plants are up.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Tokens {
    pub owners: BTreeMap<String, BTreeSet<String>>,
    pub refused: BTreeMap<String, BTreeSet<String>>,
    pub plants: BTreeSet<String>,
}

impl Tokens {
    /// Sorts token keys (owner, claim, refused and plant tokens) into their sets.
    pub fn from_keys<'k>(keys: &Keys, token_keys: impl IntoIterator<Item = &'k str>) -> Tokens {
        let mut tokens = Tokens::default();
        for key in token_keys {
            if let Some(t) = keys.ownership_of(key) {
                let set = match t.kind {
                    Ownership::Owner => &mut tokens.owners,
                    Ownership::Refused => &mut tokens.refused,
                    Ownership::Claim => continue,
                };
                set.entry(t.axis.to_string())
                    .or_default()
                    .insert(t.server.to_string());
            } else if let Some(axis) = keys.axis_of(key) {
                if key == keys.plant_token(axis) {
                    tokens.plants.insert(axis.to_string());
                }
            }
        }
        tokens
    }
}

/// Every axis's status, sorted by id; one axis's if `axis` is given (the first reply).
pub async fn fetch(link: &Link, axis: Option<&str>) -> Result<Vec<AxisStatus>, Error> {
    let keys = link.keys();
    if let Some(axis) = axis {
        ilc_proto::validate_axis_id(axis).map_err(|e| Error::Input(e.to_string()))?;
        let request = StatusRequest {
            axis: Some(axis.to_string()),
        };
        return Ok(vec![
            connect::request(link, &keys.status(axis), request.into()).await?,
        ]);
    }
    let replies = link
        .request_all(&keys.status_all(), &Message::from(StatusRequest::default()))
        .await?;
    if replies.is_empty() {
        // No axes, or no server: only the second is an error.
        require_server(link).await?;
    }
    let mut statuses = statuses(replies)?;
    statuses.sort_by(|a, b| a.id.cmp(&b.id));
    Ok(statuses)
}

/// The rows of `ilc-client status`: every reply from every server, with the tokens; one
/// axis's if `axis` is given.
pub async fn survey(link: &Link, axis: Option<&str>) -> Result<Vec<Row>, Error> {
    let keys = link.keys();
    let (key, request) = match axis {
        Some(axis) => {
            ilc_proto::validate_axis_id(axis).map_err(|e| Error::Input(e.to_string()))?;
            let request = StatusRequest {
                axis: Some(axis.to_string()),
            };
            (keys.status(axis), request)
        }
        None => (keys.status_all(), StatusRequest::default()),
    };
    let replies = link.request_all(&key, &Message::from(request)).await?;
    if replies.is_empty() {
        require_server(link).await?;
    }
    let statuses = statuses(replies)?;
    let mut token_keys = liveliness(link, &keys.ownership_tokens()).await?;
    token_keys.extend(liveliness(link, &keys.plant_token(axis.unwrap_or("*"))).await?);
    let tokens = Tokens::from_keys(keys, token_keys.iter().map(String::as_str));
    let rows = rows(statuses, &tokens);
    match axis {
        Some(axis) if rows.is_empty() => Err(Error::Input(format!(
            "no server answers for axis {axis}, and no plant of it is online"
        ))),
        _ => Ok(rows),
    }
}

/// One row per status reply, then one per live plant whose axis got none, sorted by id
/// (duplicates stay in the order they came).
pub fn rows(statuses: Vec<AxisStatus>, tokens: &Tokens) -> Vec<Row> {
    let mut answers: BTreeMap<String, usize> = BTreeMap::new();
    for s in &statuses {
        *answers.entry(s.id.clone()).or_default() += 1;
    }
    let names = |map: &BTreeMap<String, BTreeSet<String>>, id: &str| -> Vec<String> {
        map.get(id).into_iter().flatten().cloned().collect()
    };
    let row = |id: &str, status: Option<AxisStatus>| Row {
        id: id.to_string(),
        servers: names(&tokens.owners, id),
        refused_by: names(&tokens.refused, id),
        answers: answers.get(id).copied().unwrap_or(0),
        status,
    };
    let mut rows: Vec<Row> = statuses
        .into_iter()
        .map(|s| row(&s.id.clone(), Some(s)))
        .collect();
    for plant in &tokens.plants {
        if !answers.contains_key(plant) {
            rows.push(row(plant, None));
        }
    }
    rows.sort_by(|a, b| a.id.cmp(&b.id));
    rows
}

fn statuses(replies: Vec<Message>) -> Result<Vec<AxisStatus>, Error> {
    replies
        .into_iter()
        .map(|m| {
            let got = m.name();
            AxisStatus::try_from(m).map_err(|_| Error::Unexpected {
                expected: "AxisStatus",
                got,
            })
        })
        .collect()
}

/// The keys of the liveliness tokens matching `key_expr`.
async fn liveliness(link: &Link, key_expr: &str) -> Result<Vec<String>, Error> {
    let read = ilc_link::tokens::read(link.session(), key_expr, link.config().timeout).await?;
    // The table shows what was seen; a query that did not finish is told in the log.
    if let Some(why) = read.unfinished {
        tracing::warn!("the tokens under {key_expr} may be incomplete: {why}");
    }
    Ok(read.keys)
}

/// The status table; `now_ms` makes the "last seen" column relative.
pub fn render(rows: &[Row], now_ms: u64) -> String {
    if rows.is_empty() {
        return "no axes\n".to_string();
    }
    let cells: Vec<Vec<String>> = rows
        .iter()
        .map(|row| {
            let server = if row.servers.is_empty() {
                "-".to_string()
            } else {
                row.servers.join(",")
            };
            let Some(s) = &row.status else {
                let mut cells = vec![row.id.clone(), server];
                cells.extend(std::iter::repeat_n("-".to_string(), 10));
                cells.extend(["online".into(), "-".into(), "-".into(), state(row)]);
                return cells;
            };
            vec![
                s.id.clone(),
                server,
                s.law.clone(),
                s.task.clone(),
                s.run.to_string(),
                s.iteration.to_string(),
                s.units.clone().unwrap_or_else(|| "-".into()),
                rms(s.last_e_rms),
                rms(s.best_e_rms),
                rms(s.stages.e1),
                rms(s.stages.e2),
                rms(s.stages.e3),
                if s.plant_online { "online" } else { "offline" }.to_string(),
                age(s.last_seen_unix_ms, now_ms),
                s.clamps.inputs.to_string(),
                state(row),
            ]
        })
        .collect();
    let mut out = table(&HEADER, &cells);
    out.push_str(&disks(rows));
    out
}

/// After a blank line, one line per answering server: `server main: store 114 MB, 21.3 GB
/// free on its disk` (as it last measured them); nothing when no server measured its disk.
fn disks(rows: &[Row]) -> String {
    let mut seen: Vec<&str> = Vec::new();
    let mut lines = String::new();
    for s in rows.iter().filter_map(|row| row.status.as_ref()) {
        if seen.contains(&s.server.as_str()) {
            continue;
        }
        seen.push(&s.server);
        let (Some(store), Some(free)) = (s.store_bytes, s.disk_free_bytes) else {
            continue;
        };
        lines.push_str(&format!(
            "server {}: store {}, {} free on its disk\n",
            s.server,
            ilc_core::text::bytes(store),
            ilc_core::text::bytes(free)
        ));
    }
    if lines.is_empty() {
        lines
    } else {
        format!("\n{lines}")
    }
}

/// `-` while learning; otherwise what is wrong with whom serves it (server offline, a
/// duplicate, refused by), then `held`, `held: <reason>`, why it stopped, `CONFLICTS: <n>`
/// when reports of another plant were refused in this run and `limited (u_max, max_slew)`
/// when the limits have changed every input for the last trials, `; `-separated.
pub fn state(row: &Row) -> String {
    let mut notes = Vec::new();
    match &row.status {
        None => notes.push("server offline".to_string()),
        Some(_) if row.answers > 1 => notes.push(format!(
            "duplicate: {} servers answer{}",
            row.answers,
            if row.servers.is_empty() {
                String::new()
            } else {
                format!(" ({})", row.servers.join(", "))
            }
        )),
        Some(_) => {}
    }
    if !row.refused_by.is_empty() {
        notes.push(format!("refused by {}", row.refused_by.join(", ")));
    }
    if let Some(s) = &row.status {
        notes.extend(s.held.map(|h| match h.reason {
            HoldReason::Manual => "held".to_string(),
            reason => format!("held: {reason}"),
        }));
        notes.extend(s.stopped.as_ref().map(|stopped| match s.held {
            Some(_) => format!("stopped: {stopped}"),
            None => stopped.clone(),
        }));
        if s.conflicts > 0 {
            notes.push(format!("CONFLICTS: {}", s.conflicts));
        }
        notes.extend(s.limited.map(|binding| format!("limited ({binding})")));
    }
    if notes.is_empty() {
        "-".to_string()
    } else {
        notes.join("; ")
    }
}

/// The statuses as a JSON array, for `axis create --json`.
pub fn render_json(statuses: &[AxisStatus]) -> String {
    let mut text = serde_json::to_string_pretty(statuses).expect("status serialises to JSON");
    text.push('\n');
    text
}

/// The rows as a JSON array: each a status with `servers`, `refused_by`, `answers` and
/// `server_offline` beside its fields, or for a plant no server answers for, `id`,
/// `plant_online` and those four.
pub fn render_rows_json(rows: &[Row]) -> String {
    let values: Vec<serde_json::Value> = rows
        .iter()
        .map(|row| {
            let mut value = match &row.status {
                Some(s) => serde_json::to_value(s).expect("status serialises to JSON"),
                None => serde_json::json!({ "id": row.id, "plant_online": true }),
            };
            value["servers"] = serde_json::json!(row.servers);
            value["refused_by"] = serde_json::json!(row.refused_by);
            value["answers"] = serde_json::json!(row.answers);
            value["server_offline"] = serde_json::json!(row.status.is_none());
            value
        })
        .collect();
    let mut text = serde_json::to_string_pretty(&values).expect("rows serialise to JSON");
    text.push('\n');
    text
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use ilc_proto::{ClampTotals, Guard, Hold, Limits, StageMeans};

    pub(crate) fn status(id: &str) -> AxisStatus {
        AxisStatus {
            id: id.into(),
            law: "ag-mfiic".into(),
            n: 2000,
            iteration: 31,
            trials_done: 30,
            last_e_rms: Some(0.0201),
            best_e_rms: Some(0.0199),
            last_e_rms_noise_free: None,
            stages: StageMeans {
                e1: Some(0.25),
                e2: Some(0.0207),
                e3: None,
            },
            plant_online: true,
            last_seen_unix_ms: Some(1_000),
            stopped: None,
            held: None,
            clamps: ClampTotals::default(),
            run: 1,
            limits: Limits::default(),
            guard: Guard::default(),
            conflicts: 0,
            server: "main".into(),
            limited: None,
            units: None,
            input_units: None,
            store_bytes: None,
            disk_free_bytes: None,
            task: ilc_proto::DEFAULT_TASK.into(),
            tasks: ilc_proto::TaskList(vec![ilc_proto::TaskSummary {
                id: 0,
                name: ilc_proto::DEFAULT_TASK.into(),
                trials: 30,
                last_e_rms: Some(0.0201),
                best_e_rms: Some(0.0199),
            }]),
        }
    }

    fn row(s: AxisStatus, servers: &[&str]) -> Row {
        Row {
            id: s.id.clone(),
            status: Some(s),
            servers: servers.iter().map(|n| n.to_string()).collect(),
            refused_by: Vec::new(),
            answers: 1,
        }
    }

    #[test]
    fn table_has_one_aligned_row_per_axis() {
        let mut y = status("y-long");
        y.plant_online = false;
        y.last_seen_unix_ms = None;
        y.stopped = Some("max trials".into());
        y.run = 3;
        y.units = Some("mm".into());
        y.task = "pick".into();
        y.clamps = ClampTotals {
            inputs: 4,
            samples: 40,
            max_shift: 0.5,
        };
        let text = render(&[row(status("x"), &["main"]), row(y.clone(), &[])], 4_000);
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines.len(), 3);
        // Once the server has measured its disk: one line for it, after a blank line.
        let mut measured = status("x");
        (measured.store_bytes, measured.disk_free_bytes) =
            (Some(114_200_000), Some(21_300_000_000));
        let mut y_measured = y;
        y_measured.store_bytes = Some(1);
        let with = render(&[row(measured, &["main"]), row(y_measured, &[])], 4_000);
        let tail: Vec<&str> = with.lines().skip(3).collect();
        assert_eq!(
            tail,
            ["", "server main: store 114 MB, 21.3 GB free on its disk"]
        );
        assert_eq!(
            lines[0],
            "AXIS    SERVER  LAW       TASK     RUN  ITER  UNITS  LAST_E_RMS  BEST_E_RMS  E1        E2        E3  PLANT    LAST_SEEN  CLAMPS  STATE"
        );
        assert_eq!(
            lines[1],
            "x       main    ag-mfiic  default  1    31    -      2.010e-2    1.990e-2    2.500e-1  2.070e-2  -   online   3s ago     0       -"
        );
        assert_eq!(
            lines[2],
            "y-long  -       ag-mfiic  pick     3    31    mm     2.010e-2    1.990e-2    2.500e-1  2.070e-2  -   offline  -          4       max trials"
        );
    }

    #[test]
    fn a_held_axis_says_held_and_why() {
        let hold = |reason| Hold {
            reason,
            trial: 17,
            rollback_to: None,
            unix_ms: 0,
        };
        let mut s = status("x");
        s.held = Some(hold(HoldReason::Manual));
        assert_eq!(state(&row(s.clone(), &[])), "held");
        s.held = Some(hold(HoldReason::Aborted {
            e_rms: 6.0,
            abort_rms: 5.0,
        }));
        assert_eq!(
            state(&row(s.clone(), &[])),
            "held: aborted: E_rms 6.000e0 > abort_rms 5.000e0"
        );
        s.stopped = Some("max trials".into());
        assert_eq!(
            state(&row(s.clone(), &[])),
            "held: aborted: E_rms 6.000e0 > abort_rms 5.000e0; stopped: max trials"
        );
        s.conflicts = 2;
        assert_eq!(
            state(&row(s.clone(), &[])),
            "held: aborted: E_rms 6.000e0 > abort_rms 5.000e0; stopped: max trials; CONFLICTS: 2"
        );
        s.conflicts = 0;
        let mut limited = s.clone();
        limited.held = None;
        limited.stopped = None;
        limited.limited = Some(ilc_proto::Binding {
            u_max: true,
            max_slew: true,
            ..ilc_proto::Binding::default()
        });
        assert_eq!(state(&row(limited, &[])), "limited (u_max, max_slew)");
        let last = render(&[row(s, &[])], 0)
            .lines()
            .nth(1)
            .unwrap()
            .to_string();
        assert!(
            last.ends_with(
                "  0       held: aborted: E_rms 6.000e0 > abort_rms 5.000e0; stopped: max trials"
            ),
            "{last}"
        );
    }

    fn tokens(
        keys: &Keys,
        owners: &[(&str, &str)],
        refused: &[(&str, &str)],
        plants: &[&str],
    ) -> Tokens {
        let mut all: Vec<String> = owners
            .iter()
            .map(|(axis, server)| keys.owner_token(axis, server))
            .collect();
        all.extend(refused.iter().map(|(a, s)| keys.refused_token(a, s)));
        all.extend(plants.iter().map(|p| keys.plant_token(p)));
        // Claims and other keys are not rows.
        all.push(keys.claim_token("c", "a"));
        all.push(keys.server_token("a"));
        Tokens::from_keys(keys, all.iter().map(String::as_str))
    }

    #[test]
    fn tokens_are_sorted_by_kind() {
        let keys = Keys::new("lab").unwrap();
        let t = tokens(&keys, &[("x", "a"), ("x", "b")], &[("x", "c")], &["x", "q"]);
        assert_eq!(t.owners["x"], BTreeSet::from(["a".into(), "b".into()]));
        assert_eq!(t.refused["x"], BTreeSet::from(["c".into()]));
        assert_eq!(t.plants, BTreeSet::from(["q".into(), "x".into()]));
        assert!(!t.owners.contains_key("c") && t.owners.len() == 1);
    }

    #[test]
    fn a_plant_no_server_answers_for_is_a_server_offline_row() {
        let keys = Keys::default();
        let t = tokens(&keys, &[("x", "a")], &[], &["x", "lost"]);
        let rows = rows(vec![status("x")], &t);
        assert_eq!(rows.len(), 2);
        assert_eq!((rows[0].id.as_str(), rows[0].answers), ("lost", 0));
        assert_eq!(rows[0].status, None);
        assert_eq!(state(&rows[0]), "server offline");
        assert_eq!((rows[1].id.as_str(), rows[1].answers), ("x", 1));
        assert_eq!(rows[1].servers, ["a"]);
        assert_eq!(state(&rows[1]), "-");
        let text = render(&rows, 4_000);
        let lost = text.lines().nth(1).unwrap();
        assert_eq!(
            lost,
            "lost  -       -         -        -    -     -      -           -           -         -         -   online  -          -       server offline"
        );
    }

    #[test]
    fn two_answers_for_one_axis_are_flagged_on_both_rows() {
        let keys = Keys::default();
        let t = tokens(&keys, &[("x", "a"), ("x", "b")], &[("x", "c")], &["x"]);
        let mut later = status("x");
        later.iteration = 101;
        let rows = rows(vec![status("x"), later, status("y")], &t);
        assert_eq!(rows.iter().filter(|r| r.id == "x").count(), 2);
        for r in rows.iter().filter(|r| r.id == "x") {
            assert_eq!(r.answers, 2);
            assert_eq!(state(r), "duplicate: 2 servers answer (a, b); refused by c");
        }
        let y = rows.iter().find(|r| r.id == "y").unwrap();
        assert_eq!((y.answers, state(y).as_str()), (1, "-"));
        assert!(y.servers.is_empty());
    }

    #[test]
    fn no_axes_says_so_and_json_round_trips() {
        assert_eq!(render(&[], 0), "no axes\n");
        let mut held = status("y");
        held.held = Some(Hold {
            reason: HoldReason::Diverged {
                e_rms: 0.9,
                best_e_rms: 0.1,
                diverge_factor: 3.0,
            },
            trial: 17,
            rollback_to: Some(12),
            unix_ms: 5,
        });
        held.limits.u_max = Some(2.0);
        held.conflicts = 3;
        held.guard.abort_rms = Some(5.0);
        let all = vec![status("x"), held];
        let back: Vec<AxisStatus> = serde_json::from_str(&render_json(&all)).unwrap();
        assert_eq!(back, all);
        // The envelope and the hold are in the JSON under their own names.
        let json: serde_json::Value = serde_json::from_str(&render_json(&all)).unwrap();
        assert_eq!(json[1]["limits"]["u_max"], 2.0);
        assert_eq!(json[1]["held"]["rollback_to"], 12);
        assert_eq!(json[1]["clamps"]["inputs"], 0);
        assert_eq!(json[1]["conflicts"], 3);
        assert_eq!(state(&row(status("x"), &[])), "-");
        let mut x = status("x");
        x.conflicts = 1;
        assert_eq!(state(&row(x, &[])), "CONFLICTS: 1");
    }

    #[test]
    fn json_rows_are_statuses_with_who_serves_them() {
        let keys = Keys::default();
        let t = tokens(&keys, &[("x", "a")], &[("x", "c")], &["x", "lost"]);
        let rows = rows(vec![status("x")], &t);
        let json: serde_json::Value = serde_json::from_str(&render_rows_json(&rows)).unwrap();
        let lost = &json[0];
        assert_eq!(lost["id"], "lost");
        assert_eq!(lost["server_offline"], true);
        assert_eq!(lost["answers"], 0);
        assert_eq!(lost["plant_online"], true);
        let x = &json[1];
        // Every field of the status is there, and it still reads as one.
        let mut plain = x.clone();
        for extra in ["servers", "refused_by", "answers", "server_offline"] {
            plain.as_object_mut().unwrap().remove(extra);
        }
        assert_eq!(
            serde_json::from_value::<AxisStatus>(plain).unwrap(),
            status("x")
        );
        assert_eq!(x["servers"], serde_json::json!(["a"]));
        assert_eq!(x["refused_by"], serde_json::json!(["c"]));
        assert_eq!(
            (x["answers"].as_u64(), x["server_offline"].as_bool()),
            (Some(1), Some(false))
        );
    }
}
