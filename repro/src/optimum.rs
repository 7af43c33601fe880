//! The best a law can do from rest: e* = min over u_min ≤ u ≤ u_max of rms(r − G·u), with G
//! the N×N lower-triangular Toeplitz matrix of the true plant's impulse response.
//!
//! The one-step delay (y[0] = 0 whatever u is) and a non-minimum-phase zero (whose causal
//! inverse grows without bound, so the box binds) keep e* above 0. It is found by accelerated
//! projected gradient (FISTA with adaptive restart) on f(u) = ½‖r − G·u‖²: ∇f = −Gᵀ(r − G·u),
//! step 1/‖G‖² with ‖G‖ ≤ max_ω|G(e^{jω})|; G·x is one pass of the filter from rest, and
//! Gᵀ·x = J·G·J·x with J the time reversal (G is Toeplitz). Each iteration costs two passes.

use ilc_core::plant::TransferFunction;

/// Iterations when the caller does not say: enough for four digits of e* on eq. 19.
pub const ITERATIONS: usize = 20_000;

/// e* and the input that reaches it.
pub fn floor_from_rest(
    plant: &TransferFunction,
    r: &[f64],
    u_min: f64,
    u_max: f64,
    iterations: usize,
) -> (f64, Vec<f64>) {
    let n = r.len();
    let peak = (0..=4096)
        .map(|k| {
            plant
                .frequency_response(std::f64::consts::PI * k as f64 / 4096.0)
                .norm()
        })
        .fold(0.0, f64::max);
    // A grid can miss a sharp peak a little; 5% of margin keeps the step stable.
    let step = 1.0 / (1.05 * peak * peak);
    let clamp = |v: f64| v.clamp(u_min, u_max);
    let mut u: Vec<f64> = r.iter().map(|v| clamp(*v)).collect();
    let mut v = u.clone();
    let mut t = 1.0f64;
    let (mut y, mut rev, mut back) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    let objective = |u: &[f64], y: &mut [f64]| {
        plant.simulate(u, y);
        r.iter()
            .zip(y.iter())
            .map(|(r, y)| (r - y).powi(2))
            .sum::<f64>()
    };
    let mut best = objective(&u, &mut y);
    for _ in 0..iterations {
        // Gradient at v: −Gᵀ(r − G·v).
        plant.simulate(&v, &mut y);
        for (t, e) in rev.iter_mut().enumerate() {
            *e = r[n - 1 - t] - y[n - 1 - t];
        }
        plant.simulate(&rev, &mut back);
        let next: Vec<f64> = (0..n)
            .map(|t| clamp(v[t] + step * back[n - 1 - t]))
            .collect();
        let f = objective(&next, &mut y);
        let t_next = (1.0 + (1.0 + 4.0 * t * t).sqrt()) / 2.0;
        if f > best {
            // Adaptive restart: momentum made it worse, so start again from u.
            t = 1.0;
            v.copy_from_slice(&u);
            continue;
        }
        best = f;
        let beta = (t - 1.0) / t_next;
        for i in 0..n {
            v[i] = clamp(next[i] + beta * (next[i] - u[i]));
        }
        u = next;
        t = t_next;
    }
    ((best / n as f64).sqrt(), u)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn with_a_minimum_phase_plant_only_the_delay_is_left() {
        // g = [0, 0.6, 0.25, −0.1]: zeros 0.25 and −0.667, so y[1…] can follow r and only
        // e[0] = r[0] remains.
        let g =
            TransferFunction::from_polynomials(&[0.6, 0.25, -0.1], &[1.0, 0.0, 0.0, 0.0]).unwrap();
        let r = ilc_core::reference::chirp(1.0, 0.0, 50.0, 200, 1e-3);
        let (e, u) = floor_from_rest(&g, &r, -100.0, 100.0, 5000);
        let expect = r[0].abs() / (r.len() as f64).sqrt();
        assert!((e - expect).abs() < 1e-6, "{e} vs {expect}");
        assert!(u.iter().all(|v| v.abs() < 100.0));
    }

    #[test]
    fn a_box_that_binds_raises_the_floor_and_is_met() {
        let g =
            TransferFunction::from_polynomials(&[0.6, 0.25, -0.1], &[1.0, 0.0, 0.0, 0.0]).unwrap();
        let r = ilc_core::reference::chirp(1.0, 0.0, 50.0, 200, 1e-3);
        let (free, _) = floor_from_rest(&g, &r, -100.0, 100.0, 5000);
        let (boxed, u) = floor_from_rest(&g, &r, -1.0, 1.0, 5000);
        assert!(boxed > 2.0 * free, "{boxed} vs {free}");
        assert!(u.iter().all(|v| (-1.0..=1.0).contains(v)));
        // u = clamp(r) is feasible, so the optimum is no worse.
        let mut y = vec![0.0; r.len()];
        g.simulate(&r, &mut y);
        assert!(boxed <= ilc_core::rms_error(&r, &y));
    }
}
