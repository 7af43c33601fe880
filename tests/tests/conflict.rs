//! Two plants on one axis: the server takes exactly one plant's trial per iteration, the
//! other plant is told `conflict` and exits non-zero naming the axis and the trial, and the
//! history is what one plant at a time would have made.

use std::process::Output;
use std::time::Duration;

use ilc_core::law::grammar::preset;
use ilc_core::plant::{OutputNoise, SimulatedPlant, TransferFunction, TrialMode};
use ilc_core::{reference, run_changing, RunOptions};
use ilc_proto::ReferenceSpec;
use ilc_tests::{run, Rig};

const NOISE: f64 = 0.1;
const TRIALS: u64 = 8;

fn sim(seed: u64) -> SimulatedPlant {
    SimulatedPlant::new(
        TransferFunction::linear_motor(),
        TrialMode::Periodic,
        OutputNoise::new(NOISE, seed),
        2000,
    )
    .unwrap()
}

/// E_rms per trial, run offline: plant `first` until trial `from`, then plant `then`.
fn offline(first: u64, from: u64, then: u64) -> Vec<f64> {
    let r = reference::samples(&ReferenceSpec::paper_chirp(100.0)).unwrap();
    let mut law = ilc_core::law::build(&preset("ag-mfiic").unwrap(), &r).unwrap();
    let changes = [(from, sim(then))];
    run_changing(
        law.as_mut(),
        &sim(first),
        &changes,
        &r,
        TRIALS,
        RunOptions::default(),
    )
    .unwrap()
    .e_rms
}

/// `ilc-plant-sim sim` on axis `c` with noise seed `seed`, run to its end on a thread.
fn plant(rig: &Rig, seed: u64, extra: &[&str]) -> std::thread::JoinHandle<Output> {
    let (seed, trials) = (seed.to_string(), TRIALS.to_string());
    let mut args = vec![
        "sim", "--axis", "c", "--noise", "0.1", "--seed", &seed, "--trials", &trials,
    ];
    args.extend_from_slice(extra);
    let cmd = rig.command("ilc-plant-sim", &args);
    std::thread::spawn(move || run(cmd, Duration::from_secs(120)).unwrap())
}

#[test]
fn of_two_plants_on_one_axis_one_keeps_it_and_the_other_exits_naming_the_conflict() {
    let rig = Rig::new(&ilc_tests::axis_toml("c", "ag-mfiic", 2000)).unwrap();
    let _server = rig.start_server().unwrap();
    // The first plant starts a trial every 3 s; the second joins after its first trial and
    // runs as fast as it can, so the two report the same trial within the first's period.
    let first = plant(&rig, 1, &["--period-ms", "3000"]);
    rig.wait_for_iteration("c", 1, Duration::from_secs(60))
        .unwrap();
    let second = plant(&rig, 2, &[]);
    let outputs = [(1, first.join().unwrap()), (2, second.join().unwrap())];

    let (winners, losers): (Vec<_>, Vec<_>) = outputs.iter().partition(|(_, o)| o.status.success());
    let stderr = |o: &Output| String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(
        winners.len() == 1 && losers.len() == 1,
        "not one winner and one loser: {:?}",
        outputs
            .iter()
            .map(|(seed, o)| (seed, o.status, stderr(o)))
            .collect::<Vec<_>>()
    );
    let (winner, loser) = (winners[0].0, losers[0]);
    let message = stderr(&loser.1);
    let at = message
        .split("axis c: trial ")
        .nth(1)
        .and_then(|rest| rest.split(' ').next())
        .and_then(|k| k.parse::<u64>().ok())
        .unwrap_or_else(|| panic!("the loser does not name the trial: {message}"));
    assert!(
        message.contains(&format!(
            "axis c: trial {at} conflicts with the trial the server recorded"
        )) && message.contains("another plant is driving axis c"),
        "{message}"
    );
    assert!(
        at >= 2,
        "the second plant joined after trial 1, not at {at}"
    );

    // One record per trial, and the E_rms of one plant at a time: the first up to the
    // conflict, the winner from there (the first throughout, if it won).
    let history = rig.history("c").unwrap();
    let iterations: Vec<u64> = history.iter().map(|h| h.0).collect();
    assert_eq!(iterations, (1..=TRIALS).collect::<Vec<_>>());
    let expected = offline(1, at, winner);
    for ((i, got, _), want) in history.iter().zip(&expected) {
        assert!(
            (got - want).abs() <= 1e-12,
            "trial {i}: networked {got} vs offline {want}"
        );
    }
    // Not what a run with both plants' trials mixed in would give.
    let other = if winner == 1 { 2 } else { 1 };
    assert_ne!(expected, offline(1, at, other));

    let status = rig.status("c").unwrap();
    assert!(status["conflicts"].as_u64().unwrap() >= 1, "{status}");
    let table = rig.client(&["status"]).unwrap();
    assert!(table.contains("CONFLICTS: "), "{table}");
}
