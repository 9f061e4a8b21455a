//! The live view of a deployment over HTTP (`monitor --web ADDR`,
//! `deploy --web ADDR`): axum on a tokio runtime of its own thread serves
//! `GET /`, the live page ([`crate::deployment::view`]), and
//! `GET /events`, the run's events as server-sent events (one JSON array
//! a message: first everything so far, then each batch as the station
//! sees it). Nothing else is served (404). It listens only where it is
//! told; the docs and tests give it `127.0.0.1:PORT`.

use std::net::SocketAddr;
use std::sync::{Arc, Mutex};

use axum::Router;
use axum::response::sse::{Event, KeepAlive, Sse};
use axum::response::{Html, IntoResponse};
use axum::routing::get;
use serde_json::Value;
use tokio::sync::broadcast;
use tokio_stream::StreamExt as _;
use tokio_stream::wrappers::BroadcastStream;

/// Why the live view cannot be served.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct WebError(String);

/// The most messages kept for pages that connect late; past it, the
/// oldest go (a late page then starts from there).
const HISTORY: usize = 100_000;

/// The most event streams open at once: each holds a copy of the history
/// it has still to send, so a page past it is answered 503 (memory stays
/// bounded whoever connects).
pub const MAX_STREAMS: usize = 64;

/// The page, the history of messages and the stream of new ones; the
/// streams open now. An empty message ends the streams (the run ended).
#[derive(Clone)]
struct Shared {
    /// Bound to loopback: the port the `Host` of a request must name.
    loopback: Option<u16>,
    page: Arc<str>,
    history: Arc<Mutex<std::collections::VecDeque<Arc<str>>>>,
    tx: broadcast::Sender<Arc<str>>,
    open: Arc<std::sync::atomic::AtomicUsize>,
}

/// Counts an event stream open while it lives.
struct Open(Arc<std::sync::atomic::AtomicUsize>);

impl Open {
    /// One more stream, if fewer than [`MAX_STREAMS`] are open.
    fn new(open: &Arc<std::sync::atomic::AtomicUsize>) -> Option<Open> {
        use std::sync::atomic::Ordering::SeqCst;
        open.fetch_update(SeqCst, SeqCst, |n| (n < MAX_STREAMS).then_some(n + 1)).ok()?;
        Some(Open(open.clone()))
    }
}

impl Drop for Open {
    fn drop(&mut self) {
        self.0.fetch_sub(1, std::sync::atomic::Ordering::SeqCst);
    }
}

/// A running live view: where it listens, and how to tell it events.
pub struct WebView {
    addr: SocketAddr,
    shared: Shared,
}

impl std::fmt::Debug for WebView {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("WebView").field("addr", &self.addr).finish()
    }
}

impl WebView {
    /// Listens on `addr` and serves `page` and the events told to
    /// [`WebView::send`], until the process ends.
    ///
    /// # Errors
    /// The address cannot be bound.
    pub fn serve(addr: SocketAddr, page: String) -> Result<WebView, WebError> {
        let listener = std::net::TcpListener::bind(addr)
            .map_err(|e| WebError(format!("--web {addr}: cannot listen: {e}")))?;
        let addr = listener.local_addr().map_err(|e| WebError(format!("--web {addr}: {e}")))?;
        listener.set_nonblocking(true).map_err(|e| WebError(format!("--web {addr}: {e}")))?;
        let (tx, _) = broadcast::channel(1024);
        let shared = Shared {
            loopback: addr.ip().is_loopback().then_some(addr.port()),
            page: page.into(),
            history: Arc::new(Mutex::new(std::collections::VecDeque::new())),
            tx,
            open: Arc::new(std::sync::atomic::AtomicUsize::new(0)),
        };
        let state = shared.clone();
        let runtime = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .map_err(|e| WebError(format!("--web: {e}")))?;
        std::thread::Builder::new()
            .name("rule-station-web".into())
            .spawn(move || {
                runtime.block_on(async move {
                    let Ok(listener) = tokio::net::TcpListener::from_std(listener) else { return };
                    let app = Router::new()
                        .route("/", get(page_of))
                        .route("/events", get(events_of))
                        .fallback(|| async { (axum::http::StatusCode::NOT_FOUND, "not found") })
                        .layer(axum::middleware::from_fn_with_state(state.clone(), named_here))
                        .with_state(state);
                    accept(listener, app).await;
                });
            })
            .map_err(|e| WebError(format!("--web: {e}")))?;
        Ok(WebView { addr, shared })
    }

    /// Where it listens.
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// Tells every page `events` (one message), and keeps them for pages
    /// that connect later, unless they are only the time passing (`clock`:
    /// a late page learns the time from what follows). Nothing is sent for
    /// no event.
    pub fn send(&self, events: &[Value]) {
        if events.is_empty() {
            return;
        }
        let text: Arc<str> = serde_json::to_string(events).unwrap_or_default().into();
        if events.iter().all(|e| e["kind"] == "clock") {
            let _ = self.shared.tx.send(text);
        } else {
            self.put(text);
        }
    }

    /// Ends every event stream once it has sent what it has (the run
    /// ended; a page that connects later gets the whole run and its end),
    /// and waits up to `wait` for the open ones to finish.
    pub fn close(&self, wait: std::time::Duration) {
        self.put("".into());
        let until = std::time::Instant::now() + wait;
        while self.shared.open.load(std::sync::atomic::Ordering::SeqCst) > 0
            && std::time::Instant::now() < until
        {
            std::thread::sleep(std::time::Duration::from_millis(10));
        }
    }

    fn put(&self, text: Arc<str>) {
        if let Ok(mut h) = self.shared.history.lock() {
            if h.len() >= HISTORY {
                h.pop_front();
            }
            h.push_back(text.clone());
            // Sent under the lock: a page subscribing now gets it once.
            let _ = self.shared.tx.send(text);
        }
    }
}

/// How long a connection may take to send a request's headers: one
/// that sends nothing is closed, so idle connections cannot pile up.
pub const HEADER_TIMEOUT: std::time::Duration = std::time::Duration::from_secs(5);

/// Connections served at once at most (the event streams' bound, and
/// room for the page and for refusals); one more is closed at once.
pub const MAX_CONNECTIONS: usize = MAX_STREAMS + 16;

/// Serves `app` on `listener`'s connections, each over HTTP/1.1 with
/// [`HEADER_TIMEOUT`] to send its request's headers, at most
/// [`MAX_CONNECTIONS`] at once.
async fn accept(listener: tokio::net::TcpListener, app: Router) {
    use hyper_util::rt::{TokioIo, TokioTimer};
    let slots = std::sync::Arc::new(tokio::sync::Semaphore::new(MAX_CONNECTIONS));
    loop {
        let Ok((stream, _)) = listener.accept().await else { continue };
        let Ok(slot) = slots.clone().try_acquire_owned() else {
            drop(stream);
            continue;
        };
        let service = hyper_util::service::TowerToHyperService::new(app.clone());
        tokio::spawn(async move {
            let _slot = slot;
            let connection = hyper::server::conn::http1::Builder::new()
                .timer(TokioTimer::new())
                .header_read_timeout(HEADER_TIMEOUT)
                .serve_connection(TokioIo::new(stream), service);
            let _ = connection.await;
        });
    }
}

/// On loopback, a request must name this machine in its `Host`
/// (`127.0.0.1`, `localhost` or `[::1]`, with the port): a page of another
/// site that renamed itself to 127.0.0.1 (DNS rebinding) names its own
/// host, and is refused (403), as is a request with more than one `Host`
/// (every one would have to be checked, and servers differ on which
/// counts). A request without `Host` (HTTP/1.0 tools) is served; on
/// another address the user chose, every host is.
async fn named_here(
    axum::extract::State(s): axum::extract::State<Shared>,
    req: axum::extract::Request,
    next: axum::middleware::Next,
) -> axum::response::Response {
    let hosts = req.headers().get_all(axum::http::header::HOST).iter().count();
    if s.loopback.is_some() && hosts > 1 {
        let why = "the live view answers only requests with one Host";
        return (axum::http::StatusCode::FORBIDDEN, why).into_response();
    }
    if let (Some(port), Some(host)) = (s.loopback, req.headers().get(axum::http::header::HOST)) {
        let here = host.to_str().ok().and_then(|h| h.rsplit_once(':')).is_some_and(|(name, p)| {
            p.parse::<u16>().ok() == Some(port)
                && ["127.0.0.1", "localhost", "[::1]"].contains(&name.to_ascii_lowercase().as_str())
        });
        if !here {
            let why = "the live view answers only requests for this machine (Host 127.0.0.1:PORT)";
            return (axum::http::StatusCode::FORBIDDEN, why).into_response();
        }
    }
    next.run(req).await
}

async fn page_of(axum::extract::State(s): axum::extract::State<Shared>) -> impl IntoResponse {
    Html(s.page.to_string())
}

async fn events_of(
    axum::extract::State(s): axum::extract::State<Shared>,
) -> axum::response::Response {
    let Some(open) = Open::new(&s.open) else {
        let why = format!("more than {MAX_STREAMS} event streams are open");
        return (axum::http::StatusCode::SERVICE_UNAVAILABLE, why).into_response();
    };
    // The history and the subscription at one moment, under the lock.
    let (past, rx) = match s.history.lock() {
        Ok(h) => (h.iter().cloned().collect::<Vec<_>>(), s.tx.subscribe()),
        Err(_) => (Vec::new(), s.tx.subscribe()),
    };
    let past = tokio_stream::iter(past);
    // A page too slow for the stream misses messages (`Lagged`): skip them.
    let new = BroadcastStream::new(rx).filter_map(Result::ok);
    let stream = past.chain(new).take_while(|text| !text.is_empty()).map(move |text| {
        let _counted = &open;
        Ok::<Event, std::convert::Infallible>(Event::default().data(&*text))
    });
    Sse::new(stream).keep_alive(KeepAlive::default()).into_response()
}

/// A deployment's live view: the server and what it was told
/// ([`crate::deployment::view::LiveView`]); the monitor tells it what its
/// judge sees, at most five times a second.
#[derive(Debug)]
pub struct Live {
    server: WebView,
    view: crate::deployment::view::LiveView,
    last_us: Option<u64>,
}

impl Live {
    /// Serves deployment `d`'s live page on `addr`, the view's time 0 at
    /// `t0_us` (Unix µs).
    ///
    /// # Errors
    /// The address cannot be bound.
    pub fn start(
        d: &crate::deployment::Deployment,
        addr: SocketAddr,
        t0_us: u64,
    ) -> Result<Live, WebError> {
        let view = crate::deployment::view::LiveView::new(d, t0_us);
        let title = format!("{}: the live view of its deployment", d.mission.name);
        let server = WebView::serve(addr, view.page(d, &title))?;
        Ok(Live { server, view, last_us: None })
    }

    /// Where it listens.
    pub fn addr(&self) -> SocketAddr {
        self.server.addr()
    }

    /// Tells the pages what `judge` saw since the last time, if a fifth of a
    /// second passed (or `now` says so).
    pub fn observe(
        &mut self,
        d: &crate::deployment::Deployment,
        judge: &crate::deployment::Judge<'_>,
        now_us: u64,
        now: bool,
    ) {
        if !now && self.last_us.is_some_and(|l| now_us.saturating_sub(l) < 200_000) {
            return;
        }
        self.last_us = Some(now_us);
        let events = self.view.update(d, &judge.seen(), now_us);
        self.server.send(&events);
    }

    /// Tells the pages the station re-flashes `robot` to resume at `resume`.
    pub fn reflash(
        &self,
        d: &crate::deployment::Deployment,
        robot: usize,
        resume: &shared_proto::deploy::Resume,
        now_us: u64,
    ) {
        self.server.send(&[self.view.reflash(d, robot, resume, now_us)]);
    }

    /// The next run of a replan.
    pub fn next_run(&mut self) {
        self.view.next_run();
    }

    /// The deployment ended with `report` (its runs together): the pages
    /// are told, and every page's stream ends once it has sent it all
    /// (waited for up to 5 s).
    pub fn close(&self, report: &crate::deployment::MonitorReport) {
        self.server.send(&[self.view.end(report, sim_hal::now_us())]);
        self.server.close(std::time::Duration::from_secs(5));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::{BufRead, BufReader, Write};

    /// Opens `GET path` on `addr` and reads its status line (the body, an
    /// event stream, stays open with the connection).
    fn open(addr: SocketAddr, path: &str) -> (String, BufReader<std::net::TcpStream>) {
        open_as(addr, path, &addr.to_string())
    }

    /// [`open`], the request naming `host`.
    fn open_as(
        addr: SocketAddr,
        path: &str,
        host: &str,
    ) -> (String, BufReader<std::net::TcpStream>) {
        let mut s = std::net::TcpStream::connect(addr).unwrap();
        s.set_read_timeout(Some(std::time::Duration::from_secs(30))).unwrap();
        write!(s, "GET {path} HTTP/1.1\r\nHost: {host}\r\n\r\n").unwrap();
        let mut r = BufReader::new(s);
        let mut line = String::new();
        r.read_line(&mut line).unwrap();
        (line, r)
    }

    #[test]
    fn it_serves_the_page_and_the_events_to_this_machine_only_and_to_a_bounded_number_of_pages() {
        let web = WebView::serve("127.0.0.1:0".parse().unwrap(), "<p>page</p>".into()).unwrap();
        let addr = web.addr();
        assert!(addr.ip().is_loopback());
        assert!(open(addr, "/").0.contains("200"));
        assert!(open(addr, "/tables").0.contains("404"));
        assert!(open(addr, "/../etc/passwd").0.contains("404"));
        // Another site's page that had its name point here (DNS rebinding).
        for host in ["evil.example:80", &format!("evil.example:{}", addr.port()), "127.0.0.1:1"] {
            assert!(open_as(addr, "/", host).0.contains("403"), "{host}");
            assert!(open_as(addr, "/events", host).0.contains("403"), "{host}");
        }
        assert!(open_as(addr, "/", &format!("localhost:{}", addr.port())).0.contains("200"));
        // A connection that never sends a request is closed after the
        // header timeout (it does not hold a place for as long as it likes).
        {
            use std::io::Read;
            let t0 = std::time::Instant::now();
            let mut idle = std::net::TcpStream::connect(addr).unwrap();
            idle.set_read_timeout(Some(HEADER_TIMEOUT * 3)).unwrap();
            let mut rest = Vec::new();
            let closed = idle.read_to_end(&mut rest).is_ok();
            assert!(closed, "an idle connection stayed open {:?}", t0.elapsed());
            assert!(t0.elapsed() >= HEADER_TIMEOUT / 2, "closed at once: {:?}", t0.elapsed());
        }
        // Two Host headers, the first of this machine: refused.
        assert!(open_as(addr, "/", &format!("{addr}\r\nHost: evil.example:80")).0.contains("403"));
        web.send(&[serde_json::json!({"kind": "step", "t": 1.0})]);
        let mut streams: Vec<_> = (0..MAX_STREAMS).map(|_| open(addr, "/events")).collect();
        for (status, _) in &streams {
            assert!(status.contains("200"), "{status}");
        }
        let (status, _) = open(addr, "/events");
        assert!(status.contains("503"), "{status}");
        // A page that goes frees its place (the server sees it when it
        // next writes to it: the end of the run here).
        let (_, mut first) = streams.remove(0);
        let mut line = String::new();
        while !line.starts_with("data: ") {
            line.clear();
            first.read_line(&mut line).unwrap();
        }
        assert!(line.contains(r#""kind":"step""#), "{line}");
        drop(first);
        web.close(std::time::Duration::from_secs(10));
        drop(streams);
        let until = std::time::Instant::now() + std::time::Duration::from_secs(10);
        while web.shared.open.load(std::sync::atomic::Ordering::SeqCst) > 0 {
            assert!(std::time::Instant::now() < until, "the streams never ended");
            std::thread::sleep(std::time::Duration::from_millis(10));
        }
        assert!(open(addr, "/events").0.contains("200"));
    }
}
