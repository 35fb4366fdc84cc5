//! A W3C WebDriver session on Debian's headless Chromium through ChromeDriver, spoken as JSON
//! over plain HTTP (the protocol is small enough not to need a client crate).

use std::io::{Read, Write};
use std::process::{Child, Command, Stdio};

use serde_json::{Value, json};

/// The W3C element reference key.
const ELEMENT: &str = "element-6066-11e4-a52e-4f735466cecf";

/// A running ChromeDriver with one browser session.
pub struct Browser {
    driver: Child,
    addr: String,
    session: String,
    _profile: tempfile::TempDir,
}

/// One HTTP/1.1 exchange: the status code and the body (read by its `Content-Length`, or
/// de-chunked, or to the close), for ChromeDriver and for `s2a serve` alike. A server may
/// answer (413) before reading a large body: a failed write of it is fine then.
pub fn http(addr: &str, method: &str, path: &str, body: &[u8]) -> (u16, Vec<u8>) {
    let mut stream = std::net::TcpStream::connect(addr).unwrap_or_else(|e| panic!("{addr}: {e}"));
    let head = format!(
        "{method} {path} HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\nContent-Type: application/json\r\nContent-Length: {}\r\n\r\n",
        body.len()
    );
    stream.write_all(head.as_bytes()).unwrap();
    let _ = stream.write_all(body);
    let mut response = Vec::new();
    let mut buf = [0u8; 65536];
    let mut read = |response: &mut Vec<u8>| {
        let n = stream.read(&mut buf).unwrap_or(0);
        response.extend_from_slice(&buf[..n]);
        n
    };
    let split = loop {
        if let Some(p) = response.windows(4).position(|w| w == b"\r\n\r\n") {
            break p;
        }
        assert!(
            read(&mut response) > 0,
            "{addr} closed the connection before answering"
        );
    };
    let headers = String::from_utf8_lossy(&response[..split]).to_ascii_lowercase();
    let code = headers
        .split_whitespace()
        .nth(1)
        .and_then(|c| c.parse().ok())
        .expect("a status line");
    let length: Option<usize> = headers
        .lines()
        .find_map(|l| l.strip_prefix("content-length:"))
        .and_then(|v| v.trim().parse().ok());
    // ChromeDriver keeps the connection open: stop at Content-Length where there is one
    while length.is_none_or(|n| response.len() < split + 4 + n) {
        if read(&mut response) == 0 {
            break;
        }
    }
    let payload = response[split + 4..].to_vec();
    match length {
        Some(n) => (code, payload[..n.min(payload.len())].to_vec()),
        None if headers.contains("transfer-encoding: chunked") => (code, dechunk(&payload)),
        None => (code, payload),
    }
}

/// The body of a chunked transfer.
fn dechunk(mut data: &[u8]) -> Vec<u8> {
    let mut out = Vec::new();
    while let Some(end) = data.windows(2).position(|w| w == b"\r\n") {
        let size = std::str::from_utf8(&data[..end])
            .ok()
            .and_then(|s| usize::from_str_radix(s.trim(), 16).ok())
            .unwrap_or(0);
        if size == 0 || data.len() < end + 2 + size {
            break;
        }
        out.extend_from_slice(&data[end + 2..end + 2 + size]);
        data = &data[(end + 4 + size).min(data.len())..];
    }
    out
}

/// One WebDriver command: the JSON body of the driver's answer.
fn call(addr: &str, method: &str, path: &str, body: &Value) -> Value {
    let payload = if method == "GET" {
        String::new()
    } else {
        body.to_string()
    };
    let (_, answer) = http(addr, method, path, payload.as_bytes());
    serde_json::from_slice(&answer).unwrap_or(Value::Null)
}

impl Browser {
    /// A headless Chromium, or `None` (with the reason printed) where ChromeDriver or
    /// Chromium is not installed; under `S2A_NO_SKIP` (CI) that fails the test instead.
    pub fn start() -> Option<Self> {
        let found = |exe: &str| {
            Command::new("which")
                .arg(exe)
                .output()
                .is_ok_and(|o| o.status.success())
        };
        if !found("chromedriver") || !found("chromium") {
            let why =
                "the browser test needs chromium and chromedriver (scripts/setup.sh installs them)";
            // CI (.ci/run) sets S2A_NO_SKIP: there a test that cannot run fails
            assert!(
                std::env::var_os("S2A_NO_SKIP").is_none(),
                "S2A_NO_SKIP: {why}"
            );
            eprintln!("SKIPPED: {why}");
            return None;
        }
        let port = std::net::TcpListener::bind("127.0.0.1:0")
            .unwrap()
            .local_addr()
            .unwrap()
            .port();
        let driver = Command::new("chromedriver")
            .arg(format!("--port={port}"))
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        let addr = format!("127.0.0.1:{port}");
        for _ in 0..100 {
            if std::net::TcpStream::connect(&addr).is_ok() {
                break;
            }
            std::thread::sleep(std::time::Duration::from_millis(100));
        }
        let profile = tempfile::tempdir().unwrap();
        let args = [
            "--headless=new",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-dev-shm-usage",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--window-size=1280,900",
            &format!("--user-data-dir={}", profile.path().display()),
        ];
        let caps = json!({"capabilities": {"alwaysMatch": {
            "browserName": "chrome",
            "goog:chromeOptions": {"binary": "/usr/bin/chromium", "args": args}
        }}});
        let answer = call(&addr, "POST", "/session", &caps);
        let session = answer["value"]["sessionId"]
            .as_str()
            .unwrap_or_else(|| panic!("no session: {answer}"))
            .to_string();
        Some(Self {
            driver,
            addr,
            session,
            _profile: profile,
        })
    }

    /// A command of this session: `path` below `/session/ID`.
    pub fn cmd(&self, method: &str, path: &str, body: Value) -> Value {
        if std::env::var_os("S2A_BROWSER_TRACE").is_some() {
            eprintln!("webdriver: {method} {path}");
        }
        let answer = call(
            &self.addr,
            method,
            &format!("/session/{}{path}", self.session),
            &body,
        );
        assert!(
            answer["value"]["error"].is_null(),
            "{method} {path}: {answer}"
        );
        answer["value"].clone()
    }

    /// Opens `url`.
    pub fn goto(&self, url: &str) {
        self.cmd("POST", "/url", json!({ "url": url }));
    }

    /// The first element matching the CSS `selector`.
    pub fn find(&self, selector: &str) -> Value {
        let e = self.cmd(
            "POST",
            "/element",
            json!({"using": "css selector", "value": selector}),
        );
        let id = e[ELEMENT]
            .as_str()
            .unwrap_or_else(|| panic!("{selector}: {e}"))
            .to_string();
        let mut reference = serde_json::Map::new();
        reference.insert(ELEMENT.to_string(), Value::String(id));
        Value::Object(reference)
    }

    /// Clicks the element of `selector`.
    pub fn click(&self, selector: &str) {
        let e = self.find(selector);
        self.cmd(
            "POST",
            &format!("/element/{}/click", e[ELEMENT].as_str().unwrap()),
            json!({}),
        );
    }

    /// Replaces the text of the input of `selector` with `text`.
    pub fn type_into(&self, selector: &str, text: &str) {
        let e = self.find(selector);
        let id = e[ELEMENT].as_str().unwrap().to_string();
        self.cmd("POST", &format!("/element/{id}/clear"), json!({}));
        self.cmd(
            "POST",
            &format!("/element/{id}/value"),
            json!({ "text": text }),
        );
    }

    /// A synthetic pointer stroke on the element of `selector` through `points` (CSS pixels
    /// from its centre): press at the first, move through the rest, release.
    pub fn stroke(&self, selector: &str, points: &[(i64, i64)]) {
        let origin = self.find(selector);
        let mut actions = vec![
            json!({"type": "pointerMove", "origin": origin, "x": points[0].0, "y": points[0].1}),
        ];
        actions.push(json!({"type": "pointerDown", "button": 0}));
        for &(x, y) in &points[1..] {
            actions.push(
                json!({"type": "pointerMove", "duration": 50, "origin": origin, "x": x, "y": y}),
            );
        }
        actions.push(json!({"type": "pointerUp", "button": 0}));
        let body = json!({"actions": [{"type": "pointer", "id": "mouse", "parameters": {"pointerType": "mouse"}, "actions": actions}]});
        self.cmd("POST", "/actions", body);
    }

    /// Keys pressed and released in turn, each with `modifiers` held (WebDriver key values:
    /// `"\u{E009}"` Control, `"\u{E008}"` Shift, `"\u{E014}"` →, `" "`).
    pub fn keys(&self, modifiers: &[&str], keys: &[&str]) {
        let mut actions = Vec::new();
        for m in modifiers {
            actions.push(json!({"type": "keyDown", "value": m}));
        }
        for k in keys {
            actions.push(json!({"type": "keyDown", "value": k}));
            actions.push(json!({"type": "keyUp", "value": k}));
        }
        for m in modifiers.iter().rev() {
            actions.push(json!({"type": "keyUp", "value": m}));
        }
        let body = json!({"actions": [{"type": "key", "id": "keyboard", "actions": actions}]});
        self.cmd("POST", "/actions", body);
        self.cmd("DELETE", "/actions", json!({}));
    }

    /// Chooses the file `path` in the file input of `selector`.
    pub fn upload(&self, selector: &str, path: &std::path::Path) {
        let e = self.find(selector);
        let id = e[ELEMENT].as_str().unwrap().to_string();
        self.cmd(
            "POST",
            &format!("/element/{id}/value"),
            json!({ "text": path.to_str().unwrap() }),
        );
    }

    /// The value of the script `body` (a function body; `return` its result).
    pub fn script(&self, body: &str) -> Value {
        self.cmd("POST", "/execute/sync", json!({"script": body, "args": []}))
    }

    /// A PNG of the viewport.
    pub fn screenshot(&self) -> Vec<u8> {
        let b64 = self.cmd("GET", "/screenshot", json!({}));
        use base64::Engine;
        base64::engine::general_purpose::STANDARD
            .decode(b64.as_str().unwrap())
            .unwrap()
    }
}

impl Drop for Browser {
    fn drop(&mut self) {
        let _ = call(
            &self.addr,
            "DELETE",
            &format!("/session/{}", self.session),
            &json!({}),
        );
        let _ = self.driver.kill();
        let _ = self.driver.wait();
    }
}

/// WebDriver's Control and Shift keys, and the right arrow.
const CONTROL: &str = "\u{E009}";
const SHIFT: &str = "\u{E008}";
const RIGHT: &str = "\u{E014}";

/// The sketch canvas of the selected frame shows the previous frame's left forearm in the
/// onion skin's grey (`#ccc`), which nothing else is drawn in; the first frame, with no
/// previous one, shows its own arm in colour there.
fn check_onion_skin(browser: &Browser) {
    let pixel = || {
        browser.script(
            "const p = state.frames[0].pose, a = p[PARENTS[20]], b = p[20];
             const x = Math.round(a[0] + 0.8 * (b[0] - a[0])), y = Math.round(a[1] + 0.8 * (b[1] - a[1]));
             return Array.from(document.getElementById('sketch').getContext('2d').getImageData(x, y, 1, 1).data);",
        )
    };
    let grey = |v: &Value| {
        let c: Vec<u64> = v
            .as_array()
            .unwrap()
            .iter()
            .map(|c| c.as_u64().unwrap())
            .collect();
        c[..3].iter().all(|&x| x.abs_diff(204) <= 2) && c[3] > 100
    };
    let onion = pixel();
    assert!(
        grey(&onion),
        "the previous keypose under the new frame: {onion}"
    );
    browser.click("#strip button:nth-child(1)");
    let own = pixel();
    assert!(!grey(&own), "the first frame has no onion skin: {own}");
    browser.click("#strip button:nth-child(2)");
}

/// After an animation: every frame carries its camera into the storyboard and the record;
/// → steps the player a frame and Space plays and pauses; a clip too short gets the API's
/// 400 in words; a loaded storyboard file replaces the frames, cameras included.
fn check_cameras_keys_and_refusals(browser: &Browser, scratch: &std::path::Path) {
    let sent = browser.script("return storyboard().frames.map((f) => f.camera)");
    let recorded = browser.script("return state.record.clips.map((c) => c.camera)");
    for (k, (s, r)) in sent
        .as_array()
        .unwrap()
        .iter()
        .zip(recorded.as_array().unwrap())
        .enumerate()
    {
        assert_eq!(
            (s["pitch_deg"].as_f64(), s["yaw_deg"].as_f64()),
            (Some(10.0), Some(0.0)),
            "{sent}"
        );
        assert!(
            (r[0].as_f64().unwrap() - 10.0).abs() < 1e-3 && r[1].as_f64().unwrap().abs() < 1e-3,
            "clip {k}: {recorded}"
        );
    }
    browser.script("document.activeElement.blur()");
    let frame = || browser.script("return state.frame").as_u64().unwrap();
    let before = frame();
    browser.keys(&[], &[RIGHT]);
    let length = browser
        .script("return state.joints.length")
        .as_u64()
        .unwrap();
    assert_eq!(frame(), (before + 1) % length, "→ steps a frame");
    browser.keys(&[], &[" "]);
    assert_eq!(browser.script("return state.playing"), true, "Space plays");
    browser.keys(&[], &[" "]);
    assert_eq!(
        browser.script("return state.playing"),
        false,
        "Space pauses"
    );
    // a 5-frame clip: the server's 400, said in the page
    browser.type_into("#frames", "5");
    browser.click("#animate");
    let status = (0..200)
        .map(|_| {
            std::thread::sleep(std::time::Duration::from_millis(20));
            browser.script("return [document.getElementById('status').className, document.getElementById('status').textContent]")
        })
        .find(|s| s[0] == "error")
        .expect("the refusal is shown");
    let text = status[1].as_str().unwrap();
    assert!(
        text.starts_with("the server refused the storyboard") && text.contains("frames"),
        "{text}"
    );
    // load a storyboard file
    let file = scratch.with_extension("storyboard.json");
    let board = json!({"frames": [
        {"action": "jump", "canvas": {"width": 200, "height": 200}, "keypose": {"pelvis": [100, 110]}, "frames": 30},
        {"action": "sit", "canvas": {"width": 200, "height": 200}, "keypose": {"head": [90, 40]}, "frames": 24,
         "camera": {"pitch_deg": 25, "yaw_deg": -30}}
    ]});
    std::fs::write(&file, board.to_string()).unwrap();
    browser.upload("#load", &file);
    let loaded = (0..100)
        .map(|_| {
            std::thread::sleep(std::time::Duration::from_millis(20));
            browser.script("return storyboard().frames")
        })
        .find(|f| f.as_array().is_some_and(|f| f.len() == 2))
        .expect("the file is loaded");
    assert_eq!(loaded[0]["action"], "jump");
    assert_eq!(
        loaded[0]["keypose"]["pelvis"],
        json!([200, 220]),
        "scaled to the 400-pixel canvas"
    );
    assert_eq!(
        (
            loaded[1]["frames"].as_u64(),
            loaded[1]["camera"]["pitch_deg"].as_f64(),
            loaded[1]["camera"]["yaw_deg"].as_f64()
        ),
        (Some(24), Some(25.0), Some(-30.0))
    );
}

/// What the editor showed while it animated.
pub struct Drive {
    /// The player's frame count at the end.
    pub frames: u64,
    /// Every frame count the player showed, in order (the clips as they streamed in).
    pub counts: Vec<u64>,
    /// Animate to the first clip shown, milliseconds.
    pub first_clip_ms: u64,
    /// Animate to the whole animation, milliseconds.
    pub whole_ms: u64,
}

/// Drives the editor at `url` as a user would: drags the first frame's left wrist, draws a
/// pelvis stroke, adds a third frame, sets every frame's length to `frames` (when given),
/// clicks Animate, watches the player until the animation is done, saves a screenshot to
/// `png`.
pub fn drive_editor(
    browser: &Browser,
    url: &str,
    frames: Option<u32>,
    png: &std::path::Path,
) -> Drive {
    browser.goto(url);
    // the page is up when the words arrived
    for _ in 0..100 {
        if browser
            .script("return document.getElementById('words').children.length")
            .as_u64()
            .unwrap_or(0)
            > 0
        {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(100));
    }
    // the left wrist rests at (236, 208) of the 400 × 400 canvas: (36, 8) from its centre
    browser.stroke("#sketch", &[(36, 8), (60, -20), (80, -60)]);
    let wrist = browser.script("return state.frames[0].pose[20]");
    assert!(
        wrist[1].as_f64().unwrap() < 160.0,
        "the wrist was dragged up: {wrist}"
    );
    browser.click("input[name=mode][value=pen]");
    browser.stroke(
        "#sketch",
        &[(-80, 10), (-40, 10), (0, 10), (40, 10), (80, 10)],
    );
    let strokes = || browser.script("return state.frames[0].strokes.length");
    assert_eq!(strokes(), 1, "one pen stroke");
    // undo and redo from the keyboard
    browser.keys(&[CONTROL], &["z"]);
    assert_eq!(strokes(), 0, "Ctrl+Z took the stroke back");
    browser.keys(&[CONTROL, SHIFT], &["z"]);
    assert_eq!(strokes(), 1, "Ctrl+Shift+Z put it back");
    // a third frame, after the first: the first's keypose shows under it (onion skin)
    browser.click("#add");
    check_onion_skin(browser);
    if let Some(n) = frames {
        for k in 0..3 {
            browser.click(&format!("#strip button:nth-child({})", k + 1));
            browser.type_into("#frames", &n.to_string());
        }
    }
    browser.click("#animate");
    let mut counts = Vec::new();
    for _ in 0..6000 {
        let count = browser.script("return document.getElementById('frame-count').textContent");
        let count: u64 = count.as_str().and_then(|c| c.parse().ok()).unwrap_or(0);
        if count > 0 && counts.last() != Some(&count) {
            counts.push(count);
        }
        let status = browser.script("return document.getElementById('status').textContent");
        let status = status.as_str().unwrap_or("");
        assert!(!status.starts_with("failed"), "{status}");
        let class = browser.script("return document.getElementById('status').className");
        assert!(class.as_str().is_none_or(|c| c != "error"), "{status}");
        if status.starts_with("done") {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    // play a little, then show a frame in the middle
    browser.click("#play");
    std::thread::sleep(std::time::Duration::from_millis(600));
    browser.click("#play");
    let number = |id: &str| -> u64 {
        let v = browser.script(&format!(
            "return document.getElementById('{id}').textContent"
        ));
        v.as_str()
            .and_then(|s| s.parse().ok())
            .unwrap_or_else(|| panic!("#{id}: {v}"))
    };
    std::fs::write(png, browser.screenshot()).unwrap();
    let drive = Drive {
        frames: number("frame-count"),
        counts,
        first_clip_ms: number("first-clip"),
        whole_ms: number("latency"),
    };
    check_cameras_keys_and_refusals(browser, png);
    drive
}
