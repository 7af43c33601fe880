//! `ilc-plant-sim`: runs simulated plants, or bridges a real drive, against the ILC server.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;
use std::time::Duration;

use anyhow::Context;
use clap::{Args, Parser, Subcommand};
use ilc_core::plant::{OutputNoise, PlantSpec, TrialMode};
use ilc_core::Envelope;
use ilc_link::{LimitFlags, Link, LinkArgs, LinkConfig};
use ilc_plant_sim::dry_run::read_previous;
use ilc_plant_sim::{
    fetch_definition, fetch_input, run_axis, Backoff, Drive, DryRun, ExecDrive, GuardedDrive,
    LoopOptions, Protocol, ReferenceFile, SimDrive, StateFile, TaskPlan,
};
use ilc_proto::Limits;
use tokio::task::JoinSet;

/// Where plants connect when no endpoint is given: a server on this machine.
const DEFAULT_ENDPOINT: &str = "tcp/127.0.0.1:7447";

#[derive(Parser)]
#[command(name = "ilc-plant-sim", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Simulate G(z) for one or more axes (eq. 19 of the paper unless --plant-file says otherwise)
    Sim(SimArgs),
    /// Bridge one axis to an external drive program over a line protocol (see README.md)
    Bridge(BridgeArgs),
}

#[derive(Args)]
struct SimArgs {
    /// Axis to drive; repeat for several axes in this process
    #[arg(long, required = true, value_name = "ID")]
    axis: Vec<String>,
    /// Standard deviation A of the white output noise
    #[arg(long, default_value_t = 0.0, value_name = "A")]
    noise: f64,
    /// Noise seed; the i-th --axis (from 0) uses seed + i
    #[arg(long, default_value_t = 0, value_name = "S")]
    seed: u64,
    /// periodic (steady state, Y = G·U per bin) or transient (every trial from rest);
    /// not `--mode`, which is the Zenoh session mode
    #[arg(long, default_value = "periodic", value_name = "MODE")]
    trial_mode: TrialMode,
    /// TOML plant description, e.g. `kind = "polynomials"`, `num = [...]`, `den = [...]`
    #[arg(long, value_name = "FILE")]
    plant_file: Option<PathBuf>,
    // The drive's own limits, named as in the axis grammar's `limits`: an input outside them
    // is not driven, the axis stops and the process exits non-zero.
    #[command(flatten)]
    limits: LimitFlags,
    #[command(flatten)]
    tasks: TaskArgs,
    #[command(flatten)]
    run: RunArgs,
}

/// The tasks a simulated plant runs on each of its axes.
#[derive(Args)]
struct TaskArgs {
    /// Run this task of the axis (`ilc-client axis task list`), named in every request and
    /// report; several, separated by commas, in turn with --switch-every (also spelt --tasks)
    /// [default: the task the axis is on]
    #[arg(long, alias = "tasks", value_delimiter = ',', value_name = "NAME")]
    task: Vec<String>,
    /// With two or more tasks: run K trials of each before switching to the next, from the
    /// first, round and round
    #[arg(long, value_name = "K")]
    switch_every: Option<u64>,
}

#[derive(Args)]
struct BridgeArgs {
    /// Axis to drive
    #[arg(long, value_name = "ID")]
    axis: String,
    /// Drive program, run once with `sh -c CMD`; not started with --dry-run
    #[arg(long, value_name = "CMD", required_unless_present = "dry_run")]
    exec: Option<String>,
    /// Line protocol the drive program speaks: 2 (a header line before each trial, metadata
    /// after y) or 1 (one line of numbers each way)
    #[arg(long, value_name = "VERSION", default_value = "2")]
    protocol: LineProtocol,
    /// Protocol 2: write the axis's reference here (as <axis>.reference.csv, kept); default:
    /// a new directory under the system's temporary directory, removed at exit
    #[arg(long, value_name = "DIR", conflicts_with = "dry_run")]
    reference_dir: Option<PathBuf>,
    /// Run this task of the axis, named in every request, report and protocol-2 header
    /// (`task=NAME`); default: the task the axis is on. Not with --dry-run: asking for a
    /// task's input switches the axis to it
    #[arg(long, value_name = "NAME", conflicts_with = "dry_run")]
    task: Option<String>,
    /// Fail the axis when the program takes longer than this to answer a trial; default: wait
    #[arg(long, value_name = "MS")]
    trial_timeout_ms: Option<u64>,
    /// Fetch the next input, check it against the limits and print its statistics; drive
    /// nothing, report nothing, exit non-zero if it is outside the limits
    #[arg(long)]
    dry_run: bool,
    /// With --dry-run: the input driven before, for --max-change-rms: `ilc-client export`'s
    /// CSV, or one sample per line
    #[arg(long, value_name = "FILE", requires = "dry_run")]
    previous: Option<PathBuf>,
    // The bridge's own limits are required (issue 17): a real drive gets nothing unchecked.
    /// Drive whatever the server sends, with no limits of the bridge's own (for a drive that
    /// enforces its own); without it --u-min, --u-max and --max-slew are required
    #[arg(long, conflicts_with_all = ["u_min", "u_max", "max_slew", "max_change_rms"])]
    no_limits: bool,
    /// Keep the last input driven in DIR/<axis>.last-input, so that --max-change-rms holds
    /// across restarts (required with it); with --dry-run, the previous input unless
    /// --previous is given
    #[arg(long, value_name = "DIR")]
    state_dir: Option<PathBuf>,
    // The drive's own limits, named as in the axis grammar's `limits`: an input outside them
    // is not driven, the axis stops and the process exits non-zero.
    #[command(flatten)]
    limits: LimitFlags,
    #[command(flatten)]
    run: RunArgs,
}

impl BridgeArgs {
    /// Refuses a bridge that would drive with less checking than it must: without its own
    /// amplitude and slew limits (unless --no-limits), or with a trust region it could not
    /// hold across a restart.
    fn check_own_limits(&self) -> anyhow::Result<()> {
        let limits = &self.limits;
        let missing: Vec<&str> = [
            ("--u-min", limits.u_min),
            ("--u-max", limits.u_max),
            ("--max-slew", limits.max_slew),
        ]
        .into_iter()
        .filter_map(|(flag, value)| value.is_none().then_some(flag))
        .collect();
        if !self.no_limits && !missing.is_empty() {
            anyhow::bail!(
                "the bridge needs limits of its own for the drive: {} not given (give the \
                 drive's real --u-min, --u-max and --max-slew, or --no-limits to drive whatever \
                 the server sends)",
                missing.join(", ")
            );
        }
        if limits.max_change_rms.is_some() && self.state_dir.is_none() {
            anyhow::bail!(
                "--max-change-rms needs --state-dir DIR: the last input driven is kept there, \
                 so that the trust region holds across restarts of the bridge"
            );
        }
        Ok(())
    }
}

/// `--protocol`: the versions of plant-sim/README.md's line protocol.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum LineProtocol {
    #[value(name = "1")]
    V1,
    #[value(name = "2")]
    V2,
}

/// The drive's own limits, refusing nonsense at start-up with the flag that gave it.
fn envelope(flags: &LimitFlags) -> anyhow::Result<Envelope> {
    let none = Limits::default();
    let each = [
        (
            "--u-min",
            flags.u_min,
            Limits {
                u_min: flags.u_min,
                ..none
            },
        ),
        (
            "--u-max",
            flags.u_max,
            Limits {
                u_max: flags.u_max,
                ..none
            },
        ),
        (
            "--max-slew",
            flags.max_slew,
            Limits {
                max_slew: flags.max_slew,
                ..none
            },
        ),
        (
            "--max-change-rms",
            flags.max_change_rms,
            Limits {
                max_change_rms: flags.max_change_rms,
                ..none
            },
        ),
    ];
    for (flag, value, alone) in each {
        if let Some(v) = value {
            Envelope::new(&alone).with_context(|| format!("{flag} {v}"))?;
        }
    }
    let limits = Limits::from(*flags);
    if flags.boundary.is_some() || flags.u_rest.is_some() {
        Envelope::new(&limits).with_context(|| {
            format!(
                "--boundary {} --u-rest {}",
                flags.boundary.map_or("(none)".into(), |b| b.to_string()),
                flags.u_rest.map_or("(none)".into(), |v| v.to_string())
            )
        })?;
    }
    // Each alone is fine, so only the pair can clash.
    Envelope::new(&limits).with_context(|| {
        format!(
            "--u-min {} with --u-max {}",
            flags.u_min.unwrap_or_default(),
            flags.u_max.unwrap_or_default()
        )
    })
}

#[derive(Args)]
struct RunArgs {
    /// Stop once trial K (an absolute trial number) is reported; default: never stop
    #[arg(long, value_name = "K")]
    trials: Option<u64>,
    /// Start trials P milliseconds apart; default: as fast as possible
    #[arg(long, value_name = "P")]
    period_ms: Option<u64>,
    /// First wait before resending an unanswered request; doubles up to --retry-max-ms
    #[arg(long, default_value_t = 100, value_name = "MS")]
    retry_initial_ms: u64,
    /// Longest wait between resends
    #[arg(long, default_value_t = 5000, value_name = "MS")]
    retry_max_ms: u64,
    #[command(flatten)]
    link: LinkArgs,
}

impl RunArgs {
    fn options(&self) -> LoopOptions {
        LoopOptions {
            until_trial: self.trials,
            pace: self.period_ms.map(Duration::from_millis),
            backoff: Backoff {
                initial: Duration::from_millis(self.retry_initial_ms.max(1)),
                max: Duration::from_millis(self.retry_max_ms.max(self.retry_initial_ms)),
            },
            tasks: TaskPlan::Current,
        }
    }
}

fn main() -> ExitCode {
    ilc_link::logging::init(tracing::Level::INFO);
    let cli = Cli::parse();
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .expect("cannot start the tokio runtime");
    match runtime.block_on(run(cli)) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

async fn run(cli: Cli) -> anyhow::Result<ExitCode> {
    match cli.command {
        Command::Sim(args) => {
            let spec = match &args.plant_file {
                Some(path) => read_plant_file(path)?,
                None => PlantSpec::LinearMotor,
            };
            let plant = spec.build()?;
            let envelope = envelope(&args.limits)?;
            let options = LoopOptions {
                tasks: TaskPlan::new(args.tasks.task.clone(), args.tasks.switch_every)?,
                ..args.run.options()
            };
            let drives = args
                .axis
                .iter()
                .enumerate()
                .map(|(i, axis)| {
                    let noise = OutputNoise::new(args.noise, args.seed.wrapping_add(i as u64));
                    let drive = SimDrive::new(plant.clone(), args.trial_mode, noise)?;
                    Ok((
                        axis.clone(),
                        GuardedDrive::new(drive, axis, envelope.clone()),
                    ))
                })
                .collect::<anyhow::Result<_>>()?;
            let link = connect(&args.run).await?;
            drive_axes(link, options, drives).await
        }
        Command::Bridge(args) => {
            let envelope = envelope(&args.limits)?;
            if args.dry_run {
                return dry_run(args, envelope).await;
            }
            if args.protocol == LineProtocol::V1 && args.reference_dir.is_some() {
                anyhow::bail!("--reference-dir is for --protocol 2; protocol 1 sends no reference");
            }
            args.check_own_limits()?;
            let options = LoopOptions {
                tasks: TaskPlan::new(args.task.iter().cloned().collect(), None)?,
                ..args.run.options()
            };
            let state = match &args.state_dir {
                Some(dir) => Some(StateFile::in_dir(dir, &args.axis)?),
                None => None,
            };
            let exec = args
                .exec
                .as_deref()
                .expect("clap requires --exec without --dry-run");
            let link = connect(&args.run).await?;
            let protocol = match args.protocol {
                LineProtocol::V1 => Protocol::V1,
                LineProtocol::V2 => {
                    let task = args.task.as_deref();
                    let config = fetch_definition(&link, &args.axis, task, options.backoff).await?;
                    Protocol::V2(ReferenceFile::write(
                        &config,
                        args.reference_dir.as_deref(),
                    )?)
                }
            };
            let drive = ExecDrive::spawn(exec, &args.axis, protocol)?
                .with_trial_timeout(args.trial_timeout_ms.map(Duration::from_millis))
                .with_task(args.task.clone());
            let mut drive = GuardedDrive::new(drive, &args.axis, envelope);
            if let Some(state) = state {
                drive = drive.with_state(state)?;
            }
            drive_axes(link, options, vec![(args.axis, drive)]).await
        }
    }
}

/// Opens the link the run's flags describe, retrying until a server answers.
async fn connect(run: &RunArgs) -> anyhow::Result<Arc<Link>> {
    let config = run
        .link
        .clone()
        .into_config(LinkConfig::client(DEFAULT_ENDPOINT));
    Ok(Arc::new(open_link(config, run.options().backoff).await?))
}

/// `bridge --dry-run`: one `InputRequest`, its statistics on stdout, no drive program.
async fn dry_run(args: BridgeArgs, envelope: Envelope) -> anyhow::Result<ExitCode> {
    let previous = match (&args.previous, &args.state_dir) {
        (Some(path), _) => Some(read_previous(path)?),
        (None, Some(dir)) => StateFile::in_dir(dir, &args.axis)?.load()?,
        (None, None) => None,
    };
    let link = connect(&args.run).await?;
    let input = fetch_input(&link, &args.axis, args.run.options().backoff).await?;
    let report = DryRun::new(input, &envelope, previous);
    print!("{report}");
    Ok(match &report.verdict {
        Ok(()) if !report.checked() && !args.no_limits => {
            eprintln!(
                "error: axis {} trial {}: no limits checked; give the drive's --u-min, --u-max \
                 and --max-slew, or --no-limits to accept an unchecked input",
                report.input.axis, report.input.iteration
            );
            ExitCode::FAILURE
        }
        Ok(()) => ExitCode::SUCCESS,
        Err(violation) => {
            eprintln!(
                "error: axis {} trial {} would be refused: {violation}",
                report.input.axis, report.input.iteration
            );
            ExitCode::FAILURE
        }
    })
}

fn read_plant_file(path: &Path) -> anyhow::Result<PlantSpec> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("cannot read plant file {}", path.display()))?;
    toml::from_str(&text).with_context(|| format!("plant file {}", path.display()))
}

/// Runs every axis concurrently on one link and prints one line per axis as it ends.
async fn drive_axes<D: Drive>(
    link: Arc<Link>,
    options: LoopOptions,
    drives: Vec<(String, D)>,
) -> anyhow::Result<ExitCode> {
    let mut tasks = JoinSet::new();
    for (axis, drive) in drives {
        let link = Arc::clone(&link);
        let options = options.clone();
        tasks.spawn(async move { run_axis(&link, &axis, drive, &options).await });
    }
    let mut failed = false;
    loop {
        tokio::select! {
            done = tasks.join_next() => match done {
                None => break,
                Some(Ok(Ok(summary))) => println!("{summary}"),
                Some(Ok(Err(e))) => {
                    eprintln!("error: {e}");
                    failed = true;
                }
                Some(Err(e)) => {
                    eprintln!("error: an axis task failed: {e}");
                    failed = true;
                }
            },
            _ = tokio::signal::ctrl_c() => {
                eprintln!("interrupted");
                return Ok(ExitCode::from(130));
            }
        }
    }
    Ok(if failed {
        ExitCode::FAILURE
    } else {
        ExitCode::SUCCESS
    })
}

/// A plant may start before its server: keep trying to open the session, logging each miss.
async fn open_link(config: LinkConfig, backoff: Backoff) -> anyhow::Result<Link> {
    let mut wait = backoff.initial;
    loop {
        match Link::open(config.clone()).await {
            Ok(link) => return Ok(link),
            Err(e @ ilc_link::Error::Open { .. }) => {
                tracing::warn!(error = %e, retry_in_ms = wait.as_millis() as u64, "cannot connect; retrying");
                tokio::time::sleep(wait).await;
                wait = (wait * 2).min(backoff.max);
            }
            Err(e) => return Err(e.into()),
        }
    }
}

#[cfg(test)]
mod tests {
    /// Every flag and subcommand says what it is for in `--help`.
    #[test]
    fn every_flag_and_subcommand_has_a_description() {
        let missing = ilc_link::undescribed(&Cli::command());
        assert!(missing.is_empty(), "no description in --help: {missing:?}");
    }

    use super::*;
    use clap::CommandFactory;

    #[test]
    fn the_command_line_is_consistent_and_parses_the_documented_forms() {
        Cli::command().debug_assert();
        let cli = Cli::try_parse_from([
            "ilc-plant-sim",
            "sim",
            "--axis",
            "x",
            "--axis",
            "y",
            "--noise",
            "0.1",
            "--seed",
            "7",
            "--trial-mode",
            "transient",
            "--trials",
            "50",
            "--period-ms",
            "20",
            "--mode",
            "peer",
            "--connect",
            "tcp/127.0.0.1:7447",
        ])
        .unwrap();
        let Command::Sim(sim) = cli.command else {
            panic!("not sim")
        };
        assert_eq!(sim.axis, ["x", "y"]);
        assert_eq!(sim.trial_mode, TrialMode::Transient);
        let options = sim.run.options();
        assert_eq!(options.until_trial, Some(50));
        assert_eq!(options.pace, Some(Duration::from_millis(20)));
        assert!(
            Cli::try_parse_from(["ilc-plant-sim", "sim"]).is_err(),
            "--axis is required"
        );
        assert!(Cli::try_parse_from(["ilc-plant-sim", "bridge", "--axis", "x"]).is_err());
    }

    #[test]
    fn limits_take_negative_values_and_dry_run_needs_no_program() {
        let cli = Cli::try_parse_from([
            "ilc-plant-sim",
            "bridge",
            "--axis",
            "x",
            "--dry-run",
            "--previous",
            "u.txt",
            "--u-min",
            "-2",
            "--u-max=2",
            "--max-slew",
            "0.5",
            "--max-change-rms",
            "0.1",
        ])
        .unwrap();
        let Command::Bridge(bridge) = cli.command else {
            panic!("not bridge")
        };
        assert!(bridge.dry_run && bridge.exec.is_none());
        let envelope = envelope(&bridge.limits).unwrap();
        assert_eq!(
            *envelope.limits(),
            Limits {
                u_min: Some(-2.0),
                u_max: Some(2.0),
                max_slew: Some(0.5),
                max_change_rms: Some(0.1),
                boundary: None,
                u_rest: None,
            }
        );
        assert!(
            Cli::try_parse_from([
                "ilc-plant-sim",
                "bridge",
                "--axis",
                "x",
                "--exec",
                "cat",
                "--previous",
                "u.txt"
            ])
            .is_err(),
            "--previous is only for --dry-run"
        );
    }

    #[test]
    fn the_bridge_speaks_protocol_2_unless_told_1_and_takes_zenohs_short_flags() {
        let parse = |extra: &[&str]| {
            let mut args = vec!["ilc-plant-sim", "bridge", "--axis", "x", "--exec", "d"];
            args.extend_from_slice(extra);
            match Cli::try_parse_from(args).map(|cli| cli.command) {
                Ok(Command::Bridge(bridge)) => Ok(bridge),
                Ok(_) => panic!("not bridge"),
                Err(e) => Err(e),
            }
        };
        let bridge = parse(&["-e", "tcp/127.0.0.1:1", "-m", "peer", "-c", "z.json5"]).unwrap();
        assert_eq!(bridge.protocol, LineProtocol::V2);
        assert_eq!(bridge.reference_dir, None);
        assert_eq!(bridge.run.link.connect, ["tcp/127.0.0.1:1"]);
        assert_eq!(
            bridge.run.link.zenoh_config.as_deref(),
            Some(Path::new("z.json5"))
        );
        let bridge = parse(&["--protocol", "1"]).unwrap();
        assert_eq!(bridge.protocol, LineProtocol::V1);
        let bridge = parse(&["--reference-dir", "/srv/drive"]).unwrap();
        assert_eq!(
            bridge.reference_dir.as_deref(),
            Some(Path::new("/srv/drive"))
        );
        assert!(parse(&["--protocol", "3"]).is_err());
        assert!(
            parse(&["--dry-run", "--reference-dir", "/srv/drive"]).is_err(),
            "a dry run writes no reference"
        );
    }

    #[test]
    fn plant_files_are_read_and_bad_ones_named() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("plant.toml");
        std::fs::write(
            &path,
            "kind = \"polynomials\"\nnum = [0.5, 0.0]\nden = [1.0, -0.9]\n",
        )
        .unwrap();
        let spec = read_plant_file(&path).unwrap();
        assert_eq!(
            spec,
            PlantSpec::Polynomials {
                num: vec![0.5, 0.0],
                den: vec![1.0, -0.9]
            }
        );
        std::fs::write(&path, "kind = \"pid\"\n").unwrap();
        let err = format!("{:#}", read_plant_file(&path).unwrap_err());
        assert!(err.contains("plant.toml") && err.contains("pid"), "{err}");
    }
}
