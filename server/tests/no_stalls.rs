//! No peer stalls another: a peer that stops reading, heavy learning on other axes and
//! connections that never finish their handshake leave a healthy axis's round trips fast.
//! The server runs in-process on loopback; every figure is printed for the record.

mod common;

use std::io::{Read, Write};
use std::net::{TcpListener, TcpStream};
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use common::plant;
use ilc_link::{Link, LinkConfig};
use ilc_proto::{
    AxisConfig, ErrorCode, ExportRequest, InputRequest, Limits, Message, NextInput, ReferenceSpec,
    StageBounds, StopRule, SweepEnd,
};
use ilc_server::{Durability, Server, ServerConfig};

fn axis_config(id: &str, n: usize) -> AxisConfig {
    AxisConfig {
        id: id.into(),
        law: ilc_core::law::grammar::preset("ag-mfiic").unwrap(),
        reference: ReferenceSpec::Chirp {
            amplitude: 1.0,
            f0: 0.0,
            f1: 50.0,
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

fn server_config(dir: &Path, axes: Vec<AxisConfig>) -> ServerConfig {
    let mut config = ServerConfig::embedded_default();
    config.link = LinkConfig::listener("tcp/127.0.0.1:0");
    config.state_dir = dir.to_path_buf();
    config.axes = axes;
    // The round trips measured are the server's and the network's, not the disk's.
    config.durability = Durability::Relaxed;
    config
}

async fn client(endpoint: &str) -> Link {
    Link::open(LinkConfig::client(endpoint)).await.unwrap()
}

async fn next_input(link: &Link, msg: Message) -> NextInput {
    let key = match &msg {
        Message::TrialReport(r) => link.keys().trial(&r.axis),
        Message::InputRequest(r) => link.keys().trial(&r.axis),
        _ => unreachable!("only trial-key messages here"),
    };
    match link.request(&key, &msg).await {
        Ok(Message::NextInput(n)) => n,
        other => panic!("expected NextInput, got {other:?}"),
    }
}

/// The figures of one test would be another's load: they run one at a time.
static ONE_AT_A_TIME: tokio::sync::Mutex<()> = tokio::sync::Mutex::const_new(());

/// A trial every few ms, as a fast plant would drive them; not a loop that takes a core.
const TRIAL_PERIOD: Duration = Duration::from_millis(5);

/// Round trips (trial report to next input) of axis `axis` for `period`, in ms.
async fn round_trips(link: &Link, input: &mut NextInput, period: Duration) -> Vec<f64> {
    let mut out = Vec::new();
    let end = Instant::now() + period;
    while Instant::now() < end {
        tokio::time::sleep(TRIAL_PERIOD).await;
        let sent = Instant::now();
        let report = Message::from(plant(input));
        let key = link.keys().trial(&input.axis);
        // A report that got no reply is sent again, as a plant would; the round trip counts
        // from the first send.
        loop {
            match link.request(&key, &report).await {
                Ok(Message::NextInput(next)) => {
                    *input = next;
                    break;
                }
                Err(ilc_link::Error::NoReply { .. }) => continue,
                other => panic!("expected NextInput, got {other:?}"),
            }
        }
        out.push(sent.elapsed().as_secs_f64() * 1e3);
    }
    out
}

/// The 99th percentile and the largest of `ms`.
fn p99_max(ms: &[f64]) -> (f64, f64) {
    let mut sorted = ms.to_vec();
    sorted.sort_by(f64::total_cmp);
    let p99 = sorted[(sorted.len() * 99).div_ceil(100) - 1];
    (p99, *sorted.last().unwrap())
}

fn load() -> String {
    std::fs::read_to_string("/proc/loadavg").unwrap_or_default()
}

/// A TCP relay between a client and the server whose server-to-client direction can stop:
/// from then on it reads nothing the server sends, as a peer whose process stopped reading,
/// while the client's own bytes (its keep-alives among them) still reach the server.
struct StallingRelay {
    endpoint: String,
    stalled: Arc<AtomicBool>,
}

impl StallingRelay {
    fn start(server: &str) -> StallingRelay {
        let server = server.strip_prefix("tcp/").unwrap().to_string();
        let listener = TcpListener::bind("127.0.0.1:0").unwrap();
        let endpoint = format!("tcp/{}", listener.local_addr().unwrap());
        let stalled = Arc::new(AtomicBool::new(false));
        let stall = stalled.clone();
        std::thread::spawn(move || {
            for client in listener.incoming() {
                let Ok(client) = client else { return };
                let Ok(upstream) = TcpStream::connect(&server) else {
                    return;
                };
                let (c, u) = (client.try_clone().unwrap(), upstream.try_clone().unwrap());
                std::thread::spawn(move || relay(c, u, None));
                let stall = stall.clone();
                std::thread::spawn(move || relay(upstream, client, Some(stall)));
            }
        });
        StallingRelay { endpoint, stalled }
    }

    fn stop_reading(&self) {
        self.stalled.store(true, Ordering::SeqCst);
    }
}

/// Copies `from` to `to` until either closes; with `stall` set, stops reading `from`.
fn relay(mut from: TcpStream, mut to: TcpStream, stall: Option<Arc<AtomicBool>>) {
    let mut buf = vec![0u8; 64 * 1024];
    loop {
        while stall.as_ref().is_some_and(|s| s.load(Ordering::SeqCst)) {
            std::thread::sleep(Duration::from_millis(50));
        }
        match from.read(&mut buf) {
            Ok(0) | Err(_) => break,
            Ok(n) => {
                if to.write_all(&buf[..n]).is_err() {
                    break;
                }
            }
        }
    }
    let _ = to.shutdown(std::net::Shutdown::Both);
}

/// Sends `msg` to `key`; whether a reply comes does not matter here.
async fn ask(link: Arc<Link>, key: String, msg: Message) {
    let _ = link.request(&key, &msg).await;
}

/// A peer whose link stops reading, with large replies on their way to it (exports, input
/// requests and a trial of its own axis, so that the front, the axis tasks and the committer
/// all have something to send it), while another axis runs its trial loop.
#[tokio::test(flavor = "multi_thread")]
async fn a_peer_that_stops_reading_does_not_slow_another_axis() {
    let _alone = ONE_AT_A_TIME.lock().await;
    const WIDE: usize = 1 << 17; // 1 MiB of input per reply
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(server_config(
        dir.path(),
        vec![axis_config("healthy", 2000), axis_config("wide", WIDE)],
    ))
    .await
    .unwrap();
    let endpoint = server.locators()[0].clone();
    let healthy = client(&endpoint).await;
    let mut input = next_input(
        &healthy,
        InputRequest {
            axis: "healthy".into(),
            task: None,
        }
        .into(),
    )
    .await;
    let before = round_trips(&healthy, &mut input, Duration::from_secs(3)).await;

    let relay = StallingRelay::start(&endpoint);
    let slow = Arc::new(client(&relay.endpoint).await);
    let wide = next_input(
        &slow,
        InputRequest {
            axis: "wide".into(),
            task: None,
        }
        .into(),
    )
    .await;
    relay.stop_reading();
    // Exports fill the link first, then the committer and the axis task have a reply for it.
    let mut in_flight = tokio::task::JoinSet::new();
    let export = Message::from(ExportRequest {
        axis: "wide".into(),
        task: None,
    });
    for msg in std::iter::repeat_n(export, 24) {
        in_flight.spawn(ask(slow.clone(), slow.keys().export("wide"), msg));
    }
    tokio::time::sleep(Duration::from_secs(1)).await;
    let report = Message::from(plant(&wide));
    in_flight.spawn(ask(slow.clone(), slow.keys().trial("wide"), report));
    tokio::time::sleep(Duration::from_millis(200)).await;
    let wide_input = Message::from(InputRequest {
        axis: "wide".into(),
        task: None,
    });
    for msg in std::iter::repeat_n(wide_input, 4) {
        in_flight.spawn(ask(slow.clone(), slow.keys().trial("wide"), msg));
    }
    let during = round_trips(&healthy, &mut input, Duration::from_secs(15)).await;

    let (p99_before, max_before) = p99_max(&before);
    let (p99, max) = p99_max(&during);
    println!(
        "healthy axis round trips: before the stall {} rounds, p99 {p99_before:.1} ms, max \
         {max_before:.1} ms; with a peer that stopped reading {} rounds, p99 {p99:.1} ms, \
         max {max:.1} ms; load {}",
        before.len(),
        during.len(),
        load()
    );
    assert!(
        p99 < 100.0,
        "healthy axis's round-trip p99 {p99:.1} ms (max {max:.1} ms) with a peer that stopped \
         reading; the bound is 100 ms"
    );
    // Before replies left the committer, one round waited 11.5 s for the slow peer. Zenoh's
    // own routing may still wait for it until it closes its session (`wait_before_close`,
    // 1 s): 1.9 s at most at a load of 13.
    assert!(
        max < 3000.0,
        "a healthy axis's round trip took {max:.1} ms with a peer that stopped reading"
    );
    in_flight.abort_all();
    healthy.close().await.unwrap();
    server.shutdown().await.unwrap();
}

/// Heavy learning on two large axes with a fine slew limit leaves a small axis's round trips
/// fast: their steps run on the learning pool, not on the workers the small axis needs.
#[tokio::test(flavor = "multi_thread")]
async fn heavy_learning_does_not_slow_a_small_axis() {
    let _alone = ONE_AT_A_TIME.lock().await;
    const HEAVY: usize = 1 << 18;
    let heavy = |id: &str| AxisConfig {
        limits: Limits {
            max_slew: Some(1e-4),
            ..Limits::default()
        },
        ..axis_config(id, HEAVY)
    };
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(server_config(
        dir.path(),
        vec![
            axis_config("small", 2000),
            heavy("heavy-a"),
            heavy("heavy-b"),
        ],
    ))
    .await
    .unwrap();
    let endpoint = server.locators()[0].clone();
    let small = client(&endpoint).await;
    let mut input = next_input(
        &small,
        InputRequest {
            axis: "small".into(),
            task: None,
        }
        .into(),
    )
    .await;
    let before = round_trips(&small, &mut input, Duration::from_secs(3)).await;

    let mut learning = tokio::task::JoinSet::new();
    for id in ["heavy-a", "heavy-b"] {
        // A heavy trial takes seconds, two of them on one permit longer still.
        let link = Link::open(LinkConfig {
            timeout: Duration::from_secs(120),
            ..LinkConfig::client(&endpoint)
        })
        .await
        .unwrap();
        learning.spawn(async move {
            let mut input = next_input(
                &link,
                InputRequest {
                    axis: id.into(),
                    task: None,
                }
                .into(),
            )
            .await;
            let mut steps = Vec::new();
            for _ in 0..2 {
                let sent = Instant::now();
                input = next_input(&link, plant(&input).into()).await;
                steps.push(sent.elapsed().as_secs_f64());
            }
            steps
        });
    }
    let mut during = Vec::new();
    while !learning.is_empty() {
        during.extend(round_trips(&small, &mut input, Duration::from_millis(500)).await);
        while let Some(steps) = learning.try_join_next() {
            println!("heavy axis trials took {:?} s", steps.unwrap());
        }
    }
    let (p99_before, max_before) = p99_max(&before);
    let (p99, max) = p99_max(&during);
    println!(
        "small axis round trips: alone {} rounds, p99 {p99_before:.1} ms, max \
         {max_before:.1} ms; while two N = 2^18 axes learn {} rounds, p99 {p99:.1} ms, max \
         {max:.1} ms; load {}",
        before.len(),
        during.len(),
        load()
    );
    // Inline, each heavy step held a worker for its whole 10-20 s (at this load), and two
    // held both. What is left is CPU: the pool takes one of the two cores, the heavy
    // axes' commits share the committer, and other work on the machine shares the rest.
    assert!(
        max < 2000.0,
        "a small axis's round trip took {max:.1} ms while heavy axes learned"
    );
    assert!(
        p99 < 250.0,
        "small axis's round-trip p99 {p99:.1} ms (max {max:.1} ms) while heavy axes learn; \
         the bound is 250 ms"
    );
    small.close().await.unwrap();
    server.shutdown().await.unwrap();
}

/// While an axis learns a slow trial, a burst of input requests finds its queue full: those
/// past the queue are answered `busy` at once (not kept waiting, each with its query), the
/// rest get the next input once the trial is learned, none is lost, and a busy request sent
/// again is taken.
#[tokio::test(flavor = "multi_thread")]
async fn a_full_axis_queue_answers_busy_and_loses_nothing() {
    let _alone = ONE_AT_A_TIME.lock().await;
    const BURST: usize = 150;
    // A slew-bound projection of 2^17 samples: a trial of about a second on an idle machine
    // here, far longer than the burst takes to arrive.
    let slow = AxisConfig {
        limits: Limits {
            max_slew: Some(1e-4),
            ..Limits::default()
        },
        ..axis_config("slow", 1 << 17)
    };
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(server_config(dir.path(), vec![slow]))
        .await
        .unwrap();
    let endpoint = server.locators()[0].clone();
    let link = Arc::new(
        Link::open(LinkConfig {
            timeout: Duration::from_secs(120),
            ..LinkConfig::client(&endpoint)
        })
        .await
        .unwrap(),
    );
    let request = Message::from(InputRequest {
        axis: "slow".into(),
        task: None,
    });
    let first = next_input(&link, request.clone()).await;
    let learning = {
        let (link, report) = (link.clone(), Message::from(plant(&first)));
        tokio::spawn(async move { next_input(&link, report).await })
    };
    // The report is in the queue, and its step under way, before the burst.
    tokio::time::sleep(Duration::from_millis(100)).await;
    let key = link.keys().trial("slow");
    let mut burst = tokio::task::JoinSet::new();
    for _ in 0..BURST {
        let (link, key, request) = (link.clone(), key.clone(), request.clone());
        burst.spawn(async move { link.request(&key, &request).await });
    }
    let (mut inputs, mut busy) = (0, 0);
    while let Some(answer) = burst.join_next().await {
        match answer.unwrap() {
            Ok(Message::NextInput(next)) => {
                assert_eq!(next.iteration, 2, "queued behind the trial");
                inputs += 1;
            }
            Err(ilc_link::Error::Refused {
                code: ErrorCode::Busy,
                message,
            }) => {
                assert!(
                    message.contains("busy") && message.contains("slow"),
                    "{message}"
                );
                busy += 1;
            }
            other => panic!("expected NextInput or busy, got {other:?}"),
        }
    }
    let learned = learning.await.unwrap();
    println!(
        "{BURST} requests behind a slow trial: {inputs} queued and answered, {busy} busy; \
         load {}",
        load()
    );
    assert_eq!(learned.iteration, 2);
    assert_eq!(inputs + busy, BURST, "every request answered");
    // How many are queued depends on how soon the trial is learned (the queue drains then);
    // that some are refused while it is not does not.
    assert!(busy > 0, "the queue never filled: {inputs} answered");
    // Nothing changed for the refused ones: sent again, a request is taken.
    assert_eq!(next_input(&link, request).await, learned);
    server.shutdown().await.unwrap();
}

/// 100 connections that open TCP and send nothing, then a real client: it is served at once,
/// and the silent connections are closed after the accept timeout.
#[tokio::test(flavor = "multi_thread")]
async fn half_open_connections_do_not_lock_out_a_real_client() {
    let _alone = ONE_AT_A_TIME.lock().await;
    const SILENT: usize = 100;
    let dir = tempfile::tempdir().unwrap();
    let server = Server::start(server_config(dir.path(), vec![axis_config("x", 64)]))
        .await
        .unwrap();
    let endpoint = server.locators()[0].clone();
    let address = endpoint.strip_prefix("tcp/").unwrap().to_string();
    let opened = Instant::now();
    let mut silent: Vec<TcpStream> = (0..SILENT)
        .map(|_| TcpStream::connect(&address).unwrap())
        .collect();
    // Zenoh counts a connection as pending once its listener has taken it.
    tokio::time::sleep(Duration::from_millis(200)).await;

    let started = Instant::now();
    let link = client(&endpoint).await;
    let first = next_input(
        &link,
        InputRequest {
            axis: "x".into(),
            task: None,
        }
        .into(),
    )
    .await;
    let served = started.elapsed();
    assert_eq!(first.iteration, 1);

    let probe = silent.first_mut().unwrap();
    probe
        .set_read_timeout(Some(Duration::from_secs(20)))
        .unwrap();
    let mut byte = [0u8; 1];
    let read = probe.read(&mut byte);
    let closed = opened.elapsed();
    println!(
        "with {SILENT} silent connections a new client was served in {:.0} ms; the silent \
         ones were closed after {:.1} s; load {}",
        served.as_secs_f64() * 1e3,
        closed.as_secs_f64(),
        load()
    );
    assert!(
        served < Duration::from_secs(2),
        "a real client took {served:?} to be served behind {SILENT} silent connections"
    );
    let closed_by_server = match &read {
        Ok(n) => *n == 0,
        Err(e) => !matches!(
            e.kind(),
            std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
        ),
    };
    assert!(
        closed_by_server,
        "a silent connection was not closed by the server: {read:?} after {closed:?}"
    );
    assert!(
        closed < Duration::from_secs(5),
        "a silent connection stayed open {closed:?}; the accept timeout is {} ms",
        ilc_link::transport::ACCEPT_TIMEOUT_MS
    );
    link.close().await.unwrap();
    server.shutdown().await.unwrap();
}
