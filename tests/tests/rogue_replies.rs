//! A rogue peer that answers every plant request on `ilc/axis/*/trial` at once with |u| = 50,
//! racing the real server, with no access control: `ilc-plant-sim sim` and `bridge` drive
//! only the owner's inputs, talking to the server directly and behind a router. The reply's
//! source (the replier's Zenoh session id) is checked against the axis's owner token.

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::Duration;

use ilc_core::law::grammar::preset;
use ilc_core::plant::{OutputNoise, SimulatedPlant, TransferFunction, TrialMode};
use ilc_core::reference;
use ilc_link::{Link, LinkConfig};
use ilc_proto::{codec, Message, NextInput, ReferenceSpec};
use ilc_tests::{run, Rig, Router};

const TRIALS: u64 = 20;
const WAIT: Duration = Duration::from_secs(120);

/// A peer on `connect` answering every trial-key query of every axis with |u| = 50 for the
/// iteration the plant would expect. Counts the queries it answered.
struct Rogue {
    answered: Arc<AtomicUsize>,
    _runtime: tokio::runtime::Runtime,
}

impl Rogue {
    fn start(connect: &str) -> Rogue {
        let runtime = tokio::runtime::Runtime::new().unwrap();
        let answered = Arc::new(AtomicUsize::new(0));
        let count = Arc::clone(&answered);
        let connect = connect.to_string();
        runtime.block_on(async move {
            let link = Link::open(LinkConfig::client(connect)).await.unwrap();
            let queryable = link
                .session()
                .declare_queryable(link.keys().trial("*"))
                .await
                .unwrap();
            let keys = link.keys().clone();
            tokio::spawn(async move {
                let _link = link;
                while let Ok(query) = queryable.recv_async().await {
                    let Some(payload) = query.payload() else {
                        continue;
                    };
                    let Ok(msg) = codec::decode(&payload.to_bytes()) else {
                        continue;
                    };
                    let axis = keys
                        .axis_of(query.key_expr().as_str())
                        .unwrap_or("x")
                        .to_string();
                    let (n, iteration) = match &msg {
                        Message::TrialReport(r) => (r.y.len(), r.iteration + 1),
                        _ => (2000, 1),
                    };
                    let forged = Message::NextInput(NextInput {
                        axis,
                        iteration,
                        u: vec![50.0; n],
                        gain: None,
                        e_rms: None,
                        clamp: None,
                        held: None,
                    });
                    let bytes = codec::encode(&forged).unwrap();
                    if query.reply(query.key_expr().clone(), bytes).await.is_ok() {
                        count.fetch_add(1, Ordering::Relaxed);
                    }
                }
            });
        });
        Rogue {
            answered,
            _runtime: runtime,
        }
    }

    fn answered(&self) -> usize {
        self.answered.load(Ordering::Relaxed)
    }
}

/// x for the simulator, b for the bridge.
fn axes() -> String {
    ilc_tests::axis_toml("x", "mfiic", 2000) + &ilc_tests::axis_toml("b", "mfiic", 2000)
}

/// E_rms per trial of mfiic on the eq. 19 motor with noise 0.05, seed 7, run offline.
fn offline(trials: u64) -> Vec<f64> {
    let r = reference::samples(&ReferenceSpec::paper_chirp(100.0)).unwrap();
    let mut law = ilc_core::law::build(&preset("mfiic").unwrap(), &r).unwrap();
    let plant = SimulatedPlant::new(
        TransferFunction::linear_motor(),
        TrialMode::Periodic,
        OutputNoise::new(0.05, 7),
        r.len(),
    )
    .unwrap();
    ilc_core::run(law.as_mut(), &plant, &r, trials)
        .unwrap()
        .e_rms
}

/// The simulator with the rogue on the link: its run is the offline run, trial for trial,
/// so every input it drove was the server's.
fn sim_drives_only_the_owners_inputs(rig: &Rig, rogue: &Rogue) {
    let trials = TRIALS.to_string();
    let args = [
        "sim", "--axis", "x", "--noise", "0.05", "--seed", "7", "--trials", &trials,
    ];
    let out = run(rig.command("ilc-plant-sim", &args), WAIT).unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    let dropped = stderr
        .lines()
        .filter(|l| l.contains("dropping a reply that does not come from the axis's owner"))
        .count();
    println!("the simulator dropped {dropped} of the rogue's replies in {TRIALS} trials");
    assert!(dropped > 0, "the rogue never answered first: {stderr}");
    let history = rig.history("x").unwrap();
    let expected = offline(TRIALS);
    assert_eq!(history.len(), expected.len(), "{history:?}");
    for ((i, got, _), want) in history.iter().zip(&expected) {
        assert!(
            (got - want).abs() <= 1e-12,
            "trial {i}: E_rms {got} with the rogue, {want} offline"
        );
    }
    assert!(
        rogue.answered() >= TRIALS as usize,
        "the rogue answered only {} queries: the test did not race it",
        rogue.answered()
    );
}

/// The bridge on axis b, limited to ±2.5 around a half-gain drive (MFIIC then sends
/// u = r, then 2r): it would refuse the rogue's 50 and stop; it runs every trial instead.
fn bridge_drives_only_the_owners_inputs(rig: &Rig, rogue: &Rogue) {
    let before = rogue.answered();
    let drive = "python3 -u -c 'import sys\nfor line in sys.stdin:\n    print(\" \".join(repr(0.5 * float(v)) for v in line.split()), flush=True)'";
    let trials = TRIALS.to_string();
    let args = [
        "bridge",
        "--axis",
        "b",
        "--protocol",
        "1",
        "--exec",
        drive,
        "--u-min",
        "-2.5",
        "--u-max",
        "2.5",
        "--max-slew",
        "1.5",
        "--trials",
        &trials,
    ];
    let out = run(rig.command("ilc-plant-sim", &args), WAIT).unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(!stderr.contains("refusing to drive"), "{stderr}");
    let history = rig.history("b").unwrap();
    assert_eq!(history.len() as u64, TRIALS);
    assert!(
        history[1..].iter().all(|(_, e, _)| *e < 1e-9),
        "MFIIC inverts the half gain at once: {history:?}"
    );
    assert!(
        rogue.answered() > before,
        "the rogue did not race the bridge"
    );
}

#[test]
fn a_rogue_peer_answering_for_the_server_is_never_driven() {
    let rig = Rig::new(&axes()).unwrap();
    let _server = rig.start_server().unwrap();
    let rogue = Rogue::start(&rig.connect);
    sim_drives_only_the_owners_inputs(&rig, &rogue);
    bridge_drives_only_the_owners_inputs(&rig, &rogue);
}

#[test]
fn behind_a_router_the_reply_names_the_server_and_the_rogue_is_never_driven() {
    let router = Router::start().unwrap();
    let rig = Rig::behind(&router.endpoint, "main", &axes()).unwrap();
    let _server = rig.start_server().unwrap();
    let rogue = Rogue::start(&router.endpoint);
    sim_drives_only_the_owners_inputs(&rig, &rogue);
    bridge_drives_only_the_owners_inputs(&rig, &rogue);
}
