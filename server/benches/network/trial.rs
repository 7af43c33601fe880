//! One trial's messages and store writes, made as the plant and the server make them.

use anyhow::bail;
use ilc_link::Link;
use ilc_proto::{
    codec, AxisConfig, Message, NextInput, ReferenceSpec, StageBounds, StopRule, SweepEnd,
    TrialRecord, TrialReport,
};
use ilc_server::axis::{Axis, Outcome};
use ilc_server::store::{encode_signals, Write};

pub fn axis_config(id: String, n: usize) -> AxisConfig {
    AxisConfig {
        id,
        law: ilc_core::law::grammar::preset("ag-mfiic").expect("a preset"),
        reference: ReferenceSpec::Chirp {
            amplitude: 1.0,
            f0: 0.0,
            f1: 100.0,
            n,
            sample_period: 1e-3,
            sweep_end: SweepEnd::TrialEnd,
        },
        stages: StageBounds::default(),
        stop: StopRule::default(),
        limits: Default::default(),
        guard: Default::default(),
        detector: None,
        units: None,
        input_units: None,
    }
}

/// A stand-in input of the right shape, for payload sizes.
pub fn input_of(n: usize) -> NextInput {
    let axis = Axis::create(axis_config("ax0".into(), n)).expect("a valid axis");
    axis.current().clone()
}

/// The plant: y = gain·u for the input it was given.
pub fn report_of(input: &NextInput, gain: f64) -> Message {
    TrialReport {
        axis: input.axis.clone(),
        iteration: input.iteration,
        y: input.u.iter().map(|u| gain * u).collect(),
        y_clean: None,
        drive: None,
        task: None,
    }
    .into()
}

/// Bytes one accepted trial puts in the store: its history record, its signals (kept by
/// default) and the axis state.
pub fn stored_bytes_per_trial(n: usize) -> anyhow::Result<usize> {
    let mut axis = Axis::create(axis_config("ax0".into(), n))?;
    let mut bytes = 0;
    for _ in 0..3 {
        let Message::TrialReport(report) = report_of(axis.current(), 0.9) else {
            unreachable!()
        };
        let Outcome::Accepted { record, .. } = axis.handle_report(&report, 0)? else {
            bail!("a fresh report was not learned");
        };
        let stored = axis.stored()?;
        let signals = encode_signals(axis.driven_input(), &report.y, None)?;
        bytes = codec::encode_value(&record)?.len()
            + signals.len()
            + stored.record.len()
            + stored.law.len();
    }
    Ok(bytes)
}

pub fn axis_write(axis: &Axis) -> anyhow::Result<Write> {
    Ok(Write::Axis {
        id: axis.id().to_string(),
        stored: axis.stored()?,
    })
}

/// The writes the server makes for one learned trial of `report` (signals kept, the
/// default).
pub fn trial_writes(
    axis: &Axis,
    record: &TrialRecord,
    report: &TrialReport,
) -> anyhow::Result<[Write; 3]> {
    Ok([
        Write::Trial {
            axis: axis.id().to_string(),
            run: axis.run(),
            iteration: record.iteration,
            record: codec::encode_value(record)?,
        },
        Write::Signals {
            axis: axis.id().to_string(),
            run: axis.run(),
            iteration: record.iteration,
            signals: encode_signals(axis.driven_input(), &report.y, report.drive.as_ref())?,
        },
        axis_write(axis)?,
    ])
}

/// One request on the trial key, answered with the next input.
pub async fn next(link: &Link, key: &str, msg: Message) -> anyhow::Result<NextInput> {
    match link.request(key, &msg).await? {
        Message::NextInput(n) => Ok(n),
        other => bail!("expected NextInput, got {}", other.name()),
    }
}
