//! One axis through every front end: the server's `[[axis]]` table, `ilc-client axis create`
//! flags, the same table as `axis create --file` (with and without flags over it), and, for
//! the parts a study has (law, stages, limits, detector), a repro scenario give equal
//! configurations, and refuse the same bad input alike, naming the field.

use std::path::Path;

use clap::Parser;
use ilc_client::axis::{build_config, read_file, AxisFlags};
use ilc_proto::{AxisConfig, ReferenceSpec};
use ilc_repro::scenario::{law_spec, Scenario};
use ilc_server::ServerConfig;

#[derive(Parser)]
struct AxisCreate {
    #[command(flatten)]
    flags: AxisFlags,
}

/// One axis, every field given, as a table both files take verbatim.
const TABLE: &str = r#"id = "x"
law = { preset = "ag-frf", forgetting = 0.95 }
reference = { f1 = 50.0, n = 500, sample_period = 0.002 }
stages = { e1 = [1, 10], e3 = [101, 500] }
max_trials = 500
limits = { u_min = -2.0, u_max = 2.0, max_slew = 0.2, max_change_rms = 0.5, boundary = "from-rest", u_rest = 0.0 }
guard = { diverge_factor = 3.0, gain_drop = 10.0 }
detector = {}
units = "mm"
input_units = "V"
"#;

/// The same axis as `axis create` flags.
const FLAGS: &[&str] = &[
    "--id",
    "x",
    "--preset",
    "ag-frf",
    "--forgetting",
    "0.95",
    "--chirp-f1",
    "50",
    "--samples",
    "500",
    "--sample-period",
    "0.002",
    "--e1",
    "1:10",
    "--e3",
    "101:500",
    "--max-trials",
    "500",
    "--u-min",
    "-2",
    "--u-max",
    "2",
    "--max-slew",
    "0.2",
    "--max-change-rms",
    "0.5",
    "--boundary",
    "from-rest",
    "--u-rest",
    "0",
    "--diverge-factor",
    "3",
    "--gain-drop",
    "10",
    "--detect-changes",
    "--units",
    "mm",
    "--input-units",
    "V",
];

/// The whole chain of causes, as the binaries print it.
fn chain(e: impl std::error::Error + Send + Sync + 'static) -> String {
    format!("{:#}", anyhow::Error::new(e))
}

fn from_server(table: &str, dir: &Path) -> Result<AxisConfig, String> {
    let path = dir.join("server.toml");
    std::fs::write(&path, format!("state_dir = \"s\"\n[[axis]]\n{table}")).unwrap();
    Ok(ServerConfig::load(&path).map_err(chain)?.axes.remove(0))
}

fn flags(args: &[&str]) -> Result<AxisFlags, String> {
    let argv = std::iter::once("axis-create").chain(args.iter().copied());
    Ok(AxisCreate::try_parse_from(argv)
        .map_err(|e| e.to_string())?
        .flags)
}

fn from_flags(args: &[&str]) -> Result<AxisConfig, String> {
    build_config(&flags(args)?.params()).map_err(chain)
}

/// `axis create --file axis.toml` with `args` over the file.
fn from_file(table: &str, args: &[&str], dir: &Path) -> Result<AxisConfig, String> {
    let path = dir.join("axis.toml");
    std::fs::write(&path, table).unwrap();
    let file = read_file(&path).map_err(chain)?;
    build_config(&flags(args)?.over(file)).map_err(chain)
}

/// A study of the eq. 19 motor whose law, stages, limits and detector are `axis`'s lines.
fn from_scenario(axis: &str) -> Result<Scenario, String> {
    let text = format!(
        "name = \"grammar\"\ntrials = 500\nnoise_std = [0.1]\n{axis}\n\
         [plant]\nkind = \"linear-motor\"\n\
         [reference]\nkind = \"chirp\"\namplitude = 1.0\nf0 = 0.0\nf1 = [50.0]\nn = 500\n\
         sample_period = 0.002\n"
    );
    Scenario::from_toml(&text, Path::new(".")).map_err(chain)
}

/// The scenario lines of `TABLE`'s law, stages, limits and detector.
const SCENARIO_AXIS: &str = r#"laws = [{ preset = "ag-frf", forgetting = 0.95 }]
stages = { e1 = [1, 10], e3 = [101, 500] }
limits = { u_min = -2.0, u_max = 2.0, max_slew = 0.2, max_change_rms = 0.5, boundary = "from-rest", u_rest = 0.0 }
detector = {}"#;

#[test]
fn one_axis_resolves_to_one_config_through_every_front_end() {
    let dir = tempfile::tempdir().unwrap();
    let server = from_server(TABLE, dir.path()).unwrap();
    assert_eq!(from_flags(FLAGS).unwrap(), server);
    assert_eq!(from_file(TABLE, &[], dir.path()).unwrap(), server);
    // A flag over the file wins; the file's other fields stand.
    let wider = TABLE.replace("u_max = 2.0", "u_max = 9.0");
    assert_ne!(from_file(&wider, &[], dir.path()).unwrap(), server);
    assert_eq!(
        from_file(&wider, &["--u-max", "2"], dir.path()).unwrap(),
        server
    );
    // The file's tables, written as headers and in the flags' names, mean the same.
    let headers = "id = \"x\"\nmax_trials = 500\nunits = \"mm\"\ninput_units = \"V\"\n\
                   [law]\npreset = \"ag-frf\"\nforgetting = 0.95\n\
                   [reference]\nchirp_f1 = 50.0\nsamples = 500\nsample_period = 0.002\n\
                   [stages]\ne1 = [1, 10]\ne3 = [101, 500]\n\
                   [limits]\nu_min = -2.0\nu_max = 2.0\nmax_slew = 0.2\nmax_change_rms = 0.5\n\
                   boundary = \"from-rest\"\nu_rest = 0.0\n\
                   [guard]\ndiverge_factor = 3.0\ngain_drop = 10.0\n[detector]\n";
    assert_eq!(from_file(headers, &[], dir.path()).unwrap(), server);

    // What was resolved is what the table says.
    assert_eq!(
        server.reference,
        ReferenceSpec::Chirp {
            amplitude: 1.0,
            f0: 0.0,
            f1: 50.0,
            n: 500,
            sample_period: 0.002,
            sweep_end: Default::default()
        }
    );
    assert_eq!(
        (server.stages.e1, server.stages.e2, server.stages.e3),
        ((1, 10), (21, 100), (101, 500))
    );
    assert_eq!(server.stop.max_trials, Some(500));
    assert_eq!(server.limits.max_change_rms, Some(0.5));
    assert_eq!(server.guard.gain_drop, Some(10.0));
    assert!(server.detector.is_some());

    // A study of the same axis has the same law, stages, limits and detector.
    let study = from_scenario(SCENARIO_AXIS).unwrap();
    assert_eq!(law_spec(&study.laws[0], 0.1, 500).unwrap(), server.law);
    assert_eq!(study.stages, server.stages);
    assert_eq!(study.limits, server.limits);
    assert_eq!(study.detector, server.detector);
}

#[test]
fn a_csv_reference_is_read_from_the_folder_of_the_file_that_names_it() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("r.csv"),
        "t,r\n0,0.5\n0.002,-0.25\n0.004,1\n",
    )
    .unwrap();
    let table = "id = \"x\"\nreference = { csv = \"r.csv\", sample_period = 0.002 }\n";
    let server = from_server(table, dir.path()).unwrap();
    assert_eq!(
        server.reference,
        ReferenceSpec::Samples {
            sample_period: 0.002,
            values: vec![0.5, -0.25, 1.0]
        }
    );
    assert_eq!(from_file(table, &[], dir.path()).unwrap(), server);
    let csv = dir.path().join("r.csv");
    let args = [
        "--id",
        "x",
        "--reference-csv",
        csv.to_str().unwrap(),
        "--sample-period",
        "0.002",
    ];
    assert_eq!(from_flags(&args).unwrap(), server);
}

/// Every front end's refusal of one bad input, each naming all of `names`.
fn refused_alike<T: std::fmt::Debug>(what: &str, results: Vec<Result<T, String>>, names: &[&str]) {
    for (i, result) in results.into_iter().enumerate() {
        let message = result.expect_err(&format!("{what}: front end {i} accepted it"));
        assert!(
            names.iter().all(|n| message.contains(n)),
            "{what}: front end {i}: {message}"
        );
    }
}

#[test]
fn every_front_end_refuses_the_same_bad_input_naming_the_field() {
    let dir = tempfile::tempdir().unwrap();
    // `TABLE` changed, as the server's file and as the axis file.
    let files = |from: &str, to: &str| {
        let table = TABLE.replace(from, to);
        assert_ne!(table, TABLE, "{from} is in the table");
        vec![
            from_server(&table, dir.path()),
            from_file(&table, &[], dir.path()),
        ]
    };
    // `FLAGS` with each `--flag value` pair of `args` in place of the same flag's, or after
    // them (clap takes a flag once).
    let flagged = |args: &[&str]| {
        let mut all = FLAGS.to_vec();
        for pair in args.chunks(2) {
            match all.iter().position(|a| *a == pair[0]) {
                Some(i) => all[i + 1] = pair[1],
                None => all.extend_from_slice(pair),
            }
        }
        from_flags(&all)
    };
    let study = |from: &str, to: &str| {
        let lines = SCENARIO_AXIS.replace(from, to);
        assert_ne!(lines, SCENARIO_AXIS, "{from} is in the study");
        from_scenario(&lines).map(|_| ())
    };

    // A bad limit: an empty amplitude range.
    let mut bad = files("u_min = -2.0", "u_min = 3.0");
    bad.push(flagged(&["--u-min", "3"]));
    refused_alike("u_min above u_max", bad, &["u_min", "u_max"]);
    let bad = vec![study("u_min = -2.0", "u_min = 3.0")];
    refused_alike("a study's u_min above u_max", bad, &["u_min", "u_max"]);

    // An unknown field, at the top and within a table; clap names a flag as it is spelt.
    refused_alike(
        "an unknown field",
        files("units = \"mm\"", "colour = 1"),
        &["colour"],
    );
    refused_alike(
        "an unknown flag",
        vec![flagged(&["--colour", "1"])],
        &["--colour"],
    );
    refused_alike(
        "an unknown limit",
        files("max_slew", "max_slow"),
        &["max_slow"],
    );
    refused_alike(
        "an unknown limit flag",
        vec![flagged(&["--max-slow", "1"])],
        &["--max-slow"],
    );
    let bad = vec![study("max_slew", "max_slow")];
    refused_alike("a study's unknown limit", bad, &["max_slow"]);

    // A bad reference: a chirp of one sample, and a CSV file given a chirp's field too.
    let mut bad = files("n = 500", "n = 1");
    bad.push(flagged(&["--samples", "1"]));
    refused_alike("a one-sample chirp", bad, &["reference", "2 samples"]);
    let mut bad = files("f1 = 50.0, n = 500", "csv = \"r.csv\", f1 = 50.0");
    bad.push(flagged(&["--reference-csv", "r.csv"]));
    refused_alike("a CSV with a chirp's field", bad, &["`csv`", "`f1`"]);

    // A bad law, and a bad detector (which no flag tunes).
    let mut bad = files("forgetting = 0.95", "forgetting = 2.0");
    bad.push(flagged(&["--forgetting", "2"]));
    refused_alike("forgetting above 1", bad, &["forgetting"]);
    // A study resolves its laws per setting, when it runs them.
    let lines = SCENARIO_AXIS.replace("forgetting = 0.95", "forgetting = 2.0");
    let study_law = from_scenario(&lines)
        .unwrap()
        .laws
        .first()
        .map(|law| law_spec(law, 0.1, 500).map_err(chain));
    refused_alike(
        "a study's forgetting above 1",
        study_law.into_iter().collect(),
        &["forgetting"],
    );
    let ratio = ("detector = {}", "detector = { ratio = 0.5 }");
    refused_alike(
        "a detector ratio below 1",
        files(ratio.0, ratio.1),
        &["detector", "ratio"],
    );
    let bad = vec![study(ratio.0, ratio.1)];
    refused_alike("a study's detector ratio", bad, &["detector", "ratio"]);
}

#[test]
fn retention_is_the_servers_own_and_axis_create_refuses_it_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let table = format!("{TABLE}retention = {{ signals_last = 50 }}\n");
    let server = from_server(&table, dir.path()).unwrap();
    assert_eq!(server, from_server(TABLE, dir.path()).unwrap());
    let message = from_file(&table, &[], dir.path()).unwrap_err();
    assert!(
        message.contains("retention") && message.contains("server's file"),
        "{message}"
    );
}
