//! The browser harness (tests/src/browser.rs) on a page of its own: headless Chromium opens
//! it, reads an element, reports `console.error` and nothing for a clean page, takes a
//! screenshot; and a dropped `Browser` leaves no process behind.

use std::io::{BufRead, BufReader, Write};
use std::net::TcpListener;
use std::time::{Duration, Instant};

use fantoccini::Locator;
use ilc_tests::browser::Browser;

/// `<link rel="icon" href="data:,">`: no request for /favicon.ico, whose 404 Chromium would
/// log as an error of the page.
const HEAD: &str =
    r#"<!doctype html><html><head><meta charset="utf-8"><link rel="icon" href="data:,">"#;

/// Serves three pages on a free loopback port from a thread; returns the base URL.
fn serve() -> String {
    let listener = TcpListener::bind("127.0.0.1:0").expect("a loopback port");
    let base = format!("http://{}", listener.local_addr().unwrap());
    std::thread::spawn(move || {
        for stream in listener.incoming() {
            let Ok(mut stream) = stream else { continue };
            let mut reader = BufReader::new(stream.try_clone().unwrap());
            let mut request = String::new();
            if reader.read_line(&mut request).is_err() {
                continue;
            }
            // The headers, up to the blank line; a GET has no body.
            let mut line = String::new();
            while reader.read_line(&mut line).is_ok_and(|n| n > 2) {
                line.clear();
            }
            let path = request.split_whitespace().nth(1).unwrap_or("/");
            let (status, body) = match path {
                "/" => (
                    "200 OK",
                    format!("{HEAD}<title>ILC</title></head><body><h1 id=\"title\">Trial 7</h1></body></html>"),
                ),
                "/boom.html" => (
                    "200 OK",
                    format!("{HEAD}</head><body><script>console.error(\"boom\")</script></body></html>"),
                ),
                "/clean.html" => (
                    "200 OK",
                    format!("{HEAD}</head><body><script>console.log(\"fine\")</script>ok</body></html>"),
                ),
                _ => ("404 Not Found", String::new()),
            };
            let _ = write!(
                stream,
                "HTTP/1.1 {status}\r\nContent-Type: text/html; charset=utf-8\r\n\
                 Content-Length: {}\r\nConnection: close\r\n\r\n{body}",
                body.len()
            );
        }
    });
    base
}

#[tokio::test(flavor = "multi_thread")]
async fn chromium_reads_a_page_its_console_errors_and_takes_a_screenshot() -> anyhow::Result<()> {
    let base = serve();
    let browser = Browser::start().await?;
    let client = browser.client();

    client.goto(&format!("{base}/")).await?;
    let title = client.find(Locator::Css("#title")).await?.text().await?;
    assert_eq!(title, "Trial 7");
    assert_eq!(browser.console_errors().await?, Vec::<String>::new());

    client.goto(&format!("{base}/boom.html")).await?;
    // Chromedriver gathers the console's entries as Chromium reports them: give it a moment.
    let deadline = Instant::now() + Duration::from_secs(5);
    let errors = loop {
        let errors = browser.console_errors().await?;
        if !errors.is_empty() || Instant::now() > deadline {
            break errors;
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    };
    assert_eq!(errors.len(), 1, "{errors:?}");
    assert!(
        errors[0].contains("/boom.html") && errors[0].ends_with("\"boom\""),
        "{errors:?}"
    );

    // console.log is no error, and the boom was handed out already.
    client.goto(&format!("{base}/clean.html")).await?;
    assert_eq!(browser.console_errors().await?, Vec::<String>::new());

    let dir = tempfile::tempdir()?;
    let shot = dir.path().join("page.png");
    browser.screenshot(&shot).await?;
    let png = std::fs::read(&shot)?;
    assert!(png.starts_with(b"\x89PNG\r\n\x1a\n"), "not a PNG");
    // The IHDR chunk: the viewport of the 1400×1000 window.
    let width = u32::from_be_bytes(png[16..20].try_into()?);
    assert_eq!(width, 1400, "the screenshot's width");

    browser.close().await?;
    Ok(())
}

/// The processes whose command line names `needle`.
fn processes_naming(needle: &str) -> Vec<String> {
    let mut found = Vec::new();
    for entry in std::fs::read_dir("/proc").into_iter().flatten().flatten() {
        let Ok(cmdline) = std::fs::read(entry.path().join("cmdline")) else {
            continue;
        };
        let cmdline = String::from_utf8_lossy(&cmdline).replace('\0', " ");
        if cmdline.contains(needle) {
            found.push(format!(
                "{}: {cmdline}",
                entry.file_name().to_string_lossy()
            ));
        }
    }
    found
}

#[tokio::test(flavor = "multi_thread")]
async fn a_dropped_browser_leaves_no_process() -> anyhow::Result<()> {
    let browser = Browser::start().await?;
    let profile = browser.profile_dir();
    let profile = profile.to_str().unwrap();
    assert!(!processes_naming(profile).is_empty(), "no Chromium found");
    drop(browser);
    let deadline = Instant::now() + Duration::from_secs(5);
    while !processes_naming(profile).is_empty() {
        assert!(
            Instant::now() < deadline,
            "left running: {:?}",
            processes_naming(profile)
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    Ok(())
}
