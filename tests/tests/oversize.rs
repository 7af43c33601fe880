//! A payload far over the protocol's limit is dropped by Zenoh as it arrives: the real
//! server's memory does not grow by its size, and the server keeps serving, its other clients
//! throughout and the sender once its session has reconnected.

use std::time::{Duration, Instant};

use ilc_link::{Link, LinkConfig};
use ilc_proto::{InputRequest, Message};
use ilc_tests::measure::proc_status_kb;
use ilc_tests::Rig;

const PAYLOAD_MB: usize = 300;

#[tokio::test(flavor = "multi_thread")]
async fn an_oversize_payload_is_not_buffered_and_the_server_keeps_serving() {
    let rig = Rig::new(&ilc_tests::axis_toml("x", "ag-mfiic", 2000)).unwrap();
    let server = rig.start_server().unwrap();
    let pid = server.child.id();
    let link = Link::open(LinkConfig::client(rig.endpoint()))
        .await
        .unwrap();
    // A second client, connected throughout.
    let other = Link::open(LinkConfig::client(rig.endpoint()))
        .await
        .unwrap();
    let key = link.keys().trial("x");
    let ask = Message::InputRequest(InputRequest {
        axis: "x".into(),
        task: None,
    });
    assert!(matches!(
        link.request(&key, &ask).await.unwrap(),
        Message::NextInput(_)
    ));
    // Writing 5 to clear_refs starts VmHWM (the peak RSS) again from the RSS now.
    std::fs::write(format!("/proc/{pid}/clear_refs"), "5").unwrap();
    let rss_before = proc_status_kb(pid, "VmHWM").unwrap();

    let payload = vec![7u8; PAYLOAD_MB * 1_000_000];
    let sent = Instant::now();
    let replies = link
        .session()
        .get(&key)
        .payload(payload)
        .timeout(Duration::from_secs(10))
        .await
        .unwrap();
    // Zenoh drops the message before the server sees it: no reply but Zenoh's own timeout.
    let reply = tokio::time::timeout(Duration::from_secs(15), replies.recv_async()).await;
    let answered = matches!(&reply, Ok(Ok(r)) if r.result().is_ok());
    let peak_growth_mb = (proc_status_kb(pid, "VmHWM").unwrap() as f64 - rss_before as f64) / 1e3;
    let kept_growth_mb = (proc_status_kb(pid, "VmRSS").unwrap() as f64 - rss_before as f64) / 1e3;
    println!(
        "a {PAYLOAD_MB} MB payload: server peak RSS +{peak_growth_mb:.0} MB, kept \
         +{kept_growth_mb:.0} MB, answered: {answered}, after {:.1} s",
        sent.elapsed().as_secs_f64()
    );
    assert!(!answered, "a {PAYLOAD_MB} MB query reached the server");
    assert!(
        peak_growth_mb < PAYLOAD_MB as f64 / 3.0,
        "the server's peak RSS grew by {peak_growth_mb:.0} MB for a {PAYLOAD_MB} MB payload"
    );

    // Everyone else is served straight away.
    let answered = other.request(&key, &ask).await.unwrap();
    assert!(matches!(answered, Message::NextInput(_)), "{answered:?}");
    // Zenoh closed the sender's transport on the oversize message: its session reconnects
    // and, like a plant, resends what went unanswered meanwhile.
    let started = Instant::now();
    let again = loop {
        match link.request(&key, &ask).await {
            Err(ilc_link::Error::NoReply { .. }) if started.elapsed() < Duration::from_secs(10) => {
                tokio::time::sleep(Duration::from_millis(100)).await;
            }
            other => break other.unwrap(),
        }
    };
    assert!(matches!(again, Message::NextInput(_)), "{again:?}");
    println!(
        "the sender's own session was served again after {:.2} s",
        started.elapsed().as_secs_f64()
    );
}
