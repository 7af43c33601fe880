//! The safety envelope through the real server binary: a plant in this process drives an axis
//! over Zenoh and checks every input it receives.

use std::time::Duration;

use ilc_core::envelope::Envelope;
use ilc_core::law::grammar::preset;
use ilc_core::plant::{OutputNoise, SimulatedPlant, TransferFunction, TrialMode};
use ilc_core::reference;
use ilc_link::{Link, LinkConfig};
use ilc_proto::{
    HoldReason, InputRequest, Limits, Message, NextInput, ReferenceSpec, StatusRequest, TrialReport,
};
use ilc_tests::Rig;

/// An MFIIC/AG-MFIIC axis on the paper's 100 Hz chirp with extra TOML lines.
fn axis(id: &str, law: &str, extra: &str) -> String {
    format!(
        "{}\n{extra}\n\n",
        ilc_tests::axis_toml(id, law, 2000).trim_end()
    )
}

async fn connect(rig: &Rig) -> Link {
    let mut config = LinkConfig::client(rig.endpoint());
    config.timeout = Duration::from_secs(10);
    Link::open(config).await.unwrap()
}

async fn next_input(link: &Link, axis: &str, msg: Message) -> NextInput {
    match link.request(&link.keys().trial(axis), &msg).await.unwrap() {
        Message::NextInput(input) => input,
        other => panic!("expected a NextInput, got {other:?}"),
    }
}

fn plant(noise: f64, seed: u64) -> SimulatedPlant {
    SimulatedPlant::new(
        TransferFunction::linear_motor(),
        TrialMode::Periodic,
        OutputNoise::new(noise, seed),
        2000,
    )
    .unwrap()
}

/// Runs `ilc-plant-sim sim` on `axis` for `trials` trials at noise 0.01 against `rig`'s
/// server, which must succeed; returns what it printed.
fn sim(rig: &Rig, axis: &str, trials: &str) -> String {
    let args = ["sim", "--axis", axis, "--noise", "0.01", "--trials", trials];
    let out = ilc_tests::run(rig.command("ilc-plant-sim", &args), Duration::from_secs(60)).unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// Drives `trials` trials of `axis` with `plant`, checking each input against `limits`;
/// returns every input received (u_1 first) and every E_rms the server reported.
async fn drive(
    link: &Link,
    axis: &str,
    plant: &SimulatedPlant,
    limits: &Limits,
    trials: u64,
) -> (Vec<Vec<f64>>, Vec<f64>) {
    let envelope = Envelope::new(limits).unwrap();
    let mut input = next_input(
        link,
        axis,
        InputRequest {
            axis: axis.into(),
            task: None,
        }
        .into(),
    )
    .await;
    let mut inputs: Vec<Vec<f64>> = Vec::new();
    let mut e_rms = Vec::new();
    for trial in 1..=trials {
        assert_eq!(input.iteration, trial);
        if let Err(v) = envelope.check(&input.u, inputs.last().map(Vec::as_slice)) {
            panic!("trial {trial}: the server sent an input outside the limits: {v}");
        }
        let measured = plant.run(trial, &input.u).unwrap();
        inputs.push(std::mem::take(&mut input.u));
        let report = TrialReport {
            axis: axis.into(),
            iteration: trial,
            y: measured.y,
            y_clean: None,
            drive: None,
            task: None,
        };
        input = next_input(link, axis, report.into()).await;
        let e = input.e_rms.expect("a reply to a trial carries its E_rms");
        assert!(e.is_finite(), "trial {trial}: E_rms {e}");
        e_rms.push(e);
    }
    (inputs, e_rms)
}

#[tokio::test(flavor = "multi_thread")]
async fn mfiic_at_noise_1_never_receives_an_input_outside_the_limits() {
    let limits = Limits {
        u_min: Some(-2.0),
        u_max: Some(2.0),
        max_slew: Some(0.2),
        max_change_rms: None,
        boundary: None,
        u_rest: None,
    };
    let rig = Rig::new(&axis(
        "m",
        "mfiic",
        "limits = { u_min = -2.0, u_max = 2.0, max_slew = 0.2 }",
    ))
    .unwrap();
    let _server = rig.start_server().unwrap();
    let link = connect(&rig).await;
    let (inputs, _) = drive(&link, "m", &plant(1.0, 11), &limits, 300).await;
    // The limits bind: without them MFIIC sends |u| of 16–41 here.
    let max = inputs.iter().flatten().fold(0.0_f64, |m, v| m.max(v.abs()));
    assert!(max > 1.9, "the limits never bound (max |u| = {max})");
    let status = match link
        .request(
            &link.keys().status("m"),
            &StatusRequest {
                axis: Some("m".into()),
            }
            .into(),
        )
        .await
        .unwrap()
    {
        Message::AxisStatus(s) => s,
        other => panic!("{other:?}"),
    };
    assert!(status.clamps.inputs > 0, "{:?}", status.clamps);
    assert_eq!(status.limits, limits);
    link.close().await.unwrap();
}

#[tokio::test(flavor = "multi_thread")]
async fn limits_that_never_bind_give_the_unlimited_run_exactly() {
    let limits = Limits {
        u_min: Some(-100.0),
        u_max: Some(100.0),
        max_slew: None,
        max_change_rms: None,
        boundary: None,
        u_rest: None,
    };
    let rig = Rig::new(&axis(
        "g",
        "ag-mfiic",
        "limits = { u_min = -100.0, u_max = 100.0 }",
    ))
    .unwrap();
    let _server = rig.start_server().unwrap();
    let link = connect(&rig).await;
    let (_, networked) = drive(&link, "g", &plant(1.0, 5), &limits, 300).await;
    link.close().await.unwrap();

    let r = reference::samples(&ReferenceSpec::paper_chirp(100.0)).unwrap();
    let mut law = ilc_core::law::build(&preset("ag-mfiic").unwrap(), &r).unwrap();
    let offline = ilc_core::run(law.as_mut(), &plant(1.0, 5), &r, 300).unwrap();
    assert_eq!(
        networked, offline.e_rms,
        "not bit for bit the unlimited run"
    );
}

#[tokio::test(flavor = "multi_thread")]
async fn a_forged_report_holds_the_axis_and_the_reply_is_the_best_input() {
    let rig = Rig::new(&axis(
        "f",
        "ag-mfiic",
        "guard = { diverge_factor = 3.0, abort_rms = 5.0 }",
    ))
    .unwrap();
    let _server = rig.start_server().unwrap();
    let link = connect(&rig).await;
    let (inputs, e_rms) = drive(&link, "f", &plant(0.01, 2), &Limits::default(), 20).await;
    let best = (0..e_rms.len())
        .min_by(|&a, &b| e_rms[a].total_cmp(&e_rms[b]))
        .unwrap();

    let r = reference::samples(&ReferenceSpec::paper_chirp(100.0)).unwrap();
    let forged = TrialReport {
        axis: "f".into(),
        iteration: 21,
        y: r.iter().map(|v| 1e-7 * v).collect(),
        y_clean: None,
        drive: None,
        task: None,
    };
    let reply = next_input(&link, "f", forged.into()).await;
    let hold = reply.held.expect("the forged report did not hold the axis");
    assert!(
        matches!(
            hold.reason,
            HoldReason::Diverged { .. } | HoldReason::Aborted { .. }
        ),
        "{hold}"
    );
    assert_eq!(hold.trial, 21);
    assert_eq!(hold.rollback_to, Some(best as u64 + 1));
    assert_eq!(
        reply.u, inputs[best],
        "the reply is not the best input so far"
    );
    // Held: an input request gets the held input again.
    let again = next_input(
        &link,
        "f",
        InputRequest {
            axis: "f".into(),
            task: None,
        }
        .into(),
    )
    .await;
    assert_eq!((again.iteration, &again.u), (22, &inputs[best]));
    assert_eq!(again.held, Some(hold));
    link.close().await.unwrap();
}

/// The operator's side through `ilc-client`: hold, resume, reset into a new run, and the old
/// run's history still there.
#[test]
fn hold_resume_and_reset_through_the_client_keep_every_trial() {
    let rig = Rig::new(&axis(
        "c",
        "ag-mfiic",
        "limits = { u_max = 5.0, u_min = -5.0 }",
    ))
    .unwrap();
    let _server = rig.start_server().unwrap();
    let plant = |trials: &str| sim(&rig, "c", trials);
    let free = plant("5");
    assert!(!free.contains("held"), "{free}");
    let held = rig.client(&["axis", "hold", "--axis", "c"]).unwrap();
    assert!(held.contains("axis c held"), "{held}");
    assert_eq!(rig.status("c").unwrap()["held"]["trial"], 5);
    // Held trials are recorded, not learned: the input stays.
    let driven = plant("8");
    // The plant says it drove the held input, and why the axis is held.
    assert!(
        driven.contains("3 driven with the held input (axis held: held by hand at trial 5"),
        "{driven}"
    );
    let history = rig.client(&["history", "--axis", "c", "--csv"]).unwrap();
    let held_rows = history.lines().filter(|l| l.contains(",held,")).count();
    assert_eq!(held_rows, 3, "{history}");
    let resumed = rig.client(&["axis", "resume", "--axis", "c"]).unwrap();
    assert!(resumed.contains("resumed at trial 9"), "{resumed}");
    assert!(rig.status("c").unwrap()["held"].is_null());

    let reset = rig
        .client(&["axis", "reset", "--axis", "c", "--yes"])
        .unwrap();
    assert!(
        reset.contains("the old trials are run 1, now in run 2"),
        "{reset}"
    );
    plant("2");
    assert_eq!(rig.history("c").unwrap().len(), 2);
    let old = rig
        .client(&["history", "--axis", "c", "--run", "1", "--csv"])
        .unwrap();
    assert_eq!(old.lines().count(), 1 + 8, "{old}");
    let runs = rig
        .client(&["axis", "runs", "--axis", "c", "--json"])
        .unwrap();
    let runs: serde_json::Value = serde_json::from_str(&runs).unwrap();
    assert_eq!(runs.as_array().map(Vec::len), Some(2), "{runs}");
    assert_eq!(runs[0]["trials"], 8);
    assert!(runs[1]["archived_unix_ms"].is_null());
    let err = ilc_tests::run(
        rig.command("ilc-client", &["history", "--axis", "c", "--run", "3"]),
        Duration::from_secs(30),
    )
    .unwrap();
    assert!(!err.status.success());
    assert!(String::from_utf8_lossy(&err.stderr).contains("no run 3"));
}

/// A new axis starts from what another learned: `export`'s CSV as `axis create
/// --initial-input`, projected onto the new axis's limits; its units show in status; and `frf`
/// exports the plant the first axis's law estimated, which is eq. 19's within its confidence.
#[test]
fn an_exported_input_starts_a_new_axis_within_its_limits_and_frf_exports_the_plant() {
    let rig = Rig::new(&axis("a", "ag-frf", "")).unwrap();
    let _server = rig.start_server().unwrap();
    let sim = |axis: &str, trials: &str| sim(&rig, axis, trials);
    sim("a", "30");
    let learned = rig.status("a").unwrap()["last_e_rms"].as_f64().unwrap();
    let u_csv = rig.state_dir().join("a.csv");
    let u_path = u_csv.to_str().unwrap();
    rig.client(&["export", "--axis", "a", "-o", u_path])
        .unwrap();
    let exported: Vec<f64> = ilc_core::reference::read_last_column(&u_csv).unwrap();
    let peak = exported.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    assert!(peak > 2.0, "the learned input peaks at {peak}");

    // Started from a's input, b's first trial is as good as a's last, not u₁ = r's 0.99.
    let create = ["axis", "create", "--id", "b", "--law", "ag-frf"];
    let made = rig
        .client(&[&create[..], &["--units", "mm", "--initial-input", u_path]].concat())
        .unwrap();
    assert!(
        made.contains("axis b created") && !made.contains("limits moved"),
        "{made}"
    );
    sim("b", "1");
    let first = rig.status("b").unwrap();
    let e1 = first["last_e_rms"].as_f64().unwrap();
    assert!(
        e1 < 1.5 * learned,
        "trial 1 of b: E_rms {e1}, a's last {learned}"
    );
    let table = rig.client(&["status", "--axis", "b"]).unwrap();
    assert!(table.lines().nth(1).unwrap().contains(" mm "), "{table}");

    // Where the input breaks the new axis's limits it is projected before it is sent.
    let tight = [
        "axis",
        "create",
        "--id",
        "c",
        "--law",
        "ag-frf",
        "--u-max",
        "1",
        "--u-min",
        "-1",
        "--input-units",
        "V",
        "--initial-input",
        u_path,
    ];
    let made = rig.client(&tight).unwrap();
    assert!(
        made.contains("the limits moved") && made.contains(" V"),
        "{made}"
    );
    let sent = rig.client(&["export", "--axis", "c"]).unwrap();
    let sent: Vec<f64> = sent
        .lines()
        .skip(1)
        .map(|l| l.rsplit(',').next().unwrap().parse().unwrap())
        .collect();
    assert_eq!(sent.len(), exported.len());
    assert!(
        sent.iter().all(|u| u.abs() <= 1.0),
        "an input outside ±1 was stored for sending"
    );
    assert!(sent.iter().any(|u| (u.abs() - 1.0).abs() < 1e-12));

    // Refused before connecting, and nothing made: a file of the wrong length.
    let short = rig.state_dir().join("short.csv");
    std::fs::write(&short, "u\n0.5\n0.25\n").unwrap();
    let refused = ilc_tests::run(
        rig.command(
            "ilc-client",
            &[
                "axis",
                "create",
                "--id",
                "d",
                "--initial-input",
                short.to_str().unwrap(),
            ],
        ),
        Duration::from_secs(30),
    )
    .unwrap();
    let stderr = String::from_utf8_lossy(&refused.stderr);
    assert!(
        !refused.status.success()
            && stderr.contains("2 samples, but the axis's reference has 2000"),
        "{stderr}"
    );
    let all: serde_json::Value =
        serde_json::from_str(&rig.client(&["status", "--json"]).unwrap()).unwrap();
    let ids: Vec<&str> = all
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["id"].as_str().unwrap())
        .collect();
    assert_eq!(ids, ["a", "b", "c"]);

    // a's estimate of the plant, bin by bin: within 4 standard errors of eq. 19's response
    // where the chirp excites it, with its confidence near 1 there.
    let csv = rig.client(&["frf", "--axis", "a", "--csv"]).unwrap();
    let rows: Vec<Vec<String>> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(str::to_string).collect())
        .collect();
    assert_eq!(rows.len(), 1001);
    let motor = TransferFunction::linear_motor();
    let mut checked = 0;
    for row in &rows {
        let f: f64 = row[1].parse().unwrap();
        if !(1.0..=90.0).contains(&f) {
            continue;
        }
        let (re, im): (f64, f64) = (row[2].parse().unwrap(), row[3].parse().unwrap());
        let (variance, confidence): (f64, f64) = (row[6].parse().unwrap(), row[7].parse().unwrap());
        let g = motor.frequency_response(2.0 * std::f64::consts::PI * f * 1e-3);
        let off = (re - g.re).hypot(im - g.im);
        assert!(
            off <= 4.0 * variance.sqrt() + 1e-9 * g.norm(),
            "{f} Hz: off by {off}, σ {}",
            variance.sqrt()
        );
        assert!(confidence > 0.99, "{f} Hz: confidence {confidence}");
        checked += 1;
    }
    assert!(checked > 150, "{checked} bins checked");
    let svg = rig.state_dir().join("frf.svg");
    let plotted = rig
        .client(&["frf", "--axis", "a", "-o", svg.to_str().unwrap()])
        .unwrap();
    assert!(
        plotted.contains("plotted ag-frf's frequency response (1001 bins)"),
        "{plotted}"
    );
    assert!(std::fs::read_to_string(&svg)
        .unwrap()
        .contains("phase of Ĝ(f)"));
    // An inversion law keeps no model: refused, naming the laws that do.
    rig.client(&["axis", "create", "--id", "m", "--law", "mfiic"])
        .unwrap();
    let none = ilc_tests::run(
        rig.command("ilc-client", &["frf", "--axis", "m"]),
        Duration::from_secs(30),
    )
    .unwrap();
    let stderr = String::from_utf8_lossy(&none.stderr);
    assert!(
        !none.status.success()
            && stderr.contains("no-model")
            && stderr.contains("ag-frf and ag-lifted do"),
        "{stderr}"
    );
}

/// Through the real server, retention prunes as trials are committed: of 30 trials with
/// `signals_last = 5` and no every-k-th, the signals of trial 1 and of the last five stay, the
/// others are gone (their history stays); an axis's own table overrides the server's rule.
#[test]
fn the_server_prunes_signals_by_its_retention_and_an_axis_by_its_own() {
    let rig = Rig::new(&format!(
        "{}{}[retention]\nsignals_last = 5\nsignals_every = 0\n",
        axis("r", "mfiic", ""),
        axis("own", "mfiic", "retention = { signals_last = 10 }"),
    ))
    .unwrap();
    let _server = rig.start_server().unwrap();
    for id in ["r", "own"] {
        sim(&rig, id, "30");
    }
    let has = |id: &str, trial: u64| {
        let args = [
            "signals",
            "--axis",
            id,
            "--trial",
            &trial.to_string(),
            "--csv",
        ];
        ilc_tests::run(rig.command("ilc-client", &args), Duration::from_secs(30))
            .unwrap()
            .status
            .success()
    };
    let kept = |id: &str| (1..=30).filter(|&t| has(id, t)).collect::<Vec<u64>>();
    // Trial 1 always; the last 5 (r) or 10 (own); the best (mfiic has no guard: none).
    assert_eq!(kept("r"), [1, 26, 27, 28, 29, 30]);
    assert_eq!(kept("own"), [1, 21, 22, 23, 24, 25, 26, 27, 28, 29, 30]);
    assert_eq!(rig.history("r").unwrap().len(), 30, "the history stays");
}
