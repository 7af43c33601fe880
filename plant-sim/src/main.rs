//! `ilc-plant-sim`: runs simulated plants, or bridges a real drive, against the ILC server.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;
use std::time::Duration;

use anyhow::Context;
use clap::{Args, Parser, Subcommand};
use ilc_core::plant::{OutputNoise, PlantSpec, TrialMode};
use ilc_link::{Link, LinkArgs, LinkConfig};
use ilc_plant_sim::{run_axis, Backoff, Drive, ExecDrive, LoopOptions, SimDrive};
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
    /// Bridge one axis to an external drive program over the line protocol (see README.md)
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
    #[command(flatten)]
    run: RunArgs,
}

#[derive(Args)]
struct BridgeArgs {
    /// Axis to drive
    #[arg(long, value_name = "ID")]
    axis: String,
    /// Drive program, run once with `sh -c CMD`
    #[arg(long, value_name = "CMD")]
    exec: String,
    /// Fail the axis when the program takes longer than this to answer a trial; default: wait
    #[arg(long, value_name = "MS")]
    trial_timeout_ms: Option<u64>,
    #[command(flatten)]
    run: RunArgs,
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
            let drives = args
                .axis
                .iter()
                .enumerate()
                .map(|(i, axis)| {
                    let noise = OutputNoise::new(args.noise, args.seed.wrapping_add(i as u64));
                    let drive = SimDrive::new(plant.clone(), args.trial_mode, noise)?;
                    Ok((axis.clone(), drive))
                })
                .collect::<anyhow::Result<_>>()?;
            drive_axes(args.run, drives).await
        }
        Command::Bridge(args) => {
            let drive = ExecDrive::spawn(&args.exec, &args.axis)?
                .with_trial_timeout(args.trial_timeout_ms.map(Duration::from_millis));
            drive_axes(args.run, vec![(args.axis, drive)]).await
        }
    }
}

fn read_plant_file(path: &Path) -> anyhow::Result<PlantSpec> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("cannot read plant file {}", path.display()))?;
    toml::from_str(&text).with_context(|| format!("plant file {}", path.display()))
}

/// Runs every axis concurrently on one link and prints one line per axis as it ends.
async fn drive_axes<D: Drive>(run: RunArgs, drives: Vec<(String, D)>) -> anyhow::Result<ExitCode> {
    let options = run.options();
    let config = run.link.into_config(LinkConfig::client(DEFAULT_ENDPOINT));
    let link = Arc::new(open_link(config, options.backoff).await?);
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
