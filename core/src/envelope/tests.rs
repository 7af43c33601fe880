use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::*;

fn limits(u_min: f64, u_max: f64, slew: Option<f64>, change: Option<f64>) -> Limits {
    Limits {
        u_min: Some(u_min),
        u_max: Some(u_max),
        max_slew: slew,
        max_change_rms: change,
    }
}

#[test]
fn a_proposal_within_the_limits_is_sent_bit_for_bit() {
    let mut env = Envelope::new(&limits(-2.0, 2.0, Some(0.5), Some(1.0))).unwrap();
    let prev = vec![0.1, 0.2, 0.3, 0.4];
    let mut u = vec![0.1 + 1e-3, 0.25, 0.5, 0.6];
    let before = u.clone();
    assert_eq!(env.project(&mut u, Some(&prev)).unwrap(), None);
    assert_eq!(u, before);
}

#[test]
fn amplitude_alone_projects_by_clamping() {
    let mut env = Envelope::new(&limits(-1.0, 2.0, None, None)).unwrap();
    let mut u = vec![-3.0, 0.5, 2.5, 2.0];
    let clamp = env.project(&mut u, None).unwrap().unwrap();
    assert_eq!(u, vec![-1.0, 0.5, 2.0, 2.0]);
    assert_eq!(clamp.samples, 2);
    assert_eq!(clamp.max_shift, 2.0);
    assert!((clamp.rms_shift - ((4.0 + 0.25) / 4.0_f64).sqrt()).abs() < 1e-15);
}

#[test]
fn a_slew_limited_step_meets_in_the_middle() {
    // argmin ‖u − (0, 1)‖ with |u1 − u0| ≤ 0.2 is (0.4, 0.6).
    let mut env = Envelope::new(&Limits {
        max_slew: Some(0.2),
        ..Limits::default()
    })
    .unwrap();
    let mut u = vec![0.0, 1.0];
    env.project(&mut u, None).unwrap();
    assert!(
        (u[0] - 0.4).abs() < 1e-9 && (u[1] - 0.6).abs() < 1e-9,
        "{u:?}"
    );
}

#[test]
fn the_trust_region_scales_the_change_onto_its_boundary() {
    let mut env = Envelope::new(&Limits {
        max_change_rms: Some(0.5),
        ..Limits::default()
    })
    .unwrap();
    let prev = vec![1.0, -1.0, 0.0, 2.0];
    let step = [1.0, -1.0, 1.0, -1.0]; // RMS 1
    let mut u: Vec<f64> = prev.iter().zip(step).map(|(p, d)| p + d).collect();
    env.project(&mut u, Some(&prev)).unwrap();
    for ((x, p), d) in u.iter().zip(&prev).zip(step) {
        assert!((x - (p + 0.5 * d)).abs() < 1e-12, "{u:?}");
    }
    assert!(env.check(&u, Some(&prev)).is_ok());
}

/// Random feasible points: the projections of random proposals, and `prev`.
fn feasible_points(env: &mut Envelope, prev: &[f64], rng: &mut ChaCha8Rng) -> Vec<Vec<f64>> {
    let mut points = vec![prev.to_vec()];
    for _ in 0..8 {
        let mut v: Vec<f64> = prev.iter().map(|p| p + rng.gen_range(-3.0..3.0)).collect();
        env.project(&mut v, Some(prev)).unwrap();
        points.push(v);
    }
    points
}

#[test]
fn random_proposals_are_projected_onto_all_limits_at_once() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    for case in 0..200 {
        let n = rng.gen_range(2..64);
        let mut lim = limits(
            rng.gen_range(-2.0..-0.5),
            rng.gen_range(0.5..2.0),
            rng.gen_bool(0.7).then(|| rng.gen_range(0.01..0.5)),
            rng.gen_bool(0.7).then(|| rng.gen_range(0.05..1.0)),
        );
        // An open box too: there only the proposal's own range bounds the programme.
        if rng.gen_bool(0.25) {
            (lim.u_min, lim.u_max) = (None, None);
        }
        let mut env = Envelope::new(&lim).unwrap();
        // A feasible previous input: the projection of a random one with no trust region.
        let mut first = Envelope::new(&Limits {
            max_change_rms: None,
            ..lim
        })
        .unwrap();
        let mut prev: Vec<f64> = (0..n).map(|_| rng.gen_range(-3.0..3.0)).collect();
        first.project(&mut prev, None).unwrap();
        let p: Vec<f64> = (0..n)
            .map(|_| match rng.gen_range(0..40) {
                0 => f64::NAN,
                1 => 1e300,
                _ => rng.gen_range(-10.0..10.0),
            })
            .collect();
        let mut u = p.clone();
        env.project(&mut u, Some(&prev)).unwrap();
        assert_eq!(env.check(&u, Some(&prev)), Ok(()), "case {case}: {lim:?}");
        // The variational inequality of a projection: ⟨p − u, v − u⟩ ≤ 0 for every v in C.
        // (A p that met the limits, possible on an open box, was sent as it is: u = p.)
        if u == p {
            continue;
        }
        if p.iter().all(|v| v.abs() < 100.0) {
            for v in feasible_points(&mut env, &prev, &mut rng) {
                let inner: f64 = p
                    .iter()
                    .zip(&u)
                    .zip(&v)
                    .map(|((p, u), v)| (p - u) * (v - u))
                    .sum();
                let norm = |a: &[f64], b: &[f64]| -> f64 {
                    a.iter()
                        .zip(b)
                        .map(|(x, y)| (x - y) * (x - y))
                        .sum::<f64>()
                        .sqrt()
                };
                // inner/‖p − u‖ bounds how far u is from the projection along v − u; the
                // bound allows the bisection's last step and rounding.
                let off = inner / norm(&p, &u);
                assert!(off <= 1e-9, "case {case}: ⟨p − u, v − u⟩/‖p − u‖ = {off}");
            }
        }
    }
}

#[test]
fn check_names_the_sample_and_the_limit() {
    let env = Envelope::new(&limits(-1.0, 1.0, Some(0.1), Some(0.1))).unwrap();
    /// An input, the one before it, and what the refusal must say.
    type Case<'a> = (&'a [f64], Option<&'a [f64]>, &'a str);
    let cases: [Case; 5] = [
        (&[0.0, 1.5], None, "u[1] = 1.5 is above u_max = 1"),
        (&[-1.5, -1.45], None, "u[0] = -1.5 is below u_min = -1"),
        (
            &[0.0, 0.5],
            None,
            "u[1] − u[0] = 0.5 exceeds max_slew = 0.1",
        ),
        (&[0.0, f64::NAN], None, "u[1] is not a finite number"),
        (
            &[0.5, 0.5],
            Some(&[0.0, 0.0]),
            "RMS change from the previous input is 0.5",
        ),
    ];
    for (u, prev, want) in cases {
        let msg = env.check(u, prev).unwrap_err().to_string();
        assert!(msg.contains(want), "{msg}");
    }
}

#[test]
fn limits_that_cannot_be_met_are_refused_naming_the_setting() {
    for (bad, name) in [
        (limits(1.0, -1.0, None, None), "u_min"),
        (limits(f64::NAN, 1.0, None, None), "u_min"),
        (limits(-1.0, 1.0, Some(0.0), None), "max_slew"),
        (limits(-1.0, 1.0, None, Some(-1.0)), "max_change_rms"),
        (
            limits(-1.0, 1.0, None, Some(f64::INFINITY)),
            "max_change_rms",
        ),
    ] {
        let err = Envelope::new(&bad).unwrap_err().to_string();
        assert!(err.contains(name), "{bad:?}: {err}");
    }
}

#[test]
fn an_infeasible_previous_input_is_refused_and_changes_nothing() {
    let mut env = Envelope::new(&limits(-1.0, 1.0, None, Some(0.1))).unwrap();
    let mut u = vec![5.0, 5.0];
    let err = env.project(&mut u, Some(&[3.0, 0.0])).unwrap_err();
    assert!(matches!(err, Error::InfeasiblePrevious(_)), "{err}");
    assert_eq!(u, vec![5.0, 5.0]);
}

/// Found by fuzzing `CreateAxis`: a wide box (u_min far below) with a slew limit kept every
/// piece of the programme alive, so projecting N samples took O(N²) steps (25 s at N = 53312,
/// hours at N = 2^20). On the proposal's own range the pieces stay few.
#[test]
fn a_wide_or_open_box_keeps_the_programme_small() {
    let n = 53312;
    let mut env = Envelope::new(&limits(-131091.125, 0.1953125, Some(0.2), None)).unwrap();
    let mut u = vec![1.0; n];
    env.project(&mut u, None).unwrap();
    assert!(u.iter().all(|&x| x == 0.1953125), "{:?}", &u[..4]);
    assert!(env.pieces.len() <= 1, "{} pieces", env.pieces.len());

    let open = Limits {
        max_slew: Some(0.2),
        ..Limits::default()
    };
    let mut env = Envelope::new(&open).unwrap();
    let p = crate::reference::chirp(1.0, 0.0, 200.0, 4096, 1e-3);
    let mut u = p.clone();
    env.project(&mut u, None).unwrap();
    assert_eq!(env.check(&u, None), Ok(()));
    // (max p − min p)/s = 10 here; on the open box the count grew to about N.
    assert!(env.pieces.len() <= 64, "{} pieces", env.pieces.len());
}

/// A slew limit fine against the range kept a piece per sample alive: 459 k samples with
/// s = 7·10⁻¹⁶ ran for minutes (found by fuzzing CreateAxis). Coarsened past MAX_PIECES,
/// the programme stays small and its result meets the limits.
#[test]
fn a_slew_limit_fine_against_the_range_keeps_the_programme_small() {
    let n = 200_000;
    let mut env = Envelope::new(&limits(-2.0, 5.9e-39, Some(7.1e-16), None)).unwrap();
    let mut u = crate::reference::chirp(1.0, 0.0, 100.0, n, 1e-3);
    env.project(&mut u, None).unwrap();
    assert_eq!(env.check(&u, None), Ok(()));
    assert!(
        env.pieces.len() <= MAX_PIECES,
        "{} pieces",
        env.pieces.len()
    );
}

/// Where the programme needs more than MAX_PIECES pieces, the coarsened one lands next to the
/// exact projection: no sample further than 1e-3 (the range is 2), and the distance to p
/// within a millionth of the exact one's.
#[test]
fn the_coarsened_programme_is_close_to_the_exact_projection() {
    let n = 20_000;
    let lim = limits(-1.0, 1.0, Some(2e-4), None);
    let p = crate::reference::chirp(1.5, 0.0, 40.0, n, 1e-3);
    let mut exact = Envelope::new(&lim).unwrap();
    exact.max_pieces = usize::MAX;
    let mut want = p.clone();
    exact.project(&mut want, None).unwrap();
    assert!(
        exact.pieces.len() > 4 * MAX_PIECES,
        "the exact programme needs {} pieces, too few to test coarsening",
        exact.pieces.len()
    );
    let mut env = Envelope::new(&lim).unwrap();
    let mut got = p.clone();
    env.project(&mut got, None).unwrap();
    assert_eq!(env.check(&got, None), Ok(()));
    let worst = got
        .iter()
        .zip(&want)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    assert!(worst < 1e-3, "max |coarse − exact| = {worst}");
    let dist = |u: &[f64]| {
        u.iter()
            .zip(&p)
            .map(|(a, b)| (a - b) * (a - b))
            .sum::<f64>()
    };
    let (d_got, d_want) = (dist(&got), dist(&want));
    assert!(
        d_got >= d_want * (1.0 - 1e-12),
        "{d_got} below the exact {d_want}"
    );
    assert!(d_got <= d_want * (1.0 + 1e-6), "{d_got} vs exact {d_want}");
}
