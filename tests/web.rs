//! The web view (`nadir run --web`, `nadir view`): the page in a real
//! browser (headless Chromium, driven over its DevTools protocol), the
//! token, `/metrics` and `/healthz`.

use std::collections::HashMap;
use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::{Child, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use crate::rtsp::{example_over_rtsp, Behaviour};
use crate::util::{copy_dir, example_dir, nadir, nadir_command, temp_dir};

/// A bound on every wait, against a hang; a loaded machine only waits longer.
const PATIENCE: Duration = Duration::from_secs(90);

/// A `nadir` process serving the web view, its stderr collected.
struct Served {
    child: Child,
    log: Arc<Mutex<String>>,
    /// host:port as announced.
    addr: String,
    /// The token in the announced URL, if any.
    token: Option<String>,
}

impl Served {
    /// Starts `nadir ARGS` and waits for its "web view at http://..." line.
    fn start(args: &[&str]) -> Self {
        let mut child = nadir_command(args).stderr(Stdio::piped()).spawn().unwrap();
        let stderr = child.stderr.take().unwrap();
        let log = Arc::new(Mutex::new(String::new()));
        let collected = log.clone();
        std::thread::spawn(move || {
            for line in BufReader::new(stderr).lines().map_while(Result::ok) {
                let mut log = collected.lock().unwrap();
                log.push_str(&line);
                log.push('\n');
            }
        });
        let started = Instant::now();
        let url = loop {
            let text = log.lock().unwrap().clone();
            if let Some(at) = text.find("web view at http://") {
                let rest = &text[at + "web view at http://".len()..];
                if let Some(end) = rest.find(|c: char| c.is_whitespace()) {
                    break rest[..end].to_string();
                }
            }
            if let Some(status) = child.try_wait().unwrap() {
                panic!("nadir {args:?} ended ({status}) before serving:\n{text}");
            }
            assert!(started.elapsed() < PATIENCE, "no web view announced:\n{text}");
            std::thread::sleep(Duration::from_millis(20));
        };
        let (host, query) = url.split_once('/').unwrap();
        let query = query.trim_end_matches(';');
        let token = query.strip_prefix("?token=").map(str::to_string);
        // Every address of this machine: this test reaches it on loopback.
        let addr = match host.strip_prefix("0.0.0.0:") {
            Some(port) => format!("127.0.0.1:{port}"),
            None => host.to_string(),
        };
        Self { child, log, addr, token }
    }

    fn log(&self) -> String {
        self.log.lock().unwrap().clone()
    }

    fn url(&self, path: &str) -> String {
        format!("http://{}{path}", self.addr)
    }

    /// SIGINT, then waits for the end (bounded).
    fn interrupt(mut self) -> String {
        let _ = std::process::Command::new("kill")
            .args(["-INT", &self.child.id().to_string()])
            .status();
        let asked = Instant::now();
        while self.child.try_wait().unwrap().is_none() {
            if asked.elapsed() > PATIENCE {
                let _ = self.child.kill();
                panic!("nadir did not end after SIGINT:\n{}", self.log());
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        self.log()
    }
}

impl Drop for Served {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// A plain HTTP/1.1 GET: (status, body).
fn http_get(addr: &str, path: &str, headers: &[(&str, &str)]) -> (u16, String) {
    let mut stream = TcpStream::connect(addr).unwrap();
    stream.set_read_timeout(Some(PATIENCE)).unwrap();
    let mut request = format!("GET {path} HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\n");
    for (name, value) in headers {
        request.push_str(&format!("{name}: {value}\r\n"));
    }
    request.push_str("\r\n");
    stream.write_all(request.as_bytes()).unwrap();
    let mut response = Vec::new();
    stream.read_to_end(&mut response).unwrap();
    let response = String::from_utf8_lossy(&response).to_string();
    let status = response.split_whitespace().nth(1).and_then(|s| s.parse().ok()).unwrap_or(0);
    let (head, body) = response.split_once("\r\n\r\n").unwrap_or((&response, ""));
    // Bodies of unknown length come chunked: join the chunks.
    let body = if head.to_ascii_lowercase().contains("transfer-encoding: chunked") {
        let mut joined = String::new();
        let mut rest = body;
        while let Some((size, tail)) = rest.split_once("\r\n") {
            let size = usize::from_str_radix(size.trim(), 16).unwrap_or(0);
            if size == 0 || tail.len() < size {
                break;
            }
            joined.push_str(&tail[..size]);
            rest = tail[size..].trim_start_matches("\r\n");
        }
        joined
    } else {
        body.to_string()
    };
    (status, body)
}

/// Checks Prometheus text exposition (format 0.0.4): every sample of a
/// family declared by # TYPE, names and labels well formed, values
/// numbers; histograms' buckets cumulative and ending in +Inf = _count.
/// Returns each sample (name with labels -> value).
fn parse_prometheus(text: &str) -> HashMap<String, f64> {
    let mut types: HashMap<String, String> = HashMap::new();
    let mut samples = HashMap::new();
    let valid_name = |name: &str| {
        !name.is_empty()
            && !name.starts_with(|c: char| c.is_ascii_digit())
            && name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == ':')
    };
    let mut last_bucket: HashMap<String, f64> = HashMap::new();
    for line in text.lines() {
        if line.is_empty() {
            continue;
        }
        if let Some(comment) = line.strip_prefix("# ") {
            let mut parts = comment.splitn(3, ' ');
            let (kind, name, rest) = (parts.next(), parts.next(), parts.next());
            match kind {
                Some("HELP") => assert!(name.is_some_and(valid_name), "{line}"),
                Some("TYPE") => {
                    let name = name.unwrap();
                    assert!(valid_name(name), "{line}");
                    let rest = rest.unwrap_or("");
                    assert!(
                        ["counter", "gauge", "histogram", "summary", "untyped"].contains(&rest),
                        "{line}"
                    );
                    assert!(types.insert(name.to_string(), rest.to_string()).is_none(), "{line}");
                }
                _ => {}
            }
            continue;
        }
        let (series, value) = line.rsplit_once(' ').unwrap_or_else(|| panic!("{line}"));
        let value: f64 = match value {
            "+Inf" => f64::INFINITY,
            "-Inf" => f64::NEG_INFINITY,
            v => v.parse().unwrap_or_else(|_| panic!("not a number: {line}")),
        };
        let (name, labels) = match series.split_once('{') {
            Some((name, labels)) => {
                let labels = labels.strip_suffix('}').unwrap_or_else(|| panic!("{line}"));
                for pair in labels.split("\",").filter(|p| !p.is_empty()) {
                    let (key, quoted) = pair.split_once('=').unwrap_or_else(|| panic!("{line}"));
                    assert!(valid_name(key) && quoted.starts_with('"'), "{line}");
                }
                (name, labels)
            }
            None => (series, ""),
        };
        assert!(valid_name(name), "{line}");
        let family = ["_bucket", "_sum", "_count"]
            .iter()
            .find_map(|suffix| {
                name.strip_suffix(suffix)
                    .filter(|base| types.get(*base).is_some_and(|t| t == "histogram"))
            })
            .unwrap_or(name);
        assert!(types.contains_key(family), "{name} has no # TYPE before it");
        if name.ends_with("_bucket") {
            let previous = last_bucket.insert(family.to_string(), value).unwrap_or(0.0);
            assert!(value >= previous, "buckets not cumulative: {line}");
            assert!(labels.contains("le=\""), "{line}");
        }
        if name.ends_with("_count") && types.get(family).is_some_and(|t| t == "histogram") {
            let inf = samples.get(&format!("{family}_bucket{{le=\"+Inf\"}}")).copied();
            assert_eq!(inf, Some(value), "{family}: +Inf bucket and _count differ");
        }
        samples.insert(series.to_string(), value);
    }
    samples
}

/// Headless Chromium, driven over its DevTools WebSocket.
struct Browser {
    child: Child,
    socket: tungstenite::WebSocket<tungstenite::stream::MaybeTlsStream<TcpStream>>,
    session: String,
    next_id: u64,
    _profile: PathBuf,
}

/// The Chromium binary, if this machine has one (`make setup` installs it).
fn chromium() -> Option<PathBuf> {
    let candidates = ["chromium", "chromium-browser", "google-chrome"];
    let path = std::env::var_os("PATH")?;
    candidates.iter().find_map(|name| {
        std::env::split_paths(&path).map(|dir| dir.join(name)).find(|p| p.is_file())
    })
}

impl Browser {
    /// Opens `url` in a fresh headless Chromium; `None` where there is none.
    fn open(url: &str, size: (u32, u32)) -> Option<Self> {
        let Some(binary) = chromium() else {
            eprintln!(
                "SKIPPED: no chromium on PATH (make setup installs Debian's chromium); the browser checks did not run"
            );
            return None;
        };
        let profile = temp_dir(&format!("chromium-{}", size.0));
        let mut child = std::process::Command::new(binary)
            .args([
                "--headless=new",
                "--no-sandbox",
                "--disable-gpu",
                "--no-first-run",
                "--hide-scrollbars",
                "--remote-debugging-port=0",
                &format!("--window-size={},{}", size.0, size.1),
                &format!("--user-data-dir={}", profile.display()),
                "about:blank",
            ])
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let mut stderr = BufReader::new(child.stderr.take().unwrap());
        let mut line = String::new();
        let ws = loop {
            line.clear();
            assert!(stderr.read_line(&mut line).unwrap() > 0, "chromium ended without DevTools");
            if let Some(at) = line.find("ws://") {
                break line[at..].trim().to_string();
            }
        };
        // The rest of its chatter is read and dropped, so that it never blocks.
        std::thread::spawn(move || std::io::copy(&mut stderr, &mut std::io::sink()));
        let (socket, _) = tungstenite::connect(ws.as_str()).unwrap();
        let mut browser =
            Self { child, socket, session: String::new(), next_id: 0, _profile: profile };
        let target = browser.call("Target.createTarget", serde_json::json!({ "url": url }), false);
        let target_id = target["targetId"].as_str().unwrap().to_string();
        let attached = browser.call(
            "Target.attachToTarget",
            serde_json::json!({ "targetId": target_id, "flatten": true }),
            false,
        );
        browser.session = attached["sessionId"].as_str().unwrap().to_string();
        Some(browser)
    }

    /// One DevTools command; its result.
    fn call(
        &mut self,
        method: &str,
        params: serde_json::Value,
        in_page: bool,
    ) -> serde_json::Value {
        self.next_id += 1;
        let mut message =
            serde_json::json!({ "id": self.next_id, "method": method, "params": params });
        if in_page {
            message["sessionId"] = self.session.clone().into();
        }
        self.socket.send(tungstenite::Message::Text(message.to_string().into())).unwrap();
        loop {
            let reply = self.socket.read().unwrap();
            let Ok(text) = reply.into_text() else { continue };
            let Ok(reply) = serde_json::from_str::<serde_json::Value>(text.as_str()) else {
                continue;
            };
            if reply["id"] == self.next_id {
                assert!(reply.get("error").is_none(), "{method}: {reply}");
                return reply["result"].clone();
            }
        }
    }

    /// Evaluates a JavaScript expression in the page; its value.
    fn eval(&mut self, expression: &str) -> serde_json::Value {
        let result = self.call(
            "Runtime.evaluate",
            serde_json::json!({ "expression": expression, "returnByValue": true }),
            true,
        );
        result["result"]["value"].clone()
    }

    /// What the page draws now (see [`PAGE_STATE`]).
    fn page_state(&mut self) -> PageState {
        let json = self.eval(PAGE_STATE);
        serde_json::from_str(json.as_str().unwrap_or("{}")).unwrap_or_default()
    }

    /// A PNG of the page.
    fn screenshot(&mut self, path: &Path) {
        let shot =
            self.call("Page.captureScreenshot", serde_json::json!({ "format": "png" }), true);
        let data = shot["data"].as_str().unwrap();
        std::fs::write(path, base64_decode(data)).unwrap();
    }
}

impl Drop for Browser {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn base64_decode(text: &str) -> Vec<u8> {
    let value = |c: u8| match c {
        b'A'..=b'Z' => c - b'A',
        b'a'..=b'z' => c - b'a' + 26,
        b'0'..=b'9' => c - b'0' + 52,
        b'+' => 62,
        _ => 63,
    };
    let clean: Vec<u8> = text.bytes().filter(|&c| c != b'=' && !c.is_ascii_whitespace()).collect();
    let mut out = Vec::with_capacity(clean.len() * 3 / 4);
    for chunk in clean.chunks(4) {
        let n = chunk
            .iter()
            .enumerate()
            .fold(0u32, |n, (i, &c)| n | u32::from(value(c)) << (18 - 6 * i));
        out.extend_from_slice(&n.to_be_bytes()[1..chunk.len()]);
    }
    out
}

/// The page's robots where they are drawn (page pixels, the centre of
/// each marker ring's box), the floor SVG's box and floor extent, and
/// each camera's state.
const PAGE_STATE: &str = r##"(() => {
  const svg = document.getElementById("floor");
  const box = svg.getBoundingClientRect();
  const robots = [...document.querySelectorAll("#robots .robot")].map((g) => {
    const ring = g.querySelector(".marker").getBoundingClientRect();
    return { id: g.dataset.id, track: Number(g.dataset.track), frame: Number(g.dataset.frame),
             px: ring.left + ring.width / 2, py: ring.top + ring.height / 2 };
  });
  const cameras = {};
  for (const li of document.querySelectorAll("li.camera")) cameras[li.dataset.camera] = li.dataset.state;
  const footprints = {};
  for (const p of document.querySelectorAll(".footprint")) footprints[p.dataset.camera] = p.dataset.state || "";
  return JSON.stringify({ box: [box.left, box.top, box.width, box.height],
    floor: (svg.dataset.floor || "").split(" ").filter((s) => s).map(Number), robots, cameras, footprints,
    slider_max: Number(document.getElementById("slider").max) });
})()"##;

#[derive(Debug, Default, serde::Deserialize)]
struct PageState {
    #[serde(rename = "box")]
    svg_box: [f64; 4],
    floor: Vec<f64>,
    robots: Vec<PageRobot>,
    cameras: HashMap<String, String>,
    footprints: HashMap<String, String>,
    slider_max: f64,
}

#[derive(Debug, serde::Deserialize)]
struct PageRobot {
    id: String,
    track: u64,
    frame: u64,
    px: f64,
    py: f64,
}

impl PageState {
    /// A robot's drawn position converted back to floor metres through the
    /// SVG's box (which keeps the floor's aspect; floor +y is page up).
    fn metres(&self, robot: &PageRobot) -> (f64, f64) {
        let [left, top, width, height] = self.svg_box;
        let [x0, y0, x1, y1] = [self.floor[0], self.floor[1], self.floor[2], self.floor[3]];
        (x0 + (robot.px - left) / width * (x1 - x0), y1 - (robot.py - top) / height * (y1 - y0))
    }
}

/// Waits until `ready` holds of the page (bounded).
fn wait_for_page(
    browser: &mut Browser,
    what: &str,
    ready: impl Fn(&PageState) -> bool,
) -> PageState {
    let started = Instant::now();
    loop {
        let state = browser.page_state();
        if ready(&state) {
            return state;
        }
        assert!(started.elapsed() < PATIENCE, "the page never showed {what}: {state:?}");
        std::thread::sleep(Duration::from_millis(50));
    }
}

fn pose_lines(path: &Path) -> Vec<serde_json::Value> {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    text.lines().filter_map(|l| serde_json::from_str(l).ok()).collect()
}

/// Every robot drawn is a track of the pose lines of the frame set it was
/// drawn from, within 1 cm of where they put it; every track of that set
/// is drawn.
fn check_robots_against_poses(state: &PageState, poses: &Path) -> usize {
    let frame = state.robots[0].frame;
    assert!(state.robots.iter().all(|r| r.frame == frame), "one frame set drawn: {state:?}");
    let lines = pose_lines(poses);
    let of_set: Vec<&serde_json::Value> = lines.iter().filter(|l| l["frame"] == frame).collect();
    assert_eq!(
        state.robots.len(),
        of_set.len(),
        "one robot per track of frame set {frame}: {of_set:?}"
    );
    for robot in &state.robots {
        let line = of_set
            .iter()
            .find(|l| l["track"] == robot.track)
            .unwrap_or_else(|| panic!("track {} not in frame set {frame}", robot.track));
        assert_eq!(line["id"].as_str().unwrap_or(""), robot.id);
        let (x, y) = state.metres(robot);
        let (dx, dy) = (x - line["x"].as_f64().unwrap(), y - line["y"].as_f64().unwrap());
        assert!(
            dx.hypot(dy) < 0.01,
            "{} drawn at ({x:.4}, {y:.4}), its line says ({}, {}): {:.1} mm off",
            robot.id,
            line["x"],
            line["y"],
            1e3 * dx.hypot(dy)
        );
    }
    state.robots.len()
}

#[test]
fn the_page_draws_each_track_where_its_pose_line_says_and_a_silent_camera_turns_down() {
    // cam0 streams 6 s, then falls silent (the connection held open);
    // cam1 streams on. The run is live, paced by the cameras.
    let (dir, server) =
        example_over_rtsp("web-page", [Behaviour::FallSilentAfter(90), Behaviour::Steady]);
    let poses = dir.join("poses.jsonl");
    let rig = dir.join("rig.json");
    let served = Served::start(&[
        "run",
        rig.to_str().unwrap(),
        "--out",
        poses.to_str().unwrap(),
        "--quiet",
        "--web",
        "127.0.0.1:0",
    ]);
    let (status, _) = http_get(&served.addr, "/healthz", &[]);
    assert!(status == 200 || status == 503, "/healthz: {status}");
    let Some(mut browser) = Browser::open(&served.url("/"), (1100, 700)) else { return };

    let both_up = |s: &PageState| {
        !s.robots.is_empty() && s.cameras.len() == 2 && s.cameras.values().all(|c| c == "up")
    };
    let mut checked = 0;
    for _ in 0..5 {
        let state = wait_for_page(&mut browser, "robots and both cameras up", both_up);
        if server.silent_since("cam0").is_some() {
            break;
        }
        checked += check_robots_against_poses(&state, &poses);
        assert_eq!(state.footprints.get("cam0").map(String::as_str), Some("up"));
        std::thread::sleep(Duration::from_millis(150));
    }
    assert!(checked >= 2, "the page was compared with the pose lines at least once");
    let (status, body) = http_get(&served.addr, "/healthz", &[]);
    assert!(status == 200 || server.silent_since("cam0").is_some(), "{status} {body}");
    let (status, metrics) = http_get(&served.addr, "/metrics", &[]);
    assert_eq!(status, 200);
    let samples = parse_prometheus(&metrics);
    assert!(samples["nadir_camera_frames_total{camera=\"cam0\"}"] > 0.0, "{metrics}");
    assert!(samples.contains_key("nadir_camera_decode_seconds_total{camera=\"cam1\"}"));
    assert!(samples.contains_key("nadir_latency_seconds_count"), "{metrics}");
    assert_eq!(samples["nadir_web_clients"], 1.0, "the page's stream: {metrics}");

    // cam0 falls silent: the page says "down" within 2 s, /healthz 503 names it.
    let silent_since = {
        let started = Instant::now();
        loop {
            if let Some(at) = server.silent_since("cam0") {
                break at;
            }
            assert!(started.elapsed() < PATIENCE, "cam0 never fell silent");
            std::thread::sleep(Duration::from_millis(10));
        }
    };
    let state = wait_for_page(&mut browser, "cam0 down", |s| {
        s.cameras.get("cam0").is_some_and(|c| c == "down")
    });
    let took = silent_since.elapsed();
    assert!(took < Duration::from_secs(2), "cam0 shown down {took:?} after it fell silent");
    assert_eq!(state.cameras["cam1"], "up", "{state:?}");
    assert_eq!(state.footprints["cam0"], "down", "its footprint in colour: {state:?}");
    let (status, body) = http_get(&served.addr, "/healthz", &[]);
    assert_eq!((status, body.trim()), (503, "down: cam0"));
    let metrics = parse_prometheus(&http_get(&served.addr, "/metrics", &[]).1);
    assert_eq!(metrics["nadir_camera_up{camera=\"cam0\"}"], 0.0);
    assert_eq!(metrics["nadir_camera_up{camera=\"cam1\"}"], 1.0);
    drop(browser);
    let log = served.interrupt();
    assert!(log.contains("nadir run:"), "{log}");
}

#[test]
fn beyond_this_machine_the_server_asks_for_its_token() {
    let dir = temp_dir("web-token");
    copy_dir(&example_dir(), &dir);
    let rig = dir.join("rig.json");
    let rig = rig.to_str().unwrap();
    let common = ["run", rig, "--realtime", "--loop", "--quiet", "--out", "/dev/null"];

    let short =
        nadir_command(&[&common[..], &["--web", "0.0.0.0:0", "--web-token", "short"]].concat())
            .output()
            .unwrap();
    assert!(!short.status.success());
    let stderr = String::from_utf8_lossy(&short.stderr);
    assert!(stderr.contains("web view on 0.0.0.0:0") && stderr.contains("16"), "{stderr}");

    // No token given: one is generated and printed.
    let served = Served::start(&[&common[..], &["--web", "0.0.0.0:0"]].concat());
    let token =
        served.token.clone().unwrap_or_else(|| panic!("no token printed:\n{}", served.log()));
    assert!(token.len() >= 32, "{token}");
    for path in ["/", "/api/scene", "/api/events", "/metrics", "/healthz"] {
        let (status, body) = http_get(&served.addr, path, &[]);
        assert_eq!(status, 401, "{path} without the token: {body}");
        assert!(body.contains("token"), "the refusal says why: {body}");
        let wrong = format!("Bearer {}", "0".repeat(token.len()));
        assert_eq!(http_get(&served.addr, path, &[("Authorization", &wrong)]).0, 401, "{path}");
    }
    let bearer = format!("Bearer {token}");
    let (status, scene) = http_get(&served.addr, "/api/scene", &[("Authorization", &bearer)]);
    assert_eq!(status, 200, "{scene}");
    let scene: serde_json::Value = serde_json::from_str(&scene).unwrap();
    assert_eq!(scene["cameras"][1]["name"], "cam1");
    let (status, page) = http_get(&served.addr, &format!("/?token={token}"), &[]);
    assert_eq!(status, 200);
    assert!(page.contains("<svg id=\"floor\""), "the page itself");
    served.interrupt();

    // On this machine alone no token is asked for.
    let served = Served::start(&[&common[..], &["--web", "127.0.0.1:0"]].concat());
    assert_eq!(served.token, None);
    assert_eq!(http_get(&served.addr, "/api/scene", &[]).0, 200);
    served.interrupt();
}

#[test]
fn nadir_view_replays_a_pose_file_with_a_slider_over_its_frame_sets() {
    let dir = temp_dir("web-view");
    copy_dir(&example_dir(), &dir);
    let rig = dir.join("rig.json");
    let poses = dir.join("poses.jsonl");
    let video = dir.join("floor.mp4");
    let video = video.to_str().unwrap();
    nadir(&[
        "run",
        rig.to_str().unwrap(),
        "--out",
        poses.to_str().unwrap(),
        "--quiet",
        "--mosaic",
        video,
    ]);
    let lines = pose_lines(&poses);
    let mut frames: Vec<u64> = lines.iter().map(|l| l["frame"].as_u64().unwrap()).collect();
    frames.dedup();

    let bad = dir.join("bad.jsonl");
    std::fs::write(&bad, "{\"t\": 0.0, \"frame\": 0, \"x\": 1, \"y\": 2}\nnot json\n").unwrap();
    let refused = nadir_command(&["view", rig.to_str().unwrap(), "--poses", bad.to_str().unwrap()])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&refused.stderr);
    assert!(!refused.status.success() && stderr.contains("bad.jsonl line 2"), "{stderr}");

    let served = Served::start(&[
        "view",
        rig.to_str().unwrap(),
        "--poses",
        poses.to_str().unwrap(),
        "--mosaic",
        video,
        "--web",
        "127.0.0.1:0",
        "--for-seconds",
        "120",
    ]);
    // The mosaic video's picture at a time of the run (a JPEG's marker first).
    let (status, picture) = http_get(&served.addr, "/api/mosaic.jpg?t=1.0", &[]);
    assert_eq!(status, 200);
    assert!(picture.contains("JFIF"), "a JPEG");
    let (status, replay) = http_get(&served.addr, "/api/replay", &[]);
    assert_eq!(status, 200);
    let replay: Vec<serde_json::Value> = serde_json::from_str(&replay).unwrap();
    assert_eq!(replay.len(), frames.len());
    assert_eq!(
        replay.iter().map(|f| f["lines"].as_array().unwrap().len()).sum::<usize>(),
        lines.len()
    );

    let Some(mut browser) = Browser::open(&served.url("/"), (1100, 700)) else { return };
    let state = wait_for_page(&mut browser, "a replayed frame set", |s| !s.robots.is_empty());
    assert_eq!(state.slider_max as usize, frames.len() - 1);
    assert!(state.cameras.values().all(|c| c == "recorded"), "{state:?}");
    check_robots_against_poses(&state, &poses);
    // Scrubbed to the last frame set (the slider's input event), paused.
    browser.eval(
        r#"(() => { const p = document.getElementById("play"); if (p.textContent === "Pause") p.click();
            const s = document.getElementById("slider"); s.value = s.max;
            s.dispatchEvent(new Event("input")); return 0; })()"#,
    );
    let last = *frames.last().unwrap();
    let state = wait_for_page(&mut browser, "the last frame set", |s| {
        s.robots.first().is_some_and(|r| r.frame == last)
    });
    check_robots_against_poses(&state, &poses);
    drop(browser);
    served.interrupt();
}

/// Not a test: the README's screenshot of the page on the default scene.
/// NADIR_SCENE=DIR (from `nadir sim --default DIR`) NADIR_SHOT=docs/web.png
/// cargo nextest run -p nadir --test tests web::screenshot --run-ignored only
#[test]
#[ignore]
fn screenshot() {
    let scene = std::env::var("NADIR_SCENE").expect("NADIR_SCENE: the default scene's folder");
    let shot = std::env::var("NADIR_SHOT").expect("NADIR_SHOT: where the PNG goes");
    let rig = Path::new(&scene).join("rig.json");
    let served = Served::start(&[
        "run",
        rig.to_str().unwrap(),
        "--realtime",
        "--loop",
        "--quiet",
        "--out",
        "/dev/null",
        "--web",
        "127.0.0.1:0",
    ]);
    let mut browser = Browser::open(&served.url("/"), (1280, 800)).expect("chromium");
    wait_for_page(&mut browser, "robots", |s| s.robots.len() >= 2);
    // A few seconds for trails and the status to fill in.
    std::thread::sleep(Duration::from_secs(4));
    browser.screenshot(Path::new(&shot));
    drop(browser);
    served.interrupt();
}

/// A run at full speed (files, unpaced, looped) with `clients` page
/// streams open throughout; its frame sets per second.
fn sets_per_s_with_page_streams(rig: &Path, clients: usize, sets: u64) -> f64 {
    let sets = sets.to_string();
    let served = Served::start(&[
        "run",
        rig.to_str().unwrap(),
        "--loop",
        "--max-frame-sets",
        &sets,
        "--quiet",
        "--out",
        "/dev/null",
        "--web",
        "127.0.0.1:0",
    ]);
    let streams: Vec<_> = (0..clients)
        .map(|_| {
            let addr = served.addr.clone();
            std::thread::spawn(move || {
                let Ok(mut stream) = TcpStream::connect(&addr) else { return 0 };
                let request = format!("GET /api/events HTTP/1.1\r\nHost: {addr}\r\n\r\n");
                let _ = stream.write_all(request.as_bytes());
                let (mut buffer, mut read) = ([0u8; 16384], 0usize);
                while let Ok(n @ 1..) = stream.read(&mut buffer) {
                    read += n;
                }
                read
            })
        })
        .collect();
    let mut served = served;
    let started = Instant::now();
    while served.child.try_wait().unwrap().is_none() {
        assert!(started.elapsed() < 5 * PATIENCE, "the run did not end:\n{}", served.log());
        std::thread::sleep(Duration::from_millis(20));
    }
    let read: usize = streams.into_iter().map(|s| s.join().unwrap()).sum();
    // The collector thread may still hold the last lines: wait for the summary.
    let summary = loop {
        let log = served.log();
        if let Some(line) =
            log.lines().find(|l| l.starts_with("nadir run:") && l.contains("sets/s"))
        {
            break line.to_string();
        }
        assert!(started.elapsed() < 5 * PATIENCE, "no summary:\n{log}");
        std::thread::sleep(Duration::from_millis(20));
    };
    assert!(clients == 0 || read > 0, "the page streams received nothing");
    let rate = summary.split('(').nth(1).and_then(|s| s.split_whitespace().next()).unwrap();
    eprintln!("{clients:>2} page streams: {summary} ({read} bytes streamed)");
    rate.parse().unwrap()
}

/// The README's measurement ("Web view"): 20 page streams beside a run
/// at full speed, side by side with none, interleaved 3 times; the
/// median ratio of the frame rates within 5 %. Full speed is the hard
/// case: a live run has the cores to spare that pacing leaves.
#[test]
#[ignore = "a measurement for the README: a few minutes of full-speed runs"]
fn twenty_page_streams_change_the_frame_rate_by_less_than_5_percent() {
    let dir = temp_dir("web-clients");
    copy_dir(&example_dir(), &dir);
    let rig = dir.join("rig.json");
    let sets = std::env::var("NADIR_SETS").ok().and_then(|s| s.parse().ok()).unwrap_or(3000);
    let mut ratios = Vec::new();
    for _ in 0..3 {
        let alone = sets_per_s_with_page_streams(&rig, 0, sets);
        let watched = sets_per_s_with_page_streams(&rig, 20, sets);
        ratios.push(watched / alone);
    }
    ratios.sort_by(f64::total_cmp);
    eprintln!("frame rate with 20 page streams / with none: {ratios:?}");
    assert!((ratios[1] - 1.0).abs() < 0.05, "median ratio {}", ratios[1]);
}
