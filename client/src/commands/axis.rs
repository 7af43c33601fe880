//! `ilc-client axis …`: create, reset, hold, resume, change the limits of, remove or hand over
//! an axis, list its runs, or add, remove and list its tasks.

use std::io::IsTerminal;
use std::path::PathBuf;

use clap::{Args, Subcommand};
use ilc_client::{axis, limits, status, tasks};
use ilc_link::Link;
use ilc_proto::{AxisConfig, ReferenceSpec};

use super::{ready, Run, Running};

#[derive(Subcommand)]
pub enum AxisCommand {
    /// Create an axis from flags, a TOML file, or both (flags win)
    Create(Box<Create>),
    /// Start an axis again from iteration 1, keeping its trials so far as an archived run
    Reset(Reset),
    /// Stop learning and keep answering with the current input
    Hold(Hold),
    /// Learn again from the next trial of a held axis
    Resume(Resume),
    /// Change an axis's limits and guard, live and stored: only the settings given (and those
    /// --unset names) change; the current input is projected onto the new limits at once
    Limits(Box<limits::LimitsArgs>),
    /// Take an axis out of its server and store, archiving its runs (readable by history
    /// --run); refused while its plant is online
    Remove(Remove),
    /// Give an axis to server NAME: every other server leaves it to NAME from now on (the one
    /// serving it stops), and NAME takes it from its store or its file. NAME must be running
    Handover(Handover),
    /// One row per run of an axis: the archived ones, then the run in progress
    Runs(Runs),
    /// Add, remove or list the tasks of an axis: named references sharing its plant, N and T,
    /// which its plant switches between (`ilc-plant-sim sim --task`)
    #[command(subcommand)]
    Task(TaskCommand),
}

impl AxisCommand {
    pub fn check(self) -> anyhow::Result<Box<dyn Run>> {
        match self {
            AxisCommand::Create(c) => c.check(),
            AxisCommand::Reset(c) => ready(c),
            AxisCommand::Hold(c) => ready(c),
            AxisCommand::Resume(c) => ready(c),
            AxisCommand::Limits(c) => check_limits(*c),
            AxisCommand::Remove(c) => c.check(),
            AxisCommand::Handover(c) => ready(c),
            AxisCommand::Runs(c) => ready(c),
            AxisCommand::Task(c) => c.check(),
        }
    }
}

#[derive(Subcommand)]
pub enum TaskCommand {
    /// Add a task with its own reference (the flags of `axis create`'s reference: a chirp or
    /// --reference-csv), which must have the axis's N and T; its first trial starts from the
    /// law's model of the plant
    Add(Box<AddTask>),
    /// Remove a task (not the one the axis is on); its trials stay in the history
    Remove(RemoveTask),
    /// One row per task: id, name, trials in this run, last and best E_rms, the current one
    List(ListTasks),
}

impl TaskCommand {
    fn check(self) -> anyhow::Result<Box<dyn Run>> {
        match self {
            TaskCommand::Add(c) => c.check(),
            TaskCommand::Remove(c) => {
                tasks::check_name(&c.name)?;
                ready(c)
            }
            TaskCommand::List(c) => ready(c),
        }
    }
}

#[derive(Args)]
pub struct AddTask {
    /// The axis, by id
    #[arg(long)]
    pub axis: String,
    /// The task's name: 1–64 ASCII letters, digits, '-' or '_'
    #[arg(long)]
    pub name: String,
    /// Print the axis's tasks as JSON instead of the table
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub reference: axis::ReferenceFlags,
}

impl AddTask {
    /// The name is checked and the reference resolved (a CSV file read) here.
    fn check(self) -> anyhow::Result<Box<dyn Run>> {
        ilc_proto::validate_axis_id(&self.axis)?;
        tasks::check_name(&self.name)?;
        let reference = tasks::reference(&self.reference.clone().into())?;
        Ok(Box::new(TaskToAdd {
            axis: self.axis,
            name: self.name,
            reference,
            json: self.json,
        }))
    }
}

/// A task to add, its reference resolved.
struct TaskToAdd {
    axis: String,
    name: String,
    reference: ReferenceSpec,
    json: bool,
}

impl Run for TaskToAdd {
    fn run(self: Box<Self>, link: Link) -> Running {
        Box::pin(async move {
            let status = tasks::add(&link, &self.axis, &self.name, self.reference).await?;
            print_tasks(&status, self.json);
            Ok(())
        })
    }
}

fn print_tasks(status: &ilc_proto::AxisStatus, json: bool) {
    if json {
        print!("{}", tasks::render_json(status));
    } else {
        print!("{}", tasks::render(status));
    }
}

#[derive(Args)]
pub struct RemoveTask {
    /// The axis, by id
    #[arg(long)]
    pub axis: String,
    /// The task, by name
    #[arg(long)]
    pub name: String,
    /// Print the axis's tasks as JSON instead of the table
    #[arg(long)]
    pub json: bool,
}

impl Run for RemoveTask {
    fn run(self: Box<Self>, link: Link) -> Running {
        Box::pin(async move {
            let status = tasks::remove(&link, &self.axis, &self.name).await?;
            print_tasks(&status, self.json);
            Ok(())
        })
    }
}

#[derive(Args)]
pub struct ListTasks {
    /// The axis, by id
    #[arg(long)]
    pub axis: String,
    /// JSON (an array of task summaries, each with `current`) instead of the table
    #[arg(long)]
    pub json: bool,
}

impl Run for ListTasks {
    fn run(self: Box<Self>, link: Link) -> Running {
        Box::pin(async move {
            let status = status::fetch(&link, Some(&self.axis)).await?.remove(0);
            print_tasks(&status, self.json);
            Ok(())
        })
    }
}

#[derive(Args)]
pub struct Create {
    /// TOML file describing the axis (fields in client/README.md)
    #[arg(long, value_name = "FILE")]
    pub file: Option<PathBuf>,
    /// Print the server's status of the new axis as JSON instead of one line
    #[arg(long)]
    pub json: bool,
    /// The server to create it on, by name, where several serve the namespace; default: the
    /// one whose name sorts first
    #[arg(long, value_name = "NAME")]
    pub server: Option<String>,
    /// Drive trial 1 with this input instead of the reference: a CSV of one value per
    /// reference sample in its last column (what `export` writes), projected onto the limits
    #[arg(long, value_name = "FILE.csv")]
    pub initial_input: Option<PathBuf>,
    #[command(flatten)]
    pub params: axis::AxisFlags,
}

impl Create {
    /// The file and the flags make the axis, and the initial input is read, here.
    fn check(self) -> anyhow::Result<Box<dyn Run>> {
        let file = match &self.file {
            Some(path) => axis::read_file(path)?,
            None => ilc_core::axis::AxisParams::default(),
        };
        let config = axis::build_config(&self.params.over(file))?;
        let initial_input = match &self.initial_input {
            Some(path) => Some(axis::read_initial_input(path, &config)?),
            None => None,
        };
        Ok(Box::new(Built {
            config,
            initial_input,
            server: self.server,
            json: self.json,
        }))
    }
}

/// An axis to create, built and checked.
struct Built {
    config: AxisConfig,
    initial_input: Option<Vec<f64>>,
    server: Option<String>,
    json: bool,
}

impl Run for Built {
    fn run(self: Box<Self>, link: Link) -> Running {
        Box::pin(async move {
            let server = self.server.as_deref();
            let status = axis::create(&link, self.config, self.initial_input, server).await?;
            if self.json {
                print!("{}", status::render_json(std::slice::from_ref(&status)));
            } else {
                println!("{}", axis::created_line(&status));
            }
            Ok(())
        })
    }
}

#[derive(Args)]
pub struct Reset {
    /// The axis, by id
    #[arg(long)]
    pub axis: String,
    /// Reset without asking (needed at a terminal)
    #[arg(long)]
    pub yes: bool,
}

impl Run for Reset {
    fn run(self: Box<Self>, link: Link) -> Running {
        Box::pin(async move {
            let terminal = std::io::stdin().is_terminal();
            if terminal && !self.yes {
                // Only a refusal needs the run number, so only then is it asked for.
                let run = status::fetch(&link, Some(&self.axis)).await?[0].run;
                axis::confirm_reset(&self.axis, run, self.yes, terminal)?;
            }
            let reset = axis::reset(&link, &self.axis).await?;
            println!("{}", axis::reset_line(&reset));
            Ok(())
        })
    }
}

#[derive(Args)]
pub struct Hold {
    /// The axis, by id
    #[arg(long)]
    pub axis: String,
}

impl Run for Hold {
    fn run(self: Box<Self>, link: Link) -> Running {
        Box::pin(async move {
            println!("{}", axis::held_line(&axis::hold(&link, &self.axis).await?));
            Ok(())
        })
    }
}

#[derive(Args)]
pub struct Resume {
    /// The axis, by id
    #[arg(long)]
    pub axis: String,
}

impl Run for Resume {
    fn run(self: Box<Self>, link: Link) -> Running {
        Box::pin(async move {
            let resumed = axis::resume(&link, &self.axis).await?;
            println!("{}", axis::resumed_line(&resumed));
            Ok(())
        })
    }
}

fn check_limits(args: limits::LimitsArgs) -> anyhow::Result<Box<dyn Run>> {
    if args.is_empty() {
        anyhow::bail!("axis limits: give a setting to change (--u-max, …) or --unset");
    }
    ready(args)
}

/// The settings given, applied to what the server has now.
impl Run for limits::LimitsArgs {
    fn run(self: Box<Self>, link: Link) -> Running {
        Box::pin(async move {
            let before = status::fetch(&link, Some(&self.axis)).await?.remove(0);
            let (new_limits, new_guard) = limits::apply((before.limits, before.guard), &self)?;
            let after = limits::set(&link, &self.axis, new_limits, new_guard).await?;
            print!("{}", limits::changed_lines(&before, &after));
            Ok(())
        })
    }
}

#[derive(Args)]
pub struct Remove {
    /// The axis, by id
    #[arg(long)]
    pub axis: String,
    /// Remove without asking (needed at a terminal)
    #[arg(long)]
    pub yes: bool,
}

impl Remove {
    /// At a terminal, --yes is needed before anything is asked of the server.
    fn check(self) -> anyhow::Result<Box<dyn Run>> {
        limits::confirm_remove(&self.axis, self.yes, std::io::stdin().is_terminal())?;
        ready(self)
    }
}

impl Run for Remove {
    fn run(self: Box<Self>, link: Link) -> Running {
        Box::pin(async move {
            let removed = limits::remove(&link, &self.axis).await?;
            println!("{}", limits::removed_line(&removed));
            Ok(())
        })
    }
}

#[derive(Args)]
pub struct Handover {
    /// The axis, by id
    #[arg(long)]
    pub axis: String,
    /// The server to serve the axis, by name
    #[arg(long, value_name = "NAME")]
    pub to: String,
}

impl Run for Handover {
    fn run(self: Box<Self>, link: Link) -> Running {
        Box::pin(async move {
            let handed = axis::handover(&link, &self.axis, &self.to).await?;
            println!("{}", axis::handed_over_line(&handed));
            Ok(())
        })
    }
}

#[derive(Args)]
pub struct Runs {
    /// The axis, by id
    #[arg(long)]
    pub axis: String,
    /// JSON (an array of run summaries) instead of the table
    #[arg(long)]
    pub json: bool,
}

impl Run for Runs {
    fn run(self: Box<Self>, link: Link) -> Running {
        Box::pin(async move {
            let runs = axis::runs(&link, &self.axis).await?;
            if self.json {
                print!("{}", axis::render_runs_json(&runs));
            } else {
                print!("{}", axis::render_runs(&runs));
            }
            Ok(())
        })
    }
}
