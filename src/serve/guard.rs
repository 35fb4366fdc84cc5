//! What a request must carry before any handler sees it, so that no other web page the
//! animator visits can drive the server:
//!
//! - `Host` names this server: its bound address, a loopback name with its port, or a name
//!   given by `--allow-host` (a page on another name reached through DNS rebinding is
//!   refused, 403);
//! - an `Origin`, where the browser sends one, is `http://` and that same host (a cross-site
//!   page is refused, 403);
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
}

impl Guard {
    /// The guard of a server bound to `addr`, also answering to the names in `allowed`
    /// (with or without a port).
    pub fn new(addr: SocketAddr, allowed: &[String]) -> Self {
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
        Self { hosts }
    }

    /// The refusal of a request with `host`, `origin` and `content_type` headers, if any.
    pub fn refusal(
        &self,
        method: &Method,
        host: Option<&str>,
        origin: Option<&str>,
        content_type: Option<&str>,
    ) -> Option<(StatusCode, String)> {
        let host = match host {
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

/// The middleware: refuses what [`Guard::refusal`] refuses, passes the rest on.
pub async fn check(State(guard): State<Arc<Guard>>, request: Request, next: Next) -> Response {
    let h = request.headers();
    let text = |name: header::HeaderName| h.get(name).and_then(|v| v.to_str().ok());
    let refusal = guard.refusal(
        request.method(),
        text(header::HOST),
        text(header::ORIGIN),
        text(header::CONTENT_TYPE),
    );
    match refusal {
        Some((status, message)) => error(status, message),
        None => next.run(request).await,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hosts_origins_and_content_types_are_checked() {
        let g = Guard::new("127.0.0.1:8080".parse().unwrap(), &["studio.lan".into()]);
        let post = |host, origin, ct| g.refusal(&Method::POST, host, origin, ct).map(|r| r.0);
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
        assert_eq!(
            g.refusal(&Method::GET, Some("127.0.0.1:8080"), None, None),
            None
        );
    }
}
