//! The Prometheus endpoint (`metrics_listen`): what a plant's monitoring scrapes.
//!
//! Counted as it happens, for the life of the process (a restart starts them at 0, which
//! Prometheus' `rate` and `increase` expect): trials by outcome, refused conflicts and
//! requests refused as `busy` per axis, and the duration of every group commit. Read at each scrape: each served axis's
//! status (the same answer `ilc-client status` gets, so the two never disagree), the depth of
//! its request queue, the store's size and free disk as last measured ([`crate::disk`]), and
//! the process's resident memory.
//!
//! The body is the OpenMetrics text format, which Prometheus reads, from the
//! `prometheus-client` crate; axum serves it on `GET /metrics` and nothing else.

use std::net::SocketAddr;
use std::sync::atomic::AtomicU64;
use std::sync::Arc;
use std::time::Duration;

use axum::http::{header, StatusCode};
use axum::response::IntoResponse;
use prometheus_client::encoding::EncodeLabelSet;
use prometheus_client::metrics::counter::Counter;
use prometheus_client::metrics::family::Family;
use prometheus_client::metrics::gauge::Gauge;
use prometheus_client::metrics::histogram::{exponential_buckets, Histogram};
use prometheus_client::registry::{Registry as Exposition, Unit};
use tokio::sync::watch;
use tokio::task::JoinHandle;

use ilc_proto::{AxisStatus, TrialOutcome};

use crate::registry::Registry;
use crate::Error;

/// How long a scrape waits for an axis's status before leaving that axis out: an axis busy
/// with a long queue does not stall the whole scrape past Prometheus' own 10 s timeout.
const STATUS_WAIT: Duration = Duration::from_secs(2);

#[derive(Clone, Debug, Hash, PartialEq, Eq, EncodeLabelSet)]
struct AxisLabel {
    axis: String,
}

#[derive(Clone, Debug, Hash, PartialEq, Eq, EncodeLabelSet)]
struct TrialLabels {
    axis: String,
    outcome: &'static str,
}

/// The series counted as things happen; cheap to clone (each is shared).
#[derive(Clone)]
pub struct Counters {
    trials: Family<TrialLabels, Counter>,
    conflicts: Family<AxisLabel, Counter>,
    busy: Family<AxisLabel, Counter>,
    commit_seconds: Histogram,
}

impl Default for Counters {
    fn default() -> Counters {
        Counters {
            trials: Family::default(),
            conflicts: Family::default(),
            busy: Family::default(),
            // 100 µs to 3.3 s: an fsync on a quiet SSD to a disk that has stalled.
            commit_seconds: Histogram::new(exponential_buckets(1e-4, 2.0, 16)),
        }
    }
}

impl Counters {
    /// A trial stored with this outcome.
    pub fn trial(&self, axis: &str, outcome: TrialOutcome) {
        let labels = TrialLabels {
            axis: axis.to_string(),
            outcome: outcome_name(outcome),
        };
        self.trials.get_or_create(&labels).inc();
    }

    /// A conflicting report refused (and its count stored).
    pub fn conflict(&self, axis: &str) {
        self.conflicts.get_or_create(&axis_label(axis)).inc();
    }

    /// A trial-key request refused because the axis's queue was full.
    pub fn busy(&self, axis: &str) {
        self.busy.get_or_create(&axis_label(axis)).inc();
    }

    /// Every outcome, the conflicts and the busy refusals of a served axis as series, at 0 until they happen: an
    /// alert's `increase()` sees a first trip only if the series was there before it.
    fn zeros(&self, axis: &str) {
        for labels in trial_labels(axis) {
            self.trials.get_or_create(&labels).inc_by(0);
        }
        self.conflicts.get_or_create(&axis_label(axis)).inc_by(0);
        self.busy.get_or_create(&axis_label(axis)).inc_by(0);
    }

    /// A removed axis's series go with it.
    pub fn forget(&self, axis: &str) {
        for labels in trial_labels(axis) {
            self.trials.remove(&labels);
        }
        self.conflicts.remove(&axis_label(axis));
        self.busy.remove(&axis_label(axis));
    }

    /// One group commit, successful or not, took `elapsed`.
    pub fn commit(&self, elapsed: Duration) {
        self.commit_seconds.observe(elapsed.as_secs_f64());
    }
}

fn axis_label(axis: &str) -> AxisLabel {
    AxisLabel {
        axis: axis.to_string(),
    }
}

/// The labels of every outcome of `axis`.
fn trial_labels(axis: &str) -> impl Iterator<Item = TrialLabels> + '_ {
    OUTCOMES.into_iter().map(move |outcome| TrialLabels {
        axis: axis.to_string(),
        outcome: outcome_name(outcome),
    })
}

const OUTCOMES: [TrialOutcome; 5] = [
    TrialOutcome::Learned,
    TrialOutcome::Tripped,
    TrialOutcome::Held,
    TrialOutcome::Restarted,
    TrialOutcome::Failed,
];

fn outcome_name(outcome: TrialOutcome) -> &'static str {
    match outcome {
        TrialOutcome::Learned => "learned",
        TrialOutcome::Tripped => "tripped",
        TrialOutcome::Held => "held",
        TrialOutcome::Restarted => "restarted",
        TrialOutcome::Failed => "failed",
    }
}

/// What one scrape reads besides the counters.
struct Snapshot {
    axes: Vec<(AxisStatus, usize)>,
    disk: Option<crate::disk::Usage>,
    rss_bytes: Option<u64>,
}

/// The exposition of `counters` and `snapshot`, as served.
fn render(counters: &Counters, snapshot: &Snapshot) -> Result<String, std::fmt::Error> {
    for (status, _) in &snapshot.axes {
        counters.zeros(&status.id);
    }
    let mut reg = Exposition::default();
    reg.register(
        "ilc_trials",
        "Trials stored, by axis and outcome",
        counters.trials.clone(),
    );
    reg.register(
        "ilc_conflicts",
        "Reports refused as conflicts (another y for a recorded trial)",
        counters.conflicts.clone(),
    );
    reg.register(
        "ilc_busy",
        "Trial-key requests refused as busy (the axis queue was full)",
        counters.busy.clone(),
    );
    reg.register_with_unit(
        "ilc_commit_duration",
        "Duration of each group commit of the state store",
        Unit::Seconds,
        counters.commit_seconds.clone(),
    );
    let float = || Family::<AxisLabel, Gauge<f64, AtomicU64>>::default();
    let (last, best) = (float(), float());
    let [iteration, held, online, stopped, queue]: [Family<AxisLabel, Gauge>; 5] =
        Default::default();
    for (status, depth) in &snapshot.axes {
        let label = axis_label(&status.id);
        if let Some(v) = status.last_e_rms {
            last.get_or_create(&label).set(v);
        }
        if let Some(v) = status.best_e_rms {
            best.get_or_create(&label).set(v);
        }
        let set = |family: &Family<AxisLabel, Gauge>, v: i64| {
            family.get_or_create(&label).set(v);
        };
        set(&iteration, clamp(status.iteration));
        set(&held, i64::from(status.held.is_some()));
        set(&online, i64::from(status.plant_online));
        set(&stopped, i64::from(status.stopped.is_some()));
        set(&queue, clamp(*depth as u64));
    }
    reg.register(
        "ilc_axis_e_rms_last",
        "E_rms of the axis's last trial",
        last,
    );
    reg.register("ilc_axis_e_rms_best", "Best E_rms of the axis's run", best);
    reg.register(
        "ilc_axis_iteration",
        "The axis's last accepted trial in its run",
        iteration,
    );
    reg.register("ilc_axis_held", "1 while the axis is held", held);
    reg.register(
        "ilc_axis_plant_online",
        "1 while a plant's liveliness token for the axis is present",
        online,
    );
    reg.register(
        "ilc_axis_stopped",
        "1 once the axis stopped learning",
        stopped,
    );
    reg.register(
        "ilc_axis_queue_depth",
        "Requests waiting in the axis's queue",
        queue,
    );
    let gauge = |v: u64| {
        let g = Gauge::<i64>::default();
        g.set(clamp(v));
        g
    };
    reg.register(
        "ilc_axes",
        "Axes whose status this scrape read",
        gauge(snapshot.axes.len() as u64),
    );
    if let Some(disk) = snapshot.disk {
        reg.register_with_unit(
            "ilc_store",
            "Size of the state store's file",
            Unit::Bytes,
            gauge(disk.file_bytes),
        );
        reg.register_with_unit(
            "ilc_disk_free",
            "Space left on the state store's disk",
            Unit::Bytes,
            gauge(disk.free_bytes),
        );
    }
    if let Some(rss) = snapshot.rss_bytes {
        reg.register_with_unit(
            "process_resident_memory",
            "Resident memory of the server process",
            Unit::Bytes,
            gauge(rss),
        );
    }
    let mut body = String::new();
    prometheus_client::encoding::text::encode(&mut body, &reg)?;
    Ok(body)
}

fn clamp(v: u64) -> i64 {
    i64::try_from(v).unwrap_or(i64::MAX)
}

/// The endpoint, serving until the server stops.
pub struct Endpoint {
    addr: SocketAddr,
    task: JoinHandle<()>,
}

impl Endpoint {
    /// Where it listens, with the real port.
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// Resolves once it has stopped (after `stop` turned true).
    pub async fn stopped(self) {
        let _ = self.task.await;
    }
}

/// What the scrape handler reads.
struct Source {
    registry: Arc<Registry>,
    counters: Counters,
    disk: crate::disk::Shared,
}

/// Listens on `addr`: done before the server touches the network, so that an address it
/// cannot have stops it first.
pub(crate) async fn bind(addr: SocketAddr) -> Result<tokio::net::TcpListener, Error> {
    tokio::net::TcpListener::bind(addr)
        .await
        .map_err(|source| Error::Metrics {
            addr: addr.to_string(),
            source,
        })
}

/// Serves `GET /metrics` on `listener` until `stop` turns true. Anywhere but loopback it
/// says that anyone who reaches it can read every axis's figures.
pub(crate) fn serve(
    listener: tokio::net::TcpListener,
    registry: Arc<Registry>,
    counters: Counters,
    disk: crate::disk::Shared,
    mut stop: watch::Receiver<bool>,
) -> Result<Endpoint, Error> {
    let addr = listener.local_addr().map_err(|source| Error::Metrics {
        addr: "(the bound socket)".into(),
        source,
    })?;
    if !addr.ip().is_loopback() {
        tracing::warn!(
            %addr,
            "metrics on a non-loopback address: anyone who reaches it can read every axis's \
             figures (they are read-only)"
        );
    }
    let source = Arc::new(Source {
        registry,
        counters,
        disk,
    });
    let app = axum::Router::new()
        .route("/metrics", axum::routing::get(scrape))
        .with_state(source);
    let task = tokio::spawn(async move {
        let stopped = async move {
            let _ = stop.wait_for(|s| *s).await;
        };
        if let Err(e) = axum::serve(listener, app)
            .with_graceful_shutdown(stopped)
            .await
        {
            tracing::error!(%addr, "the metrics endpoint stopped: {e}");
        }
    });
    tracing::info!(%addr, "metrics on http://{addr}/metrics");
    Ok(Endpoint { addr, task })
}

async fn scrape(
    axum::extract::State(source): axum::extract::State<Arc<Source>>,
) -> axum::response::Response {
    let snapshot = snapshot(&source).await;
    match render(&source.counters, &snapshot) {
        Ok(body) => (
            [(
                header::CONTENT_TYPE,
                "application/openmetrics-text; version=1.0.0; charset=utf-8",
            )],
            body,
        )
            .into_response(),
        Err(_) => (StatusCode::INTERNAL_SERVER_ERROR, "encoding failed").into_response(),
    }
}

/// Every served axis's status, asked of all at once, each with its queue's depth; an axis
/// that does not answer within [`STATUS_WAIT`] is left out of this scrape.
async fn snapshot(source: &Source) -> Snapshot {
    let mut asked = tokio::task::JoinSet::new();
    for (_, handle) in source.registry.all() {
        asked.spawn(async move {
            let depth = handle.queue_depth();
            let status = tokio::time::timeout(STATUS_WAIT, handle.status()).await;
            status.ok().and_then(Result::ok).map(|s| (s, depth))
        });
    }
    let mut axes = Vec::new();
    while let Some(answer) = asked.join_next().await {
        if let Ok(Some(axis)) = answer {
            axes.push(axis);
        }
    }
    axes.sort_by(|a, b| a.0.id.cmp(&b.0.id));
    let disk = *source.disk.lock().unwrap_or_else(|p| p.into_inner());
    Snapshot {
        axes,
        disk,
        rss_bytes: resident_bytes(),
    }
}

/// VmRSS of /proc/self/status; `None` where there is no such file (not Linux).
fn resident_bytes() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmRSS:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn body(counters: &Counters) -> String {
        let empty = Snapshot {
            axes: Vec::new(),
            disk: None,
            rss_bytes: None,
        };
        render(counters, &empty).unwrap()
    }

    #[test]
    fn a_removed_axis_takes_its_counts_with_it_and_leaves_the_others() {
        let counters = Counters::default();
        counters.trial("a", TrialOutcome::Learned);
        counters.trial("a", TrialOutcome::Learned);
        counters.trial("b", TrialOutcome::Tripped);
        counters.conflict("a");
        counters.busy("a");
        let before = body(&counters);
        assert!(before.contains("ilc_trials_total{axis=\"a\",outcome=\"learned\"} 2\n"));
        assert!(before.contains("ilc_trials_total{axis=\"b\",outcome=\"tripped\"} 1\n"));
        assert!(before.contains("ilc_conflicts_total{axis=\"a\"} 1\n"));
        assert!(before.contains("ilc_busy_total{axis=\"a\"} 1\n"));

        counters.forget("a");
        let after = body(&counters);
        assert!(!after.contains("axis=\"a\""), "{after}");
        assert!(after.contains("ilc_trials_total{axis=\"b\",outcome=\"tripped\"} 1\n"));
    }

    #[test]
    fn every_outcome_of_a_served_axis_is_a_series_from_the_first_scrape() {
        let counters = Counters::default();
        counters.zeros("a");
        let text = body(&counters);
        for outcome in OUTCOMES {
            let line = format!(
                "ilc_trials_total{{axis=\"a\",outcome=\"{}\"}} 0\n",
                outcome_name(outcome)
            );
            assert!(text.contains(&line), "{line} missing from {text}");
        }
        assert!(text.contains("ilc_conflicts_total{axis=\"a\"} 0\n"));
        assert!(text.contains("ilc_busy_total{axis=\"a\"} 0\n"));
    }

    #[test]
    fn a_commits_duration_lands_in_its_bucket() {
        let counters = Counters::default();
        counters.commit(Duration::from_micros(300));
        let text = body(&counters);
        assert!(text.contains("ilc_commit_duration_seconds_bucket{le=\"0.0002\"} 0\n"));
        assert!(text.contains("ilc_commit_duration_seconds_bucket{le=\"0.0004\"} 1\n"));
        assert!(text.contains("ilc_commit_duration_seconds_count 1\n"));
        assert!(text.ends_with("# EOF\n"));
    }
}
