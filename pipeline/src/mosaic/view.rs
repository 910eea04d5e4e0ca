//! The mosaic view of a run: frame sets warped through the [`WarpTable`],
//! tracks drawn on, written as H.264 MP4 and PNG snapshots, in a thread of
//! its own at its own rate. It never holds up a pose line: a frame set
//! offered while the view is still busy with the last is dropped and
//! counted, and the video holds its last picture in its place (pictures at
//! their stream time, a variable frame rate), so that its time stays the
//! run's.

use std::path::PathBuf;
use std::thread::JoinHandle;

use crossbeam_channel::{bounded, Sender, TrySendError};
use nadir_stitching::{MosaicCamera, MosaicLayout};
use nadir_tracking::PoseLine;

use super::cache::{load_or_build, TableOrigin};
use super::draw::TrackOverlay;
use super::table::{CameraGains, WarpTable};
use crate::detect::backend::HostDevice;
use crate::error::Error;
use crate::frame::OwnedYuvFrame;
use crate::ingest::DecodedFrame;
use crate::video::{H264Settings, H264Writer};

/// What a run's mosaic view writes.
#[derive(Debug, Clone, PartialEq)]
pub struct MosaicSettings {
    /// The H.264 MP4 to write, if any.
    pub video: Option<PathBuf>,
    /// A folder for PNG snapshots, if any, one every `snapshot_every_s`
    /// (the frame set of a snapshot waits for the view: never skipped).
    pub snapshots: Option<PathBuf>,
    /// Seconds of stream time between snapshots.
    pub snapshot_every_s: f64,
    /// Floor metres per mosaic pixel.
    pub metres_per_px: f64,
    /// Mosaic frames per second of stream time.
    pub fps: u32,
    /// Draw the tracks (the time is always drawn).
    pub overlays: bool,
    /// Wait for the view instead of skipping frame sets (`nadir mosaic`:
    /// the view is the job, not the poses).
    pub lossless: bool,
    /// Draw each camera's footprint border and the seams between cameras.
    pub outlines: bool,
    /// Where the warp table is cached ([`super::cache`]); `None`: built at
    /// each start.
    pub cache_dir: Option<PathBuf>,
    /// Where the view warps.
    pub warp: WarpOn,
    /// Where the newest picture goes for a live view (the web page), if
    /// anywhere: taken before the tracks are drawn on, which the page
    /// draws itself.
    pub live: Option<LiveMosaic>,
}

/// The newest mosaic picture of a run, for a live view: the view's thread
/// puts each picture it draws here (a copy, no encoding: whoever shows it
/// encodes it, and only if someone is watching).
#[derive(Debug, Clone, Default)]
pub struct LiveMosaic(std::sync::Arc<std::sync::Mutex<Option<LivePicture>>>);

/// One picture of a [`LiveMosaic`].
#[derive(Debug, Clone)]
pub struct LivePicture {
    /// Counts up with every picture, from 1.
    pub seq: u64,
    /// Its frame set's stream time, seconds.
    pub t_s: f64,
    /// Where it lies on the floor.
    pub layout: MosaicLayout,
    /// The picture, without tracks.
    pub image: OwnedYuvFrame,
}

impl PartialEq for LiveMosaic {
    fn eq(&self, other: &Self) -> bool {
        std::sync::Arc::ptr_eq(&self.0, &other.0)
    }
}

impl LiveMosaic {
    /// The newest picture, if there is one yet.
    pub fn latest(&self) -> Option<LivePicture> {
        self.0.lock().unwrap_or_else(|e| e.into_inner()).clone()
    }

    /// The newest picture's number (0: none yet), without copying it.
    pub fn seq(&self) -> u64 {
        self.0.lock().unwrap_or_else(|e| e.into_inner()).as_ref().map_or(0, |p| p.seq)
    }

    /// Puts a picture in place of the last one.
    pub fn put(&self, t_s: f64, layout: &MosaicLayout, image: &OwnedYuvFrame) {
        let mut slot = self.0.lock().unwrap_or_else(|e| e.into_inner());
        let seq = slot.as_ref().map_or(0, |p| p.seq) + 1;
        match slot.as_mut() {
            // The buffers are reused: the size never changes within a run.
            Some(picture) => {
                picture.seq = seq;
                picture.t_s = t_s;
                picture.layout = *layout;
                picture.image.clone_from(image);
            }
            None => *slot = Some(LivePicture { seq, t_s, layout: *layout, image: image.clone() }),
        }
    }
}

/// Where the view warps its frame sets.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum WarpOn {
    /// On the run's GPU if the detection backend has one and it is a real
    /// GPU, else the CPU.
    #[default]
    Auto,
    /// The CPU.
    Cpu,
    /// A GPU: the run's, else one of its own (lavapipe will do).
    Gpu,
}

impl Default for MosaicSettings {
    fn default() -> Self {
        Self {
            video: None,
            snapshots: None,
            snapshot_every_s: 10.0,
            metres_per_px: 0.01,
            fps: 10,
            overlays: true,
            lossless: false,
            outlines: false,
            cache_dir: None,
            warp: WarpOn::Auto,
            live: None,
        }
    }
}

/// One frame set for the view: its time, each camera's frame (rig order)
/// and its pose lines.
#[derive(Debug)]
pub struct MosaicJob {
    /// The set's time, seconds.
    pub t_s: f64,
    /// Per camera, its frame in the set.
    pub frames: Vec<Option<DecodedFrame>>,
    /// The set's pose lines.
    pub lines: Vec<PoseLine>,
    /// Each track's recent positions ([`super::draw::Trails::snapshot`]).
    pub trails: Vec<(u64, Vec<(f64, f64)>)>,
}

/// What the view did.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct MosaicStats {
    /// Mosaic frames written to the video (repeats included).
    pub frames: u64,
    /// Due frame sets not drawn: the view was busy, or the run went faster
    /// than real time.
    pub dropped: u64,
    /// PNG snapshots written.
    pub snapshots: u64,
    /// Frame sets drawn.
    pub drawn: u64,
    /// Of those, warped on the GPU (the run's device).
    pub gpu_warps: u64,
    /// Whether the warp table was read from the cache.
    pub table_cached: bool,
    /// Seconds spent warping (gains included), drawing the overlays, and
    /// encoding (video and PNG), on the view's thread.
    pub warp_s: f64,
    /// See `warp_s`.
    pub draw_s: f64,
    /// See `warp_s`.
    pub encode_s: f64,
}

/// What the view's thread is sent.
#[derive(Debug)]
enum ViewMessage {
    /// A frame set to draw, and whether it is also a snapshot (the
    /// recorder keeps the one snapshot schedule).
    Draw(MosaicJob, bool),
    /// The run's last due time: the video runs on to it (its last picture
    /// repeated over sets skipped at the end).
    Until(f64),
}

/// The view's thread and the queue to it.
#[derive(Debug)]
pub struct MosaicRecorder {
    sender: Option<Sender<ViewMessage>>,
    /// The last due frame set's time, drawn or skipped.
    last_due_s: Option<f64>,
    /// When the next snapshot is due, if there are snapshots: that set is
    /// waited for rather than skipped.
    next_snapshot_s: Option<f64>,
    snapshot_every_s: f64,
    /// When the last due set was taken, wall clock.
    last_wall: Option<std::time::Instant>,
    thread: Option<JoinHandle<Result<MosaicStats, Error>>>,
    period_s: f64,
    next_due_s: Option<f64>,
    dropped: u64,
    lossless: bool,
}

impl MosaicRecorder {
    /// Builds the table (once: the calibration does not change), or reads
    /// it from the cache, and opens the outputs; the work runs in a thread
    /// named `mosaic`, warping on `device` if one is given (the run's GPU:
    /// all cameras in one dispatch) and on the CPU otherwise, or if the
    /// device fails.
    pub fn start(
        settings: MosaicSettings,
        cameras: Vec<MosaicCamera>,
        device: Option<HostDevice>,
    ) -> Result<Self, Error> {
        let layout = MosaicLayout::around_cameras(&cameras, settings.metres_per_px, 0.1)?;
        let built = std::time::Instant::now();
        let (table, origin) = load_or_build(&layout, &cameras, settings.cache_dir.as_deref())?;
        let elapsed_ms = built.elapsed().as_secs_f64() * 1e3;
        match &origin {
            TableOrigin::Cached(path) => {
                tracing::info!("mosaic table read from {} in {elapsed_ms:.0} ms", path.display())
            }
            TableOrigin::BuiltAndCached(path) => tracing::info!(
                "mosaic table built in {elapsed_ms:.0} ms, cached in {}",
                path.display()
            ),
            TableOrigin::Built => tracing::info!("mosaic table built in {elapsed_ms:.0} ms"),
        }
        let warper = Warper::open(settings.warp, device, &table)?;
        let writer = match &settings.video {
            Some(path) => {
                // superfast: a monitoring view, not an archive; a third of
                // veryfast's time here.
                let h264 = H264Settings {
                    fps: settings.fps.max(1),
                    preset: "ultrafast".into(),
                    ..H264Settings::default()
                };
                Some(H264Writer::create(path, table.width, table.height, &h264)?)
            }
            None => None,
        };
        if let Some(dir) = &settings.snapshots {
            std::fs::create_dir_all(dir)
                .map_err(|source| Error::Io { path: dir.clone(), source })?;
        }
        tracing::info!(
            "mosaic view: {}x{} at {} m per pixel, {} fps",
            table.width,
            table.height,
            settings.metres_per_px,
            settings.fps
        );
        let period_s = 1.0 / f64::from(settings.fps.max(1));
        let lossless = settings.lossless;
        let (snapshots, snapshot_every_s) =
            (settings.snapshots.is_some(), settings.snapshot_every_s);
        // One set queued while one is drawn: more would only add latency.
        let (sender, receiver) = bounded::<ViewMessage>(1);
        let outlines = if settings.outlines { table.outlines() } else { Vec::new() };
        let overlay = TrackOverlay::default();
        let table_cached = matches!(origin, TableOrigin::Cached(_));
        let worker =
            ViewWorker { settings, layout, table, warper, writer, overlay, outlines, table_cached };
        let thread = std::thread::Builder::new()
            .name("mosaic".into())
            .spawn(move || {
                yield_to_the_pose_path();
                worker.run(receiver)
            })
            .map_err(|e| Error::Mosaic {
                reason: format!("cannot start the mosaic thread: {e}"),
            })?;
        Ok(Self {
            sender: Some(sender),
            thread: Some(thread),
            period_s,
            next_due_s: None,
            dropped: 0,
            lossless,
            last_due_s: None,
            next_snapshot_s: snapshots.then_some(f64::NEG_INFINITY),
            snapshot_every_s,
            last_wall: None,
        })
    }

    /// Whether a frame set at `t_s` is due for the view (one per period of
    /// stream time); a due set moves the view's clock on to the next.
    pub fn take_due(&mut self, t_s: f64) -> bool {
        if self.next_due_s.is_some_and(|due| t_s < due - 1e-6) {
            return false;
        }
        let due = self.next_due_s.unwrap_or(t_s);
        // The next tick after this set: ticks stay on the period's grid.
        let periods = ((t_s - due) / self.period_s).floor().max(0.0);
        self.next_due_s = Some(due + (periods + 1.0) * self.period_s);
        self.last_due_s = Some(t_s);
        // Faster than real time (files at full speed), at most one picture
        // per period of wall time: the view's share of the cores stays what
        // it is in real time. A snapshot's set is always taken.
        let now = std::time::Instant::now();
        let wall_due = self
            .last_wall
            .is_none_or(|last| now.duration_since(last).as_secs_f64() >= self.period_s - 1e-3);
        let snapshot = self.next_snapshot_s.is_some_and(|due| t_s >= due);
        if !(wall_due || self.lossless || snapshot) {
            self.dropped += 1;
            return false;
        }
        self.last_wall = Some(now);
        true
    }

    /// Offers a due frame set; a view still busy drops it (counted),
    /// unless it is due for a snapshot.
    pub fn offer(&mut self, job: MosaicJob) {
        let Some(sender) = &self.sender else { return };
        let snapshot = self.next_snapshot_s.is_some_and(|due| job.t_s >= due);
        if snapshot {
            self.next_snapshot_s = Some(job.t_s + self.snapshot_every_s);
        }
        if self.lossless || snapshot {
            if sender.send(ViewMessage::Draw(job, snapshot)).is_err() {
                self.dropped += 1;
            }
            return;
        }
        match sender.try_send(ViewMessage::Draw(job, false)) {
            Ok(()) => {}
            Err(TrySendError::Full(_)) => self.dropped += 1,
            Err(TrySendError::Disconnected(_)) => self.dropped += 1,
        }
    }

    /// Drains the queue, finishes the video and returns what was written.
    pub fn finish(mut self) -> Result<MosaicStats, Error> {
        if let (Some(sender), Some(t_s)) = (self.sender.take(), self.last_due_s) {
            // A thread that ended early has its error waiting in join.
            let _ = sender.send(ViewMessage::Until(t_s));
        }
        let thread = self.thread.take().expect("finished once");
        let mut stats = thread
            .join()
            .map_err(|_| Error::Mosaic { reason: "the mosaic thread panicked".into() })??;
        stats.dropped += self.dropped;
        Ok(stats)
    }
}

/// Lowers the calling thread's scheduling priority (nice 10), so that on
/// busy cores the pose path's threads come first and the view drops
/// pictures instead; with cores to spare (real time) it draws them all.
fn yield_to_the_pose_path() {
    #[cfg(target_os = "linux")]
    {
        // SAFETY: setpriority reads no memory of ours; on Linux, PRIO_PROCESS
        // with who = 0 sets the nice value of the calling thread alone.
        let status = unsafe { libc::setpriority(libc::PRIO_PROCESS, 0, 10) };
        if status != 0 {
            let error = std::io::Error::last_os_error();
            tracing::debug!("mosaic thread keeps its priority: {error}");
        }
    }
}

/// Where the view warps.
enum Warper {
    Cpu,
    #[cfg(feature = "gpu")]
    Gpu(Box<super::gpu::TableWarpKernel>),
}

impl Warper {
    /// Where `choice` says: `Auto` the GPU kernel on `device` if it is a
    /// real GPU (on lavapipe the CPU warp is several times faster), `Gpu`
    /// on `device` or else a device of its own (an error if none can be
    /// had), `Cpu` the CPU. An `Auto` kernel that cannot be built is the
    /// CPU, logged.
    fn open(choice: WarpOn, device: Option<HostDevice>, table: &WarpTable) -> Result<Self, Error> {
        let device = match (choice, device) {
            (WarpOn::Cpu, _) | (WarpOn::Auto, None) => return Ok(Self::Cpu),
            (_, Some(device)) => Some(device),
            (WarpOn::Gpu, None) => None,
        };
        #[cfg(feature = "gpu")]
        {
            let device = match device {
                Some(device) => device,
                None => crate::gpu::GpuContext::new()?,
            };
            if choice == WarpOn::Auto && device.adapter_kind().is_cpu() {
                tracing::info!(
                    "mosaic warp: cpu ({} is a CPU adapter; --mosaic-warp gpu warps there)",
                    device.adapter_name()
                );
                return Ok(Self::Cpu);
            }
            match super::gpu::TableWarpKernel::new(&device, table) {
                Ok(kernel) => {
                    tracing::info!("mosaic warp: gpu: {}", kernel.adapter_name());
                    Ok(Self::Gpu(Box::new(kernel)))
                }
                Err(e) if choice == WarpOn::Auto => {
                    tracing::warn!("mosaic warp: on the CPU, the GPU kernel cannot be built: {e}");
                    Ok(Self::Cpu)
                }
                Err(e) => Err(e),
            }
        }
        #[cfg(not(feature = "gpu"))]
        {
            let _ = (device, table);
            Err(Error::Mosaic { reason: "a GPU warp needs a build with the `gpu` feature".into() })
        }
    }

    /// Warps one set; a failing GPU is given up for the CPU (logged), so
    /// that the view goes on.
    #[cfg_attr(not(feature = "gpu"), allow(unused_variables))]
    fn warp(
        &mut self,
        table: &WarpTable,
        frames: &[Option<crate::frame::YuvFrame<'_>>],
        gains: &[CameraGains],
        out: &mut OwnedYuvFrame,
        stats: &mut MosaicStats,
    ) -> Result<(), Error> {
        #[cfg(feature = "gpu")]
        if let Self::Gpu(kernel) = self {
            match kernel.warp(frames, gains, out) {
                Ok(()) => {
                    stats.gpu_warps += 1;
                    return Ok(());
                }
                Err(e @ (Error::ImageSize { .. } | Error::Frame { .. } | Error::Mosaic { .. })) => {
                    return Err(e)
                }
                Err(e) => {
                    tracing::warn!(
                        "mosaic warp: the GPU failed ({e}); warping on the CPU from now"
                    );
                    *self = Self::Cpu;
                }
            }
        }
        table.warp(frames, gains, out)
    }
}

/// The view's thread: warp, draw, encode.
struct ViewWorker {
    settings: MosaicSettings,
    layout: MosaicLayout,
    table: WarpTable,
    warper: Warper,
    table_cached: bool,
    writer: Option<H264Writer>,
    overlay: TrackOverlay,
    /// Footprint borders and seams to draw: (luma sample, camera).
    outlines: Vec<(usize, u8)>,
}

/// Gains are measured again every this many mosaic frames (light changes
/// slowly; the measure costs about a warp).
const GAINS_EVERY: u64 = 50;

impl ViewWorker {
    fn run(
        mut self,
        messages: crossbeam_channel::Receiver<ViewMessage>,
    ) -> Result<MosaicStats, Error> {
        let mut stats = MosaicStats { table_cached: self.table_cached, ..Default::default() };
        let mut image = OwnedYuvFrame::filled(0, 0, [0; 3]);
        let mut gains: Vec<CameraGains> = Vec::new();
        let mut drawn = 0u64;
        let fps = f64::from(self.settings.fps.max(1));
        let mut first_t_s: Option<f64> = None;
        for message in messages {
            let (job, snapshot) = match message {
                ViewMessage::Draw(job, snapshot) => (job, snapshot),
                ViewMessage::Until(t_s) => {
                    if let (Some(writer), Some(first)) = (&mut self.writer, first_t_s) {
                        // The last picture once more at the end, so that the
                        // video lasts as long as the run.
                        let index = ((t_s - first) * fps).round().max(0.0) as u64;
                        if drawn > 0 && writer.next_pts() <= index {
                            writer.write_at(&image, index)?;
                            stats.frames += 1;
                        }
                    }
                    continue;
                }
            };
            let started = std::time::Instant::now();
            let views: Vec<_> =
                job.frames.iter().map(|f| f.as_ref().map(DecodedFrame::as_yuv)).collect();
            if drawn % GAINS_EVERY == 0 && views.iter().all(Option::is_some) {
                gains = self.table.measure_overlaps(&views)?.solve();
            }
            self.warper.warp(&self.table, &views, &gains, &mut image, &mut stats)?;
            drop(views);
            let warped = std::time::Instant::now();
            stats.warp_s += (warped - started).as_secs_f64();
            for &(index, camera) in &self.outlines {
                // Each camera's outline a shade of its own, dark on the floor.
                image.y[index] = 60 + 30 * (camera % 4);
            }
            if let Some(live) = &self.settings.live {
                live.put(job.t_s, &self.layout, &image);
            }
            let (lines, trails) = if self.settings.overlays {
                (&job.lines[..], &job.trails[..])
            } else {
                (&[][..], &[][..])
            };
            self.overlay.draw(&mut image, &self.layout, job.t_s, lines, trails);
            drawn += 1;
            let overlaid = std::time::Instant::now();
            stats.draw_s += (overlaid - warped).as_secs_f64();
            if let Some(writer) = &mut self.writer {
                // A picture at index k shows stream time first + k / fps;
                // over sets skipped the last picture is held (variable frame
                // rate: nothing is encoded twice).
                let first = *first_t_s.get_or_insert(job.t_s);
                let index = ((job.t_s - first) * fps).round().max(0.0) as u64;
                writer.write_at(&image, index)?;
                stats.frames += 1;
            }
            if let (Some(dir), true) = (&self.settings.snapshots, snapshot) {
                let path = dir.join(format!("mosaic-{:010.3}.png", job.t_s.max(0.0)));
                write_png(&image, &path)?;
                stats.snapshots += 1;
            }
            stats.encode_s += overlaid.elapsed().as_secs_f64();
        }
        stats.drawn = drawn;
        if let Some(writer) = self.writer.take() {
            writer.finish()?;
        }
        Ok(stats)
    }
}

/// Writes a YUV image as an RGB PNG (feature `png`).
fn write_png(image: &OwnedYuvFrame, path: &std::path::Path) -> Result<(), Error> {
    #[cfg(feature = "png")]
    {
        let io = |source| Error::Io { path: path.to_path_buf(), source };
        let rgb = image.to_rgb_bt601();
        let file = std::fs::File::create(path).map_err(io)?;
        let mut encoder = png::Encoder::new(std::io::BufWriter::new(file), rgb.width, rgb.height);
        encoder.set_color(png::ColorType::Rgb);
        encoder.set_depth(png::BitDepth::Eight);
        let encoding = |e: png::EncodingError| Error::Io {
            path: path.to_path_buf(),
            source: std::io::Error::other(e),
        };
        let mut writer = encoder.write_header().map_err(encoding)?;
        writer.write_image_data(&rgb.data).map_err(encoding)?;
        writer.finish().map_err(encoding)
    }
    #[cfg(not(feature = "png"))]
    {
        let _ = image;
        Err(Error::Mosaic {
            reason: format!("{}: PNG snapshots need the `png` feature", path.display()),
        })
    }
}
