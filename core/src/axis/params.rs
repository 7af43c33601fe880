//! The fields of an axis as every front end writes them; see [`super`] for the grammar.

use std::fmt;
use std::path::{Path, PathBuf};

use ilc_proto::{DetectorConfig, Guard, Limits, StageBounds, SweepEnd};
use serde::de::{self, MapAccess, Visitor};
use serde::{Deserialize, Deserializer};

use crate::law::grammar::LawParams;

/// An axis as every front end writes it. Everything is optional here: [`super::resolve`]
/// supplies the defaults and refuses what is missing.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(try_from = "Written")]
pub struct AxisParams {
    pub id: Option<String>,
    pub law: LawParams,
    pub reference: ReferenceParams,
    pub stages: StageParams,
    pub stop: StopParams,
    pub limits: Limits,
    pub guard: Guard,
    pub detector: Option<DetectorConfig>,
    pub units: Option<String>,
    pub input_units: Option<String>,
}

impl AxisParams {
    /// These parameters with a relative `reference.csv` taken from `dir`, the folder of the
    /// file that names it.
    pub fn in_dir(mut self, dir: &Path) -> Self {
        self.reference = self.reference.in_dir(dir);
        self
    }
}

impl ReferenceParams {
    /// This reference with a relative `csv` taken from `dir`, the folder of the file that
    /// names it.
    pub fn in_dir(mut self, dir: &Path) -> Self {
        if let Some(csv) = self.csv.as_mut() {
            if csv.is_relative() {
                *csv = dir.join(&*csv);
            }
        }
        self
    }
}

/// The table as written: `max_trials` and `target_rms` may stand at the top level, as the
/// server's files have always had them, or in `stop`.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Written {
    id: Option<String>,
    #[serde(default, deserialize_with = "preset_or_table")]
    law: LawParams,
    #[serde(default)]
    reference: ReferenceParams,
    #[serde(default)]
    stages: StageParams,
    #[serde(default)]
    stop: StopParams,
    max_trials: Option<u64>,
    target_rms: Option<f64>,
    #[serde(default)]
    limits: Limits,
    #[serde(default)]
    guard: Guard,
    detector: Option<DetectorConfig>,
    units: Option<String>,
    input_units: Option<String>,
}

impl TryFrom<Written> for AxisParams {
    type Error = String;

    fn try_from(w: Written) -> Result<Self, String> {
        for (name, top, within) in [
            (
                "max_trials",
                w.max_trials.is_some(),
                w.stop.max_trials.is_some(),
            ),
            (
                "target_rms",
                w.target_rms.is_some(),
                w.stop.target_rms.is_some(),
            ),
        ] {
            if top && within {
                return Err(format!(
                    "`{name}` is given both at the top level and in `stop`; give it once"
                ));
            }
        }
        Ok(AxisParams {
            id: w.id,
            law: w.law,
            reference: w.reference,
            stages: w.stages,
            stop: StopParams {
                max_trials: w.max_trials.or(w.stop.max_trials),
                target_rms: w.target_rms.or(w.stop.target_rms),
            },
            limits: w.limits,
            guard: w.guard,
            detector: w.detector,
            units: w.units,
            input_units: w.input_units,
        })
    }
}

/// `law = "nliic"` (a preset with nothing overridden) or `law = { … }`, a table of the law
/// grammar, whose own errors (an unknown field) come through as they are.
fn preset_or_table<'de, D: Deserializer<'de>>(d: D) -> Result<LawParams, D::Error> {
    struct PresetOrTable;
    impl<'de> Visitor<'de> for PresetOrTable {
        type Value = LawParams;
        fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
            f.write_str("a preset name or a law table")
        }
        fn visit_str<E: de::Error>(self, preset: &str) -> Result<LawParams, E> {
            Ok(LawParams::preset(preset))
        }
        fn visit_map<A: MapAccess<'de>>(self, map: A) -> Result<LawParams, A::Error> {
            LawParams::deserialize(de::value::MapAccessDeserializer::new(map))
        }
    }
    d.deserialize_any(PresetOrTable)
}

/// What the reference is, where the fields alone would not say.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ReferenceKind {
    Chirp,
    Samples,
}

/// A reference: a chirp, explicit samples or a CSV file (see [`super`]).
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReferenceParams {
    pub kind: Option<ReferenceKind>,
    pub amplitude: Option<f64>,
    #[serde(alias = "chirp_f0")]
    pub f0: Option<f64>,
    #[serde(alias = "chirp_f1")]
    pub f1: Option<f64>,
    #[serde(alias = "samples")]
    pub n: Option<usize>,
    pub sample_period: Option<f64>,
    pub sweep_end: Option<SweepEnd>,
    pub values: Option<Vec<f64>>,
    pub csv: Option<PathBuf>,
}

/// The M-RMS stages, each optional.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StageParams {
    #[serde(default, deserialize_with = "first_last")]
    pub e1: Option<(u64, u64)>,
    #[serde(default, deserialize_with = "first_last")]
    pub e2: Option<(u64, u64)>,
    #[serde(default, deserialize_with = "first_last")]
    pub e3: Option<(u64, u64)>,
}

/// A stage's `[first, last]`, exactly two trials: toml reads a longer array into a pair
/// silently from a file's text but refuses it from a table, and the two readings of one file
/// must agree.
fn first_last<'de, D: Deserializer<'de>>(d: D) -> Result<Option<(u64, u64)>, D::Error> {
    let trials = Vec::<u64>::deserialize(d)?;
    match trials[..] {
        [first, last] => Ok(Some((first, last))),
        _ => Err(de::Error::invalid_length(trials.len(), &"[first, last]")),
    }
}

impl StageParams {
    /// The stages given, the paper's elsewhere.
    pub fn bounds(&self) -> StageBounds {
        let paper = StageBounds::default();
        StageBounds {
            e1: self.e1.unwrap_or(paper.e1),
            e2: self.e2.unwrap_or(paper.e2),
            e3: self.e3.unwrap_or(paper.e3),
        }
    }
}

/// When the axis stops learning.
#[derive(Debug, Clone, Copy, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StopParams {
    pub max_trials: Option<u64>,
    pub target_rms: Option<f64>,
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<AxisParams, String> {
        toml::from_str(text).map_err(|e| e.to_string())
    }

    #[test]
    fn a_stage_is_exactly_two_trials_from_text_and_from_a_table() {
        let text = "[stages]\ne3 = [101, 100, 0]";
        let err = parse(text).unwrap_err();
        assert!(err.contains("[first, last]"), "{err}");
        let table: toml::Table = text.parse().unwrap();
        let from_table = toml::Value::Table(table).try_into::<AxisParams>();
        assert!(from_table.is_err());
        assert_eq!(
            parse("stages = { e1 = [1, 5] }").unwrap().stages.e1,
            Some((1, 5))
        );
    }

    #[test]
    fn a_law_is_a_preset_name_or_a_table_of_the_law_grammar() {
        assert_eq!(
            parse("law = \"nliic\"").unwrap().law,
            LawParams::preset("nliic")
        );
        let table = parse("[law]\npreset = \"nliic\"\neps = 0.2").unwrap().law;
        assert_eq!(
            (table.preset.as_deref(), table.eps),
            (Some("nliic"), Some(0.2))
        );
        let err = parse("law = { preset = \"mfiic\", c = 2 }").unwrap_err();
        assert!(err.contains("`c`"), "{err}");
        let err = parse("law = 3").unwrap_err();
        assert!(err.contains("a preset name or a law table"), "{err}");
    }

    #[test]
    fn the_stop_rule_stands_at_the_top_or_in_stop_but_not_in_both() {
        let top = parse("max_trials = 50\ntarget_rms = 0.1").unwrap().stop;
        let within = parse("stop = { max_trials = 50, target_rms = 0.1 }")
            .unwrap()
            .stop;
        assert_eq!(top, within);
        assert_eq!(top.max_trials, Some(50));
        let err = parse("max_trials = 50\n[stop]\nmax_trials = 60").unwrap_err();
        assert!(err.contains("max_trials") && err.contains("once"), "{err}");
    }

    #[test]
    fn the_chirp_takes_the_flags_names_too_but_not_twice() {
        let flags = parse("[reference]\nchirp_f1 = 10.0\nchirp_f0 = 1.0\nsamples = 64").unwrap();
        let wire = parse("reference = { f1 = 10.0, f0 = 1.0, n = 64 }").unwrap();
        assert_eq!(flags.reference, wire.reference);
        let err = parse("reference = { f1 = 10.0, chirp_f1 = 20.0 }").unwrap_err();
        assert!(err.contains("f1"), "{err}");
    }

    #[test]
    fn unknown_fields_are_refused_by_name_at_every_level() {
        for (text, name) in [
            ("colour = 1", "colour"),
            ("reference = { f2 = 1.0 }", "f2"),
            ("stages = { e4 = [1, 2] }", "e4"),
            ("stop = { max_trails = 1 }", "max_trails"),
            ("limits = { u_maks = 1.0 }", "u_maks"),
            ("guard = { abort = 1.0 }", "abort"),
            ("detector = { ratoi = 2.0 }", "ratoi"),
        ] {
            let err = parse(text).unwrap_err();
            assert!(err.contains(name), "{text}: {err}");
        }
    }

    #[test]
    fn a_relative_csv_is_taken_from_the_files_folder() {
        let p = parse("reference = { csv = \"r.csv\" }").unwrap();
        let dir = Path::new("/etc/ilc");
        assert_eq!(
            p.clone().in_dir(dir).reference.csv.as_deref(),
            Some(Path::new("/etc/ilc/r.csv"))
        );
        let absolute = parse("reference = { csv = \"/srv/r.csv\" }").unwrap();
        assert_eq!(
            absolute.in_dir(dir).reference.csv.as_deref(),
            Some(Path::new("/srv/r.csv"))
        );
        assert_eq!(StageParams::default().bounds(), StageBounds::default());
    }
}
