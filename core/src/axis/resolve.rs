//! The one resolver: [`AxisParams`] to the [`AxisConfig`] sent on the wire, with the grammar's
//! defaults, and refused naming the field wherever the server would refuse it.

use ilc_proto::{AxisConfig, ReferenceSpec, StopRule};

use super::params::{AxisParams, ReferenceKind, ReferenceParams};
use crate::law::grammar::{self, Context, LawParams};
use crate::{guard, law, reference, Envelope, Error};

/// The law of an axis that names none (nor a `family` or `name` to start from).
pub const DEFAULT_PRESET: &str = "ag-mfiic";

/// The configuration `params` describe, checked: the id, the law, the reference (a CSV file
/// is read here), the limits, the guard, the detector and the units.
pub fn resolve(params: &AxisParams) -> Result<AxisConfig, Error> {
    let id = params
        .id
        .clone()
        .ok_or_else(|| Error::InvalidAxis("`id` is required".into()))?;
    ilc_proto::validate_axis_id(&id).map_err(|e| Error::InvalidAxis(format!("id: {e}")))?;
    let reference = reference_spec(&params.reference)?;
    let law = law_spec(&params.law, reference.len())?;
    Envelope::new(&params.limits)?;
    guard::validate(&params.guard)?;
    if let Some(d) = &params.detector {
        law::change::validate(d)?;
    }
    for (what, units) in [
        ("units", &params.units),
        ("input_units", &params.input_units),
    ] {
        if let Some(units) = units {
            ilc_proto::check_units(what, units).map_err(Error::InvalidAxis)?;
        }
    }
    Ok(AxisConfig {
        id,
        law,
        reference,
        stages: params.stages.bounds(),
        stop: StopRule {
            max_trials: params.stop.max_trials,
            target_rms: params.stop.target_rms,
        },
        limits: params.limits,
        guard: params.guard,
        detector: params.detector,
        units: params.units.clone(),
        input_units: params.input_units.clone(),
    })
}

/// The law, [`DEFAULT_PRESET`] unless the table says where to start from. The noise level is
/// the plant's business, not known to an axis.
fn law_spec(params: &LawParams, n: usize) -> Result<ilc_proto::LawSpec, Error> {
    let mut params = params.clone();
    if params.preset.is_none() && params.name.is_none() && params.family.is_none() {
        params.preset = Some(DEFAULT_PRESET.into());
    }
    grammar::resolve(&params, &Context { n, noise_std: None })
}

/// The reference the fields describe (a task's, or an axis's), checked as the server checks it.
pub fn reference_spec(p: &ReferenceParams) -> Result<ReferenceSpec, Error> {
    let sample_period = p.sample_period.unwrap_or(1e-3);
    let chirp_fields: Vec<&str> = [
        ("amplitude", p.amplitude.is_some()),
        ("f0", p.f0.is_some()),
        ("f1", p.f1.is_some()),
        ("n", p.n.is_some()),
        ("sweep_end", p.sweep_end.is_some()),
    ]
    .into_iter()
    .filter_map(|(name, given)| given.then_some(name))
    .collect();
    let refuse = |what: &str, extra: &[&str]| {
        Err(Error::InvalidReference(format!(
            "{what} takes only `sample_period`, not {}",
            extra
                .iter()
                .map(|f| format!("`{f}`"))
                .collect::<Vec<_>>()
                .join(", ")
        )))
    };
    if let Some(path) = &p.csv {
        let mut extra = chirp_fields.clone();
        extra.extend(p.kind.map(|_| "kind"));
        extra.extend(p.values.as_ref().map(|_| "values"));
        if !extra.is_empty() {
            return refuse("a CSV reference (`csv`)", &extra);
        }
        // read_csv checks the samples it read.
        return reference::read_csv(path, sample_period);
    }
    let spec = match (p.kind, &p.values) {
        (Some(ReferenceKind::Chirp), Some(_)) => {
            return Err(Error::InvalidReference(
                "a chirp (`kind = \"chirp\"`) takes no `values`".into(),
            ))
        }
        (Some(ReferenceKind::Samples), None) => {
            return Err(Error::InvalidReference(
                "`kind = \"samples\"` needs its `values`".into(),
            ))
        }
        (_, Some(values)) => {
            if !chirp_fields.is_empty() {
                return refuse("explicit samples (`values`)", &chirp_fields);
            }
            ReferenceSpec::Samples {
                sample_period,
                values: values.clone(),
            }
        }
        (_, None) => ReferenceSpec::Chirp {
            amplitude: p.amplitude.unwrap_or(1.0),
            f0: p.f0.unwrap_or(0.0),
            f1: p.f1.unwrap_or(100.0),
            n: p.n.unwrap_or(2000),
            sample_period,
            sweep_end: p.sweep_end.unwrap_or_default(),
        },
    };
    reference::samples(&spec)?;
    Ok(spec)
}

#[cfg(test)]
mod tests {
    use super::*;
    use ilc_proto::{Limits, StageBounds, SweepEnd};

    fn resolved(text: &str) -> Result<AxisConfig, String> {
        let params: AxisParams = toml::from_str(text).map_err(|e| e.to_string())?;
        resolve(&params).map_err(|e| e.to_string())
    }

    #[test]
    fn an_id_alone_is_the_paper_chirp_under_the_default_preset() {
        let c = resolved("id = \"x\"").unwrap();
        assert_eq!(c.id, "x");
        assert_eq!(c.law, grammar::preset(DEFAULT_PRESET).unwrap());
        assert_eq!(c.reference, ReferenceSpec::paper_chirp(100.0));
        assert_eq!(c.stages, StageBounds::default());
        assert_eq!(c.stop, StopRule::default());
        assert!(c.limits.is_unlimited() && c.guard.is_off());
        assert_eq!((c.detector, c.units, c.input_units), (None, None, None));
        // A law table that says nowhere to start from starts from the default preset too.
        let c = resolved("id = \"x\"\nlaw = { gain = 0.5 }").unwrap();
        let ilc_proto::LawSpec::Inversion(law) = &c.law else {
            panic!("{:?}", c.law)
        };
        assert_eq!(law.name, DEFAULT_PRESET);
        assert_eq!(law.gain.schedule, ilc_proto::Schedule::Constant { c: 0.5 });
    }

    #[test]
    fn every_field_reaches_the_config() {
        let c = resolved(
            "id = \"y\"\nlaw = { preset = \"nliic\", eps = 0.2 }\n\
             reference = { kind = \"chirp\", amplitude = 2.0, f0 = 1.0, f1 = 50.0, n = 64, \
             sample_period = 0.01, sweep_end = \"last-sample\" }\n\
             stages = { e1 = [1, 5] }\nmax_trials = 9\n\
             limits = { u_max = 3.0, boundary = \"periodic\" }\nguard = { abort_rms = 4.0 }\n\
             detector = { ratio = 2.0 }\nunits = \"mm\"\ninput_units = \"V\"",
        )
        .unwrap();
        assert_eq!(c.law, grammar::nliic(0.2));
        assert_eq!(
            c.reference,
            ReferenceSpec::Chirp {
                amplitude: 2.0,
                f0: 1.0,
                f1: 50.0,
                n: 64,
                sample_period: 0.01,
                sweep_end: SweepEnd::LastSample
            }
        );
        assert_eq!((c.stages.e1, c.stages.e2), ((1, 5), (21, 100)));
        assert_eq!(c.stop.max_trials, Some(9));
        assert_eq!(
            c.limits,
            Limits {
                u_max: Some(3.0),
                boundary: Some(ilc_proto::Boundary::Periodic),
                ..Limits::default()
            }
        );
        assert_eq!(c.guard.abort_rms, Some(4.0));
        assert_eq!(c.detector.map(|d| d.ratio), Some(2.0));
        assert_eq!(
            (c.units.as_deref(), c.input_units.as_deref()),
            (Some("mm"), Some("V"))
        );
        let samples = resolved("id = \"z\"\nreference = { values = [0.0, 1.0, 0.5] }").unwrap();
        assert_eq!(
            samples.reference,
            ReferenceSpec::Samples {
                sample_period: 1e-3,
                values: vec![0.0, 1.0, 0.5]
            }
        );
    }

    #[test]
    fn a_csv_reference_is_read_and_takes_only_its_sample_period() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("r.csv"), "t,r\n0,0.5\n0.001,-0.25\n").unwrap();
        let params: AxisParams =
            toml::from_str("id = \"x\"\nreference = { csv = \"r.csv\", sample_period = 0.002 }")
                .unwrap();
        let c = resolve(&params.in_dir(dir.path())).unwrap();
        assert_eq!(
            c.reference,
            ReferenceSpec::Samples {
                sample_period: 0.002,
                values: vec![0.5, -0.25]
            }
        );
        let err = resolved("id = \"x\"\nreference = { csv = \"r.csv\", f1 = 10.0 }").unwrap_err();
        assert!(err.contains("`csv`") && err.contains("`f1`"), "{err}");
    }

    #[test]
    fn what_cannot_be_honoured_is_refused_naming_the_field() {
        for (text, names) in [
            ("law = \"mfiic\"", &["`id` is required"][..]),
            ("id = \"a/b\"", &["id", "a/b"]),
            ("id = \"x\"\nlaw = \"pid\"", &["unknown preset `pid`"]),
            ("id = \"x\"\nlaw = \"nliic\"", &["`eps`"]),
            (
                "id = \"x\"\nreference = { n = 1 }",
                &["reference", "2 samples"],
            ),
            ("id = \"x\"\nreference = { f1 = 1e9 }", &["reference", "f1"]),
            (
                "id = \"x\"\nreference = { kind = \"samples\" }",
                &["`values`"],
            ),
            (
                "id = \"x\"\nreference = { kind = \"chirp\", values = [1.0, 2.0] }",
                &["chirp", "`values`"],
            ),
            (
                "id = \"x\"\nreference = { values = [1.0, 2.0], f1 = 3.0 }",
                &["`f1`"],
            ),
            (
                "id = \"x\"\nlimits = { u_min = 3.0, u_max = 2.0 }",
                &["u_min", "u_max"],
            ),
            (
                "id = \"x\"\nguard = { diverge_factor = 0.5 }",
                &["diverge_factor"],
            ),
            (
                "id = \"x\"\ndetector = { ratio = 0.5 }",
                &["detector", "ratio"],
            ),
            ("id = \"x\"\nunits = \"\"", &["units must be 1 to 16 bytes"]),
            (
                "id = \"x\"\ninput_units = \" V\"",
                &["input_units must be printable"],
            ),
        ] {
            let err = resolved(text).unwrap_err();
            assert!(names.iter().all(|n| err.contains(n)), "{text}: {err}");
        }
    }
}
