//! `ilc-client axis create`, `reset`, `hold`, `resume` and `runs`: axis administration.
//!
//! An axis is described by flags, by a TOML file, or both (flags win field by field): the
//! one axis grammar (`ilc_core::axis`), the same table as an `[[axis]]` of the server's file:
//!
//! ```toml
//! id = "x"
//! [law]            # the one law grammar (ilc_core::law::grammar); or law = "nliic"
//! preset = "nliic" # mfiic | nliic | ag-mfiic | ag-frf | ag-lifted
//! eps = 0.2        # NLIIC raised-cosine ε (required by nliic, optional elsewhere)
//! # gain = 0.5     # constant schedule ρ = c      | alpha = 0.7: ρ_i = 1/i^alpha
//! # floor = 0.01   # lower bound of ρ_i           | forgetting = 0.98 (frf family only)
//! # threshold_rel = 1e-9                          | name, family, schedule
//! [reference]      # a chirp (these are the defaults) ...
//! f1 = 100.0       # also chirp_f1, as the flag
//! f0 = 0.0         # also chirp_f0
//! amplitude = 1.0
//! n = 2000         # also samples
//! sample_period = 0.001
//! sweep_end = "trial-end"   # t_end = N·T; "last-sample": (N−1)·T
//! # csv = "r.csv"  # ... or samples from the last column of a CSV file
//! # values = [...] # ... or the samples themselves
//! [stages]         # M-RMS stage bounds, inclusive trial ranges
//! e1 = [1, 20]
//! e2 = [21, 100]
//! e3 = [101, 1000]
//! [stop]           # or max_trials and target_rms at the top level
//! max_trials = 1000
//! # target_rms = 0.02
//! [limits]         # every input the server sends meets these (ilc_core::Envelope)
//! u_min = -2.0
//! u_max = 2.0
//! max_slew = 0.2   # largest |u[k+1] − u[k]|
//! max_change_rms = 0.5  # largest RMS(u_{i+1} − u_i)
//! boundary = "from-rest" # max_slew across trials: "periodic" (u[N−1] → u[0]) or "from-rest"
//! u_rest = 0.0     # from-rest: u_rest → u[0] and u[N−1] → u_rest
//! [guard]          # when the axis holds instead of learning (ilc_core::guard)
//! diverge_factor = 3.0  # E_rms above this × the best so far
//! abort_rms = 5.0
//! gain_drop = 10.0 # ‖y‖/‖u‖ below a tenth of its running estimate (a dead sensor)
//! ```
//!
//! and, at the top level, `units = "mm"` (of r, y and e) and `input_units = "V"` (of u). A
//! server file's `retention` is the server's own; this file refuses it.
//!
//! Resetting throws nothing away (the old trials become an archived run), but it restarts a
//! plant's input from scratch, so at a terminal it wants `--yes`.

use std::path::{Path, PathBuf};

use clap::Args;
use ilc_core::axis::{AxisParams, Overlay, ReferenceParams, StageParams, StopParams};
use ilc_core::law::grammar::{Family, LawParams, ScheduleKind};
use ilc_link::{LimitFlags, Link};
use ilc_proto::{
    AxisConfig, AxisStatus, CreateAxisWithInput, DetectorConfig, Guard, HandoverAxis, HoldAxis,
    Message, ResetAxis, ResumeAxis, RunSummary, Runs, RunsRequest, SweepEnd,
};

use crate::connect;
use crate::format::{rms, table, utc};
use crate::Error;

/// `--preset`'s help, its presets from the grammar itself.
fn preset_help() -> String {
    format!(
        "Law preset: {} [default: {}]",
        ilc_core::law::grammar::PRESETS.join(", "),
        ilc_core::axis::DEFAULT_PRESET
    )
}

/// `--family`'s help, its families from the grammar itself.
fn family_help() -> String {
    format!(
        "Law family for a law that is no preset: {}",
        ilc_core::law::grammar::Family::names()
    )
}

/// The law, in the one law grammar (`ilc_core::law::grammar`): a flag per field, the same
/// names in the `[law]` table of an axis file.
#[derive(Debug, Clone, Default, PartialEq, Args)]
pub struct LawFlags {
    #[arg(long, visible_alias = "law", value_name = "PRESET", help = preset_help())]
    pub preset: Option<String>,
    /// The law's name in status and files [default: the preset]
    #[arg(long = "law-name", value_name = "NAME")]
    pub name: Option<String>,
    #[arg(long, help = family_help())]
    pub family: Option<Family>,
    /// Iteration schedule: constant, harmonic (1/i) or power (1/i^alpha)
    #[arg(long)]
    pub schedule: Option<ScheduleKind>,
    /// Constant iteration gain ρ = c (schedule constant)
    #[arg(long)]
    pub gain: Option<f64>,
    /// Power schedule ρ_i = 1/i^alpha
    #[arg(long)]
    pub alpha: Option<f64>,
    /// Lower bound of the iteration gain
    #[arg(long)]
    pub floor: Option<f64>,
    /// NLIIC raised-cosine ε in |Y(k)| (required by nliic)
    #[arg(long)]
    pub eps: Option<f64>,
    /// ε in units of A·√N; only a study knows A, so the server refuses it
    #[arg(long)]
    pub eps_noise_bins: Option<f64>,
    /// FRF forgetting factor λ in (0, 1] (frf family: ag-frf)
    #[arg(long)]
    pub forgetting: Option<f64>,
    /// Bins with |Y| or |R| at most this times max|R| are not updated
    #[arg(long)]
    pub threshold_rel: Option<f64>,
}

impl From<LawFlags> for LawParams {
    fn from(f: LawFlags) -> Self {
        LawParams {
            preset: f.preset,
            name: f.name,
            family: f.family,
            schedule: f.schedule,
            gain: f.gain,
            alpha: f.alpha,
            floor: f.floor,
            eps: f.eps,
            eps_noise_bins: f.eps_noise_bins,
            forgetting: f.forgetting,
            threshold_rel: f.threshold_rel,
        }
    }
}

/// The reference's flags; a file's `[reference]` may also give explicit `values`.
#[derive(Debug, Clone, Default, PartialEq, Args)]
pub struct ReferenceFlags {
    /// Chirp end frequency in Hz [default: 100]
    #[arg(long, value_name = "HZ")]
    pub chirp_f1: Option<f64>,
    /// Chirp start frequency in Hz [default: 0]
    #[arg(long, value_name = "HZ")]
    pub chirp_f0: Option<f64>,
    /// Chirp amplitude [default: 1]
    #[arg(long)]
    pub amplitude: Option<f64>,
    /// Samples per trial N of the chirp [default: 2000]
    #[arg(long, value_name = "N")]
    pub samples: Option<usize>,
    /// Where the chirp's sweep reaches f1: trial-end (t_end = N·T) or last-sample ((N−1)·T)
    /// [default: trial-end]
    #[arg(long, value_name = "END")]
    pub sweep_end: Option<SweepEnd>,
    /// Sample period T in seconds [default: 0.001]
    #[arg(long, value_name = "SECONDS")]
    pub sample_period: Option<f64>,
    /// Reference samples from the last column of a CSV file (a header row is skipped)
    #[arg(long = "reference-csv", value_name = "FILE")]
    pub csv: Option<PathBuf>,
}

impl From<ReferenceFlags> for ReferenceParams {
    fn from(f: ReferenceFlags) -> Self {
        ReferenceParams {
            kind: None,
            amplitude: f.amplitude,
            f0: f.chirp_f0,
            f1: f.chirp_f1,
            n: f.samples,
            sample_period: f.sample_period,
            sweep_end: f.sweep_end,
            values: None,
            csv: f.csv,
        }
    }
}

#[derive(Debug, Clone, Default, PartialEq, Args)]
pub struct StageFlags {
    /// Trials averaged into E1, FIRST:LAST [default: 1:20]
    #[arg(long, value_name = "FIRST:LAST", value_parser = parse_range)]
    pub e1: Option<(u64, u64)>,
    /// Trials averaged into E2 [default: 21:100]
    #[arg(long, value_name = "FIRST:LAST", value_parser = parse_range)]
    pub e2: Option<(u64, u64)>,
    /// Trials averaged into E3 [default: 101:1000]
    #[arg(long, value_name = "FIRST:LAST", value_parser = parse_range)]
    pub e3: Option<(u64, u64)>,
}

#[derive(Debug, Clone, Default, PartialEq, Args)]
pub struct StopFlags {
    /// Stop learning after this many trials
    #[arg(long, value_name = "K")]
    pub max_trials: Option<u64>,
    /// Stop learning once a trial's E_rms is at or below this
    #[arg(long, value_name = "E")]
    pub target_rms: Option<f64>,
}

/// When the axis holds instead of learning, the `guard` table of an axis file.
#[derive(Debug, Clone, Copy, Default, PartialEq, Args)]
pub struct GuardFlags {
    /// Hold when a trial's E_rms is above this factor times the best so far (above 1)
    #[arg(long, value_name = "F")]
    pub diverge_factor: Option<f64>,
    /// Hold when a trial's E_rms is above this
    #[arg(long, value_name = "E")]
    pub abort_rms: Option<f64>,
    /// Hold when a trial's plant gain ‖y‖/‖u‖ drops below 1/this of its running estimate (a
    /// dead sensor; above 1)
    #[arg(long, value_name = "F")]
    pub gain_drop: Option<f64>,
}

impl From<GuardFlags> for Guard {
    fn from(f: GuardFlags) -> Guard {
        Guard {
            diverge_factor: f.diverge_factor,
            abort_rms: f.abort_rms,
            gain_drop: f.gain_drop,
        }
    }
}

/// Everything `axis create` can be told on the command line: a flag per field of the axis
/// grammar.
#[derive(Debug, Clone, Default, PartialEq, Args)]
pub struct AxisFlags {
    /// Axis id: 1–64 ASCII letters, digits, '-' or '_'
    #[arg(long)]
    pub id: Option<String>,
    #[command(flatten)]
    pub law: LawFlags,
    #[command(flatten)]
    pub reference: ReferenceFlags,
    #[command(flatten)]
    pub stages: StageFlags,
    #[command(flatten)]
    pub stop: StopFlags,
    #[command(flatten)]
    pub limits: LimitFlags,
    #[command(flatten)]
    pub guard: GuardFlags,
    /// Detect plant changes from E_rms and restart the law on each, by the default rule (an
    /// axis file's `detector` table tunes it)
    #[arg(long)]
    pub detect_changes: bool,
    /// What r, y and e are measured in (`mm`, `µm`), shown beside them by status and plot
    #[arg(long, value_name = "UNIT")]
    pub units: Option<String>,
    /// What u is measured in (`V`, `A`)
    #[arg(long, value_name = "UNIT")]
    pub input_units: Option<String>,
}

impl AxisFlags {
    /// The axis the flags alone describe.
    pub fn params(&self) -> AxisParams {
        self.over(AxisParams::default())
    }

    /// `file` with every flag given put over it. `--detect-changes` only turns detection on:
    /// a file's tuned `detector` table stands.
    pub fn over(&self, file: AxisParams) -> AxisParams {
        let f = self.clone();
        let flags = AxisParams {
            id: f.id,
            law: f.law.into(),
            reference: f.reference.into(),
            stages: StageParams {
                e1: f.stages.e1,
                e2: f.stages.e2,
                e3: f.stages.e3,
            },
            stop: StopParams {
                max_trials: f.stop.max_trials,
                target_rms: f.stop.target_rms,
            },
            limits: f.limits.into(),
            guard: f.guard.into(),
            detector: None,
            units: f.units,
            input_units: f.input_units,
        };
        let mut params = file.overridden_by(flags);
        if f.detect_changes {
            params.detector.get_or_insert_with(DetectorConfig::default);
        }
        params
    }
}

fn parse_range(s: &str) -> Result<(u64, u64), String> {
    let (a, b) = s
        .split_once(':')
        .ok_or_else(|| format!("`{s}` is not FIRST:LAST"))?;
    let n = |v: &str| {
        v.trim()
            .parse::<u64>()
            .map_err(|_| format!("`{v}` is not a trial number"))
    };
    Ok((n(a)?, n(b)?))
}

/// Reads an axis TOML file; a relative `csv` path in it is taken relative to the file.
pub fn read_file(path: &Path) -> Result<AxisParams, Error> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::file(path, e))?;
    parse_file(&text, path.parent().unwrap_or(Path::new("."))).map_err(|e| Error::file(path, e))
}

/// The text of an axis file; a relative `csv` path in it is taken relative to `dir`.
pub fn parse_file(text: &str, dir: &Path) -> Result<AxisParams, Error> {
    let params: AxisParams = toml::from_str(text).map_err(|e| {
        // The one field of a server's [[axis]] table that no CreateAxis carries.
        let retention = text
            .parse::<toml::Table>()
            .is_ok_and(|t| t.contains_key("retention"));
        Error::Input(if retention {
            "retention: an axis's signal retention is set in the server's file (its [[axis]] \
             table), not by axis create"
                .into()
        } else {
            e.to_string()
        })
    })?;
    Ok(params.in_dir(dir))
}

/// The configuration to send, checked as the server checks it (`ilc_core::axis::resolve`).
pub fn build_config(params: &AxisParams) -> Result<AxisConfig, Error> {
    if params.id.is_none() {
        return Err(Error::Input(
            "an axis id is required (--id or `id` in the file)".into(),
        ));
    }
    Ok(ilc_core::axis::resolve(params)?)
}

/// The input of an axis's first trial from a CSV file (`export`'s `k,t_s,u`, or one value a
/// row: the last column is read), refused here unless it has one finite sample per reference
/// sample. The server projects it onto the limits.
pub fn read_initial_input(path: &Path, config: &AxisConfig) -> Result<Vec<f64>, Error> {
    let u = ilc_core::reference::read_last_column(path)?;
    let n = config.reference.len();
    if u.len() != n {
        return Err(Error::Input(format!(
            "--initial-input {}: {} samples, but the axis's reference has {n}",
            path.display(),
            u.len()
        )));
    }
    Ok(u)
}

/// Creates an axis on the server named `server`, or without one on the server whose name
/// sorts first (a server that already serves the axis refuses it either way); its first
/// trial is driven with `initial_input` when given, else with the reference.
pub async fn create(
    link: &Link,
    config: AxisConfig,
    initial_input: Option<Vec<f64>>,
    server: Option<&str>,
) -> Result<AxisStatus, Error> {
    let key = match server {
        Some(name) => {
            ilc_proto::validate_server_name(name).map_err(|e| Error::Input(e.to_string()))?;
            connect::require_named_server(link, name).await?;
            link.keys().admin_for(name)
        }
        None => link.keys().admin(),
    };
    let request = match initial_input {
        Some(initial_input) => Message::from(CreateAxisWithInput {
            config,
            initial_input,
        }),
        None => Message::CreateAxis(config),
    };
    connect::request(link, &key, request).await
}

fn check_id(axis: &str) -> Result<(), Error> {
    ilc_proto::validate_axis_id(axis).map_err(|e| Error::Input(e.to_string()))
}

pub async fn reset(link: &Link, axis: &str) -> Result<AxisStatus, Error> {
    check_id(axis)?;
    let request = ResetAxis {
        axis: axis.to_string(),
    };
    connect::request(link, &link.keys().admin(), request.into()).await
}

/// Whether a reset may go ahead: always from a script, only with `--yes` at a terminal.
/// `run` is the axis's run now, the one the reset would archive.
pub fn confirm_reset(axis: &str, run: u64, yes: bool, is_terminal: bool) -> Result<(), Error> {
    if yes || !is_terminal {
        return Ok(());
    }
    Err(Error::Input(format!(
        "resetting axis {axis} starts it again from trial 1; its trials so far will be \
         archived as run {run}. Pass --yes to reset"
    )))
}

pub async fn hold(link: &Link, axis: &str) -> Result<AxisStatus, Error> {
    check_id(axis)?;
    let request = HoldAxis {
        axis: axis.to_string(),
    };
    connect::request(link, &link.keys().admin(), request.into()).await
}

pub async fn resume(link: &Link, axis: &str) -> Result<AxisStatus, Error> {
    check_id(axis)?;
    let request = ResumeAxis {
        axis: axis.to_string(),
    };
    connect::request(link, &link.keys().admin(), request.into()).await
}

/// Hands `axis` over to server `to`; the reply is `to`'s status of the axis.
pub async fn handover(link: &Link, axis: &str, to: &str) -> Result<AxisStatus, Error> {
    check_id(axis)?;
    ilc_proto::validate_server_name(to).map_err(|e| Error::Input(e.to_string()))?;
    let request = HandoverAxis {
        axis: axis.to_string(),
        to: to.to_string(),
    };
    connect::request(link, &link.keys().admin(), request.into()).await
}

/// `axis x handed over to shard-b: next trial 61`, then why it stopped (or is out of
/// service) there, if it has.
pub fn handed_over_line(status: &AxisStatus) -> String {
    let mut line = format!(
        "axis {} handed over to {}: next trial {}",
        status.id,
        status.server,
        status.iteration + 1
    );
    if let Some(why) = &status.stopped {
        line.push_str(&format!("; {why}"));
    }
    line
}

/// The axis's archived runs in order, then the run in progress.
pub async fn runs(link: &Link, axis: &str) -> Result<Vec<RunSummary>, Error> {
    check_id(axis)?;
    let request = RunsRequest {
        axis: axis.to_string(),
    };
    let runs: Runs = connect::request(link, &link.keys().history(axis), request.into()).await?;
    Ok(runs.runs)
}

/// `axis x created: law ag-mfiic, 2000 samples, iteration 1`, and how the limits changed
/// its first input, if they did.
pub fn created_line(status: &AxisStatus) -> String {
    let mut line = format!(
        "axis {} created: law {}, {} samples, iteration {}",
        status.id, status.law, status.n, status.iteration
    );
    if status.clamps.inputs > 0 {
        line.push_str(&format!(
            "; the limits moved {} samples of its first input, by up to {}",
            status.clamps.samples,
            crate::format::with_units(
                format!("{:.3e}", status.clamps.max_shift),
                status.input_units.as_deref()
            )
        ));
    }
    line
}

/// `axis x reset: the old trials are run 1, now in run 2`, from the status the reset replied.
pub fn reset_line(status: &AxisStatus) -> String {
    format!(
        "axis {} reset: the old trials are run {}, now in run {}",
        status.id,
        status.run.saturating_sub(1),
        status.run
    )
}

/// `axis x held: held by hand at trial 17`
pub fn held_line(status: &AxisStatus) -> String {
    match &status.held {
        Some(hold) => format!("axis {} held: {hold}", status.id),
        // The server replies to a hold with a held status; say what it said regardless.
        None => format!("axis {} is not held", status.id),
    }
}

/// `axis x resumed at trial 18`: the next trial is the first learned from again.
pub fn resumed_line(status: &AxisStatus) -> String {
    format!(
        "axis {} resumed at trial {}",
        status.id,
        status.iteration + 1
    )
}

/// One row per run: run, law, trials, best and last E_rms, when it was archived.
pub fn render_runs(runs: &[RunSummary]) -> String {
    if runs.is_empty() {
        return "no runs\n".to_string();
    }
    let rows: Vec<Vec<String>> = runs
        .iter()
        .map(|r| {
            vec![
                r.run.to_string(),
                r.law.clone(),
                r.trials.to_string(),
                rms(r.best_e_rms),
                rms(r.last_e_rms),
                r.archived_unix_ms
                    .map_or_else(|| "in progress".to_string(), utc),
            ]
        })
        .collect();
    table(
        &[
            "RUN",
            "LAW",
            "TRIALS",
            "BEST_E_RMS",
            "LAST_E_RMS",
            "ARCHIVED",
        ],
        &rows,
    )
}

pub fn render_runs_json(runs: &[RunSummary]) -> String {
    let mut text = serde_json::to_string_pretty(runs).expect("runs serialise to JSON");
    text.push('\n');
    text
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;
    use ilc_core::law::grammar;
    use ilc_proto::{LawSpec, Limits, ReferenceSpec, StageBounds, StopRule};

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        flags: AxisFlags,
    }

    fn flags(args: &[&str]) -> AxisFlags {
        let mut all = vec!["axis-create"];
        all.extend_from_slice(args);
        Cli::try_parse_from(all).unwrap().flags
    }

    fn params(args: &[&str]) -> AxisParams {
        flags(args).params()
    }

    #[test]
    fn flags_alone_give_the_paper_defaults_around_the_preset() {
        let config = build_config(&params(&["--id", "x"])).unwrap();
        assert_eq!(config.id, "x");
        assert_eq!(config.law, grammar::preset("ag-mfiic").unwrap());
        assert_eq!(config.reference, ReferenceSpec::paper_chirp(100.0));
        assert_eq!(config.stages, StageBounds::default());
        assert_eq!(config.stop, StopRule::default());

        let config = build_config(&params(&[
            "--id",
            "y",
            "--law",
            "nliic",
            "--eps",
            "0.2",
            "--chirp-f1",
            "1000",
            "--e1",
            "1:5",
            "--max-trials",
            "50",
            "--target-rms",
            "0.02",
        ]))
        .unwrap();
        assert_eq!(config.law, grammar::nliic(0.2));
        assert_eq!(config.reference, ReferenceSpec::paper_chirp(1000.0));
        assert_eq!(config.stages.e1, (1, 5));
        assert_eq!(config.stages.e2, (21, 100));
        assert_eq!(config.stop.max_trials, Some(50));
        assert_eq!(config.stop.target_rms, Some(0.02));
    }

    #[test]
    fn a_file_with_flags_over_it() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("r.csv"), "t,r\n0,0.5\n0.001,-0.25\n").unwrap();
        let path = dir.path().join("axis.toml");
        std::fs::write(
            &path,
            "id = \"file-axis\"\n[law]\npreset = \"ag-frf\"\nforgetting = 0.9\n\
             [reference]\ncsv = \"r.csv\"\nsample_period = 0.002\n[stages]\ne3 = [101, 500]\n\
             [stop]\nmax_trials = 500\n",
        )
        .unwrap();
        let file = read_file(&path).unwrap();
        let config = build_config(&flags(&["--max-trials", "7"]).over(file)).unwrap();
        assert_eq!(config.id, "file-axis");
        let LawSpec::Frf(law) = &config.law else {
            panic!("an frf law")
        };
        assert_eq!((law.name.as_str(), law.forgetting), ("ag-frf", 0.9));
        assert_eq!(
            config.reference,
            ReferenceSpec::Samples {
                sample_period: 0.002,
                values: vec![0.5, -0.25]
            }
        );
        assert_eq!(config.stages.e3, (101, 500));
        assert_eq!(config.stop.max_trials, Some(7));
    }

    #[test]
    fn bad_input_is_refused_before_sending() {
        let err = |args: &[&str]| build_config(&params(args)).unwrap_err().to_string();
        assert!(err(&[]).contains("axis id is required"));
        assert!(err(&["--id", "a/b"]).contains("invalid axis id"));
        assert!(err(&["--id", "x", "--law", "pid"]).contains("unknown preset `pid`"));
        assert!(err(&["--id", "x", "--law", "nliic"]).contains("`eps`"));
        assert!(err(&["--id", "x", "--gain", "0.5", "--alpha", "0.7"]).contains("exclude"));
        assert!(err(&["--id", "x", "--forgetting", "0.9"]).contains("frf family"));
        assert!(err(&["--id", "x", "--eps-noise-bins", "3"]).contains("noise level"));
        let dir = tempfile::tempdir().unwrap();
        let bad = dir.path().join("bad.toml");
        std::fs::write(&bad, "id = \"x\"\ncolour = \"red\"\n").unwrap();
        let msg = read_file(&bad).unwrap_err().to_string();
        assert!(msg.contains("bad.toml") && msg.contains("colour"), "{msg}");
        let csv = dir.path().join("nan.csv");
        std::fs::write(&csv, "r\n1\nNaN\n").unwrap();
        let msg = ilc_core::reference::read_csv(&csv, 1e-3)
            .unwrap_err()
            .to_string();
        assert!(msg.contains("row 3"), "{msg}");
    }

    #[test]
    fn limits_and_guard_from_flags_and_file_flags_winning() {
        let config = build_config(&params(&["--id", "x"])).unwrap();
        assert!(config.limits.is_unlimited() && config.guard.is_off());

        let config = build_config(&params(&[
            "--id",
            "x",
            "--u-min",
            "-2",
            "--u-max",
            "2.0",
            "--max-slew",
            "0.2",
            "--max-change-rms",
            "0.5",
            "--diverge-factor",
            "3",
            "--abort-rms",
            "5",
        ]))
        .unwrap();
        assert_eq!(
            config.limits,
            Limits {
                u_min: Some(-2.0),
                u_max: Some(2.0),
                max_slew: Some(0.2),
                max_change_rms: Some(0.5),
                boundary: None,
                u_rest: None,
            }
        );
        assert_eq!(
            config.guard,
            Guard {
                diverge_factor: Some(3.0),
                abort_rms: Some(5.0),
                gain_drop: None,
            }
        );

        // The server's TOML spelling, inline tables or not, with a flag over one field.
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("axis.toml");
        std::fs::write(
            &path,
            "id = \"x\"\nlimits = { u_min = -1.0, u_max = 1.0, max_slew = 0.1 }\n\
             [guard]\ndiverge_factor = 4.0\n",
        )
        .unwrap();
        let file = read_file(&path).unwrap();
        let config = build_config(&flags(&["--u-max", "1.5"]).over(file)).unwrap();
        assert_eq!(
            config.limits,
            Limits {
                u_min: Some(-1.0),
                u_max: Some(1.5),
                max_slew: Some(0.1),
                max_change_rms: None,
                boundary: None,
                u_rest: None,
            }
        );
        assert_eq!(config.guard.diverge_factor, Some(4.0));
        assert_eq!(config.guard.abort_rms, None);
    }

    #[test]
    fn bad_limits_and_guards_are_refused_naming_the_setting() {
        let err = |args: &[&str]| {
            let mut all = vec!["--id", "x"];
            all.extend_from_slice(args);
            build_config(&params(&all)).unwrap_err().to_string()
        };
        let msg = err(&["--u-min", "3", "--u-max", "2"]);
        assert!(msg.contains("u_min") && msg.contains("u_max"), "{msg}");
        assert!(err(&["--max-slew", "0"]).contains("max_slew"));
        assert!(err(&["--max-change-rms=-1"]).contains("max_change_rms"));
        assert!(err(&["--u-max", "inf"]).contains("u_max"));
        assert!(err(&["--diverge-factor", "0.5"]).contains("diverge_factor"));
        assert!(err(&["--abort-rms", "0"]).contains("abort_rms"));
        let dir = tempfile::tempdir().unwrap();
        let bad = dir.path().join("bad.toml");
        std::fs::write(&bad, "id = \"x\"\n[limits]\nu_maks = 1.0\n").unwrap();
        let msg = read_file(&bad).unwrap_err().to_string();
        assert!(msg.contains("u_maks"), "{msg}");
    }

    #[test]
    fn a_reset_at_a_terminal_wants_yes() {
        let msg = confirm_reset("x", 2, false, true).unwrap_err().to_string();
        assert!(
            msg.contains("axis x") && msg.contains("archived as run 2") && msg.contains("--yes"),
            "{msg}"
        );
        assert!(confirm_reset("x", 2, true, true).is_ok());
        assert!(confirm_reset("x", 2, false, false).is_ok());
    }

    #[test]
    fn one_line_reports() {
        let mut status = crate::status::tests::status("x");
        assert_eq!(
            created_line(&status),
            "axis x created: law ag-mfiic, 2000 samples, iteration 31"
        );
        assert_eq!(resumed_line(&status), "axis x resumed at trial 32");
        assert_eq!(held_line(&status), "axis x is not held");
        status.held = Some(ilc_proto::Hold {
            reason: ilc_proto::HoldReason::Manual,
            trial: 31,
            rollback_to: None,
            unix_ms: 0,
        });
        assert_eq!(held_line(&status), "axis x held: held by hand at trial 31");
        status.run = 2;
        assert_eq!(
            reset_line(&status),
            "axis x reset: the old trials are run 1, now in run 2"
        );
    }

    #[test]
    fn runs_table_ends_with_the_run_in_progress() {
        let run = |run, archived| RunSummary {
            run,
            law: "ag-mfiic".into(),
            trials: 30 * run,
            best_e_rms: Some(0.0199),
            last_e_rms: (run == 1).then_some(0.0201),
            archived_unix_ms: archived,
        };
        let runs = [run(1, Some(1_700_000_000_000)), run(2, None)];
        assert_eq!(
            render_runs(&runs),
            "RUN  LAW       TRIALS  BEST_E_RMS  LAST_E_RMS  ARCHIVED\n\
             1    ag-mfiic  30      1.990e-2    2.010e-2    2023-11-14T22:13:20Z\n\
             2    ag-mfiic  60      1.990e-2    -           in progress\n"
        );
        assert_eq!(render_runs(&[]), "no runs\n");
        let back: serde_json::Value = serde_json::from_str(&render_runs_json(&runs)).unwrap();
        assert_eq!(back[0]["archived_unix_ms"], 1_700_000_000_000u64);
        assert!(back[1]["archived_unix_ms"].is_null());
    }
}
