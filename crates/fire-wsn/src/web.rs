//! The operators' web dashboard (the paper's Android app, in any phone or desktop browser),
//! served by the server itself (`fire-wsn server --http ADDR`): every asset is compiled into
//! the binary, nothing comes from a CDN.
//!
//! # HTTP API
//! Every `/api` call but `login` needs the `fire_wsn_token` cookie that `login` sets
//! (`HttpOnly`, `SameSite=Strict`) or an `Authorization: Bearer TOKEN` header; operator and
//! viewer tokens are accepted, a gateway token is not. `site` defaults to the server's own.
//!
//! | method, path | body → answer |
//! |---|---|
//! | `POST /api/login` | `{"token": T}` → `{"role": "operator"}`, sets the cookie; 401 and logged if unknown |
//! | `POST /api/logout` | clears the cookie |
//! | `GET /api/whoami` | `{"role": R, "site": OWN}` |
//! | `GET /api/sites` | `["site", …]` (open sites) |
//! | `GET /api/snapshot?site=S` | [`Snapshot`](crate::proto::Snapshot) (refused commands for operators only) |
//! | `GET /api/history?site=S&node=N` | [`HistoryPoint`](crate::proto::HistoryPoint)s, one per [`HISTORY_STEP_S`](crate::server::HISTORY_STEP_S) |
//! | `GET /api/stream?site=S` | server-sent events: `reading` and `event`, each a [`Down`] line |
//! | `POST /api/command?site=S` | a [`Command`] → `{"ok", "id", "detail"}`; 403 for viewers (and logged), 409 if refused |
//!
//! A POST must be `application/json` (a cross-site form cannot send that without a CORS
//! preflight, which the server never grants); with `SameSite=Strict` this is the CSRF defence.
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

use crate::proto::{Command, Down, Role};
use crate::server::{Job, Shared, Site};

const INDEX: &str = include_str!("../web/index.html");
const APP_JS: &str = include_str!("../web/app.js");
const APP_CSS: &str = include_str!("../web/app.css");
const COOKIE: &str = "fire_wsn_token";

type Sh = Arc<Shared>;

/// An API error: status and a JSON `{"error": …}` body.
struct ApiError(StatusCode, String);

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        (self.0, Json(json!({ "error": self.1 }))).into_response()
    }
}

type ApiResult<T> = Result<T, ApiError>;

/// Serves the dashboard on `listener` until `stop` turns true.
pub(crate) async fn serve(listener: TcpListener, sh: Sh, mut stop: watch::Receiver<bool>) {
    let app = router(sh);
    let _ = axum::serve(
        listener,
        app.into_make_service_with_connect_info::<SocketAddr>(),
    )
    .with_graceful_shutdown(async move {
        let _ = stop.wait_for(|s| *s).await;
    })
    .await;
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

/// The token of a request: the cookie, else a bearer header.
fn token(headers: &HeaderMap) -> Option<String> {
    let cookie = headers
        .get_all(header::COOKIE)
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| v.split(';'))
        .filter_map(|kv| kv.trim().split_once('='))
        .find(|(k, _)| *k == COOKIE)
        .map(|(_, v)| v.to_string());
    cookie.or_else(|| {
        headers
            .get(header::AUTHORIZATION)?
            .to_str()
            .ok()?
            .strip_prefix("Bearer ")
            .map(str::to_string)
    })
}

/// The client role of a request (operator or viewer), else 401.
fn role(sh: &Shared, headers: &HeaderMap) -> ApiResult<Role> {
    match token(headers).and_then(|t| sh.creds.tokens.role(&t)) {
        Some(r @ (Role::Operator | Role::Viewer)) => Ok(r),
        _ => Err(ApiError(StatusCode::UNAUTHORIZED, "log in first".into())),
    }
}

#[derive(Deserialize)]
struct SiteQuery {
    site: Option<String>,
}

fn site_of(sh: &Shared, q: &SiteQuery) -> ApiResult<Arc<Site>> {
    let name = q.site.as_deref().unwrap_or(&sh.own_site);
    sh.existing(name)
        .ok_or_else(|| ApiError(StatusCode::NOT_FOUND, format!("no site `{name}`")))
}

fn stopping() -> ApiError {
    ApiError(
        StatusCode::SERVICE_UNAVAILABLE,
        "the server is stopping".into(),
    )
}

#[derive(Deserialize)]
struct Login {
    token: String,
}

async fn login(
    State(sh): State<Sh>,
    ConnectInfo(peer): ConnectInfo<SocketAddr>,
    Json(l): Json<Login>,
) -> ApiResult<Response> {
    match sh.creds.tokens.role(&l.token) {
        Some(r @ (Role::Operator | Role::Viewer)) => {
            let cookie = format!(
                "{COOKIE}={}; Path=/; HttpOnly; SameSite=Strict; Max-Age=43200",
                l.token
            );
            let mut resp = Json(json!({ "role": r, "site": sh.own_site })).into_response();
            let v = HeaderValue::from_str(&cookie)
                .map_err(|_| ApiError(StatusCode::BAD_REQUEST, "token not printable".into()))?;
            resp.headers_mut().insert(header::SET_COOKIE, v);
            Ok(resp)
        }
        other => {
            let why = match other {
                None => "unknown token".to_string(),
                Some(r) => format!("a {r:?} token cannot log in to the dashboard"),
            };
            sh.refusal(&sh.own_site, &peer.ip().to_string(), "http login", &why);
            tokio::time::sleep(sh.hello_failed(peer.ip())).await;
            Err(ApiError(StatusCode::UNAUTHORIZED, why))
        }
    }
}

async fn logout() -> Response {
    let mut r = Json(json!({})).into_response();
    r.headers_mut().insert(
        header::SET_COOKIE,
        HeaderValue::from_static("fire_wsn_token=; Path=/; HttpOnly; SameSite=Strict; Max-Age=0"),
    );
    r
}

async fn whoami(State(sh): State<Sh>, headers: HeaderMap) -> ApiResult<Response> {
    let r = role(&sh, &headers)?;
    Ok(Json(json!({ "role": r, "site": sh.own_site })).into_response())
}

async fn sites(State(sh): State<Sh>, headers: HeaderMap) -> ApiResult<Response> {
    role(&sh, &headers)?;
    let names: Vec<String> = sh.all().iter().map(|s| s.name.clone()).collect();
    Ok(Json(names).into_response())
}

async fn snapshot(
    State(sh): State<Sh>,
    headers: HeaderMap,
    Query(q): Query<SiteQuery>,
) -> ApiResult<Response> {
    let operator = role(&sh, &headers)? == Role::Operator;
    let site = site_of(&sh, &q)?;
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
    role(&sh, &headers)?;
    let site = site_of(&sh, &SiteQuery { site: q.site })?;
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
    role(&sh, &headers)?;
    let site = site_of(&sh, &q)?;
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
    ConnectInfo(peer): ConnectInfo<SocketAddr>,
    headers: HeaderMap,
    Query(q): Query<SiteQuery>,
    Json(c): Json<Command>,
) -> ApiResult<Response> {
    let r = role(&sh, &headers)?;
    let site = site_of(&sh, &q)?;
    // viewers' commands go to the site too: it refuses and logs them
    let d = sh.command(&site, r, &format!("http {peer}"), c).await;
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
    fn tokens_come_from_the_cookie_then_the_bearer_header() {
        let mut h = HeaderMap::new();
        assert_eq!(token(&h), None);
        h.insert(header::AUTHORIZATION, HeaderValue::from_static("Bearer b"));
        assert_eq!(token(&h).as_deref(), Some("b"));
        h.insert(
            header::COOKIE,
            HeaderValue::from_static("x=1; fire_wsn_token=c; y=2"),
        );
        assert_eq!(token(&h).as_deref(), Some("c"));
    }

    #[test]
    fn sse_event_names_are_the_line_types() {
        let l = crate::proto::line(&Down::Ack { seq: 3, epoch: 0 });
        assert_eq!(kind_of(l.trim_end()), "ack");
        assert_eq!(kind_of("garbage"), "message");
    }
}
