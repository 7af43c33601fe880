//! `ilc-client`: look at and administer the axes of an ILC trial server.

use std::io::IsTerminal;
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use clap::{Args, CommandFactory, FromArgMatches, Parser, Subcommand};
use ilc_client::{
    axis, connect, dashboard, export, format, frf, history, limits, plot, signals, status, watch,
};
use ilc_link::LinkArgs;

#[derive(Parser)]
#[command(name = "ilc-client", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
    #[command(flatten)]
    link: LinkArgs,
}

#[derive(Subcommand)]
enum Command {
    /// One row per axis: the server serving it, law, run, iteration, last and best E_rms,
    /// E1/E2/E3, plant, last seen, clamped inputs, and its state: held or stopped, two servers
    /// answering for it (duplicate), refused by a server, or no server answering for a plant
    /// that is online (server offline)
    Status {
        /// Only this axis
        #[arg(long)]
        axis: Option<String>,
        /// JSON (an array of axis statuses, each with servers, refused_by, answers and
        /// server_offline) instead of the table
        #[arg(long)]
        json: bool,
    },
    /// Print one line per trial and per hold, resume or reset as the server reports them
    /// (Ctrl-C stops)
    Watch {
        /// Only this axis
        #[arg(long)]
        axis: Option<String>,
        /// Exit after this many trial lines
        #[arg(long, value_name = "N")]
        count: Option<u64>,
    },
    /// Serve a live web page of every axis: an overview, and per axis its E_rms per trial,
    /// last trial's signals with the limits, gains, events and runs, pushed as trials come
    /// (Ctrl-C stops)
    Dashboard {
        /// The HTTP address to serve on (--listen is Zenoh's); beyond loopback anyone who
        /// reaches it can watch
        #[arg(long, value_name = "ADDR:PORT", default_value = dashboard::DEFAULT_LISTEN)]
        http: std::net::SocketAddr,
        /// Show hold and resume buttons (each asks first), where access control lets this
        /// identity use <ns>/admin
        #[arg(long)]
        allow_admin: bool,
    },
    /// Per-trial records of one axis
    History {
        /// The axis, by id
        #[arg(long)]
        axis: String,
        /// First trial
        #[arg(long, default_value_t = 1)]
        from: u64,
        /// Last trial [default: the latest]
        #[arg(long)]
        to: Option<u64>,
        /// This run (see `axis runs`) [default: the run in progress]
        #[arg(long, value_name = "K")]
        run: Option<u64>,
        /// CSV with a header row instead of the table
        #[arg(long)]
        csv: bool,
    },
    /// The signals of one recorded trial: t (seconds), r, u, y, e = r − y
    Signals {
        /// The axis, by id
        #[arg(long)]
        axis: String,
        /// The trial (iteration)
        #[arg(long, value_name = "K")]
        trial: u64,
        /// This run (see `axis runs`) [default: the run in progress]
        #[arg(long, value_name = "R")]
        run: Option<u64>,
        /// CSV with a header row instead of the table
        #[arg(long)]
        csv: bool,
        /// The error e = r - y as an amplitude spectrum instead: one row per DFT bin, its
        /// frequency in Hz and the amplitude of the cosine at it
        #[arg(long)]
        spectrum: bool,
    },
    /// SVG plot of E_rms against trial (log y; the noise-free error too when known) of axes
    /// and runs overlaid, or of one trial's input u(t) with the axis's limits, error e(t) or
    /// output y(t), with its reference
    Plot {
        /// The axis, or several separated by commas, overlaid in one plot (one for u, e, y)
        #[arg(long, value_delimiter = ',', required = true)]
        axis: Vec<String>,
        /// rms: E_rms per trial; u, e or y: trial K's input (limits dashed, the samples they
        /// bind marked), error e = r - y or output y over r, against time, from the signals
        /// the server kept
        #[arg(long, value_enum, default_value = "rms")]
        what: plot::What,
        /// The trial (iteration) whose u, e or y is plotted
        #[arg(long, value_name = "K")]
        trial: Option<u64>,
        /// The run (see `axis runs`) [default: the run in progress]; for rms several,
        /// separated by commas, each its own line (also spelt --runs)
        #[arg(long, alias = "runs", value_delimiter = ',', value_name = "R")]
        run: Vec<u64>,
        /// Only trials A to B, both included (`A..`: from A on); for rms
        #[arg(long, value_name = "A..B")]
        trials: Option<plot::TrialRange>,
        /// Trials on a log scale; for rms
        #[arg(long)]
        log_x: bool,
        /// The noise floor A (the output noise's standard deviation): a dashed line at
        /// E_rms = A [default: none drawn]
        #[arg(long, value_name = "A")]
        floor: Option<f64>,
        /// The SVG file to write
        #[arg(short, long, value_name = "FILE.svg")]
        output: PathBuf,
    },
    /// The plant's frequency response Ĝ(f) as the axis's law (ag-frf, ag-lifted) has learned
    /// it, with its standard error and confidence per DFT bin
    Frf {
        /// The axis, by id
        #[arg(long)]
        axis: String,
        /// CSV with a header row (k, f_hz, re, im, magnitude, phase_deg, variance,
        /// confidence) instead of the table
        #[arg(long)]
        csv: bool,
        /// Write a Bode plot (magnitude with its ±2σ band, phase, confidence) to this SVG
        /// file instead
        #[arg(short, long, value_name = "FILE.svg")]
        output: Option<PathBuf>,
    },
    /// The learned input of one axis as CSV (`k,t_s,u`)
    Export {
        /// The axis, by id
        #[arg(long)]
        axis: String,
        /// The sample period T in seconds for the time column t = k·T [default: the axis's,
        /// from the server]
        #[arg(long, value_name = "T")]
        sample_period: Option<f64>,
        /// Write to this file instead of stdout
        #[arg(short, long, value_name = "FILE")]
        output: Option<PathBuf>,
    },
    /// Create, reset, hold, resume, remove or hand over an axis, change its limits, or list its
    /// runs
    #[command(subcommand)]
    Axis(AxisCommand),
}

#[derive(Subcommand)]
enum AxisCommand {
    /// Create an axis from flags, a TOML file, or both (flags win)
    Create(Box<CreateArgs>),
    /// Start an axis again from iteration 1, keeping its trials so far as an archived run
    Reset {
        /// The axis, by id
        #[arg(long)]
        axis: String,
        /// Reset without asking (needed at a terminal)
        #[arg(long)]
        yes: bool,
    },
    /// Stop learning and keep answering with the current input
    Hold {
        /// The axis, by id
        #[arg(long)]
        axis: String,
    },
    /// Learn again from the next trial of a held axis
    Resume {
        /// The axis, by id
        #[arg(long)]
        axis: String,
    },
    /// Change an axis's limits and guard, live and stored: only the settings given (and those
    /// --unset names) change; the current input is projected onto the new limits at once
    Limits(Box<limits::LimitsArgs>),
    /// Take an axis out of its server and store, archiving its runs (readable by history
    /// --run); refused while its plant is online
    Remove {
        /// The axis, by id
        #[arg(long)]
        axis: String,
        /// Remove without asking (needed at a terminal)
        #[arg(long)]
        yes: bool,
    },
    /// Give an axis to server NAME: every other server leaves it to NAME from now on (the one
    /// serving it stops), and NAME takes it from its store or its file. NAME must be running
    Handover {
        /// The axis, by id
        #[arg(long)]
        axis: String,
        /// The server to serve the axis, by name
        #[arg(long, value_name = "NAME")]
        to: String,
    },
    /// One row per run of an axis: the archived ones, then the run in progress
    Runs {
        /// The axis, by id
        #[arg(long)]
        axis: String,
        /// JSON (an array of run summaries) instead of the table
        #[arg(long)]
        json: bool,
    },
}

#[derive(Args)]
struct CreateArgs {
    /// TOML file describing the axis (fields in client/README.md)
    #[arg(long, value_name = "FILE")]
    file: Option<PathBuf>,
    /// Print the server's status of the new axis as JSON instead of one line
    #[arg(long)]
    json: bool,
    /// The server to create it on, by name, where several serve the namespace; default: the
    /// one whose name sorts first
    #[arg(long, value_name = "NAME")]
    server: Option<String>,
    /// Drive trial 1 with this input instead of the reference: a CSV of one value per
    /// reference sample in its last column (what `export` writes), projected onto the limits
    #[arg(long, value_name = "FILE.csv")]
    initial_input: Option<PathBuf>,
    #[command(flatten)]
    params: axis::AxisFlags,
}

fn main() -> ExitCode {
    // Zenoh's own connection warnings repeat what our error says; RUST_LOG brings them back.
    ilc_link::logging::init(tracing::Level::WARN);
    let matches = command().get_matches();
    let cli = Cli::from_arg_matches(&matches).unwrap_or_else(|e| e.exit());
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .expect("cannot start the tokio runtime");
    match runtime.block_on(run(cli)) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

/// The link flags are accepted before or after the subcommand, one endpoint a flag
/// (repeat it, or separate with commas) so `--connect E status` does not eat `status`.
fn command() -> clap::Command {
    Cli::command().mut_args(|a| {
        let one_value = matches!(a.get_id().as_str(), "connect" | "listen");
        let a = a.global(true);
        if one_value {
            a.num_args(1)
        } else {
            a
        }
    })
}

async fn run(cli: Cli) -> anyhow::Result<()> {
    // Bad local input fails before any connection is tried.
    let create = match &cli.command {
        Command::Axis(AxisCommand::Create(args)) => {
            let file = match &args.file {
                Some(path) => axis::read_file(path)?,
                None => ilc_core::axis::AxisParams::default(),
            };
            let config = axis::build_config(&args.params.over(file))?;
            let initial_input = match &args.initial_input {
                Some(path) => Some(axis::read_initial_input(path, &config)?),
                None => None,
            };
            Some((config, initial_input))
        }
        Command::Plot {
            axis,
            what,
            trial,
            run,
            trials,
            log_x,
            floor,
            ..
        } => {
            plot::check_floor_and_axes(axis, *floor)?;
            let request = plot::Request {
                trial: *trial,
                runs: run.clone(),
                floor: *floor,
                trials: *trials,
                log_x: *log_x,
            };
            plot::check_what(*what, axis, &request)?;
            None
        }
        Command::Export {
            sample_period: Some(t),
            ..
        } => {
            export::check_sample_period(*t)?;
            None
        }
        _ => None,
    };
    let link = connect::open(connect::config(cli.link))
        .await
        .context("cannot reach the ILC server")?;
    match cli.command {
        Command::Status { axis, json } => {
            let rows = status::survey(&link, axis.as_deref()).await?;
            if json {
                print!("{}", status::render_rows_json(&rows));
            } else {
                print!("{}", status::render(&rows, format::now_ms()));
            }
        }
        Command::Watch { axis, count } => {
            tokio::select! {
                done = watch::run(&link, axis.as_deref(), count) => done?,
                _ = tokio::signal::ctrl_c() => {}
            }
        }
        Command::Dashboard { http, allow_admin } => {
            let dashboard =
                dashboard::Dashboard::start(std::sync::Arc::new(link), http, allow_admin).await?;
            println!("dashboard on {}", dashboard.url());
            tokio::select! {
                done = dashboard.serve() => done?,
                _ = tokio::signal::ctrl_c() => {}
            }
            return Ok(());
        }
        Command::History {
            axis,
            from,
            to,
            run,
            csv,
        } => {
            let records = history::fetch_run(&link, &axis, run, from, to).await?;
            if csv {
                print!("{}", history::render_csv(&records)?);
            } else {
                print!("{}", history::render_table(&records));
            }
        }
        Command::Signals {
            axis,
            trial,
            run,
            csv,
            spectrum,
        } => {
            let s = signals::fetch_signals(&link, &axis, run, trial).await?;
            match (spectrum, csv) {
                (true, true) => print!("{}", signals::render_spectrum_csv(&s)?),
                (true, false) => print!("{}", signals::render_spectrum_table(&s)?),
                (false, true) => print!("{}", signals::render_csv(&s)?),
                (false, false) => print!("{}", signals::render_table(&s)),
            }
        }
        Command::Plot {
            axis,
            what: what @ (plot::What::U | plot::What::E | plot::What::Y),
            trial,
            run,
            output,
            ..
        } => {
            let (axis, trial) = (&axis[0], trial.expect("checked before connecting"));
            let s = signals::fetch_signals(&link, axis, run.first().copied(), trial).await?;
            let config = export::fetch_config(&link, axis).await?;
            let svg = plot::trial_svg(&s, what, &plot::Definition::from(&config))?;
            plot::write_svg(&output, &svg)?;
            println!(
                "axis {axis}: plotted {what} of trial {trial} (run {}) to {}",
                s.run,
                output.display()
            );
        }
        Command::Plot {
            axis,
            run,
            trials,
            log_x,
            floor,
            output,
            ..
        } => {
            let runs: Vec<Option<u64>> = match run[..] {
                [] => vec![None],
                _ => run.iter().copied().map(Some).collect(),
            };
            let (from, to) = trials.map_or((1, None), |t| (t.first, t.last));
            let mut curves = Vec::with_capacity(axis.len() * runs.len());
            for id in axis {
                let config = export::fetch_config(&link, &id).await?;
                for &run in &runs {
                    let records = history::fetch_run(&link, &id, run, from, to).await?;
                    curves.push(plot::AxisTrials {
                        axis: id.clone(),
                        run,
                        law: config.law.name().to_string(),
                        reference: plot::describe_reference(&config.reference),
                        units: config.units.clone(),
                        records,
                    });
                }
            }
            let options = plot::RmsOptions {
                floor,
                trials,
                log_x,
            };
            plot::write_svg(&output, &plot::render_svg(&curves, &options)?)?;
            for c in &curves {
                let run = c.run.map(|k| format!(" run {k}")).unwrap_or_default();
                println!(
                    "axis {}{run}: plotted {} trials to {}",
                    c.axis,
                    c.records.len(),
                    output.display()
                );
            }
        }
        Command::Frf { axis, csv, output } => {
            let response = frf::fetch(&link, &axis).await?;
            match output {
                Some(path) => {
                    plot::write_svg(&path, &plot::frf::render_svg(&response)?)?;
                    println!(
                        "axis {axis}: plotted {}'s frequency response ({} bins) to {}",
                        response.law,
                        response.bins.len(),
                        path.display()
                    );
                }
                None if csv => print!("{}", frf::render_csv(&response)?),
                None => print!("{}", frf::render_table(&response)?),
            }
        }
        Command::Export {
            axis,
            sample_period,
            output,
        } => {
            let input = export::fetch(&link, &axis).await?;
            let sample_period = match sample_period {
                Some(t) => t,
                None => export::fetch_sample_period(&link, &axis).await?,
            };
            let text = export::render_csv(&input, sample_period)?;
            match output {
                Some(path) => {
                    std::fs::write(&path, text)
                        .with_context(|| format!("cannot write {}", path.display()))?;
                    println!(
                        "axis {axis}: wrote the input of iteration {} ({} samples) to {}",
                        input.iteration,
                        input.u.len(),
                        path.display()
                    );
                }
                None => print!("{text}"),
            }
        }
        Command::Axis(AxisCommand::Create(args)) => {
            let (config, initial_input) = create.expect("built above");
            let status = axis::create(&link, config, initial_input, args.server.as_deref()).await?;
            if args.json {
                print!("{}", status::render_json(std::slice::from_ref(&status)));
            } else {
                println!("{}", axis::created_line(&status));
            }
        }
        Command::Axis(AxisCommand::Reset { axis, yes }) => {
            let terminal = std::io::stdin().is_terminal();
            if terminal && !yes {
                // Only a refusal needs the run number, so only then is it asked for.
                let run = status::fetch(&link, Some(&axis)).await?[0].run;
                axis::confirm_reset(&axis, run, yes, terminal)?;
            }
            println!("{}", axis::reset_line(&axis::reset(&link, &axis).await?));
        }
        Command::Axis(AxisCommand::Hold { axis }) => {
            println!("{}", axis::held_line(&axis::hold(&link, &axis).await?));
        }
        Command::Axis(AxisCommand::Resume { axis }) => {
            println!("{}", axis::resumed_line(&axis::resume(&link, &axis).await?));
        }
        Command::Axis(AxisCommand::Limits(args)) => {
            if args.is_empty() {
                anyhow::bail!("axis limits: give a setting to change (--u-max, …) or --unset");
            }
            let before = status::fetch(&link, Some(&args.axis)).await?.remove(0);
            let (new_limits, new_guard) = limits::apply((before.limits, before.guard), &args)?;
            let after = limits::set(&link, &args.axis, new_limits, new_guard).await?;
            print!("{}", limits::changed_lines(&before, &after));
        }
        Command::Axis(AxisCommand::Remove { axis, yes }) => {
            limits::confirm_remove(&axis, yes, std::io::stdin().is_terminal())?;
            println!(
                "{}",
                limits::removed_line(&limits::remove(&link, &axis).await?)
            );
        }
        Command::Axis(AxisCommand::Handover { axis, to }) => {
            println!(
                "{}",
                axis::handed_over_line(&axis::handover(&link, &axis, &to).await?)
            );
        }
        Command::Axis(AxisCommand::Runs { axis, json }) => {
            let runs = axis::runs(&link, &axis).await?;
            if json {
                print!("{}", axis::render_runs_json(&runs));
            } else {
                print!("{}", axis::render_runs(&runs));
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    /// Every flag and subcommand says what it is for in `--help`.
    #[test]
    fn every_flag_and_subcommand_has_a_description() {
        let missing = ilc_link::undescribed(&super::command());
        assert!(missing.is_empty(), "no description in --help: {missing:?}");
    }

    use super::*;

    fn parse(args: &[&str]) -> Cli {
        let matches = command().try_get_matches_from(args).unwrap();
        Cli::from_arg_matches(&matches).unwrap()
    }

    #[test]
    fn link_flags_go_before_or_after_the_subcommand() {
        command().debug_assert();
        for args in [
            &[
                "ilc-client",
                "--connect",
                "tcp/127.0.0.1:1",
                "status",
                "--json",
            ][..],
            &[
                "ilc-client",
                "status",
                "--json",
                "--connect",
                "tcp/127.0.0.1:1",
            ],
        ] {
            let cli = parse(args);
            assert_eq!(cli.link.connect, ["tcp/127.0.0.1:1"], "{args:?}");
            assert!(
                matches!(cli.command, Command::Status { json: true, .. }),
                "{args:?}"
            );
        }
        let cli = parse(&[
            "ilc-client",
            "axis",
            "create",
            "--id",
            "x",
            "--connect",
            "tcp/h:1,tcp/h:2",
        ]);
        assert_eq!(cli.link.connect, ["tcp/h:1", "tcp/h:2"]);
    }

    #[test]
    fn new_axis_commands_history_run_plot_and_export_parse() {
        let cli = parse(&["ilc-client", "axis", "reset", "--axis", "x", "--yes"]);
        assert!(matches!(
            cli.command,
            Command::Axis(AxisCommand::Reset { ref axis, yes: true }) if axis == "x"
        ));
        let cli = parse(&["ilc-client", "axis", "reset", "--axis", "x"]);
        assert!(matches!(
            cli.command,
            Command::Axis(AxisCommand::Reset { yes: false, .. })
        ));
        let cli = parse(&["ilc-client", "axis", "runs", "--axis", "x", "--json"]);
        assert!(matches!(
            cli.command,
            Command::Axis(AxisCommand::Runs { json: true, .. })
        ));
        for (verb, hold) in [("hold", true), ("resume", false)] {
            let cli = parse(&["ilc-client", "axis", verb, "--axis", "x"]);
            let parsed_hold = match cli.command {
                Command::Axis(AxisCommand::Hold { .. }) => true,
                Command::Axis(AxisCommand::Resume { .. }) => false,
                _ => panic!("axis {verb} parsed as something else"),
            };
            assert_eq!(parsed_hold, hold, "{verb}");
        }
        let cli = parse(&[
            "ilc-client",
            "axis",
            "handover",
            "--axis",
            "x",
            "--to",
            "shard-b",
        ]);
        assert!(matches!(
            cli.command,
            Command::Axis(AxisCommand::Handover { axis, to }) if axis == "x" && to == "shard-b"
        ));
        let cli = parse(&["ilc-client", "history", "--axis", "x", "--run", "2"]);
        assert!(matches!(cli.command, Command::History { run: Some(2), .. }));
        let cli = parse(&[
            "ilc-client",
            "signals",
            "--axis",
            "x",
            "--trial",
            "7",
            "--run",
            "2",
            "--csv",
        ]);
        assert!(matches!(
            cli.command,
            Command::Signals {
                trial: 7,
                run: Some(2),
                csv: true,
                ..
            }
        ));
        let cli = parse(&["ilc-client", "history", "--axis", "x"]);
        assert!(matches!(cli.command, Command::History { run: None, .. }));
        let cli = parse(&[
            "ilc-client",
            "plot",
            "--axis",
            "a,b,c",
            "--floor",
            "0.1",
            "-o",
            "p.svg",
        ]);
        assert!(matches!(
            cli.command,
            Command::Plot { ref axis, floor: Some(0.1), .. } if axis == &["a", "b", "c"]
        ));
        let cli = parse(&["ilc-client", "plot", "--axis", "x", "-o", "p.svg"]);
        assert!(matches!(
            cli.command,
            Command::Plot {
                floor: None,
                what: plot::What::Rms,
                trial: None,
                ..
            }
        ));
        let cli = parse(&[
            "ilc-client",
            "plot",
            "--axis",
            "x",
            "--what",
            "e",
            "--trial",
            "9",
            "-o",
            "e.svg",
        ]);
        assert!(matches!(
            cli.command,
            Command::Plot {
                what: plot::What::E,
                trial: Some(9),
                ref run,
                ..
            } if run.is_empty()
        ));
        let cli = parse(&[
            "ilc-client",
            "plot",
            "--axis",
            "x",
            "--runs",
            "1,2",
            "--trials",
            "5..40",
            "--log-x",
            "-o",
            "p.svg",
        ]);
        assert!(matches!(
            cli.command,
            Command::Plot { ref run, trials: Some(t), log_x: true, .. }
                if run == &[1, 2] && t == plot::TrialRange { first: 5, last: Some(40) }
        ));
        let cli = parse(&[
            "ilc-client",
            "plot",
            "--axis",
            "x",
            "--what",
            "y",
            "--trial",
            "3",
            "--run",
            "2",
            "-o",
            "y.svg",
        ]);
        assert!(matches!(
            cli.command,
            Command::Plot { what: plot::What::Y, ref run, .. } if run == &[2]
        ));
        for trials in ["0..5", "9..3", "5", "a..b", "..5"] {
            let bad = command().try_get_matches_from([
                "ilc-client",
                "plot",
                "--axis",
                "x",
                "--trials",
                trials,
                "-o",
                "p.svg",
            ]);
            assert!(bad.is_err(), "--trials {trials} is refused");
        }
        let bad = command().try_get_matches_from([
            "ilc-client",
            "plot",
            "--axis",
            "x",
            "--what",
            "v",
            "-o",
            "p.svg",
        ]);
        assert!(bad.is_err(), "--what takes rms, u, e or y");
        let cli = parse(&["ilc-client", "export", "--axis", "x"]);
        assert!(matches!(
            cli.command,
            Command::Export {
                sample_period: None,
                ..
            }
        ));
        let cli = parse(&[
            "ilc-client",
            "export",
            "--axis",
            "x",
            "--sample-period",
            "0.001",
        ]);
        assert!(
            matches!(cli.command, Command::Export { sample_period, .. } if sample_period == Some(0.001))
        );
        let cli = parse(&["ilc-client", "axis", "create", "--id", "x", "--u-min", "-2"]);
        let Command::Axis(AxisCommand::Create(args)) = cli.command else {
            panic!("axis create parsed as something else")
        };
        assert_eq!(args.params.limits.u_min, Some(-2.0));
    }
}
