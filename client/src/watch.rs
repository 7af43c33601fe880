//! `ilc-client watch`: one line per trial as the server publishes progress, plus a line
//! when an axis holds, resumes or is reset and when a plant comes or goes.
//!
//! Lines are `key=value` pairs in a fixed order, new keys appended, so scripts can grep them.

use std::io::Write;

use ilc_link::{Link, QuietFifo};
use ilc_proto::{codec, AxisEvent, EventNotice, Message, Progress, TrialOutcome};
use zenoh::handlers::IntoHandler;
use zenoh::sample::SampleKind;

use crate::connect::require_server;
use crate::format::{drive_status, outcome, rms};
use crate::Error;

/// What a watch line is about.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Kind {
    /// A trial's progress.
    Trial { axis: String, iteration: u64 },
    /// A hold, resume, reset, plant change or conflict.
    Event,
    /// A plant's liveliness token came (`online`) or went.
    Plant { axis: String, online: bool },
}

/// One line of `watch`, and what it is about.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Line {
    pub text: String,
    pub kind: Kind,
}

/// The progress and plant-presence subscriptions of one watch. Everything published after
/// [`subscribe`] returns is seen, so a caller that starts plants after it misses no line.
pub struct Watch {
    keys: ilc_proto::Keys,
    progress: Subscription,
    plants: Subscription,
}

type Subscription =
    zenoh::pubsub::Subscriber<<QuietFifo as IntoHandler<zenoh::sample::Sample>>::Handler>;

/// Subscribes to the progress of `axis` (every axis if `None`) and to its plants' presence,
/// once a server is there to publish it.
pub async fn subscribe(link: &Link, axis: Option<&str>) -> Result<Watch, Error> {
    let keys = link.keys();
    if let Some(axis) = axis {
        ilc_proto::validate_axis_id(axis).map_err(|e| Error::Input(e.to_string()))?;
    }
    let zenoh_err =
        |what: String| move |e: zenoh::Error| Error::Link(ilc_link::Error::zenoh(what, e));
    let progress_key = axis.map_or_else(|| keys.progress_all(), |a| keys.progress(a));
    let plant_key = axis.map_or_else(|| keys.plant_tokens(), |a| keys.plant_token(a));
    // Both stop receiving while samples may still arrive: at --count, Ctrl-C, or when the
    // caller drops the watch (the demo does once its plants are done).
    let progress = link
        .session()
        .declare_subscriber(&progress_key)
        .with(QuietFifo)
        .await
        .map_err(zenoh_err(format!("subscribe to {progress_key}")))?;
    let plants = link
        .session()
        .liveliness()
        .declare_subscriber(&plant_key)
        .with(QuietFifo)
        .await
        .map_err(zenoh_err(format!("subscribe to liveliness {plant_key}")))?;
    require_server(link).await?;
    Ok(Watch {
        keys: keys.clone(),
        progress,
        plants,
    })
}

/// What a watch saw, decoded: the dashboard keeps it, `watch` prints it as a [`Line`].
#[derive(Debug, Clone, PartialEq)]
pub enum Seen {
    Progress(Progress),
    Event(EventNotice),
    /// A plant's liveliness token came (`online`) or went.
    Plant {
        axis: String,
        online: bool,
    },
}

impl Seen {
    /// The `watch` line of it.
    pub fn line(&self) -> Line {
        match self {
            Seen::Progress(p) => Line {
                text: progress_line(p),
                kind: Kind::Trial {
                    axis: p.axis.clone(),
                    iteration: p.record.iteration,
                },
            },
            Seen::Event(notice) => Line {
                text: event_line(notice),
                kind: Kind::Event,
            },
            Seen::Plant { axis, online } => Line {
                text: plant_line(axis, *online),
                kind: Kind::Plant {
                    axis: axis.clone(),
                    online: *online,
                },
            },
        }
    }
}

impl Watch {
    /// The next line, or `None` once the session closes.
    pub async fn next(&mut self) -> Option<Line> {
        Some(self.next_seen().await?.line())
    }

    /// The next thing seen, or `None` once the session closes.
    pub async fn next_seen(&mut self) -> Option<Seen> {
        loop {
            tokio::select! {
                sample = self.progress.recv_async() => {
                    let sample = sample.ok()?;
                    match codec::decode(&sample.payload().to_bytes()) {
                        Ok(Message::Progress(p)) => return Some(Seen::Progress(p)),
                        Ok(Message::EventNotice(notice)) => return Some(Seen::Event(notice)),
                        Ok(other) => {
                            tracing::warn!(key = %sample.key_expr(), got = other.name(), "not a Progress or EventNotice; ignored");
                        }
                        Err(e) => {
                            tracing::warn!(key = %sample.key_expr(), error = %e, "undecodable progress; ignored");
                        }
                    }
                }
                sample = self.plants.recv_async() => {
                    let sample = sample.ok()?;
                    let Some(id) = self.keys.axis_of(sample.key_expr().as_str()) else { continue };
                    let online = sample.kind() == SampleKind::Put;
                    return Some(Seen::Plant { axis: id.to_string(), online });
                }
            }
        }
    }
}

/// Prints progress of `axis` (every axis if `None`) until `count` trial lines were printed,
/// or forever.
pub async fn run(link: &Link, axis: Option<&str>, count: Option<u64>) -> Result<(), Error> {
    let mut watch = subscribe(link, axis).await?;
    let mut printed = 0;
    let mut stdout = std::io::stdout();
    while count.is_none_or(|c| printed < c) {
        let Some(line) = watch.next().await else {
            break;
        };
        // Events are printed but not counted: --count is about trials.
        if matches!(line.kind, Kind::Trial { .. }) {
            printed += 1;
        }
        writeln!(stdout, "{}", line.text)
            .and_then(|()| stdout.flush())
            .map_err(Error::output)?;
    }
    Ok(())
}

/// `axis=x trial=12 e_rms=2.010e-2 e_rms_clean=- gain=8.333e-2 bins=999`; a law that is not
/// per-bin ends the line at `e_rms_clean`. A trial that was not learned adds `outcome=...`
/// (`outcome=failed` when its drive said it failed), one whose next input the limits changed
/// adds `clamped_samples=<samples moved> max_shift=<largest move>`, and one whose report carried a drive status adds
/// `drive_status=0x........`.
pub fn progress_line(p: &Progress) -> String {
    let r = &p.record;
    let mut line = format!(
        "axis={} trial={} e_rms={} e_rms_clean={}",
        p.axis,
        r.iteration,
        rms(Some(r.e_rms)),
        rms(r.e_rms_noise_free),
    );
    if let Some(g) = &r.gain {
        line.push_str(&format!(
            " gain={:.3e} bins={}",
            g.iteration_gain, g.bins_updated
        ));
    }
    if r.outcome != TrialOutcome::Learned {
        line.push_str(&format!(" outcome={}", outcome(r.outcome)));
    }
    if let Some(c) = &r.clamp {
        // How many samples the limits moved, and by how much at most: "clamped=2000" alone
        // read as a flag or a trial count.
        line.push_str(&format!(
            " clamped_samples={} max_shift={:.3e}",
            c.samples, c.max_shift
        ));
    }
    if r.drive_status.is_some() {
        line.push_str(&format!(" drive_status={}", drive_status(r.drive_status)));
    }
    line
}

/// `axis=x event=held trial=17 reason="diverged: ..." rollback_to=12` (no `rollback_to` when
/// the input stayed), `axis=x event=resumed iteration=18`, `axis=x event=reset archived_run=1`,
/// `axis=x event=plant-changed trial=502`, `axis=x event=conflict trial=5 conflicts=1` (a
/// second plant's report for trial 5 was refused).
pub fn event_line(n: &EventNotice) -> String {
    match &n.event {
        AxisEvent::Held(hold) => {
            let mut line = format!(
                "axis={} event=held trial={} reason={:?}",
                n.axis,
                hold.trial,
                hold.reason.to_string()
            );
            if let Some(best) = hold.rollback_to {
                line.push_str(&format!(" rollback_to={best}"));
            }
            line
        }
        AxisEvent::Resumed { iteration, .. } => {
            format!("axis={} event=resumed iteration={iteration}", n.axis)
        }
        AxisEvent::Reset { archived, .. } => {
            format!("axis={} event=reset archived_run={archived}", n.axis)
        }
        AxisEvent::PlantChanged { trial, .. } => {
            format!("axis={} event=plant-changed trial={trial}", n.axis)
        }
        AxisEvent::Conflict {
            trial, conflicts, ..
        } => format!(
            "axis={} event=conflict trial={trial} conflicts={conflicts}",
            n.axis
        ),
    }
}

/// `axis=x plant=online` or `axis=x plant=offline`
pub fn plant_line(axis: &str, online: bool) -> String {
    format!(
        "axis={axis} plant={}",
        if online { "online" } else { "offline" }
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::history::tests::record;
    use ilc_proto::{ClampSummary, Hold, HoldReason};

    #[test]
    fn one_stable_key_value_line_per_event() {
        let p = Progress {
            axis: "x".into(),
            record: record(12, 0.0201, Some(0.0123)),
        };
        assert_eq!(
            progress_line(&p),
            "axis=x trial=12 e_rms=2.010e-2 e_rms_clean=1.230e-2 gain=8.333e-2 bins=999"
        );
        assert_eq!(plant_line("y", false), "axis=y plant=offline");
        let mut plain = p.clone();
        plain.record.gain = None;
        assert_eq!(
            progress_line(&plain),
            "axis=x trial=12 e_rms=2.010e-2 e_rms_clean=1.230e-2"
        );
        plain.record.outcome = TrialOutcome::Held;
        plain.record.clamp = Some(ClampSummary {
            samples: 5,
            max_shift: 0.1,
            rms_shift: 0.01,
        });
        assert_eq!(
            progress_line(&plain),
            "axis=x trial=12 e_rms=2.010e-2 e_rms_clean=1.230e-2 outcome=held clamped_samples=5 \
             max_shift=1.000e-1"
        );
        let mut failed = plain.clone();
        failed.record.outcome = TrialOutcome::Failed;
        failed.record.clamp = None;
        failed.record.drive_status = Some(0x8001);
        assert_eq!(
            progress_line(&failed),
            "axis=x trial=12 e_rms=2.010e-2 e_rms_clean=1.230e-2 outcome=failed \
             drive_status=0x00008001"
        );
    }

    #[test]
    fn one_line_per_axis_event() {
        let notice = |event| EventNotice {
            axis: "x".into(),
            event,
        };
        let hold = Hold {
            reason: HoldReason::Diverged {
                e_rms: 0.9,
                best_e_rms: 0.1,
                diverge_factor: 3.0,
            },
            trial: 17,
            rollback_to: Some(12),
            unix_ms: 0,
        };
        assert_eq!(
            event_line(&notice(AxisEvent::Held(hold))),
            "axis=x event=held trial=17 \
             reason=\"diverged: E_rms 9.000e-1 > 3 x best 1.000e-1\" rollback_to=12"
        );
        let manual = Hold {
            reason: HoldReason::Manual,
            rollback_to: None,
            ..hold
        };
        assert_eq!(
            event_line(&notice(AxisEvent::Held(manual))),
            "axis=x event=held trial=17 reason=\"held by hand\""
        );
        assert_eq!(
            event_line(&notice(AxisEvent::Resumed {
                iteration: 18,
                unix_ms: 0
            })),
            "axis=x event=resumed iteration=18"
        );
        assert_eq!(
            event_line(&notice(AxisEvent::Reset {
                archived: 1,
                unix_ms: 0
            })),
            "axis=x event=reset archived_run=1"
        );
        assert_eq!(
            event_line(&notice(AxisEvent::PlantChanged {
                trial: 502,
                unix_ms: 0
            })),
            "axis=x event=plant-changed trial=502"
        );
        assert_eq!(
            event_line(&notice(AxisEvent::Conflict {
                trial: 5,
                conflicts: 1,
                unix_ms: 0
            })),
            "axis=x event=conflict trial=5 conflicts=1"
        );
    }
}
