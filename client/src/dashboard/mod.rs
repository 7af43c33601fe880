//! `ilc-client dashboard`: a live view of every axis of a namespace, in the browser.
//!
//! A Zenoh client like every other command (same link flags and security files) that serves
//! one web page over HTTP: an overview with a tile per axis, and an axis page with its E_rms
//! per trial on a log axis, its last trial's r, y, e and u with the limits, its gain summary,
//! its events and its runs. Pages update within a second of each trial by Server-Sent Events
//! pushed from the progress and liveliness subscriptions `watch` uses; the server is asked
//! for status once per change and every few seconds, never once per browser ([`live`]).
//!
//! Read-only unless started with `--allow-admin` and the identity may use `<ns>/admin`:
//! then each tile and axis page has hold and resume buttons. It binds to loopback unless
//! told otherwise, and warns when it does not: anyone who reaches the address can watch.
//!
//! Routes and JSON (the contract between [`http`] and the page's scripts in `web/`):
//!
//! | route | what |
//! | --- | --- |
//! | `GET /`, `GET /axis/{id}` | the overview and an axis's page (404 page for an axis nobody serves) |
//! | `GET /assets/{file}` | the pages' scripts, styles and the vendored uPlot |
//! | `GET /api/overview` | `{namespace, admin, axes: [Tile]}` ([`board::Tile`]) |
//! | `GET /api/axis/{id}` | [`view::AxisView`] |
//! | `GET /api/axis/{id}/signals` | [`view::SignalsView`] of the last recorded trial |
//! | `GET /api/events` | the stream: `tile`, `trial` ([`board::TrialPoint`]), `feed` ([`board::FeedEntry`]), `gone` |
//! | `POST /api/axis/{id}/hold`, `.../resume` | `{tile}`; 403 `{error: "denied"}` when access control refuses |
//!
//! Anything else, and any query string, is 404.

mod assets;
pub mod board;
mod http;
pub mod live;
pub mod view;

use std::net::SocketAddr;
use std::sync::Arc;

use ilc_link::Link;
use tokio::task::JoinHandle;

use crate::Error;

/// Where the dashboard listens when not told: loopback only.
pub const DEFAULT_LISTEN: &str = "127.0.0.1:8080";

/// A dashboard serving.
pub struct Dashboard {
    addr: SocketAddr,
    task: JoinHandle<Result<(), Error>>,
}

impl Dashboard {
    /// Binds `listen`, surveys every axis and serves, on `link` (shared, so a program that
    /// drives axes itself, like the demo, needs no second session). `allow_admin` turns the
    /// hold and resume buttons on where access control lets this identity use `<ns>/admin`.
    pub async fn start(
        link: Arc<Link>,
        listen: SocketAddr,
        allow_admin: bool,
    ) -> Result<Dashboard, Error> {
        let serve_err = |addr: SocketAddr| {
            move |source| Error::Serve {
                addr: addr.to_string(),
                source,
            }
        };
        // Bound before anything else, so an address in use fails first.
        let listener = tokio::net::TcpListener::bind(listen)
            .await
            .map_err(serve_err(listen))?;
        let addr = listener.local_addr().map_err(serve_err(listen))?;
        if !addr.ip().is_loopback() {
            tracing::warn!(
                %addr,
                "the dashboard listens beyond loopback: anyone who reaches http://{addr}/ can \
                 watch every axis of the namespace{}",
                if allow_admin { ", and hold and resume them" } else { "" }
            );
        }
        let live = live::Live::start(link, allow_admin).await?;
        let app = http::routes(live);
        let task =
            tokio::spawn(async move { axum::serve(listener, app).await.map_err(serve_err(addr)) });
        Ok(Dashboard { addr, task })
    }

    /// Where it listens, with the real port.
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// The overview's address.
    pub fn url(&self) -> String {
        format!("http://{}/", self.addr)
    }

    /// Serves until the HTTP server fails.
    pub async fn serve(self) -> Result<(), Error> {
        match self.task.await {
            Ok(done) => done,
            Err(e) => Err(Error::Serve {
                addr: self.addr.to_string(),
                source: std::io::Error::other(e),
            }),
        }
    }
}
