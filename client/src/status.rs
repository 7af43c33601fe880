//! `ilc-client status`: a table of every axis (or one), or the same as JSON.

use ilc_link::Link;
use ilc_proto::{AxisStatus, Message, StatusRequest};

use crate::connect::{self, require_server};
use crate::format::{age, rms, table};
use crate::Error;

const HEADER: [&str; 11] = [
    "AXIS",
    "LAW",
    "ITER",
    "LAST_E_RMS",
    "BEST_E_RMS",
    "E1",
    "E2",
    "E3",
    "PLANT",
    "LAST_SEEN",
    "STOPPED",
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
                s.iteration.to_string(),
                rms(s.last_e_rms),
                rms(s.best_e_rms),
                rms(s.stages.e1),
                rms(s.stages.e2),
                rms(s.stages.e3),
                if s.plant_online { "online" } else { "offline" }.to_string(),
                age(s.last_seen_unix_ms, now_ms),
                s.stopped.clone().unwrap_or_else(|| "-".to_string()),
            ]
        })
        .collect();
    table(&HEADER, &rows)
}

pub fn render_json(statuses: &[AxisStatus]) -> String {
    let mut text = serde_json::to_string_pretty(statuses).expect("status serialises to JSON");
    text.push('\n');
    text
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use ilc_proto::StageMeans;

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
        }
    }

    #[test]
    fn table_has_one_aligned_row_per_axis() {
        let mut y = status("y-long");
        y.plant_online = false;
        y.last_seen_unix_ms = None;
        y.stopped = Some("max trials".into());
        let text = render(&[status("x"), y], 4_000);
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines.len(), 3);
        assert_eq!(
            lines[0],
            "AXIS    LAW       ITER  LAST_E_RMS  BEST_E_RMS  E1        E2        E3  PLANT    LAST_SEEN  STOPPED"
        );
        assert_eq!(
            lines[1],
            "x       ag-mfiic  31    2.010e-2    1.990e-2    2.500e-1  2.070e-2  -   online   3s ago     -"
        );
        assert_eq!(
            lines[2],
            "y-long  ag-mfiic  31    2.010e-2    1.990e-2    2.500e-1  2.070e-2  -   offline  -          max trials"
        );
    }

    #[test]
    fn no_axes_says_so_and_json_round_trips() {
        assert_eq!(render(&[], 0), "no axes\n");
        let all = vec![status("x"), status("y")];
        let back: Vec<AxisStatus> = serde_json::from_str(&render_json(&all)).unwrap();
        assert_eq!(back, all);
    }
}
