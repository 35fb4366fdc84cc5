//! The editor's static files, compiled into the binary: a name outside [`FILES`] is a 404,
//! so no request can reach another file.

use axum::http::{StatusCode, header};
use axum::response::{IntoResponse, Response};

/// Name, content type and content of every static file.
pub const FILES: [(&str, &str, &str); 2] = [
    (
        "index.html",
        "text/html; charset=utf-8",
        include_str!("static/index.html"),
    ),
    (
        "editor.js",
        "text/javascript; charset=utf-8",
        include_str!("static/editor.js"),
    ),
];

/// The static file `name`, or 404.
pub fn page(name: &str) -> Response {
    match FILES.iter().find(|(n, _, _)| *n == name) {
        Some((_, kind, body)) => ([(header::CONTENT_TYPE, *kind)], *body).into_response(),
        None => (StatusCode::NOT_FOUND, format!("no static file {name:?}")).into_response(),
    }
}
