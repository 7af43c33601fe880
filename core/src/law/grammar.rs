//! The one grammar of a learning law, and its one resolver.
//!
//! The server's TOML (`law = { preset = "ag-frf", forgetting = 0.9 }`), `ilc-client axis create`
//! (`--preset ag-frf --forgetting 0.9`) and the repro scenarios (`laws = [{ name = "ag-frf",
//! forgetting = 0.9 }]`) each map their own syntax onto [`LawParams`], with these field names,
//! and [`resolve`] turns it into a [`LawSpec`]:
//!
//! | field | meaning |
//! | --- | --- |
//! | `preset` | `mfiic`, `nliic`, `ag-mfiic`, `ag-frf` or `ag-lifted`: the starting point; defaults to `name` when that is a preset |
//! | `name` | shown in status, tables and files; defaults to the preset |
//! | `family` | `inversion` (single-trial U/Y), `frf` (least-squares frequency response) or `lifted` (least-squares impulse response, trials from rest); a law that is no preset needs it |
//! | `schedule` | `constant`, `harmonic` (ρ_i = 1/i) or `power` (ρ_i = 1/i^alpha) |
//! | `gain` | c of the constant schedule (implies `schedule = constant`) |
//! | `alpha` | exponent of the power schedule (implies `schedule = power`) |
//! | `floor` | lower bound of ρ_i (default 0: none; `ag-lifted` 0.01) |
//! | `eps` | ε of the NLIIC raised cosine in |Y(k)| (required by `nliic`) |
//! | `eps_noise_bins` | ε in units of A·√N, the RMS magnitude of one noise DFT bin; only where the noise level A is known (a study) |
//! | `forgetting` | λ ∈ (0, 1] of the frf family (default 1) |
//! | `threshold_rel` | τ/max|R(k)|: bins with |Y| or |R| at most τ are not updated (default 1e-9) |
//!
//! Rules: fields override the preset's. Any of `schedule`, `gain`, `alpha` replaces the preset's
//! schedule as a whole, and they must agree with each other; `eps` and `eps_noise_bins` exclude
//! each other; a field of another family (`forgetting` on an inversion law) is refused, as is a
//! `family` that contradicts the preset. Whatever cannot be honoured is an error naming the field.

use ilc_proto::{GainSpec, LawSpec, Schedule};

use super::gain::Gain;
pub use super::params::{Family, LawParams, ScheduleKind};
use super::{frf, inversion, lifted, noise_bin_rms};
use crate::Error;

/// Default τ / max|R|: small enough to leave every bin with real content in play.
pub const DEFAULT_THRESHOLD_REL: f64 = 1e-9;

/// The presets, in table order.
pub const PRESETS: [&str; 5] = ["mfiic", "nliic", "ag-mfiic", "ag-frf", "ag-lifted"];

/// What resolving a law may depend on besides its fields.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Context {
    /// Samples per trial N.
    pub n: usize,
    /// The output noise A, where it is known (a study); `eps_noise_bins` needs it.
    pub noise_std: Option<f64>,
}

/// A preset: where its fields start, and whether it needs an ε it cannot choose itself.
struct Preset {
    family: Family,
    schedule: Schedule,
    needs_eps: bool,
    /// ρ_i's lower bound unless `floor` says otherwise.
    floor: f64,
}

fn preset_of(name: &str) -> Option<Preset> {
    let inversion = |schedule, needs_eps| Preset {
        family: Family::Inversion,
        schedule,
        needs_eps,
        floor: 0.0,
    };
    match name {
        // Paper eq. 2: ρ = 1.
        "mfiic" => Some(inversion(Schedule::Constant { c: 1.0 }, false)),
        // Paper eq. 3: ρ(k) = raised cosine of |Y_i(k)| below ε.
        "nliic" => Some(inversion(Schedule::Constant { c: 1.0 }, true)),
        // Paper eq. 10: ρ_i = 1/i.
        "ag-mfiic" => Some(inversion(Schedule::Harmonic, false)),
        // This project's least-squares FRF with AG-MFIIC's schedule.
        "ag-frf" => Some(Preset {
            family: Family::Frf,
            schedule: Schedule::Harmonic,
            needs_eps: false,
            floor: 0.0,
        }),
        // This project's lifted time-domain law for trials from rest, on the same schedule
        // with ρ_i ≥ 0.01: its residual shrinkage keeps the noise out of u that the 1/i
        // average would, and the floor lets it follow a plant that changes (eq. 19's gain
        // halved at A = 1, undetected: back within 5% in 43 trials; 67 without the floor,
        // measured with c = 2 for one trial's residual).
        "ag-lifted" => Some(Preset {
            family: Family::Lifted,
            schedule: Schedule::Harmonic,
            needs_eps: false,
            floor: 0.01,
        }),
        _ => None,
    }
}

/// Resolves `params` into a checked [`LawSpec`]: the one function every front end uses.
pub fn resolve(params: &LawParams, ctx: &Context) -> Result<LawSpec, Error> {
    let bad = |m: String| Error::InvalidLaw(m);
    let preset_name = params
        .preset
        .as_deref()
        .or(params.name.as_deref().filter(|n| preset_of(n).is_some()));
    let preset = match preset_name {
        Some(p) => Some(preset_of(p).ok_or_else(|| {
            bad(format!(
                "unknown preset `{p}` (presets: {})",
                PRESETS.join(", ")
            ))
        })?),
        None => None,
    };
    let name = params
        .law_name()
        .ok_or_else(|| bad("a law needs a `preset` or a `name`".into()))?
        .to_string();
    super::check_name(&name)?;
    let bad_in = |m: String| bad(format!("law `{name}`: {m}"));
    let family = match (params.family, preset.as_ref().map(|p| p.family)) {
        (Some(asked), Some(of_preset)) if asked != of_preset => {
            return Err(bad_in(format!(
                "family {asked:?} contradicts preset `{}`, which is {of_preset:?}",
                preset_name.unwrap_or_default()
            )))
        }
        (Some(f), _) | (None, Some(f)) => f,
        (None, None) => {
            return Err(bad_in(format!(
                "not a preset ({}), so it needs `family` (inversion or frf) and a schedule",
                PRESETS.join(", ")
            )))
        }
    };
    let schedule = match schedule_of(params).map_err(&bad_in)? {
        Some(s) => s,
        None => preset
            .as_ref()
            .map(|p| p.schedule)
            .ok_or_else(|| bad_in("needs `schedule` (constant, harmonic or power)".into()))?,
    };
    let raised_cosine_eps = match (params.eps, params.eps_noise_bins) {
        (Some(_), Some(_)) => {
            return Err(bad_in("give `eps` or `eps_noise_bins`, not both".into()))
        }
        (Some(eps), None) => Some(eps),
        (None, Some(k)) => match ctx.noise_std {
            Some(a) if a > 0.0 => Some(k * noise_bin_rms(a, ctx.n)),
            _ => {
                return Err(bad_in(
                    "`eps_noise_bins` needs a known noise level A > 0 (a study); give `eps`".into(),
                ))
            }
        },
        (None, None) if preset.as_ref().is_some_and(|p| p.needs_eps) => {
            return Err(bad_in(
                "nliic needs its raised-cosine ε: give `eps` (absolute, in |Y(k)|) or, in a \
                 study, `eps_noise_bins`"
                    .into(),
            ))
        }
        (None, None) => None,
    };
    let gain = GainSpec {
        schedule,
        floor: params
            .floor
            .or(preset.as_ref().map(|p| p.floor))
            .unwrap_or(0.0),
        raised_cosine_eps,
        threshold_rel: params.threshold_rel.unwrap_or(DEFAULT_THRESHOLD_REL),
    };
    Gain::from_spec(&gain).map_err(|e| match e {
        Error::InvalidLaw(m) => bad_in(m),
        other => other,
    })?;
    if !(gain.threshold_rel.is_finite() && gain.threshold_rel >= 0.0) {
        return Err(bad_in(format!(
            "threshold_rel must be finite and >= 0, got {}",
            gain.threshold_rel
        )));
    }
    match family {
        Family::Inversion => inversion::resolve(name, gain, params),
        Family::Frf => frf::resolve(name, gain, params),
        Family::Lifted => lifted::resolve(name, gain, params),
    }
}

/// The schedule `schedule`, `gain` and `alpha` describe together, or `None` if none is given.
fn schedule_of(p: &LawParams) -> Result<Option<Schedule>, String> {
    use ScheduleKind::*;
    match (p.schedule, p.gain, p.alpha) {
        (None, None, None) => Ok(None),
        (_, Some(_), Some(_)) => {
            Err("`gain` (constant schedule) and `alpha` (power schedule) exclude each other".into())
        }
        (None | Some(Constant), Some(c), None) => Ok(Some(Schedule::Constant { c })),
        (Some(Constant), None, None) => Ok(Some(Schedule::Constant { c: 1.0 })),
        (None | Some(Power), None, Some(alpha)) => Ok(Some(Schedule::Power { alpha })),
        (Some(Power), None, None) => Err("schedule power needs `alpha`".into()),
        (Some(Harmonic), None, None) => Ok(Some(Schedule::Harmonic)),
        (Some(kind), _, _) => Err(format!(
            "schedule {kind:?} takes no {}",
            if p.gain.is_some() {
                "`gain`"
            } else {
                "`alpha`"
            }
        )),
    }
}

/// The preset `name` with nothing overridden. Fails only for an unknown name or `nliic`, which
/// needs its ε ([`nliic`]).
pub fn preset(name: &str) -> Result<LawSpec, Error> {
    resolve(&LawParams::preset(name), &Context::default())
}

/// NLIIC with raised-cosine ε `eps`.
pub fn nliic(eps: f64) -> LawSpec {
    let params = LawParams {
        eps: Some(eps),
        ..LawParams::preset("nliic")
    };
    resolve(&params, &Context::default()).expect("nliic resolves with a finite ε > 0")
}

#[cfg(test)]
mod tests {
    use super::*;
    use ilc_proto::{FrfSpec, InversionSpec};

    fn gain(schedule: Schedule, eps: Option<f64>) -> GainSpec {
        GainSpec {
            schedule,
            floor: 0.0,
            raised_cosine_eps: eps,
            threshold_rel: DEFAULT_THRESHOLD_REL,
        }
    }

    fn err(params: LawParams) -> String {
        resolve(&params, &Context::default())
            .unwrap_err()
            .to_string()
    }

    #[test]
    fn presets_are_the_papers_laws_and_ours() {
        let inversion = |name: &str, schedule, eps| {
            LawSpec::Inversion(InversionSpec {
                name: name.into(),
                gain: gain(schedule, eps),
            })
        };
        assert_eq!(
            preset("mfiic").unwrap(),
            inversion("mfiic", Schedule::Constant { c: 1.0 }, None)
        );
        assert_eq!(
            nliic(2.5),
            inversion("nliic", Schedule::Constant { c: 1.0 }, Some(2.5))
        );
        assert_eq!(
            preset("ag-mfiic").unwrap(),
            inversion("ag-mfiic", Schedule::Harmonic, None)
        );
        assert_eq!(
            preset("ag-frf").unwrap(),
            LawSpec::Frf(FrfSpec {
                name: "ag-frf".into(),
                gain: gain(Schedule::Harmonic, None),
                forgetting: 1.0,
            })
        );
        let LawSpec::Lifted(lifted) = preset("ag-lifted").unwrap() else {
            panic!("a lifted law")
        };
        assert_eq!(lifted.gain.schedule, Schedule::Harmonic);
        assert_eq!(lifted.gain.floor, 0.01);
        let own_floor = LawParams {
            floor: Some(0.0),
            ..LawParams::preset("ag-lifted")
        };
        let LawSpec::Lifted(lifted) = resolve(&own_floor, &Context::default()).unwrap() else {
            panic!("a lifted law")
        };
        assert_eq!(lifted.gain.floor, 0.0);
    }

    #[test]
    fn fields_override_the_preset_and_name_defaults_both_ways() {
        let p = LawParams {
            name: Some("slow-frf".into()),
            preset: Some("ag-frf".into()),
            alpha: Some(0.7),
            floor: Some(0.01),
            forgetting: Some(0.9),
            ..LawParams::default()
        };
        let LawSpec::Frf(spec) = resolve(&p, &Context::default()).unwrap() else {
            panic!("an frf law")
        };
        assert_eq!(spec.name, "slow-frf");
        assert_eq!(spec.gain.schedule, Schedule::Power { alpha: 0.7 });
        assert_eq!((spec.gain.floor, spec.forgetting), (0.01, 0.9));
        // A name that is a preset is the preset.
        let by_name = LawParams {
            name: Some("ag-mfiic".into()),
            gain: Some(0.5),
            ..LawParams::default()
        };
        let LawSpec::Inversion(spec) = resolve(&by_name, &Context::default()).unwrap() else {
            panic!("an inversion law")
        };
        assert_eq!(spec.gain.schedule, Schedule::Constant { c: 0.5 });
        // A custom law: family and schedule.
        let custom = LawParams {
            name: Some("mine".into()),
            family: Some(Family::Frf),
            schedule: Some(ScheduleKind::Harmonic),
            ..LawParams::default()
        };
        assert!(matches!(
            resolve(&custom, &Context::default()).unwrap(),
            LawSpec::Frf(FrfSpec { forgetting, .. }) if forgetting == 1.0
        ));
    }

    #[test]
    fn eps_in_noise_bins_follows_the_noise_level() {
        let p = LawParams {
            eps_noise_bins: Some(3.0),
            ..LawParams::preset("nliic")
        };
        let ctx = Context {
            n: 400,
            noise_std: Some(0.5),
        };
        let LawSpec::Inversion(spec) = resolve(&p, &ctx).unwrap() else {
            panic!("an inversion law")
        };
        assert_eq!(spec.gain.raised_cosine_eps, Some(3.0 * 0.5 * 20.0));
        let e = resolve(&p, &Context::default()).unwrap_err().to_string();
        assert!(e.contains("eps_noise_bins") && e.contains("noise"), "{e}");
    }

    #[test]
    fn what_cannot_be_honoured_is_refused_naming_the_field() {
        let with = |edit: fn(&mut LawParams)| {
            let mut p = LawParams::preset("ag-mfiic");
            edit(&mut p);
            err(p)
        };
        let cases: [(&str, String); 12] = [
            ("bogus", err(LawParams::preset("bogus"))),
            ("presets", err(LawParams::preset("bogus"))),
            ("preset", err(LawParams::default())),
            (
                "family",
                err(LawParams {
                    name: Some("mine".into()),
                    ..LawParams::default()
                }),
            ),
            ("eps", err(LawParams::preset("nliic"))),
            (
                "exclude",
                with(|p| (p.gain, p.alpha) = (Some(1.0), Some(0.5))),
            ),
            ("alpha", with(|p| p.schedule = Some(ScheduleKind::Power))),
            (
                "gain",
                with(|p| (p.schedule, p.gain) = (Some(ScheduleKind::Harmonic), Some(1.0))),
            ),
            ("forgetting", with(|p| p.forgetting = Some(0.9))),
            ("contradicts", with(|p| p.family = Some(Family::Frf))),
            (
                "not both",
                with(|p| (p.eps, p.eps_noise_bins) = (Some(1.0), Some(3.0))),
            ),
            ("floor", with(|p| p.floor = Some(-1.0))),
        ];
        for (needle, message) in cases {
            assert!(message.contains(needle), "{needle:?} not in {message:?}");
        }
        for bad in [
            with(|p| p.gain = Some(0.0)),
            with(|p| p.alpha = Some(f64::NAN)),
            with(|p| p.threshold_rel = Some(-1e-3)),
            with(|p| p.eps = Some(0.0)),
            err(LawParams {
                forgetting: Some(1.5),
                ..LawParams::preset("ag-frf")
            }),
        ] {
            assert!(bad.contains("ag-mfiic") || bad.contains("ag-frf"), "{bad}");
        }
    }

    #[test]
    fn params_read_from_toml_with_these_field_names() {
        let p: LawParams = toml::from_str(
            "preset = \"ag-frf\"\nname = \"x\"\nschedule = \"power\"\nalpha = 0.5\n\
             forgetting = 0.95\nfloor = 0.02\nthreshold_rel = 1e-6\n",
        )
        .unwrap();
        assert_eq!(p.family, None);
        assert_eq!(p.schedule, Some(ScheduleKind::Power));
        assert!(toml::from_str::<LawParams>("preset = \"mfiic\"\nc = 2.0\n").is_err());
        let flags_over_file = LawParams::preset("mfiic").overridden_by(LawParams {
            gain: Some(0.5),
            ..LawParams::default()
        });
        assert_eq!(flags_over_file.preset.as_deref(), Some("mfiic"));
        assert_eq!(flags_over_file.gain, Some(0.5));
    }
}
