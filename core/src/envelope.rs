//! The safety envelope of an axis: every input it sends meets its [`Limits`].
//!
//! # The set
//! For a previous input u⁻ the limits define a closed convex set C = B ∩ S ∩ T:
//! - the box B = {u : u_min ≤ u[k] ≤ u_max},
//! - the slew set S = {u : |u[k+1] − u[k]| ≤ s}, within one trial and across its boundary as
//!   the axis's `boundary` says: periodic adds |u[0] − u[N−1]| ≤ s; from-rest adds
//!   |u[0] − u_rest| ≤ s and |u[N−1] − u_rest| ≤ s; none adds nothing,
//! - the trust region T = {u : RMS(u − u⁻) ≤ c} (none without u⁻, as for the first input).
//!
//! u⁻ itself lies in C whenever it was sent under the same limits, so C is never empty.
//!
//! # The projection
//! A law's proposal p that already meets the limits is sent untouched, so limits that are never
//! reached change nothing, bit for bit. Otherwise the sent input is the Euclidean projection
//! P_C(p) = argmin_{u ∈ C} ‖u − p‖.
//!
//! **Box and slew** (P_{B∩S}) are solved exactly by dynamic programming over the samples. With
//! f_0(x) = (x − p_0)² and f_k(x) = (x − p_k)² + min_{|x − y| ≤ s} f_{k−1}(y), each on [u_min,
//! u_max], every f_k is convex and piecewise quadratic, so its derivative is piecewise linear
//! and increasing. The inner minimum keeps f_{k−1}'s derivative left of its minimiser m_{k−1}
//! shifted left by s, right of it shifted right by s, and zero in between. Then u[N−1] =
//! argmin f_{N−1} and, going back, u[k] = clamp(m_k, u[k+1] − s, u[k+1] + s). The programme
//! runs on [a, b] = [min p, max p] clamped into the box rather than on the whole box: clamping
//! any point of B ∩ S into [a, b] keeps it in B ∩ S (clamping is monotone and 1-Lipschitz) and
//! moves every sample toward p, so the projection lies there. On an open or wide box the
//! pieces would otherwise never be cut off, their number would grow with k and the programme
//! with N² (minutes per input at N = 2^20).
//!
//! **From rest** the two end conditions are bounds on single samples: u[0] and u[N−1] each lie
//! in R = [u_rest − s, u_rest + s]. The programme takes them as they are: f_0 lives on
//! [a, b] ∩ R, and f_{N−1} is cut to [a, b] ∩ R before its minimiser is taken. Going back,
//! clamp(m_k, u[k+1] − s, u[k+1] + s) stays in f_k's domain (m_k lies in it, and the window
//! meets it), so the result is the exact projection. [a, b] is then widened to hold u_rest,
//! which the validation keeps in the box: clamping into it still moves nothing away from p or
//! R.
//!
//! **Periodic** trials close the chain into a cycle. Fix u[0] = c: what is left is a chain
//! u[1..N] with both ends in W_c = [c − s, c + s], solved exactly as above. Its value
//! F(c) = (c − p_0)² + min {…} is the partial minimum of a convex problem over a convex set,
//! so F is convex in c, and the projection is the chain for the c that minimises F over
//! [a, b]. F is piecewise quadratic (the programme's value is, and so is its minimum over a
//! window that moves with c), so Brent's method finds its minimiser: golden sections, and
//! parabolic steps that land on the vertex of a quadratic piece exactly; where the minimiser
//! sits at a kink the golden sections close in on it to within 10⁻¹² of |c|. (The derivative
//! from the programme at each end does not serve: where the chain is tight all the way round
//! F is not differentiable, and the ends' partial derivatives do not add up to its slope.)
//! Each step is one programme, about 10–60 a projection. A proposal whose plain chain
//! projection already closes the cycle within s is projected by that chain alone (the
//! projection onto a larger set that lands in the smaller one is the projection onto it).
//!
//! Even on [a, b] the pieces last (b − a)/s steps, so a slew limit fine against the range
//! keeps about min(k, (b − a)/(2s)) of them: 459 k samples with s = 7·10⁻¹⁶ ran for minutes
//! (found by fuzzing CreateAxis). Past [`MAX_PIECES`] the derivative is coarsened: each two
//! neighbouring pieces become their chord, which is still increasing and continuous where
//! they were, so the programme costs O(N·MAX_PIECES) and its result is the projection up to
//! that approximation of f' (the last pass still makes it meet the limits exactly). Inputs
//! that never need that many pieces are projected exactly as before.
//!
//! **The trust region** enters through its multiplier λ ≥ 0: minimising ‖u − p‖² + λ‖u − u⁻‖²
//! over B ∩ S is projecting q_t = u⁻ + t(p − u⁻), t = 1/(1 + λ), onto B ∩ S, and
//! RMS(P_{B∩S}(q_t) − u⁻) grows with t. So P_C(p) = P_{B∩S}(q_t) for the largest t ∈ [0, 1]
//! that keeps the change within c, found by regula falsi (Illinois) on that monotone curve.
//!
//! **Large numbers.** The programme's sums of squares overflow f64 once numbers pass about
//! 10^154 (Brent's parabolic step multiplies four of them), and a range's width once its ends
//! pass 10^308 / 2: found by fuzzing CreateAxis, where a periodic reference near f64::MAX left
//! a NaN that panicked a clamp. Scaling by a power of two rounds nothing and the projection
//! commutes with it, P_{σC}(σp) = σ·P_C(p), so a problem whose proposal, previous input or
//! u_rest passes 2^200 is solved scaled by 2^−k to below it and scaled back: bit for bit the
//! projection at the smaller scale. A step or radius that the scaling would take below the
//! normal numbers is widened to the smallest one, and the check against the real limits
//! decides. A problem whose numbers span both ends of f64 at once (10^300 beside 1) loses its
//! small ones when scaled and fails that check; it is then solved unscaled, as before, where
//! an overflow can cost optimality but never the limits: the programme's clamps take no NaN,
//! and the last pass and the check have the last word. A slew step wider than the range binds
//! nothing there, so it is capped at the range's width, which keeps a·s finite.
//!
//! A last pass makes the result meet the limits exactly in f64 arithmetic, the way
//! [`Envelope::check`] tests them, where rounding left it a few ulps out: it clamps u[0] into
//! the box (and R from rest) and each u[k+1] into [max(u_min, u[k] − s), min(u_max, u[k] + s)]
//! (never empty while u[k] is in the box), u[N−1] also into R or [u[0] − s, u[0] + s] where
//! that window is not empty, and if the trust region is still exceeded pulls the input further
//! toward u⁻, which meets every limit.

use std::fmt;

use ilc_proto::{Binding, Boundary, ClampSummary, Limits};

use crate::Error;

/// The trust region's root search stops once the change is within this fraction of c below
/// it, or the bracket on t is narrower than [`T_TOLERANCE`], or after [`MAX_ROOT_STEPS`].
const RMS_TOLERANCE: f64 = 1e-12;
const T_TOLERANCE: f64 = 1e-15;
const MAX_ROOT_STEPS: usize = 100;
/// The periodic projection's search for u[0] stops once its bracket is within this fraction
/// of |c| (plus as much of the range): exact on a quadratic piece of F, within it at a kink.
const CYCLE_TOLERANCE: f64 = 1e-12;

/// How near a bound, relative to it (at least 1 absolute unit's worth), an input counts as
/// sitting on it in [`Envelope::binding`]: wide enough for the projection's rounding and the
/// trust region's root search, far below any margin an operator would set.
pub const BINDING_TOLERANCE: f64 = 1e-6;

/// Why an input does not meet the limits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Violation {
    WrongLength {
        expected: usize,
        got: usize,
    },
    NonFinite {
        index: usize,
    },
    BelowMin {
        index: usize,
        value: f64,
        u_min: f64,
    },
    AboveMax {
        index: usize,
        value: f64,
        u_max: f64,
    },
    Slew {
        index: usize,
        step: f64,
        max_slew: f64,
    },
    /// A step across the trial boundary: `join` names which.
    BoundarySlew {
        join: Join,
        step: f64,
        max_slew: f64,
    },
    Change {
        rms: f64,
        max_change_rms: f64,
    },
}

/// Where one trial's input joins the drive's state before or after it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Join {
    /// From u[N−1] of one periodic trial to u[0] of the next.
    Wrap,
    /// From the rest value to u[0].
    FromRest,
    /// From u[N−1] back to the rest value.
    ToRest,
}

impl fmt::Display for Join {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Join::Wrap => "u[N−1] − u[0] (periodic trials)",
            Join::FromRest => "u[0] − u_rest (from rest)",
            Join::ToRest => "u[N−1] − u_rest (back to rest)",
        })
    }
}

impl fmt::Display for Violation {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Violation::WrongLength { expected, got } => {
                write!(
                    f,
                    "the input has {got} samples, the previous one {expected}"
                )
            }
            Violation::NonFinite { index } => write!(f, "u[{index}] is not a finite number"),
            Violation::BelowMin {
                index,
                value,
                u_min,
            } => write!(f, "u[{index}] = {value} is below u_min = {u_min}"),
            Violation::AboveMax {
                index,
                value,
                u_max,
            } => write!(f, "u[{index}] = {value} is above u_max = {u_max}"),
            Violation::Slew {
                index,
                step,
                max_slew,
            } => write!(
                f,
                "u[{}] − u[{index}] = {step} exceeds max_slew = {max_slew}",
                index + 1
            ),
            Violation::BoundarySlew {
                join,
                step,
                max_slew,
            } => write!(
                f,
                "{join} = {step} exceeds max_slew = {max_slew} across the trial boundary"
            ),
            Violation::Change {
                rms,
                max_change_rms,
            } => write!(
                f,
                "the RMS change from the previous input is {rms}, above max_change_rms = \
                 {max_change_rms}"
            ),
        }
    }
}

impl std::error::Error for Violation {}

/// An axis's limits, checked once, with the buffers the projection reuses.
#[derive(Debug, Clone)]
pub struct Envelope {
    limits: Limits,
    lo: f64,
    hi: f64,
    /// The proposal as it came, and the point being projected.
    proposal: Vec<f64>,
    target: Vec<f64>,
    /// The best point found inside the trust region so far.
    feasible: Vec<f64>,
    /// The point a periodic projection minimises over u[0] for.
    cycle_point: Vec<f64>,
    /// The dynamic programme's derivative pieces and minimisers.
    pieces: Vec<Piece>,
    next: Vec<Piece>,
    minimisers: Vec<f64>,
    /// [`MAX_PIECES`], but for tests that compare with the exact programme.
    max_pieces: usize,
}

/// Most pieces the box-and-slew programme keeps before it coarsens its derivative.
const MAX_PIECES: usize = 512;

/// f'(x) = a·x + b on [x0, x1]: one piece of a derivative in the dynamic programme.
#[derive(Debug, Clone, Copy)]
struct Piece {
    x0: f64,
    x1: f64,
    a: f64,
    b: f64,
}

impl Envelope {
    /// Refuses limits that no input could meet or that make no sense, naming the setting.
    pub fn new(limits: &Limits) -> Result<Envelope, Error> {
        let bad = |m: String| Err(Error::InvalidLimits(m));
        for (name, value) in [("u_min", limits.u_min), ("u_max", limits.u_max)] {
            if value.is_some_and(|v| !v.is_finite()) {
                return bad(format!("{name} must be a finite number"));
            }
        }
        for (name, value) in [
            ("max_slew", limits.max_slew),
            ("max_change_rms", limits.max_change_rms),
        ] {
            if value.is_some_and(|v| !(v.is_finite() && v > 0.0)) {
                return bad(format!("{name} must be a finite number above 0"));
            }
            // A subnormal step has no reciprocal: the from-rest programme then divides into
            // infinities and NaN (found by the create_axis fuzz target: max_slew = 2.0e-321).
            if let Some(v) = value.filter(|v| !v.is_normal()) {
                return bad(format!(
                    "{name} = {v:e} is below the smallest normal number {:e}",
                    f64::MIN_POSITIVE
                ));
            }
        }
        let lo = limits.u_min.unwrap_or(f64::NEG_INFINITY);
        let hi = limits.u_max.unwrap_or(f64::INFINITY);
        if lo > hi {
            return bad(format!("u_min = {lo} is above u_max = {hi}"));
        }
        if let Some(rest) = limits.u_rest {
            if limits.boundary != Some(Boundary::FromRest) {
                return bad(format!(
                    "u_rest = {rest} applies only to boundary = \"from-rest\", and the boundary \
                     is {}",
                    limits
                        .boundary
                        .map_or("not set".to_string(), |b| format!("\"{b}\""))
                ));
            }
            if !rest.is_finite() {
                return bad("u_rest must be a finite number".into());
            }
        }
        if let Some(rest) = limits.rest() {
            if rest < lo || rest > hi {
                return bad(format!(
                    "u_rest = {rest} is outside [u_min, u_max] = [{lo}, {hi}]: the drive would \
                     rest outside its own limits"
                ));
            }
        }
        Ok(Envelope {
            limits: *limits,
            lo,
            hi,
            proposal: Vec::new(),
            target: Vec::new(),
            feasible: Vec::new(),
            cycle_point: Vec::new(),
            pieces: Vec::new(),
            max_pieces: MAX_PIECES,
            next: Vec::new(),
            minimisers: Vec::new(),
        })
    }

    pub fn limits(&self) -> &Limits {
        &self.limits
    }

    /// The limits `u` (an input that meets them) sits on, within [`BINDING_TOLERANCE`] of
    /// each bound: a sample at u_min or u_max, a step at max_slew (across the trial boundary
    /// too), the change from `previous` at max_change_rms.
    pub fn binding(&self, u: &[f64], previous: Option<&[f64]>) -> Binding {
        let near = |value: f64, bound: f64| {
            (value - bound).abs() <= BINDING_TOLERANCE * bound.abs().max(1.0)
        };
        let mut binding = Binding {
            u_min: self
                .limits
                .u_min
                .is_some_and(|lo| u.iter().any(|&v| near(v, lo))),
            u_max: self
                .limits
                .u_max
                .is_some_and(|hi| u.iter().any(|&v| near(v, hi))),
            ..Binding::default()
        };
        if let Some(s) = self.limits.max_slew {
            let steps = u.windows(2).map(|w| w[1] - w[0]);
            let ends = self.joins(u).into_iter().flatten();
            binding.max_slew = steps
                .chain(ends.map(|(_, from, at)| at - from))
                .any(|step| near(step.abs(), s));
        }
        if let (Some(c), Some(prev)) = (self.limits.max_change_rms, previous) {
            binding.max_change_rms = prev.len() == u.len() && near(rms_diff(u, prev), c);
        }
        binding
    }

    /// The steps across the trial boundary that `max_slew` also holds, as (join, from, at):
    /// from u[N−1] to u[0] (periodic), or from u_rest to u[0] and from u[N−1] back to u_rest
    /// (from rest); none without a boundary or samples.
    fn joins(&self, u: &[f64]) -> [Option<(Join, f64, f64)>; 2] {
        let (Some(&first), Some(&last)) = (u.first(), u.last()) else {
            return [None, None];
        };
        match self.limits.boundary {
            None => [None, None],
            Some(Boundary::Periodic) => [Some((Join::Wrap, first, last)), None],
            Some(Boundary::FromRest) => {
                let rest = self.limits.rest().unwrap_or(0.0);
                [
                    Some((Join::FromRest, rest, first)),
                    Some((Join::ToRest, rest, last)),
                ]
            }
        }
    }

    /// Whether `u` meets the limits, given the input sent before it (`None` for the first).
    pub fn check(&self, u: &[f64], previous: Option<&[f64]>) -> Result<(), Violation> {
        if let Some(index) = u.iter().position(|v| !v.is_finite()) {
            return Err(Violation::NonFinite { index });
        }
        for (index, &value) in u.iter().enumerate() {
            if value < self.lo {
                return Err(Violation::BelowMin {
                    index,
                    value,
                    u_min: self.lo,
                });
            }
            if value > self.hi {
                return Err(Violation::AboveMax {
                    index,
                    value,
                    u_max: self.hi,
                });
            }
        }
        if let Some(s) = self.limits.max_slew {
            for (index, w) in u.windows(2).enumerate() {
                if w[1] > w[0] + s || w[1] < w[0] - s {
                    return Err(Violation::Slew {
                        index,
                        step: w[1] - w[0],
                        max_slew: s,
                    });
                }
            }
            // `at` must lie within s of `from`, written as the repair pass clamps it.
            for (join, from, at) in self.joins(u).into_iter().flatten() {
                if at > from + s || at < from - s {
                    return Err(Violation::BoundarySlew {
                        join,
                        step: at - from,
                        max_slew: s,
                    });
                }
            }
        }
        if let (Some(c), Some(prev)) = (self.limits.max_change_rms, previous) {
            if prev.len() != u.len() {
                return Err(Violation::WrongLength {
                    expected: prev.len(),
                    got: u.len(),
                });
            }
            let rms = rms_diff(u, prev);
            if rms > c {
                return Err(Violation::Change {
                    rms,
                    max_change_rms: c,
                });
            }
        }
        Ok(())
    }

    /// Replaces `u`, a law's proposal, by its projection onto the limits, given the input
    /// sent before it. Returns `None` (and leaves `u` untouched) when it already meets them.
    /// Fails only when `previous` itself does not meet them, which no input the envelope
    /// produced can do; `u` is then left as it came.
    pub fn project(
        &mut self,
        u: &mut [f64],
        previous: Option<&[f64]>,
    ) -> Result<Option<ClampSummary>, Error> {
        if self.check(u, previous).is_ok() {
            return Ok(None);
        }
        if let Some(prev) = previous {
            if let Err(v) = self.check(prev, None) {
                return Err(Error::InfeasiblePrevious(v));
            }
            crate::samples::check_len("input", u, prev.len())?;
        }
        self.proposal.clear();
        self.proposal.extend_from_slice(u);
        if let Some(k) = overflow_scale(u, previous, self.limits.rest()) {
            self.solve_scaled(u, previous, k);
            if self.check(u, previous).is_ok() {
                return Ok(Some(summarise(&self.proposal, u)));
            }
            // Numbers from both ends of f64's range at once: scaled down, the small ones
            // underflowed. Unscaled, only the large ones can overflow.
            u.copy_from_slice(&self.proposal);
        }
        self.solve(u, previous);
        if let Err(v) = self.check(u, previous) {
            u.copy_from_slice(&self.proposal);
            return Err(Error::Unprojectable(v));
        }
        Ok(Some(summarise(&self.proposal, u)))
    }

    /// The projection proper, with the last pass that makes `u` meet the limits exactly.
    fn solve(&mut self, u: &mut [f64], previous: Option<&[f64]>) {
        // A proposal that is not a number is read as "no change" from the previous input.
        for (k, v) in u.iter_mut().enumerate() {
            if !v.is_finite() {
                *v = previous.map_or(0.0, |p| p[k]);
            }
        }
        let trust = self.limits.max_change_rms.zip(previous);
        self.target.clear();
        self.target.extend_from_slice(u);
        match trust {
            None => self.box_and_slew(u),
            Some((c, prev)) => self.with_trust_region(u, c, prev),
        }
        self.repair(u, trust);
    }

    /// [`Envelope::solve`] on the problem scaled by 2^−k (module docs, "Large numbers"): the
    /// limits are scaled for the call and restored after it.
    fn solve_scaled(&mut self, u: &mut [f64], previous: Option<&[f64]>, k: i32) {
        let (down, up) = (power_of_two(-k), power_of_two(k));
        // A step or radius that the scaling would take below the normal numbers is widened to
        // the smallest one; the check on the original limits then has the last word.
        let widen = |v: Option<f64>| v.map(|v| (v * down).max(f64::MIN_POSITIVE));
        let original = (self.limits, self.lo, self.hi);
        self.limits = Limits {
            u_min: self.limits.u_min.map(|v| v * down),
            u_max: self.limits.u_max.map(|v| v * down),
            u_rest: self.limits.u_rest.map(|v| v * down),
            max_slew: widen(self.limits.max_slew),
            max_change_rms: widen(self.limits.max_change_rms),
            boundary: self.limits.boundary,
        };
        (self.lo, self.hi) = (self.lo * down, self.hi * down);
        u.iter_mut().for_each(|x| *x *= down);
        let previous: Option<Vec<f64>> = previous.map(|p| p.iter().map(|x| x * down).collect());
        self.solve(u, previous.as_deref());
        (self.limits, self.lo, self.hi) = original;
        u.iter_mut().for_each(|x| *x *= up);
    }

    /// u = P_C(target) for the trust region of radius `c` around `prev`.
    fn with_trust_region(&mut self, u: &mut [f64], c: f64, prev: &[f64]) {
        let proposal = std::mem::take(&mut self.target);
        let at = |env: &mut Envelope, u: &mut [f64], t: f64| {
            for ((x, &p), &q) in u.iter_mut().zip(prev).zip(&proposal) {
                *x = p + t * (q - p);
            }
            env.box_and_slew(u);
            rms_diff(u, prev)
        };
        let over = at(self, u, 1.0) - c;
        if over > 0.0 {
            // f(t) = RMS change − c rises from −c at t = 0 (u⁻ itself) to `over` at t = 1.
            // Regula falsi with the Illinois rule keeps a bracket [lo, hi] with f(lo) ≤ 0 and
            // converges superlinearly where bisection would need ~50 projections.
            let mut feasible = std::mem::take(&mut self.feasible);
            feasible.clear();
            feasible.extend_from_slice(prev);
            let (mut lo, mut f_lo, mut hi, mut f_hi) = (0.0, -c, 1.0, over);
            let mut last_side = 0;
            for _ in 0..MAX_ROOT_STEPS {
                if hi - lo <= T_TOLERANCE || -f_lo <= RMS_TOLERANCE * c {
                    break;
                }
                let mut t = (lo * f_hi - hi * f_lo) / (f_hi - f_lo);
                if !(t > lo && t < hi) {
                    t = 0.5 * (lo + hi);
                }
                let f = at(self, u, t) - c;
                if f <= 0.0 {
                    (lo, f_lo) = (t, f);
                    feasible.copy_from_slice(u);
                    if last_side == -1 {
                        f_hi *= 0.5;
                    }
                    last_side = -1;
                } else {
                    (hi, f_hi) = (t, f);
                    if last_side == 1 {
                        f_lo *= 0.5;
                    }
                    last_side = 1;
                }
            }
            u.copy_from_slice(&feasible);
            self.feasible = feasible;
        }
        self.target = proposal;
    }

    /// u = P_{B∩S}(u), exactly (up to rounding), by the dynamic programmes in the module docs.
    fn box_and_slew(&mut self, u: &mut [f64]) {
        let Some(max_slew) = self.limits.max_slew else {
            u.iter_mut().for_each(|x| *x = x.clamp(self.lo, self.hi));
            return;
        };
        let rest = self.limits.rest();
        let (p_min, p_max) = u
            .iter()
            .chain(&rest)
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
                (a.min(x), b.max(x))
            });
        let range = (p_min.clamp(self.lo, self.hi), p_max.clamp(self.lo, self.hi));
        if range.0 == range.1 {
            u.fill(range.0);
            return;
        }
        // No two points of the range are further apart than its width, so a wider step binds
        // nothing there; capping it keeps the pieces' offsets (a·s) finite.
        let s = max_slew.min(range.1 - range.0);
        match (self.limits.boundary, rest) {
            (Some(Boundary::FromRest), Some(rest)) => {
                let ends = (range.0.max(rest - s), range.1.min(rest + s));
                self.chain(u, ends, range, s);
                self.settle(u, ends, s);
            }
            (Some(Boundary::Periodic), _) if u.len() > 1 => self.cycle(u, range, s),
            _ => {
                self.chain(u, range, range, s);
                self.settle(u, range, s);
            }
        }
    }

    /// The periodic projection: the chain alone if it closes the cycle within s, else the
    /// chain from the u[0] = c that minimises F(c) (module docs).
    fn cycle(&mut self, u: &mut [f64], range: (f64, f64), s: f64) {
        let mut p = std::mem::take(&mut self.cycle_point);
        p.clear();
        p.extend_from_slice(u);
        self.chain(u, range, range, s);
        self.settle(u, range, s);
        let n = u.len();
        if u[n - 1] > u[0] + s || u[n - 1] < u[0] - s {
            let c = self.minimise_cycle(&p, u, range, s);
            self.cycle_at(&p, c, u, range, s);
        }
        self.cycle_point = p;
    }

    /// Writes into `u` the chain through u[0] = c and returns F(c) = ‖u − p‖².
    fn cycle_at(&mut self, p: &[f64], c: f64, u: &mut [f64], range: (f64, f64), s: f64) -> f64 {
        let window = (range.0.max(c - s), range.1.min(c + s));
        u[0] = c;
        self.chain(&p[1..], window, range, s);
        self.settle(&mut u[1..], window, s);
        u.iter().zip(p).map(|(x, q)| (x - q) * (x - q)).sum()
    }

    /// argmin F over the range by Brent's method: golden sections, and parabolic steps that
    /// land on the minimiser of a quadratic piece of F exactly; `u` is scratch.
    fn minimise_cycle(&mut self, p: &[f64], u: &mut [f64], range: (f64, f64), s: f64) -> f64 {
        const GOLD: f64 = 0.381_966_011_250_105;
        let (mut a, mut b) = range;
        let zeps = CYCLE_TOLERANCE * (a.abs() + b.abs() + s);
        let mut best = [
            (a, self.cycle_at(p, a, u, range, s)),
            (b, self.cycle_at(p, b, u, range, s)),
        ];
        best.sort_by(|x, y| x.1.total_cmp(&y.1));
        let mut x = a + GOLD * (b - a);
        let mut fx = self.cycle_at(p, x, u, range, s);
        let (mut w, mut fw, mut v, mut fv) = (x, fx, x, fx);
        let (mut d, mut e) = (0.0_f64, 0.0_f64);
        for _ in 0..MAX_ROOT_STEPS {
            let xm = 0.5 * (a + b);
            let tol1 = CYCLE_TOLERANCE * x.abs() + zeps;
            let tol2 = 2.0 * tol1;
            if (x - xm).abs() <= tol2 - 0.5 * (b - a) {
                break;
            }
            let mut golden = true;
            if e.abs() > tol1 {
                let r = (x - w) * (fx - fv);
                let mut q = (x - v) * (fx - fw);
                let mut step = (x - v) * q - (x - w) * r;
                q = 2.0 * (q - r);
                if q > 0.0 {
                    step = -step;
                }
                q = q.abs();
                let previous = e;
                e = d;
                if step.abs() < (0.5 * q * previous).abs()
                    && step > q * (a - x)
                    && step < q * (b - x)
                {
                    d = step / q;
                    golden = false;
                    let at = x + d;
                    if at - a < tol2 || b - at < tol2 {
                        d = tol1.copysign(xm - x);
                    }
                }
            }
            if golden {
                e = if x >= xm { a - x } else { b - x };
                d = GOLD * e;
            }
            let at = if d.abs() >= tol1 {
                x + d
            } else {
                x + tol1.copysign(d)
            };
            let f_at = self.cycle_at(p, at, u, range, s);
            if f_at <= fx {
                if at >= x {
                    a = x;
                } else {
                    b = x;
                }
                (v, fv, w, fw, x, fx) = (w, fw, x, fx, at, f_at);
            } else {
                if at < x {
                    a = at;
                } else {
                    b = at;
                }
                if f_at <= fw || w == x {
                    (v, fv, w, fw) = (w, fw, at, f_at);
                } else if f_at <= fv || v == x || v == w {
                    (v, fv) = (at, f_at);
                }
            }
        }
        if fx <= best[0].1 {
            x
        } else {
            best[0].0
        }
    }

    /// The programme over `p` (the point to project) with its first sample in `first` and
    /// every sample in the range: leaves f_{N−1}' in `pieces` and m_0 … m_{N−2} in
    /// `minimisers`.
    fn chain(&mut self, p: &[f64], first: (f64, f64), (lo, hi): (f64, f64), s: f64) {
        let mut pieces = std::mem::take(&mut self.pieces);
        let mut next = std::mem::take(&mut self.next);
        self.minimisers.clear();
        pieces.clear();
        pieces.push(Piece {
            x0: first.0,
            x1: first.1,
            a: 2.0,
            b: -2.0 * p[0],
        });
        for &p in &p[1..] {
            let m = zero_of(&pieces);
            self.minimisers.push(m);
            next.clear();
            for piece in &pieces {
                // Left of m: f'(x + s); right of m: f'(x − s).
                if piece.x0 < m {
                    let x1 = piece.x1.min(m);
                    next.push(piece.shifted(-s, x1));
                }
            }
            next.push(Piece {
                x0: m - s,
                x1: m + s,
                a: 0.0,
                b: 0.0,
            });
            for piece in &pieces {
                if piece.x1 > m {
                    let from = Piece {
                        x0: piece.x0.max(m),
                        ..*piece
                    };
                    next.push(from.shifted(s, from.x1));
                }
            }
            pieces.clear();
            for piece in &next {
                let (x0, x1) = (piece.x0.max(lo), piece.x1.min(hi));
                if x0 < x1 || (x0 == x1 && lo == hi) {
                    pieces.push(Piece {
                        x0,
                        x1,
                        a: piece.a + 2.0,
                        b: piece.b - 2.0 * p,
                    });
                }
            }
            if pieces.len() > self.max_pieces {
                coarsen(&mut pieces);
            }
        }
        self.pieces = pieces;
        self.next = next;
    }

    /// After [`Envelope::chain`]: u[N−1] = argmin f_{N−1} over `last`, then back along the
    /// minimisers.
    fn settle(&mut self, u: &mut [f64], last: (f64, f64), s: f64) {
        let n = u.len();
        self.pieces.retain_mut(|piece| {
            (piece.x0, piece.x1) = (piece.x0.max(last.0), piece.x1.min(last.1));
            piece.x0 <= piece.x1
        });
        u[n - 1] = within(zero_of(&self.pieces), last);
        for k in (0..n - 1).rev() {
            let after = u[k + 1];
            u[k] = within(self.minimisers[k], (after - s, after + s));
        }
    }

    /// Makes `u` meet the limits exactly; it moves a projection only by rounding.
    fn repair(&self, u: &mut [f64], trust: Option<(f64, &[f64])>) {
        self.boundary_pass(u);
        let Some((c, prev)) = trust else {
            return;
        };
        let rms = rms_diff(u, prev);
        if rms <= c {
            return;
        }
        // u and prev both lie in B ∩ S, so every point between them does too (up to the
        // rounding the pass then removes); shrink toward prev until the change fits.
        let target: Vec<f64> = u.to_vec();
        let mut t = c / rms;
        for _ in 0..64 {
            for ((x, &p), &q) in u.iter_mut().zip(prev).zip(&target) {
                *x = p + t * (q - p);
            }
            self.boundary_pass(u);
            if rms_diff(u, prev) <= c {
                return;
            }
            t *= 0.999;
        }
        u.copy_from_slice(prev);
    }

    /// The forward pass; where rounding along a chain that is tight all the way round (or from
    /// rest and back) left the last sample's window empty by a few ulps, the last sample is
    /// put in its boundary window and the samples before it are pulled after it, each by the
    /// few ulps that make the step meet the check as written.
    fn boundary_pass(&self, u: &mut [f64]) {
        if self.box_and_slew_pass(u) {
            return;
        }
        let (Some(s), Some(&before)) =
            (self.limits.max_slew, u.len().checked_sub(2).map(|k| &u[k]))
        else {
            return;
        };
        let n = u.len();
        let (e0, e1) = self
            .end_window(u)
            .expect("only a boundary window can be empty");
        u[n - 1] = before.clamp(e0.max(self.lo), e1.min(self.hi));
        let (lo0, hi0) = self.first_window();
        for k in (0..n - 1).rev() {
            let next = u[k + 1];
            let mut x = u[k];
            for _ in 0..64 {
                if x + s < next {
                    x = x.next_up();
                } else if x - s > next {
                    x = x.next_down();
                } else {
                    break;
                }
            }
            let (lo, hi) = if k == 0 {
                (lo0, hi0)
            } else {
                (self.lo, self.hi)
            };
            if x == u[k] || x < lo || x > hi {
                return;
            }
            u[k] = x;
        }
    }

    /// Where u[0] may lie: the box, and R from rest.
    fn first_window(&self) -> (f64, f64) {
        match (self.limits.rest(), self.limits.max_slew) {
            (Some(r), Some(s)) => (self.lo.max(r - s), self.hi.min(r + s)),
            _ => (self.lo, self.hi),
        }
    }

    /// Where u[N−1] must lie for the step across the boundary: R from rest, within s of u[0]
    /// for periodic trials.
    fn end_window(&self, u: &[f64]) -> Option<(f64, f64)> {
        let s = self.limits.max_slew?;
        match (self.limits.boundary, self.limits.rest()) {
            (Some(Boundary::FromRest), Some(r)) => Some((r - s, r + s)),
            (Some(Boundary::Periodic), _) => Some((u[0] - s, u[0] + s)),
            _ => None,
        }
    }

    /// Clamps u[0] into the box (and R from rest) and each u[k+1] into the slew window of
    /// u[k], u[N−1] also into its boundary window. Returns false when that last window was
    /// empty (by rounding).
    fn box_and_slew_pass(&self, u: &mut [f64]) -> bool {
        let Some(first) = u.first_mut() else {
            return true;
        };
        let (lo0, hi0) = self.first_window();
        *first = first.clamp(lo0, hi0);
        let Some(s) = self.limits.max_slew else {
            u[1..]
                .iter_mut()
                .for_each(|x| *x = x.clamp(self.lo, self.hi));
            return true;
        };
        let n = u.len();
        let mut fits = true;
        for k in 1..n {
            let before = u[k - 1];
            let (mut lo, mut hi) = (self.lo.max(before - s), self.hi.min(before + s));
            if k == n - 1 {
                if let Some((e0, e1)) = self.end_window(u) {
                    if lo.max(e0) <= hi.min(e1) {
                        (lo, hi) = (lo.max(e0), hi.min(e1));
                    } else {
                        fits = false;
                    }
                }
            }
            u[k] = u[k].clamp(lo, hi);
        }
        fits
    }
}

impl Piece {
    /// This piece, cut at `x1`, as the derivative of x ↦ f(x − by).
    fn shifted(&self, by: f64, x1: f64) -> Piece {
        Piece {
            x0: self.x0 + by,
            x1: x1 + by,
            a: self.a,
            b: self.b - self.a * by,
        }
    }
}

/// Halves the pieces: each two neighbours become the chord from the first's start to the
/// second's end, so the derivative stays increasing and keeps its values at the chords' ends.
fn coarsen(pieces: &mut Vec<Piece>) {
    let at = |p: &Piece, x: f64| p.a * x + p.b;
    let mut kept = 0;
    for i in (0..pieces.len()).step_by(2) {
        let first = pieces[i];
        let merged = match pieces.get(i + 1) {
            Some(second) if second.x1 > first.x0 => {
                let (y0, y1) = (at(&first, first.x0), at(second, second.x1));
                let a = (y1 - y0) / (second.x1 - first.x0);
                Piece {
                    x0: first.x0,
                    x1: second.x1,
                    a,
                    b: y0 - a * first.x0,
                }
            }
            _ => first,
        };
        pieces[kept] = merged;
        kept += 1;
    }
    pieces.truncate(kept);
}

/// Where an increasing piecewise-linear derivative crosses zero: the minimiser of its convex
/// function over the pieces' span (an end of it when the derivative keeps one sign).
fn zero_of(pieces: &[Piece]) -> f64 {
    for piece in pieces {
        if piece.a * piece.x0 + piece.b >= 0.0 {
            return piece.x0;
        }
        if piece.a * piece.x1 + piece.b >= 0.0 {
            return within(-piece.b / piece.a, (piece.x0, piece.x1));
        }
    }
    pieces.last().map_or(0.0, |piece| piece.x1)
}

/// `x` clamped into [lo, hi], without `f64::clamp`'s panic on a NaN bound: where overflow
/// left the programme a NaN, the last pass and the check still decide, and nothing panics.
fn within(x: f64, (lo, hi): (f64, f64)) -> f64 {
    x.max(lo).min(hi)
}

/// Above this magnitude the programme's arithmetic could overflow: F(c) sums N ≤ 2^21
/// squares, and Brent's parabolic step multiplies differences of F by differences of c (the
/// fourth power of the numbers' scale).
const SAFE_MAGNITUDE: f64 = power_of_two(200);

/// The k of the scaling 2^−k that brings the largest finite number of the problem below
/// [`SAFE_MAGNITUDE`], or `None` where it already is.
fn overflow_scale(u: &[f64], previous: Option<&[f64]>, rest: Option<f64>) -> Option<i32> {
    let largest = u
        .iter()
        .chain(previous.unwrap_or(&[]))
        .chain(&rest)
        .filter(|v| v.is_finite())
        .fold(0.0_f64, |m, v| m.max(v.abs()));
    // The exponent of `largest`, which is normal here.
    let exponent = ((largest.to_bits() >> 52) & 0x7ff) as i32 - 1023;
    (largest >= SAFE_MAGNITUDE).then_some(exponent - 199)
}

/// 2^k for −1022 ≤ k ≤ 1023, exactly.
const fn power_of_two(k: i32) -> f64 {
    f64::from_bits(((1023 + k) as u64) << 52)
}

fn rms_diff(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().max(1) as f64;
    let sum: f64 = a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum();
    if sum.is_finite() {
        return (sum / n).sqrt();
    }
    // The squares overflowed (numbers past 10^154): the same sum over the halved differences
    // scaled by 2^−k, which rounds nothing, so the RMS is the one the numbers have.
    let half = |(x, y): (&f64, &f64)| 0.5 * x - 0.5 * y;
    let largest = a
        .iter()
        .zip(b)
        .map(half)
        .fold(0.0_f64, |m, d| m.max(d.abs()));
    let k = ((largest.to_bits() >> 52) & 0x7ff) as i32 - 1023;
    let down = power_of_two(-k);
    let sum: f64 = a
        .iter()
        .zip(b)
        .map(half)
        .map(|d| (d * down) * (d * down))
        .sum();
    power_of_two(k + 1) * (sum / n).sqrt()
}

fn summarise(proposal: &[f64], sent: &[f64]) -> ClampSummary {
    let mut summary = ClampSummary::default();
    let mut sum = 0.0;
    for (p, u) in proposal.iter().zip(sent) {
        let shift = if p.is_finite() {
            (p - u).abs()
        } else {
            f64::INFINITY
        };
        if p != u {
            summary.samples += 1;
            summary.max_shift = summary.max_shift.max(shift);
            sum += shift * shift;
        }
    }
    summary.rms_shift = (sum / sent.len().max(1) as f64).sqrt();
    summary
}

#[cfg(test)]
mod tests;
