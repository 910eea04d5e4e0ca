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
use std::sync::Arc;
use std::time::{Duration, Instant};

use crossbeam_channel::{bounded, Receiver, RecvTimeoutError};
use nadir_stitching::rig::{is_live_source, redact_credentials};
use nadir_tracking::BlobTable;

use crate::assemble::{AssembledSet, FrameSetAssembler};
use crate::detect::backend::CameraFrame;
use crate::detect::{ColourTable, CpuBackend};
use crate::engine::{Pipeline, TrackedSet};
use crate::error::Error;
use crate::ingest::{DecodedFrame, SourceOptions, VideoSource};
use crate::mosaic::draw::Trails;
use crate::mosaic::view::{MosaicJob, MosaicRecorder, MosaicSettings, MosaicStats};
use crate::sink::PoseWriter;
use crate::video::yuv::{ColourMatrix, ColourRange};

mod camera;

use camera::{
    camera_thread, CameraMessage, CameraSetup, PaceStart, Pacing, Payload, Reconnect, WrittenUpTo,
};

/// Settings of a run.
#[derive(Debug, Clone)]
pub struct RunOptions {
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
    /// The mosaic view (video, snapshots), if any.
    pub mosaic: Option<MosaicSettings>,
    /// Run only these cameras (rig indices; an edge node's share): the
    /// others are not opened, and sets never wait for them.
    pub only_cameras: Option<Vec<usize>>,
    /// The run's clock is UNIX time (edge nodes on several machines): live
    /// frames are stamped with it on arrival, paced files at their due
    /// time, other files from the run's start plus their PTS.
    pub wall_clock: bool,
}

impl Default for RunOptions {
    fn default() -> Self {
        Self {
            realtime: false,
            source: SourceOptions::default(),
            stall_timeout: Duration::from_millis(500),
            queue_depth: 4,
            max_frame_sets: None,
            gpu_sets_in_flight: 3,
            loop_files: false,
            mosaic: None,
            only_cameras: None,
            wall_clock: false,
        }
    }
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
    /// The tracker's measured scatter of strip tags in its frames, pixels
    /// (`None`: no strip of two or more tags seen).
    pub tag_scatter_px: Option<f64>,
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
    /// Lines not written because their `sigma` was above the tracker's
    /// `max_sigma_m` (their tracks went on).
    pub withheld_lines: u64,
    /// What the mosaic view wrote and dropped, when there was one.
    pub mosaic: Option<MosaicStats>,
}

impl RunStats {
    /// Empty stats of cameras `names`.
    fn for_cameras(names: &[String]) -> Self {
        let camera = |name: &String| CameraStats { name: name.clone(), ..Default::default() };
        Self { cameras: names.iter().map(camera).collect(), ..Default::default() }
    }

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
    progress: impl FnMut(Progress<'_>),
) -> Result<RunStats, Error> {
    let started = Instant::now();
    let names: Vec<String> = sources.iter().map(|(name, _)| name.clone()).collect();
    let mut stats = RunStats::for_cameras(&names);
    // A stop also breaks off blocking network reads and connects.
    let source_options = SourceOptions { interrupt: Some(stop.clone()), ..options.source.clone() };
    let live: Vec<bool> = sources.iter().map(|(_, video)| streams_live(video)).collect();
    let (mut opened, first_error) =
        open_files(sources, &live, &source_options, options, &mut stats);
    // The backend was opened (its adapter probe) while the files opened.
    let detect_in_cameras = pipeline.detects_singly()?;
    // Each file's declared rate; the nominal period is the fastest's (sets
    // follow the fastest camera, a slower one's frames join them).
    let camera_fps: Vec<Option<f64>> = opened
        .iter()
        .map(|o| o.as_ref().and_then(Option::as_ref).and_then(VideoSource::declared_fps))
        .collect();
    let file_fps = camera_fps.iter().flatten().copied().reduce(f64::max);
    // Files on the earliest one's origin: a file that starts later (its PTS
    // says so) keeps its offset instead of counting from 0 itself.
    let origin_s =
        opened.iter().flatten().flatten().filter_map(VideoSource::origin_s).reduce(f64::min);
    if let Some(origin_s) = origin_s {
        for source in opened.iter_mut().flatten().flatten() {
            source.set_origin_s(origin_s);
        }
    }
    let period_s = 1.0 / file_fps.unwrap_or(30.0);
    // Files at full speed: printed-tag hints by the data, not the threads'
    // schedule (a frame's are those of the set its camera's frame before
    // joined).
    if detect_in_cameras && !options.realtime && !live.contains(&true) {
        pipeline.lockstep_tag_hints(period_s, stop.clone());
    }
    let plan = CameraPlan {
        sources,
        live: &live,
        source_options: &source_options,
        options,
        detect_with: detect_in_cameras.then(|| Arc::new(pipeline.colours().clone())),
        tag_stages: std::cell::RefCell::new(
            (0..sources.len()).map(|_| detect_in_cameras.then(|| pipeline.tag_stage())).collect(),
        ),
        expected_sizes: (0..sources.len()).map(|c| pipeline.image_size(c)).collect(),
        queue_depth: live_queue_depth(options, period_s),
        stop: &stop,
        mosaic_period_s: options.mosaic.as_ref().map(|m| 1.0 / f64::from(m.fps.max(1))),
        time_offsets_s: (0..sources.len()).map(|c| pipeline.time_offset_s(c)).collect(),
        colour_overrides: (0..sources.len()).map(|c| pipeline.colour_override(c)).collect(),
    };
    let cameras = plan.spawn(opened);
    if cameras.receivers.iter().all(Option::is_none) {
        let first = first_error
            .unwrap_or_else(|| Error::Setup("none of the rig's cameras is to run here".into()));
        return Err(Error::NoCamera { first: Box::new(first) });
    }
    let timing = Timing {
        camera_fps,
        period_s,
        period_known: file_fps.is_some(),
        collect_at_once: options.realtime || live.contains(&true),
    };
    drive(pipeline, cameras, timing, sink, options, &stop, progress, stats, started)
}

/// Cameras whose blob tables come from elsewhere (a fuse node's edge
/// nodes): each [`RemoteFeed`] takes one camera's tables as they arrive,
/// and [`run_remote`] assembles, tracks and writes them as [`run`] does
/// for its own cameras (the same coordinator: stalls, drops, latency).
#[derive(Debug)]
pub struct RemoteCameras {
    names: Vec<String>,
    feeds: Vec<RemoteFeed>,
    receivers: Vec<Receiver<CameraMessage>>,
}

/// One remote camera's way in; clones feed the same camera.
#[derive(Clone)]
pub struct RemoteFeed {
    sender: crossbeam_channel::Sender<CameraMessage>,
    oldest: Receiver<CameraMessage>,
    dropped: Arc<AtomicU64>,
    fps_slot: Arc<AtomicU64>,
}

impl std::fmt::Debug for RemoteFeed {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RemoteFeed").field("queued", &self.sender.len()).finish()
    }
}

impl RemoteFeed {
    /// Takes a table (its `capture_t_s` the camera's capture time on the
    /// run's clock, else `t_s`), from a camera that declares
    /// `frame_rate_hz` (0: none). When tracking falls behind the oldest
    /// queued table is dropped and counted, as for a live camera.
    pub fn offer(&self, mut table: BlobTable, t_s: f64, frame_rate_hz: f64) {
        let t_s = table.capture_t_s.unwrap_or(t_s);
        table.capture_t_s = Some(t_s);
        if frame_rate_hz > 0.0 && self.fps_slot.load(Ordering::Relaxed) == 0 {
            self.fps_slot.store(frame_rate_hz.to_bits(), Ordering::Relaxed);
        }
        let message = CameraMessage::Frame {
            t_s,
            payload: Payload::Table(table, None),
            delivered: Instant::now(),
            decode_s: 0.0,
            detect_s: 0.0,
        };
        camera::send_dropping_oldest(&self.sender, &self.oldest, message, &self.dropped);
    }

    /// The camera's stream has ended (`EndOfStream`) or failed: the run
    /// goes on without it, and ends once every camera has.
    pub fn end(&self, end: CameraEnd) {
        // Never blocks the caller (a network callback): a full queue gives
        // up its oldest table for it.
        camera::send_dropping_oldest(
            &self.sender,
            &self.oldest,
            CameraMessage::End(end),
            &self.dropped,
        );
    }

    /// Tables dropped so far because tracking fell behind.
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }
}

impl RemoteCameras {
    /// Remote cameras `names` (rig order), each queueing up to `depth` tables.
    pub fn new(names: &[String], depth: usize) -> Self {
        let (feeds, receivers) = names
            .iter()
            .map(|_| {
                let (sender, receiver) = bounded(depth.max(1));
                let feed = RemoteFeed {
                    sender,
                    oldest: receiver.clone(),
                    dropped: Arc::default(),
                    fps_slot: Arc::default(),
                };
                (feed, receiver)
            })
            .unzip();
        Self { names: names.to_vec(), feeds, receivers }
    }

    /// Camera `camera`'s feed.
    pub fn feed(&self, camera: usize) -> RemoteFeed {
        self.feeds[camera].clone()
    }

    /// Waits until every camera has a table queued (or has ended), `limit`
    /// passes or `stop` is set; returns the cameras still silent. Frame
    /// sets assembled before a camera's first table would go on without it.
    pub fn wait_for_all(&self, limit: Duration, stop: &AtomicBool) -> Vec<String> {
        let until = Instant::now() + limit;
        loop {
            let silent: Vec<String> = self
                .receivers
                .iter()
                .zip(&self.names)
                .filter(|(receiver, _)| receiver.is_empty())
                .map(|(_, name)| name.clone())
                .collect();
            if silent.is_empty() || Instant::now() >= until || stop.load(Ordering::Relaxed) {
                return silent;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
    }
}

/// Runs `pipeline` over remote cameras' tables into `sink` (a fuse node):
/// as [`run`], with the tables arriving through `cameras`' feeds. It ends
/// on a stop, at `max_frame_sets`, or once every camera has ended.
pub fn run_remote(
    pipeline: &mut Pipeline,
    cameras: RemoteCameras,
    sink: &mut PoseWriter,
    options: &RunOptions,
    stop: Arc<AtomicBool>,
    progress: impl FnMut(Progress<'_>),
) -> Result<RunStats, Error> {
    if options.mosaic.is_some() {
        return Err(Error::Setup(
            "the mosaic view needs the cameras' frames: a node that receives only their \
             observations cannot draw it"
                .into(),
        ));
    }
    let started = Instant::now();
    let stats = RunStats::for_cameras(&cameras.names);
    let threads = CameraThreads {
        drop_counters: cameras.feeds.iter().map(|f| f.dropped.clone()).collect(),
        live_fps: cameras.feeds.iter().map(|f| f.fps_slot.clone()).collect(),
        receivers: cameras.receivers.into_iter().map(Some).collect(),
        handles: Vec::new(),
        written: Arc::new(WrittenUpTo::default()),
    };
    let timing = Timing {
        camera_fps: vec![None; cameras.names.len()],
        period_s: 1.0 / 30.0,
        period_known: false,
        collect_at_once: true,
    };
    drive(pipeline, threads, timing, sink, options, &stop, progress, stats, started)
}

/// What a run knows of its cameras' timing before it starts.
struct Timing {
    /// Per camera, its declared frame rate.
    camera_fps: Vec<Option<f64>>,
    /// The nominal frame period (the fastest camera's).
    period_s: f64,
    /// Whether that is known, or to be learnt from a live camera.
    period_known: bool,
    /// Whether each GPU set is collected at once (live, paced, remote).
    collect_at_once: bool,
}

/// The run's coordination once its cameras deliver: the mosaic view,
/// assembly, tracking and writing, then the cameras' end.
#[allow(clippy::too_many_arguments)]
fn drive(
    pipeline: &mut Pipeline,
    mut cameras: CameraThreads,
    timing: Timing,
    sink: &mut PoseWriter,
    options: &RunOptions,
    stop: &Arc<AtomicBool>,
    mut progress: impl FnMut(Progress<'_>),
    mut stats: RunStats,
    started: Instant,
) -> Result<RunStats, Error> {
    let names: Vec<String> = stats.cameras.iter().map(|c| c.name.clone()).collect();
    // The view starts (its table read or built, its encoder opened) while
    // the cameras decode their first frames; the cameras stop if it fails.
    let mut view = || -> Result<_, Error> {
        let Some(settings) = &options.mosaic else { return Ok((None, Vec::new())) };
        let cameras = pipeline.mosaic_cameras()?;
        let rig_order = cameras.iter().map(|(camera, _)| *camera).collect();
        let models = cameras.into_iter().map(|(_, model)| model).collect();
        // On the GPU backend the view may warp on its device too.
        let device = pipeline.backend()?.device();
        Ok((Some(MosaicRecorder::start(settings.clone(), models, device)?), rig_order))
    };
    let (recorder, view_cameras) = view().inspect_err(|_| stop.store(true, Ordering::SeqCst))?;
    pipeline.set_frame_period(timing.period_s);
    // GPU sets in flight: files keep the device busy while the next set is
    // assembled; live and paced runs collect each set at once (latency).
    let depth = if timing.collect_at_once { 1 } else { options.gpu_sets_in_flight.max(1) };
    pipeline.set_sets_in_flight(depth);
    let mut assembler = FrameSetAssembler::new(names.len(), timing.period_s);
    for (camera, fps) in timing.camera_fps.iter().enumerate() {
        if let Some(fps) = fps {
            assembler.set_camera_period(camera, 1.0 / fps);
            pipeline.set_camera_frame_period(camera, 1.0 / fps);
        }
    }
    let mut coordinator = Coordinator {
        assembler,
        stalled: vec![false; names.len()],
        period_known: timing.period_known,
        learned_fps: vec![false; names.len()],
        fastest_fps: None,
        writer: SetWriter {
            sink,
            drop_counters: cameras.drop_counters.clone(),
            written: cameras.written.clone(),
            newest_track: None,
            progress: &mut progress,
            deliveries: VecDeque::new(),
            view: recorder.map(|recorder| View {
                recorder,
                cameras: view_cameras,
                pending: VecDeque::new(),
                trails: Trails::default(),
            }),
        },
        cameras: &mut cameras,
        options,
        stop,
        stats: &mut stats,
        stopping: None,
        submitted: 0,
    };
    let result = coordinator.run(pipeline);
    let stopping = coordinator.stopping;
    let view = coordinator.writer.view.take();
    stats.stopped = stop.load(Ordering::Relaxed);
    stop.store(true, Ordering::Relaxed);
    cameras.join(stopping.unwrap_or_else(Instant::now) + CAMERA_STOP_GRACE);
    for (camera, counter) in cameras.drop_counters.iter().enumerate() {
        stats.cameras[camera].dropped = counter.load(Ordering::Relaxed);
    }
    if let Some(view) = view {
        match view.recorder.finish() {
            Ok(mosaic) => stats.mosaic = Some(mosaic),
            Err(e) if result.is_ok() => return Err(e),
            Err(e) => tracing::error!("mosaic view: {e}"),
        }
    }
    stats.wall_s = started.elapsed().as_secs_f64();
    result.map(|()| stats)
}

/// Opens every file source (live ones connect in their own threads):
/// `Some(Some(source))` opened, `Some(None)` live, `None` failed (its end
/// recorded in `stats`), with the first failure.
fn open_files(
    sources: &[(String, String)],
    live: &[bool],
    source_options: &SourceOptions,
    options: &RunOptions,
    stats: &mut RunStats,
) -> (Vec<Option<Option<VideoSource>>>, Option<Error>) {
    // Files are opened first, so that paced (realtime) cameras share one
    // clock origin and frames of one timestamp are released together. A
    // live source (URL, device) connects in its own thread, so that one
    // that is slow to answer or not up yet holds up nobody.
    let mut first_error = None;
    let opened = sources
        .iter()
        .enumerate()
        .map(|(camera, (name, video))| {
            if options.only_cameras.as_ref().is_some_and(|here| !here.contains(&camera)) {
                return None;
            }
            if live[camera] {
                return Some(None);
            }
            match VideoSource::open(name, video, source_options) {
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
    (opened, first_error)
}

/// A live camera's queue holds a stall bound's worth of frames (at 30 fps
/// or the files' rate, at most MAX_LIVE_QUEUE_DEPTH), so that waiting for
/// a stalled neighbour drops nothing; it drops only when tracking falls
/// behind for longer, which bounds latency to about the stall bound.
fn live_queue_depth(options: &RunOptions, period_s: f64) -> usize {
    ((options.stall_timeout.as_secs_f64() / period_s.min(1.0 / 30.0)).ceil() as usize + 1)
        .clamp(options.queue_depth, MAX_LIVE_QUEUE_DEPTH.max(options.queue_depth))
}

/// What every camera thread of a run shares.
struct CameraPlan<'a> {
    sources: &'a [(String, String)],
    live: &'a [bool],
    source_options: &'a SourceOptions,
    options: &'a RunOptions,
    /// Detect in the camera threads with this table (a backend that
    /// detects frames singly), or hand frames on.
    detect_with: Option<Arc<ColourTable>>,
    /// Per camera, its printed-tag stage where the camera thread detects.
    tag_stages: std::cell::RefCell<Vec<Option<crate::detect::backend::TagStage>>>,
    expected_sizes: Vec<Option<(u32, u32)>>,
    queue_depth: usize,
    stop: &'a Arc<AtomicBool>,
    mosaic_period_s: Option<f64>,
    /// Per camera, rig.md's `time_offset_s`.
    time_offsets_s: Vec<f64>,
    /// Per camera, the rig's `colour_matrix` and `colour_range`.
    colour_overrides: Vec<(Option<ColourMatrix>, Option<ColourRange>)>,
}

/// The camera threads of a run and what the coordinator reads of them.
struct CameraThreads {
    receivers: Vec<Option<Receiver<CameraMessage>>>,
    /// Each thread, with its camera named for the log if it is stuck.
    handles: Vec<(String, std::thread::JoinHandle<()>)>,
    /// Live drops, counted by the camera threads, read for progress.
    drop_counters: Vec<Arc<AtomicU64>>,
    /// Where live cameras post their declared frame rates on connecting.
    live_fps: Vec<Arc<AtomicU64>>,
    written: Arc<WrittenUpTo>,
}

impl CameraPlan<'_> {
    /// Starts a thread per opened (or live) camera.
    fn spawn(&self, opened: Vec<Option<Option<VideoSource>>>) -> CameraThreads {
        let count = self.sources.len();
        let mut threads = CameraThreads {
            receivers: Vec::new(),
            handles: Vec::new(),
            drop_counters: (0..count).map(|_| Arc::default()).collect(),
            live_fps: (0..count).map(|_| Arc::default()).collect(),
            written: Arc::new(WrittenUpTo::default()),
        };
        let paced_cameras = if self.options.realtime {
            opened.iter().zip(self.live).filter(|(s, &live)| s.is_some() && !live).count()
        } else {
            0
        };
        let pace_start = Arc::new(PaceStart::new(paced_cameras));
        let clock_origin = Instant::now();
        let wall_clock_origin_s = self.options.wall_clock.then(|| {
            let since_epoch = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH);
            since_epoch.unwrap_or_default().as_secs_f64()
        });
        for (camera, source) in opened.into_iter().enumerate() {
            let Some(source) = source else {
                threads.receivers.push(None);
                continue;
            };
            let live = self.live[camera];
            let depth = if live { self.queue_depth } else { self.options.queue_depth };
            let (sender, receiver) = bounded(depth.max(1));
            let (name, video) = &self.sources[camera];
            let reopen = Reconnect {
                camera_name: name.clone(),
                source_name: video.clone(),
                options: self.source_options.clone(),
            };
            let (reconnect, replay) = match (live, self.options.loop_files) {
                (true, _) => (Some(reopen), None),
                (false, true) => (None, Some(reopen)),
                (false, false) => (None, None),
            };
            let setup = CameraSetup {
                camera,
                name: name.clone(),
                colour_override: self.colour_overrides[camera],
                detect: self.detect_with.as_deref().map(|table| {
                    let tags = self.tag_stages.borrow_mut()[camera].take().unwrap_or_default();
                    CpuBackend::new(table.clone(), 1).with_tags(tags)
                }),
                expected_size: self.expected_sizes[camera],
                live,
                pacing: (self.options.realtime && !live).then(|| Pacing {
                    start: pace_start.clone(),
                    written: threads.written.clone(),
                }),
                reconnect,
                replay,
                clock_origin,
                fps_slot: threads.live_fps[camera].clone(),
                mosaic_period_s: self.mosaic_period_s,
                time_offset_s: self.time_offsets_s[camera],
                wall_clock_origin_s,
            };
            let (stop, oldest) = (self.stop.clone(), receiver.clone());
            let dropped = threads.drop_counters[camera].clone();
            let handle = std::thread::Builder::new()
                .name(format!("camera-{name}"))
                .spawn(move || camera_thread(setup, source, sender, oldest, &dropped, &stop))
                .expect("spawning a camera thread");
            let label =
                format!("{name:?} (blocked opening or reading {})", redact_credentials(video));
            threads.handles.push((label, handle));
            threads.receivers.push(Some(receiver));
        }
        threads
    }
}

impl CameraThreads {
    /// Unblocks camera threads waiting on a full queue and joins them until
    /// `grace_ends`; one still stuck then is left behind, logged.
    fn join(&mut self, grace_ends: Instant) {
        self.receivers.clear();
        for (label, handle) in self.handles.drain(..) {
            while !handle.is_finished() && Instant::now() < grace_ends {
                std::thread::sleep(Duration::from_millis(5));
            }
            if handle.is_finished() {
                let _ = handle.join();
            } else {
                tracing::warn!("camera {label} did not stop: left behind");
            }
        }
    }
}

/// A camera's frame waiting for its set: its payload and when its decoder
/// delivered it.
struct Arrival {
    payload: Payload,
    delivered: Instant,
}

/// The caller's thread of a run: takes the cameras' frames, assembles
/// frame sets, hands them to the pipeline and writes what it tracks.
struct Coordinator<'a, P: FnMut(Progress<'_>)> {
    assembler: FrameSetAssembler<Arrival>,
    stalled: Vec<bool>,
    period_known: bool,
    /// Per live or remote camera: whether its posted rate was taken.
    learned_fps: Vec<bool>,
    /// The fastest rate posted so far.
    fastest_fps: Option<f64>,
    writer: SetWriter<'a, P>,
    cameras: &'a mut CameraThreads,
    options: &'a RunOptions,
    stop: &'a AtomicBool,
    stats: &'a mut RunStats,
    /// When the stop came: cameras have CAMERA_STOP_GRACE from then to end.
    stopping: Option<Instant>,
    /// Frame sets handed to the pipeline: the next one's number.
    submitted: u64,
}

impl<P: FnMut(Progress<'_>)> Coordinator<'_, P> {
    fn run(&mut self, pipeline: &mut Pipeline) -> Result<(), Error> {
        let mut sets_assembled = 0u64;
        loop {
            if self.options.max_frame_sets.is_some_and(|max| sets_assembled >= max) {
                self.stop.store(true, Ordering::Relaxed);
                break;
            }
            self.leave_stuck_cameras();
            self.fill_heads();
            self.learn_live_period(pipeline);
            let cameras = &self.cameras.receivers;
            let stalled = &self.stalled;
            let waits_for = |c: usize| cameras[c].is_some() && !stalled[c];
            let Some(set) = self.assembler.next_set(waits_for) else {
                if self.cameras.receivers.iter().all(Option::is_none) {
                    break;
                }
                self.wait_for_any();
                continue;
            };
            sets_assembled += 1;
            self.stats.out_of_order = self.assembler.late();
            self.submit(pipeline, set)?;
            while let Some(tracked) = pipeline.next_tracked(false)? {
                self.writer.write(self.stats, tracked)?;
            }
        }
        // Sets still in flight are tracked and written before the end.
        while let Some(tracked) = pipeline.next_tracked(true)? {
            self.writer.write(self.stats, tracked)?;
        }
        self.stats.out_of_order = self.assembler.late();
        self.stats.withheld_lines = pipeline.withheld_lines();
        for (index, camera) in self.stats.cameras.iter_mut().enumerate() {
            camera.tag_scatter_px = pipeline.tag_scatter_px(index);
        }
        Ok(())
    }

    /// After a stop's grace, a camera with nothing queued that has not
    /// ended is stuck where FFmpeg cannot break off: the run ends without it.
    fn leave_stuck_cameras(&mut self) {
        let stopped = self.stop.load(Ordering::Relaxed);
        if stopped && self.cameras.handles.is_empty() {
            // Remote cameras never end by themselves, and their queues may
            // never empty under load: a stop ends them at once (what their
            // queues still hold is dropped).
            for receiver in &mut self.cameras.receivers {
                *receiver = None;
            }
            return;
        }
        if stopped && self.stopping.get_or_insert_with(Instant::now).elapsed() >= CAMERA_STOP_GRACE
        {
            for receiver in &mut self.cameras.receivers {
                if receiver.as_ref().is_some_and(Receiver::is_empty) {
                    *receiver = None;
                }
            }
        }
    }

    /// Takes a frame from every camera without one queued, waiting a
    /// bounded time for each (not at all for a stalled one).
    fn fill_heads(&mut self) {
        for camera in 0..self.cameras.receivers.len() {
            if self.assembler.has_frame(camera) {
                continue;
            }
            let Some(receiver) = &self.cameras.receivers[camera] else { continue };
            let message = if self.stalled[camera] {
                receiver.try_recv().map_err(|e| match e {
                    crossbeam_channel::TryRecvError::Empty => RecvTimeoutError::Timeout,
                    crossbeam_channel::TryRecvError::Disconnected => RecvTimeoutError::Disconnected,
                })
            } else {
                receiver.recv_timeout(self.options.stall_timeout)
            };
            let name = &self.stats.cameras[camera].name;
            match message {
                Ok(CameraMessage::Frame { t_s, payload, delivered, decode_s, detect_s }) => {
                    let camera_stats = &mut self.stats.cameras[camera];
                    camera_stats.frames += 1;
                    camera_stats.decode_s += decode_s;
                    camera_stats.detect_s += detect_s;
                    self.stalled[camera] = false;
                    self.assembler.offer(camera, t_s, Arrival { payload, delivered });
                }
                Ok(CameraMessage::End(end)) => {
                    if let Some(e) = end.error() {
                        tracing::error!("camera {name:?} ended: {e}");
                    }
                    self.stats.cameras[camera].end = end;
                    self.cameras.receivers[camera] = None;
                }
                Err(RecvTimeoutError::Timeout) => {
                    if !self.stalled[camera] && !self.stop.load(Ordering::Relaxed) {
                        tracing::warn!("camera {name:?} stalled: frame sets go on without it");
                    }
                    self.stalled[camera] = true;
                }
                Err(RecvTimeoutError::Disconnected) => self.cameras.receivers[camera] = None,
            }
        }
    }

    /// The frame periods of live and remote cameras, as each posts its
    /// declared rate: its own period, and the nominal one the fastest's
    /// (30 fps until one posts). Files' are known from the start.
    fn learn_live_period(&mut self, pipeline: &mut Pipeline) {
        if self.period_known {
            return;
        }
        for (camera, slot) in self.cameras.live_fps.iter().enumerate() {
            if self.learned_fps[camera] {
                continue;
            }
            let fps = f64::from_bits(slot.load(Ordering::Relaxed));
            if fps > 0.0 {
                self.learned_fps[camera] = true;
                self.assembler.set_camera_period(camera, 1.0 / fps);
                pipeline.set_camera_frame_period(camera, 1.0 / fps);
                if self.fastest_fps.is_none_or(|fastest| fps > fastest) {
                    self.fastest_fps = Some(fps);
                    self.assembler.set_period(1.0 / fps);
                    pipeline.set_frame_period(1.0 / fps);
                }
            }
        }
    }

    /// Nothing in hand, every live camera stalled: sleeps until one has
    /// something instead of spinning, waking now and then to see a stop.
    fn wait_for_any(&self) {
        let mut select = crossbeam_channel::Select::new();
        for receiver in self.cameras.receivers.iter().flatten() {
            select.recv(receiver);
        }
        let _ = select.ready_timeout(self.options.stall_timeout.min(STOP_POLL));
    }

    /// Hands an assembled set to the pipeline: tables detected in the
    /// camera threads, frames for the backend.
    fn submit(&mut self, pipeline: &mut Pipeline, set: AssembledSet<Arrival>) -> Result<(), Error> {
        let mut tables = Vec::new();
        let mut frames = Vec::new();
        let mut view_frames = Vec::new();
        let mut oldest_delivery: Option<Instant> = None;
        for (camera, member) in set.members.into_iter().enumerate() {
            let Some(Arrival { payload, delivered }) = member else {
                let alive = self.cameras.receivers[camera].is_some();
                if alive || self.assembler.has_frame(camera) {
                    self.stats.cameras[camera].missed_sets += 1;
                }
                continue;
            };
            oldest_delivery = Some(oldest_delivery.map_or(delivered, |o| o.min(delivered)));
            match payload {
                Payload::Table(table, view) => {
                    tables.push(table);
                    if let Some(view) = view {
                        view_frames.push((camera, view));
                    }
                }
                Payload::Frame(frame) => frames.push((camera, frame)),
            }
        }
        self.writer.deliveries.push_back((oldest_delivery, frames.iter().map(|f| f.0).collect()));
        let views: Vec<_> = frames
            .iter()
            .map(|(camera, f)| CameraFrame {
                camera: *camera,
                frame: f.as_yuv(),
                capture_t_s: Some(f.t_s),
                colour: f.colour,
            })
            .collect();
        // The planes are on the device once this returns: the frames can go,
        // or on to the mosaic view.
        pipeline.submit_set(set.t_s, tables, &views)?;
        drop(views);
        view_frames.extend(frames);
        if let Some(view) = &mut self.writer.view {
            view.hold(self.submitted, set.t_s, view_frames);
        }
        self.submitted += 1;
        Ok(())
    }
}

/// The most frames a live camera's queue holds (each may be a decoded
/// frame on the GPU backend): about 2 s at 30 fps.
const MAX_LIVE_QUEUE_DEPTH: usize = 64;

/// The runner's last stage: writes each tracked set's lines and counts.
struct SetWriter<'a, P: FnMut(Progress<'_>)> {
    sink: &'a mut PoseWriter,
    drop_counters: Vec<Arc<AtomicU64>>,
    written: Arc<WrittenUpTo>,
    newest_track: Option<u64>,
    progress: &'a mut P,
    /// Per set submitted and not yet written, in order: its oldest frame's
    /// delivery and the cameras whose frames the backend detects.
    deliveries: VecDeque<(Option<Instant>, Vec<usize>)>,
    /// The mosaic view, when there is one.
    view: Option<View>,
}

/// The mosaic view of a run and the frame sets it waits to see tracked.
struct View {
    recorder: MosaicRecorder,
    /// The rig index of each of the view's cameras.
    cameras: Vec<usize>,
    /// Frame sets due for the view, by number, until their lines come.
    pending: VecDeque<(u64, MosaicJob)>,
    /// Every set's positions, for the trails.
    trails: Trails,
}

impl View {
    /// Keeps a due set's frames (rig camera, frame) until it is tracked.
    fn hold(&mut self, number: u64, t_s: f64, frames: Vec<(usize, DecodedFrame)>) {
        if frames.is_empty() || !self.recorder.take_due(t_s) {
            return;
        }
        let mut by_camera: Vec<Option<DecodedFrame>> =
            (0..self.cameras.len()).map(|_| None).collect();
        for (camera, frame) in frames {
            if let Some(slot) = self.cameras.iter().position(|&c| c == camera) {
                by_camera[slot] = Some(frame);
            }
        }
        let job = MosaicJob { t_s, frames: by_camera, lines: Vec::new(), trails: Vec::new() };
        self.pending.push_back((number, job));
    }

    /// Offers the held set `tracked` is, with its lines.
    fn tracked(&mut self, tracked: &TrackedSet) {
        self.trails.add(tracked.t_s, &tracked.lines);
        while self.pending.front().is_some_and(|(number, _)| *number < tracked.frame) {
            self.pending.pop_front();
        }
        if self.pending.front().is_some_and(|(number, _)| *number == tracked.frame) {
            let (_, mut job) = self.pending.pop_front().expect("checked above");
            job.lines = tracked.lines.clone();
            job.trails = self.trails.snapshot();
            self.recorder.offer(job);
        }
    }
}

impl<P: FnMut(Progress<'_>)> SetWriter<'_, P> {
    /// Writes one tracked set's lines, flushed, and reports progress.
    fn write(&mut self, stats: &mut RunStats, tracked: TrackedSet) -> Result<(), Error> {
        let (oldest_delivery, detected) = self.deliveries.pop_front().unwrap_or_default();
        let per_camera_s = tracked.detect_s / detected.len().max(1) as f64;
        for camera in detected {
            stats.cameras[camera].detect_s += per_camera_s;
        }
        stats.track_s += tracked.track_s;
        let write_span = tracing::info_span!("write", lines = tracked.lines.len()).entered();
        self.sink.write_frame_set(&tracked.lines)?;
        self.written.advance(tracked.t_s);
        drop(write_span);
        if let Some(view) = &mut self.view {
            view.tracked(&tracked);
        }
        let latency = oldest_delivery.map(|d| d.elapsed());
        if let Some(latency) = latency {
            stats.latency.record(latency);
        }
        // Track numbers rise and are never reused, and lines come in
        // ascending number: a number above the newest seen is a new track.
        // (Counted, not remembered: memory stays flat however many tracks.)
        for line in &tracked.lines {
            if self.newest_track.is_none_or(|newest| line.track > newest) {
                self.newest_track = Some(line.track);
                stats.tracks += 1;
            }
        }
        stats.pose_lines += tracked.lines.len() as u64;
        stats.frame_sets += 1;
        for (camera, counter) in self.drop_counters.iter().enumerate() {
            stats.cameras[camera].dropped = counter.load(Ordering::Relaxed);
        }
        (self.progress)(Progress {
            frame_sets: stats.frame_sets,
            t_s: tracked.t_s,
            cameras: &stats.cameras,
            latency_s: latency.map(|l| l.as_secs_f64()),
        });
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::LatencyHistogram;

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
}
