//! `ilc-client dashboard` on the real binaries: a server, simulated plants and the dashboard,
//! asked over plain HTTP (what it refuses, and a thousand streams that never read), and
//! driven in headless Chromium (what an operator sees).

use std::io::{BufRead, BufReader, Write};
use std::net::TcpStream;
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use ilc_tests::{axis_toml, Proc, Rig};

/// The server with two axes, and the dashboard in front of it.
struct Lab {
    rig: Rig,
    _server: Proc,
    _dashboard: Proc,
    /// `127.0.0.1:port` of the dashboard.
    addr: String,
}

impl Lab {
    fn start(dashboard_args: &[&str]) -> Result<Lab> {
        let rig = Rig::new(&(axis_toml("a", "ag-mfiic", 500) + &axis_toml("b", "ag-frf", 500)))?;
        let server = rig.start_server()?;
        let mut args = vec!["dashboard", "--http", "127.0.0.1:0"];
        args.extend_from_slice(dashboard_args);
        let dashboard = Proc::spawn(rig.command("ilc-client", &args))?;
        let line = dashboard.wait_for_line("dashboard on http://", Duration::from_secs(30))?;
        let addr = line
            .rsplit("http://")
            .next()
            .and_then(|rest| rest.strip_suffix('/'))
            .with_context(|| format!("no address in {line:?}"))?
            .to_string();
        Ok(Lab {
            rig,
            _server: server,
            _dashboard: dashboard,
            addr,
        })
    }

    /// A simulated plant for `axis`: `trials` trials, `period_ms` apart.
    fn plant(&self, axis: &str, trials: u64, period_ms: u64) -> Result<Proc> {
        let (trials, period) = (trials.to_string(), period_ms.to_string());
        let args = [
            "sim",
            "--axis",
            axis,
            "--noise",
            "0.01",
            "--trials",
            &trials,
            "--period-ms",
            &period,
        ];
        Proc::spawn(self.rig.command("ilc-plant-sim", &args))
    }

    fn get(&self, path: &str) -> Result<(u16, String)> {
        get(&self.addr, path)
    }

    fn json(&self, path: &str) -> Result<serde_json::Value> {
        let (status, body) = self.get(path)?;
        if status != 200 {
            bail!("GET {path}: {status} {body}");
        }
        Ok(serde_json::from_str(&body)?)
    }
}

/// One request to the dashboard: (status, body).
fn request(addr: &str, method: &str, path: &str) -> Result<(u16, String)> {
    ilc_tests::http::request(addr, method, path, Duration::from_secs(30))
        .with_context(|| format!("{method} {path}"))
}

fn get(addr: &str, path: &str) -> Result<(u16, String)> {
    request(addr, "GET", path)
}

/// Opens `/api/events` and returns the reader once the headers are in.
fn open_stream(addr: &str) -> Result<BufReader<TcpStream>> {
    let mut stream = TcpStream::connect(addr)?;
    stream.set_read_timeout(Some(Duration::from_secs(30)))?;
    write!(stream, "GET /api/events HTTP/1.1\r\nHost: {addr}\r\n\r\n")?;
    let mut reader = BufReader::new(stream);
    let mut line = String::new();
    reader.read_line(&mut line)?;
    if !line.contains(" 200 ") {
        bail!("GET /api/events: {line:?}");
    }
    Ok(reader)
}

/// Reads the stream until an event named `name` comes, and returns its data.
fn next_event(reader: &mut BufReader<TcpStream>, name: &str) -> Result<String> {
    let mut current = String::new();
    let deadline = Instant::now() + Duration::from_secs(30);
    while Instant::now() < deadline {
        let mut line = String::new();
        if reader.read_line(&mut line)? == 0 {
            bail!("the event stream ended");
        }
        let line = line.trim_end();
        if let Some(event) = line.strip_prefix("event: ") {
            current = event.to_string();
        } else if let Some(data) = line.strip_prefix("data: ") {
            if current == name {
                return Ok(data.to_string());
            }
        }
    }
    bail!("no {name} event within 30 s")
}

#[test]
fn what_the_dashboard_does_not_know_is_404_and_a_thousand_idle_streams_stop_nobody() -> Result<()> {
    let lab = Lab::start(&[])?;
    let (status, page) = lab.get("/")?;
    assert_eq!(status, 200);
    assert!(page.contains("/assets/overview.js"), "{page}");
    let overview = lab.json("/api/overview")?;
    let ids: Vec<&str> = overview["axes"]
        .as_array()
        .context("axes")?
        .iter()
        .filter_map(|t| t["id"].as_str())
        .collect();
    assert_eq!(ids, ["a", "b"]);
    assert_eq!(overview["admin"], false);

    // Unknown paths and any query string: 404, a page for pages and JSON for the API.
    for path in [
        "/nope",
        "/?axis=a",
        "/api/overview?x=1",
        "/assets/nope.js",
        "/api/nope",
    ] {
        assert_eq!(lab.get(path)?.0, 404, "{path}");
    }
    let (status, page) = lab.get("/axis/nope")?;
    assert_eq!(status, 404);
    assert!(
        page.contains("There is no axis") && page.contains("nope"),
        "{page}"
    );
    let (status, body) = lab.get("/api/axis/nope")?;
    assert_eq!(status, 404);
    assert_eq!(
        serde_json::from_str::<serde_json::Value>(&body)?["error"],
        "not found"
    );
    // Before its first trial an axis has no signals to show.
    let (status, body) = lab.get("/api/axis/a/signals")?;
    assert_eq!(status, 404, "{body}");
    // Read-only: holding is refused, and the axis was not held.
    let (status, body) = request(&lab.addr, "POST", "/api/axis/a/hold")?;
    assert_eq!(status, 403, "{body}");
    assert!(lab.rig.status("a")?["held"].is_null());

    // A thousand streams that never read a byte, then a plant.
    let idle: Vec<BufReader<TcpStream>> = (0..1000)
        .map(|_| open_stream(&lab.addr))
        .collect::<Result<_>>()?;
    let mut watching = open_stream(&lab.addr)?;
    let _plant = lab.plant("a", 200, 5)?;
    let trial: serde_json::Value = serde_json::from_str(&next_event(&mut watching, "trial")?)?;
    assert_eq!(trial["axis"], "a");
    assert!(
        trial["e_rms"].as_f64().is_some_and(f64::is_finite),
        "{trial}"
    );
    // Others are still served, and the page's view of the axis follows its trials.
    lab.rig
        .wait_for_iteration("a", 20, Duration::from_secs(60))?;
    let view = lab.json("/api/axis/a")?;
    let shown = view["history"]["iteration"]
        .as_array()
        .context("history")?
        .len();
    assert!(shown >= 20, "{shown} trials in the chart");
    let signals = lab.json("/api/axis/a/signals")?;
    assert_eq!(signals["t"].as_array().map(Vec::len), Some(500));
    assert_eq!(signals["axis"], "a");
    drop(idle);
    assert!(lab.dashboard_alive(), "the dashboard exited");
    Ok(())
}

impl Lab {
    fn dashboard_alive(&self) -> bool {
        self.get("/api/overview").is_ok_and(|(s, _)| s == 200)
    }
}

/// Polls `check` every 100 ms until it gives `Some`, for at most `timeout`.
async fn eventually<T, F, Fut>(what: &str, timeout: Duration, mut check: F) -> Result<T>
where
    F: FnMut() -> Fut,
    Fut: std::future::Future<Output = Result<Option<T>>>,
{
    let deadline = Instant::now() + timeout;
    loop {
        if let Some(value) = check().await? {
            return Ok(value);
        }
        if Instant::now() > deadline {
            bail!("{what}: not within {timeout:?}");
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
}

/// The value of a script's `return`.
async fn script(c: &fantoccini::Client, js: &str) -> Result<serde_json::Value> {
    Ok(c.execute(js, Vec::new()).await?)
}

/// The text of the first element matching `css`, if there is one.
async fn text(c: &fantoccini::Client, css: &str) -> Result<Option<String>> {
    match c.find(fantoccini::Locator::Css(css)).await {
        Ok(element) => Ok(Some(element.text().await?)),
        Err(e) if e.is_no_such_element() => Ok(None),
        Err(e) => Err(e.into()),
    }
}

/// The trial count an overview tile shows.
async fn trials_shown(c: &fantoccini::Client, axis: &str) -> Result<Option<u64>> {
    let css = format!("[data-axis='{axis}'] [data-field='trials']");
    Ok(text(c, &css).await?.and_then(|t| t.trim().parse().ok()))
}

#[tokio::test(flavor = "multi_thread")]
async fn an_operator_sees_both_axes_learn_live_in_chromium_and_holds_one() -> Result<()> {
    use ilc_tests::browser::Browser;
    let browser = Browser::start().await?;
    let lab = Lab::start(&["--allow-admin"])?;
    // a runs throughout; b runs 30 trials and stops.
    let _a = lab.plant("a", 100_000, 100)?;
    let b = lab.plant("b", 30, 20)?;
    let c = browser.client();
    let shots = ilc_tests::target_dir().join("dashboard-screenshots");
    std::fs::create_dir_all(&shots)?;

    c.goto(&format!("http://{}/", lab.addr)).await?;
    eventually(
        "the overview's first snapshot",
        Duration::from_secs(20),
        || async {
            let ready = script(c, "return !!(window.dashboard && window.dashboard.ready)").await?;
            Ok((ready == true).then_some(()))
        },
    )
    .await?;
    let axes = script(c, "return window.dashboard.axes()").await?;
    assert_eq!(axes, serde_json::json!(["a", "b"]));
    // The trial count rises while the plant runs, without reloading the page.
    let first = eventually("a trial count for a", Duration::from_secs(30), || {
        trials_shown(c, "a")
    })
    .await?;
    let later = eventually(
        "a's trial count rising",
        Duration::from_secs(30),
        || async { Ok(trials_shown(c, "a").await?.filter(|&t| t > first + 2)) },
    )
    .await?;
    assert!(later > first);

    // Hold a with its button, confirming the question; the tile says held, and so does
    // the server.
    c.find(fantoccini::Locator::Css(
        "[data-axis='a'] [data-action='hold']",
    ))
    .await?
    .click()
    .await?;
    c.accept_alert().await?;
    let state = eventually("a shown held", Duration::from_secs(20), || async {
        let css = "[data-axis='a'] [data-field='state']";
        Ok(text(c, css).await?.filter(|s| s.contains("held")))
    })
    .await?;
    assert!(state.contains("held"), "{state}");
    assert!(
        !lab.rig.status("a")?["held"].is_null(),
        "the server has a not held"
    );
    browser.screenshot(shots.join("overview.png")).await?;

    // b's page: once its plant is done, one point per trial in the E_rms chart.
    b.wait(Duration::from_secs(60))?;
    let trials = lab.rig.history("b")?.len();
    assert_eq!(trials, 30);
    c.goto(&format!("http://{}/axis/b", lab.addr)).await?;
    let points = eventually("b's E_rms chart", Duration::from_secs(20), || async {
        let n = script(
            c,
            "return window.dashboard && window.dashboard.ready ? window.dashboard.ermsPoints() : null",
        )
        .await?;
        Ok(n.as_u64())
    })
    .await?;
    assert_eq!(points, trials as u64);
    // Let the signals charts draw before the picture.
    tokio::time::sleep(Duration::from_millis(1500)).await;
    browser.screenshot(shots.join("axis.png")).await?;
    let long = script(c, "return window.dashboard.longTasks || []").await?;
    eprintln!("long main-thread tasks on the axis page (ms): {long}");

    let errors = browser.console_errors().await?;
    assert!(errors.is_empty(), "console errors: {errors:?}");
    browser.close().await?;
    Ok(())
}
