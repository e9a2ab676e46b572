//! The HTTP side of `labelfuse view`: one page and its script, the scene,
//! and either the live events (server-sent events) or a whole finished run.
//!
//! Read-only: every route is a GET, there is no endpoint that changes
//! anything, and the page loads nothing from elsewhere (a strict
//! Content-Security-Policy says so to the browser as well).
//!
//! axum on a single-threaded tokio runtime: a page and a few event streams
//! need no more, and axum is the best-kept server in the ecosystem.

use std::convert::Infallible;
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;

use axum::Router;
use axum::extract::State;
use axum::http::{HeaderValue, StatusCode, header};
use axum::response::sse::{Event as SseEvent, KeepAlive, Sse};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use futures_util::StreamExt;
use tokio::sync::broadcast::error::RecvError;

use crate::live::{Event, Hub};
use crate::replay::Run;
use crate::scene::Scene;

const PAGE: &str = include_str!("page/index.html");
const SCRIPT: &str = include_str!("page/app.js");
const STYLE: &str = include_str!("page/style.css");

/// What a view serves.
pub enum Content {
    /// A network as it runs.
    Live { scene: Scene, hub: Arc<Hub> },
    /// A finished run.
    Replay { scene: Scene, run: Run },
}

struct App {
    scene: String,
    run: Option<String>,
    hub: Option<Arc<Hub>>,
}

/// Why the view could not serve.
#[derive(Debug, thiserror::Error)]
pub enum ServeError {
    #[error("{0} is not a loopback address: the view would be open to other hosts; pass --allow-remote to mean it")]
    NotLoopback(SocketAddr),
    #[error("cannot listen on {addr}: {cause} (--listen 127.0.0.1:0 takes any free port)")]
    Bind { addr: SocketAddr, cause: std::io::Error },
    #[error("the HTTP server failed: {0}")]
    Server(std::io::Error),
}

/// The page's routes over `content`.
pub fn router(content: Content) -> Router {
    let app = match content {
        Content::Live { scene, hub } => App {
            scene: to_json(&scene),
            run: None,
            hub: Some(hub),
        },
        Content::Replay { scene, run } => App {
            scene: to_json(&scene),
            run: Some(to_json(&run)),
            hub: None,
        },
    };
    Router::new()
        .route("/", get(|| async { page("text/html; charset=utf-8", PAGE) }))
        .route(
            "/app.js",
            get(|| async { page("text/javascript; charset=utf-8", SCRIPT) }),
        )
        .route("/style.css", get(|| async { page("text/css; charset=utf-8", STYLE) }))
        .route(
            "/scene.json",
            get(|State(a): State<Arc<App>>| async move { data(a.scene.clone()) }),
        )
        .route("/run.json", get(run_json))
        .route("/events", get(events))
        .with_state(Arc::new(app))
}

/// The scene and the run hold only finite numbers and strings, so
/// serialising them cannot fail.
fn to_json(v: &impl serde::Serialize) -> String {
    serde_json::to_string(v).unwrap_or_else(|_| "null".into())
}

fn with_headers(mut r: Response) -> Response {
    let h = r.headers_mut();
    h.insert(
        header::CONTENT_SECURITY_POLICY,
        HeaderValue::from_static("default-src 'self'; img-src 'self' data:"),
    );
    h.insert(header::X_CONTENT_TYPE_OPTIONS, HeaderValue::from_static("nosniff"));
    h.insert(header::CACHE_CONTROL, HeaderValue::from_static("no-store"));
    r
}

fn page(kind: &'static str, body: &'static str) -> Response {
    with_headers(([(header::CONTENT_TYPE, kind)], body).into_response())
}

fn data(body: String) -> Response {
    with_headers(([(header::CONTENT_TYPE, "application/json")], body).into_response())
}

async fn run_json(State(app): State<Arc<App>>) -> Response {
    match &app.run {
        Some(run) => data(run.clone()),
        None => (StatusCode::NOT_FOUND, "a live view has no run.json; see /events").into_response(),
    }
}

/// An event as SSE. An event of the hub's latest, sent on connecting
/// (`latest`), is named `latest` when it is a frame, so that the page does
/// not count the time it waited in the hub as latency.
fn sse(e: &Event, latest: bool) -> Result<SseEvent, Infallible> {
    let kind = if latest && e.kind == "frame" { "latest" } else { e.kind };
    Ok(SseEvent::default().event(kind).data(&e.json))
}

/// The latest events (frames as `latest`), then every later one as it comes. A page that falls
/// more than the hub's backlog behind is sent `lagged` with the count it
/// missed, and carries on.
async fn events(State(app): State<Arc<App>>) -> Response {
    let Some(hub) = &app.hub else {
        return (StatusCode::NOT_FOUND, "a replay has no live events; see /run.json").into_response();
    };
    let (now, rx) = hub.subscribe();
    let now: Vec<_> = now.iter().map(|e| sse(e, true)).collect();
    let later = futures_util::stream::unfold(rx, |mut rx| async move {
        let next = match rx.recv().await {
            Ok(e) => sse(&e, false),
            Err(RecvError::Lagged(n)) => Ok(SseEvent::default().event("lagged").data(n.to_string())),
            Err(RecvError::Closed) => return None,
        };
        Some((next, rx))
    });
    let stream = futures_util::stream::iter(now).chain(later);
    with_headers(Sse::new(stream).keep_alive(KeepAlive::default()).into_response())
}

/// Binds `addr` (a loopback address unless `allow_remote`), calls
/// `bound(address)` with the address bound (port 0 picks one), and serves
/// until `stop()` returns true (it is asked every 100 ms).
pub fn serve(
    content: Content,
    addr: SocketAddr,
    allow_remote: bool,
    bound: impl FnOnce(SocketAddr),
    stop: impl Fn() -> bool + Send + 'static,
) -> Result<(), ServeError> {
    if !addr.ip().is_loopback() && !allow_remote {
        return Err(ServeError::NotLoopback(addr));
    }
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_io()
        .enable_time()
        .build()
        .map_err(ServeError::Server)?;
    runtime.block_on(async move {
        let listener = tokio::net::TcpListener::bind(addr)
            .await
            .map_err(|cause| ServeError::Bind { addr, cause })?;
        bound(listener.local_addr().map_err(ServeError::Server)?);
        let stopped = async move {
            while !stop() {
                tokio::time::sleep(Duration::from_millis(100)).await;
            }
        };
        // Open event streams never end by themselves, so the server is not
        // drained: it stops, and the runtime drops the connections.
        tokio::select! {
            r = axum::serve(listener, router(content)) => r.map_err(ServeError::Server),
            () = stopped => Ok(()),
        }
    })
}
