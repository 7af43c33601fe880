//! A damaged store is never trusted: every kind of record with a byte flipped, a value moved
//! under another key, bytes flipped and pages zeroed in a real store file, and stored inputs
//! outside their limits. The damaged axis is out of service naming the record, the others
//! serve, and no input outside the limits is ever offered.

mod common;

use std::collections::BTreeMap;
use std::path::Path;
use std::time::Duration;

use common::plant;
use ilc_link::{Error as LinkError, Link, LinkConfig};
use ilc_proto::codec::{decode_value, encode_value};
use ilc_proto::{
    AxisConfig, AxisStatus, ErrorCode, HistoryRequest, InputRequest, Limits, Message, NextInput,
    ReferenceSpec, ResetAxis, RunsRequest, SignalsRequest, StageBounds, StatusRequest, StopRule,
    SweepEnd,
};
use ilc_server::axis::{Axis, AxisRecord, BestInput, StoredAxis};
use ilc_server::store::{Store, Write, CHECKSUM_BYTES, DB_FILE};
use ilc_server::{Error, Server, ServerConfig};
use rand::{Rng, SeedableRng};
use redb::{ReadableTable, TableDefinition};

const AXES: TableDefinition<&str, &[u8]> = TableDefinition::new("axes");
const LAW_STATE: TableDefinition<&str, &[u8]> = TableDefinition::new("law_state");
const OWNERS: TableDefinition<&str, &[u8]> = TableDefinition::new("owners");
const TRIALS: TableDefinition<(&str, u64, u64), &[u8]> = TableDefinition::new("trials");
const SIGNALS: TableDefinition<(&str, u64, u64), &[u8]> = TableDefinition::new("signals");
const RUNS: TableDefinition<(&str, u64), &[u8]> = TableDefinition::new("runs");

/// ±2 with a slew limit: what every axis here is limited to.
fn limits() -> Limits {
    Limits {
        u_min: Some(-2.0),
        u_max: Some(2.0),
        max_slew: Some(0.5),
        ..Limits::default()
    }
}

/// An mfiic axis on a chirp of `n` samples, whose amplitude tells the axes' inputs apart.
fn axis_config(id: &str, n: usize, amplitude: f64) -> AxisConfig {
    AxisConfig {
        id: id.into(),
        law: ilc_core::law::grammar::preset("mfiic").unwrap(),
        reference: ReferenceSpec::Chirp {
            amplitude,
            f0: 0.0,
            f1: 20.0,
            n,
            sample_period: 1e-3,
            sweep_end: SweepEnd::TrialEnd,
        },
        stages: StageBounds::default(),
        stop: StopRule::default(),
        limits: limits(),
        guard: Default::default(),
        detector: None,
        units: None,
        input_units: None,
    }
}

/// Flips bit 0 of byte `at` of the payload (past the checksum) of one value, with redb alone.
macro_rules! flip {
    ($path:expr, $table:expr, $key:expr, $at:expr) => {{
        let db = redb::Database::open($path).unwrap();
        let txn = db.begin_write().unwrap();
        {
            let mut table = txn.open_table($table).unwrap();
            let mut value = table
                .get($key)
                .unwrap()
                .expect("the value is stored")
                .value()
                .to_vec();
            value[CHECKSUM_BYTES + $at] ^= 1;
            table.insert($key, value.as_slice()).unwrap();
        }
        txn.commit().unwrap();
    }};
}

/// One trial of `axis`, stored as the server stores it (record, signals, axis).
fn step(store: &Store, axis: &mut Axis) {
    let report = plant(axis.current());
    let ilc_server::axis::Outcome::Accepted { record, .. } =
        axis.handle_report(&report, 1).unwrap()
    else {
        panic!("the trial was not new")
    };
    let signals = ilc_server::store::encode_signals(axis.driven_input(), &report.y, None).unwrap();
    let writes = [
        Write::Trial {
            axis: axis.id().into(),
            run: axis.run(),
            iteration: record.iteration,
            record: encode_value(&record).unwrap(),
        },
        Write::Signals {
            axis: axis.id().into(),
            run: axis.run(),
            iteration: record.iteration,
            signals,
        },
        Write::Axis {
            id: axis.id().into(),
            stored: axis.stored().unwrap(),
        },
    ];
    store.commit(&writes, true).unwrap();
}

/// A closed store with axes a, b, c of `n` samples, two trials each, c reset once (run 1
/// archived, one trial in run 2), and server "shard-z" remembered as serving axis d.
fn make_store(dir: &Path, n: usize) -> BTreeMap<String, StoredAxis> {
    let store = Store::open(dir).unwrap();
    let mut out = BTreeMap::new();
    for (k, id) in ["a", "b", "c"].into_iter().enumerate() {
        let mut axis = Axis::create(axis_config(id, n, 1.0 + 0.25 * k as f64)).unwrap();
        step(&store, &mut axis);
        step(&store, &mut axis);
        if id == "c" {
            let summary = encode_value(&axis.run_summary(Some(5))).unwrap();
            axis = axis.reset_state().unwrap();
            let archive = Write::ArchiveRun {
                axis: "c".into(),
                run: 1,
                summary,
            };
            let write = Write::Axis {
                id: "c".into(),
                stored: axis.stored().unwrap(),
            };
            store.commit(&[archive, write], true).unwrap();
            step(&store, &mut axis);
        }
        out.insert(id.to_string(), axis.stored().unwrap());
    }
    let owner = Write::Owner {
        axis: "d".into(),
        server: Some("shard-z".into()),
    };
    store.commit(&[owner], true).unwrap();
    out
}

/// A copy of the state directory `from`.
fn copy(from: &Path) -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    std::fs::copy(from.join(DB_FILE), dir.path().join(DB_FILE)).unwrap();
    dir
}

/// The error names the record: its table and its key.
fn names_record(e: &Error, table: &str, key: &str) {
    let text = ilc_server::chain(e);
    assert!(matches!(e, Error::DamagedRecord { .. }), "{e:?}");
    assert!(text.contains(&format!("table {table:?}")), "{text}");
    assert!(text.contains(key), "{text}");
    assert!(text.contains("fails its checksum"), "{text}");
}

#[test]
fn a_flipped_byte_in_each_kind_of_record_is_refused_naming_it_and_nothing_else() {
    let made = tempfile::tempdir().unwrap();
    let original = make_store(made.path(), 64);

    // The axis record and the law state of b: b alone is damaged.
    for table in [AXES, LAW_STATE] {
        let dir = copy(made.path());
        flip!(dir.path().join(DB_FILE), table, "b", 3);
        let store = Store::open(dir.path()).unwrap();
        let axes = store.each_axis().unwrap();
        assert_eq!(axes.len(), 3);
        for (id, stored) in axes {
            match (id.as_str(), stored) {
                ("b", Err(e)) => names_record(&e, redb::TableHandle::name(&table), "\"b\""),
                (_, Ok(s)) => assert_eq!(s, original[&id], "{id}"),
                (id, Err(e)) => panic!("{id} refused: {e}"),
            }
        }
        assert!(store.axis("b").is_err());
        assert_eq!(store.axis("a").unwrap().as_ref(), Some(&original["a"]));
    }

    // A trial record, a trial's signals, a run summary: the read that meets it fails naming
    // it, the others read as stored.
    let dir = copy(made.path());
    let path = dir.path().join(DB_FILE);
    flip!(&path, TRIALS, ("a", 1, 1), 9);
    flip!(&path, SIGNALS, ("a", 1, 2), 20);
    flip!(&path, RUNS, ("c", 1), 2);
    flip!(&path, OWNERS, "d", 1);
    let store = Store::open(dir.path()).unwrap();
    let key = "(\"a\", run 1, iteration 1)";
    names_record(&store.history("a", 1, 1, None).unwrap_err(), "trials", key);
    assert_eq!(store.history("a", 1, 2, None).unwrap().len(), 1);
    assert_eq!(store.history("b", 1, 1, None).unwrap().len(), 2);
    let key = "(\"a\", run 1, iteration 2)";
    names_record(&store.signals("a", 1, 2).unwrap_err(), "signals", key);
    assert!(store.signals("a", 1, 1).unwrap().is_some());
    names_record(&store.runs("c").unwrap_err(), "runs", "(\"c\", run 1)");
    let owners = store.owners().unwrap();
    assert_eq!(owners.len(), 1);
    names_record(owners[0].1.as_ref().unwrap_err(), "owners", "\"d\"");
    // The axes themselves are untouched.
    let axes: BTreeMap<String, StoredAxis> = store.axes().unwrap().into_iter().collect();
    assert_eq!(axes, original);
}

#[test]
fn a_value_moved_under_another_key_is_refused() {
    let made = tempfile::tempdir().unwrap();
    make_store(made.path(), 64);
    let dir = copy(made.path());
    {
        let db = redb::Database::open(dir.path().join(DB_FILE)).unwrap();
        let txn = db.begin_write().unwrap();
        {
            let mut axes = txn.open_table(AXES).unwrap();
            let a = axes.get("a").unwrap().unwrap().value().to_vec();
            axes.insert("b", a.as_slice()).unwrap();
            let mut trials = txn.open_table(TRIALS).unwrap();
            let first = trials.get(("b", 1, 1)).unwrap().unwrap().value().to_vec();
            trials.insert(("b", 1, 2), first.as_slice()).unwrap();
        }
        txn.commit().unwrap();
    }
    let store = Store::open(dir.path()).unwrap();
    names_record(&store.axis("b").unwrap_err(), "axes", "\"b\"");
    assert!(store.axis("a").unwrap().is_some());
    let err = store.history("b", 1, 1, None).unwrap_err();
    names_record(&err, "trials", "(\"b\", run 1, iteration 2)");
}

/// Every place in `bytes` where `pattern` occurs.
fn occurrences(bytes: &[u8], pattern: &[u8]) -> Vec<usize> {
    bytes
        .windows(pattern.len())
        .enumerate()
        .filter(|(_, w)| *w == pattern)
        .map(|(i, _)| i)
        .collect()
}

/// The attack: one byte of the stored current input flipped in the file, which made
/// a restarted server offer u[500] = −1.4·10³⁰⁸. Every copy of those bytes in the file is
/// flipped (redb keeps older versions in free pages), so the live one is too.
#[test]
fn a_byte_of_the_stored_input_flipped_in_the_file_takes_that_axis_out_of_service() {
    let made = tempfile::tempdir().unwrap();
    let original = make_store(made.path(), 2000);
    let record: AxisRecord = decode_value(&original["b"].record).unwrap();
    let pattern: Vec<u8> = record.current.u[500..502]
        .iter()
        .flat_map(|v| v.to_le_bytes())
        .collect();
    let dir = copy(made.path());
    let path = dir.path().join(DB_FILE);
    let mut bytes = std::fs::read(&path).unwrap();
    let at = occurrences(&bytes, &pattern);
    assert!(!at.is_empty(), "u[500] of b is not in the file");
    for i in at {
        bytes[i + 7] ^= 0x80; // the sign bit of u[500]
    }
    std::fs::write(&path, &bytes).unwrap();
    let store = Store::open(dir.path()).unwrap();
    for (id, stored) in store.each_axis().unwrap() {
        match (id.as_str(), stored) {
            ("b", Err(e)) => names_record(&e, "axes", "\"b\""),
            (_, Ok(s)) => assert_eq!(s, original[&id], "{id}"),
            (id, Err(e)) => panic!("{id} refused: {e}"),
        }
    }
}

/// What opening a damaged copy gave: the store refused whole, or each axis as it was stored
/// or refused naming its record. Panics if an axis was served changed, went missing, or
/// restored with an input outside its limits.
#[derive(Debug, Default)]
struct Outcomes {
    refused_store: usize,
    out_of_service: usize,
    intact: usize,
}

fn open_damaged(dir: &Path, original: &BTreeMap<String, StoredAxis>, what: &str) -> Outcomes {
    let mut seen = Outcomes::default();
    let path = dir.join(DB_FILE).display().to_string();
    let listed = Store::open(dir).and_then(|store| store.each_axis());
    let axes = match listed {
        Ok(axes) => axes,
        Err(e) => {
            let text = ilc_server::chain(&e);
            assert!(
                text.contains(&path),
                "{what}: the refusal names no file: {text}"
            );
            seen.refused_store += 1;
            return seen;
        }
    };
    let ids: Vec<&String> = axes.iter().map(|(id, _)| id).collect();
    for id in original.keys() {
        assert!(
            ids.contains(&id),
            "{what}: axis {id} went missing without a word"
        );
    }
    for (id, stored) in axes {
        match stored {
            Ok(stored) => {
                assert_eq!(
                    original.get(&id),
                    Some(&stored),
                    "{what}: axis {id} served changed"
                );
                let axis = Axis::restore(&stored).unwrap();
                let envelope = ilc_core::envelope::Envelope::new(&limits()).unwrap();
                envelope.check(&axis.current().u, None).unwrap();
                seen.intact += 1;
            }
            Err(e) => {
                let text = ilc_server::chain(&e);
                assert!(text.contains("table"), "{what}: {id}: {text}");
                seen.out_of_service += 1;
            }
        }
    }
    seen
}

#[test]
fn zeroed_pages_and_flipped_bytes_of_a_real_store_never_serve_a_changed_axis() {
    let made = tempfile::tempdir().unwrap();
    let original = make_store(made.path(), 512);
    let bytes = std::fs::read(made.path().join(DB_FILE)).unwrap();
    let mut total = Outcomes::default();
    let mut add = |o: Outcomes| {
        total.refused_store += o.refused_store;
        total.out_of_service += o.out_of_service;
        total.intact += o.intact;
    };
    for page in 0..bytes.len() / 4096 {
        let dir = tempfile::tempdir().unwrap();
        let mut damaged = bytes.clone();
        damaged[page * 4096..(page + 1) * 4096].fill(0);
        std::fs::write(dir.path().join(DB_FILE), &damaged).unwrap();
        add(open_damaged(
            dir.path(),
            &original,
            &format!("page {page} zeroed"),
        ));
    }
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(17);
    for _ in 0..300 {
        let dir = tempfile::tempdir().unwrap();
        let mut damaged = bytes.clone();
        let at = rng.gen_range(0..damaged.len());
        damaged[at] ^= 1 << rng.gen_range(0..8);
        std::fs::write(dir.path().join(DB_FILE), &damaged).unwrap();
        add(open_damaged(
            dir.path(),
            &original,
            &format!("byte {at} flipped"),
        ));
    }
    eprintln!("{total:?}");
    // The damage reached axis records, which were refused, not served.
    assert!(total.out_of_service > 0, "{total:?}");
}

/// An in-process server on `dir` with axes a, b, c, and a client of it.
async fn start(dir: &Path) -> (Server, Link) {
    let mut config = ServerConfig::embedded_default();
    config.link = LinkConfig::listener("tcp/127.0.0.1:0");
    config.state_dir = dir.to_path_buf();
    config.axes = (0..3)
        .map(|k| axis_config(["a", "b", "c"][k], 64, 1.0 + 0.25 * k as f64))
        .collect();
    let server = Server::start(config).await.unwrap();
    let mut link = LinkConfig::client(server.locators()[0].clone());
    link.timeout = Duration::from_secs(5);
    (server, Link::open(link).await.unwrap())
}

async fn input(link: &Link, axis: &str) -> Result<NextInput, LinkError> {
    let request = InputRequest {
        axis: axis.into(),
        task: None,
    };
    link.request(&link.keys().trial(axis), &request.into())
        .await
        .map(|m| NextInput::try_from(m).unwrap())
}

/// The code and message of a refusal.
fn refusal(result: Result<Message, LinkError>) -> (ErrorCode, String) {
    match result {
        Err(LinkError::Refused { code, message }) => (code, message),
        other => panic!("expected a refusal, got {other:?}"),
    }
}

#[tokio::test(flavor = "multi_thread")]
async fn a_server_keeps_a_damaged_axis_out_of_service_and_serves_the_others() {
    let dir = tempfile::tempdir().unwrap();
    let (server, link) = start(dir.path()).await;
    for id in ["a", "b", "c"] {
        for _ in 0..2 {
            let next = input(&link, id).await.unwrap();
            link.request(&link.keys().trial(id), &plant(&next).into())
                .await
                .unwrap();
        }
    }
    let reset = ResetAxis { axis: "c".into() };
    link.request(&link.keys().admin(), &reset.into())
        .await
        .unwrap();
    link.close().await.unwrap();
    server.shutdown().await.unwrap();

    let path = dir.path().join(DB_FILE);
    flip!(&path, AXES, "b", 40);
    flip!(&path, TRIALS, ("a", 1, 1), 9);
    flip!(&path, SIGNALS, ("a", 1, 2), 20);
    flip!(&path, RUNS, ("c", 1), 2);
    let (server, link) = start(dir.path()).await;
    assert_eq!(server.axes(), ["a", "c"]);
    assert_eq!(server.out_of_service(), ["b"]);

    // b answers nothing but out-of-service, naming the record, to an input request and a
    // report alike.
    let keys = link.keys().clone();
    let asked = input(&link, "b").await.map(Message::from);
    let forged = plant(&input(&link, "a").await.unwrap());
    let forged = ilc_proto::TrialReport {
        axis: "b".into(),
        ..forged
    };
    let reported = link.request(&keys.trial("b"), &forged.into()).await;
    for result in [asked, reported] {
        let (code, message) = refusal(result);
        assert_eq!(code, ErrorCode::OutOfService);
        assert!(
            message.contains("axis \"b\" is out of service"),
            "{message}"
        );
        assert!(message.contains("table \"axes\""), "{message}");
    }
    assert_eq!(input(&link, "a").await.unwrap().iteration, 3);
    assert_eq!(input(&link, "c").await.unwrap().iteration, 1);

    // The status of every axis lists b with why.
    let replies = link
        .request_all(&keys.status_all(), &StatusRequest::default().into())
        .await
        .unwrap();
    let mut statuses: Vec<AxisStatus> = replies
        .into_iter()
        .map(|m| AxisStatus::try_from(m).unwrap())
        .collect();
    statuses.sort_by(|x, y| x.id.cmp(&y.id));
    assert_eq!(statuses.len(), 3);
    let stopped = statuses[1].stopped.clone().unwrap();
    assert!(stopped.starts_with("OUT OF SERVICE: "), "{stopped}");
    assert!(stopped.contains("table \"axes\""), "{stopped}");

    // Damaged history: an error naming the record, not a crash and not a gap.
    let history = HistoryRequest {
        axis: "a".into(),
        from: 1,
        to: None,
        run: None,
    };
    let (code, message) = refusal(link.request(&keys.history("a"), &history.into()).await);
    assert_eq!(code, ErrorCode::Storage);
    assert!(message.contains("table \"trials\""), "{message}");
    assert!(message.contains("(\"a\", run 1, iteration 1)"), "{message}");
    let signals = SignalsRequest {
        axis: "a".into(),
        run: None,
        iteration: 2,
    };
    let (code, message) = refusal(link.request(&keys.history("a"), &signals.into()).await);
    assert_eq!(code, ErrorCode::Storage);
    assert!(message.contains("table \"signals\""), "{message}");
    let runs = RunsRequest { axis: "c".into() };
    let (code, message) = refusal(link.request(&keys.history("c"), &runs.into()).await);
    assert_eq!(code, ErrorCode::Storage);
    assert!(message.contains("table \"runs\""), "{message}");

    link.close().await.unwrap();
    server.shutdown().await.unwrap();
}

/// A store whose axis b has a correctly sealed record with `forge` applied: a store that was
/// damaged before its values had checksums, or one a bug wrote.
fn forged_store(forge: impl Fn(&mut AxisRecord)) -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    let store = Store::open(dir.path()).unwrap();
    for (k, id) in ["a", "b"].into_iter().enumerate() {
        let axis = Axis::create(axis_config(id, 64, 1.0 + 0.25 * k as f64)).unwrap();
        let mut stored = axis.stored().unwrap();
        if id == "b" {
            let mut record: AxisRecord = decode_value(&stored.record).unwrap();
            forge(&mut record);
            stored.record = encode_value(&record).unwrap();
        }
        store
            .commit(
                &[Write::Axis {
                    id: id.into(),
                    stored,
                }],
                true,
            )
            .unwrap();
    }
    dir
}

/// A change made to a stored axis record, as a forger would.
type Forgery = Box<dyn Fn(&mut AxisRecord)>;

#[tokio::test(flavor = "multi_thread")]
async fn a_restored_input_outside_the_limits_is_never_sent() {
    let forgeries: [(&str, Forgery); 5] = [
        ("above u_max", Box::new(|r| r.current.u[10] = 5.5e19)),
        ("not finite", Box::new(|r| r.current.u[20] = -f64::INFINITY)),
        ("slew", Box::new(|r| r.current.u[30] += 1.0)),
        ("NaN", Box::new(|r| r.current.u[40] = f64::NAN)),
        (
            "best input",
            Box::new(|r| {
                r.stats.best_input = Some(BestInput {
                    iteration: 1,
                    u: vec![f64::NAN; 64],
                })
            }),
        ),
    ];
    for (what, forge) in forgeries {
        let dir = forged_store(forge);
        let stored = Store::open(dir.path()).unwrap().axis("b").unwrap().unwrap();
        let err = Axis::restore(&stored)
            .err()
            .unwrap_or_else(|| panic!("{what}: restored"));
        assert!(
            matches!(err, Error::RestoredInput { .. }),
            "{what}: {err:?}"
        );
        assert!(
            err.to_string().contains("breaks the axis's limits"),
            "{what}: {err}"
        );

        let (server, link) = start(dir.path()).await;
        assert_eq!(server.out_of_service(), ["b"], "{what}");
        let (code, message) = refusal(input(&link, "b").await.map(Message::from));
        assert_eq!(code, ErrorCode::OutOfService, "{what}");
        assert!(
            message.contains("breaks the axis's limits"),
            "{what}: {message}"
        );
        assert_eq!(input(&link, "a").await.unwrap().iteration, 1, "{what}");
        link.close().await.unwrap();
        server.shutdown().await.unwrap();
    }
}

/// A copy of the store file taken while `db` has it open, after its last commit: what a
/// crash right then leaves (redb marks an open file as needing recovery).
fn crashed_copy(db_path: &Path) -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    std::fs::copy(db_path, dir.path().join(DB_FILE)).unwrap();
    dir
}

#[test]
fn a_dirty_store_is_repaired_and_checked_and_a_damaged_last_commit_is_never_dropped_silently() {
    let made = tempfile::tempdir().unwrap();
    let original = make_store(made.path(), 64);
    let path = made.path().join(DB_FILE);

    // Crashed after a commit: repaired, nothing lost. (Crashed before any commit, redb needs
    // no repair: the allocator state saved at the last clean close still holds.)
    let dirty = {
        let store = Store::open(made.path()).unwrap();
        let write = Write::Owner {
            axis: "e".into(),
            server: Some("shard-y".into()),
        };
        store.commit(&[write], true).unwrap();
        let copy = crashed_copy(&path);
        drop(store);
        copy
    };
    let store = Store::open(dirty.path()).unwrap();
    assert!(store.recovery().repaired, "{:?}", store.recovery());
    assert!(!store.recovery().fell_back);
    let axes: BTreeMap<String, StoredAxis> = store.axes().unwrap().into_iter().collect();
    assert_eq!(axes, original);
    let (checked, damaged) = store.verify().unwrap();
    assert!(damaged.is_empty(), "{damaged:?}");
    assert!(checked > 10, "{checked}");
    drop(store);

    // Crashed after a commit whose pages were then damaged. A one-phase commit (as redb
    // does by default) is dropped, and said; a two-phase one (as the store commits) refused.
    let marker = [0x5a_u8; 64];
    for two_phase in [false, true] {
        let db = redb::Database::open(&path).unwrap();
        let mut txn = db.begin_write().unwrap();
        txn.set_two_phase_commit(two_phase);
        txn.open_table(OWNERS)
            .unwrap()
            .insert("m", marker.as_slice())
            .unwrap();
        txn.commit().unwrap();
        let dirty = crashed_copy(&path);
        drop(db);
        let copy = dirty.path().join(DB_FILE);
        let mut bytes = std::fs::read(&copy).unwrap();
        let at = occurrences(&bytes, &marker);
        assert!(!at.is_empty());
        for i in at {
            bytes[i] ^= 1;
        }
        std::fs::write(&copy, &bytes).unwrap();
        match Store::open(dirty.path()) {
            Ok(store) => {
                assert!(!two_phase, "a damaged two-phase commit was opened");
                assert_eq!(
                    store.recovery(),
                    ilc_server::store::Recovery {
                        repaired: true,
                        fell_back: true
                    }
                );
                let owners = store.owners().unwrap();
                assert!(owners.iter().all(|(id, _)| id != "m"), "{owners:?}");
            }
            Err(e) => {
                assert!(two_phase, "one-phase: {e}");
                assert!(matches!(e, Error::DamagedStore { .. }), "{e:?}");
                assert!(e.to_string().contains("corrupted"), "{e}");
            }
        }
        // Back to the clean store for the next round.
        let db = redb::Database::open(&path).unwrap();
        let txn = db.begin_write().unwrap();
        txn.open_table(OWNERS).unwrap().remove("m").unwrap();
        txn.commit().unwrap();
    }
}
