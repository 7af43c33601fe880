//! The exec bridge against the real server, driving the Python drives of plant-sim/README.md
//! exactly as printed there: protocol 2 (the default) and protocol 1.

use std::path::Path;
use std::time::Duration;

use ilc_core::reference;
use ilc_link::{Link, LinkConfig};
use ilc_proto::{History, HistoryRequest, Message, ReferenceSpec, TrialOutcome, TrialRecord};
use ilc_tests::{run, Rig};

const README: &str = include_str!("../../plant-sim/README.md");

/// The fenced block after `<!-- pinned: NAME -->` in plant-sim/README.md.
fn readme_block(name: &str) -> &'static str {
    let marker = format!("<!-- pinned: {name} -->");
    let after = &README[README
        .find(&marker)
        .unwrap_or_else(|| panic!("no {marker}"))..];
    let body = &after[after.find("```").unwrap()..];
    let body = &body[body.find('\n').unwrap() + 1..];
    &body[..body.find("```").unwrap()]
}

/// Writes the README's drive `name` to `dir` and returns the command that runs it.
fn readme_drive(dir: &Path, name: &str) -> String {
    let path = dir.join(format!("{name}.py"));
    std::fs::write(&path, readme_block(name)).unwrap();
    format!("python3 {}", path.display())
}

/// The drive's own limits as plant-sim/README.md's first bridge command gives them, its
/// state kept in `bridge-state` (relative: the bridge runs in the rig's directory).
const README_LIMITS: [&str; 10] = [
    "--u-min",
    "-3",
    "--u-max",
    "3",
    "--max-slew",
    "1.5",
    "--max-change-rms",
    "1",
    "--state-dir",
    "bridge-state",
];

/// The records of the run in progress, straight from the server.
fn records(rig: &Rig, axis: &str) -> Vec<TrialRecord> {
    let runtime = tokio::runtime::Runtime::new().unwrap();
    runtime.block_on(async {
        let link = Link::open(LinkConfig::client(rig.endpoint()))
            .await
            .unwrap();
        let request = Message::from(HistoryRequest {
            axis: axis.into(),
            from: 1,
            to: None,
            run: None,
        });
        let reply = link.request(&link.keys().history(axis), &request).await;
        let history: History = reply.unwrap().try_into().unwrap();
        history.records
    })
}

/// The 0.5 gain the README's stand-in drive applies: u_1 = r gives y = r/2, so E_rms,1 =
/// RMS(r)/2, and one MFIIC step inverts the gain exactly.
fn assert_learned_the_half_gain(records: &[TrialRecord]) {
    let r = reference::samples(&ReferenceSpec::paper_chirp(100.0)).unwrap();
    let half_rms = (r.iter().map(|v| v * v).sum::<f64>() / r.len() as f64).sqrt() / 2.0;
    let iterations: Vec<u64> = records.iter().map(|t| t.iteration).collect();
    assert_eq!(iterations, [1, 2, 3]);
    assert!(
        (records[0].e_rms - half_rms).abs() < 1e-12,
        "{}",
        records[0].e_rms
    );
    assert!(records[1].e_rms < 1e-12 && records[2].e_rms < 1e-12);
    assert!(records.iter().all(|t| t.e_rms_noise_free.is_none()));
    assert!(records.iter().all(|t| t.outcome == TrialOutcome::Learned));
}

#[test]
fn the_readme_protocol_2_drive_learns_and_its_status_is_recorded() {
    let rig = Rig::new(&ilc_tests::axis_toml("drive", "mfiic", 2000)).unwrap();
    let _server = rig.start_server().unwrap();
    let drive = readme_drive(rig.dir.path(), "v2-python-drive");
    let mut args = vec![
        "bridge", "--axis", "drive", "--exec", &drive, "--trials", "3",
    ];
    args.extend(README_LIMITS);
    let mut bridge = rig.command("ilc-plant-sim", &args);
    bridge.env("RUST_LOG", "off").current_dir(rig.dir.path());
    let out = run(bridge, Duration::from_secs(60)).unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        stdout.starts_with("axis drive: trials 1..=3 done, last e_rms ") && stdout.ends_with('\n'),
        "{stdout}"
    );

    let records = records(&rig, "drive");
    assert_learned_the_half_gain(&records);
    let kept = std::fs::read_to_string(rig.dir.path().join("bridge-state/drive.last-input"));
    assert!(
        kept.unwrap()
            .starts_with("# last input driven on axis drive: trial 3\n"),
        "the last input driven is kept"
    );
    assert!(
        records.iter().all(|t| t.drive_status == Some(0)),
        "the drive's status=0x0000 is recorded: {records:?}"
    );
    // The drive's own E_rms, against the reference file the bridge wrote, is the server's.
    let logged: Vec<(u64, f64)> = stderr
        .lines()
        .map(|line| {
            let (trial, e) = line
                .strip_prefix("trial ")
                .and_then(|l| l.split_once(": e_rms "))
                .unwrap_or_else(|| panic!("unexpected stderr line {line:?}"));
            (trial.parse().unwrap(), e.parse().unwrap())
        })
        .collect();
    assert_eq!(logged.len(), 3, "{stderr}");
    for ((trial, e), record) in logged.iter().zip(&records) {
        assert_eq!(*trial, record.iteration);
        assert!(
            (e - record.e_rms).abs() < 1e-12,
            "trial {trial}: {e} vs {}",
            record.e_rms
        );
    }
}

#[test]
fn the_readme_protocol_1_drive_learns_with_protocol_1() {
    let rig = Rig::new(&ilc_tests::axis_toml("drive", "mfiic", 2000)).unwrap();
    let _server = rig.start_server().unwrap();
    let drive = readme_drive(rig.dir.path(), "v1-python-drive");
    let args = [
        "bridge",
        "--axis",
        "drive",
        "--exec",
        &drive,
        "--trials",
        "3",
        "--protocol",
        "1",
        "--u-min",
        "-3",
        "--u-max",
        "3",
        "--max-slew",
        "1.5",
    ];
    let out = run(rig.command("ilc-plant-sim", &args), Duration::from_secs(60)).unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let records = records(&rig, "drive");
    assert_learned_the_half_gain(&records);
    assert!(records.iter().all(|t| t.drive_status.is_none()));

    // The same program under the default protocol fails at once, and says why.
    let mut args = vec!["bridge", "--axis", "drive", "--exec", &drive];
    args.extend(&README_LIMITS[..6]);
    let out = run(rig.command("ilc-plant-sim", &args), Duration::from_secs(60)).unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        stderr.contains("axis drive: trial 4: drive program")
            && stderr.contains("run the bridge with --protocol 1"),
        "{stderr}"
    );
    assert_eq!(
        self::records(&rig, "drive").len(),
        3,
        "nothing was reported"
    );
}
