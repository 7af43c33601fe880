//! What the server's test binaries share: a plant and a history look-up.

use ilc_link::Link;
use ilc_proto::{HistoryRequest, Message, NextInput, TrialReport};

/// A plant y = 0.5·u, which every law these tests use inverts.
pub fn plant(input: &NextInput) -> TrialReport {
    TrialReport {
        axis: input.axis.clone(),
        iteration: input.iteration,
        y: input.u.iter().map(|u| 0.5 * u).collect(),
        y_clean: None,
        drive: None,
    }
}

/// The iterations axis `axis`'s history holds, asked over the wire.
#[allow(dead_code)] // each test binary compiles this module; not every one asks
pub async fn history_iterations(link: &Link, axis: &str) -> Vec<u64> {
    let request = HistoryRequest {
        axis: axis.into(),
        from: 1,
        to: None,
        run: None,
    };
    match link
        .request(&link.keys().history(axis), &request.into())
        .await
    {
        Ok(Message::History(h)) => h.records.iter().map(|r| r.iteration).collect(),
        other => panic!("expected a History, got {other:?}"),
    }
}
