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
    /// One permit per event stream that may be open at once.
    streams: Arc<tokio::sync::Semaphore>,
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
pub fn router(content: Content, streams: usize) -> Router {
    let app = match content {
        Content::Live { scene, hub } => App {
            scene: to_json(&scene),
            run: None,
            hub: Some(hub),
            streams: Arc::new(tokio::sync::Semaphore::new(streams)),
        },
        Content::Replay { scene, run } => App {
            scene: to_json(&scene),
            run: Some(to_json(&run)),
            hub: None,
            streams: Arc::new(tokio::sync::Semaphore::new(0)),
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
    let Ok(permit) = Arc::clone(&app.streams).try_acquire_owned() else {
        return busy("the view has as many event streams open as it takes; retry");
    };
    let (now, rx) = hub.subscribe();
    let now: Vec<_> = now.iter().map(|e| sse(e, true)).collect();
    // The permit lives as long as the stream.
    let later = futures_util::stream::unfold((rx, permit), |(mut rx, permit)| async move {
        let next = match rx.recv().await {
            Ok(e) => sse(&e, false),
            Err(RecvError::Lagged(n)) => Ok(SseEvent::default().event("lagged").data(n.to_string())),
            Err(RecvError::Closed) => return None,
        };
        Some((next, (rx, permit)))
    });
    let stream = futures_util::stream::iter(now).chain(later);
    with_headers(Sse::new(stream).keep_alive(KeepAlive::default()).into_response())
}

/// What the view holds open, and for how long it waits for a request.
///
/// A connection serves one request (no keep-alive), so it is either
/// *waiting* (its request head not yet whole) or *serving*. Waiting
/// connections cost a file descriptor and nothing else, and a client can open
/// them faster than any timeout ends them; so there is a fixed number of
/// waiting places, and a new connection takes the place of the oldest waiting
/// one. A client that sends its request at once is then always heard, however
/// many half-open connections there are. Serving connections and event
/// streams have caps past which the answer is `503 Service Unavailable`.
#[derive(Clone, Copy, Debug)]
pub struct Limits {
    /// Connections waiting for their request head (past it the oldest is closed).
    pub waiting: usize,
    /// Requests served at once, event streams included (past it: 503).
    pub serving: usize,
    /// Event streams (`/events`) open at once (past it: 503).
    pub streams: usize,
    /// Time a connection has from its opening to the end of its request head.
    pub head_timeout: Duration,
}

impl Default for Limits {
    fn default() -> Self {
        Limits {
            waiting: 64,
            serving: 128,
            streams: 32,
            head_timeout: Duration::from_secs(5),
        }
    }
}

/// The connections of one server: the waiting ones, oldest first, each with
/// the signal that closes it, and the count of serving ones.
#[derive(Default)]
struct Gate {
    waiting: std::sync::Mutex<std::collections::VecDeque<(u64, Arc<tokio::sync::Notify>)>>,
    serving: std::sync::atomic::AtomicUsize,
}

impl Gate {
    fn queue(&self) -> std::sync::MutexGuard<'_, std::collections::VecDeque<(u64, Arc<tokio::sync::Notify>)>> {
        self.waiting.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    /// Adds connection `id` to the waiting ones, closing the oldest if the
    /// places are full.
    fn wait(&self, id: u64, limit: usize) -> Arc<tokio::sync::Notify> {
        let closed = Arc::new(tokio::sync::Notify::new());
        let mut queue = self.queue();
        while queue.len() >= limit.max(1) {
            if let Some((_, oldest)) = queue.pop_front() {
                oldest.notify_one();
            }
        }
        queue.push_back((id, Arc::clone(&closed)));
        closed
    }

    /// Connection `id` has sent its request head: it no longer waits.
    fn leave(&self, id: u64) {
        self.queue().retain(|(i, _)| *i != id);
    }
}

/// One connection's place: it leaves the waiting ones when it ends, and the
/// serving count if it was serving.
struct Place {
    gate: Arc<Gate>,
    id: u64,
    serving: std::sync::atomic::AtomicBool,
}

impl Place {
    /// The request head is whole: true if there is room to serve it.
    fn serve(&self, limit: usize) -> bool {
        use std::sync::atomic::Ordering::SeqCst;
        self.gate.leave(self.id);
        if self.serving.swap(true, SeqCst) {
            return true;
        }
        if self.gate.serving.fetch_add(1, SeqCst) < limit {
            true
        } else {
            self.gate.serving.fetch_sub(1, SeqCst);
            self.serving.store(false, SeqCst);
            false
        }
    }
}

impl Drop for Place {
    fn drop(&mut self) {
        self.gate.leave(self.id);
        if self.serving.load(std::sync::atomic::Ordering::SeqCst) {
            self.gate.serving.fetch_sub(1, std::sync::atomic::Ordering::SeqCst);
        }
    }
}

fn busy(what: &'static str) -> Response {
    with_headers((StatusCode::SERVICE_UNAVAILABLE, [(header::RETRY_AFTER, "1")], what).into_response())
}

/// Serves one connection: one request, within the head timeout, unless a
/// newer connection takes its waiting place first.
async fn connection(
    stream: tokio::net::TcpStream,
    router: Router,
    place: Place,
    closed: Arc<tokio::sync::Notify>,
    limits: Limits,
) {
    use hyper::service::Service;
    let app = hyper_util::service::TowerToHyperService::new(router);
    let place = Arc::new(place);
    let service = hyper::service::service_fn(move |request| {
        let call = place.serve(limits.serving).then(|| app.call(request));
        async move {
            match call {
                Some(call) => call.await,
                None => Ok(busy("the view is serving as many requests as it takes; retry")),
            }
        }
    });
    let mut http = hyper::server::conn::http1::Builder::new();
    http.timer(hyper_util::rt::TokioTimer::new())
        .header_read_timeout(limits.head_timeout)
        .keep_alive(false);
    let served = http.serve_connection(hyper_util::rt::TokioIo::new(stream), service);
    tokio::select! {
        // A client that went away or was too slow: nothing to report.
        _ = served => {}
        () = closed.notified() => {}
    }
}

/// A single-threaded runtime (a page, a few event streams or Foxglove
/// clients need no more) and a listener on `addr` in it, which must be a
/// loopback address unless `allow_remote`.
pub(crate) fn bind(
    addr: SocketAddr,
    allow_remote: bool,
) -> Result<(tokio::runtime::Runtime, tokio::net::TcpListener), ServeError> {
    if !addr.ip().is_loopback() && !allow_remote {
        return Err(ServeError::NotLoopback(addr));
    }
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_io()
        .enable_time()
        .build()
        .map_err(ServeError::Server)?;
    let listener = runtime
        .block_on(tokio::net::TcpListener::bind(addr))
        .map_err(|cause| ServeError::Bind { addr, cause })?;
    Ok((runtime, listener))
}

/// Binds `addr` (a loopback address unless `allow_remote`), calls
/// `bound(address)` with the address bound (port 0 picks one), and serves
/// within `limits` until `stop()` returns true (it is asked every 100 ms).
pub fn serve(
    content: Content,
    addr: SocketAddr,
    allow_remote: bool,
    limits: Limits,
    bound: impl FnOnce(SocketAddr),
    stop: impl Fn() -> bool + Send + 'static,
) -> Result<(), ServeError> {
    let (runtime, listener) = bind(addr, allow_remote)?;
    runtime.block_on(async move {
        bound(listener.local_addr().map_err(ServeError::Server)?);
        let router = router(content, limits.streams);
        let gate = Arc::new(Gate::default());
        let accepting = async move {
            for id in 0u64.. {
                match listener.accept().await {
                    Ok((stream, _)) => {
                        let closed = gate.wait(id, limits.waiting);
                        let place = Place {
                            gate: Arc::clone(&gate),
                            id,
                            serving: std::sync::atomic::AtomicBool::new(false),
                        };
                        tokio::spawn(connection(stream, router.clone(), place, closed, limits));
                    }
                    // Out of file descriptors (or a connection reset before
                    // it was taken): the waiting places free some soon.
                    Err(_) => tokio::time::sleep(Duration::from_millis(20)).await,
                }
            }
        };
        let stopped = async move {
            while !stop() {
                tokio::time::sleep(Duration::from_millis(100)).await;
            }
        };
        // Open event streams never end by themselves, so the server is not
        // drained: it stops, and the runtime drops the connections.
        tokio::select! {
            () = accepting => Ok(()),
            () = stopped => Ok(()),
        }
    })
}
