//! Several servers on one namespace behind an `ilc-router`: each serves its own shard of
//! axes, plants and clients only know the router, a killed server's axes show offline while
//! the others learn on and resume with nothing lost, and a server configured with an axis
//! another serves leaves it alone.

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use anyhow::{bail, Result};
use ilc_core::law::grammar::preset;
use ilc_core::plant::{OutputNoise, SimulatedPlant, TransferFunction, TrialMode};
use ilc_core::reference;
use ilc_proto::ReferenceSpec;
use ilc_tests::{Proc, Rig, Router};
use serde_json::Value;

const NOISE: f64 = 0.05;
const SEED: u64 = 40;
const TRIALS: u64 = 120;

fn axes_toml(ids: &[&str]) -> String {
    ids.iter()
        .map(|id| ilc_tests::axis_toml(id, "ag-mfiic", 2000))
        .collect()
}

/// E_rms per trial of ag-mfiic on the eq. 19 motor with this noise seed, run offline.
fn offline(seed: u64, trials: u64) -> Vec<f64> {
    let r = reference::samples(&ReferenceSpec::paper_chirp(100.0)).unwrap();
    let mut law = ilc_core::law::build(&preset("ag-mfiic").unwrap(), &r).unwrap();
    let plant = SimulatedPlant::new(
        TransferFunction::linear_motor(),
        TrialMode::Periodic,
        OutputNoise::new(NOISE, seed),
        r.len(),
    )
    .unwrap();
    ilc_core::run(law.as_mut(), &plant, &r, trials)
        .unwrap()
        .e_rms
}

/// Every trial 1..=expected.len() once, each the offline run's to the last bit or so.
fn assert_history_equals(axis: &str, history: &[(u64, f64, Option<f64>)], expected: &[f64]) {
    let iterations: Vec<u64> = history.iter().map(|h| h.0).collect();
    let want: Vec<u64> = (1..=expected.len() as u64).collect();
    assert_eq!(iterations, want, "axis {axis}: a trial lost or duplicated");
    for ((i, got, _), want) in history.iter().zip(expected) {
        assert!(
            (got - want).abs() <= 1e-12,
            "axis {axis} trial {i}: networked {got} vs offline {want}"
        );
    }
}

/// `ilc-client status --json` rows by axis id (several for a duplicate).
fn status_rows(rig: &Rig) -> Result<BTreeMap<String, Vec<Value>>> {
    let out = rig.client(&["status", "--json"])?;
    let rows: Vec<Value> = serde_json::from_str(&out)?;
    let mut by_id: BTreeMap<String, Vec<Value>> = BTreeMap::new();
    for row in rows {
        let id = row["id"].as_str().unwrap_or_default().to_string();
        by_id.entry(id).or_default().push(row);
    }
    Ok(by_id)
}

fn iteration(row: &Value) -> u64 {
    row["iteration"].as_u64().unwrap_or(0)
}

/// Polls the status until `done` holds for it.
fn wait_for(
    rig: &Rig,
    what: &str,
    timeout: Duration,
    done: impl Fn(&BTreeMap<String, Vec<Value>>) -> bool,
) -> Result<BTreeMap<String, Vec<Value>>> {
    let deadline = Instant::now() + timeout;
    loop {
        let rows = status_rows(rig)?;
        if done(&rows) {
            return Ok(rows);
        }
        if Instant::now() > deadline {
            bail!("{what}: not within {timeout:?}; status {rows:#?}");
        }
        std::thread::sleep(Duration::from_millis(150));
    }
}

#[test]
fn eight_axes_on_two_servers_learn_through_a_router_and_survive_a_killed_server() {
    let router = Router::start().unwrap();
    let shard_a = ["a0", "a1", "a2", "a3"];
    let shard_b = ["b0", "b1", "b2", "b3"];
    let rig_a = Rig::behind(&router.endpoint, "shard-a", &axes_toml(&shard_a)).unwrap();
    let rig_b = Rig::behind(&router.endpoint, "shard-b", &axes_toml(&shard_b)).unwrap();
    let _server_a = rig_a.start_server().unwrap();
    let mut server_b = rig_b.start_server().unwrap();

    // One plant process for all eight axes, knowing only the router; the i-th axis uses
    // noise seed SEED + i.
    let all: Vec<&str> = shard_a.iter().chain(&shard_b).copied().collect();
    let seed = SEED.to_string();
    let trials = TRIALS.to_string();
    let mut args = vec![
        "sim", "--noise", "0.05", "--seed", &seed, "--trials", &trials,
    ];
    args.extend(["--period-ms", "25", "--retry-max-ms", "400"]);
    for axis in &all {
        args.extend(["--axis", *axis]);
    }
    let plant = Proc::spawn(rig_a.command("ilc-plant-sim", &args)).unwrap();

    // Every axis listed once, served by its own shard.
    let rows = wait_for(
        &rig_a,
        "all eight axes at trial 20",
        Duration::from_secs(120),
        |rows| {
            all.iter()
                .all(|id| rows.get(*id).is_some_and(|r| iteration(&r[0]) >= 20))
        },
    )
    .unwrap();
    assert_eq!(rows.len(), 8, "{rows:#?}");
    for (id, rows) in &rows {
        assert_eq!(rows.len(), 1, "axis {id} listed {} times", rows.len());
        let shard = if id.starts_with('a') {
            "shard-a"
        } else {
            "shard-b"
        };
        assert_eq!(rows[0]["servers"], serde_json::json!([shard]), "{id}");
        assert_eq!(rows[0]["answers"], 1, "{id}");
        assert_eq!(rows[0]["server_offline"], false, "{id}");
    }
    let table = rig_a.client(&["status"]).unwrap();
    let rows = table.lines().take_while(|l| !l.is_empty()).count();
    assert_eq!(rows, 9, "{table}");
    assert!(!table.contains("duplicate"), "{table}");
    // Then each server's store and the space left beside it.
    for shard in ["shard-a", "shard-b"] {
        let line = format!("server {shard}: store ");
        assert!(
            table
                .lines()
                .any(|l| l.starts_with(&line) && l.ends_with(" free on its disk")),
            "{table}"
        );
    }

    // A crash of shard-b: its axes show offline, shard-a's learn on.
    server_b.kill();
    let down = wait_for(
        &rig_a,
        "shard-b's axes offline",
        Duration::from_secs(30),
        |rows| {
            shard_b.iter().all(|id| {
                rows.get(*id)
                    .is_some_and(|r| r[0]["server_offline"] == true)
            })
        },
    )
    .unwrap();
    let text = rig_a.client(&["status"]).unwrap();
    for id in shard_b {
        let line = text
            .lines()
            .find(|l| l.starts_with(id))
            .unwrap_or_else(|| panic!("no row for {id} in\n{text}"));
        assert!(line.ends_with("server offline"), "{line}");
    }
    let before: Vec<u64> = shard_a.iter().map(|id| iteration(&down[*id][0])).collect();
    let later = wait_for(
        &rig_a,
        "shard-a learning on",
        Duration::from_secs(60),
        |rows| {
            shard_a
                .iter()
                .zip(&before)
                .all(|(id, b)| rows.get(*id).is_some_and(|r| iteration(&r[0]) >= b + 10))
        },
    )
    .unwrap();
    for id in shard_b {
        assert_eq!(later[id].len(), 1, "{id}");
        assert_eq!(later[id][0]["server_offline"], true, "{id}");
    }

    // Restarted from its store, shard-b takes its axes back and the plant finishes them all.
    let _server_b = rig_b.start_server().unwrap();
    assert!(plant.wait(Duration::from_secs(180)).unwrap().success());

    for (i, axis) in all.iter().enumerate() {
        let history = rig_a.history(axis).unwrap();
        let expected = offline(SEED + i as u64, TRIALS);
        assert_history_equals(axis, &history, &expected);
        let (first, last) = (history[0].1, history[history.len() - 1].1);
        assert!(last < first / 2.0, "axis {axis}: E_rms {first} -> {last}");
    }
    let rows = status_rows(&rig_a).unwrap();
    assert_eq!(rows.len(), 8, "{rows:#?}");
    assert!(rows
        .values()
        .all(|r| r.len() == 1 && iteration(&r[0]) == TRIALS));
}

#[test]
fn a_second_server_leaves_an_axis_the_first_serves_and_names_it() {
    let router = Router::start().unwrap();
    let rig_a = Rig::behind(&router.endpoint, "shard-a", &axes_toml(&["x"])).unwrap();
    let _server_a = rig_a.start_server().unwrap();
    let args = [
        "sim",
        "--axis",
        "x",
        "--noise",
        "0.05",
        "--seed",
        "7",
        "--trials",
        "80",
        "--period-ms",
        "25",
    ];
    let plant = Proc::spawn(rig_a.command("ilc-plant-sim", &args)).unwrap();
    wait_for(&rig_a, "x at trial 10", Duration::from_secs(60), |rows| {
        rows.get("x").is_some_and(|r| iteration(&r[0]) >= 10)
    })
    .unwrap();

    // shard-c has x in its file too, and y.
    let rig_c = Rig::behind(&router.endpoint, "shard-c", &axes_toml(&["x", "y"])).unwrap();
    let server_c = rig_c.start_server().unwrap();
    server_c
        .wait_for_line(
            "ilc-server refused axis x: server shard-a serves it",
            Duration::from_secs(10),
        )
        .unwrap();

    // Listed once each, x by its owner with the refusal beside it, while the plant runs.
    for _ in 0..5 {
        let rows = status_rows(&rig_a).unwrap();
        assert_eq!(rows["x"].len(), 1, "{rows:#?}");
        assert_eq!(rows["x"][0]["servers"], serde_json::json!(["shard-a"]));
        assert_eq!(rows["x"][0]["refused_by"], serde_json::json!(["shard-c"]));
        assert_eq!(rows["y"][0]["servers"], serde_json::json!(["shard-c"]));
        std::thread::sleep(Duration::from_millis(200));
    }
    let table = rig_a.client(&["status"]).unwrap();
    let x = table.lines().find(|l| l.starts_with("x ")).unwrap();
    assert!(
        x.contains("shard-a") && x.ends_with("refused by shard-c"),
        "{x}"
    );

    // shard-c never answered x: the plant's run is the offline run, trial for trial.
    assert!(plant.wait(Duration::from_secs(120)).unwrap().success());
    let r = reference::samples(&ReferenceSpec::paper_chirp(100.0)).unwrap();
    let mut law = ilc_core::law::build(&preset("ag-mfiic").unwrap(), &r).unwrap();
    let sim = SimulatedPlant::new(
        TransferFunction::linear_motor(),
        TrialMode::Periodic,
        OutputNoise::new(NOISE, 7),
        r.len(),
    )
    .unwrap();
    let expected = ilc_core::run(law.as_mut(), &sim, &r, 80).unwrap().e_rms;
    assert_history_equals("x", &rig_a.history("x").unwrap(), &expected);

    // Asked to create x by name, shard-c refuses and names the owner.
    let out = ilc_tests::run(
        rig_c.command(
            "ilc-client",
            &[
                "axis",
                "create",
                "--id",
                "x",
                "--law",
                "mfiic",
                "--chirp-f1",
                "100",
                "--server",
                "shard-c",
            ],
        ),
        Duration::from_secs(30),
    )
    .unwrap();
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("axis-exists") && stderr.contains("shard-a"),
        "{stderr}"
    );
}
