//! The dashboard's routes: two pages, their assets, a JSON API and one event stream.
//!
//! No route takes a query string, so a request with one gets 404 like an unknown path;
//! a page route's 404 is a page, an API route's is JSON.

use std::convert::Infallible;
use std::sync::Arc;

use axum::extract::{Path, Request, State};
use axum::http::{header, StatusCode};
use axum::middleware::Next;
use axum::response::sse::{Event, KeepAlive, Sse};
use axum::response::{Html, IntoResponse, Response};
use axum::routing::{get, post};
use axum::{Json, Router};
use futures_util::Stream;
use ilc_proto::ErrorCode;
use tokio::sync::broadcast::error::RecvError;

use super::assets;
use super::live::Live;
use crate::Error;

/// The dashboard's routes over `live`.
pub fn routes(live: Arc<Live>) -> Router {
    Router::new()
        .route("/", get(|| async { Html(assets::OVERVIEW) }))
        .route("/axis/{id}", get(axis_page))
        .route("/assets/{file}", get(asset))
        .route("/api/overview", get(overview))
        .route("/api/axis/{id}", get(axis_view))
        .route("/api/axis/{id}/signals", get(axis_signals))
        .route("/api/axis/{id}/hold", post(hold))
        .route("/api/axis/{id}/resume", post(resume))
        .route("/api/events", get(events))
        .fallback(|request: Request| async move { not_found(request.uri().path()) })
        .layer(axum::middleware::from_fn(no_query))
        .with_state(live)
}

async fn no_query(request: Request, next: Next) -> Response {
    if request.uri().query().is_some() {
        return not_found(request.uri().path());
    }
    next.run(request).await
}

fn not_found(path: &str) -> Response {
    if path.starts_with("/api/") {
        let body = serde_json::json!({ "error": "not found", "detail": path });
        return (StatusCode::NOT_FOUND, Json(body)).into_response();
    }
    let body = page(
        "Not found",
        "This dashboard has no such page, and its pages take no query string.",
    );
    (StatusCode::NOT_FOUND, Html(body)).into_response()
}

/// A page of one message, with a way back to the overview.
fn page(title: &str, message: &str) -> String {
    format!(
        "<!doctype html><html lang=\"en\"><head><meta charset=\"utf-8\">\
         <link rel=\"icon\" href=\"data:,\"><link rel=\"stylesheet\" href=\"/assets/dashboard.css\">\
         <title>{title}</title></head><body><main><h1>{title}</h1><p>{message}</p>\
         <p><a href=\"/\">All axes</a></p></main></body></html>",
        title = escape(title),
        message = escape(message),
    )
}

/// Text made safe to put in HTML.
fn escape(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            c => out.push(c),
        }
    }
    out
}

async fn axis_page(State(live): State<Arc<Live>>, Path(id): Path<String>) -> Response {
    if live.contains(&id) {
        return Html(assets::AXIS).into_response();
    }
    let message = format!(
        "There is no axis {id:?} on namespace {:?}: no server answers for it and no plant of it \
         is online.",
        live.namespace()
    );
    (StatusCode::NOT_FOUND, Html(page("No such axis", &message))).into_response()
}

async fn asset(Path(file): Path<String>) -> Response {
    match assets::find(&file) {
        Some((content_type, body)) => {
            ([(header::CONTENT_TYPE, content_type)], body).into_response()
        }
        None => not_found(&format!("/assets/{file}")),
    }
}

async fn overview(State(live): State<Arc<Live>>) -> Response {
    Json(serde_json::json!({
        "namespace": live.namespace(),
        "admin": live.admin(),
        "axes": live.tiles(),
    }))
    .into_response()
}

async fn axis_view(State(live): State<Arc<Live>>, Path(id): Path<String>) -> Response {
    match live.axis_view(&id).await {
        Ok(view) => Json(view).into_response(),
        Err(e) => api_error(&e),
    }
}

async fn axis_signals(State(live): State<Arc<Live>>, Path(id): Path<String>) -> Response {
    match live.last_signals(&id).await {
        Ok(json) => ([(header::CONTENT_TYPE, "application/json")], json).into_response(),
        Err(e) => api_error(&e),
    }
}

async fn hold(State(live): State<Arc<Live>>, Path(id): Path<String>) -> Response {
    admin(&live, &id, false).await
}

async fn resume(State(live): State<Arc<Live>>, Path(id): Path<String>) -> Response {
    admin(&live, &id, true).await
}

async fn admin(live: &Live, id: &str, resume: bool) -> Response {
    match live.hold(id, resume).await {
        Ok(tile) => Json(serde_json::json!({ "tile": tile })).into_response(),
        Err(e) => {
            tracing::warn!(
                axis = id,
                "{} failed: {e}",
                if resume { "resume" } else { "hold" }
            );
            api_error(&e)
        }
    }
}

/// Every update from now on. A stream that falls [`BACKLOG`](super::live::BACKLOG) updates
/// behind ends: its page reconnects and reloads, and nobody waits for it.
async fn events(
    State(live): State<Arc<Live>>,
) -> Sse<impl Stream<Item = Result<Event, Infallible>>> {
    let updates = live.subscribe();
    let stream = futures_util::stream::unfold(updates, |mut updates| async move {
        match updates.recv().await {
            Ok(pushed) => {
                let event = Event::default().event(pushed.name).data(&pushed.data);
                Some((Ok(event), updates))
            }
            Err(RecvError::Lagged(missed)) => {
                tracing::info!(missed, "an event stream fell behind and was dropped");
                None
            }
            Err(RecvError::Closed) => None,
        }
    });
    Sse::new(stream).keep_alive(KeepAlive::default())
}

/// An API failure as JSON: `error` is what a page shows (`denied` when access control
/// refused), `detail` the whole message.
fn api_error(e: &Error) -> Response {
    use ilc_link::Error as Link;
    let (status, error) = match e {
        Error::NoSuchAxis(_) | Error::NoSignals(_) => (StatusCode::NOT_FOUND, "not found"),
        Error::Link(Link::Refused {
            code: ErrorCode::UnknownAxis | ErrorCode::NoSignals,
            ..
        }) => (StatusCode::NOT_FOUND, "not found"),
        Error::AdminOff => (StatusCode::FORBIDDEN, "admin is off"),
        Error::Link(Link::Denied { .. }) => (StatusCode::FORBIDDEN, "denied"),
        Error::Link(Link::Refused { .. }) => (StatusCode::CONFLICT, "refused"),
        Error::Link(Link::NoReply { .. } | Link::NotOwner { .. }) | Error::NoServer { .. } => {
            (StatusCode::GATEWAY_TIMEOUT, "no reply")
        }
        _ => (StatusCode::BAD_GATEWAY, "failed"),
    };
    let body = serde_json::json!({ "error": error, "detail": e.to_string() });
    (status, Json(body)).into_response()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn text_put_in_a_page_cannot_open_a_tag() {
        let html = page("No such axis", "axis \"<script>alert(1)</script>\" & 'x'");
        assert!(!html.contains("<script>"), "{html}");
        assert!(html.contains("&lt;script&gt;alert(1)&lt;/script&gt;"));
        assert!(html.contains("&quot;") && html.contains("&amp;") && html.contains("&#39;x&#39;"));
    }

    #[test]
    fn failures_map_to_what_a_page_shows() {
        let code = |e: Error| api_error(&e).status();
        assert_eq!(code(Error::NoSuchAxis("x".into())), StatusCode::NOT_FOUND);
        assert_eq!(code(Error::AdminOff), StatusCode::FORBIDDEN);
        let denied = Error::Link(ilc_link::Error::Denied {
            key: "ilc/admin".into(),
            after_ms: 3,
            timeout_ms: 2000,
        });
        assert_eq!(code(denied), StatusCode::FORBIDDEN);
        let refused = Error::Link(ilc_link::Error::Refused {
            code: ErrorCode::HoldState,
            message: "not held".into(),
        });
        assert_eq!(code(refused), StatusCode::CONFLICT);
        let unknown = Error::Link(ilc_link::Error::Refused {
            code: ErrorCode::UnknownAxis,
            message: "no axis".into(),
        });
        assert_eq!(code(unknown), StatusCode::NOT_FOUND);
    }
}
