//! `ilc-client`: look at and administer the axes of an ILC trial server.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use clap::{Args, CommandFactory, FromArgMatches, Parser, Subcommand};
use ilc_client::{axis, connect, export, format, history, plot, status, watch};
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
    /// One row per axis: law, iteration, last and best E_rms, E1/E2/E3, plant, last seen
    Status {
        /// Only this axis
        #[arg(long)]
        axis: Option<String>,
        /// JSON (an array of axis statuses) instead of the table
        #[arg(long)]
        json: bool,
    },
    /// Print one line per trial as the server reports progress (Ctrl-C stops)
    Watch {
        /// Only this axis
        #[arg(long)]
        axis: Option<String>,
        /// Exit after this many trial lines
        #[arg(long, value_name = "N")]
        count: Option<u64>,
    },
    /// Per-trial records of one axis
    History {
        #[arg(long)]
        axis: String,
        /// First trial [default: 1]
        #[arg(long, default_value_t = 1)]
        from: u64,
        /// Last trial [default: the latest]
        #[arg(long)]
        to: Option<u64>,
        /// CSV with a header row instead of the table
        #[arg(long)]
        csv: bool,
    },
    /// SVG plot of E_rms against trial (log y; the noise-free error too when known)
    Plot {
        #[arg(long)]
        axis: String,
        #[arg(short, long, value_name = "FILE.svg")]
        output: PathBuf,
    },
    /// The learned input of one axis as CSV (`k,u`)
    Export {
        #[arg(long)]
        axis: String,
        /// Write to this file instead of stdout
        #[arg(short, long, value_name = "FILE")]
        output: Option<PathBuf>,
    },
    /// Create or reset an axis
    #[command(subcommand)]
    Axis(AxisCommand),
}

#[derive(Subcommand)]
enum AxisCommand {
    /// Create an axis from flags, a TOML file, or both (flags win)
    Create(Box<CreateArgs>),
    /// Forget an axis's learning and start again from iteration 1
    Reset {
        #[arg(long)]
        axis: String,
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
    #[command(flatten)]
    params: axis::AxisParams,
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
                None => axis::AxisParams::default(),
            };
            Some(axis::build_config(&axis::merge(args.params.clone(), file))?)
        }
        _ => None,
    };
    let link = connect::open(connect::config(cli.link))
        .await
        .context("cannot reach the ILC server")?;
    match cli.command {
        Command::Status { axis, json } => {
            let statuses = status::fetch(&link, axis.as_deref()).await?;
            if json {
                print!("{}", status::render_json(&statuses));
            } else {
                print!("{}", status::render(&statuses, format::now_ms()));
            }
        }
        Command::Watch { axis, count } => {
            tokio::select! {
                done = watch::run(&link, axis.as_deref(), count) => done?,
                _ = tokio::signal::ctrl_c() => {}
            }
        }
        Command::History {
            axis,
            from,
            to,
            csv,
        } => {
            let records = history::fetch(&link, &axis, from, to).await?;
            if csv {
                print!("{}", history::render_csv(&records)?);
            } else {
                print!("{}", history::render_table(&records));
            }
        }
        Command::Plot { axis, output } => {
            let records = history::fetch(&link, &axis, 1, None).await?;
            plot::write_svg(&output, &plot::render_svg(&axis, &records)?)?;
            println!(
                "axis {axis}: plotted {} trials to {}",
                records.len(),
                output.display()
            );
        }
        Command::Export { axis, output } => {
            let input = export::fetch(&link, &axis).await?;
            let text = export::render_csv(&input)?;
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
            let config = create.expect("built above");
            let status = axis::create(&link, config).await?;
            if args.json {
                print!("{}", status::render_json(std::slice::from_ref(&status)));
            } else {
                println!("{}", axis::created_line(&status));
            }
        }
        Command::Axis(AxisCommand::Reset { axis }) => {
            println!("{}", axis::reset_line(&axis::reset(&link, &axis).await?));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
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
}
