use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::*;

fn limits(u_min: f64, u_max: f64, slew: Option<f64>, change: Option<f64>) -> Limits {
    Limits {
        u_min: Some(u_min),
        u_max: Some(u_max),
        max_slew: slew,
        max_change_rms: change,
        boundary: None,
        u_rest: None,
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
                // The periodic search for u[0] inside the trust region's root search lands within
                // about 10⁻⁹ of the projection (1.3·10⁻⁹ the worst of these cases).
                assert!(
                    off <= 1e-8,
                    "case {case}: ⟨p − u, v − u⟩/‖p − u‖ = {off} {lim:?}"
                );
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

fn joined(lim: Limits, boundary: Boundary, u_rest: Option<f64>) -> Limits {
    Limits {
        boundary: Some(boundary),
        u_rest,
        ..lim
    }
}

fn sq_dist(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum()
}

/// P onto the periodic set by Dykstra's alternating projections between the chain's box and
/// slew set (the programme without the boundary) and the wrap constraint |u[0] − u[N−1]| ≤ s
/// alone (which moves the two ends toward each other): slow, but it converges to the
/// projection onto the intersection by a route that shares nothing with `cycle`.
fn dykstra_periodic(p: &[f64], lim: &Limits, rounds: usize) -> Vec<f64> {
    let s = lim.max_slew.unwrap();
    let mut chain = Envelope::new(&Limits {
        boundary: None,
        ..*lim
    })
    .unwrap();
    let n = p.len();
    let (mut x, mut a, mut b) = (p.to_vec(), vec![0.0; n], vec![0.0; n]);
    for _ in 0..rounds {
        let mut y: Vec<f64> = x.iter().zip(&a).map(|(x, a)| x + a).collect();
        let before = y.clone();
        chain.box_and_slew(&mut y);
        a = before.iter().zip(&y).map(|(v, y)| v - y).collect();
        let mut z: Vec<f64> = y.iter().zip(&b).map(|(y, b)| y + b).collect();
        let before = z.clone();
        let gap = z[n - 1] - z[0];
        if gap.abs() > s {
            let shift = 0.5 * (gap.abs() - s) * gap.signum();
            z[0] += shift;
            z[n - 1] -= shift;
        }
        b = before.iter().zip(&z).map(|(v, z)| v - z).collect();
        x = z;
    }
    x
}

#[test]
fn from_rest_starts_and_ends_within_the_slew_of_rest() {
    // argmin ‖u − 1‖ starting and ending within 0.2 of rest 0, steps of 0.2 at most.
    let lim = joined(limits(-2.0, 2.0, Some(0.2), None), Boundary::FromRest, None);
    let mut env = Envelope::new(&lim).unwrap();
    let mut u = vec![1.0; 4];
    env.project(&mut u, None).unwrap();
    let want = [0.2, 0.4, 0.4, 0.2];
    for (x, w) in u.iter().zip(want) {
        assert!((x - w).abs() < 1e-12, "{u:?}");
    }
    // And from a rest that is not 0.
    let lim = Limits {
        u_rest: Some(1.5),
        ..lim
    };
    let mut env = Envelope::new(&lim).unwrap();
    let mut u = vec![0.0, 2.0, 0.0];
    env.project(&mut u, None).unwrap();
    assert_eq!(env.check(&u, None), Ok(()));
    assert!(u[0] >= 1.3 - 1e-12 && u[2] >= 1.3 - 1e-12, "{u:?}");
}

#[test]
fn the_periodic_projection_is_the_projection_onto_the_cycle() {
    let mut rng = ChaCha8Rng::seed_from_u64(17);
    for case in 0..60 {
        let n = rng.gen_range(2..12);
        let lim = joined(
            limits(
                rng.gen_range(-2.0..-0.5),
                rng.gen_range(0.5..2.0),
                Some(rng.gen_range(0.05..0.5)),
                None,
            ),
            Boundary::Periodic,
            None,
        );
        let p: Vec<f64> = (0..n).map(|_| rng.gen_range(-3.0..3.0)).collect();
        let mut env = Envelope::new(&lim).unwrap();
        let mut u = p.clone();
        env.project(&mut u, None).unwrap();
        assert_eq!(env.check(&u, None), Ok(()), "case {case}");
        let reference = dykstra_periodic(&p, &lim, 20_000);
        let (d, d_ref) = (sq_dist(&u, &p), sq_dist(&reference, &p));
        // Dykstra's iterate may sit a hair outside the set, so it may be a hair closer.
        assert!(
            d <= d_ref + 1e-9 && d >= d_ref - 1e-6,
            "case {case}: {d} vs Dykstra's {d_ref}"
        );
        let worst = u
            .iter()
            .zip(&reference)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(worst < 1e-4, "case {case}: {u:?} vs {reference:?}");
    }
}

#[test]
fn a_ramp_steps_back_within_the_slew_between_periodic_trials() {
    // The ramp: 1.0 from its end back to its start against max_slew 0.01.
    let lim = joined(
        limits(-2.0, 2.0, Some(0.01), None),
        Boundary::Periodic,
        None,
    );
    let n = 200;
    let mut u: Vec<f64> = (0..n).map(|k| k as f64 / (n - 1) as f64).collect();
    let mut env = Envelope::new(&lim).unwrap();
    let clamp = env.project(&mut u, None).unwrap();
    assert!(clamp.is_some());
    assert_eq!(env.check(&u, None), Ok(()));
    assert!((u[n - 1] - u[0]).abs() <= 0.01, "{} to {}", u[n - 1], u[0]);
}

#[test]
fn boundary_limits_that_cannot_be_met_are_refused_naming_the_setting() {
    let lim = limits(-1.0, 1.0, Some(0.1), None);
    for (bad, name) in [
        (
            joined(lim, Boundary::FromRest, Some(1.5)),
            "u_rest = 1.5 is outside",
        ),
        (joined(lim, Boundary::FromRest, Some(f64::NAN)), "u_rest"),
        (joined(lim, Boundary::Periodic, Some(0.0)), "from-rest"),
        (
            Limits {
                u_rest: Some(0.0),
                ..lim
            },
            "not set",
        ),
        (
            Limits {
                u_min: Some(0.5),
                ..joined(lim, Boundary::FromRest, None)
            },
            "u_rest = 0 is outside",
        ),
    ] {
        let err = Envelope::new(&bad).unwrap_err().to_string();
        assert!(err.contains(name), "{bad:?}: {err}");
    }
}

#[test]
fn check_names_the_boundary_step() {
    let periodic = Envelope::new(&joined(
        limits(-1.0, 1.0, Some(0.1), None),
        Boundary::Periodic,
        None,
    ))
    .unwrap();
    let msg = periodic
        .check(&[0.0, 0.1, 0.2], None)
        .unwrap_err()
        .to_string();
    assert!(
        msg.contains("u[N−1] − u[0]") && msg.contains("0.2"),
        "{msg}"
    );
    let rest = Envelope::new(&joined(
        limits(-1.0, 1.0, Some(0.1), None),
        Boundary::FromRest,
        Some(0.5),
    ))
    .unwrap();
    let msg = rest.check(&[0.0, 0.1], None).unwrap_err().to_string();
    assert!(
        msg.contains("u[0] − u_rest") && msg.contains("-0.5"),
        "{msg}"
    );
    let msg = rest
        .check(&[0.5, 0.45, 0.38], None)
        .unwrap_err()
        .to_string();
    assert!(msg.contains("back to rest"), "{msg}");
    // Without a boundary nothing is checked across it, as before protocol 5.
    let none = Envelope::new(&limits(-1.0, 1.0, Some(0.1), None)).unwrap();
    assert_eq!(none.check(&[0.0, 0.1, 0.2], None), Ok(()));
}

/// Random limits with a boundary, random proposals: every limit met, a feasible input left
/// as it is bit for bit, projecting twice changes nothing, and no other feasible point tried
/// is closer to the proposal (the projection's variational inequality).
#[test]
fn random_proposals_are_projected_onto_the_limits_with_their_boundary() {
    let mut rng = ChaCha8Rng::seed_from_u64(23);
    for case in 0..300 {
        let n = rng.gen_range(2..48);
        let (u_min, u_max) = (rng.gen_range(-2.0..-0.5), rng.gen_range(0.5..2.0));
        let boundary = if rng.gen_bool(0.5) {
            Boundary::Periodic
        } else {
            Boundary::FromRest
        };
        let u_rest = (boundary == Boundary::FromRest && rng.gen_bool(0.5))
            .then(|| rng.gen_range(u_min..u_max));
        let lim = joined(
            limits(
                u_min,
                u_max,
                Some(rng.gen_range(0.02..0.5)),
                rng.gen_bool(0.6).then(|| rng.gen_range(0.05..1.0)),
            ),
            boundary,
            u_rest,
        );
        let mut env = Envelope::new(&lim).unwrap();
        let mut first = Envelope::new(&Limits {
            max_change_rms: None,
            ..lim
        })
        .unwrap();
        let mut prev: Vec<f64> = (0..n).map(|_| rng.gen_range(-3.0..3.0)).collect();
        first.project(&mut prev, None).unwrap();
        assert_eq!(first.check(&prev, None), Ok(()), "case {case}: {lim:?}");
        // Already feasible: untouched, bit for bit.
        let kept = prev.clone();
        assert_eq!(env.project(&mut prev, Some(&kept)).unwrap(), None);
        assert_eq!(prev, kept);

        let p: Vec<f64> = (0..n).map(|_| rng.gen_range(-4.0..4.0)).collect();
        let mut u = p.clone();
        env.project(&mut u, Some(&prev)).unwrap();
        assert_eq!(env.check(&u, Some(&prev)), Ok(()), "case {case}: {lim:?}");
        let again = u.clone();
        let mut twice = u.clone();
        assert_eq!(env.project(&mut twice, Some(&prev)).unwrap(), None);
        assert_eq!(twice, again);
        if u == p {
            continue;
        }
        let norm = sq_dist(&p, &u).sqrt();
        for v in feasible_points(&mut env, &prev, &mut rng) {
            let inner: f64 = p
                .iter()
                .zip(&u)
                .zip(&v)
                .map(|((p, u), v)| (p - u) * (v - u))
                .sum();
            let off = inner / norm;
            // The periodic search for u[0] inside the trust region's root search lands within
            // about 10⁻⁹ of the projection (1.3·10⁻⁹ the worst of these cases).
            assert!(
                off <= 1e-8,
                "case {case}: ⟨p − u, v − u⟩/‖p − u‖ = {off} {lim:?}"
            );
            let (dv, du) = (sq_dist(&v, &p), sq_dist(&u, &p));
            assert!(
                dv >= du - 2e-8 * norm,
                "case {case}: a feasible point is closer: {dv} < {du} (off {off})"
            );
        }
    }
}

#[test]
fn boundary_limits_never_reached_change_nothing_bit_for_bit() {
    for boundary in [Boundary::Periodic, Boundary::FromRest] {
        let lim = joined(
            limits(-100.0, 100.0, Some(100.0), Some(100.0)),
            boundary,
            Some(0.0).filter(|_| boundary == Boundary::FromRest),
        );
        let mut env = Envelope::new(&lim).unwrap();
        let prev = crate::reference::chirp(1.0, 0.0, 100.0, 256, 1e-3);
        let mut u: Vec<f64> = prev.iter().map(|v| 0.9 * v + 0.01).collect();
        let before = u.clone();
        assert_eq!(env.project(&mut u, Some(&prev)).unwrap(), None);
        assert_eq!(u, before);
    }
}

#[test]
fn a_projected_input_names_the_limits_it_sits_on_and_a_free_one_none() {
    let mut env = Envelope::new(&limits(-1.0, 2.0, Some(0.5), None)).unwrap();
    // Above u_max at the end, and a jump no slew of 0.5 allows.
    let mut u = vec![0.0, 0.1, 3.0, 3.0];
    env.project(&mut u, None).unwrap();
    let b = env.binding(&u, None);
    assert!(
        b.u_max && b.max_slew && !b.u_min && !b.max_change_rms,
        "{b:?} for {u:?}"
    );
    assert_eq!(b.to_string(), "u_max, max_slew");
    // Well inside every limit: nothing binds.
    let free = env.binding(&[0.0, 0.1, 0.2, 0.3], None);
    assert!(!free.any());
    assert_eq!(free.to_string(), "none");
}

#[test]
fn a_binding_trust_region_and_a_boundary_step_are_named() {
    let mut env = Envelope::new(&limits(-10.0, 10.0, None, Some(0.1))).unwrap();
    let prev = vec![0.0; 8];
    let mut u = vec![1.0; 8];
    env.project(&mut u, Some(&prev)).unwrap();
    let b = env.binding(&u, Some(&prev));
    assert!(b.max_change_rms && !b.u_max && !b.max_slew, "{b:?}");

    let env = Envelope::new(&Limits {
        boundary: Some(Boundary::Periodic),
        ..limits(-10.0, 10.0, Some(0.5), None)
    })
    .unwrap();
    // Inside the trial every step is 0.1; from u[3] back to u[0] it is 0.5, the limit.
    let u = [0.0, 0.1, 0.2, 0.5];
    assert!(env.check(&u, None).is_ok());
    assert!(env.binding(&u, None).max_slew);
}

/// The create_axis fuzz target's find: a subnormal max_slew made the from-rest programme
/// panic on NaN; it is refused, naming the setting, and the smallest normal one projects.
#[test]
fn a_subnormal_slew_is_refused_and_the_smallest_normal_one_projects() {
    for name in ["max_slew", "max_change_rms"] {
        let tiny = 2.026e-321;
        let (slew, change) = if name == "max_slew" {
            (Some(tiny), None)
        } else {
            (None, Some(tiny))
        };
        let err = Envelope::new(&limits(-2.0, 2.0, slew, change)).unwrap_err();
        assert!(
            err.to_string().contains(&format!("{name} = 2.026e-321")),
            "{err}"
        );
    }
    let mut env = Envelope::new(&Limits {
        boundary: Some(Boundary::FromRest),
        ..limits(-2.0, 2.0, Some(f64::MIN_POSITIVE), None)
    })
    .unwrap();
    let mut u: Vec<f64> = (0..2000).map(|k| (k as f64 * 0.01).sin()).collect();
    env.project(&mut u, None).unwrap();
    assert!(u.iter().all(|v| v.is_finite()));
    assert_eq!(env.check(&u, None), Ok(()));
}

/// Random limits of every kind, at scale 1, with a previous input that meets them when the
/// trust region is on.
fn random_problem(rng: &mut ChaCha8Rng) -> (Limits, Vec<f64>, Option<Vec<f64>>) {
    let boundary = [None, Some(Boundary::Periodic), Some(Boundary::FromRest)][rng.gen_range(0..3)];
    let bounded = rng.gen_bool(0.5);
    let limits = Limits {
        u_min: bounded.then(|| -rng.gen_range(0.5..2.0)),
        u_max: bounded.then(|| rng.gen_range(0.5..2.0)),
        max_slew: Some(rng.gen_range(0.01..0.5)),
        max_change_rms: rng.gen_bool(0.5).then(|| rng.gen_range(0.05..0.5)),
        boundary,
        u_rest: (boundary == Some(Boundary::FromRest)).then(|| rng.gen_range(-0.3..0.3)),
    };
    let n = rng.gen_range(2..40);
    let p: Vec<f64> = (0..n).map(|_| rng.gen_range(-3.0..3.0)).collect();
    let previous = limits.max_change_rms.map(|_| {
        let mut prev: Vec<f64> = (0..n).map(|_| rng.gen_range(-1.0..1.0)).collect();
        let free = Limits {
            max_change_rms: None,
            ..limits
        };
        Envelope::new(&free)
            .unwrap()
            .project(&mut prev, None)
            .unwrap();
        prev
    });
    (limits, p, previous)
}

fn scaled(limits: &Limits, by: f64) -> Limits {
    Limits {
        u_min: limits.u_min.map(|v| v * by),
        u_max: limits.u_max.map(|v| v * by),
        u_rest: limits.u_rest.map(|v| v * by),
        max_slew: limits.max_slew.map(|v| v * by),
        max_change_rms: limits.max_change_rms.map(|v| v * by),
        boundary: limits.boundary,
    }
}

#[test]
fn a_problem_scaled_past_the_safe_magnitude_projects_to_the_scaled_projection_bit_for_bit() {
    // 2^600 · p lies beyond 2^200, so it is solved scaled back by 2^−(≈400): every operation
    // of the programme commutes with powers of two, so the result is exactly 2^600 · P_C(p).
    let by = power_of_two(600);
    let mut rng = ChaCha8Rng::seed_from_u64(600);
    for case in 0..500 {
        let (limits, p, previous) = random_problem(&mut rng);
        let mut small = p.clone();
        let small_clamp = Envelope::new(&limits)
            .unwrap()
            .project(&mut small, previous.as_deref())
            .unwrap();
        let mut big: Vec<f64> = p.iter().map(|x| x * by).collect();
        let big_previous: Option<Vec<f64>> = previous
            .as_ref()
            .map(|v| v.iter().map(|x| x * by).collect());
        let big_clamp = Envelope::new(&scaled(&limits, by))
            .unwrap()
            .project(&mut big, big_previous.as_deref())
            .unwrap();
        assert_eq!(small_clamp.is_some(), big_clamp.is_some(), "case {case}");
        let expected: Vec<f64> = small.iter().map(|x| x * by).collect();
        assert_eq!(big, expected, "case {case}: {limits:?}");
    }
}

#[test]
fn numbers_near_f64_max_are_projected_or_refused_never_overflowed() {
    // Found by fuzzing CreateAxis: a periodic reference near f64::MAX overflowed the range's
    // width, and the programme's clamps then panicked on NaN.
    let mut rng = ChaCha8Rng::seed_from_u64(308);
    let magnitudes = [1.0, 1e100, 1e200, 1e300, 1e307, 1e308, 1.7e308, f64::MAX];
    let slews = [f64::MIN_POSITIVE, 1e-300, 1e-10, 1.0, 1e300, f64::MAX];
    let (mut projected, mut refused) = (0, 0);
    for case in 0..20_000 {
        let pick = |rng: &mut ChaCha8Rng, from: &[f64]| from[rng.gen_range(0..from.len())];
        let m = pick(&mut rng, &magnitudes);
        let bound = pick(&mut rng, &magnitudes);
        let boundary =
            [None, Some(Boundary::Periodic), Some(Boundary::FromRest)][rng.gen_range(0..3)];
        let (u_min, u_max) = match rng.gen_range(0..4) {
            0 => (None, None),
            1 => (Some(-bound), Some(bound)),
            2 => (Some(-bound), None),
            _ => (None, Some(bound)),
        };
        let limits = Limits {
            u_min,
            u_max,
            max_slew: Some(pick(&mut rng, &slews)),
            max_change_rms: rng.gen_bool(0.3).then(|| pick(&mut rng, &slews)),
            boundary,
            u_rest: (boundary == Some(Boundary::FromRest))
                .then(|| rng.gen_range(-1.0..1.0) * bound.min(m)),
        };
        let Ok(mut env) = Envelope::new(&limits) else {
            continue;
        };
        let n = rng.gen_range(1..12);
        let random = |rng: &mut ChaCha8Rng| match rng.gen_range(0..4) {
            0 => m,
            1 => -m,
            2 => 0.0,
            _ => rng.gen_range(-1.0..1.0) * m,
        };
        let mut previous: Vec<f64> = (0..n).map(|_| random(&mut rng)).collect();
        let first = env.project(&mut previous, None);
        let mut u: Vec<f64> = (0..n).map(|_| random(&mut rng)).collect();
        let sent = if first.is_ok() {
            env.project(&mut u, Some(&previous))
        } else {
            env.project(&mut u, None)
        };
        match sent {
            Ok(_) => {
                projected += 1;
                let previous = first.is_ok().then_some(previous.as_slice());
                assert_eq!(env.check(&u, previous), Ok(()), "case {case}: {limits:?}");
            }
            Err(Error::Unprojectable(_)) => refused += 1,
            Err(e) => panic!("case {case}: {e}"),
        }
    }
    // Refusal is for the absurd corners (a step below 10^−300 of a range near 10^308); the
    // bulk must be projected.
    assert!(
        projected > 10 * refused,
        "{projected} projected, {refused} refused"
    );
}
