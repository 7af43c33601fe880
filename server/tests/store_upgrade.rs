//! A store written by the schema-0 server of commit ef185b1 (`fixtures/v0-store`, see its
//! README) opens with this code, upgraded to the current schema, with every stored value as
//! that server reported it, and takes the next trial.

mod common;

use std::path::{Path, PathBuf};
use std::time::Duration;

use common::plant;
use ilc_core::law::frf::State as FrfState;
use ilc_core::law::grammar::preset;
use ilc_link::{Link, LinkConfig};
use ilc_proto::codec::{decode_value, encode_value};
use ilc_proto::{
    GainSummary, HistoryRequest, InputRequest, Message, ReferenceSpec, SweepEnd, TrialRecord,
};
use ilc_server::axis::{Axis, AxisRecord, Outcome};
use ilc_server::store::{Store, Write, DB_FILE, STORE_SCHEMA};
use ilc_server::{Server, ServerConfig};
use redb::TableHandle;

const AXES: [&str; 2] = ["frf", "mfiic"];
/// Trials the fixture holds per axis.
const TRIALS: u64 = 30;

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/v0-store")
        .join(name)
}

/// A state directory holding a copy of the fixture store (opening may write to it).
fn copy_of_the_fixture() -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    std::fs::copy(fixture(DB_FILE), dir.path().join(DB_FILE)).unwrap();
    dir
}

fn csv_rows(name: &str) -> Vec<csv::StringRecord> {
    csv::Reader::from_path(fixture(name))
        .unwrap()
        .records()
        .map(Result::unwrap)
        .collect()
}

/// `ilc-client history --csv` of ef185b1, read back.
fn saved_history(axis: &str) -> Vec<TrialRecord> {
    csv_rows(&format!("{axis}.history.csv"))
        .iter()
        .map(|row| {
            let f = |i: usize| row[i].parse::<f64>().unwrap();
            TrialRecord {
                iteration: row[0].parse().unwrap(),
                e_rms: f(1),
                e_rms_noise_free: (!row[2].is_empty()).then(|| f(2)),
                gain: Some(GainSummary {
                    iteration_gain: f(3),
                    min: f(4),
                    mean: f(5),
                    max: f(6),
                    bins_updated: row[7].parse().unwrap(),
                }),
                unix_ms: row[8].parse().unwrap(),
                clamp: None,
                outcome: ilc_proto::TrialOutcome::Learned,
                drive_status: None,
                y_hash: None,
                task: 0,
                task_start: None,
            }
        })
        .collect()
}

/// `ilc-client export` of ef185b1 (`k,u`), read back.
fn saved_input(axis: &str) -> Vec<f64> {
    csv_rows(&format!("{axis}.export.csv"))
        .iter()
        .enumerate()
        .map(|(k, row)| {
            assert_eq!(row[0].parse::<usize>().unwrap(), k);
            row[1].parse().unwrap()
        })
        .collect()
}

#[test]
fn the_fixture_is_a_schema_0_store() {
    let dir = copy_of_the_fixture();
    let db = redb::Database::open(dir.path().join(DB_FILE)).unwrap();
    let txn = db.begin_read().unwrap();
    let mut tables: Vec<String> = txn
        .list_tables()
        .unwrap()
        .map(|t| t.name().to_string())
        .collect();
    tables.sort();
    assert_eq!(tables, ["axes", "history"]);
}

/// The numbers of the list `field: [ … ]` that follows `after` in ef185b1's `{:#?}` dump.
fn dumped_floats(dump: &str, after: &str, field: &str) -> Vec<f64> {
    let start = dump.find(after).expect("the dump has the block");
    let open = format!("{field}: [");
    let from = start + dump[start..].find(&open).expect("the dump has the field");
    let indent = dump[..from].rsplit('\n').next().unwrap_or_default().len();
    let close = format!("{}],", " ".repeat(indent));
    dump[from + open.len()..]
        .lines()
        .take_while(|line| *line != close)
        .filter_map(|line| line.trim().trim_end_matches(',').parse().ok())
        .collect()
}

#[test]
fn a_schema_0_store_opens_upgraded_with_every_value_as_it_was_and_takes_the_next_trial() {
    let dir = copy_of_the_fixture();
    let store = Store::open(dir.path()).unwrap();
    assert_eq!(store.schema().unwrap(), STORE_SCHEMA);

    let axes = store.axes().unwrap();
    let ids: Vec<&str> = axes.iter().map(|(id, _)| id.as_str()).collect();
    assert_eq!(ids, AXES);
    let dump = std::fs::read_to_string(fixture("axes.debug.txt")).unwrap();
    for (id, stored) in axes {
        let record: AxisRecord = decode_value(&stored.record).unwrap();
        // The configuration, converted: the same law, and the reference the axis learned on
        // (a chirp of ef185b1 swept to f1 at (N − 1)·T).
        let law = if id == "mfiic" { "mfiic" } else { "ag-frf" };
        assert_eq!(record.config.law, preset(law).unwrap(), "{id}");
        assert_eq!(
            record.config.reference,
            ReferenceSpec::Chirp {
                amplitude: 1.0,
                f0: 0.0,
                f1: 20.0,
                n: 256,
                sample_period: 1e-3,
                sweep_end: SweepEnd::LastSample,
            }
        );
        assert_eq!(record.stats.trials_done, TRIALS, "{id}");
        assert_eq!(record.current.iteration, TRIALS + 1, "{id}");
        assert_eq!(record.current.u, saved_input(&id), "input of {id}");
        let history = store.history(&id, 1, 1, None).unwrap();
        assert_eq!(history, saved_history(&id), "history of {id}");

        // ag-frf's least-squares sums, bit for bit as ef185b1 held them.
        if id == "frf" {
            // Behind its layout byte (schema 6), with no task switch pending.
            let (layout, law, new_task): (u8, FrfState, bool) = decode_value(&stored.law).unwrap();
            assert_eq!((layout, new_task), (ilc_core::law::frf::LAYOUT, false));
            assert_eq!(law.bins.last_iteration, TRIALS);
            let block = "law: Frf {";
            assert!(dump.contains("weight: 30.0,"));
            assert_eq!(law.weight, 30.0);
            for (field, got) in [
                ("s_uu", &law.s_uu),
                ("s_uu2", &law.s_uu2),
                ("rss", &law.rss),
                ("learned", &law.learned),
            ] {
                assert_eq!(*got, dumped_floats(&dump, block, field), "{field}");
            }
            let s_yu: Vec<f64> = law.s_yu.iter().flat_map(|&(re, im)| [re, im]).collect();
            assert_eq!(s_yu, dumped_floats(&dump, block, "s_yu"));
        }

        // And it learns on: trial 31 is accepted and stored.
        let mut axis = Axis::restore(&stored).unwrap();
        let report = plant(axis.current());
        let Outcome::Accepted {
            record: learned, ..
        } = axis.handle_report(&report, 1).unwrap()
        else {
            panic!("trial {} of {id} was not new", report.iteration)
        };
        let writes = [
            Write::Trial {
                axis: id.clone(),
                run: 1,
                iteration: learned.iteration,
                record: encode_value(&learned).unwrap(),
            },
            Write::Axis {
                id: id.clone(),
                stored: axis.stored().unwrap(),
            },
        ];
        store.commit(&writes, true).unwrap();
        assert_eq!(axis.current().iteration, TRIALS + 2);
    }
    drop(store);

    let store = Store::open(dir.path()).unwrap();
    assert_eq!(store.schema().unwrap(), STORE_SCHEMA);
    for id in AXES {
        let history = store.history(id, 1, 1, None).unwrap();
        assert_eq!(history[..TRIALS as usize], saved_history(id)[..]);
        assert_eq!(
            history.iter().map(|r| r.iteration).collect::<Vec<_>>(),
            (1..=TRIALS + 1).collect::<Vec<_>>()
        );
    }
}

/// The same through a server: what its clients see of the upgraded store is what the
/// ef185b1 server showed them, and the plant's next trial is learned.
#[tokio::test(flavor = "multi_thread")]
async fn a_server_on_a_schema_0_store_serves_its_history_and_input_and_learns_on() {
    let dir = copy_of_the_fixture();
    let mut config = ServerConfig::embedded_default();
    config.link = LinkConfig::listener("tcp/127.0.0.1:0");
    config.state_dir = dir.path().to_path_buf();
    let server = Server::start(config).await.unwrap();
    let mut link_config = LinkConfig::client(server.locators()[0].clone());
    link_config.timeout = Duration::from_secs(5);
    let link = Link::open(link_config).await.unwrap();

    for id in AXES {
        let history = HistoryRequest {
            axis: id.into(),
            from: 1,
            to: None,
            run: None,
        };
        match link
            .request(&link.keys().history(id), &history.into())
            .await
        {
            Ok(Message::History(h)) => assert_eq!(h.records, saved_history(id), "{id}"),
            other => panic!("expected History, got {other:?}"),
        }
        let key = link.keys().trial(id);
        let input = match link
            .request(
                &key,
                &InputRequest {
                    axis: id.into(),
                    task: None,
                }
                .into(),
            )
            .await
        {
            Ok(Message::NextInput(n)) => n,
            other => panic!("expected NextInput, got {other:?}"),
        };
        assert_eq!(input.iteration, TRIALS + 1);
        assert_eq!(input.u, saved_input(id), "input of {id}");
        match link.request(&key, &plant(&input).into()).await {
            Ok(Message::NextInput(next)) => assert_eq!(next.iteration, TRIALS + 2),
            other => panic!("expected NextInput, got {other:?}"),
        }
    }
    link.close().await.unwrap();
    server.shutdown().await.unwrap();
}
