//! `ilc-repro`: runs the paper's study (or a scenario file) and writes tables, CSVs and figures.

use std::io::Write;
use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result};
use clap::Parser;
use ilc_repro::scenario::Scenario;
use ilc_repro::{figures, output, study, tables};
use indicatif::{ProgressBar, ProgressStyle};

/// Reproduce the paper's study: laws × chirps × noise levels on the simulated linear motor.
#[derive(Debug, Parser)]
#[command(version, long_about = long_about())]
struct Args {
    /// Folder for mrms.csv, mrms_seeds.csv, rms.csv, gains.csv, the SVG figures and the
    /// scenario.toml that was run.
    #[arg(long, default_value = "repro-out")]
    out: PathBuf,
    /// A TOML study description (see repro/scenarios/); default: the paper's study.
    #[arg(long)]
    scenario: Option<PathBuf>,
    /// Noise realisations per setting; tables show the seed mean and spread.
    #[arg(long)]
    seeds: Option<u32>,
    /// Trials per run (stages reaching past it end there).
    #[arg(long)]
    trials: Option<u64>,
    /// Laws to run, by name: the scenario's own, or presets mfiic, nliic, ag-mfiic, ag-frf,
    /// ag-lifted.
    #[arg(long, value_delimiter = ',')]
    laws: Option<Vec<String>>,
}

/// `--help`'s description, its default laws from the paper's scenario itself.
fn long_about() -> String {
    format!(
        "Reproduce the paper's study: laws × chirps × noise levels on the simulated linear \
         motor.\n\nWith no arguments: eq. 19 in periodic mode, chirps to 100/1000/10000 Hz, \
         A ∈ {{0.02, 0.1, 0.5, 1}}, the laws {} (nliic with ε = 3·A·√N), 1000 trials, one seed.",
        ilc_repro::scenario::PAPER_LAWS.join(", ")
    )
}

fn main() -> Result<()> {
    let args = Args::parse();
    let started = Instant::now();
    let mut scenario = match &args.scenario {
        Some(path) => Scenario::load(path)?,
        None => Scenario::paper(),
    };
    if let Some(seeds) = args.seeds {
        scenario.seeds = seeds;
    }
    if let Some(trials) = args.trials {
        for note in scenario.set_trials(trials)? {
            eprintln!("note: {note}");
        }
    }
    if let Some(laws) = &args.laws {
        scenario.select_laws(laws)?;
    }
    scenario.validate()?;

    let settings = scenario.settings()?.len() as u64;
    let total = settings * scenario.laws.len() as u64 * u64::from(scenario.seeds) * scenario.trials;
    let bar = ProgressBar::new(total).with_style(
        ProgressStyle::with_template(
            "{spinner} [{elapsed_precise}] {wide_bar} {human_pos}/{human_len} trials ({eta} left)",
        )
        .context("progress bar template")?,
    );
    let study = study::run_study(&scenario, &|trials| bar.inc(trials))?;
    bar.finish_and_clear();
    let study_time = started.elapsed();

    let rows = study.rows();
    let mut written = vec![output::write_scenario(&scenario, &args.out)?];
    written.extend(output::write_csvs(&study, &rows, &args.out)?);
    written.extend(figures::write_figures(&study, &args.out)?);

    let mut report = format!(
        "scenario `{}`: {} settings × {} laws × {} seed(s) × {} trials, {:?} mode\n",
        scenario.name,
        settings,
        scenario.laws.len(),
        scenario.seeds,
        scenario.trials,
        scenario.mode
    );
    report += &tables::render(&study);
    report += "\nwrote:\n";
    for path in &written {
        report += &format!("  {}\n", path.display());
    }
    report += &format!(
        "wall time: {:.2} s ({:.2} s running trials on {} threads)\n",
        started.elapsed().as_secs_f64(),
        study_time.as_secs_f64(),
        rayon::current_num_threads()
    );
    print_report(&report)
}

/// Prints the report; a closed stdout (`| head`) ends the run quietly with the conventional
/// 141, as the other binaries do (ilc_link::pipe), since the files are written already.
fn print_report(report: &str) -> Result<()> {
    match std::io::stdout().lock().write_all(report.as_bytes()) {
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => std::process::exit(141),
        other => other.context("writing the report to stdout"),
    }
}
