//! A full disk, for real: the store on a small tmpfs, filled up with a filler file until a
//! commit fails, then freed again. The failed trial must change nothing, and once there is
//! space the running store must take the next trial without a restart, with nothing lost.
//!
//! Mounting needs root (CAP_SYS_ADMIN); where `mount` is refused the tests say so and skip.

mod common;

use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Arc;
use std::time::Duration;

use common::{history_iterations, plant};
use ilc_link::{Error as LinkError, Link, LinkConfig};
use ilc_proto::codec::encode_value;
use ilc_proto::{
    AxisConfig, ErrorCode, InputRequest, Message, NextInput, ReferenceSpec, StageBounds, StopRule,
    SweepEnd, TrialRecord,
};
use ilc_server::axis::{Axis, Outcome, StoredAxis};
use ilc_server::committer::Committer;
use ilc_server::store::{Store, Write};
use ilc_server::{Durability, Error, Server, ServerConfig};

/// A tmpfs mounted on a temporary directory, unmounted on drop (also when a test fails).
struct Tmpfs {
    dir: tempfile::TempDir,
}

impl Tmpfs {
    /// `None`, with a message, where mounting is not allowed.
    fn mount(size: &str) -> Option<Tmpfs> {
        let dir = tempfile::tempdir().unwrap();
        let out = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs"])
            .arg(dir.path())
            .output();
        match out {
            Ok(out) if out.status.success() => Some(Tmpfs { dir }),
            Ok(out) => {
                eprintln!(
                    "SKIPPED: cannot mount a tmpfs (needs root): {}",
                    String::from_utf8_lossy(&out.stderr).trim()
                );
                None
            }
            Err(e) => {
                eprintln!("SKIPPED: cannot run mount: {e}");
                None
            }
        }
    }

    fn path(&self) -> &Path {
        self.dir.path()
    }
}

impl Drop for Tmpfs {
    fn drop(&mut self) {
        let unmounted = Command::new("umount")
            .arg(self.dir.path())
            .status()
            .is_ok_and(|s| s.success());
        if !unmounted {
            // Something still holds a file open (a failed test mid-way): detach it anyway.
            let _ = Command::new("umount")
                .arg("-l")
                .arg(self.dir.path())
                .status();
        }
    }
}

/// Writes `path` until the file system is full; returns the bytes written.
fn fill(path: &Path) -> u64 {
    let mut file = std::fs::File::create(path).unwrap();
    let chunk = vec![0xA5u8; 64 << 10];
    let mut written = 0u64;
    loop {
        match file.write(&chunk) {
            Ok(0) => break,
            Ok(n) => written += n as u64,
            Err(e) if e.raw_os_error() == Some(28) => break, // ENOSPC
            Err(e) => panic!("filling {}: {e}", path.display()),
        }
    }
    // What the page cache still holds must reach the (memory) file system now.
    let _ = file.sync_all();
    written
}

fn axis_config(id: &str) -> AxisConfig {
    AxisConfig {
        id: id.into(),
        law: ilc_core::law::grammar::preset("mfiic").unwrap(),
        reference: ReferenceSpec::Chirp {
            amplitude: 1.0,
            f0: 0.0,
            f1: 20.0,
            n: 256,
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

fn axis_write(axis: &Axis) -> Write {
    Write::Axis {
        id: axis.id().to_string(),
        stored: axis.stored().unwrap(),
    }
}

/// The axis as the store holds it.
fn stored(axis: &Axis) -> Vec<(String, StoredAxis)> {
    vec![(axis.id().to_string(), axis.stored().unwrap())]
}

/// One trial as an axis task runs it: learn, commit, or on failure go back to what the store
/// holds.
async fn trial(
    axis: &mut Axis,
    committer: &Committer,
    store: &Store,
) -> Result<TrialRecord, Error> {
    let report = plant(axis.current());
    let record = match axis.handle_report(&report, 1_000 + report.iteration)? {
        Outcome::Accepted { record, .. } => record,
        other => panic!("trial {} was not new: {other:?}", report.iteration),
    };
    let writes = vec![
        Write::Trial {
            run: 1,
            axis: axis.id().to_string(),
            iteration: record.iteration,
            record: encode_value(&record).unwrap(),
        },
        axis_write(axis),
    ];
    match committer.commit(writes).await {
        Ok(()) => Ok(record),
        Err(e) => {
            *axis = Axis::restore(&store.axis(axis.id()).unwrap().unwrap()).unwrap();
            Err(e)
        }
    }
}

fn iterations(records: &[TrialRecord]) -> Vec<u64> {
    records.iter().map(|r| r.iteration).collect()
}

#[tokio::test(flavor = "multi_thread")]
async fn a_full_disk_fails_the_trial_and_changes_nothing_and_the_store_recovers_when_space_returns()
{
    let Some(fs) = Tmpfs::mount("8m") else {
        return;
    };
    let dir = fs.path().join("state");
    let store = Arc::new(Store::open(&dir).unwrap());
    let (committer, thread) = Committer::start(
        store.clone(),
        Durability::Immediate,
        ilc_server::metrics::Counters::default(),
    );
    let mut axis = Axis::create(axis_config("a")).unwrap();
    committer.commit(vec![axis_write(&axis)]).await.unwrap();
    let mut records = Vec::new();
    for _ in 0..5 {
        records.push(trial(&mut axis, &committer, &store).await.unwrap());
    }

    // Fill the disk, then run trials until one cannot be stored. redb reuses pages it freed
    // earlier, so the first trials after filling may still fit.
    let filler = fs.path().join("filler");
    let mut failure = None;
    for _ in 0..100 {
        fill(&filler);
        match trial(&mut axis, &committer, &store).await {
            Ok(record) => records.push(record),
            Err(e) => {
                failure = Some(e);
                break;
            }
        }
    }
    let failure = failure.expect("no commit failed on a full disk");
    eprintln!("the commit on a full disk failed with: {failure}");
    assert_eq!(failure.code(), ErrorCode::Storage, "{failure:?}");
    assert!(
        failure
            .to_string()
            .contains(&store.path().display().to_string()),
        "{failure}"
    );
    let stored_before = records.len() as u64;
    assert_eq!(axis.current().iteration, stored_before + 1);

    // A second try while the disk is still full fails as cleanly.
    let again = trial(&mut axis, &committer, &store).await;
    assert!(again.is_err(), "a trial was stored on a full disk");
    assert_eq!(axis.current().iteration, stored_before + 1);

    // Space is back. The failed commits changed nothing: the same store, never restarted,
    // shows the trials before them and the state they left.
    std::fs::remove_file(&filler).unwrap();
    assert_eq!(store.history("a", 1, 1, None).unwrap(), records);
    assert_eq!(store.axes().unwrap(), stored(&axis));
    // And it takes the next trials.
    for _ in 0..3 {
        records.push(trial(&mut axis, &committer, &store).await.unwrap());
    }
    let history = store.history("a", 1, 1, None).unwrap();
    assert_eq!(history, records);
    assert_eq!(
        iterations(&history),
        (1..=stored_before + 3).collect::<Vec<_>>()
    );
    assert_eq!(store.axes().unwrap(), stored(&axis));

    // And a fresh open of the file sees exactly the same.
    drop(committer);
    thread.join().unwrap();
    drop(store);
    let reopened = Store::open(&dir).unwrap();
    assert_eq!(reopened.history("a", 1, 1, None).unwrap(), records);
    assert_eq!(reopened.axes().unwrap(), stored(&axis));
}

fn server_config(dir: PathBuf) -> ServerConfig {
    let mut config = ServerConfig::embedded_default();
    config.link = LinkConfig::listener("tcp/127.0.0.1:0");
    config.state_dir = dir;
    config.axes = vec![axis_config("x")];
    config
}

async fn request(link: &Link, msg: Message) -> Result<NextInput, LinkError> {
    match link.request(&link.keys().trial("x"), &msg).await? {
        Message::NextInput(next) => Ok(next),
        other => panic!("expected NextInput, got {other:?}"),
    }
}

/// The same through a running server: a plant's trial on a full disk gets a storage error
/// reply, and its resend after space returns is learned, with no restart.
#[tokio::test(flavor = "multi_thread")]
async fn a_running_server_takes_the_resent_trial_once_space_returns() {
    let Some(fs) = Tmpfs::mount("8m") else {
        return;
    };
    let server = Server::start(server_config(fs.path().join("state")))
        .await
        .unwrap();
    let mut config = LinkConfig::client(server.locators()[0].clone());
    config.timeout = Duration::from_secs(5);
    let link = Link::open(config).await.unwrap();

    let mut input = request(
        &link,
        InputRequest {
            axis: "x".into(),
            task: None,
        }
        .into(),
    )
    .await
    .unwrap();
    for _ in 0..3 {
        input = request(&link, plant(&input).into()).await.unwrap();
    }
    let filler = fs.path().join("filler");
    let refused = loop {
        assert!(input.iteration < 100, "no trial was refused on a full disk");
        fill(&filler);
        match request(&link, plant(&input).into()).await {
            Ok(next) => input = next,
            Err(e) => break e,
        }
    };
    match &refused {
        LinkError::Refused { code, message } => {
            assert_eq!(*code, ErrorCode::Storage, "{message}");
            eprintln!("the server refused the trial on a full disk: {message}");
        }
        other => panic!("expected a storage refusal, got {other:?}"),
    }
    let stopped_at = input.iteration;

    std::fs::remove_file(&filler).unwrap();
    let next = request(&link, plant(&input).into()).await.unwrap();
    assert_eq!(next.iteration, stopped_at + 1);
    assert_eq!(
        history_iterations(&link, "x").await,
        (1..=stopped_at).collect::<Vec<_>>()
    );
    link.close().await.unwrap();
    server.shutdown().await.unwrap();
}
