//! The operators' web dashboard (the paper's Android app, in any phone or desktop browser),
//! served by the server itself (`fire-wsn server --http ADDR`): every asset is compiled into
//! the binary, nothing comes from a CDN.
//!
//! # HTTP API
//! Every `/api` call but `login` needs the `fire_wsn_session` cookie that `login` sets
//! (`HttpOnly`, `SameSite=Strict`, `Secure` under TLS; a random server-side session id that
//! expires after 12 h, or 30 min unused, and that `logout` revokes) or an
//! `Authorization: Bearer TOKEN` header with an operator or viewer token (for scripts). A
//! user sees and commands only the sites where they have a role. `site` defaults to the
//! server's own. Request bodies are limited to 16 KiB.
//!
//! | method, path | body → answer |
//! |---|---|
//! | `POST /api/login` | `{"user": U, "password": P}` or `{"token": T}` → `{"role", "site", "user", "roles"}`, sets the cookie; 401 and logged if refused |
//! | `POST /api/logout` | revokes the session, clears the cookie |
//! | `GET /api/whoami` | as login |
//! | `GET /api/sites` | `["site", …]` (open sites where the user has a role) |
//! | `GET /api/snapshot?site=S` | [`Snapshot`](crate::proto::Snapshot) (refused commands for operators only) |
//! | `GET /api/history?site=S&node=N` | [`HistoryPoint`](crate::proto::HistoryPoint)s, one per [`HISTORY_STEP_S`](super::HISTORY_STEP_S) |
//! | `GET /api/stream?site=S` | server-sent events: `reading` and `event`, each a [`Down`] line |
//! | `POST /api/command?site=S` | a [`Command`] → `{"ok", "id", "detail"}`; 403 for viewers (and logged), 409 if refused |
//!
//! A POST must be `application/json` (a cross-site form cannot send that without a CORS
//! preflight, which the server never grants) and, if it carries an `Origin`, come from this
//! server; with `SameSite=Strict` this is the CSRF defence.
use std::convert::Infallible;
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;

use axum::Json;
use axum::Router;
use axum::extract::{ConnectInfo, Query, State};
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::response::sse::{Event as SseEvent, KeepAlive, Sse};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use serde::Deserialize;
use serde_json::json;
use tokio::net::TcpListener;
use tokio::sync::watch;
use tokio_stream::StreamExt;
use tokio_stream::wrappers::BroadcastStream;

use super::hub::{Shared, Site};
use super::jobs::Job;
use super::users::{SESSION_TTL, Who};
use crate::proto::{Command, Down, Role};
use crate::tls::BoxIo;

const INDEX: &str = include_str!("../../web/index.html");
const APP_JS: &str = include_str!("../../web/app.js");
const APP_CSS: &str = include_str!("../../web/app.css");
const COOKIE: &str = "fire_wsn_session";
/// The largest request body, bytes.
const BODY_LIMIT: usize = 16 << 10;

type Sh = Arc<Shared>;

/// An API error: status and a JSON `{"error": …}` body.
struct ApiError(StatusCode, String);

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        (self.0, Json(json!({ "error": self.1 }))).into_response()
    }
}

type ApiResult<T> = Result<T, ApiError>;

/// Serves the dashboard on `listener` (over TLS with `tls`) until `stop` turns true.
pub(crate) async fn serve(
    listener: TcpListener,
    tls: Option<tokio_rustls::TlsAcceptor>,
    sh: Sh,
    mut stop: watch::Receiver<bool>,
) {
    let app = router(sh);
    let listener = match WebListener::new(listener, tls, stop.clone()) {
        Ok(l) => l,
        Err(e) => {
            tracing::error!("dashboard listener: {e}");
            return;
        }
    };
    let served = axum::serve(listener, app.into_make_service_with_connect_info::<Peer>())
        .with_graceful_shutdown(async move {
            // a dropped sender also means stop
            let _ = stop.wait_for(|s| *s).await;
        })
        .await;
    if let Err(e) = served {
        tracing::error!("dashboard: {e}");
    }
}

/// The dashboard's listener: TCP, and TLS handshakes done beside the accept loop (within
/// [`HELLO_TIMEOUT`](super::tcp::HELLO_TIMEOUT)), so a slow handshake never holds up the
/// next connection.
struct WebListener {
    ready: tokio::sync::mpsc::Receiver<(BoxIo, SocketAddr)>,
    local: SocketAddr,
}

impl WebListener {
    fn new(
        l: TcpListener,
        tls: Option<tokio_rustls::TlsAcceptor>,
        mut stop: watch::Receiver<bool>,
    ) -> std::io::Result<Self> {
        let local = l.local_addr()?;
        let (tx, ready) = tokio::sync::mpsc::channel::<(BoxIo, SocketAddr)>(64);
        tokio::spawn(async move {
            loop {
                let (s, peer) = tokio::select! {
                    a = l.accept() => match a {
                        Ok(x) => x,
                        Err(e) => {
                            tracing::warn!("dashboard accept: {e}");
                            tokio::time::sleep(Duration::from_millis(50)).await;
                            continue;
                        }
                    },
                    _ = stop.changed() => return,
                };
                let Some(tls) = tls.clone() else {
                    if tx.send((Box::new(s), peer)).await.is_err() {
                        return;
                    }
                    continue;
                };
                let tx = tx.clone();
                tokio::spawn(async move {
                    match tokio::time::timeout(super::tcp::HELLO_TIMEOUT, tls.accept(s)).await {
                        Ok(Ok(io)) => {
                            // the server may be stopping
                            let _ = tx.send((Box::new(io), peer)).await;
                        }
                        Ok(Err(e)) => tracing::warn!(%peer, "dashboard TLS handshake: {e}"),
                        Err(_) => tracing::warn!(%peer, "dashboard TLS handshake timed out"),
                    }
                });
            }
        });
        Ok(Self { ready, local })
    }
}

impl axum::serve::Listener for WebListener {
    type Io = BoxIo;
    type Addr = SocketAddr;

    async fn accept(&mut self) -> (BoxIo, SocketAddr) {
        match self.ready.recv().await {
            Some(x) => x,
            // the accept loop ended (the server is stopping): no more connections
            None => std::future::pending().await,
        }
    }

    fn local_addr(&self) -> std::io::Result<SocketAddr> {
        Ok(self.local)
    }
}

/// A request's peer address.
#[derive(Debug, Clone, Copy)]
struct Peer(SocketAddr);

impl axum::extract::connect_info::Connected<axum::serve::IncomingStream<'_, WebListener>> for Peer {
    fn connect_info(s: axum::serve::IncomingStream<'_, WebListener>) -> Self {
        Peer(*s.remote_addr())
    }
}

fn router(sh: Sh) -> Router {
    Router::new()
        .route(
            "/",
            get(|| async { asset(INDEX, "text/html; charset=utf-8") }),
        )
        .route(
            "/app.js",
            get(|| async { asset(APP_JS, "text/javascript; charset=utf-8") }),
        )
        .route(
            "/app.css",
            get(|| async { asset(APP_CSS, "text/css; charset=utf-8") }),
        )
        .route("/api/login", post(login))
        .route("/api/logout", post(logout))
        .route("/api/whoami", get(whoami))
        .route("/api/sites", get(sites))
        .route("/api/snapshot", get(snapshot))
        .route("/api/history", get(history))
        .route("/api/stream", get(stream))
        .route("/api/command", post(command))
        .layer(axum::extract::DefaultBodyLimit::max(BODY_LIMIT))
        .with_state(sh)
}

fn asset(body: &'static str, kind: &'static str) -> Response {
    let mut r = body.into_response();
    let h = r.headers_mut();
    h.insert(header::CONTENT_TYPE, HeaderValue::from_static(kind));
    h.insert(
        header::CONTENT_SECURITY_POLICY,
        HeaderValue::from_static(
            "default-src 'self'; img-src 'self' data:; object-src 'none'; frame-ancestors 'none'",
        ),
    );
    h.insert(
        header::X_CONTENT_TYPE_OPTIONS,
        HeaderValue::from_static("nosniff"),
    );
    h.insert(
        header::REFERRER_POLICY,
        HeaderValue::from_static("no-referrer"),
    );
    h.insert(header::CACHE_CONTROL, HeaderValue::from_static("no-cache"));
    r
}

/// A cookie's value in a request.
fn cookie(headers: &HeaderMap, name: &str) -> Option<String> {
    headers
        .get_all(header::COOKIE)
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| v.split(';'))
        .filter_map(|kv| kv.trim().split_once('='))
        .find(|(k, _)| *k == name)
        .map(|(_, v)| v.to_string())
}

/// A bearer token of a request.
fn bearer(headers: &HeaderMap) -> Option<String> {
    headers
        .get(header::AUTHORIZATION)?
        .to_str()
        .ok()?
        .strip_prefix("Bearer ")
        .map(str::to_string)
}

/// Who is behind a request: its session, else a role token in a bearer header; else 401.
fn who(sh: &Shared, headers: &HeaderMap) -> ApiResult<Who> {
    if let Some(w) = cookie(headers, COOKIE).and_then(|id| sh.sessions.get(&id)) {
        return Ok(w);
    }
    bearer(headers)
        .and_then(|t| sh.creds.client(&t))
        .ok_or_else(|| ApiError(StatusCode::UNAUTHORIZED, "log in first".into()))
}

/// Who is behind a request and their role at `site`; 403 without one.
fn role_at(sh: &Shared, headers: &HeaderMap, site: &str) -> ApiResult<(Who, Role)> {
    let w = who(sh, headers)?;
    match w.role_at(site) {
        Some(r) => Ok((w, r)),
        None => Err(ApiError(
            StatusCode::FORBIDDEN,
            format!("no role at site `{site}`"),
        )),
    }
}

/// Refuses a request whose `Origin` is not this server (a page elsewhere driving the
/// browser); requests without one (scripts, same-origin GETs) pass.
fn same_origin(headers: &HeaderMap) -> ApiResult<()> {
    let Some(origin) = headers.get(header::ORIGIN).and_then(|o| o.to_str().ok()) else {
        return Ok(());
    };
    let host = headers.get(header::HOST).and_then(|h| h.to_str().ok());
    let origin_host = origin.split_once("://").map(|(_, h)| h);
    if host.is_some() && origin_host == host {
        Ok(())
    } else {
        Err(ApiError(
            StatusCode::FORBIDDEN,
            format!("origin `{origin}` is not this server"),
        ))
    }
}

/// What login and whoami answer: the role at the own site (or the first site with one), the
/// user and every site's role.
fn identity(sh: &Shared, w: &Who) -> serde_json::Value {
    let sites: Vec<String> = sh.allowed.iter().cloned().collect();
    let roles: serde_json::Map<String, serde_json::Value> = sites
        .iter()
        .filter_map(|s| w.role_at(s).map(|r| (s.clone(), json!(r))))
        .collect();
    let site = if w.role_at(&sh.own_site).is_some() {
        Some(sh.own_site.clone())
    } else {
        roles.keys().next().cloned()
    };
    let role = site.as_deref().and_then(|s| w.role_at(s));
    json!({ "role": role, "site": site, "user": w.user(), "roles": roles })
}

#[derive(Deserialize)]
struct SiteQuery {
    site: Option<String>,
}

/// The site a request names (default the own site), after checking the requester's role
/// there: who, their role, the site (403 without a role, 404 if it is not open).
fn site_for(
    sh: &Shared,
    headers: &HeaderMap,
    site: Option<&str>,
) -> ApiResult<(Who, Role, Arc<Site>)> {
    let name = site.unwrap_or(&sh.own_site);
    let (w, r) = role_at(sh, headers, name)?;
    let s = sh
        .existing(name)
        .ok_or_else(|| ApiError(StatusCode::NOT_FOUND, format!("no site `{name}`")))?;
    Ok((w, r, s))
}

fn stopping() -> ApiError {
    ApiError(
        StatusCode::SERVICE_UNAVAILABLE,
        "the server is stopping".into(),
    )
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Login {
    /// A user name (then `password`), or none (then `token`).
    #[serde(default)]
    user: Option<String>,
    #[serde(default)]
    password: Option<String>,
    #[serde(default)]
    token: Option<String>,
}

async fn login(
    State(sh): State<Sh>,
    ConnectInfo(Peer(peer)): ConnectInfo<Peer>,
    headers: HeaderMap,
    Json(l): Json<Login>,
) -> ApiResult<Response> {
    same_origin(&headers)?;
    let secret = l.password.or(l.token).unwrap_or_default();
    match sh.authenticate(l.user.as_deref(), &secret).await {
        Some(w) => {
            let body = identity(&sh, &w);
            tracing::info!(peer = %peer, who = %w.label("http"), "dashboard login");
            let id = sh.sessions.create(w);
            let secure = if sh.https { "; Secure" } else { "" };
            let cookie = format!(
                "{COOKIE}={id}; Path=/; HttpOnly; SameSite=Strict; Max-Age={}{secure}",
                SESSION_TTL.as_secs()
            );
            let mut resp = Json(body).into_response();
            let v = HeaderValue::from_str(&cookie)
                .map_err(|_| ApiError(StatusCode::INTERNAL_SERVER_ERROR, "cookie".into()))?;
            resp.headers_mut().insert(header::SET_COOKIE, v);
            Ok(resp)
        }
        None => {
            let why = match l.user {
                Some(_) => "unknown user or wrong password",
                None => "unknown token",
            };
            sh.refusal(&sh.own_site, &peer.ip().to_string(), "http login", why);
            tokio::time::sleep(sh.hello_failed(peer.ip())).await;
            Err(ApiError(StatusCode::UNAUTHORIZED, why.into()))
        }
    }
}

async fn logout(State(sh): State<Sh>, headers: HeaderMap) -> ApiResult<Response> {
    same_origin(&headers)?;
    if let Some(id) = cookie(&headers, COOKIE) {
        sh.sessions.revoke(&id);
    }
    let mut r = Json(json!({})).into_response();
    r.headers_mut().insert(
        header::SET_COOKIE,
        HeaderValue::from_static("fire_wsn_session=; Path=/; HttpOnly; SameSite=Strict; Max-Age=0"),
    );
    Ok(r)
}

async fn whoami(State(sh): State<Sh>, headers: HeaderMap) -> ApiResult<Response> {
    let w = who(&sh, &headers)?;
    Ok(Json(identity(&sh, &w)).into_response())
}

async fn sites(State(sh): State<Sh>, headers: HeaderMap) -> ApiResult<Response> {
    let w = who(&sh, &headers)?;
    let names: Vec<String> = sh
        .all()
        .iter()
        .map(|s| s.name.clone())
        .filter(|s| w.role_at(s).is_some())
        .collect();
    Ok(Json(names).into_response())
}

async fn snapshot(
    State(sh): State<Sh>,
    headers: HeaderMap,
    Query(q): Query<SiteQuery>,
) -> ApiResult<Response> {
    let (_, r, site) = site_for(&sh, &headers, q.site.as_deref())?;
    let operator = r == Role::Operator;
    let snap = site
        .ask(|reply| Job::Snapshot { operator, reply })
        .await
        .ok_or_else(stopping)?;
    Ok(Json(snap).into_response())
}

#[derive(Deserialize)]
struct HistoryQuery {
    site: Option<String>,
    node: u16,
}

async fn history(
    State(sh): State<Sh>,
    headers: HeaderMap,
    Query(q): Query<HistoryQuery>,
) -> ApiResult<Response> {
    let (_, _, site) = site_for(&sh, &headers, q.site.as_deref())?;
    let node = q.node;
    let h = site
        .ask(|reply| Job::History { node, reply })
        .await
        .ok_or_else(stopping)?;
    Ok(Json(h).into_response())
}

/// The SSE event name of a [`Down`] line (its `type`, which serde writes first).
fn kind_of(line: &str) -> &str {
    line.strip_prefix(r#"{"type":""#)
        .and_then(|r| r.split('"').next())
        .unwrap_or("message")
}

async fn stream(
    State(sh): State<Sh>,
    headers: HeaderMap,
    Query(q): Query<SiteQuery>,
) -> ApiResult<Response> {
    let (_, _, site) = site_for(&sh, &headers, q.site.as_deref())?;
    let events = BroadcastStream::new(site.out.subscribe()).map(|m| {
        Ok::<_, Infallible>(match m {
            Ok(m) => {
                let line = m.line.trim_end();
                SseEvent::default().event(kind_of(line)).data(line)
            }
            // the page reloads its snapshot on `lagged`: nothing is silently missed
            Err(e) => SseEvent::default().event("lagged").data(e.to_string()),
        })
    });
    Ok(Sse::new(events)
        .keep_alive(KeepAlive::new().interval(Duration::from_secs(15)))
        .into_response())
}

async fn command(
    State(sh): State<Sh>,
    ConnectInfo(Peer(peer)): ConnectInfo<Peer>,
    headers: HeaderMap,
    Query(q): Query<SiteQuery>,
    Json(c): Json<Command>,
) -> ApiResult<Response> {
    same_origin(&headers)?;
    let (w, r, site) = site_for(&sh, &headers, q.site.as_deref())?;
    // viewers' commands go to the site too: it refuses and logs them
    let d = sh
        .command(&site, r, &w.label(&format!("http {peer}")), c)
        .await;
    let Down::Result { ok, id, detail } = d else {
        return Err(ApiError(
            StatusCode::INTERNAL_SERVER_ERROR,
            format!("{d:?}"),
        ));
    };
    let status = match (ok, r) {
        (true, _) => StatusCode::OK,
        (false, Role::Viewer) => StatusCode::FORBIDDEN,
        (false, _) => StatusCode::CONFLICT,
    };
    Ok((
        status,
        Json(json!({ "ok": ok, "id": id, "detail": detail })),
    )
        .into_response())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cookies_and_bearer_tokens_are_read_and_foreign_origins_refused() {
        let mut h = HeaderMap::new();
        assert_eq!(bearer(&h), None);
        h.insert(header::AUTHORIZATION, HeaderValue::from_static("Bearer b"));
        assert_eq!(bearer(&h).as_deref(), Some("b"));
        h.insert(
            header::COOKIE,
            HeaderValue::from_static("x=1; fire_wsn_session=c; y=2"),
        );
        assert_eq!(cookie(&h, COOKIE).as_deref(), Some("c"));
        assert!(same_origin(&h).is_ok(), "no Origin: a script");
        h.insert(header::HOST, HeaderValue::from_static("panel:8080"));
        h.insert(
            header::ORIGIN,
            HeaderValue::from_static("http://panel:8080"),
        );
        assert!(same_origin(&h).is_ok());
        h.insert(
            header::ORIGIN,
            HeaderValue::from_static("http://evil.example"),
        );
        assert!(same_origin(&h).is_err());
    }

    #[test]
    fn sse_event_names_are_the_line_types() {
        let l = crate::proto::line(&Down::Ack { seq: 3, epoch: 0 });
        assert_eq!(kind_of(l.trim_end()), "ack");
        assert_eq!(kind_of("garbage"), "message");
    }
}
