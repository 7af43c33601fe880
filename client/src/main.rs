//! `ilc-client`: look at and administer the axes of an ILC trial server.

mod commands;

use std::process::ExitCode;

use anyhow::Context;
use clap::{CommandFactory, FromArgMatches, Parser};
use ilc_client::connect;
use ilc_link::LinkArgs;

use commands::Command;

#[derive(Parser)]
#[command(name = "ilc-client", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
    #[command(flatten)]
    link: LinkArgs,
}

fn main() -> ExitCode {
    // Zenoh's own connection warnings repeat what our error says; RUST_LOG brings them back.
    ilc_link::logging::init(tracing::Level::WARN);
    let matches = command().get_matches();
    let cli = Cli::from_arg_matches(&matches).unwrap_or_else(|e| e.exit());
    let done = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .context("cannot start the tokio runtime")
        .and_then(|runtime| runtime.block_on(run(cli)));
    match done {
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
    let checked = cli.command.check()?;
    let link = connect::open(connect::config(cli.link))
        .await
        .context("cannot reach the ILC server")?;
    checked.run(link).await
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
    use commands::axis::{self, AxisCommand};
    use commands::{export, history, signals, status};
    use ilc_client::plot::{TrialRange, What};

    fn parse(args: &[&str]) -> Cli {
        let matches = command().try_get_matches_from(args).unwrap();
        Cli::from_arg_matches(&matches).unwrap()
    }

    /// Phase one refuses bad local input with no server to ask: `check` has no link.
    #[test]
    fn bad_local_input_is_refused_before_connecting() {
        for (args, says) in [
            (
                &["plot", "--axis", "x", "--what", "u", "-o", "u.svg"][..],
                "--trial",
            ),
            (
                &["plot", "--axis", "x", "--floor=-1", "-o", "p.svg"],
                "floor",
            ),
            (&["export", "--axis", "x", "--sample-period", "0"], "sample"),
            (&["axis", "limits", "--axis", "x"], "give a setting"),
            (
                &["axis", "create", "--file", "/nonexistent/axis.toml"],
                "axis.toml",
            ),
            (
                &["axis", "create", "--id", "x", "--law", "no-such-law"],
                "no-such-law",
            ),
            (
                &["axis", "task", "add", "--axis", "x", "--name", "a/b"],
                "invalid task name \"a/b\"",
            ),
            (
                &[
                    "axis",
                    "task",
                    "add",
                    "--axis",
                    "x",
                    "--name",
                    "b",
                    "--samples",
                    "1",
                ],
                "2 samples",
            ),
            (
                &[
                    "axis",
                    "task",
                    "add",
                    "--axis",
                    "x",
                    "--name",
                    "b",
                    "--reference-csv",
                    "/nonexistent/r.csv",
                ],
                "r.csv",
            ),
            (
                &["axis", "task", "remove", "--axis", "x", "--name", ""],
                "invalid task name",
            ),
            (
                &["history", "--axis", "x", "--task", "a b"],
                "invalid task name",
            ),
            (
                &["export", "--axis", "x", "--task", "a.b"],
                "invalid task name",
            ),
            (
                &["status", "--axis", "x", "--task", "b!"],
                "invalid task name",
            ),
            (
                &[
                    "plot", "--axis", "x", "--task", "b", "--what", "u", "--trial", "3", "-o",
                    "u.svg",
                ],
                "--task goes with --what rms",
            ),
        ] {
            let cli = parse(&[&["ilc-client"][..], args].concat());
            let refused = match cli.command.check() {
                Ok(_) => panic!("{args:?} passed its check"),
                Err(e) => format!("{e:#}"),
            };
            assert!(refused.contains(says), "{args:?}: {refused}");
        }
        for args in [
            &["status"][..],
            &["plot", "--axis", "x", "-o", "p.svg"],
            &["plot", "--axis", "x", "--task", "b", "-o", "p.svg"],
            &[
                "axis",
                "task",
                "add",
                "--axis",
                "x",
                "--name",
                "b",
                "--chirp-f1",
                "50",
            ],
            &["axis", "task", "list", "--axis", "x"],
        ] {
            let cli = parse(&[&["ilc-client"][..], args].concat());
            assert!(cli.command.check().is_ok(), "{args:?}");
        }
    }

    #[test]
    fn task_commands_and_flags_parse() {
        let cli = parse(&[
            "ilc-client",
            "axis",
            "task",
            "add",
            "--axis",
            "x",
            "--name",
            "place",
            "--chirp-f1",
            "50",
            "--samples",
            "500",
        ]);
        let Command::Axis(AxisCommand::Task(axis::TaskCommand::Add(add))) = cli.command else {
            panic!("axis task add parsed as something else")
        };
        assert_eq!((add.axis.as_str(), add.name.as_str()), ("x", "place"));
        assert_eq!(
            (add.reference.chirp_f1, add.reference.samples),
            (Some(50.0), Some(500))
        );
        let cli = parse(&[
            "ilc-client",
            "axis",
            "task",
            "remove",
            "--axis",
            "x",
            "--name",
            "b",
        ]);
        assert!(matches!(
            cli.command,
            Command::Axis(AxisCommand::Task(axis::TaskCommand::Remove(ref r))) if r.name == "b"
        ));
        let cli = parse(&[
            "ilc-client",
            "axis",
            "task",
            "list",
            "--axis",
            "x",
            "--json",
        ]);
        assert!(matches!(
            cli.command,
            Command::Axis(AxisCommand::Task(axis::TaskCommand::List(ref l))) if l.json
        ));
        let cli = parse(&["ilc-client", "history", "--axis", "x", "--task", "b"]);
        assert!(matches!(
            cli.command,
            Command::History(history::History { task: Some(ref t), .. }) if t == "b"
        ));
        let cli = parse(&["ilc-client", "export", "--axis", "x", "--task", "b"]);
        assert!(matches!(
            cli.command,
            Command::Export(export::Export { task: Some(ref t), .. }) if t == "b"
        ));
        let cli = parse(&["ilc-client", "status", "--axis", "x", "--task", "b"]);
        assert!(matches!(
            cli.command,
            Command::Status(status::Status { task: Some(ref t), .. }) if t == "b"
        ));
        assert!(
            command()
                .try_get_matches_from(["ilc-client", "status", "--task", "b"])
                .is_err(),
            "status --task needs --axis"
        );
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
                matches!(
                    cli.command,
                    Command::Status(status::Status { json: true, .. })
                ),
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
            Command::Axis(AxisCommand::Reset(axis::Reset { ref axis, yes: true })) if axis == "x"
        ));
        let cli = parse(&["ilc-client", "axis", "reset", "--axis", "x"]);
        assert!(matches!(
            cli.command,
            Command::Axis(AxisCommand::Reset(axis::Reset { yes: false, .. }))
        ));
        let cli = parse(&["ilc-client", "axis", "runs", "--axis", "x", "--json"]);
        assert!(matches!(
            cli.command,
            Command::Axis(AxisCommand::Runs(axis::Runs { json: true, .. }))
        ));
        for (verb, hold) in [("hold", true), ("resume", false)] {
            let cli = parse(&["ilc-client", "axis", verb, "--axis", "x"]);
            let parsed_hold = match cli.command {
                Command::Axis(AxisCommand::Hold(_)) => true,
                Command::Axis(AxisCommand::Resume(_)) => false,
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
            Command::Axis(AxisCommand::Handover(axis::Handover { axis, to })) if axis == "x" && to == "shard-b"
        ));
        let cli = parse(&["ilc-client", "history", "--axis", "x", "--run", "2"]);
        assert!(matches!(
            cli.command,
            Command::History(history::History { run: Some(2), .. })
        ));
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
            Command::Signals(signals::Signals {
                trial: 7,
                run: Some(2),
                csv: true,
                ..
            })
        ));
        let cli = parse(&["ilc-client", "history", "--axis", "x"]);
        assert!(matches!(
            cli.command,
            Command::History(history::History { run: None, .. })
        ));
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
            Command::Plot(ref p) if p.axis == ["a", "b", "c"] && p.floor == Some(0.1)
        ));
        let cli = parse(&["ilc-client", "plot", "--axis", "x", "-o", "p.svg"]);
        assert!(matches!(
            cli.command,
            Command::Plot(ref p)
                if p.floor.is_none() && p.what == What::Rms && p.trial.is_none()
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
            Command::Plot(ref p) if p.what == What::E && p.trial == Some(9) && p.run.is_empty()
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
            Command::Plot(ref p) if p.run == [1, 2]
                && p.log_x
                && p.trials == Some(TrialRange { first: 5, last: Some(40) })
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
            Command::Plot(ref p) if p.what == What::Y && p.run == [2]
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
            Command::Export(export::Export {
                sample_period: None,
                ..
            })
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
            matches!(cli.command, Command::Export(export::Export { sample_period, .. }) if sample_period == Some(0.001))
        );
        let cli = parse(&["ilc-client", "axis", "create", "--id", "x", "--u-min", "-2"]);
        let Command::Axis(AxisCommand::Create(args)) = cli.command else {
            panic!("axis create parsed as something else")
        };
        assert_eq!(args.params.limits.u_min, Some(-2.0));
    }
}
