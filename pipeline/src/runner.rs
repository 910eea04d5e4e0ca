//! The threaded runner of `nadir run`: one thread per camera decodes and
//! detects, bounded channels carry blob tables to the caller's thread,
//! which assembles frame sets by timestamp, tracks and writes poses.
//!
//! - Files: backpressure, nothing dropped; as fast as possible, or at
//!   recorded speed with `realtime`.
//! - Live sources (URLs, devices): when the tracker falls behind, a camera
//!   drops its oldest queued table (counted), so latency stays bounded.
//! - A camera that stalls is waited for at most `stall_timeout`; sets go on
//!   without it (counted) until it delivers again. One that ends or fails
//!   is reported and the others carry on.
//! - A stop request (Ctrl-C) ends the cameras; every table already
//!   received is tracked and written before `run` returns.

use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Barrier, Condvar, Mutex, OnceLock};
use std::time::{Duration, Instant};

use crossbeam_channel::{bounded, Receiver, RecvTimeoutError, Sender, TrySendError};
use nadir_stitching::rig::{is_live_source, redact_credentials};
use nadir_tracking::BlobTable;

use crate::detect::gpu::{GpuDetectError, GpuDetector, Ticket};
use crate::detect::ColourTable;
use crate::engine::{to_blob_table, CameraDetector, Pipeline, PipelineError};
use crate::gpu::{GpuContext, GpuError};
use crate::ingest::{DecodedFrame, IngestError, SourceOptions, VideoSource};
use crate::sink::{PoseWriter, SinkError};

/// Which detection backend a run uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum BackendChoice {
    /// The CPU backend, inside each camera's thread.
    #[default]
    Cpu,
    /// The GPU backend: camera threads decode, one batch per frame set.
    Gpu,
    /// A real GPU if there is one; on a CPU adapter (lavapipe) or none, the
    /// CPU backend, which is 5 to 16 times faster than lavapipe on this
    /// project's benchmarks.
    Auto,
}

/// Resolves a choice: `Some(context)` to detect on that GPU, `None` for
/// the CPU backend; with the reason, for the log.
pub fn resolve_backend(choice: BackendChoice) -> Result<(Option<GpuContext>, String), GpuError> {
    match choice {
        BackendChoice::Cpu => Ok((None, "cpu, as asked".into())),
        BackendChoice::Gpu => {
            let context = GpuContext::new()?;
            let reason = format!("gpu, as asked: adapter {}", context.adapter_name());
            Ok((Some(context), reason))
        }
        // A machine whose only adapter is lavapipe never opens a device.
        BackendChoice::Auto => match GpuContext::new_unless_cpu_adapter() {
            Ok(Ok(context)) => {
                let reason = format!("gpu (auto): adapter {}", context.adapter_name());
                Ok((Some(context), reason))
            }
            Ok(Err(name)) => Ok((
                None,
                format!(
                    "cpu (auto): the only adapter, {name}, runs on the CPU, where the CPU backend is faster"
                ),
            )),
            Err(e) => Ok((None, format!("cpu (auto): no GPU adapter: {e}"))),
        },
    }
}

/// Settings of a run.
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// Detection backend; `Auto` is resolved when the run starts.
    pub backend: BackendChoice,
    /// Pace file sources at their recorded speed.
    pub realtime: bool,
    /// Decoder settings.
    pub source: SourceOptions,
    /// Longest wait for a camera's frame before a set goes on without it.
    pub stall_timeout: Duration,
    /// Tables queued per camera (a live camera's queue also holds at least
    /// `stall_timeout` of frames).
    pub queue_depth: usize,
    /// Stop after this many frame sets (exactly that many are written).
    pub max_frame_sets: Option<u64>,
    /// GPU backend, files: frame sets on the device at once while the next
    /// is assembled (at most [`crate::detect::gpu::MAX_IN_FLIGHT`]); live
    /// and paced runs always take 1, each set collected at once.
    pub gpu_sets_in_flight: usize,
    /// Files start over at their end, their times running on, until a
    /// stop (demos, soak tests).
    pub loop_files: bool,
}

impl Default for RunOptions {
    fn default() -> Self {
        Self {
            backend: BackendChoice::Cpu,
            realtime: false,
            source: SourceOptions::default(),
            stall_timeout: Duration::from_millis(500),
            queue_depth: 4,
            max_frame_sets: None,
            gpu_sets_in_flight: 3,
            loop_files: false,
        }
    }
}

/// Errors that end a run.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RunError {
    /// No camera could be opened at all.
    #[error("no camera could be opened: {0}")]
    NoCamera(IngestError),
    /// The pipeline failed.
    #[error(transparent)]
    Pipeline(#[from] PipelineError),
    /// Poses could not be written.
    #[error(transparent)]
    Sink(#[from] SinkError),
    /// No GPU could be had for the GPU backend.
    #[error(transparent)]
    Gpu(#[from] GpuError),
    /// The GPU backend failed mid-run (device lost, out of memory).
    #[error(transparent)]
    GpuDetect(#[from] GpuDetectError),
}

/// How a camera's part in a run ended.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub enum CameraEnd {
    /// Still delivering (or still connecting) when the run stopped: a stop
    /// request, or `max_frame_sets` reached.
    #[default]
    Stopped,
    /// Its stream ended by itself, whole.
    EndOfStream,
    /// It could not be opened, or failed or ended early: why.
    Failed(String),
}

impl CameraEnd {
    /// Why the camera failed, if it did.
    pub fn error(&self) -> Option<&str> {
        match self {
            CameraEnd::Failed(why) => Some(why),
            CameraEnd::Stopped | CameraEnd::EndOfStream => None,
        }
    }
}

/// Per-camera counters of a run.
#[derive(Debug, Clone, Default)]
pub struct CameraStats {
    /// The camera's name.
    pub name: String,
    /// Frames decoded.
    pub frames: u64,
    /// Frames dropped under overload (live sources only).
    pub dropped: u64,
    /// Frame sets that went on without this camera.
    pub missed_sets: u64,
    /// Seconds spent decoding.
    pub decode_s: f64,
    /// Seconds spent detecting.
    pub detect_s: f64,
    /// How it ended.
    pub end: CameraEnd,
}

/// What a run did.
#[derive(Debug, Clone, Default)]
pub struct RunStats {
    /// Per camera, rig order.
    pub cameras: Vec<CameraStats>,
    /// Frame sets tracked.
    pub frame_sets: u64,
    /// Pose lines written.
    pub pose_lines: u64,
    /// Seconds spent tracking (fusion, decoding markers, filters).
    pub track_s: f64,
    /// Wall-clock seconds of the run.
    pub wall_s: f64,
    /// Decode-to-pose latency of the frame sets (the oldest frame of each
    /// set, from its decoder's delivery to its lines' flush): a histogram of
    /// fixed size, however long the run.
    pub latency: LatencyHistogram,
    /// Distinct tracks that wrote lines.
    pub tracks: u64,
    /// Whether a stop request ended the run.
    pub stopped: bool,
    /// Frames dropped because they came after a later frame set was tracked.
    pub out_of_order: u64,
}

impl RunStats {
    /// The p-th percentile (0..=100) of the latencies, seconds.
    pub fn latency_percentile_s(&self, p: f64) -> Option<f64> {
        self.latency.percentile_s(p)
    }
}

/// Latencies, to 0.1 % from 1 us to an hour, in a fixed ~200 KB whatever
/// the run's length (an HDR histogram): a run that lasts days keeps flat
/// memory.
#[derive(Debug, Clone)]
pub struct LatencyHistogram(hdrhistogram::Histogram<u64>);

impl Default for LatencyHistogram {
    fn default() -> Self {
        let histogram = hdrhistogram::Histogram::new_with_bounds(1, Self::MAX_US, 3)
            .expect("constant bounds are valid");
        Self(histogram)
    }
}

impl LatencyHistogram {
    /// The longest latency recorded as itself; longer ones count as this.
    const MAX_US: u64 = 3_600_000_000;

    /// Records one latency.
    pub fn record(&mut self, latency: Duration) {
        let us = u64::try_from(latency.as_micros()).unwrap_or(u64::MAX).clamp(1, Self::MAX_US);
        self.0.record(us).expect("clamped into the histogram's bounds");
    }

    /// How many latencies were recorded.
    pub fn len(&self) -> u64 {
        self.0.len()
    }

    /// Whether none was recorded.
    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }

    /// The p-th percentile (0..=100), seconds; `None` when empty.
    pub fn percentile_s(&self, p: f64) -> Option<f64> {
        (!self.0.is_empty()).then(|| 1e-6 * self.0.value_at_quantile(p / 100.0) as f64)
    }

    /// Forgets every latency (for windowed figures).
    pub fn clear(&mut self) {
        self.0.reset();
    }
}

/// What a camera thread sends.
enum CameraMessage {
    Frame { t_s: f64, payload: Payload, delivered: Instant, decode_s: f64, detect_s: f64 },
    End(CameraEnd),
}

/// A camera's contribution to a frame set: its blob table (CPU backend,
/// detected in the camera's thread) or its frame (GPU backend, detected in
/// one batch per set).
enum Payload {
    Table(BlobTable),
    Frame(DecodedFrame),
}

/// A progress report after each frame set.
#[derive(Debug, Clone, Copy)]
pub struct Progress<'a> {
    /// Frame sets done.
    pub frame_sets: u64,
    /// Stream time of the last set, seconds.
    pub t_s: f64,
    /// Per camera so far: frames, drops (live sources), missed sets.
    pub cameras: &'a [CameraStats],
    /// Decode-to-pose latency of this set, seconds.
    pub latency_s: Option<f64>,
}

/// Whether a camera's `video` streams live: a URL or a device
/// ([`is_live_source`]), or a path that is no regular file (a FIFO, a
/// socket, a character device). Such a source delivers when its writer
/// does, may block forever in its open, and cannot be read in lock-step
/// with files: it connects in its own thread, is stamped on arrival and
/// is connected again when it ends.
pub fn streams_live(video: &str) -> bool {
    is_live_source(video) || is_special_file(video)
}

#[cfg(unix)]
fn is_special_file(path: &str) -> bool {
    use std::os::unix::fs::FileTypeExt;
    // metadata() does not open the file, so a FIFO without a writer
    // answers at once.
    std::fs::metadata(path).is_ok_and(|m| {
        let kind = m.file_type();
        kind.is_fifo() || kind.is_socket() || kind.is_char_device() || kind.is_block_device()
    })
}

#[cfg(not(unix))]
fn is_special_file(_path: &str) -> bool {
    false
}

/// How long a stopped run waits for its camera threads before leaving
/// behind one that is stuck in an open or read that FFmpeg cannot break
/// off (a FIFO with no writer blocks in the kernel's open).
const CAMERA_STOP_GRACE: Duration = Duration::from_millis(500);

/// How often a run with every camera stalled looks for a stop.
const STOP_POLL: Duration = Duration::from_millis(50);

/// Runs `pipeline` over `sources` (rig order: name, video) into `sink`.
pub fn run(
    pipeline: &mut Pipeline,
    sources: &[(String, String)],
    sink: &mut PoseWriter,
    options: &RunOptions,
    stop: Arc<AtomicBool>,
    mut progress: impl FnMut(Progress<'_>),
) -> Result<RunStats, RunError> {
    let started = Instant::now();
    // A stop also breaks off blocking network reads and connects.
    let source_options = SourceOptions { interrupt: Some(stop.clone()), ..options.source.clone() };
    let colours = Arc::new(pipeline.colours().clone());
    let (context, reason) = resolve_backend(options.backend)?;
    tracing::info!("detection backend: {reason}");
    let mut gpu = match context {
        Some(context) => Some(GpuDetector::new(context, &colours)?),
        None => None,
    };
    let mut stats = RunStats {
        cameras: sources
            .iter()
            .map(|(name, _)| CameraStats { name: name.clone(), ..Default::default() })
            .collect(),
        ..Default::default()
    };
    let mut receivers = Vec::new();
    let mut handles = Vec::new();
    let mut first_error = None;
    let live_sources: Vec<bool> = sources.iter().map(|(_, video)| streams_live(video)).collect();
    // Files are opened first, so that paced (realtime) cameras share one
    // clock origin and frames of one timestamp are released together. A
    // live source (URL, device) connects in its own thread, so that one
    // that is slow to answer or not up yet holds up nobody.
    let opened: Vec<Option<Option<VideoSource>>> = sources
        .iter()
        .enumerate()
        .map(|(camera, (name, video))| {
            if live_sources[camera] {
                return Some(None);
            }
            match VideoSource::open(name, video, &source_options) {
                Ok(source) => Some(Some(source)),
                Err(e) => {
                    tracing::error!("{e}");
                    stats.cameras[camera].end = CameraEnd::Failed(e.to_string());
                    first_error.get_or_insert(e);
                    None
                }
            }
        })
        .collect();
    // The frame period: a file's declared rate, else the first live
    // camera's once it has connected (30 fps until then).
    let file_fps = opened.iter().flatten().flatten().find_map(VideoSource::declared_fps);
    let mut period_s = 1.0 / file_fps.unwrap_or(30.0);
    let mut period_known = file_fps.is_some();
    let live_fps: Vec<Arc<AtomicU64>> = (0..sources.len()).map(|_| Arc::default()).collect();
    // A live camera's queue holds a stall bound's worth of frames (at 30
    // fps or the files' rate, at most MAX_LIVE_QUEUE_DEPTH), so that
    // waiting for a stalled neighbour drops nothing; it drops only when
    // tracking falls behind for longer, which bounds latency to about the
    // stall bound.
    let live_queue_depth =
        ((options.stall_timeout.as_secs_f64() / period_s.min(1.0 / 30.0)).ceil() as usize + 1)
            .clamp(options.queue_depth, MAX_LIVE_QUEUE_DEPTH.max(options.queue_depth));
    let pace_origin = Instant::now();
    let written = Arc::new(WrittenUpTo::default());
    let paced_cameras = if options.realtime {
        opened.iter().zip(&live_sources).filter(|(s, &live)| s.is_some() && !live).count()
    } else {
        0
    };
    let pace_start = Arc::new(PaceStart::new(paced_cameras));
    // Live drops, counted by the camera threads, read for progress reports.
    let drop_counters: Vec<Arc<AtomicU64>> = (0..sources.len()).map(|_| Arc::default()).collect();
    for (camera, source) in opened.into_iter().enumerate() {
        let Some(source) = source else {
            receivers.push(None);
            continue;
        };
        let (name, video) = &sources[camera];
        let live = live_sources[camera];
        let depth = if live { live_queue_depth } else { options.queue_depth };
        let (sender, receiver) = bounded(depth.max(1));
        let reopen = Reconnect {
            camera_name: name.clone(),
            source_name: video.clone(),
            options: source_options.clone(),
        };
        let (reconnect, replay) = match (live, options.loop_files) {
            (true, _) => (Some(reopen), None),
            (false, true) => (None, Some(reopen)),
            (false, false) => (None, None),
        };
        let thread_stop = stop.clone();
        let colours = colours.clone();
        let oldest = receiver.clone();
        let pacing = (options.realtime && !live)
            .then(|| Pacing { start: pace_start.clone(), written: written.clone() });
        let expected_size = pipeline.image_size(camera);
        let detect_here = gpu.is_none();
        let dropped = drop_counters[camera].clone();
        let fps_slot = live_fps[camera].clone();
        let handle = std::thread::Builder::new()
            .name(format!("camera-{}", sources[camera].0))
            .spawn(move || {
                let detect = detect_here.then_some(&*colours);
                let setup = CameraSetup {
                    camera,
                    detect,
                    expected_size,
                    live,
                    pacing,
                    reconnect,
                    replay,
                    clock_origin: pace_origin,
                    fps_slot,
                };
                camera_thread(setup, source, sender, oldest, &dropped, &thread_stop)
            })
            .expect("spawning a camera thread");
        handles.push((camera, handle));
        receivers.push(Some(receiver));
    }
    if receivers.iter().all(Option::is_none) {
        return Err(RunError::NoCamera(first_error.expect("at least one camera failed")));
    }
    pipeline.set_frame_period(period_s);

    let cameras = sources.len();
    let mut heads: Vec<Option<(f64, Payload, Instant)>> = (0..cameras).map(|_| None).collect();
    let mut stalled = vec![false; cameras];
    let mut writer = SetWriter {
        sink,
        drop_counters: &drop_counters,
        written: &written,
        newest_track: None,
        progress: &mut progress,
    };
    // GPU sets in flight: files keep the device busy while the next set is
    // assembled; live and paced runs collect each set at once (latency).
    let gpu_depth = if options.realtime || live_sources.contains(&true) {
        1
    } else {
        options.gpu_sets_in_flight.clamp(1, crate::detect::gpu::MAX_IN_FLIGHT)
    };
    let mut in_flight: VecDeque<GpuSet> = VecDeque::new();
    let mut last_t_s: Option<f64> = None;
    let mut sets_assembled = 0u64;
    // When the stop came: cameras have CAMERA_STOP_GRACE from then to end.
    let mut stopping: Option<Instant> = None;
    let result = loop {
        if options.max_frame_sets.is_some_and(|max| sets_assembled >= max) {
            stop.store(true, Ordering::Relaxed);
            break Ok(());
        }
        if stop.load(Ordering::Relaxed)
            && stopping.get_or_insert_with(Instant::now).elapsed() >= CAMERA_STOP_GRACE
        {
            // A camera with nothing queued that has not ended by now is
            // stuck where FFmpeg cannot break off: the run ends without it.
            for receiver in &mut receivers {
                if receiver.as_ref().is_some_and(Receiver::is_empty) {
                    *receiver = None;
                }
            }
        }
        // Fill every live camera's head, waiting a bounded time for each.
        for camera in 0..cameras {
            if heads[camera].is_some() {
                continue;
            }
            let Some(receiver) = &receivers[camera] else { continue };
            let message = if stalled[camera] {
                receiver.try_recv().map_err(|e| match e {
                    crossbeam_channel::TryRecvError::Empty => RecvTimeoutError::Timeout,
                    crossbeam_channel::TryRecvError::Disconnected => RecvTimeoutError::Disconnected,
                })
            } else {
                receiver.recv_timeout(options.stall_timeout)
            };
            match message {
                Ok(CameraMessage::Frame { t_s, payload, delivered, decode_s, detect_s }) => {
                    let camera_stats = &mut stats.cameras[camera];
                    camera_stats.frames += 1;
                    camera_stats.decode_s += decode_s;
                    camera_stats.detect_s += detect_s;
                    stalled[camera] = false;
                    heads[camera] = Some((t_s, payload, delivered));
                }
                Ok(CameraMessage::End(end)) => {
                    if let Some(e) = end.error() {
                        tracing::error!("camera {:?} ended: {e}", sources[camera].0);
                    }
                    stats.cameras[camera].end = end;
                    receivers[camera] = None;
                }
                Err(RecvTimeoutError::Timeout) => {
                    if !stalled[camera] && !stop.load(Ordering::Relaxed) {
                        tracing::warn!(
                            "camera {:?} stalled: frame sets go on without it",
                            sources[camera].0
                        );
                    }
                    stalled[camera] = true;
                }
                Err(RecvTimeoutError::Disconnected) => receivers[camera] = None,
            }
        }
        if !period_known {
            let fps = live_fps
                .iter()
                .map(|f| f64::from_bits(f.load(Ordering::Relaxed)))
                .find(|&f| f > 0.0);
            if let Some(fps) = fps {
                period_s = 1.0 / fps;
                period_known = true;
                pipeline.set_frame_period(period_s);
            }
        }
        let Some(t_min) = heads.iter().flatten().map(|(t, ..)| *t).min_by(f64::total_cmp) else {
            if receivers.iter().all(Option::is_none) {
                break Ok(());
            }
            // Nothing in hand, every live camera stalled: sleep until one
            // has something instead of spinning, waking now and then to
            // see a stop.
            let mut select = crossbeam_channel::Select::new();
            for receiver in receivers.iter().flatten() {
                select.recv(receiver);
            }
            let _ = select.ready_timeout(options.stall_timeout.min(STOP_POLL));
            continue;
        };
        if last_t_s.is_some_and(|last| t_min <= last) {
            // A set older than the last one tracked (a live camera that
            // reconnected late): tracking never goes back in time.
            for head in heads.iter_mut().filter(|h| h.as_ref().is_some_and(|(t, ..)| *t <= t_min)) {
                *head = None;
                stats.out_of_order += 1;
            }
            continue;
        }
        last_t_s = Some(t_min);
        sets_assembled += 1;
        let mut tables = vec![None; cameras];
        let mut frames = Vec::new();
        let mut oldest_delivery: Option<Instant> = None;
        for camera in 0..cameras {
            if heads[camera].as_ref().is_some_and(|(t, ..)| *t < t_min + 0.5 * period_s) {
                let (_, payload, delivered) = heads[camera].take().expect("checked above");
                oldest_delivery = Some(oldest_delivery.map_or(delivered, |o| o.min(delivered)));
                match payload {
                    Payload::Table(table) => tables[camera] = Some(table),
                    Payload::Frame(frame) => frames.push((camera, frame)),
                }
            } else if receivers[camera].is_some() || heads[camera].is_some() {
                stats.cameras[camera].missed_sets += 1;
            }
        }
        let Some(gpu) = gpu.as_mut() else {
            if let Err(e) = writer.write(pipeline, &mut stats, t_min, tables, oldest_delivery) {
                break Err(e);
            }
            continue;
        };
        let submitted = Instant::now();
        let gpu_span = tracing::info_span!("gpu_submit", cameras = frames.len()).entered();
        let views: Vec<_> = frames.iter().map(|(_, f)| f.as_yuv()).collect();
        let ticket = match gpu.submit(&views) {
            Ok(ticket) => ticket,
            Err(e) => break Err(RunError::from(e)),
        };
        drop((views, gpu_span));
        let per_camera_s = submitted.elapsed().as_secs_f64() / frames.len().max(1) as f64;
        for (camera, _) in &frames {
            stats.cameras[*camera].detect_s += per_camera_s;
        }
        // The planes are on the device now: the decoder's frames can go.
        let grids = frames.iter().map(|(camera, f)| (*camera, f.as_yuv().cell_grid())).collect();
        in_flight.push_back(GpuSet { ticket, t_s: t_min, grids, oldest_delivery });
        if let Err(e) =
            writer.collect_gpu_sets(gpu, pipeline, &mut stats, &mut in_flight, gpu_depth)
        {
            break Err(e);
        }
    };
    // Sets still on the GPU are tracked and written before the end.
    let result = match (result, gpu.as_mut()) {
        (Ok(()), Some(gpu)) => {
            writer.collect_gpu_sets(gpu, pipeline, &mut stats, &mut in_flight, 1)
        }
        (result, _) => result,
    };
    stats.stopped = stop.load(Ordering::Relaxed);
    stop.store(true, Ordering::Relaxed);
    // Unblock camera threads waiting on a full queue, then join them.
    drop(receivers);
    let grace_ends = stopping.unwrap_or_else(Instant::now) + CAMERA_STOP_GRACE;
    for (camera, handle) in handles {
        while !handle.is_finished() && Instant::now() < grace_ends {
            std::thread::sleep(Duration::from_millis(5));
        }
        if handle.is_finished() {
            let _ = handle.join();
        } else {
            tracing::warn!(
                "camera {:?} did not stop (blocked opening or reading {}): left behind",
                sources[camera].0,
                redact_credentials(&sources[camera].1)
            );
        }
    }
    for (camera, counter) in drop_counters.iter().enumerate() {
        stats.cameras[camera].dropped = counter.load(Ordering::Relaxed);
    }
    stats.wall_s = started.elapsed().as_secs_f64();
    result.map(|()| stats)
}

/// How paced (`realtime`) files are released.
struct Pacing {
    /// Frames are released at the common start + t.
    start: Arc<PaceStart>,
    /// How far the writer has come.
    written: Arc<WrittenUpTo>,
}

/// The start of paced files' clock: once every paced camera has decoded
/// its first frame. (Started before, many cameras opening their decoders
/// and decoding their first frames at once began 0.1 to 0.2 s behind, and
/// those first sets were the run's worst: measured, 20 cameras.)
struct PaceStart {
    cameras: Barrier,
    at: OnceLock<Instant>,
}

impl PaceStart {
    fn new(cameras: usize) -> Self {
        Self { cameras: Barrier::new(cameras.max(1)), at: OnceLock::new() }
    }
}

/// One paced camera's part in the common start: it arrives with its first
/// frame, or when it ends before one, so that the others never wait on it.
struct PaceArrival<'a> {
    start: &'a PaceStart,
    origin: Option<Instant>,
}

impl PaceArrival<'_> {
    /// The clock's start, waiting for every paced camera the first time.
    fn origin(&mut self) -> Instant {
        let start = self.start;
        *self.origin.get_or_insert_with(|| {
            start.cameras.wait();
            *start.at.get_or_init(Instant::now)
        })
    }
}

impl Drop for PaceArrival<'_> {
    fn drop(&mut self) {
        self.origin();
    }
}

/// The stream time of the last frame set written, for paced cameras to
/// wait on.
struct WrittenUpTo {
    t_s: Mutex<f64>,
    changed: Condvar,
}

impl Default for WrittenUpTo {
    fn default() -> Self {
        Self { t_s: Mutex::new(f64::NEG_INFINITY), changed: Condvar::new() }
    }
}

impl WrittenUpTo {
    fn advance(&self, t_s: f64) {
        let mut written = self.t_s.lock().unwrap_or_else(|e| e.into_inner());
        *written = written.max(t_s);
        self.changed.notify_all();
    }

    /// Waits until a set at `t_s` or later is written, or `until`.
    fn wait_for(&self, t_s: f64, until: Instant) {
        let mut written = self.t_s.lock().unwrap_or_else(|e| e.into_inner());
        while *written < t_s {
            let Some(left) = until.checked_duration_since(Instant::now()) else { return };
            written = match self.changed.wait_timeout(written, left) {
                Ok((guard, _)) => guard,
                Err(poisoned) => poisoned.into_inner().0,
            };
        }
    }
}

/// The most frames a live camera's queue holds (each may be a decoded
/// frame on the GPU backend): about 2 s at 30 fps.
const MAX_LIVE_QUEUE_DEPTH: usize = 64;

/// A frame set whose blob tables the GPU is detecting.
struct GpuSet {
    ticket: Ticket,
    t_s: f64,
    /// The cameras on the GPU, by index, with their frames' cell grids.
    grids: Vec<(usize, (u32, u32))>,
    oldest_delivery: Option<Instant>,
}

/// The runner's last stage: tracks a frame set and writes its lines.
struct SetWriter<'a, P: FnMut(Progress<'_>)> {
    sink: &'a mut PoseWriter,
    drop_counters: &'a [Arc<AtomicU64>],
    written: &'a WrittenUpTo,
    newest_track: Option<u64>,
    progress: &'a mut P,
}

impl<P: FnMut(Progress<'_>)> SetWriter<'_, P> {
    /// Tracks one frame set and writes its lines, flushed.
    fn write(
        &mut self,
        pipeline: &mut Pipeline,
        stats: &mut RunStats,
        t_s: f64,
        tables: Vec<Option<BlobTable>>,
        oldest_delivery: Option<Instant>,
    ) -> Result<(), RunError> {
        let tracking_started = Instant::now();
        let track_span = tracing::info_span!("track", frame_set = stats.frame_sets).entered();
        let lines = pipeline.process_tables(t_s, tables)?;
        drop(track_span);
        stats.track_s += tracking_started.elapsed().as_secs_f64();
        let write_span = tracing::info_span!("write", lines = lines.len()).entered();
        self.sink.write_frame_set(&lines)?;
        self.written.advance(t_s);
        drop(write_span);
        let latency = oldest_delivery.map(|d| d.elapsed());
        if let Some(latency) = latency {
            stats.latency.record(latency);
        }
        let latency_s = latency.map(|l| l.as_secs_f64());
        // Track numbers rise and are never reused, and lines come in
        // ascending number: a number above the newest seen is a new track.
        // (Counted, not remembered: memory stays flat however many tracks.)
        for line in &lines {
            if self.newest_track.is_none_or(|newest| line.track > newest) {
                self.newest_track = Some(line.track);
                stats.tracks += 1;
            }
        }
        stats.pose_lines += lines.len() as u64;
        stats.frame_sets += 1;
        for (camera, counter) in self.drop_counters.iter().enumerate() {
            stats.cameras[camera].dropped = counter.load(Ordering::Relaxed);
        }
        (self.progress)(Progress {
            frame_sets: stats.frame_sets,
            t_s,
            cameras: &stats.cameras,
            latency_s,
        });
        Ok(())
    }

    /// Tracks and writes the GPU's finished sets in order: waits for the
    /// oldest while `depth` or more are in flight, and takes the others
    /// only if they are done.
    fn collect_gpu_sets(
        &mut self,
        gpu: &mut GpuDetector,
        pipeline: &mut Pipeline,
        stats: &mut RunStats,
        in_flight: &mut VecDeque<GpuSet>,
        depth: usize,
    ) -> Result<(), RunError> {
        while let Some(set) = in_flight.pop_front() {
            let waited = Instant::now();
            let blobs = if in_flight.len() + 1 >= depth {
                let _span = tracing::info_span!("gpu_collect", cameras = set.grids.len()).entered();
                gpu.collect(set.ticket)?
            } else {
                match gpu.try_collect(&set.ticket)? {
                    Some(blobs) => blobs,
                    None => {
                        in_flight.push_front(set);
                        return Ok(());
                    }
                }
            };
            let per_camera_s = waited.elapsed().as_secs_f64() / set.grids.len().max(1) as f64;
            let mut tables = vec![None; pipeline.camera_names().len()];
            for ((camera, grid), blobs) in set.grids.iter().zip(&blobs) {
                tables[*camera] = Some(to_blob_table(*camera, *grid, blobs));
                stats.cameras[*camera].detect_s += per_camera_s;
            }
            self.write(pipeline, stats, set.t_s, tables, set.oldest_delivery)?;
        }
        Ok(())
    }
}

/// How a camera thread works.
struct CameraSetup<'a> {
    camera: usize,
    /// Detect in this thread with this table (CPU backend), or hand frames on.
    detect: Option<&'a ColourTable>,
    /// The size its calibration is for; a frame of another size ends the camera.
    expected_size: Option<(u32, u32)>,
    live: bool,
    /// Release frames at origin + t (realtime file playback).
    pacing: Option<Pacing>,
    /// For live sources: how to connect again after a failure or an end.
    reconnect: Option<Reconnect>,
    /// For files played in a loop: how to open them again at their end.
    replay: Option<Reconnect>,
    /// The run's clock origin: live frames are stamped on this clock
    /// ([`LiveClock`]).
    clock_origin: Instant,
    /// Where a live camera posts its declared frame rate (f64 bits) on
    /// connecting.
    fps_slot: Arc<AtomicU64>,
}

/// What a live camera needs to connect again.
struct Reconnect {
    camera_name: String,
    source_name: String,
    options: SourceOptions,
}

/// Stamps a live source's frames on the run's clock, so that time runs on
/// across reconnections and between cameras whose streams began at
/// different times: t = offset + PTS, where the offset is the smallest
/// (arrival - PTS) seen since the connection, allowed to creep up by
/// [`LiveClock::DRIFT`] so that a camera clock slower than ours is
/// followed. Stamps are never after their frame's arrival and never go
/// back.
///
/// The frames that arrive in a burst right after connecting (buffered
/// while FFmpeg probed the stream) are stale and would be stamped
/// together: they are refused (`None`, counted as dropped by the caller)
/// until one arrives at least half a frame period after the one before,
/// or [`LiveClock::CATCH_UP_S`] of stream time has gone by (a stream
/// that is read faster than real time, such as a recording behind a URL).
/// A frame more than [`LiveClock::REANCHOR_S`] later than the offset
/// predicts (the camera's PTS jumped back) re-anchors the offset.
#[derive(Debug)]
struct LiveClock {
    period_s: f64,
    /// (offset, arrival it was last updated at), seconds of the run clock.
    offset: Option<(f64, f64)>,
    /// Until caught up: the arrival of the last frame and the first PTS.
    catching_up: Option<(Option<f64>, Option<f64>)>,
}

impl LiveClock {
    /// How fast the offset may rise: 1 ms per second (1000 ppm).
    const DRIFT: f64 = 1e-3;
    /// Stream time after which frames are taken even if still in a burst.
    const CATCH_UP_S: f64 = 1.0;
    /// Lateness beyond which the offset is taken afresh, seconds.
    const REANCHOR_S: f64 = 1.0;

    /// A clock for a fresh connection to a stream of `period_s` frames.
    fn new(period_s: f64) -> Self {
        Self { period_s, offset: None, catching_up: Some((None, None)) }
    }

    /// The run-clock time of a frame with stream time `pts_s` that arrived
    /// at `arrival_s`; `None` for a stale frame of the connection's burst.
    fn stamp(&mut self, arrival_s: f64, pts_s: f64) -> Option<f64> {
        if let Some((last_arrival, first_pts)) = &mut self.catching_up {
            let first_pts = *first_pts.get_or_insert(pts_s);
            let gap = last_arrival.replace(arrival_s).map(|last| arrival_s - last);
            let caught_up = gap.is_some_and(|gap| gap >= 0.5 * self.period_s)
                || pts_s - first_pts >= Self::CATCH_UP_S;
            if !caught_up {
                return None;
            }
            self.catching_up = None;
        }
        let candidate = arrival_s - pts_s;
        let offset = match self.offset {
            Some((offset, then)) => {
                let crept = offset + Self::DRIFT * (arrival_s - then);
                if candidate > crept + Self::REANCHOR_S {
                    candidate
                } else {
                    crept.min(candidate)
                }
            }
            None => candidate,
        };
        self.offset = Some((offset, arrival_s));
        Some(offset + pts_s)
    }
}

/// First and longest wait between connection attempts of a live source.
const RECONNECT_BACKOFF: (Duration, Duration) =
    (Duration::from_millis(250), Duration::from_secs(8));

/// Connects `reconnect`'s source after `wait`, then waiting
/// RECONNECT_BACKOFF between tries (doubling), until it opens or a stop;
/// `None` on a stop. The first failure is a warning, later ones debug.
fn connect(reconnect: &Reconnect, mut wait: Duration, stop: &AtomicBool) -> Option<VideoSource> {
    let mut tries = 0;
    loop {
        let started = Instant::now();
        while started.elapsed() < wait {
            if stop.load(Ordering::Relaxed) {
                return None;
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        match VideoSource::open(&reconnect.camera_name, &reconnect.source_name, &reconnect.options)
        {
            Ok(source) => {
                tracing::info!(
                    "camera {:?}: connected to {}",
                    reconnect.camera_name,
                    redact_credentials(&reconnect.source_name)
                );
                return Some(source);
            }
            Err(_) if stop.load(Ordering::Relaxed) => return None,
            Err(e) => {
                let next = (wait * 2).clamp(RECONNECT_BACKOFF.0, RECONNECT_BACKOFF.1);
                if tries == 0 {
                    tracing::warn!("{e}; retrying, next try in {next:?}");
                } else {
                    tracing::debug!("{e}; next try in {next:?}");
                }
                wait = next;
            }
        }
        tries += 1;
    }
}

/// Decodes and detects one camera until its stream ends or a stop,
/// counting live frames dropped under overload in `dropped`.
fn camera_thread(
    setup: CameraSetup<'_>,
    source: Option<VideoSource>,
    sender: Sender<CameraMessage>,
    oldest: Receiver<CameraMessage>,
    dropped: &AtomicU64,
    stop: &AtomicBool,
) {
    let CameraSetup {
        camera,
        detect: detect_with,
        expected_size,
        live,
        pacing,
        reconnect,
        replay,
        clock_origin,
        fps_slot,
    } = setup;
    // Posts the declared frame rate and gives the connection its clock.
    let connected = |source: &VideoSource| {
        let fps = source.declared_fps();
        if let Some(fps) = fps {
            fps_slot.store(fps.to_bits(), Ordering::Relaxed);
        }
        LiveClock::new(1.0 / fps.unwrap_or(30.0))
    };
    let mut source = match (source, &reconnect) {
        (Some(source), _) => source,
        (None, Some(reconnect)) => match connect(reconnect, Duration::ZERO, stop) {
            Some(source) => source,
            None => return,
        },
        (None, None) => return,
    };
    let mut pace_arrival = pacing.as_ref().map(|p| PaceArrival { start: &p.start, origin: None });
    let mut live_clock = connected(&source);
    let frame_period_s = 1.0 / source.declared_fps().unwrap_or(30.0);
    let mut detector = CameraDetector::new(camera);
    let mut first_size = None;
    // Files in a loop: the offset of this pass's times, the last time sent.
    let mut replay_offset_s = 0.0;
    let mut last_file_t_s: Option<f64> = None;
    let end = loop {
        if stop.load(Ordering::Relaxed) {
            break CameraEnd::Stopped;
        }
        let decode_started = Instant::now();
        let decode_span = tracing::info_span!("decode", camera).entered();
        let next = source.next_frame();
        drop(decode_span);
        let frame = match (next, &reconnect) {
            (Ok(Some(frame)), _) => frame,
            // A live source that ends or breaks is connected again.
            (ended_or_failed, Some(reconnect)) => {
                if stop.load(Ordering::Relaxed) {
                    break CameraEnd::Stopped;
                }
                let why = match ended_or_failed {
                    Err(e) => e.to_string(),
                    _ => format!("{} ended", redact_credentials(&reconnect.source_name)),
                };
                tracing::warn!("camera {:?}: {why}; reconnecting", reconnect.camera_name);
                match connect(reconnect, RECONNECT_BACKOFF.0, stop) {
                    Some(again) => {
                        source = again;
                        live_clock = connected(&source);
                        continue;
                    }
                    None => break CameraEnd::Stopped,
                }
            }
            (Ok(None), None) => match &replay {
                // In a loop: the file starts over, its times running on.
                Some(replay) => match VideoSource::open(
                    &replay.camera_name,
                    &replay.source_name,
                    &replay.options,
                ) {
                    Ok(again) => {
                        replay_offset_s = last_file_t_s.map_or(0.0, |t| t + frame_period_s);
                        source = again;
                        continue;
                    }
                    Err(e) => break CameraEnd::Failed(e.to_string()),
                },
                None => break CameraEnd::EndOfStream,
            },
            (Err(e), None) => break CameraEnd::Failed(e.to_string()),
        };
        let size = frame.size();
        let (expected, said_by) = match expected_size {
            Some(expected) => (expected, "its camera_info says"),
            // Without camera_info the first frame fixes the size.
            None => (*first_size.get_or_insert(size), "its first frame was"),
        };
        if size != expected {
            break CameraEnd::Failed(format!(
                "frame {} is {}x{}, {said_by} {}x{}: resolution changed, the calibration does not apply",
                frame.index, size.0, size.1, expected.0, expected.1
            ));
        }
        let file_t_s = frame.t_s + replay_offset_s;
        if let Some(arrival) = &mut pace_arrival {
            let origin = arrival.origin();
            let due = Duration::from_secs_f64(file_t_s.max(0.0));
            if let Some(wait) = due.checked_sub(origin.elapsed()) {
                std::thread::sleep(wait);
            }
        }
        let delivered = Instant::now();
        let decode_s = (delivered - decode_started).as_secs_f64();
        let t_s = if live {
            match live_clock.stamp((delivered - clock_origin).as_secs_f64(), frame.t_s) {
                Some(t_s) => t_s,
                None => {
                    // Stale: buffered before the stream caught up.
                    dropped.fetch_add(1, Ordering::Relaxed);
                    continue;
                }
            }
        } else {
            *last_file_t_s.insert(file_t_s)
        };
        let detect_span = tracing::info_span!("detect", camera, frame = frame.index).entered();
        let payload = match detect_with {
            Some(colours) => match detector.detect(colours, &frame.as_yuv()) {
                Ok(table) => Payload::Table(table),
                Err(e) => break CameraEnd::Failed(format!("frame {}: {e}", frame.index)),
            },
            None => match frame.as_yuv().validate() {
                Ok(()) => Payload::Frame(frame),
                Err(e) => break CameraEnd::Failed(format!("frame {}: {e}", frame.index)),
            },
        };
        drop(detect_span);
        let detect_s = delivered.elapsed().as_secs_f64();
        let mut message = CameraMessage::Frame { t_s, payload, delivered, decode_s, detect_s };
        if live {
            // Overload: make room by dropping the oldest queued table.
            loop {
                match sender.try_send(message) {
                    Ok(()) => break,
                    Err(TrySendError::Full(back)) => {
                        if oldest.try_recv().is_ok() {
                            dropped.fetch_add(1, Ordering::Relaxed);
                        }
                        message = back;
                    }
                    Err(TrySendError::Disconnected(_)) => return,
                }
            }
        } else {
            // Files: backpressure, but wake up now and then to see a stop.
            loop {
                match sender.send_timeout(message, Duration::from_millis(100)) {
                    Ok(()) => break,
                    Err(crossbeam_channel::SendTimeoutError::Timeout(back)) => {
                        if stop.load(Ordering::Relaxed) {
                            return;
                        }
                        message = back;
                    }
                    Err(crossbeam_channel::SendTimeoutError::Disconnected(_)) => return,
                }
            }
            if let (Some(pacing), Some(arrival)) = (&pacing, &mut pace_arrival) {
                // Paced: the next frame is decoded once this frame's set is
                // written (at most half a frame period after it was due),
                // so that decoding does not take the cores from the
                // detection and tracking of the frames just due (measured:
                // p50 latency 15 -> 4 ms at 12 cameras, 24 -> 5 ms at 20).
                let half_period = Duration::from_secs_f64(0.5 * frame_period_s);
                let due = arrival.origin() + Duration::from_secs_f64(t_s.max(0.0));
                pacing.written.wait_for(t_s - 0.5 * frame_period_s, due + half_period);
            }
        }
    };
    let _ = sender.send_timeout(CameraMessage::End(end), Duration::from_millis(500));
}

#[cfg(test)]
mod tests {
    use super::{LatencyHistogram, LiveClock};

    #[test]
    fn latency_percentiles_hold_to_a_tenth_of_a_percent() {
        let mut histogram = LatencyHistogram::default();
        assert_eq!(histogram.percentile_s(50.0), None);
        // 1 to 100 000 us, each once, twice over.
        for round in 0..2 {
            for us in 1..=100_000u64 {
                histogram.record(std::time::Duration::from_micros(us));
            }
            assert_eq!(histogram.len(), 100_000 * (round + 1));
        }
        for (p, want_s) in [(50.0, 0.05), (99.0, 0.099), (100.0, 0.1)] {
            let got = histogram.percentile_s(p).unwrap();
            assert!((got - want_s).abs() <= 1e-3 * want_s, "p{p}: {got} vs {want_s}");
        }
        // Beyond an hour counts as an hour, not an error.
        histogram.record(std::time::Duration::from_secs(7200));
        assert!((histogram.percentile_s(100.0).unwrap() - 3600.0).abs() < 4.0);
        histogram.clear();
        assert!(histogram.is_empty());
    }

    #[test]
    fn live_stamps_skip_the_connection_burst_then_follow_capture_and_never_go_back() {
        let mut clock = LiveClock::new(0.1);
        // 10 frames at 10 fps buffered while probing arrive within 1 ms at
        // 2 s; then the stream runs steadily with 5 ms of delay.
        let burst: Vec<_> =
            (0..10).map(|k| clock.stamp(2.0 + 1e-4 * k as f64, 0.1 * k as f64)).collect();
        assert!(burst.iter().all(Option::is_none), "{burst:?}");
        let stamps: Vec<f64> = (10..40)
            .map(|k| clock.stamp(1.005 + 0.1 * k as f64, 0.1 * k as f64).unwrap())
            .collect();
        assert!(stamps.windows(2).all(|w| w[0] < w[1]), "{stamps:?}");
        // Caught up: stamps are the capture times on the run clock.
        for (k, t) in (10..).zip(&stamps) {
            assert!((t - (1.005 + 0.1 * k as f64)).abs() < 1e-9, "frame {k}: {t}");
        }
    }

    #[test]
    fn a_stream_read_faster_than_real_time_is_taken_after_a_second_of_it() {
        let mut clock = LiveClock::new(1.0 / 30.0);
        let stamps: Vec<_> =
            (0..90).map(|k| clock.stamp(0.5 + 1e-3 * k as f64, k as f64 / 30.0)).collect();
        assert!(stamps[..30].iter().all(Option::is_none));
        assert!(stamps[30..].iter().all(Option::is_some));
    }

    #[test]
    fn live_stamps_are_never_after_arrival_and_follow_a_slow_camera_clock() {
        let mut clock = LiveClock::new(1.0 / 30.0);
        // The camera's clock runs 500 ppm slow against ours, for an hour.
        let mut last = f64::NEG_INFINITY;
        for k in 0..108_000 {
            let arrival = 0.02 + k as f64 / 30.0;
            let pts = arrival * (1.0 - 500e-6);
            let Some(t) = clock.stamp(arrival, pts) else { continue };
            assert!(t <= arrival + 1e-9 && t > last, "frame {k}: {t} vs {arrival}");
            last = t;
        }
        // Followed within the drift allowance's frame step, not 1.8 s behind.
        assert!((107_999.0 / 30.0 + 0.02) - last < 0.01, "{last}");
    }

    #[test]
    fn a_camera_whose_pts_jumps_back_is_re_anchored_not_left_behind() {
        let mut clock = LiveClock::new(0.1);
        let mut stamps = Vec::new();
        for k in 0..100 {
            // At frame 50 the camera restarts its PTS from 0 (10 s back).
            let pts = if k < 50 { 5.0 + 0.1 * k as f64 } else { 0.1 * (k - 50) as f64 };
            let arrival = 1.0 + 0.1 * k as f64;
            stamps.extend(clock.stamp(arrival, pts).map(|t| (arrival, t)));
        }
        assert!(stamps.windows(2).all(|w| w[0].1 < w[1].1));
        let (arrival, t) = *stamps.last().unwrap();
        assert!(arrival - t < 0.01, "{t} at {arrival}: left behind");
    }
}
