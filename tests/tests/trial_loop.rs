//! The real binaries on loopback: a learning run, a server crash, a stalled neighbour and a
//! client with no server (the exec bridge's drives are in bridge.rs).

use std::time::Duration;

use ilc_core::law::grammar::preset;
use ilc_core::plant::{OutputNoise, SimulatedPlant, TransferFunction, TrialMode};
use ilc_core::reference;
use ilc_proto::{LawSpec, ReferenceSpec};
use ilc_tests::{run, Proc, Rig};

fn axis(id: &str, law: &str) -> String {
    ilc_tests::axis_toml(id, law, 2000)
}

/// E_rms per trial of the same law, plant and seed, run offline.
fn offline(spec: LawSpec, noise: f64, seed: u64, trials: u64) -> Vec<f64> {
    let r = reference::samples(&ReferenceSpec::paper_chirp(100.0)).unwrap();
    let mut law = ilc_core::law::build(&spec, &r).unwrap();
    let plant = SimulatedPlant::new(
        TransferFunction::linear_motor(),
        TrialMode::Periodic,
        OutputNoise::new(noise, seed),
        r.len(),
    )
    .unwrap();
    ilc_core::run(law.as_mut(), &plant, &r, trials)
        .unwrap()
        .e_rms
}

fn assert_history_equals(history: &[(u64, f64, Option<f64>)], expected: &[f64]) {
    let iterations: Vec<u64> = history.iter().map(|h| h.0).collect();
    let want: Vec<u64> = (1..=expected.len() as u64).collect();
    assert_eq!(iterations, want, "history has a gap or a duplicate");
    for ((i, got, _), want) in history.iter().zip(expected) {
        assert!(
            (got - want).abs() <= 1e-12,
            "trial {i}: networked {got} vs offline {want}"
        );
    }
}

fn sim_plant(rig: &Rig, axis: &str, noise: &str, seed: &str, trials: &str) -> Proc {
    let args = [
        "sim", "--axis", axis, "--noise", noise, "--seed", seed, "--trials", trials,
    ];
    Proc::spawn(rig.command("ilc-plant-sim", &args)).unwrap()
}

#[test]
fn a_networked_run_equals_the_offline_run() {
    let rig = Rig::new(&axis("x", "ag-mfiic")).unwrap();
    let _server = rig.start_server().unwrap();
    let plant = sim_plant(&rig, "x", "0.1", "7", "200");
    assert!(plant.wait(Duration::from_secs(120)).unwrap().success());

    let status = rig.status("x").unwrap();
    assert_eq!(status["iteration"], 200, "{status}");
    assert_eq!(status["law"], "ag-mfiic");
    let history = rig.history("x").unwrap();
    assert_history_equals(&history, &offline(preset("ag-mfiic").unwrap(), 0.1, 7, 200));
    assert!(
        history.iter().all(|h| h.2.is_some()),
        "the simulator reports y_clean"
    );

    let plot = rig.dir.path().join("x.svg");
    rig.client(&["plot", "--axis", "x", "-o", plot.to_str().unwrap()])
        .unwrap();
    assert!(std::fs::read_to_string(plot).unwrap().contains("<svg"));
    let export = rig.client(&["export", "--axis", "x"]).unwrap();
    assert_eq!(export.lines().count(), 2001, "header and N samples");
}

#[test]
fn a_killed_server_restarts_from_its_store_and_the_plant_carries_on() {
    let rig = Rig::new(&axis("x", "ag-frf")).unwrap();
    let mut server = rig.start_server().unwrap();
    let plant = sim_plant(&rig, "x", "0.5", "3", "150");
    rig.wait_for_iteration("x", 40, Duration::from_secs(60))
        .unwrap();
    server.kill();
    std::thread::sleep(Duration::from_millis(500));
    let _server = rig.start_server().unwrap();
    assert!(plant.wait(Duration::from_secs(120)).unwrap().success());

    let history = rig.history("x").unwrap();
    assert_history_equals(&history, &offline(preset("ag-frf").unwrap(), 0.5, 3, 150));
}

#[test]
fn a_stalled_plant_does_not_stall_another_axis() {
    let rig = Rig::new(&(axis("stuck", "mfiic") + &axis("free", "ag-mfiic"))).unwrap();
    let _server = rig.start_server().unwrap();
    // A drive that takes the first input and never answers.
    let stalled = Proc::spawn(rig.command(
        "ilc-plant-sim",
        &[
            "bridge",
            "--axis",
            "stuck",
            "--exec",
            "read line; sleep 600",
            "--no-limits",
        ],
    ))
    .unwrap();
    let free = sim_plant(&rig, "free", "0.02", "1", "60");
    assert!(free.wait(Duration::from_secs(120)).unwrap().success());
    assert_eq!(rig.status("free").unwrap()["iteration"], 60);
    assert_eq!(rig.status("stuck").unwrap()["iteration"], 0);
    drop(stalled);
}

#[test]
fn the_client_without_a_server_fails_quickly_naming_the_endpoint() {
    let endpoint = ilc_tests::endpoint(ilc_tests::free_port());
    let mut cmd = std::process::Command::new(ilc_tests::binary("ilc-client"));
    cmd.args(["status", "--connect", &endpoint, "--timeout-ms", "1000"]);
    let out = run(cmd, Duration::from_secs(20)).unwrap();
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains(&endpoint), "{stderr}");
}

/// `plot` against a real server: archived runs overlaid, a range of trials, and one trial's
/// u with the limits of the axis's definition and its y over r; a bad combination is refused
/// before anything is written.
#[test]
fn the_client_plots_runs_trials_limits_and_y() {
    let rig = Rig::new(&format!(
        "{}limits = {{ u_min = -0.5, u_max = 0.5 }}\n",
        axis("c", "ag-mfiic")
    ))
    .unwrap();
    let _server = rig.start_server().unwrap();
    let plant = |trials: &str| {
        let args = ["sim", "--axis", "c", "--noise", "0.01", "--trials", trials];
        let out = run(rig.command("ilc-plant-sim", &args), Duration::from_secs(60)).unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
    };
    plant("6");
    rig.client(&["axis", "reset", "--axis", "c", "--yes"])
        .unwrap();
    plant("4");
    let file = |name: &str| rig.dir.path().join(name).to_str().unwrap().to_string();

    let runs = file("runs.svg");
    let said = rig
        .client(&[
            "plot", "--axis", "c", "--runs", "1,2", "--log-x", "-o", &runs,
        ])
        .unwrap();
    assert!(said.contains("axis c run 1: plotted 6 trials"), "{said}");
    assert!(said.contains("axis c run 2: plotted 4 trials"), "{said}");
    let svg = std::fs::read_to_string(&runs).unwrap();
    assert!(svg.contains("c run 1 (ag-mfiic)") && svg.contains("c run 2 (ag-mfiic)"));

    let said = rig
        .client(&[
            "plot",
            "--axis",
            "c",
            "--run",
            "1",
            "--trials",
            "2..5",
            "-o",
            &file("r1.svg"),
        ])
        .unwrap();
    assert!(said.contains("axis c run 1: plotted 4 trials"), "{said}");

    let u = file("u.svg");
    rig.client(&[
        "plot", "--axis", "c", "--what", "u", "--trial", "3", "--run", "1", "-o", &u,
    ])
    .unwrap();
    let svg = std::fs::read_to_string(&u).unwrap();
    // Drawn, or named "(off the chart)" when the input keeps far inside them.
    assert!(
        svg.contains("u_min = -0.5") && svg.contains("u_max = 0.5"),
        "{svg}"
    );
    assert!(svg.contains("run 1, trial 3: input u(t)"));
    let y = file("y.svg");
    rig.client(&[
        "plot", "--axis", "c", "--what", "y", "--trial", "2", "-o", &y,
    ])
    .unwrap();
    assert!(std::fs::read_to_string(&y)
        .unwrap()
        .contains("output y(t) over reference r(t)"));

    let refused = file("refused.svg");
    let args = [
        "plot", "--axis", "c", "--what", "u", "--trial", "1", "--runs", "1,2", "-o", &refused,
    ];
    let out = run(rig.command("ilc-client", &args), Duration::from_secs(30)).unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--run names 2"));
    assert!(!std::path::Path::new(&refused).exists(), "nothing written");
}
