//! Poses, status and observations on the network, through zenoh.
//!
//! Keys, under `nadir/<site>/`:
//! - `pose/<id>`: each pose line's JSON (markers.md), `<id>` the robot's
//!   id, or `track-<n>` for a track without one;
//! - `status`: once a second, the run's health ([`Status`], JSON);
//! - `obs/<camera>`: an edge node's observations of a camera, one
//!   [`crate::wire`] message per frame;
//! - `alive/<camera>`: a liveliness token per camera an edge node runs (it
//!   vanishes with the node, however the node ends);
//! - `end/<camera>`: sent once when a camera's stream has ended by itself.
//!
//! Sessions open in zenoh's default peer mode (multicast scouting finds the
//! peers on the LAN), or as a zenoh configuration file says (routers,
//! endpoints, user/password, access control). Everything here blocks on
//! zenoh's `.wait()`: no async runtime reaches the caller.
//!
//! ```no_run
//! use nadir_pipeline::net::{open_session, NetOptions, PosePublisher};
//! use nadir_pipeline::sink::{PoseFormat, PoseWriter};
//! let options = NetOptions::default(); // site "default", peer mode
//! let session = open_session(&options)?;
//! let mut sink = PoseWriter::create(None, PoseFormat::JsonLines)?;
//! sink.add_tap(Box::new(PosePublisher::new(session, &options.site)));
//! # Ok::<(), nadir_pipeline::Error>(())
//! ```

use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};

use nadir_tracking::PoseLine;
use serde::{Deserialize, Serialize};
use zenoh::liveliness::LivelinessToken;
use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::qos::CongestionControl;
use zenoh::sample::SampleKind;
use zenoh::{Session, Wait};

use crate::error::Error;
use crate::runner::{CameraEnd, LatencyHistogram, Progress, RemoteFeed};
use crate::sink::PoseTap;
use crate::wire::{self, Observation, ObservationSink};

/// How a node reaches the network.
#[derive(Debug, Clone)]
pub struct NetOptions {
    /// The site: the second part of every key (letters, digits, `-`, `_`, `.`).
    pub site: String,
    /// A zenoh configuration file (JSON5), else zenoh's defaults (peer mode).
    pub config_file: Option<PathBuf>,
    /// Settings laid over the file's or the defaults, as (key, JSON5 value):
    /// `("connect/endpoints", "[\"tcp/127.0.0.1:7447\"]")`.
    pub overrides: Vec<(String, String)>,
}

impl Default for NetOptions {
    fn default() -> Self {
        Self { site: "default".into(), config_file: None, overrides: Vec::new() }
    }
}

fn network(what: impl Into<String>) -> impl FnOnce(zenoh::Error) -> Error {
    let what = what.into();
    move |e| Error::Network { what, reason: e.to_string() }
}

/// Checks a site name: one key chunk of letters, digits, `-`, `_` and `.`.
pub fn check_site(site: &str) -> Result<(), Error> {
    let ok = !site.is_empty()
        && site.chars().all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'));
    if ok {
        Ok(())
    } else {
        Err(Error::Setup(format!(
            "site {site:?}: a site name is letters, digits, '-', '_' and '.' (it is part of every key)"
        )))
    }
}

/// Opens a zenoh session as `options` say.
pub fn open_session(options: &NetOptions) -> Result<Session, Error> {
    check_site(&options.site)?;
    let mut config = match &options.config_file {
        Some(path) => zenoh::Config::from_file(path)
            .map_err(network(format!("reading the zenoh configuration {}", path.display())))?,
        None => zenoh::Config::default(),
    };
    for (key, value) in &options.overrides {
        config.insert_json5(key, value).map_err(network(format!("setting {key} = {value}")))?;
    }
    zenoh::open(config).wait().map_err(network("opening a session"))
}

/// A key chunk for `text`: characters zenoh reserves (`/ * $ # ?` and
/// blanks) become `_`, and so does a leading `@` (a verbatim chunk, which
/// wildcards never match).
fn chunk(text: &str) -> String {
    text.chars()
        .enumerate()
        .map(|(i, c)| {
            let reserved = matches!(c, '/' | '*' | '$' | '#' | '?') || (i == 0 && c == '@');
            if reserved || c.is_whitespace() {
                '_'
            } else {
                c
            }
        })
        .collect()
}

/// The keys of a site.
#[derive(Debug, Clone)]
pub struct Keys {
    prefix: String,
}

impl Keys {
    /// The keys under `nadir/<site>`.
    pub fn new(site: &str) -> Self {
        Self { prefix: format!("nadir/{}", chunk(site)) }
    }

    /// A pose line's key.
    pub fn pose(&self, line: &PoseLine) -> String {
        match &line.id {
            Some(id) => format!("{}/pose/{}", self.prefix, chunk(id)),
            None => format!("{}/pose/track-{}", self.prefix, line.track),
        }
    }

    /// Every pose's.
    pub fn poses(&self) -> String {
        format!("{}/pose/*", self.prefix)
    }

    /// The status key.
    pub fn status(&self) -> String {
        format!("{}/status", self.prefix)
    }

    /// Camera `camera`'s observations (`*` for all).
    pub fn observations(&self, camera: &str) -> String {
        format!("{}/obs/{}", self.prefix, camera_chunk(camera))
    }

    /// Camera `camera`'s liveliness token (`*` for all).
    pub fn alive(&self, camera: &str) -> String {
        format!("{}/alive/{}", self.prefix, camera_chunk(camera))
    }

    /// Camera `camera`'s end-of-stream notice (`*` for all).
    pub fn end(&self, camera: &str) -> String {
        format!("{}/end/{}", self.prefix, camera_chunk(camera))
    }

    /// The camera a key of this site names (its last chunk).
    fn camera_of<'k>(&self, key: &'k str) -> &'k str {
        key.rsplit('/').next().unwrap_or(key)
    }
}

/// A camera's chunk; `*` stays the wildcard.
fn camera_chunk(camera: &str) -> String {
    if camera == "*" {
        camera.into()
    } else {
        chunk(camera)
    }
}

/// Publishes every pose line on `nadir/<site>/pose/<id>` (a [`PoseTap`]
/// of the run's pose writer). A failed put is logged once and counted.
pub struct PosePublisher {
    session: Session,
    keys: Keys,
    publishers: HashMap<String, Publisher<'static>>,
    buffer: Vec<u8>,
    failures: Arc<AtomicU64>,
}

impl PosePublisher {
    /// A publisher of `site`'s poses through `session`.
    pub fn new(session: Session, site: &str) -> Self {
        Self {
            session,
            keys: Keys::new(site),
            publishers: HashMap::new(),
            buffer: Vec::new(),
            failures: Arc::default(),
        }
    }

    /// Puts that failed so far (shared: read it after the run).
    pub fn failures(&self) -> Arc<AtomicU64> {
        self.failures.clone()
    }

    fn put(&mut self, line: &PoseLine) -> Result<(), zenoh::Error> {
        let key = self.keys.pose(line);
        self.buffer.clear();
        serde_json::to_writer(&mut self.buffer, line)?;
        if line.id.is_none() {
            // Id-less tracks come and go for ever: no publisher kept for each.
            return self.session.put(key, self.buffer.as_slice()).wait();
        }
        if !self.publishers.contains_key(&key) {
            let publisher = self.session.declare_publisher(key.clone()).wait()?;
            self.publishers.insert(key.clone(), publisher);
        }
        self.publishers[&key].put(self.buffer.as_slice()).wait()
    }
}

impl PoseTap for PosePublisher {
    fn frame_set(&mut self, lines: &[PoseLine]) {
        for line in lines {
            if let Err(e) = self.put(line) {
                if self.failures.fetch_add(1, Ordering::Relaxed) == 0 {
                    tracing::warn!("publishing poses: {e} (further failures counted only)");
                }
            }
        }
    }
}

/// Publishes an edge node's observations on `nadir/<site>/obs/<camera>`
/// (an [`ObservationSink`] of its pipeline), and holds a liveliness token
/// per camera it runs for as long as it lives.
pub struct ObservationPublisher {
    keys: Keys,
    publishers: HashMap<String, Publisher<'static>>,
    _tokens: Vec<LivelinessToken>,
    sent: Arc<(AtomicU64, AtomicU64)>,
}

impl std::fmt::Debug for ObservationPublisher {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ObservationPublisher").field("keys", &self.keys).finish()
    }
}

impl ObservationPublisher {
    /// Declares `cameras`' liveliness tokens and publishers.
    pub fn new(session: Session, site: &str, cameras: &[String]) -> Result<Self, Error> {
        let keys = Keys::new(site);
        let mut publishers = HashMap::new();
        let mut tokens = Vec::new();
        for camera in cameras {
            let key = keys.observations(camera);
            let publisher = session
                .declare_publisher(key.clone())
                .wait()
                .map_err(network(format!("declaring {key}")))?;
            publishers.insert(camera.clone(), publisher);
            let alive = keys.alive(camera);
            tokens.push(
                session
                    .liveliness()
                    .declare_token(alive.clone())
                    .wait()
                    .map_err(network(format!("declaring the liveliness token {alive}")))?,
            );
        }
        Ok(Self { keys, publishers, _tokens: tokens, sent: Arc::default() })
    }

    /// (messages, bytes) sent so far, shared: read them after the run.
    pub fn sent(&self) -> Arc<(AtomicU64, AtomicU64)> {
        self.sent.clone()
    }

    /// Tells the fuse node that `camera`'s stream has ended by itself
    /// (`end`), so that it does not wait for it.
    pub fn announce_end(session: &Session, site: &str, camera: &str, end: &CameraEnd) {
        let notice = match end {
            CameraEnd::Failed(why) => format!("failed: {why}"),
            CameraEnd::EndOfStream | CameraEnd::Stopped => "end of stream".to_string(),
        };
        let key = Keys::new(site).end(camera);
        // Blocking, not dropped under congestion: the fuse node waits for it.
        let put = session.put(key.clone(), notice).congestion_control(CongestionControl::Block);
        if let Err(e) = put.wait() {
            tracing::warn!("announcing the end of camera {camera:?} on {key}: {e}");
        }
    }
}

impl ObservationSink for ObservationPublisher {
    fn send(&mut self, message: &Observation) -> Result<(), Error> {
        let bytes = wire::encode(message);
        let Some(publisher) = self.publishers.get(&message.camera) else {
            return Err(Error::Setup(format!(
                "camera {:?} is not this edge node's",
                message.camera
            )));
        };
        publisher.put(bytes.as_slice()).wait().map_err(network(format!(
            "publishing on {}",
            self.keys.observations(&message.camera)
        )))?;
        self.sent.0.fetch_add(1, Ordering::Relaxed);
        self.sent.1.fetch_add(bytes.len() as u64, Ordering::Relaxed);
        Ok(())
    }
}

/// One camera in a [`Status`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CameraStatus {
    /// The camera's name.
    pub name: String,
    /// Delivering: frames came in the last second, its stream has not
    /// ended, and (fuse node) its edge node is alive.
    pub up: bool,
    /// Frames per second over the last interval.
    pub fps: f64,
    /// Frames so far.
    pub frames: u64,
    /// Frames dropped because tracking fell behind (live and remote cameras).
    pub dropped: u64,
    /// Frame sets that went on without it.
    pub missed_sets: u64,
}

/// What `nadir/<site>/status` says, once a second.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Status {
    /// Seconds since the run started.
    pub uptime_s: f64,
    /// Stream time of the newest frame set.
    pub t: Option<f64>,
    /// Frame sets tracked so far.
    pub frame_sets: u64,
    /// Frame sets per second over the last interval.
    pub sets_per_s: f64,
    /// Decode-to-pose latency over the last interval, ms: p50 and p99.
    pub latency_p50_ms: Option<f64>,
    /// See `latency_p50_ms`.
    pub latency_p99_ms: Option<f64>,
    /// Per camera, rig order.
    pub cameras: Vec<CameraStatus>,
    /// Observation messages dropped as malformed, of another format
    /// version, of another camera than their key, or impossible (fuse node).
    pub bad_messages: u64,
}

/// What the status publisher reads: the run's progress, the cameras'
/// liveliness.
#[derive(Debug)]
struct Board {
    started: Instant,
    names: Vec<String>,
    frames: Vec<u64>,
    frames_then: Vec<u64>,
    dropped: Vec<u64>,
    missed: Vec<u64>,
    /// Per camera: whether its edge node is alive (`None`: no liveliness,
    /// a camera of this process).
    alive: Vec<Option<bool>>,
    ended: Vec<bool>,
    t: Option<f64>,
    frame_sets: u64,
    sets_then: u64,
    latency: LatencyHistogram,
    last_publish: Instant,
}

/// Shared between the run's thread (progress), the liveliness callback
/// and the publishing thread.
#[derive(Debug)]
struct Shared {
    board: Mutex<Board>,
    changed: Condvar,
    stop: AtomicBool,
    bad_messages: AtomicU64,
}

/// Publishes a [`Status`] on `nadir/<site>/status` once a second, and at
/// once when a camera goes up or down (its own thread).
pub struct StatusPublisher {
    shared: Arc<Shared>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl StatusPublisher {
    /// Starts publishing the status of `cameras` through `session`.
    pub fn start(session: Session, site: &str, cameras: &[String]) -> Result<Self, Error> {
        let key = Keys::new(site).status();
        let publisher = session
            .declare_publisher(key.clone())
            .wait()
            .map_err(network(format!("declaring {key}")))?;
        let count = cameras.len();
        let now = Instant::now();
        let shared = Arc::new(Shared {
            board: Mutex::new(Board {
                started: now,
                names: cameras.to_vec(),
                frames: vec![0; count],
                frames_then: vec![0; count],
                dropped: vec![0; count],
                missed: vec![0; count],
                alive: vec![None; count],
                ended: vec![false; count],
                t: None,
                frame_sets: 0,
                sets_then: 0,
                latency: LatencyHistogram::default(),
                last_publish: now,
            }),
            changed: Condvar::new(),
            stop: AtomicBool::new(false),
            bad_messages: AtomicU64::new(0),
        });
        let thread_shared = shared.clone();
        let thread = std::thread::Builder::new()
            .name("status".into())
            .spawn(move || publish_status(&thread_shared, &publisher))
            .map_err(|e| Error::Setup(format!("starting the status thread: {e}")))?;
        Ok(Self { shared, thread: Some(thread) })
    }

    /// Takes the run's progress after a frame set.
    pub fn progress(&self, progress: &Progress<'_>) {
        let mut board = lock(&self.shared.board);
        for (camera, stats) in progress.cameras.iter().enumerate().take(board.names.len()) {
            board.frames[camera] = stats.frames;
            board.dropped[camera] = stats.dropped;
            board.missed[camera] = stats.missed_sets;
            board.ended[camera] = !matches!(stats.end, CameraEnd::Stopped);
        }
        if let Some(latency_s) = progress.latency_s {
            board.latency.record(Duration::from_secs_f64(latency_s.max(0.0)));
        }
        board.t = Some(progress.t_s);
        board.frame_sets = progress.frame_sets;
    }

    /// A handle for the liveliness of remote cameras (fuse node).
    fn liveliness(&self) -> Arc<Shared> {
        self.shared.clone()
    }

    /// Stops the thread (after one last status).
    pub fn finish(mut self) {
        self.stop();
    }

    fn stop(&mut self) {
        self.shared.stop.store(true, Ordering::Relaxed);
        self.shared.changed.notify_all();
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
    }
}

impl Drop for StatusPublisher {
    fn drop(&mut self) {
        self.stop();
    }
}

fn lock<T>(mutex: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    mutex.lock().unwrap_or_else(|e| e.into_inner())
}

/// The status thread: a status a second, or sooner when woken.
fn publish_status(shared: &Shared, publisher: &Publisher<'static>) {
    let mut board = lock(&shared.board);
    loop {
        let due = board.last_publish + Duration::from_secs(1);
        let wait = due.saturating_duration_since(Instant::now());
        let (guard, timeout) =
            shared.changed.wait_timeout(board, wait).unwrap_or_else(|e| e.into_inner());
        board = guard;
        let stopping = shared.stop.load(Ordering::Relaxed);
        if !timeout.timed_out() && !stopping && Instant::now() < due {
            // Woken by a camera going up or down: say so now.
            let status = board.status(shared.bad_messages.load(Ordering::Relaxed), false);
            put_status(publisher, &status);
            continue;
        }
        let status = board.status(shared.bad_messages.load(Ordering::Relaxed), true);
        put_status(publisher, &status);
        if stopping {
            return;
        }
    }
}

fn put_status(publisher: &Publisher<'static>, status: &Status) {
    match serde_json::to_vec(status) {
        Ok(json) => {
            if let Err(e) = publisher.put(json).wait() {
                tracing::debug!("publishing the status: {e}");
            }
        }
        Err(e) => tracing::debug!("encoding the status: {e}"),
    }
}

impl Board {
    /// The status now; `interval` ends an interval (rates and latency
    /// start over), else the rates are the interval's so far.
    fn status(&mut self, bad_messages: u64, interval: bool) -> Status {
        let now = Instant::now();
        let elapsed_s = (now - self.last_publish).as_secs_f64().max(1e-3);
        let cameras = (0..self.names.len())
            .map(|c| {
                let fresh = self.frames[c] > self.frames_then[c];
                CameraStatus {
                    name: self.names[c].clone(),
                    up: fresh && !self.ended[c] && self.alive[c] != Some(false),
                    fps: (self.frames[c] - self.frames_then[c]) as f64 / elapsed_s,
                    frames: self.frames[c],
                    dropped: self.dropped[c],
                    missed_sets: self.missed[c],
                }
            })
            .collect();
        let ms = |p: f64| self.latency.percentile_s(p).map(|s| (1e4 * s).round() / 10.0);
        let status = Status {
            uptime_s: (now - self.started).as_secs_f64(),
            t: self.t,
            frame_sets: self.frame_sets,
            sets_per_s: (self.frame_sets - self.sets_then) as f64 / elapsed_s,
            latency_p50_ms: ms(50.0),
            latency_p99_ms: ms(99.0),
            cameras,
            bad_messages,
        };
        if interval {
            self.frames_then.clone_from(&self.frames);
            self.sets_then = self.frame_sets;
            self.latency.clear();
            self.last_publish = now;
        }
        status
    }
}

/// A fuse node's way in: subscribes to each rig camera's observations
/// (so other zones' cameras never arrive),
/// and to the end notices and liveliness of the site's cameras, and hands
/// each camera's tables to its [`RemoteFeed`]. Malformed messages,
/// messages of another format version, of another camera than their key's
/// or of another image size are counted and dropped, the first of each
/// kind logged.
pub struct FuseInput {
    _subscribers: Vec<Subscriber<()>>,
    counters: Arc<FuseCounters>,
}

/// What a fuse node's subscribers counted.
#[derive(Debug, Default)]
pub struct FuseCounters {
    /// Messages taken in.
    pub messages: AtomicU64,
    /// Their bytes.
    pub bytes: AtomicU64,
    /// Messages dropped (malformed, another version, another camera than
    /// their key's, another image size, an impossible table).
    pub bad: AtomicU64,
    /// Messages missing by their sequence numbers (lost, or dropped on
    /// the way under congestion).
    pub gaps: AtomicU64,
}

/// One rig camera as the fuse node knows it.
#[derive(Debug, Clone)]
pub struct FuseCamera {
    /// Its name in the rig.
    pub name: String,
    /// Its image size from its camera_info, if it has one.
    pub image_size: Option<(u32, u32)>,
    /// Where its tables go.
    pub feed: RemoteFeed,
}

impl FuseInput {
    /// Subscribes for `cameras` (rig order) of `site`; `status`, if any,
    /// learns which cameras' edge nodes are alive.
    pub fn subscribe(
        session: &Session,
        site: &str,
        cameras: Vec<FuseCamera>,
        status: Option<&StatusPublisher>,
    ) -> Result<Self, Error> {
        let keys = Keys::new(site);
        let counters = Arc::new(FuseCounters::default());
        let mut by_name: HashMap<String, (usize, FuseCamera)> = HashMap::new();
        for (index, camera) in cameras.into_iter().enumerate() {
            let key = chunk(&camera.name);
            if let Some((_, other)) = by_name.get(&key) {
                return Err(Error::Setup(format!(
                    "cameras {:?} and {:?} have one key chunk, {key:?}: rename one",
                    other.name, camera.name
                )));
            }
            by_name.insert(key, (index, camera));
        }
        let by_name = Arc::new(by_name);
        let logged = Arc::new(Mutex::new(Vec::<String>::new()));
        let mut subscribers = Vec::new();

        // A subscriber per camera of the rig: a fuse node of one zone of a
        // site never receives the other zones' cameras.
        for (index, camera) in by_name.values() {
            let (index, camera) = (*index, camera.clone());
            let (count, log_keys) = (counters.clone(), logged.clone());
            // The last sequence number taken (u64::MAX: none yet).
            let last_sequence = AtomicU64::new(u64::MAX);
            let key = keys.observations(&camera.name);
            let observations = session
                .declare_subscriber(key.clone())
                .callback(move |sample| {
                    let bytes = sample.payload().to_bytes();
                    count.messages.fetch_add(1, Ordering::Relaxed);
                    count.bytes.fetch_add(bytes.len() as u64, Ordering::Relaxed);
                    let bad = |why: String| {
                        count.bad.fetch_add(1, Ordering::Relaxed);
                        log_once(&log_keys, why);
                    };
                    let message = match wire::decode(&bytes) {
                        Ok(message) => message,
                        Err(why) => return bad(format!("{}: {why}", sample.key_expr())),
                    };
                    if message.camera != camera.name {
                        return bad(format!(
                            "{}: observations of camera {:?}, not of {:?}",
                            sample.key_expr(),
                            message.camera,
                            camera.name
                        ));
                    }
                    if camera.image_size.is_some_and(|size| size != message.image_size) {
                        return bad(format!(
                            "camera {:?}: observations of {}x{} frames, its calibration is for {:?}",
                            message.camera,
                            message.image_size.0,
                            message.image_size.1,
                            camera.image_size
                        ));
                    }
                    let last = last_sequence.load(Ordering::Relaxed);
                    if last == u64::MAX || message.sequence > last {
                        last_sequence.store(message.sequence, Ordering::Relaxed);
                    }
                    if last != u64::MAX && message.sequence > last.saturating_add(1) {
                        count.gaps.fetch_add(message.sequence - last - 1, Ordering::Relaxed);
                    }
                    let mut table = message.to_table();
                    table.camera = index;
                    camera.feed.offer(table, message.capture_t_s, f64::from(message.frame_rate_hz));
                })
                .wait()
                .map_err(network(format!("subscribing to {key}")))?;
            subscribers.push(observations);
        }

        let (names, end_keys) = (by_name.clone(), keys.clone());
        let ends = session
            .declare_subscriber(keys.end("*"))
            .callback(move |sample| {
                let key = sample.key_expr().as_str();
                let Some((_, camera)) = names.get(end_keys.camera_of(key)) else { return };
                let notice = sample.payload().try_to_string().map(|s| s.into_owned());
                let notice = notice.unwrap_or_default();
                tracing::info!("camera {:?}: its edge node says: {notice}", camera.name);
                camera.feed.end(match notice.strip_prefix("failed: ") {
                    Some(why) => CameraEnd::Failed(why.to_string()),
                    None => CameraEnd::EndOfStream,
                });
            })
            .wait()
            .map_err(network(format!("subscribing to {}", keys.end("*"))))?;
        subscribers.push(ends);

        let board = status.map(StatusPublisher::liveliness);
        let (names, alive_keys) = (by_name.clone(), keys.clone());
        let alive = session
            .liveliness()
            .declare_subscriber(keys.alive("*"))
            .history(true)
            .callback(move |sample| {
                let key = sample.key_expr().as_str();
                let Some((index, camera)) = names.get(alive_keys.camera_of(key)) else { return };
                let up = sample.kind() == SampleKind::Put;
                if up {
                    tracing::info!("camera {:?} up: its edge node is alive", camera.name);
                } else {
                    tracing::warn!("camera {:?} down: its edge node vanished", camera.name);
                }
                if let Some(shared) = &board {
                    lock(&shared.board).alive[*index] = Some(up);
                    shared.changed.notify_all();
                }
            })
            .wait()
            .map_err(network(format!("subscribing to the liveliness of {}", keys.alive("*"))))?;
        subscribers.push(alive);
        if let Some(status) = status {
            // Until a token says otherwise, a remote camera counts as down.
            let mut board = lock(&status.shared.board);
            for alive in &mut board.alive {
                alive.get_or_insert(false);
            }
        }
        Ok(Self { _subscribers: subscribers, counters })
    }

    /// What the subscribers counted so far.
    pub fn counters(&self) -> &FuseCounters {
        &self.counters
    }

    /// Lets the status publisher report the bad messages too.
    pub fn report_to(&self, status: &StatusPublisher) -> BadMessages {
        BadMessages { counters: self.counters.clone(), shared: status.shared.clone() }
    }
}

/// Copies a fuse node's bad-message count into its status (call
/// [`BadMessages::update`] now and then, e.g. after each frame set).
pub struct BadMessages {
    counters: Arc<FuseCounters>,
    shared: Arc<Shared>,
}

impl BadMessages {
    /// Copies the count.
    pub fn update(&self) {
        let bad = self.counters.bad.load(Ordering::Relaxed);
        self.shared.bad_messages.store(bad, Ordering::Relaxed);
    }
}

/// Logs `why` the first time a message is dropped for it (by its first
/// 40 characters, so that per-message details do not defeat it).
fn log_once(logged: &Mutex<Vec<String>>, why: String) {
    let kind: String = why.chars().take(40).collect();
    let mut logged = lock(logged);
    if !logged.contains(&kind) && logged.len() < 64 {
        tracing::warn!("dropped an observation message: {why} (more like it counted only)");
        logged.push(kind);
    }
}

/// Subscribes to a site's pose lines (and, if asked, its status): each
/// comes as (key, JSON text) on the returned channel.
pub fn subscribe_poses(
    session: &Session,
    site: &str,
    with_status: bool,
) -> Result<(Vec<Subscriber<()>>, crossbeam_channel::Receiver<(String, String)>), Error> {
    let keys = Keys::new(site);
    let (sender, receiver) = crossbeam_channel::unbounded();
    let mut wanted = vec![keys.poses()];
    if with_status {
        wanted.push(keys.status());
    }
    let mut subscribers = Vec::new();
    for key in wanted {
        let sender = sender.clone();
        let subscriber = session
            .declare_subscriber(key.clone())
            .callback(move |sample| {
                let text = sample.payload().try_to_string().map(|s| s.into_owned());
                let _ = sender.send((sample.key_expr().to_string(), text.unwrap_or_default()));
            })
            .wait()
            .map_err(network(format!("subscribing to {key}")))?;
        subscribers.push(subscriber);
    }
    Ok((subscribers, receiver))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_keep_to_one_chunk_per_name() {
        let keys = Keys::new("lab");
        assert_eq!(keys.observations("cam0"), "nadir/lab/obs/cam0");
        assert_eq!(keys.observations("*"), "nadir/lab/obs/*");
        assert_eq!(keys.alive("a/b*c"), "nadir/lab/alive/a_b_c");
        assert_eq!(keys.camera_of("nadir/lab/end/cam1"), "cam1");
        assert_eq!(keys.alive("@cam"), "nadir/lab/alive/_cam");
        assert!(check_site("hall-2.east").is_ok());
        let err = check_site("a/b").unwrap_err().to_string();
        assert!(err.contains("\"a/b\""), "{err}");
        assert!(check_site("").is_err());
    }
}
