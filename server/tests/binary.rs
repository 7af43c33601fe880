//! The `ilc-server` binary: prints its locator, serves, and exits cleanly on SIGTERM.

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::time::Duration;

use ilc_link::{Link, LinkConfig};
use ilc_proto::{AxisConfig, Message, ReferenceSpec, StageBounds, StopRule};

#[tokio::test(flavor = "multi_thread")]
async fn prints_its_locator_serves_and_stops_on_sigterm() {
    let dir = tempfile::tempdir().unwrap();
    let mut child = Command::new(env!("CARGO_BIN_EXE_ilc-server"))
        .args(["--listen", "tcp/127.0.0.1:0", "--state-dir"])
        .arg(dir.path())
        .env_remove("ILC_CONNECT")
        .env_remove("ILC_MODE")
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut line = String::new();
    BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    let locator = line
        .trim_end()
        .strip_prefix("ilc-server listening on ")
        .unwrap_or_else(|| panic!("unexpected first line {line:?}"))
        .to_string();
    assert!(locator.starts_with("tcp/127.0.0.1:") && !locator.ends_with(":0"));

    let mut config = LinkConfig::client(locator);
    config.timeout = Duration::from_secs(5);
    let link = Link::open(config).await.unwrap();
    let create = AxisConfig {
        id: "z".into(),
        law: ilc_core::law::grammar::preset("mfiic").unwrap(),
        reference: ReferenceSpec::paper_chirp(10.0),
        stages: StageBounds::default(),
        stop: StopRule::default(),
        limits: Default::default(),
        guard: Default::default(),
        detector: None,
        units: None,
        input_units: None,
    };
    let reply = link.request(&link.keys().admin(), &create.into()).await;
    assert!(matches!(reply, Ok(Message::AxisStatus(_))), "{reply:?}");
    link.close().await.unwrap();

    let killed = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(killed.success());
    let status = child.wait().unwrap();
    assert!(status.success(), "exit status {status}");
    // The axis created over the wire was stored, and the store was closed cleanly.
    let store = ilc_server::store::Store::open(dir.path()).unwrap();
    let ids: Vec<String> = store
        .axes()
        .unwrap()
        .into_iter()
        .map(|(id, _)| id)
        .collect();
    assert_eq!(ids, ["z"]);
}

#[test]
fn refuses_to_start_on_an_empty_store_file_and_leaves_it() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join(ilc_server::store::DB_FILE);
    std::fs::write(&file, b"").unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_ilc-server"))
        .args(["--listen", "tcp/127.0.0.1:0", "--state-dir"])
        .arg(dir.path())
        .env_remove("ILC_CONNECT")
        .env_remove("ILC_MODE")
        .stdin(Stdio::null())
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "started on an empty store: {stderr}");
    assert!(out.stdout.is_empty(), "it listened: {:?}", out.stdout);
    assert!(
        stderr.contains(&format!("{} is empty (0 bytes)", file.display())),
        "{stderr}"
    );
    assert_eq!(std::fs::metadata(&file).unwrap().len(), 0);
}

/// `store info` says what a real store holds per axis, `store compact` shrinks it, and either
/// refuses a directory with no store, naming it.
#[test]
fn store_info_and_compact_on_a_real_store() {
    let dir = tempfile::tempdir().unwrap();
    let fixture = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/v4-store")
        .join(ilc_server::store::DB_FILE);
    std::fs::copy(&fixture, dir.path().join(ilc_server::store::DB_FILE)).unwrap();
    let store = |verb: &str, dir: &std::path::Path| {
        Command::new(env!("CARGO_BIN_EXE_ilc-server"))
            .args(["store", verb, "--state-dir"])
            .arg(dir)
            .stdin(Stdio::null())
            .output()
            .unwrap()
    };
    let info = store("info", dir.path());
    let text = String::from_utf8_lossy(&info.stdout);
    assert!(
        info.status.success(),
        "{}",
        String::from_utf8_lossy(&info.stderr)
    );
    let rows: Vec<Vec<&str>> = text
        .lines()
        .skip(3)
        .map(|l| l.split_whitespace().collect())
        .collect();
    // Axis, trials, their bytes (two words), signals: 12 trials of rest, 8 + 6 of runs.
    assert_eq!(
        (rows[0][0], rows[0][1], rows[0][4]),
        ("rest", "12", "12"),
        "{text}"
    );
    assert_eq!(
        (rows[1][0], rows[1][1], rows[1][4]),
        ("runs", "14", "14"),
        "{text}"
    );
    let compact = store("compact", dir.path());
    let text = String::from_utf8_lossy(&compact.stdout);
    assert!(
        compact.status.success() && text.contains("after compacting"),
        "{text}"
    );
    let size = std::fs::metadata(dir.path().join(ilc_server::store::DB_FILE))
        .unwrap()
        .len();
    assert!(
        size < std::fs::metadata(&fixture).unwrap().len(),
        "{size} bytes after compacting"
    );
    let empty = tempfile::tempdir().unwrap();
    let none = store("info", empty.path());
    assert!(!none.status.success());
    assert!(String::from_utf8_lossy(&none.stderr).contains("no state store in"));
    assert!(
        std::fs::read_dir(empty.path()).unwrap().next().is_none(),
        "nothing was made"
    );
}
