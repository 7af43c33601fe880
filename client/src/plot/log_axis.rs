//! The y axis of a log plot that can be read off: which range gets the height, where the
//! labelled ticks go, and how they are written. Pure arithmetic, no drawing.
//!
//! Range: the 0.5 % and 98 % quantiles q₋ … q₊ of the points the range is fitted to (the
//! floor A too, when given). A learning curve is fitted on its second half, where the laws
//! have settled: the first trials' transient would otherwise take the height. When the
//! largest point M lies far above q₊ — the transient, MFIIC's spikes — the axis is broken:
//! q₋ … q₊ gets the main band (the lower three quarters of the height) and a compressed
//! upper band runs on to M, so nothing is hidden and a few spikes cannot squash the settled
//! levels into one line. The break is made when log(M/q₋) > 1.5 · log(q₊/q₋), i.e. when one
//! log axis would give the fitted range less than two thirds of the height. Points below
//! q₋ are clipped to the bottom edge (the drawing marks them).
//!
//! A panel that must not break (a noise-free learning curve, whose transient is the point of
//! the plot) gets [`whole`]: one band from the smallest to the largest point, nothing clipped.
//!
//! Ticks: of the candidate sequences — every 3rd, 2nd or 1st decade; 1-2-5 per decade;
//! 1…9 per decade; for bands narrower than a factor [`LINEAR_MAX_RATIO`] linear steps
//! s·10ᵉ, s ∈ {1, 2, 5} — the one with the most ticks whose neighbours stay at least
//! `min_gap` pixels apart, preferring those that put a tick within a factor 2.5 of every
//! value in the band (1-2-5 does: its widest step is 2 → 5). Labels are exact decimals
//! ("0.02", "5", "2000"), scientific outside 10⁻⁴ … 10⁶ ("2e-5"). A band too short for two
//! ticks at `min_gap` (the compressed band of a broken axis) takes them at half that gap,
//! where labels still do not overlap, or else the lowest and highest of the densest
//! sequence, so every band has at least two labels to read its scale from.

/// Quantiles of the pooled points that bound the main band.
const Q_LOW: f64 = 0.005;
const Q_HIGH: f64 = 0.98;
/// Share of the height the upper band of a broken axis gets.
pub const UPPER_SHARE: f64 = 0.25;
/// Linear ticks only where the log axis is nearly linear: hi/lo below this.
pub const LINEAR_MAX_RATIO: f64 = 4.0;
/// Every value of a band is within this factor of a tick when the ticks "cover" it.
const COVER: f64 = 2.5;

/// A y range `lo..hi` (both > 0), drawn on a log scale.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Band {
    pub lo: f64,
    pub hi: f64,
}

impl Band {
    fn log_span(&self) -> f64 {
        (self.hi / self.lo).log10()
    }

    pub fn contains(&self, v: f64) -> bool {
        v >= self.lo && v <= self.hi
    }
}

/// The y axis: the main band, and above it the compressed band of a broken axis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bands {
    pub main: Band,
    pub upper: Option<Band>,
}

/// A labelled tick.
#[derive(Debug, Clone, PartialEq)]
pub struct Tick {
    pub value: f64,
    pub label: String,
}

/// The bands fitted to `fit` (non-positive and non-finite values ignored) reaching up to
/// `largest`, the largest point of all, and showing the levels in `must_show` (the floor
/// A). `None` when `fit` has no positive value.
pub fn bands(fit: impl IntoIterator<Item = f64>, largest: f64, must_show: &[f64]) -> Option<Bands> {
    let mut sorted: Vec<f64> = fit
        .into_iter()
        .filter(|v| v.is_finite() && *v > 0.0)
        .collect();
    if sorted.is_empty() {
        return None;
    }
    sorted.sort_by(f64::total_cmp);
    let shown = must_show
        .iter()
        .copied()
        .filter(|v| v.is_finite() && *v > 0.0);
    let lo = shown.clone().fold(quantile(&sorted, Q_LOW), f64::min);
    let q_high = shown.fold(quantile(&sorted, Q_HIGH), f64::max);
    let max = sorted[sorted.len() - 1].max(q_high).max(largest);
    let broken = (max / lo).log10() > 1.5 * (q_high / lo).log10() && max > 1.5 * q_high;
    let hi = if broken { q_high } else { max };
    let pad = 10f64.powf((0.04 * (hi / lo).log10()).max(0.02));
    let main = Band {
        lo: lo / pad,
        hi: hi * pad,
    };
    // The upper band ends at a 1-2-5 value, so its top is labelled.
    let upper = broken.then(|| Band {
        lo: main.hi,
        hi: one_two_five_above(max * 1.02),
    });
    Some(Bands { main, upper })
}

/// One band over every positive finite value of `values` and `must_show`, smallest to
/// largest, padded a little: nothing is clipped and the axis is never broken. `None` when
/// there is no such value.
pub fn whole(values: impl IntoIterator<Item = f64>, must_show: &[f64]) -> Option<Bands> {
    let (lo, hi) = values
        .into_iter()
        .chain(must_show.iter().copied())
        .filter(|v| v.is_finite() && *v > 0.0)
        .fold(None, |range: Option<(f64, f64)>, v| match range {
            None => Some((v, v)),
            Some((lo, hi)) => Some((lo.min(v), hi.max(v))),
        })?;
    let pad = 10f64.powf((0.04 * (hi / lo).log10()).max(0.02));
    Some(Bands {
        main: Band {
            lo: lo / pad,
            hi: hi * pad,
        },
        upper: None,
    })
}

/// The smallest of 1, 2, 5 · 10ᵉ at or above `v` (> 0).
fn one_two_five_above(v: f64) -> f64 {
    let e = v.log10().floor() as i32;
    [(1, e), (2, e), (5, e), (1, e + 1)]
        .into_iter()
        .map(|(m, e)| value(m, e))
        .find(|c| *c >= v)
        .unwrap_or(v)
}

/// The nearest-rank quantile `p` of ascending `sorted` (not empty).
fn quantile(sorted: &[f64], p: f64) -> f64 {
    sorted[((sorted.len() - 1) as f64 * p).floor() as usize]
}

/// Labelled ticks for `band` drawn `height` pixels tall, neighbours at least `min_gap`
/// pixels apart where any candidate allows it.
pub fn ticks(band: Band, height: f64, min_gap: f64) -> Vec<Tick> {
    let comfortable = pick(band, height, min_gap);
    let tight = || pick(band, height, min_gap / 2.0);
    let ticks = if comfortable.len() >= 2 {
        comfortable
    } else if tight().len() >= 2 {
        tight()
    } else {
        // Too short for any sequence: the lowest and highest tick of the densest one.
        candidates(band)
            .into_iter()
            .max_by_key(|t| t.len())
            .filter(|t| t.len() >= 2)
            .map_or(comfortable, |t| vec![t[0], t[t.len() - 1]])
    };
    ticks
        .iter()
        .map(|&(k, e)| Tick {
            value: value(k, e),
            label: decimal(k, e),
        })
        .collect()
}

/// The candidate sequence [`ticks`] takes at `min_gap`.
fn pick(band: Band, height: f64, min_gap: f64) -> Vec<(i64, i32)> {
    let per_decade = height / band.log_span();
    let candidates = candidates(band);
    let fits = |t: &&Vec<(i64, i32)>| min_log_gap(t) * per_decade >= min_gap;
    let covering = |t: &&Vec<(i64, i32)>| covers(t, band);
    // Most ticks wins; on a tie the earlier (logarithmic) sequence: max_by_key keeps the
    // last maximum, hence the reversal.
    let best = candidates
        .iter()
        .rev()
        .filter(|t| !t.is_empty() && fits(t) && covering(t))
        .max_by_key(|t| t.len())
        .or_else(|| candidates.iter().rev().filter(fits).max_by_key(|t| t.len()))
        .or_else(|| candidates.iter().min_by_key(|t| t.len()));
    best.cloned().unwrap_or_default()
}

/// Every candidate sequence inside `band`, ticks as k·10ᵉ.
fn candidates(band: Band) -> Vec<Vec<(i64, i32)>> {
    let inside = |k: i64, e: i32| {
        let v = value(k, e);
        v >= band.lo * (1.0 - 1e-12) && v <= band.hi * (1.0 + 1e-12)
    };
    let e_lo = band.lo.log10().floor() as i32 - 1;
    let e_hi = band.hi.log10().floor() as i32 + 1;
    let mut all = Vec::new();
    for every in [3, 2, 1] {
        all.push(
            (e_lo..=e_hi)
                .filter(|e| e.rem_euclid(every) == 0 && inside(1, *e))
                .map(|e| (1, e))
                .collect(),
        );
    }
    for mantissas in [&[1, 2, 5][..], &[1, 2, 3, 4, 5, 6, 7, 8, 9]] {
        all.push(
            (e_lo..=e_hi)
                .flat_map(|e| mantissas.iter().map(move |&m| (m, e)))
                .filter(|&(m, e)| inside(m, e))
                .collect(),
        );
    }
    if band.hi / band.lo < LINEAR_MAX_RATIO {
        for e in (e_hi - 5..e_hi).rev() {
            for s in [5, 2, 1] {
                let step = value(s, e);
                let (first, last) = ((band.lo / step).ceil(), (band.hi / step).floor());
                if last - first > 40.0 {
                    continue;
                }
                all.push(
                    (first as i64..=last as i64)
                        .map(|j| (j * s, e))
                        .filter(|&(k, e)| inside(k, e))
                        .collect(),
                );
            }
        }
    }
    all
}

/// The smallest log10 distance between neighbouring ticks (infinite for fewer than two).
fn min_log_gap(ticks: &[(i64, i32)]) -> f64 {
    ticks
        .windows(2)
        .map(|w| (value(w[1].0, w[1].1) / value(w[0].0, w[0].1)).log10())
        .fold(f64::INFINITY, f64::min)
}

/// Every value in `band` lies within a factor [`COVER`] of a tick.
fn covers(ticks: &[(i64, i32)], band: Band) -> bool {
    let values: Vec<f64> = ticks.iter().map(|&(k, e)| value(k, e)).collect();
    match (values.first(), values.last()) {
        (Some(first), Some(last)) => {
            *first <= band.lo * COVER
                && *last >= band.hi / COVER
                && values.windows(2).all(|w| w[1] / w[0] <= COVER * COVER)
        }
        _ => false,
    }
}

/// k·10ᵉ as the nearest f64 (parsed, so 2·10⁻² is exactly the double nearest 0.02).
fn value(k: i64, e: i32) -> f64 {
    format!("{k}e{e}")
        .parse()
        .expect("an integer and an exponent parse")
}

/// k·10ᵉ written out: plain decimals between 10⁻⁴ and 10⁶, else scientific ("2.5e-7").
pub fn decimal(k: i64, e: i32) -> String {
    if k == 0 {
        return "0".into();
    }
    let sign = if k < 0 { "-" } else { "" };
    let digits = k.unsigned_abs().to_string();
    let digits = digits.trim_end_matches('0');
    let e = e + (k.unsigned_abs().to_string().len() - digits.len()) as i32;
    // Now value = digits · 10^e with no trailing zeros in digits.
    let magnitude = e + digits.len() as i32 - 1; // exponent of the leading digit
    if !(-4..6).contains(&magnitude) {
        let (lead, rest) = digits.split_at(1);
        let mantissa = if rest.is_empty() {
            lead.to_string()
        } else {
            format!("{lead}.{rest}")
        };
        return format!("{sign}{mantissa}e{magnitude}");
    }
    if e >= 0 {
        return format!("{sign}{digits}{}", "0".repeat(e as usize));
    }
    let point = digits.len() as i32 + e; // digits before the decimal point
    if point > 0 {
        let (int, frac) = digits.split_at(point as usize);
        format!("{sign}{int}.{frac}")
    } else {
        format!("{sign}0.{}{digits}", "0".repeat((-point) as usize))
    }
}

/// The parts of the polyline `points` inside `band`, cut where it crosses the band's
/// edges (interpolated in x and log y). Points with y ≤ 0 or non-finite break the line.
pub fn clip(points: &[(f64, f64)], band: Band) -> Vec<Vec<(f64, f64)>> {
    let valid = |p: &(f64, f64)| p.0.is_finite() && p.1.is_finite() && p.1 > 0.0;
    let (l_lo, l_hi) = (band.lo.ln(), band.hi.ln());
    let mut pieces: Vec<Vec<(f64, f64)>> = Vec::new();
    let mut current: Vec<(f64, f64)> = Vec::new();
    for (i, p) in points.iter().enumerate() {
        let alone = |j: Option<usize>| j.and_then(|j| points.get(j)).is_none_or(|q| !valid(q));
        if valid(p) && band.contains(p.1) && alone(i.checked_sub(1)) && alone(Some(i + 1)) {
            pieces.push(vec![*p]);
        }
    }
    for w in points.windows(2) {
        let (p, q) = (w[0], w[1]);
        if !valid(&p) || !valid(&q) {
            pieces.extend((!current.is_empty()).then(|| std::mem::take(&mut current)));
            continue;
        }
        let (lp, lq) = (p.1.ln(), q.1.ln());
        let (t0, t1) = if lp == lq {
            if lp < l_lo || lp > l_hi {
                (1.0, 0.0)
            } else {
                (0.0, 1.0)
            }
        } else {
            let a = (l_lo - lp) / (lq - lp);
            let b = (l_hi - lp) / (lq - lp);
            (a.min(b).max(0.0), a.max(b).min(1.0))
        };
        if t0 > t1 {
            pieces.extend((!current.is_empty()).then(|| std::mem::take(&mut current)));
            continue;
        }
        let at = |t: f64| {
            if t == 0.0 {
                p
            } else if t == 1.0 {
                q
            } else {
                (p.0 + t * (q.0 - p.0), (lp + t * (lq - lp)).exp())
            }
        };
        if t0 == 0.0 && current.last() == Some(&p) {
            current.push(at(t1));
        } else {
            pieces.extend((!current.is_empty()).then(|| std::mem::take(&mut current)));
            current = vec![at(t0), at(t1)];
        }
        if t1 < 1.0 {
            pieces.push(std::mem::take(&mut current));
        }
    }
    pieces.extend((!current.is_empty()).then_some(current));
    pieces
}

#[cfg(test)]
mod tests {
    use super::*;

    fn labels(t: &[Tick]) -> Vec<&str> {
        t.iter().map(|t| t.label.as_str()).collect()
    }

    #[test]
    fn decimals_are_written_exactly() {
        for (k, e, text) in [
            (2, -2, "0.02"),
            (5, 0, "5"),
            (2, 3, "2000"),
            (22, -3, "0.022"),
            (120, -2, "1.2"),
            (1, -4, "0.0001"),
            (1, -6, "1e-6"),
            (25, -7, "2.5e-6"),
            (1, 6, "1e6"),
            (-3, -1, "-0.3"),
            (0, 5, "0"),
        ] {
            assert_eq!(decimal(k, e), text, "{k}e{e}");
            assert_eq!(value(k, e), text.parse::<f64>().unwrap());
        }
    }

    #[test]
    fn one_and_a_half_decades_get_one_two_five() {
        let t = ticks(Band { lo: 0.019, hi: 0.6 }, 300.0, 33.0);
        assert_eq!(labels(&t), ["0.02", "0.05", "0.1", "0.2", "0.5"]);
        // Every value in the band has a tick within a factor 2.5.
        for v in [0.019, 0.021, 0.033, 0.041, 0.07, 0.3, 0.6] {
            let near = t.iter().map(|t| (t.value / v).max(v / t.value));
            assert!(near.fold(f64::INFINITY, f64::min) <= 2.5, "{v}");
        }
    }

    #[test]
    fn a_short_band_gets_all_nine_and_a_narrow_one_linear_steps() {
        let t = ticks(
            Band {
                lo: 0.018,
                hi: 0.065,
            },
            300.0,
            33.0,
        );
        assert_eq!(labels(&t), ["0.02", "0.03", "0.04", "0.05", "0.06"]);
        let t = ticks(
            Band {
                lo: 0.0194,
                hi: 0.0268,
            },
            300.0,
            33.0,
        );
        assert_eq!(
            labels(&t),
            ["0.02", "0.021", "0.022", "0.023", "0.024", "0.025", "0.026"]
        );
    }

    #[test]
    fn many_decades_or_little_height_thin_the_ticks() {
        // 9.3 decades in 400 px: 43 px a decade, too little for 1-2-5.
        let t = ticks(Band { lo: 1e-9, hi: 2.0 }, 400.0, 33.0);
        assert_eq!(
            labels(&t),
            ["1e-9", "1e-8", "1e-7", "1e-6", "1e-5", "0.0001", "0.001", "0.01", "0.1", "1"]
        );
        // The compressed upper band of a broken axis: 75 px for 1.6 decades.
        let t = ticks(
            Band {
                lo: 0.027,
                hi: 1.13,
            },
            75.0,
            33.0,
        );
        assert_eq!(labels(&t), ["0.1", "1"]);
    }

    #[test]
    fn spikes_break_the_axis_and_the_settled_levels_keep_the_height() {
        // Three laws settled at 0.021, 0.041, 0.1 over 1000 trials; one spikes to 180.
        let mut values: Vec<f64> = Vec::new();
        for level in [0.021, 0.041, 0.1] {
            values.extend((0..1000).map(|i| level * (1.0 + 0.01 * ((i % 7) as f64 - 3.0))));
        }
        values.extend((0..1000).map(|i| if i % 100 == 0 { 180.0 } else { 0.1 }));
        let b = bands(values.iter().copied(), 180.0, &[0.02]).unwrap();
        let upper = b.upper.expect("the spikes break the axis");
        assert!(b.main.lo <= 0.02 && b.main.lo > 0.015, "{b:?}");
        assert!(b.main.hi >= 0.1 && b.main.hi < 0.15, "{b:?}");
        assert_eq!(upper.lo, b.main.hi);
        assert_eq!(upper.hi, 200.0, "the next 1-2-5 value above 180");
        // Without the spikes one band holds everything.
        let calm = bands(values[..3000].iter().copied(), 0.0, &[]).unwrap();
        assert!(calm.upper.is_none() && calm.main.hi >= 0.103, "{calm:?}");
        // Fitted to the settled values only, a start at 1 goes to the upper band too.
        let settled = bands(values[..3000].iter().copied(), 1.0, &[]).unwrap();
        assert_eq!(settled.main, calm.main);
        assert_eq!(
            settled.upper.map(|u| u.hi),
            Some(2.0),
            "1.02 rounds up to 2: {settled:?}"
        );
        assert_eq!(one_two_five_above(0.76), 1.0);
        assert_eq!(one_two_five_above(3.0e-3), 5.0e-3);
        assert_eq!(one_two_five_above(20.0), 20.0);
    }

    #[test]
    fn the_floor_is_always_in_range_and_nothing_positive_is_none() {
        let b = bands([0.5, 0.6, 0.7], 0.7, &[0.1]).unwrap();
        assert!(b.main.contains(0.1) && b.main.contains(0.7), "{b:?}");
        assert_eq!(bands([0.0, -1.0, f64::NAN], 1.0, &[0.1]), None);
        // A flat line still gets a band around it.
        let flat = bands([0.01; 50], 0.01, &[]).unwrap();
        assert!(flat.main.lo < 0.01 && flat.main.hi > 0.01 && flat.upper.is_none());
    }

    #[test]
    fn clip_cuts_at_the_edges_in_log_y() {
        let band = Band { lo: 0.1, hi: 10.0 };
        // 0.01 → 1 crosses lo = 0.1 halfway in log; 1 → 100 crosses hi = 10 halfway.
        let pieces = clip(&[(0.0, 0.01), (2.0, 1.0), (4.0, 100.0), (6.0, 1.0)], band);
        assert_eq!(pieces.len(), 2, "{pieces:?}");
        let close = |a: (f64, f64), b: (f64, f64)| {
            (a.0 - b.0).abs() < 1e-12 && (a.1 / b.1 - 1.0).abs() < 1e-12
        };
        let first = [(1.0, 0.1), (2.0, 1.0), (3.0, 10.0)];
        assert!(
            pieces[0].iter().zip(first).all(|(a, b)| close(*a, b)),
            "{pieces:?}"
        );
        assert!(close(pieces[1][0], (5.0, 10.0)) && close(pieces[1][1], (6.0, 1.0)));
        // A zero breaks the line; a segment wholly outside leaves nothing.
        let pieces = clip(
            &[(0.0, 1.0), (1.0, 2.0), (2.0, 0.0), (3.0, 2.0), (4.0, 3.0)],
            band,
        );
        assert_eq!(
            pieces,
            [vec![(0.0, 1.0), (1.0, 2.0)], vec![(3.0, 2.0), (4.0, 3.0)]]
        );
        assert!(clip(&[(0.0, 100.0), (1.0, 200.0)], band).is_empty());
    }

    /// Every band gets two labelled ticks or more: compressed bands of 60 px and up, spans
    /// from a factor 1.3 to six decades, at the gap the charts use (2.2 × a 16 px font).
    #[test]
    fn every_band_gets_at_least_two_ticks() {
        for height in (60..=400).step_by(20) {
            for lo in [0.013, 0.027, 0.1, 0.31, 2.2] {
                for ratio in [1.3, 2.0, 4.5, 15.0, 40.0, 74.0, 1e3, 1e6] {
                    let band = Band { lo, hi: lo * ratio };
                    let t = ticks(band, height as f64, 35.2);
                    assert!(t.len() >= 2, "{band:?} in {height} px: {:?}", labels(&t));
                }
            }
        }
        // Where the comfortable gap leaves one tick, half of it gives 1-2-5.
        let t = ticks(Band { lo: 0.13, hi: 2.0 }, 80.0, 35.2);
        assert_eq!(labels(&t), ["0.2", "0.5", "1", "2"]);
    }

    #[test]
    fn a_whole_band_spans_every_point_and_never_breaks() {
        let values = [1.0, 0.5, 0.2, 0.08, 0.031, 0.03, 0.03];
        let b = whole(values, &[]).unwrap();
        assert!(b.upper.is_none());
        assert!(
            b.main.lo < 0.03 && b.main.lo > 0.025 && b.main.hi > 1.0 && b.main.hi < 1.2,
            "{b:?}"
        );
        assert!(whole([0.5], &[0.01]).unwrap().main.contains(0.01));
        assert_eq!(whole([0.0, -1.0, f64::NAN], &[]), None);
        // The same points, fitted and allowed to break, put the start in a band of its own.
        let settled: Vec<f64> = (0..100)
            .map(|i| 0.03 + 0.97 * (-(i as f64) / 12.0).exp())
            .collect();
        assert!(bands(settled[50..].iter().copied(), 1.0, &[])
            .unwrap()
            .upper
            .is_some());
        assert!(whole(settled.iter().copied(), &[])
            .unwrap()
            .main
            .contains(1.0));
    }
}
