//! The dashboard under a line's load: 64 axes at 100 trials/s in total, the overview open in
//! headless Chromium, then one axis's page.
//!
//! ```text
//! cargo bench -p ilc-tests --bench dashboard --profile dev
//! cargo bench -p ilc-tests --bench dashboard --profile dev -- --seconds 60 --axes 64 --rate 100
//! ```
//!
//! Prints the `ilc-client dashboard` process's CPU (user + system time from
//! `/proc/<pid>/stat` over the measured window, as a share of one core), the trial rate it
//! saw (from the server's status before and after), and the longest task that blocked each
//! page's main thread (the browser's Long Tasks API, which reports tasks over 50 ms), each
//! beside its target, met or MISSED. The binaries are the workspace's dev build, which the
//! tests use; a release build would do better.
//!
//! Beside them, to tell the page's own work from the machine's: Chromium's main-thread time
//! over the window (DevTools `Performance.getMetrics`: script, style, layout, and their mean
//! per frame), and every animation frame over 50 ms with its split (the Long Animation Frames
//! API). `--drop-caches` (root) empties the kernel's page cache every 5 s while measuring, as a
//! build beside the dashboard does by filling it: the frames that then take over 50 ms spend
//! it in style and layout that otherwise take 3 ms, with almost no script. `--renice -10`
//! runs Chromium ahead of other work on the machine (a build beside it, say): a long task
//! that goes away then was a wait for a core, not the page's own work.

use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use clap::Parser;
use ilc_tests::browser::Browser;
use ilc_tests::{axis_toml, Proc, Rig};
use serde_json::json;

#[derive(Parser)]
struct Args {
    /// Axes, each with a simulated plant.
    #[arg(long, default_value_t = 64)]
    axes: usize,
    /// Trials per second over all axes.
    #[arg(long, default_value_t = 100.0)]
    rate: f64,
    /// Samples per trial.
    #[arg(long, default_value_t = 500)]
    n: usize,
    /// Seconds measured on each page, after a warm-up of 5 s.
    #[arg(long, default_value_t = 30)]
    seconds: u64,
    /// Empty the kernel's page cache every 5 s while measuring (needs root).
    #[arg(long)]
    drop_caches: bool,
    /// Run Chromium's processes at this nice value (−20…19; below 0 needs root), to tell a
    /// page that works long from one that waits for a core.
    #[arg(long, allow_hyphen_values = true, value_parser = clap::value_parser!(i32).range(-20..=19))]
    renice: Option<i32>,
    /// Passed by `cargo bench`; ignored.
    #[arg(long, hide = true)]
    bench: bool,
}

/// The dashboard process's share of one core.
const CPU_TARGET: f64 = 0.05;
/// The longest a page's main thread may be blocked, ms.
const LONG_TASK_TARGET_MS: f64 = 50.0;
const WARMUP: Duration = Duration::from_secs(5);

/// Records every animation frame over 50 ms (Chromium's Long Animation Frames API) with the
/// split of its time: scripts (each with its entry point), style and layout, and the rest.
const LOAF_OBSERVER: &str = r#"
window.benchFrames = [];
new PerformanceObserver(list => {
  for (const e of list.getEntries()) {
    if (e.duration <= 50) continue;
    const scripts = e.scripts.map(s => ({
      invoker: s.invoker, ms: Math.round(s.duration), layout_ms: Math.round(s.forcedStyleAndLayoutDuration),
      src: (s.sourceURL || '').split('/').pop() + ':' + (s.sourceFunctionName || ''),
    }));
    const script_ms = scripts.reduce((a, s) => a + s.ms, 0);
    window.benchFrames.push({
      ms: Math.round(e.duration), blocking_ms: Math.round(e.blockingDuration),
      script_ms, render_ms: e.renderStart ? Math.round(e.startTime + e.duration - e.renderStart) : 0,
      style_layout_ms: e.styleAndLayoutStart ? Math.round(e.startTime + e.duration - e.styleAndLayoutStart) : 0,
      scripts,
    });
  }
}).observe({ type: 'long-animation-frame' });
"#;

#[tokio::main(flavor = "multi_thread")]
async fn main() -> Result<()> {
    let args = Args::parse();
    let ids: Vec<String> = (0..args.axes).map(|i| format!("ax{i:02}")).collect();
    let toml: String = ids
        .iter()
        .map(|id| axis_toml(id, "ag-mfiic", args.n))
        .collect();
    let rig = Rig::new(&toml)?;
    let _server = rig.start_server()?;
    let dashboard =
        Proc::spawn(rig.command("ilc-client", &["dashboard", "--http", "127.0.0.1:0"]))?;
    let line = dashboard.wait_for_line("dashboard on http://", Duration::from_secs(60))?;
    let url = line
        .split_whitespace()
        .last()
        .context("no URL in the dashboard's line")?
        .to_string();
    // One plant process for every axis, each axis a trial every axes/rate seconds.
    let period_ms = (1000.0 * args.axes as f64 / args.rate).round() as u64;
    let mut plant_args = vec!["sim".to_string(), "--noise".into(), "0.01".into()];
    for id in &ids {
        plant_args.extend(["--axis".into(), id.clone()]);
    }
    plant_args.extend(["--trials".into(), "1000000".into()]);
    plant_args.extend(["--period-ms".into(), period_ms.to_string()]);
    let plant_args: Vec<&str> = plant_args.iter().map(String::as_str).collect();
    let _plants = Proc::spawn(rig.command("ilc-plant-sim", &plant_args))?;

    let browser = Browser::start().await?;
    if let Some(nice) = args.renice {
        renice(&browser, nice)?;
    }
    let c = browser.client();
    let measured = Duration::from_secs(args.seconds);
    println!(
        "{} axes, N = {}, asked for {:.0} trials/s in total (a trial every {period_ms} ms per axis); \
         {} s measured per page after {} s",
        args.axes,
        args.n,
        args.rate,
        args.seconds,
        WARMUP.as_secs()
    );
    println!(
        "{:<52} {:>10} {:>10}  verdict",
        "figure", "measured", "target"
    );
    for (page, path) in [
        ("overview", String::new()),
        ("axis page", format!("axis/{}", ids[0])),
    ] {
        c.goto(&format!("{url}{path}")).await?;
        tokio::time::sleep(WARMUP).await;
        c.execute("window.dashboard.longTasks = []", Vec::new())
            .await?;
        c.execute(LOAF_OBSERVER, Vec::new()).await?;
        browser.devtools("Performance.enable", json!({})).await?;
        let metrics_before = page_metrics(&browser).await?;
        let trials_before = trials(&rig)?;
        let cpu_before = cpu_seconds(dashboard.child.id())?;
        let start = Instant::now();
        if args.drop_caches {
            drop_caches_for(measured).await?;
        } else {
            tokio::time::sleep(measured).await;
        }
        let cpu = (cpu_seconds(dashboard.child.id())? - cpu_before) / start.elapsed().as_secs_f64();
        let rate = (trials(&rig)? - trials_before) as f64 / start.elapsed().as_secs_f64();
        let long = c
            .execute("return window.dashboard.longTasks || []", Vec::new())
            .await?;
        let longest = long
            .as_array()
            .into_iter()
            .flatten()
            .filter_map(|v| v.as_f64())
            .fold(0.0, f64::max);
        let work = page_metrics(&browser).await?.since(&metrics_before);
        println!(
            "  the {page}'s main thread: busy {:.2} % of the time (script {:.2} %, style {:.2} %, \
             layout {:.2} %); {:.0} style recalcs of {:.2} ms and {:.0} layouts of {:.2} ms on average",
            100.0 * work.task / work.wall,
            100.0 * work.script / work.wall,
            100.0 * work.style / work.wall,
            100.0 * work.layout / work.wall,
            work.styles,
            1e3 * work.style / work.styles.max(1.0),
            work.layouts,
            1e3 * work.layout / work.layouts.max(1.0),
        );
        let frames = c
            .execute("return window.benchFrames || []", Vec::new())
            .await?;
        for f in frames.as_array().into_iter().flatten() {
            println!("  long frame on the {page}: {f}");
        }
        row(
            &format!("trials/s, {page} open"),
            rate,
            args.rate * 0.9,
            true,
        );
        row(
            &format!("dashboard CPU, % of a core, {page} open"),
            100.0 * cpu,
            100.0 * CPU_TARGET,
            false,
        );
        row(
            &format!("longest main-thread task on the {page}, ms"),
            longest,
            LONG_TASK_TARGET_MS,
            false,
        );
    }
    let errors = browser.console_errors().await?;
    if !errors.is_empty() {
        bail!("console errors: {errors:?}");
    }
    browser.close().await
}

/// Sets the nice value of every process of `browser` (those whose command line names its
/// profile directory: Chromium and its helpers, started by then).
fn renice(browser: &Browser, nice: i32) -> Result<()> {
    let profile = browser.profile_dir();
    let profile = profile.to_string_lossy();
    let mut pids = Vec::new();
    for entry in std::fs::read_dir("/proc")? {
        let pid = entry?.file_name().to_string_lossy().to_string();
        if !pid.bytes().all(|b| b.is_ascii_digit()) {
            continue;
        }
        let cmdline = std::fs::read(format!("/proc/{pid}/cmdline")).unwrap_or_default();
        if String::from_utf8_lossy(&cmdline).contains(profile.as_ref()) {
            pids.push(pid);
        }
    }
    if pids.is_empty() {
        bail!("no process names the browser's profile {profile}");
    }
    let status = std::process::Command::new("renice")
        .args(["-n", &nice.to_string(), "-p"])
        .args(&pids)
        .stdout(std::process::Stdio::null())
        .status()
        .context("running renice")?;
    if !status.success() {
        bail!("renice -n {nice} of the browser's processes failed ({status})");
    }
    println!("Chromium's {} processes run at nice {nice}", pids.len());
    Ok(())
}

/// Empties the page cache every 5 s for `how_long` (`sync`, then `echo 3 >
/// /proc/sys/vm/drop_caches`).
async fn drop_caches_for(how_long: Duration) -> Result<()> {
    let end = Instant::now() + how_long;
    while Instant::now() < end {
        tokio::time::sleep(Duration::from_secs(5).min(end - Instant::now())).await;
        std::process::Command::new("sync")
            .status()
            .context("running sync")?;
        std::fs::write("/proc/sys/vm/drop_caches", "3")
            .context("writing /proc/sys/vm/drop_caches (--drop-caches needs root)")?;
    }
    Ok(())
}

/// Chromium's cumulative main-thread figures for the page (DevTools `Performance.getMetrics`),
/// seconds and counts.
struct PageMetrics {
    wall: f64,
    task: f64,
    script: f64,
    style: f64,
    layout: f64,
    styles: f64,
    layouts: f64,
}

impl PageMetrics {
    fn since(&self, before: &PageMetrics) -> PageMetrics {
        PageMetrics {
            wall: self.wall - before.wall,
            task: self.task - before.task,
            script: self.script - before.script,
            style: self.style - before.style,
            layout: self.layout - before.layout,
            styles: self.styles - before.styles,
            layouts: self.layouts - before.layouts,
        }
    }
}

async fn page_metrics(browser: &Browser) -> Result<PageMetrics> {
    let reply = browser
        .devtools("Performance.getMetrics", json!({}))
        .await?;
    let metric = |name: &str| -> Result<f64> {
        reply["metrics"]
            .as_array()
            .into_iter()
            .flatten()
            .find(|m| m["name"] == name)
            .and_then(|m| m["value"].as_f64())
            .with_context(|| format!("no {name} in Performance.getMetrics: {reply}"))
    };
    Ok(PageMetrics {
        wall: metric("Timestamp")?,
        task: metric("TaskDuration")?,
        script: metric("ScriptDuration")?,
        style: metric("RecalcStyleDuration")?,
        layout: metric("LayoutDuration")?,
        styles: metric("RecalcStyleCount")?,
        layouts: metric("LayoutCount")?,
    })
}

/// A figure, its target, and whether it meets it (`at_least`: the target is a floor).
fn row(what: &str, value: f64, target: f64, at_least: bool) {
    let met = if at_least {
        value >= target
    } else {
        value < target
    };
    let bound = if at_least { "≥" } else { "<" };
    println!(
        "{what:<52} {value:>10.2} {bound}{target:>9.2}  {}",
        if met { "met" } else { "MISSED" }
    );
}

/// Trials done over every axis, from the server.
fn trials(rig: &Rig) -> Result<u64> {
    let out = rig.client(&["status", "--json"])?;
    let all: serde_json::Value = serde_json::from_str(&out)?;
    Ok(all
        .as_array()
        .context("status is not a list")?
        .iter()
        .filter_map(|s| s["iteration"].as_u64())
        .sum())
}

/// User + system CPU seconds of a process so far (`/proc/<pid>/stat` fields 14 and 15).
fn cpu_seconds(pid: u32) -> Result<f64> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat"))?;
    // The command name (field 2) may hold spaces; the fields after it are plain.
    let after = stat.rsplit_once(')').context("no ) in /proc/<pid>/stat")?.1;
    let fields: Vec<&str> = after.split_whitespace().collect();
    let ticks: f64 = fields[11].parse::<f64>()? + fields[12].parse::<f64>()?;
    // USER_HZ is 100 on every Linux this runs on (sysconf(_SC_CLK_TCK)).
    Ok(ticks / 100.0)
}
