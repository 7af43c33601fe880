//! ag-lifted against the floor from rest: with limits that bind, the law's noise-free error
//! settles at e*, the constrained least-squares optimum that `optimum` computes.

use ilc_core::law::grammar::{resolve, Context, LawParams};
use ilc_core::plant::{OutputNoise, SimulatedPlant, TransferFunction, TrialMode};
use ilc_proto::Limits;
use ilc_repro::optimum::floor_from_rest;
use ilc_repro::{run_with, RunOptions};

#[test]
fn with_binding_limits_the_lifted_law_settles_at_the_constrained_optimum() {
    // g = [0, 0.6, 0.25, −0.1]: the unconstrained optimum needs |u| well above 1.
    let g = TransferFunction::from_polynomials(&[0.6, 0.25, -0.1], &[1.0, 0.0, 0.0, 0.0]).unwrap();
    let r = ilc_core::reference::chirp(1.0, 0.0, 50.0, 200, 1e-3);
    let (e_star, _) = floor_from_rest(&g, &r, -1.0, 1.0, 5000);
    let (free, _) = floor_from_rest(&g, &r, -100.0, 100.0, 5000);
    assert!(
        e_star > 2.0 * free,
        "the limits must bind: {e_star} vs {free}"
    );

    let spec = resolve(
        &LawParams {
            gain: Some(1.0),
            ..LawParams::preset("ag-lifted")
        },
        &Context::default(),
    )
    .unwrap();
    let mut law = ilc_core::law::build(&spec, &r).unwrap();
    let plant =
        SimulatedPlant::new(g, TrialMode::Transient, OutputNoise::new(0.0, 0), r.len()).unwrap();
    let options = RunOptions {
        limits: Limits {
            u_min: Some(-1.0),
            u_max: Some(1.0),
            ..Limits::default()
        },
        ..RunOptions::default()
    };
    let run = run_with(law.as_mut(), &plant, &r, 60, options).unwrap();
    let last = *run.e_rms_noise_free.last().unwrap();
    assert!(run.clamps.inputs > 0, "the limits cut some proposals");
    assert!(
        last <= 1.01 * e_star && last >= 0.999 * e_star,
        "settled at {last}, e* = {e_star}"
    );
}
