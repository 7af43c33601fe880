//! `ilc-client plot`: E_rms against trial of axes and runs, or one trial's u, e or y.

use std::path::PathBuf;

use clap::Args;
use ilc_client::{export, history, plot, signals, status, tasks};
use ilc_link::Link;

use super::{Run, Running};

#[derive(Args)]
pub struct Plot {
    /// The axis, or several separated by commas, overlaid in one plot (one for u, e, y)
    #[arg(long, value_delimiter = ',', required = true)]
    pub axis: Vec<String>,
    /// rms: E_rms per trial; u, e or y: trial K's input (limits dashed, the samples they
    /// bind marked), error e = r - y or output y over r, against time, from the signals
    /// the server kept
    #[arg(long, value_enum, default_value = "rms")]
    pub what: plot::What,
    /// The trial (iteration) whose u, e or y is plotted
    #[arg(long, value_name = "K")]
    pub trial: Option<u64>,
    /// The run (see `axis runs`) [default: the run in progress]; for rms several,
    /// separated by commas, each its own line (also spelt --runs)
    #[arg(long, alias = "runs", value_delimiter = ',', value_name = "R")]
    pub run: Vec<u64>,
    /// Only trials A to B, both included (`A..`: from A on); for rms
    #[arg(long, value_name = "A..B")]
    pub trials: Option<plot::TrialRange>,
    /// Trials on a log scale; for rms
    #[arg(long)]
    pub log_x: bool,
    /// The noise floor A (the output noise's standard deviation): a dashed line at
    /// E_rms = A [default: none drawn]
    #[arg(long, value_name = "A")]
    pub floor: Option<f64>,
    /// Only the trials of this task (see `axis task list`), of every axis plotted; for rms
    #[arg(long, value_name = "NAME")]
    pub task: Option<String>,
    /// The SVG file to write
    #[arg(short, long, value_name = "FILE.svg")]
    pub output: PathBuf,
}

impl Plot {
    /// The flags that go with `--what`, then the plot they ask for.
    pub fn check(self: Box<Self>) -> anyhow::Result<Box<dyn Run>> {
        plot::check_floor_and_axes(&self.axis, self.floor)?;
        let request = plot::Request {
            trial: self.trial,
            runs: self.run.clone(),
            floor: self.floor,
            trials: self.trials,
            log_x: self.log_x,
        };
        plot::check_what(self.what, &self.axis, &request)?;
        if let Some(task) = &self.task {
            if self.what != plot::What::Rms {
                anyhow::bail!(
                    "--task goes with --what rms; --what {} plots the one trial --trial names, \
                     of whichever task it ran",
                    self.what
                );
            }
            tasks::check_name(task)?;
        }
        Ok(match (self.what, self.trial, &self.axis[..]) {
            (what @ (plot::What::U | plot::What::E | plot::What::Y), Some(trial), [axis]) => {
                Box::new(TrialPlot {
                    axis: axis.clone(),
                    what,
                    trial,
                    run: self.run.first().copied(),
                    output: self.output,
                })
            }
            // rms: check_what refused u, e and y without one axis and a trial.
            _ => self,
        })
    }
}

/// E_rms per trial: every axis, each of its runs a curve.
impl Run for Plot {
    fn run(self: Box<Self>, link: Link) -> Running {
        Box::pin(async move {
            let runs: Vec<Option<u64>> = match self.run[..] {
                [] => vec![None],
                _ => self.run.iter().copied().map(Some).collect(),
            };
            let (from, to) = self.trials.map_or((1, None), |t| (t.first, t.last));
            let mut curves = Vec::with_capacity(self.axis.len() * runs.len());
            for id in &self.axis {
                let config = export::fetch_config(&link, id).await?;
                let mut reference = plot::describe_reference(&config.reference);
                let mut only = None;
                if let Some(task) = &self.task {
                    let status = status::fetch(&link, Some(id)).await?.remove(0);
                    let found = tasks::find(&status, task)?.id;
                    // The definition holds the first task's reference only.
                    if found != 0 {
                        reference.clear();
                    }
                    only = Some(found);
                }
                for &run in &runs {
                    let mut records = history::fetch_run(&link, id, run, from, to).await?;
                    records.retain(|r| only.is_none_or(|task| r.task == task));
                    curves.push(plot::AxisTrials {
                        axis: id.clone(),
                        run,
                        task: self.task.clone(),
                        law: config.law.name().to_string(),
                        reference: reference.clone(),
                        units: config.units.clone(),
                        records,
                    });
                }
            }
            let options = plot::RmsOptions {
                floor: self.floor,
                trials: self.trials,
                log_x: self.log_x,
            };
            plot::write_svg(&self.output, &plot::render_svg(&curves, &options)?)?;
            for c in &curves {
                let run = c.run.map(|k| format!(" run {k}")).unwrap_or_default();
                let task = c
                    .task
                    .as_ref()
                    .map(|t| format!(" task {t}"))
                    .unwrap_or_default();
                println!(
                    "axis {}{run}{task}: plotted {} trials to {}",
                    c.axis,
                    c.records.len(),
                    self.output.display()
                );
            }
            Ok(())
        })
    }
}

/// One trial's u, e or y against time.
struct TrialPlot {
    axis: String,
    what: plot::What,
    trial: u64,
    run: Option<u64>,
    output: PathBuf,
}

impl Run for TrialPlot {
    fn run(self: Box<Self>, link: Link) -> Running {
        Box::pin(async move {
            let (axis, trial) = (&self.axis, self.trial);
            let s = signals::fetch_signals(&link, axis, self.run, trial).await?;
            let config = export::fetch_config(&link, axis).await?;
            let svg = plot::trial_svg(&s, self.what, &plot::Definition::from(&config))?;
            plot::write_svg(&self.output, &svg)?;
            println!(
                "axis {axis}: plotted {} of trial {trial} (run {}) to {}",
                self.what,
                s.run,
                self.output.display()
            );
            Ok(())
        })
    }
}
