//! What the server's test binaries share: a plant, a history look-up, and the next trial of
//! a stored axis committed as the server commits it.

use ilc_link::Link;
use ilc_proto::codec::encode_value;
use ilc_proto::{HistoryRequest, Message, NextInput, TrialReport};
use ilc_server::axis::{Axis, Outcome};
use ilc_server::store::{encode_signals, Store, Write};

/// A plant y = 0.5·u, which every law these tests use inverts.
pub fn plant(input: &NextInput) -> TrialReport {
    TrialReport {
        axis: input.axis.clone(),
        iteration: input.iteration,
        y: input.u.iter().map(|u| 0.5 * u).collect(),
        y_clean: None,
        drive: None,
        task: None,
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

/// Restores axis `id` from `store`, has it learn its next trial from [`plant`] and commits
/// that trial as the server does (record, signals, axis): the trial is accepted, the axis
/// moves on by one, and the trial's signals read back.
#[allow(dead_code)] // only the store-upgrade tests take a stored axis on
pub fn learns_on(store: &Store, id: &str) {
    let stored = store.axis(id).unwrap().unwrap();
    let mut axis = Axis::restore(&stored).unwrap();
    let next = axis.current().iteration;
    let report = plant(axis.current());
    let Outcome::Accepted { record, .. } = axis.handle_report(&report, 1).unwrap() else {
        panic!("trial {next} of {id} was not new")
    };
    let writes = [
        Write::Trial {
            axis: id.into(),
            run: axis.run(),
            iteration: record.iteration,
            record: encode_value(&record).unwrap(),
        },
        Write::Signals {
            axis: id.into(),
            run: axis.run(),
            iteration: record.iteration,
            signals: encode_signals(axis.driven_input(), &report.y, None).unwrap(),
        },
        Write::Axis {
            id: id.into(),
            stored: axis.stored().unwrap(),
        },
    ];
    store.commit(&writes, true).unwrap();
    assert_eq!(axis.current().iteration, next + 1, "{id}");
    let kept = store.signals(id, axis.run(), next).unwrap().unwrap();
    assert_eq!(kept.y, report.y, "{id}");
}
