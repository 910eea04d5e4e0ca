//! A camera's thread in a run: decode (FFmpeg), stamp, detect when the
//! backend detects singly, and send to the coordinator; live sources
//! reconnect, looped files start over, paced files keep time.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Barrier, Condvar, Mutex, OnceLock};
use std::time::{Duration, Instant};

use crossbeam_channel::{Receiver, SendTimeoutError, Sender, TrySendError};
use nadir_stitching::rig::redact_credentials;
use nadir_tracking::BlobTable;

use super::CameraEnd;
use crate::detect::CpuBackend;
use crate::ingest::{DecodedFrame, SourceOptions, VideoSource};
use crate::video::yuv::{ColourMatrix, ColourRange, ColourStandard};

/// What a camera thread sends.
pub(super) enum CameraMessage {
    Frame { t_s: f64, payload: Payload, delivered: Instant, decode_s: f64, detect_s: f64 },
    End(CameraEnd),
}

/// A camera's contribution to a frame set: its blob table (CPU backend,
/// detected in the camera's thread) or its frame (GPU backend, detected in
/// one batch per set).
pub(super) enum Payload {
    /// The table, and the frame itself when the mosaic view wants it.
    Table(BlobTable, Option<DecodedFrame>),
    Frame(DecodedFrame),
}

/// How paced (`realtime`) files are released.
pub(super) struct Pacing {
    /// Frames are released at the common start + t.
    pub(super) start: Arc<PaceStart>,
    /// How far the writer has come.
    pub(super) written: Arc<WrittenUpTo>,
}

/// The start of paced files' clock: once every paced camera has decoded
/// its first frame. (Started before, many cameras opening their decoders
/// and decoding their first frames at once began 0.1 to 0.2 s behind, and
/// those first sets were the run's worst: measured, 20 cameras.)
pub(super) struct PaceStart {
    cameras: Barrier,
    at: OnceLock<Instant>,
}

impl PaceStart {
    pub(super) fn new(cameras: usize) -> Self {
        Self { cameras: Barrier::new(cameras.max(1)), at: OnceLock::new() }
    }
}

/// One paced camera's part in the common start: it arrives with its first
/// frame, or when it ends before one, so that the others never wait on it.
struct PaceArrival {
    start: Arc<PaceStart>,
    origin: Option<Instant>,
}

impl PaceArrival {
    fn new(start: Arc<PaceStart>) -> Self {
        Self { start, origin: None }
    }

    /// The clock's start, waiting for every paced camera the first time.
    fn origin(&mut self) -> Instant {
        let start = &self.start;
        *self.origin.get_or_insert_with(|| {
            start.cameras.wait();
            *start.at.get_or_init(Instant::now)
        })
    }
}

impl Drop for PaceArrival {
    fn drop(&mut self) {
        self.origin();
    }
}

/// The stream time of the last frame set written, for paced cameras to
/// wait on.
pub(super) struct WrittenUpTo {
    t_s: Mutex<f64>,
    changed: Condvar,
}

impl Default for WrittenUpTo {
    fn default() -> Self {
        Self { t_s: Mutex::new(f64::NEG_INFINITY), changed: Condvar::new() }
    }
}

impl WrittenUpTo {
    pub(super) fn advance(&self, t_s: f64) {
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

/// How a camera thread works.
pub(super) struct CameraSetup {
    pub(super) camera: usize,
    /// Its name, for the log.
    pub(super) name: String,
    /// The rig's `colour_matrix` and `colour_range` for it.
    pub(super) colour_override: (Option<ColourMatrix>, Option<ColourRange>),
    /// Detect in this thread (a backend that detects singly), or hand
    /// frames on.
    pub(super) detect: Option<CpuBackend>,
    /// The size its calibration is for; a frame of another size ends the camera.
    pub(super) expected_size: Option<(u32, u32)>,
    pub(super) live: bool,
    /// Release frames at origin + t (realtime file playback).
    pub(super) pacing: Option<Pacing>,
    /// For live sources: how to connect again after a failure or an end.
    pub(super) reconnect: Option<Reconnect>,
    /// For files played in a loop: how to open them again at their end.
    pub(super) replay: Option<Reconnect>,
    /// The run's clock origin: live frames are stamped on this clock
    /// ([`LiveClock`]).
    pub(super) clock_origin: Instant,
    /// The mosaic view's period, when there is a view: frames of a new
    /// period go to it with their tables.
    pub(super) mosaic_period_s: Option<f64>,
    /// Where a live camera posts its declared frame rate (f64 bits) on
    /// connecting.
    pub(super) fps_slot: Arc<AtomicU64>,
    /// Seconds added to its timestamps (rig.md `time_offset_s`).
    pub(super) time_offset_s: f64,
    /// The UNIX time of `clock_origin` when the run's clock is UNIX time
    /// ([`super::RunOptions::wall_clock`]).
    pub(super) wall_clock_origin_s: Option<f64>,
}

/// What a live camera needs to connect again.
pub(super) struct Reconnect {
    pub(super) camera_name: String,
    pub(super) source_name: String,
    pub(super) options: SourceOptions,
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
pub(super) fn camera_thread(
    setup: CameraSetup,
    source: Option<VideoSource>,
    sender: Sender<CameraMessage>,
    oldest: Receiver<CameraMessage>,
    dropped: &AtomicU64,
    stop: &AtomicBool,
) {
    let Some(mut worker) = CameraWorker::start(setup, source, stop) else { return };
    let end = loop {
        if stop.load(Ordering::Relaxed) {
            break CameraEnd::Stopped;
        }
        match worker.next_message(dropped, stop) {
            Ok(Some((message, t_s))) => {
                if !worker.send(message, t_s, &sender, &oldest, dropped, stop) {
                    return;
                }
            }
            Ok(None) => {}
            Err(end) => break end,
        }
    };
    let _ = sender.send_timeout(CameraMessage::End(end), Duration::from_millis(500));
}

/// One camera thread's state between frames.
struct CameraWorker {
    setup: CameraSetup,
    source: VideoSource,
    live_clock: LiveClock,
    frame_period_s: f64,
    /// The paced start, reached with the first frame.
    pace_arrival: Option<PaceArrival>,
    /// Without camera_info, the first frame's size fixes the size.
    first_size: Option<(u32, u32)>,
    /// Files in a loop: the offset of this pass's times, the last time sent.
    replay_offset_s: f64,
    last_file_t_s: Option<f64>,
    /// The mosaic view's period of the last frame kept for it.
    last_mosaic_tick: Option<i64>,
    /// What the last frame's time was moved by onto UNIX time (0 unless
    /// the run's clock is UNIX time).
    wall_shift_s: f64,
    /// The colour standard its frames were last read in.
    colour: Option<ColourStandard>,
}

impl CameraWorker {
    /// The worker for an opened source, or a live one it connects; `None`
    /// on a stop before it could connect.
    fn start(setup: CameraSetup, source: Option<VideoSource>, stop: &AtomicBool) -> Option<Self> {
        let source = match (source, &setup.reconnect) {
            (Some(source), _) => source,
            (None, Some(reconnect)) => connect(reconnect, Duration::ZERO, stop)?,
            (None, None) => return None,
        };
        let frame_period_s = 1.0 / source.declared_fps().unwrap_or(30.0);
        let pace_arrival = setup.pacing.as_ref().map(|p| PaceArrival::new(p.start.clone()));
        let mut worker = Self {
            live_clock: LiveClock::new(frame_period_s),
            setup,
            source,
            frame_period_s,
            pace_arrival,
            first_size: None,
            replay_offset_s: 0.0,
            last_file_t_s: None,
            last_mosaic_tick: None,
            wall_shift_s: 0.0,
            colour: None,
        };
        worker.connected();
        Some(worker)
    }

    /// Posts the source's declared frame rate and gives the connection its
    /// clock.
    fn connected(&mut self) {
        let fps = self.source.declared_fps();
        if let Some(fps) = fps {
            self.setup.fps_slot.store(fps.to_bits(), Ordering::Relaxed);
        }
        self.live_clock = LiveClock::new(1.0 / fps.unwrap_or(30.0));
    }

    /// The next frame's message and time: `Ok(None)` when there is none to
    /// send this time (a reconnection, a file starting over, a stale live
    /// frame), `Err` when the camera is done.
    fn next_message(
        &mut self,
        dropped: &AtomicU64,
        stop: &AtomicBool,
    ) -> Result<Option<(CameraMessage, f64)>, CameraEnd> {
        let decode_started = Instant::now();
        let Some(mut frame) = self.decode(stop)? else { return Ok(None) };
        self.check_size(&frame)?;
        let file_t_s = frame.t_s + self.replay_offset_s;
        if let Some(arrival) = &mut self.pace_arrival {
            let due = Duration::from_secs_f64(file_t_s.max(0.0));
            if let Some(wait) = due.checked_sub(arrival.origin().elapsed()) {
                std::thread::sleep(wait);
            }
        }
        let delivered = Instant::now();
        let decode_s = (delivered - decode_started).as_secs_f64();
        let t_s = if self.setup.live {
            let arrival_s = (delivered - self.setup.clock_origin).as_secs_f64();
            let Some(t_s) = self.live_clock.stamp(arrival_s, frame.t_s) else {
                // Stale: buffered before the stream caught up.
                dropped.fetch_add(1, Ordering::Relaxed);
                return Ok(None);
            };
            t_s
        } else {
            *self.last_file_t_s.insert(file_t_s)
        };
        // The camera's time on the run's clock: its table's capture time.
        self.wall_shift_s = self.wall_clock_shift_s();
        let t_s = t_s + self.setup.time_offset_s + self.wall_shift_s;
        frame.t_s = t_s;
        let for_view = self.mosaic_tick(t_s);
        let payload = self.payload(frame, for_view)?;
        let detect_s = delivered.elapsed().as_secs_f64();
        Ok(Some((CameraMessage::Frame { t_s, payload, delivered, decode_s, detect_s }, t_s)))
    }

    /// What moves this camera's times onto UNIX time, when the run's clock
    /// is: live frames are stamped from the run's start, paced files from
    /// their common start, other files from the run's start.
    fn wall_clock_shift_s(&mut self) -> f64 {
        let Some(origin_s) = self.setup.wall_clock_origin_s else { return 0.0 };
        match (&mut self.pace_arrival, self.setup.live) {
            (Some(arrival), false) => {
                let start = arrival.origin();
                origin_s + start.saturating_duration_since(self.setup.clock_origin).as_secs_f64()
            }
            _ => origin_s,
        }
    }

    /// The next decoded frame; `None` after reconnecting a live source or
    /// starting a looped file over.
    fn decode(&mut self, stop: &AtomicBool) -> Result<Option<DecodedFrame>, CameraEnd> {
        let next = {
            let _span = tracing::info_span!("decode", camera = self.setup.camera).entered();
            self.source.next_frame()
        };
        match (next, &self.setup.reconnect) {
            (Ok(Some(frame)), _) => Ok(Some(frame)),
            // A live source that ends or breaks is connected again.
            (ended_or_failed, Some(reconnect)) => {
                if stop.load(Ordering::Relaxed) {
                    return Err(CameraEnd::Stopped);
                }
                let why = match ended_or_failed {
                    Err(e) => e.to_string(),
                    _ => format!("{} ended", redact_credentials(&reconnect.source_name)),
                };
                tracing::warn!("camera {:?}: {why}; reconnecting", reconnect.camera_name);
                self.source =
                    connect(reconnect, RECONNECT_BACKOFF.0, stop).ok_or(CameraEnd::Stopped)?;
                self.connected();
                Ok(None)
            }
            (Ok(None), None) => {
                // In a loop: the file starts over, its times running on.
                let Some(replay) = &self.setup.replay else { return Err(CameraEnd::EndOfStream) };
                let mut again =
                    VideoSource::open(&replay.camera_name, &replay.source_name, &replay.options)
                        .map_err(|e| CameraEnd::Failed(e.to_string()))?;
                // On the rig's origin again, as the first pass was.
                if let Some(origin_s) = self.source.origin_s() {
                    again.set_origin_s(origin_s);
                }
                self.replay_offset_s = self.last_file_t_s.map_or(0.0, |t| t + self.frame_period_s);
                self.source = again;
                Ok(None)
            }
            (Err(e), None) => Err(CameraEnd::Failed(e.to_string())),
        }
    }

    /// A frame of another size than the calibration's ends the camera.
    fn check_size(&mut self, frame: &DecodedFrame) -> Result<(), CameraEnd> {
        let size = frame.size();
        let (expected, said_by) = match self.setup.expected_size {
            Some(expected) => (expected, "its camera_info says"),
            None => (*self.first_size.get_or_insert(size), "its first frame was"),
        };
        if size != expected {
            return Err(CameraEnd::Failed(format!(
                "frame {} is {}x{}, {said_by} {}x{}: resolution changed, the calibration does not apply",
                frame.index, size.0, size.1, expected.0, expected.1
            )));
        }
        Ok(())
    }

    /// The frame's blob table (detected here) or the frame itself.
    /// Whether the mosaic view wants this frame: the first of each of its
    /// periods (every camera keeps the frames of the same periods).
    fn mosaic_tick(&mut self, t_s: f64) -> bool {
        let Some(period) = self.setup.mosaic_period_s else { return false };
        let tick = (t_s / period + 1e-6).floor() as i64;
        self.last_mosaic_tick.replace(tick) != Some(tick)
    }

    fn payload(&mut self, mut frame: DecodedFrame, for_view: bool) -> Result<Payload, CameraEnd> {
        if let Err(e) = frame.as_yuv().validate() {
            return Err(CameraEnd::Failed(format!("frame {}: {e}", frame.index)));
        }
        self.take_colour(&mut frame);
        let camera = self.setup.camera;
        let _span = tracing::info_span!("detect", camera, frame = frame.index).entered();
        Ok(match &mut self.setup.detect {
            Some(detector) => {
                let mut table =
                    detector.detect_frame(camera, &frame.as_yuv(), frame.colour, frame.t_s);
                table.capture_t_s = Some(frame.t_s);
                Payload::Table(table, for_view.then_some(frame))
            }
            None => Payload::Frame(frame),
        })
    }

    /// Puts the rig's override into the frame's colour standard, saying
    /// in the log what the camera's frames are read in when that is new.
    fn take_colour(&mut self, frame: &mut DecodedFrame) {
        let stream = frame.colour;
        let (matrix, range) = self.setup.colour_override;
        frame.colour = stream.overridden(matrix, range);
        if self.colour.replace(frame.colour) == Some(frame.colour) {
            return;
        }
        let why = match (matrix, range) {
            (None, None) => "as its stream says".to_string(),
            _ if frame.colour == stream => "as its stream says and the rig agrees".to_string(),
            _ => format!("the rig's colour_matrix/colour_range over the stream's {stream}"),
        };
        tracing::info!(
            "camera {:?}: colours read as {} ({why}), frame {}",
            self.setup.name,
            frame.colour,
            frame.index
        );
    }

    /// Sends a frame's message: live, dropping the oldest queued one when
    /// the queue is full; files, with backpressure (waking to see a stop),
    /// then paced ones wait for their set to be written. False once the
    /// run no longer listens.
    fn send(
        &mut self,
        mut message: CameraMessage,
        t_s: f64,
        sender: &Sender<CameraMessage>,
        oldest: &Receiver<CameraMessage>,
        dropped: &AtomicU64,
        stop: &AtomicBool,
    ) -> bool {
        if self.setup.live {
            return send_dropping_oldest(sender, oldest, message, dropped);
        }
        loop {
            match sender.send_timeout(message, Duration::from_millis(100)) {
                Ok(()) => break,
                Err(SendTimeoutError::Timeout(back)) => {
                    if stop.load(Ordering::Relaxed) {
                        return false;
                    }
                    message = back;
                }
                Err(SendTimeoutError::Disconnected(_)) => return false,
            }
        }
        if let (Some(pacing), Some(arrival)) = (&self.setup.pacing, &mut self.pace_arrival) {
            // Paced: the next frame is decoded once this frame's set is
            // written (at most half a frame period after it was due), so
            // that decoding does not take the cores from the detection and
            // tracking of the frames just due (measured: p50 latency 15 ->
            // 4 ms at 12 cameras, 24 -> 5 ms at 20).
            let half_period = Duration::from_secs_f64(0.5 * self.frame_period_s);
            let due_s = t_s - self.wall_shift_s;
            let due = arrival.origin() + Duration::from_secs_f64(due_s.max(0.0));
            pacing.written.wait_for(t_s - 0.5 * self.frame_period_s, due + half_period);
        }
        true
    }
}

/// Sends `message`, dropping (and counting) the oldest queued one while
/// the queue is full: a live source's latency stays bounded. False once
/// nobody listens.
pub(super) fn send_dropping_oldest(
    sender: &Sender<CameraMessage>,
    oldest: &Receiver<CameraMessage>,
    mut message: CameraMessage,
    dropped: &AtomicU64,
) -> bool {
    loop {
        match sender.try_send(message) {
            Ok(()) => return true,
            Err(TrySendError::Full(back)) => {
                if oldest.try_recv().is_ok() {
                    dropped.fetch_add(1, Ordering::Relaxed);
                }
                message = back;
            }
            Err(TrySendError::Disconnected(_)) => return false,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::LiveClock;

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
