//! What a request must carry before any handler sees it, so that no other web page the
//! animator visits can drive the server:
//!
//! - `Host` names this server: its bound address, a loopback name with its port, or a name
//!   given by `--allow-host` (a page on another name reached through DNS rebinding is
//!   refused, 403);
//! - an `Origin`, where the browser sends one, is `http://` and that same host (a cross-site
//!   page is refused, 403);
//! - where the server has a token (`--token`, required off loopback), the request carries it:
//!   `Authorization: Bearer TOKEN`, the cookie `s2a_token`, or `?token=` on the page's URL,
//!   which sets that cookie (refused otherwise, 401);
//! - a `POST` body is `Content-Type: application/json` (a "simple" cross-site form or
//!   `text/plain` request is refused, 415).

use std::net::SocketAddr;
use std::sync::Arc;

use axum::extract::{Request, State};
use axum::http::{Method, StatusCode, header};
use axum::middleware::Next;
use axum::response::Response;

use super::error;

/// The names a request's `Host` may carry.
#[derive(Debug, Clone)]
pub struct Guard {
    /// `IP:PORT` of the listener, and the loopback names with its port.
    hosts: Vec<String>,
    /// The secret every request must carry, where set.
    token: Option<String>,
}

/// The cookie that carries the token.
const COOKIE: &str = "s2a_token";

/// What a request shows of itself to [`Guard::refusal`].
#[derive(Debug, Clone, Copy, Default)]
pub struct Seen<'a> {
    /// `Host`.
    pub host: Option<&'a str>,
    /// `Origin`.
    pub origin: Option<&'a str>,
    /// `Content-Type`.
    pub content_type: Option<&'a str>,
    /// `Authorization`.
    pub authorization: Option<&'a str>,
    /// `Cookie`.
    pub cookie: Option<&'a str>,
    /// The URL's query.
    pub query: Option<&'a str>,
}

/// Whether `a` and `b` are equal, in time that depends only on their lengths.
fn same_secret(a: &str, b: &str) -> bool {
    a.len() == b.len() && a.bytes().zip(b.bytes()).fold(0u8, |d, (x, y)| d | (x ^ y)) == 0
}

impl Guard {
    /// The guard of a server bound to `addr`, also answering to the names in `allowed`
    /// (with or without a port), requiring `token` where given.
    pub fn new(addr: SocketAddr, allowed: &[String], token: Option<String>) -> Self {
        let port = addr.port();
        let mut hosts = vec![
            addr.to_string(),
            format!("localhost:{port}"),
            format!("127.0.0.1:{port}"),
            format!("[::1]:{port}"),
        ];
        for name in allowed {
            hosts.push(name.clone());
            hosts.push(format!("{name}:{port}"));
        }
        Self { hosts, token }
    }

    /// Whether `seen` carries the token (always, where there is none); `Some(true)` where it
    /// came in the query, so the answer should set the cookie.
    fn token_in(&self, seen: &Seen) -> Option<bool> {
        let Some(token) = &self.token else {
            return Some(false);
        };
        let bearer = seen
            .authorization
            .and_then(|a| a.strip_prefix("Bearer "))
            .is_some_and(|t| same_secret(t.trim(), token));
        let cookie = seen.cookie.is_some_and(|c| {
            c.split(';')
                .filter_map(|kv| kv.trim().split_once('='))
                .any(|(k, v)| k == COOKIE && same_secret(v, token))
        });
        let query = seen.query.is_some_and(|q| {
            q.split('&')
                .filter_map(|kv| kv.split_once('='))
                .any(|(k, v)| k == "token" && same_secret(v, token))
        });
        match (bearer || cookie, query) {
            (true, _) => Some(false),
            (false, true) => Some(true),
            (false, false) => None,
        }
    }

    /// The refusal of a request showing `seen`, if any.
    pub fn refusal(&self, method: &Method, seen: &Seen) -> Option<(StatusCode, String)> {
        let (origin, content_type) = (seen.origin, seen.content_type);
        let host = match seen.host {
            Some(h) if self.hosts.iter().any(|a| a.eq_ignore_ascii_case(h)) => h,
            other => {
                return Some((
                    StatusCode::FORBIDDEN,
                    format!(
                        "Host {other:?} is not this server (expected one of {:?}; --allow-host NAME adds one)",
                        self.hosts
                    ),
                ));
            }
        };
        if let Some(origin) = origin
            && !origin.eq_ignore_ascii_case(&format!("http://{host}"))
        {
            return Some((
                StatusCode::FORBIDDEN,
                format!(
                    "Origin {origin:?} is not this server's (http://{host}): cross-site requests are refused"
                ),
            ));
        }
        if self.token_in(seen).is_none() {
            return Some((
                StatusCode::UNAUTHORIZED,
                "this server needs its token: open the URL it printed (…/?token=…) or send Authorization: Bearer TOKEN".into(),
            ));
        }
        let json = content_type
            .and_then(|c| c.split(';').next())
            .is_some_and(|c| c.trim().eq_ignore_ascii_case("application/json"));
        if method == Method::POST && !json {
            return Some((
                StatusCode::UNSUPPORTED_MEDIA_TYPE,
                format!("Content-Type {content_type:?}: application/json expected"),
            ));
        }
        None
    }
}

/// The middleware: refuses what [`Guard::refusal`] refuses, passes the rest on (setting the
/// token's cookie where the token came in the query).
pub async fn check(State(guard): State<Arc<Guard>>, request: Request, next: Next) -> Response {
    let h = request.headers();
    let text = |name: header::HeaderName| h.get(name).and_then(|v| v.to_str().ok());
    let seen = Seen {
        host: text(header::HOST),
        origin: text(header::ORIGIN),
        content_type: text(header::CONTENT_TYPE),
        authorization: text(header::AUTHORIZATION),
        cookie: text(header::COOKIE),
        query: request.uri().query(),
    };
    if let Some((status, message)) = guard.refusal(request.method(), &seen) {
        return error(status, message);
    }
    let set_cookie = guard.token_in(&seen) == Some(true);
    let mut response = next.run(request).await;
    if let (true, Some(token)) = (set_cookie, &guard.token) {
        let cookie = format!("{COOKIE}={token}; Path=/; HttpOnly; SameSite=Strict");
        if let Ok(v) = header::HeaderValue::from_str(&cookie) {
            response.headers_mut().insert(header::SET_COOKIE, v);
        }
    }
    response
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hosts_origins_and_content_types_are_checked() {
        let g = Guard::new(
            "127.0.0.1:8080".parse().unwrap(),
            &["studio.lan".into()],
            None,
        );
        let post = |host, origin, content_type| {
            let seen = Seen {
                host,
                origin,
                content_type,
                ..Seen::default()
            };
            g.refusal(&Method::POST, &seen).map(|r| r.0)
        };
        let json = Some("application/json; charset=utf-8");
        assert_eq!(post(Some("127.0.0.1:8080"), None, json), None);
        assert_eq!(
            post(Some("localhost:8080"), Some("http://localhost:8080"), json),
            None
        );
        assert_eq!(post(Some("studio.lan:8080"), None, json), None);
        assert_eq!(
            post(Some("evil.example:8080"), None, json),
            Some(StatusCode::FORBIDDEN)
        );
        assert_eq!(post(None, None, json), Some(StatusCode::FORBIDDEN));
        assert_eq!(
            post(Some("127.0.0.1:8080"), Some("https://evil.example"), json),
            Some(StatusCode::FORBIDDEN)
        );
        assert_eq!(
            post(Some("127.0.0.1:8080"), None, Some("text/plain")),
            Some(StatusCode::UNSUPPORTED_MEDIA_TYPE)
        );
        assert_eq!(
            post(Some("127.0.0.1:8080"), None, None),
            Some(StatusCode::UNSUPPORTED_MEDIA_TYPE)
        );
        // reading needs no body type
        let get = Seen {
            host: Some("127.0.0.1:8080"),
            ..Seen::default()
        };
        assert_eq!(g.refusal(&Method::GET, &get), None);
    }

    #[test]
    fn a_token_comes_as_a_bearer_a_cookie_or_the_page_query() {
        let g = Guard::new("10.0.0.5:8080".parse().unwrap(), &[], Some("s3cret".into()));
        let host = Some("10.0.0.5:8080");
        let get = |seen: Seen| g.refusal(&Method::GET, &Seen { host, ..seen }).map(|r| r.0);
        assert_eq!(get(Seen::default()), Some(StatusCode::UNAUTHORIZED));
        let bearer = Seen {
            authorization: Some("Bearer s3cret"),
            ..Seen::default()
        };
        assert_eq!(get(bearer), None);
        let wrong = Seen {
            authorization: Some("Bearer s3cre"),
            ..Seen::default()
        };
        assert_eq!(get(wrong), Some(StatusCode::UNAUTHORIZED));
        let cookie = Seen {
            cookie: Some("theme=dark; s2a_token=s3cret"),
            ..Seen::default()
        };
        assert_eq!(get(cookie), None);
        let query = Seen {
            query: Some("token=s3cret"),
            ..Seen::default()
        };
        assert_eq!(get(query), None);
        assert_eq!(g.token_in(&Seen { host, ..query }), Some(true));
        assert_eq!(g.token_in(&Seen { host, ..bearer }), Some(false));
        // the host check still comes first
        let foreign = Seen {
            host: Some("evil.example:8080"),
            ..bearer
        };
        assert_eq!(
            g.refusal(&Method::GET, &foreign).map(|r| r.0),
            Some(StatusCode::FORBIDDEN)
        );
    }
}
