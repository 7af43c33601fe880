//! `ilc-client watch`: one line per trial as the server publishes progress, plus a line
//! when a plant comes or goes.

use std::io::Write;

use ilc_link::{Link, QuietFifo};
use ilc_proto::{codec, Message, Progress};
use zenoh::sample::SampleKind;

use crate::connect::require_server;
use crate::format::rms;
use crate::Error;

/// Prints progress of `axis` (every axis if `None`) until `count` trial lines were printed,
/// or forever.
pub async fn run(link: &Link, axis: Option<&str>, count: Option<u64>) -> Result<(), Error> {
    let keys = link.keys();
    if let Some(axis) = axis {
        ilc_proto::validate_axis_id(axis).map_err(|e| Error::Input(e.to_string()))?;
    }
    let zenoh_err = |what: String| {
        move |e: zenoh::Error| {
            Error::Link(ilc_link::Error::Zenoh {
                what,
                reason: e.to_string(),
            })
        }
    };
    let progress_key = axis.map_or_else(|| keys.progress_all(), |a| keys.progress(a));
    let plant_key = axis.map_or_else(|| keys.plant_tokens(), |a| keys.plant_token(a));
    // Both stop receiving while samples may still arrive: at --count, Ctrl-C, or when the
    // caller drops this future (the demo does once its plants are done).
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

    let mut printed = 0;
    let mut stdout = std::io::stdout();
    while count.is_none_or(|c| printed < c) {
        let line = tokio::select! {
            sample = progress.recv_async() => {
                let Ok(sample) = sample else { break };
                match codec::decode(&sample.payload().to_bytes()) {
                    Ok(Message::Progress(p)) => {
                        printed += 1;
                        progress_line(&p)
                    }
                    Ok(other) => {
                        tracing::warn!(key = %sample.key_expr(), got = other.name(), "not a Progress; ignored");
                        continue;
                    }
                    Err(e) => {
                        tracing::warn!(key = %sample.key_expr(), error = %e, "undecodable progress; ignored");
                        continue;
                    }
                }
            }
            sample = plants.recv_async() => {
                let Ok(sample) = sample else { break };
                let Some(id) = keys.axis_of(sample.key_expr().as_str()) else { continue };
                plant_line(id, sample.kind() == SampleKind::Put)
            }
        };
        writeln!(stdout, "{line}")
            .and_then(|()| stdout.flush())
            .map_err(Error::output)?;
    }
    Ok(())
}

/// `axis=x trial=12 e_rms=2.010e-2 e_rms_clean=- gain=8.333e-2 bins=999`; a law that is not
/// per-bin ends the line at `e_rms_clean`.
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
    line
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
    }
}
