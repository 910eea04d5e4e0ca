//! The live view in the browser (feature `web`): one page, built into the
//! binary ([`PAGE`]), drawing the floor to scale with the mosaic picture
//! behind it, every track, the cameras' footprints and health and the
//! run's figures; and `/metrics` (Prometheus text) and `/healthz`.
//!
//! Endpoints, all behind the bearer token if there is one (header
//! `Authorization: Bearer TOKEN` or `?token=TOKEN`, which the page passes
//! on):
//! - `/`: the page; `/api/scene`: the floor, the cameras' footprints (JSON);
//! - `/api/events`: Server-Sent Events: `poses` (a frame set's pose lines,
//!   as written), `status` (4 a second, [`board::WebStatus`]), `mosaic` (a
//!   new picture's number, time and floor box);
//! - `/api/mosaic.jpg`: the newest mosaic picture (replay: `?t=` seconds);
//! - `/api/replay`: a replay's frame sets (`nadir view`);
//! - `/metrics`, `/healthz` (200, or 503 naming the cameras not up).
//!
//! The pose path never waits on the web: a frame set's lines go into a
//! broadcast channel that never blocks its sender ([`WebServer::pose_tap`];
//! nothing is encoded while no page listens), a page too slow to take
//! them loses the oldest (counted, `nadir_web_dropped_messages_total`),
//! and the server runs on a thread of its own (tokio, one thread).

pub mod board;

use std::convert::Infallible;
use std::net::SocketAddr;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use axum::extract::{Request, State};
use axum::http::{header, HeaderValue, StatusCode};
use axum::middleware::Next;
use axum::response::sse::{Event, KeepAlive, Sse};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use axum::Router;
use nadir_stitching::footprint::FloorBox;
use nadir_stitching::{MosaicCamera, MosaicLayout};
use nadir_tracking::PoseLine;
use serde::Serialize;
use tokio::sync::broadcast;

use crate::error::Error;
use crate::frame::OwnedYuvFrame;
use crate::mosaic::view::LiveMosaic;
use crate::runner::Progress;
use crate::sink::PoseTap;
use board::Board;

/// The page: one file, no CDN, no build step.
pub const PAGE: &str = include_str!("page.html");

/// The default address: this machine only.
pub const DEFAULT_ADDR: &str = "127.0.0.1:8080";

/// How often the page's status is sent, and a new mosaic picture looked for.
const STATUS_EVERY: Duration = Duration::from_millis(250);

/// Messages a page stream may fall behind before it loses the oldest
/// (about 4 s of a 15 fps rig).
const STREAM_DEPTH: usize = 64;

/// Pose messages to the pages at most this often (wall time): a file run
/// at hundreds of frame sets a second sends a set per page frame, not all.
const POSES_EVERY: Duration = Duration::from_millis(30);

/// Quality of the mosaic's JPEG pictures (a monitoring view).
const JPEG_QUALITY: u8 = 75;

/// Where and how the server listens.
#[derive(Debug, Clone)]
pub struct WebOptions {
    /// The address to listen on (port 0: any free port).
    pub addr: SocketAddr,
    /// Requests must carry this bearer token; `None`: none is asked for
    /// (loopback addresses only: see [`WebOptions::needs_token`]).
    pub token: Option<String>,
}

impl WebOptions {
    /// Whether `addr` reaches beyond this machine, so that a token is due.
    pub fn needs_token(addr: &SocketAddr) -> bool {
        !addr.ip().is_loopback()
    }
}

/// What the page draws that does not change: the floor, the cameras.
#[derive(Debug, Clone, Serialize)]
pub struct Scene {
    /// A title (the rig's file).
    pub title: String,
    /// `live` (a run) or `replay` (`nadir view`).
    pub mode: &'static str,
    /// The floor drawn, metres: min x, min y, max x, max y.
    pub floor: [f64; 4],
    /// Rig order.
    pub cameras: Vec<SceneCamera>,
    /// Share of the floor drawn that no camera sees (0 to 1), if footprints are known.
    pub uncovered_fraction: Option<f64>,
    /// Radius of the ring drawn for a robot the fleet gives no outline, metres.
    pub marker_radius_m: f64,
    /// Each fleet robot's marker as the page draws it, by robot id.
    pub markers: std::collections::BTreeMap<String, MarkerOutline>,
}

/// A robot's marker in its own frame (x forward, y left), metres.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "family", rename_all = "lowercase")]
pub enum MarkerOutline {
    /// A strip's tags, front first.
    Strip {
        /// Each tag: its centre's offset ahead of the marker's centre,
        /// its side, its colour letter.
        tags: Vec<(f64, f64, char)>,
    },
    /// A rings marker's outer circle.
    Rings {
        /// Its radius.
        radius_m: f64,
    },
    /// A printed code (AprilTag, ArUco, QR): one black square, drawn as a
    /// strip's tag is.
    Printed {
        /// The square: offset 0, its size, letter `K` (black).
        tags: Vec<(f64, f64, char)>,
    },
}

impl MarkerOutline {
    /// The outline of a fleet marker.
    pub fn of(marker: &nadir_stitching::rig::Marker) -> Self {
        use nadir_stitching::rig::Marker;
        match marker {
            Marker::Strip { code, side_m, pitch_m, .. } => {
                let n = code.len() as f64;
                let tags = code
                    .iter()
                    .enumerate()
                    .map(|(k, colour)| {
                        ((((n - 1.0) / 2.0) - k as f64) * pitch_m, *side_m, colour.letter())
                    })
                    .collect();
                Self::Strip { tags }
            }
            Marker::Rings { radius_m, .. } => Self::Rings { radius_m: *radius_m },
            Marker::Tag { size_m, .. } => Self::Printed { tags: vec![(0.0, *size_m, 'K')] },
        }
    }
}

/// One camera of a [`Scene`].
#[derive(Debug, Clone, Serialize)]
pub struct SceneCamera {
    /// Its name.
    pub name: String,
    /// Its floor footprint's polygon, metres (`None`: no camera_info, no footprint).
    pub footprint: Option<Vec<[f64; 2]>>,
}

impl Scene {
    /// The floor and footprints of `cameras` (rig index, model; as
    /// [`crate::Pipeline::mosaic_cameras`] gives), laid out as the mosaic
    /// view lays out its picture (so that the picture fits the floor);
    /// `names` in rig order. Without a model the floor is `fallback`.
    pub fn new(
        title: &str,
        names: &[String],
        cameras: &[(usize, MosaicCamera)],
        metres_per_px: f64,
        fallback: FloorBox,
    ) -> Result<Self, Error> {
        let models: Vec<MosaicCamera> = cameras.iter().map(|(_, m)| m.clone()).collect();
        let mut scene_cameras: Vec<SceneCamera> =
            names.iter().map(|n| SceneCamera { name: n.clone(), footprint: None }).collect();
        let (floor, uncovered_fraction) = if models.is_empty() {
            (fallback, None)
        } else {
            let layout = MosaicLayout::around_cameras(
                &models,
                metres_per_px,
                nadir_stitching::mosaic::DEFAULT_MOSAIC_MARGIN_M,
            )?;
            let floor = layout.floor_box();
            let mut footprints = Vec::new();
            for (index, model) in cameras {
                let footprint = model.footprint()?;
                if let Some(camera) = scene_cameras.get_mut(*index) {
                    camera.footprint =
                        Some(footprint.polygon().iter().map(|p| [p.0.x, p.0.y]).collect());
                }
                footprints.push(footprint);
            }
            (floor, Some(uncovered_share(&floor, &footprints)))
        };
        Ok(Self {
            title: title.to_string(),
            mode: "live",
            floor: [floor.min.0.x, floor.min.0.y, floor.max.0.x, floor.max.0.y],
            cameras: scene_cameras,
            uncovered_fraction,
            marker_radius_m: 0.1,
            markers: Default::default(),
        })
    }

    /// The same scene, drawing each robot of `fleet` with its marker's
    /// outline (tags in their colours, or the rings' circle).
    pub fn with_fleet(mut self, fleet: &[nadir_stitching::rig::Robot]) -> Self {
        self.markers = fleet
            .iter()
            .map(|robot| (robot.id.clone(), MarkerOutline::of(&robot.marker)))
            .collect();
        self
    }
}

/// The share of `floor` outside every footprint, sampled on a 2 cm grid.
fn uncovered_share(floor: &FloorBox, footprints: &[nadir_stitching::Footprint]) -> f64 {
    let step = (floor.width_m().max(floor.depth_m()) / 400.0).max(0.02);
    let (columns, rows) =
        ((floor.width_m() / step).ceil() as usize, (floor.depth_m() / step).ceil() as usize);
    let mut uncovered = 0usize;
    for row in 0..rows {
        for column in 0..columns {
            let point = nadir_stitching::FloorPoint::new(
                floor.min.0.x + (column as f64 + 0.5) * step,
                floor.min.0.y + (row as f64 + 0.5) * step,
            );
            if !footprints.iter().any(|f| f.contains(point)) {
                uncovered += 1;
            }
        }
    }
    uncovered as f64 / (columns * rows).max(1) as f64
}

/// One frame set of a replay.
#[derive(Debug, Clone, Serialize)]
pub struct ReplayFrame {
    /// Its stream time, seconds.
    pub t: f64,
    /// Its frame set index.
    pub frame: u64,
    /// Its pose lines, as recorded.
    pub lines: Vec<serde_json::Value>,
}

/// What a server serves besides the scene.
#[derive(Debug)]
pub enum Mode {
    /// A run's poses and status as they come; its mosaic pictures, if any.
    Live {
        /// The cameras, rig order.
        names: Vec<String>,
        /// Where the run's mosaic view puts its pictures.
        mosaic: Option<LiveMosaic>,
    },
    /// A recorded run: every frame set, and the mosaic pictures (time,
    /// JPEG bytes, in time order) with the floor they cover.
    Replay {
        /// The frame sets, in time order.
        frames: Vec<ReplayFrame>,
        /// (stream time, JPEG) of the mosaic video, if one was given.
        pictures: Vec<(f64, Vec<u8>)>,
    },
}

/// A message to the pages.
#[derive(Debug)]
struct Message {
    event: &'static str,
    data: String,
}

/// The newest mosaic picture, encoded.
#[derive(Debug, Default)]
struct Jpeg {
    seq: u64,
    bytes: Option<axum::body::Bytes>,
}

/// What the server's tasks and the run's thread share.
#[derive(Debug)]
struct Hub {
    scene_json: String,
    token: Option<String>,
    board: Mutex<Board>,
    events: broadcast::Sender<Arc<Message>>,
    clients: AtomicU64,
    dropped: AtomicU64,
    mosaic: Option<LiveMosaic>,
    jpeg: Mutex<Jpeg>,
    replay: Option<(String, Vec<(f64, axum::body::Bytes)>)>,
    status_json: Mutex<String>,
    stop: AtomicBool,
}

fn lock<T>(mutex: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    mutex.lock().unwrap_or_else(|e| e.into_inner())
}

impl Hub {
    fn status_now(&self) -> String {
        let status = lock(&self.board).status(
            Instant::now(),
            self.clients.load(Ordering::Relaxed),
            self.dropped.load(Ordering::Relaxed),
        );
        serde_json::to_string(&status).unwrap_or_default()
    }

    fn send(&self, event: &'static str, data: String) {
        // No page listening is not an error: the message is simply not kept.
        let _ = self.events.send(Arc::new(Message { event, data }));
    }
}

/// The web view's server, on a thread of its own.
#[derive(Debug)]
pub struct WebServer {
    hub: Arc<Hub>,
    addr: SocketAddr,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl WebServer {
    /// Binds `options.addr` and starts serving `scene`. A non-loopback
    /// address without a token is refused: the caller generates one.
    pub fn start(options: &WebOptions, mut scene: Scene, mode: Mode) -> Result<Self, Error> {
        let web_error = |reason: String| Error::Web { addr: options.addr.to_string(), reason };
        if WebOptions::needs_token(&options.addr) && options.token.is_none() {
            return Err(web_error("an address beyond this machine needs a token".into()));
        }
        if options.token.as_deref().is_some_and(|t| t.len() < 16 || !t.is_ascii()) {
            return Err(web_error("the token must be at least 16 ASCII characters".into()));
        }
        let (names, mosaic, replay) = match mode {
            Mode::Live { names, mosaic } => (names, mosaic, None),
            Mode::Replay { frames, pictures } => {
                scene.mode = "replay";
                let json = serde_json::to_string(&frames)
                    .map_err(|e| web_error(format!("encoding the replay: {e}")))?;
                let pictures = pictures.into_iter().map(|(t, b)| (t, b.into())).collect();
                (Vec::new(), None, Some((json, pictures)))
            }
        };
        let listener = std::net::TcpListener::bind(options.addr)
            .map_err(|e| web_error(format!("cannot listen: {e}")))?;
        listener.set_nonblocking(true).map_err(|e| web_error(e.to_string()))?;
        let addr = listener.local_addr().map_err(|e| web_error(e.to_string()))?;
        let (events, _) = broadcast::channel(STREAM_DEPTH);
        let hub = Arc::new(Hub {
            scene_json: serde_json::to_string(&scene)
                .map_err(|e| web_error(format!("encoding the scene: {e}")))?,
            token: options.token.clone(),
            board: Mutex::new(Board::new(&names)),
            events,
            clients: AtomicU64::new(0),
            dropped: AtomicU64::new(0),
            mosaic,
            jpeg: Mutex::new(Jpeg::default()),
            replay,
            status_json: Mutex::new(String::new()),
            stop: AtomicBool::new(false),
        });
        let runtime = tokio::runtime::Builder::new_current_thread()
            .enable_io()
            .enable_time()
            .build()
            .map_err(|e| web_error(format!("starting its runtime: {e}")))?;
        let thread_hub = hub.clone();
        let thread = std::thread::Builder::new()
            .name("web".into())
            .spawn(move || runtime.block_on(serve(thread_hub, listener)))
            .map_err(|e| web_error(format!("starting its thread: {e}")))?;
        Ok(Self { hub, addr, thread: Some(thread) })
    }

    /// The address served (the port chosen if port 0 was asked for).
    pub fn local_addr(&self) -> SocketAddr {
        self.addr
    }

    /// A tap for the pose writer: each frame set's lines to the pages.
    pub fn pose_tap(&self) -> Box<dyn PoseTap> {
        Box::new(WebTap { hub: self.hub.clone(), buffer: String::new(), last_sent: None })
    }

    /// Takes the run's progress after a frame set (a lock held for microseconds).
    pub fn progress(&self, progress: &Progress<'_>) {
        lock(&self.hub.board).progress(progress);
    }

    /// Page streams open now.
    pub fn clients(&self) -> u64 {
        self.hub.clients.load(Ordering::Relaxed)
    }

    /// Messages dropped for slow pages so far.
    pub fn dropped_messages(&self) -> u64 {
        self.hub.dropped.load(Ordering::Relaxed)
    }

    /// The run has ended: the pages are told, and the server goes on for
    /// `linger` (so that they can be looked at), then stops.
    pub fn finish(mut self, linger: Duration) {
        lock(&self.hub.board).finished = true;
        if !linger.is_zero() {
            std::thread::sleep(linger);
        }
        self.stop();
    }

    fn stop(&mut self) {
        self.hub.stop.store(true, Ordering::Relaxed);
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
    }
}

impl Drop for WebServer {
    fn drop(&mut self) {
        self.stop();
    }
}

/// Hands each frame set's lines to the pages.
struct WebTap {
    hub: Arc<Hub>,
    buffer: String,
    last_sent: Option<Instant>,
}

impl PoseTap for WebTap {
    fn frame_set(&mut self, lines: &[PoseLine]) {
        {
            let mut board = lock(&self.hub.board);
            board.tracks = lines.len();
            board.pose_lines += lines.len() as u64;
        }
        if self.hub.events.receiver_count() == 0 {
            return;
        }
        let now = Instant::now();
        if self.last_sent.is_some_and(|at| now - at < POSES_EVERY) {
            return;
        }
        self.last_sent = Some(now);
        self.buffer.clear();
        self.buffer.push_str("{\"lines\":[");
        for (index, line) in lines.iter().enumerate() {
            if index > 0 {
                self.buffer.push(',');
            }
            match serde_json::to_string(line) {
                Ok(json) => self.buffer.push_str(&json),
                Err(e) => {
                    tracing::debug!("web view: a pose line does not encode: {e}");
                    return;
                }
            }
        }
        self.buffer.push_str("]}");
        self.hub.send("poses", self.buffer.clone());
    }
}

/// Serves until the hub says stop (then at most a second more).
async fn serve(hub: Arc<Hub>, listener: std::net::TcpListener) {
    let listener = match tokio::net::TcpListener::from_std(listener) {
        Ok(listener) => listener,
        Err(e) => {
            tracing::error!("web view: cannot listen: {e}");
            return;
        }
    };
    let app = Router::new()
        .route("/", get(page))
        .route("/api/scene", get(scene))
        .route("/api/events", get(events))
        .route("/api/mosaic.jpg", get(mosaic))
        .route("/api/replay", get(replay))
        .route("/metrics", get(metrics))
        .route("/healthz", get(healthz))
        .layer(axum::middleware::from_fn_with_state(hub.clone(), authorize))
        .with_state(hub.clone());
    let ticker = tokio::spawn(tick(hub.clone()));
    let stopping = {
        let hub = hub.clone();
        async move {
            while !hub.stop.load(Ordering::Relaxed) {
                tokio::time::sleep(Duration::from_millis(50)).await;
            }
        }
    };
    let serving = axum::serve(listener, app).with_graceful_shutdown(stopping);
    // Page streams end within a status period of the stop; a client that
    // holds its connection open longer is not waited for.
    let served = async {
        if let Err(e) = serving.await {
            tracing::error!("web view: {e}");
        }
    };
    let bounded = async {
        tokio::pin!(served);
        loop {
            if hub.stop.load(Ordering::Relaxed) {
                let _ = tokio::time::timeout(Duration::from_secs(1), &mut served).await;
                return;
            }
            if tokio::time::timeout(Duration::from_millis(100), &mut served).await.is_ok() {
                return;
            }
        }
    };
    bounded.await;
    ticker.abort();
}

/// The status to the pages a few times a second, and new mosaic pictures
/// encoded (only while a page listens).
async fn tick(hub: Arc<Hub>) {
    let mut interval = tokio::time::interval(STATUS_EVERY);
    loop {
        interval.tick().await;
        if hub.replay.is_some() {
            continue;
        }
        let status = hub.status_now();
        lock(&hub.status_json).clone_from(&status);
        hub.send("status", status);
        let Some(live) = &hub.mosaic else { continue };
        let seq = live.seq();
        if seq == 0 || seq == lock(&hub.jpeg).seq || hub.events.receiver_count() == 0 {
            continue;
        }
        let live = live.clone();
        let encoded = tokio::task::spawn_blocking(move || {
            live.latest().map(|p| (p.seq, p.t_s, p.layout, encode_jpeg(&p.image)))
        })
        .await;
        if let Ok(Some((seq, t_s, layout, Ok(bytes)))) = encoded {
            *lock(&hub.jpeg) = Jpeg { seq, bytes: Some(bytes.into()) };
            let floor = layout.floor_box();
            let data = serde_json::json!({
                "seq": seq,
                "t": t_s,
                "floor": [floor.min.0.x, floor.min.0.y, floor.max.0.x, floor.max.0.y],
            });
            hub.send("mosaic", data.to_string());
        } else if let Ok(Some((_, _, _, Err(e)))) = encoded {
            tracing::debug!("web view: the mosaic picture does not encode: {e}");
        }
    }
}

/// A YUV picture as a JPEG.
pub fn encode_jpeg(image: &OwnedYuvFrame) -> Result<Vec<u8>, String> {
    let rgb = image.to_rgb_bt601();
    let (width, height) = (
        u16::try_from(rgb.width).map_err(|_| "too wide for JPEG")?,
        u16::try_from(rgb.height).map_err(|_| "too high for JPEG")?,
    );
    let mut bytes = Vec::new();
    jpeg_encoder::Encoder::new(&mut bytes, JPEG_QUALITY)
        .encode(&rgb.data, width, height, jpeg_encoder::ColorType::Rgb)
        .map_err(|e| e.to_string())?;
    Ok(bytes)
}

/// Whether `given` is the token, in time independent of where they differ.
fn token_matches(given: &str, token: &str) -> bool {
    given.len() == token.len()
        && given.bytes().zip(token.bytes()).fold(0u8, |acc, (a, b)| acc | (a ^ b)) == 0
}

/// Refuses a request without the token (if there is one).
async fn authorize(State(hub): State<Arc<Hub>>, request: Request, next: Next) -> Response {
    let Some(token) = &hub.token else { return next.run(request).await };
    let from_header = request
        .headers()
        .get(header::AUTHORIZATION)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.strip_prefix("Bearer "));
    let from_query = request
        .uri()
        .query()
        .and_then(|query| query.split('&').find_map(|pair| pair.strip_prefix("token=")));
    if from_header.or(from_query).is_some_and(|given| token_matches(given, token)) {
        return next.run(request).await;
    }
    let mut response = (
        StatusCode::UNAUTHORIZED,
        "nadir web view: this address needs the token nadir printed at its start (Authorization: Bearer TOKEN, or ?token=TOKEN)\n",
    )
        .into_response();
    response.headers_mut().insert(header::WWW_AUTHENTICATE, HeaderValue::from_static("Bearer"));
    response
}

fn no_store(mut response: Response) -> Response {
    response.headers_mut().insert(header::CACHE_CONTROL, HeaderValue::from_static("no-store"));
    response
}

async fn page() -> Response {
    no_store(([(header::CONTENT_TYPE, "text/html; charset=utf-8")], PAGE).into_response())
}

async fn scene(State(hub): State<Arc<Hub>>) -> Response {
    no_store(([(header::CONTENT_TYPE, "application/json")], hub.scene_json.clone()).into_response())
}

async fn replay(State(hub): State<Arc<Hub>>) -> Response {
    match &hub.replay {
        Some((json, _)) => {
            no_store(([(header::CONTENT_TYPE, "application/json")], json.clone()).into_response())
        }
        None => (StatusCode::NOT_FOUND, "not a replay\n").into_response(),
    }
}

async fn mosaic(State(hub): State<Arc<Hub>>, request: Request) -> Response {
    let jpeg = |bytes: axum::body::Bytes| {
        no_store(([(header::CONTENT_TYPE, "image/jpeg")], bytes).into_response())
    };
    if let Some((_, pictures)) = &hub.replay {
        let t: Option<f64> = request.uri().query().and_then(|q| {
            q.split('&').find_map(|pair| pair.strip_prefix("t=")).and_then(|t| t.parse().ok())
        });
        // The picture shown at t: the last one at or before it.
        let index = match t {
            Some(t) => pictures.partition_point(|(at, _)| *at <= t + 1e-6).saturating_sub(1),
            None => 0,
        };
        return match pictures.get(index) {
            Some((_, bytes)) => jpeg(bytes.clone()),
            None => (StatusCode::NOT_FOUND, "no mosaic video was given\n").into_response(),
        };
    }
    match lock(&hub.jpeg).bytes.clone() {
        Some(bytes) => jpeg(bytes),
        None => (StatusCode::NOT_FOUND, "no mosaic picture yet\n").into_response(),
    }
}

async fn metrics(State(hub): State<Arc<Hub>>) -> Response {
    let text = lock(&hub.board).metrics(
        Instant::now(),
        hub.clients.load(Ordering::Relaxed),
        hub.dropped.load(Ordering::Relaxed),
    );
    ([(header::CONTENT_TYPE, "text/plain; version=0.0.4; charset=utf-8")], text).into_response()
}

async fn healthz(State(hub): State<Arc<Hub>>) -> Response {
    let down = lock(&hub.board).cameras_down(Instant::now());
    if down.is_empty() {
        (StatusCode::OK, "ok: every camera is up\n").into_response()
    } else {
        let text = format!("down: {}\n", down.join(", "));
        (StatusCode::SERVICE_UNAVAILABLE, text).into_response()
    }
}

/// A page stream open: counted while it lasts.
struct Client(Arc<Hub>);

impl Drop for Client {
    fn drop(&mut self) {
        self.0.clients.fetch_sub(1, Ordering::Relaxed);
    }
}

async fn events(State(hub): State<Arc<Hub>>) -> Response {
    let receiver = hub.events.subscribe();
    hub.clients.fetch_add(1, Ordering::Relaxed);
    let client = Client(hub.clone());
    // The status at once, so that a new page need not wait for the next.
    let first = (hub.replay.is_none()).then(|| hub.status_now());
    let stream = futures_util::stream::unfold(
        (client, receiver, first),
        |(client, mut receiver, first)| async move {
            if let Some(status) = first {
                let event = Event::default().event("status").data(status);
                return Some((Ok::<_, Infallible>(event), (client, receiver, None)));
            }
            loop {
                if client.0.stop.load(Ordering::Relaxed) {
                    return None;
                }
                let next = tokio::time::timeout(STATUS_EVERY, receiver.recv()).await;
                match next {
                    Err(_) => continue,
                    Ok(Ok(message)) => {
                        let event = Event::default().event(message.event).data(&message.data);
                        return Some((Ok(event), (client, receiver, None)));
                    }
                    Ok(Err(broadcast::error::RecvError::Lagged(missed))) => {
                        client.0.dropped.fetch_add(missed, Ordering::Relaxed);
                    }
                    Ok(Err(broadcast::error::RecvError::Closed)) => return None,
                }
            }
        },
    );
    no_store(Sse::new(stream).keep_alive(KeepAlive::default()).into_response())
}
