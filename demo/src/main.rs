//! `ilc-demo`: everything on loopback in one process — an `ilc-server` with three axes, one
//! simulated eq. 19 linear motor per axis, live progress as the client's `watch` prints it,
//! then the status table and one SVG plot per axis.

use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

use anyhow::Context;
use clap::Parser;
use ilc_core::plant::{OutputNoise, TransferFunction, TrialMode};
use ilc_link::{Link, LinkConfig};
use ilc_plant_sim::{run_axis, LoopOptions, SimDrive};
use ilc_server::{Server, ServerConfig};
use tokio::task::JoinSet;

mod verdict;

/// Three laws side by side on the same motor, reference and noise: (axis id, law).
const AXES: [(&str, &str); 3] = [("frf", "ag-frf"), ("ag", "ag-mfiic"), ("mf", "mfiic")];

const CHIRP: &str =
    "{ kind = \"chirp\", amplitude = 1.0, f0 = 0.0, f1 = 100.0, n = 2000, sample_period = 0.001 }";

/// The safety envelope every demo axis runs with, as a motor would (README.md, "Before
/// connecting a motor"). Eq. 19's learned input for this chirp reaches |u| ≈ 5.5 and a slew
/// of ≈ 3.4 (6.6 and 4.2 for MFIIC at A = 0.1), and the first update changes u by an RMS of
/// 1.7: limits just above that, so they guard without bending what the laws learn.
const SAFETY: &str =
    "limits = { u_min = -10.0, u_max = 10.0, max_slew = 6.0, max_change_rms = 2.0 }\n\
     guard = { diverge_factor = 10.0, abort_rms = 5.0 }";

#[derive(Parser)]
#[command(version, about)]
struct Cli {
    /// Trials per axis
    #[arg(long, default_value_t = 200)]
    trials: u64,
    /// Standard deviation A of the output noise
    #[arg(long, default_value_t = 0.1)]
    noise: f64,
    /// Milliseconds between trials of one axis (0: as fast as possible)
    #[arg(long, default_value_t = 10)]
    period_ms: u64,
    /// Where the plots go
    #[arg(long, default_value = "ilc-demo-out")]
    out: PathBuf,
    /// Serve the live dashboard while the demo runs, and keep it up after it (Ctrl-C stops)
    #[arg(long)]
    dashboard: bool,
    /// The dashboard's HTTP address, with --dashboard
    #[arg(long, value_name = "ADDR:PORT", default_value = ilc_client::dashboard::DEFAULT_LISTEN)]
    dashboard_http: std::net::SocketAddr,
}

#[tokio::main(flavor = "multi_thread")]
async fn main() -> anyhow::Result<()> {
    ilc_link::logging::init(tracing::Level::WARN);
    let cli = Cli::parse();
    let state = tempfile::tempdir().context("creating a state directory")?;
    let mut text = format!(
        "namespace = \"ilc-demo\"\nstate_dir = \"{}\"\n[zenoh]\nmode = \"peer\"\nlisten = [\"tcp/127.0.0.1:0\"]\n",
        state.path().display()
    );
    for (id, law) in AXES {
        text +=
            &format!("\n[[axis]]\nid = \"{id}\"\nlaw = \"{law}\"\nreference = {CHIRP}\n{SAFETY}\n");
    }
    let config = ServerConfig::parse(&text, state.path()).map_err(anyhow::Error::msg)?;
    let server = Server::start(config).await.context("starting the server")?;
    let endpoint = server
        .locators()
        .first()
        .cloned()
        .context("the server listens nowhere")?;
    println!(
        "ilc-server listening on {endpoint}; {} trials per axis, noise A = {}",
        cli.trials, cli.noise
    );

    let link = Arc::new(
        Link::open(LinkConfig {
            namespace: "ilc-demo".into(),
            ..LinkConfig::client(&endpoint)
        })
        .await?,
    );
    let dashboard = if cli.dashboard {
        let dashboard =
            ilc_client::dashboard::Dashboard::start(link.clone(), cli.dashboard_http, false)
                .await?;
        println!("dashboard on {}", dashboard.url());
        Some(dashboard)
    } else {
        None
    };
    let options = LoopOptions {
        until_trial: Some(cli.trials),
        pace: (cli.period_ms > 0).then(|| Duration::from_millis(cli.period_ms)),
        ..LoopOptions::default()
    };
    // Subscribed before any plant starts, so every trial and every plant=online line shows.
    let mut watch = ilc_client::watch::subscribe(&link, None).await?;
    let mut plants = JoinSet::new();
    for (seed, (axis, _)) in AXES.iter().enumerate() {
        let drive = SimDrive::new(
            TransferFunction::linear_motor(),
            TrialMode::Periodic,
            OutputNoise::new(cli.noise, seed as u64),
        )?;
        let (link, options) = (link.clone(), options.clone());
        plants.spawn(async move { run_axis(&link, axis, drive, &options).await });
    }
    let summaries = follow(&mut watch, plants).await?;
    drop(watch);
    for summary in summaries {
        println!("{summary}");
    }

    let rows = ilc_client::status::survey(&link, None).await?;
    println!(
        "\n{}",
        ilc_client::status::render(&rows, ilc_client::format::now_ms())
    );
    std::fs::create_dir_all(&cli.out).with_context(|| format!("creating {}", cli.out.display()))?;
    // One plot per axis and all three overlaid, each with the noise floor A.
    let floor = (cli.noise > 0.0).then_some(cli.noise);
    let mut all = Vec::new();
    for status in rows.iter().filter_map(|row| row.status.as_ref()) {
        let config = ilc_client::export::fetch_config(&link, &status.id).await?;
        all.push(ilc_client::plot::AxisTrials {
            axis: status.id.clone(),
            run: None,
            task: None,
            law: status.law.clone(),
            reference: ilc_client::plot::describe_reference(&config.reference),
            units: config.units.clone(),
            records: ilc_client::history::fetch(&link, &status.id, 1, None).await?,
        });
    }
    let options = ilc_client::plot::RmsOptions {
        floor,
        ..Default::default()
    };
    let plots = all
        .iter()
        .map(|a| (a.axis.clone(), std::slice::from_ref(a)))
        .chain([("all".to_string(), &all[..])]);
    for (name, axes) in plots {
        let path = cli.out.join(format!("{name}.svg"));
        ilc_client::plot::write_svg(&path, &ilc_client::plot::render_svg(axes, &options)?)?;
        println!("plot: {}", path.display());
    }
    // The verdict last, where a reader's eye lands.
    println!();
    for axis in &all {
        if let Some(line) = verdict::line(&axis.axis, &axis.law, &axis.records, floor) {
            println!("{line}");
        }
    }
    if let Some(dashboard) = dashboard {
        println!("\ndashboard still on {} (Ctrl-C stops)", dashboard.url());
        tokio::select! {
            done = dashboard.serve() => done?,
            _ = tokio::signal::ctrl_c() => {}
        }
    }
    if let Ok(link) = Arc::try_unwrap(link) {
        link.close().await?;
    }
    server.shutdown().await?;
    Ok(())
}

/// How long the watch waits, after the last plant is done, for every plant=offline line.
const OFFLINE_GRACE: Duration = Duration::from_secs(2);

/// Prints the watch's lines until every plant is done and has gone offline (or
/// [`OFFLINE_GRACE`] has passed), then returns the plants' summaries in the order they ended.
///
/// A plant's offline line is held until its last trial's line is printed: the server
/// publishes a trial's progress after it has answered the plant, so the plant can finish and
/// drop its token before that line arrives.
async fn follow(
    watch: &mut ilc_client::watch::Watch,
    mut plants: JoinSet<Result<ilc_plant_sim::Summary, ilc_plant_sim::Error>>,
) -> anyhow::Result<Vec<ilc_plant_sim::Summary>> {
    use ilc_client::watch::Kind;
    let mut summaries: Vec<ilc_plant_sim::Summary> = Vec::new();
    // Each axis's last trial line printed, and its offline line while it waits for that.
    let mut shown: HashMap<String, u64> = HashMap::new();
    let mut waiting: BTreeMap<String, String> = BTreeMap::new();
    let mut offline = BTreeSet::new();
    let mut grace: Option<tokio::time::Instant> = None;
    loop {
        // Offline lines whose plant's last trial has been printed.
        let ready: Vec<String> = waiting
            .keys()
            .filter(|axis| {
                let last = summaries
                    .iter()
                    .find(|s| &s.axis == *axis)
                    .and_then(|s| s.trials.map(|(_, last)| last));
                last.is_some_and(|last| shown.get(*axis).is_some_and(|&k| k >= last))
            })
            .cloned()
            .collect();
        for axis in ready {
            if let Some(text) = waiting.remove(&axis) {
                println!("{text}");
            }
        }
        if grace.is_some() && offline.len() == AXES.len() && waiting.is_empty() {
            return Ok(summaries);
        }
        tokio::select! {
            done = plants.join_next(), if grace.is_none() => match done {
                Some(summary) => summaries.push(summary.context("a plant task failed")??),
                None => grace = Some(tokio::time::Instant::now() + OFFLINE_GRACE),
            },
            line = watch.next() => {
                let line = line.context("the progress stream ended before the plants did")?;
                match &line.kind {
                    Kind::Plant { axis, online: false } => {
                        offline.insert(axis.clone());
                        waiting.insert(axis.clone(), line.text);
                        continue;
                    }
                    Kind::Trial { axis, iteration } => {
                        shown.insert(axis.clone(), *iteration);
                    }
                    _ => {}
                }
                println!("{}", line.text);
            }
            () = tokio::time::sleep_until(grace.unwrap_or_else(tokio::time::Instant::now)), if grace.is_some() => {
                // What did not come in time is printed as it is.
                for text in waiting.values() {
                    println!("{text}");
                }
                return Ok(summaries);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    /// Every flag and subcommand says what it is for in `--help`.
    #[test]
    fn every_flag_and_subcommand_has_a_description() {
        let missing = ilc_link::undescribed(&<super::Cli as clap::CommandFactory>::command());
        assert!(missing.is_empty(), "no description in --help: {missing:?}");
    }
}
