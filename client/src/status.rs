//! `ilc-client status`: a table of every axis (or one), or the same as JSON.

use ilc_link::Link;
use ilc_proto::{AxisStatus, HoldReason, Message, StatusRequest};

use crate::connect::{self, require_server};
use crate::format::{age, rms, table};
use crate::Error;

const HEADER: [&str; 13] = [
    "AXIS",
    "LAW",
    "RUN",
    "ITER",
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

/// Every axis's status, sorted by id; one axis's if `axis` is given.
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
    let mut statuses = replies
        .into_iter()
        .map(|m| {
            let got = m.name();
            AxisStatus::try_from(m).map_err(|_| Error::Unexpected {
                expected: "AxisStatus",
                got,
            })
        })
        .collect::<Result<Vec<_>, _>>()?;
    statuses.sort_by(|a, b| a.id.cmp(&b.id));
    Ok(statuses)
}

/// The status table; `now_ms` makes the "last seen" column relative.
pub fn render(statuses: &[AxisStatus], now_ms: u64) -> String {
    if statuses.is_empty() {
        return "no axes\n".to_string();
    }
    let rows: Vec<Vec<String>> = statuses
        .iter()
        .map(|s| {
            vec![
                s.id.clone(),
                s.law.clone(),
                s.run.to_string(),
                s.iteration.to_string(),
                rms(s.last_e_rms),
                rms(s.best_e_rms),
                rms(s.stages.e1),
                rms(s.stages.e2),
                rms(s.stages.e3),
                if s.plant_online { "online" } else { "offline" }.to_string(),
                age(s.last_seen_unix_ms, now_ms),
                s.clamps.inputs.to_string(),
                state(s),
            ]
        })
        .collect();
    table(&HEADER, &rows)
}

/// `-` while learning; `held`, `held: <reason>` or why it stopped otherwise (both if both);
/// then `CONFLICTS: <n>` when reports of another plant were refused in this run.
fn state(s: &AxisStatus) -> String {
    let held = s.held.map(|h| match h.reason {
        HoldReason::Manual => "held".to_string(),
        reason => format!("held: {reason}"),
    });
    let state = match (held, &s.stopped) {
        (Some(held), Some(stopped)) => format!("{held}; stopped: {stopped}"),
        (Some(held), None) => held,
        (None, Some(stopped)) => stopped.clone(),
        (None, None) => "-".to_string(),
    };
    match s.conflicts {
        0 => state,
        n if state == "-" => format!("CONFLICTS: {n}"),
        n => format!("{state}; CONFLICTS: {n}"),
    }
}

pub fn render_json(statuses: &[AxisStatus]) -> String {
    let mut text = serde_json::to_string_pretty(statuses).expect("status serialises to JSON");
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
        }
    }

    #[test]
    fn table_has_one_aligned_row_per_axis() {
        let mut y = status("y-long");
        y.plant_online = false;
        y.last_seen_unix_ms = None;
        y.stopped = Some("max trials".into());
        y.run = 3;
        y.clamps = ClampTotals {
            inputs: 4,
            samples: 40,
            max_shift: 0.5,
        };
        let text = render(&[status("x"), y], 4_000);
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines.len(), 3);
        assert_eq!(
            lines[0],
            "AXIS    LAW       RUN  ITER  LAST_E_RMS  BEST_E_RMS  E1        E2        E3  PLANT    LAST_SEEN  CLAMPS  STATE"
        );
        assert_eq!(
            lines[1],
            "x       ag-mfiic  1    31    2.010e-2    1.990e-2    2.500e-1  2.070e-2  -   online   3s ago     0       -"
        );
        assert_eq!(
            lines[2],
            "y-long  ag-mfiic  3    31    2.010e-2    1.990e-2    2.500e-1  2.070e-2  -   offline  -          4       max trials"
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
        assert_eq!(state(&s), "held");
        s.held = Some(hold(HoldReason::Aborted {
            e_rms: 6.0,
            abort_rms: 5.0,
        }));
        assert_eq!(
            state(&s),
            "held: aborted: E_rms 6.000e0 > abort_rms 5.000e0"
        );
        s.stopped = Some("max trials".into());
        assert_eq!(
            state(&s),
            "held: aborted: E_rms 6.000e0 > abort_rms 5.000e0; stopped: max trials"
        );
        s.conflicts = 2;
        assert_eq!(
            state(&s),
            "held: aborted: E_rms 6.000e0 > abort_rms 5.000e0; stopped: max trials; CONFLICTS: 2"
        );
        s.conflicts = 0;
        let last = render(&[s], 0).lines().nth(1).unwrap().to_string();
        assert!(
            last.ends_with(
                "  0       held: aborted: E_rms 6.000e0 > abort_rms 5.000e0; stopped: max trials"
            ),
            "{last}"
        );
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
        assert_eq!(state(&status("x")), "-");
        let mut x = status("x");
        x.conflicts = 1;
        assert_eq!(state(&x), "CONFLICTS: 1");
    }
}
