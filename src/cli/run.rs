//! `nadir run`: cameras in, poses out.

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::Duration;

use anyhow::Context as _;
use indicatif::{ProgressBar, ProgressStyle};
use nadir::pipeline::detect::BackendChoice;
use nadir::pipeline::engine::{Pipeline, PipelineOptions};
use nadir::pipeline::ingest::SourceOptions;
use nadir::pipeline::mosaic::view::{MosaicSettings, WarpOn};
use nadir::pipeline::runner::{self, CameraEnd, RunOptions, RunStats};
use nadir::pipeline::sink::{PoseWriter, RotateLimit, SinkOptions};
use signal_hook::consts::{SIGINT, SIGTERM};

/// Track every robot of a rig's cameras; write one pose line per robot per frame set.
///
///   nadir run rig.json                    poses to stdout (JSON lines)
///   nadir run rig.json --out poses.jsonl  to a file (.csv: CSV)
///
/// Each camera's `video` may be a file, an rtsp:// or http:// URL, a V4L2
/// device (/dev/videoN) or anything else FFmpeg opens. Cameras are
/// calibrated once from their floor points and cached beside the rig
/// (rig.calib.json); `nadir calibrate` shows the residuals. Files run as
/// fast as they decode (nothing is dropped); --realtime paces them at
/// recorded speed. Live sources connect in the background, are connected
/// again (backoff 0.25 s to 8 s) when they end, break or stay silent
/// longer than --network-timeout-ms, and drop their oldest frames when
/// nadir falls behind, counted in the summary; so does a FIFO or other
/// non-regular file. Ctrl-C (SIGINT) or SIGTERM stops at once, even a
/// silent camera's read: every frame set already decoded is tracked and
/// written, and the exit status is 130 or 143.
///
/// A camera whose calibration `nadir calibrate` flags (exit status 2
/// there) is refused unless --accept-flagged is given.
///
/// Exit status: 0 every camera ran to its end (or --max-frame-sets was
/// reached); 1 an error (named); 3 a camera failed or ended early
/// (truncated, corrupt, colourless, a resolution change: see the
/// summary's last column); 130 / 143 stopped by SIGINT / SIGTERM.
///
/// Pose lines (markers.md): {"t", "frame", "track", "id", "code", "x", "y",
/// "heading", "cameras", "sigma", "coasting"}; x, y in floor metres of the
/// marker centre; sigma the line's 1-sigma position uncertainty, metres; a
/// track that no camera sees coasts for up to 2 s with "cameras": [] and
/// "coasting": true, its sigma growing (lines above --max-sigma withheld).
/// The summary (stderr) gives frames, frame sets/s, time per stage, drops,
/// tracks and latency.
#[derive(Debug, clap::Args)]
#[command(verbatim_doc_comment)]
pub struct Args {
    /// The rig file (JSON or TOML, see docs/spec/rig.md).
    pub rig: PathBuf,
    /// Where pose lines go: a file (.csv for CSV, else JSON lines) or '-' for stdout.
    #[arg(long, short, value_name = "FILE")]
    pub out: Option<PathBuf>,
    /// Append to the --out file instead of truncating it (CSV writes its
    /// header only into an empty file, and refuses one that starts otherwise).
    #[arg(long)]
    pub append: bool,
    /// Rotate the --out file once it holds SIZE (100MB, 1GiB) or has been
    /// open DURATION (10min, 1h): after the frame set that passes the limit
    /// it is renamed <stem>.<UTC time>.<ext> (poses.20261214T103000.123Z.jsonl)
    /// and a new file of the --out name begins, CSV with its header.
    #[arg(long, value_name = "SIZE|DURATION")]
    pub out_rotate: Option<RotateLimit>,
    /// Record every camera frame's observations (its blob table, capture
    /// time, camera) to FILE: `nadir replay RIG FILE` tracks them again,
    /// without the videos, to the same pose lines.
    #[arg(long, value_name = "FILE")]
    pub record: Option<PathBuf>,
    /// Lines whose sigma (1-sigma position uncertainty) is above this many
    /// metres are not written; their tracks go on and are written again
    /// once measured. A robot's controller must not act on a guess.
    /// Default: the rig's site.tracker.max_sigma_m, else 0.25.
    #[arg(long, value_name = "METRES")]
    pub max_sigma: Option<f64>,
    /// Detection backend: cpu (Rust, in each camera's thread), gpu (wgpu
    /// compute shaders, one batch per frame set), auto (a real GPU if there
    /// is one, else cpu: on lavapipe, Mesa's CPU Vulkan, the CPU backend is
    /// 5 to 16 times faster).
    #[arg(long, value_enum, default_value_t = Backend::Auto)]
    pub backend: Backend,
    /// Printed tags (AprilTag, ArUco, QR in the fleet): scan each camera's
    /// whole frame every N frames; in between only around the tags it saw
    /// in the frame before. 1 scans every frame whole (slower; a new tag
    /// is found at once instead of within N frames). Default: the rig's
    /// site.tags.full_scan_every, else 10.
    #[arg(long, value_name = "N")]
    pub tag_full_scan_every: Option<u32>,
    /// Printed tags: find AprilTag and ArUco quads on a frame this many
    /// times smaller: 1 (full resolution), 1.5 or a whole number up to 8;
    /// 2 is about 3 times faster and loses tags under ~20 px. `auto`
    /// chooses per camera: 2 where its fleet's smallest tag is at least
    /// 30 px a side everywhere in its view, 1.5 from 22.5 px, else 1 (the
    /// log says which). Corners are refined at full resolution either way.
    /// Default: the rig's site.tags.decimate, else auto.
    #[arg(long, value_name = "FACTOR", value_parser = parse_decimation)]
    pub tag_decimate: Option<Decimation>,
    /// GPU backend, files: frame sets on the device at once while the next
    /// is assembled (1 to 8; live and --realtime runs always take 1).
    #[arg(long, default_value_t = 3, value_name = "N")]
    pub gpu_sets_in_flight: usize,
    /// Pace file sources at their recorded speed.
    #[arg(long)]
    pub realtime: bool,
    /// Decoder threads per camera (0: FFmpeg decides).
    #[arg(long, default_value_t = 1, value_name = "N")]
    pub decoder_threads: usize,
    /// Decode with H.264's deblocking filter. By default it is skipped: the
    /// decoder runs ~1.7x faster and detection loses nothing measurable
    /// (default scene: recall 99.97 % both ways, mean error 0.34 vs 0.33 cm).
    #[arg(long)]
    pub deblock: bool,
    /// Longest wait for a stalled camera before frame sets go on without it, ms.
    #[arg(long, default_value_t = 500, value_name = "MS")]
    pub stall_timeout_ms: u64,
    /// Network cameras (rtsp://, http://): longest wait to connect or for
    /// the next data before the camera counts as lost and is reconnected, ms.
    #[arg(long, default_value_t = 5000, value_name = "MS")]
    pub network_timeout_ms: u64,
    /// Stop after this many frame sets.
    #[arg(long, value_name = "N")]
    pub max_frame_sets: Option<u64>,
    /// Play file sources over and over, their times running on, until
    /// Ctrl-C (demos, soak tests).
    #[arg(long = "loop")]
    pub loop_files: bool,
    /// Every SECONDS, a status line on stderr: frame sets/s and
    /// decode-to-pose latency p50/p99 over the interval, resident memory,
    /// tracks so far (for long and unattended runs).
    #[arg(long, value_name = "SECONDS")]
    pub status_interval: Option<f64>,
    /// Run with cameras whose calibration `nadir calibrate` flags (a bad
    /// floor point, a high RMS): each is warned about; without this flag
    /// the run refuses them.
    #[arg(long)]
    pub accept_flagged: bool,
    /// Write a Chrome/Perfetto trace of the run (per frame decode and
    /// detect per camera, track and write per frame set) to FILE; open it in
    /// ui.perfetto.dev or chrome://tracing.
    #[arg(long, value_name = "FILE")]
    pub trace: Option<PathBuf>,
    /// Also write the stitched floor view: every camera warped onto the
    /// floor through its calibration, blended across the seams, with each
    /// track's ring, heading arrow, trail and id and the time drawn on, as
    /// H.264 MP4. It runs in a thread of its own and never holds up a pose
    /// line: a view still busy skips a frame set (counted in the summary,
    /// repeated in the video so that its time stays the run's).
    #[arg(long, value_name = "FILE.mp4")]
    pub mosaic: Option<PathBuf>,
    /// Floor metres per pixel of the mosaic view (0.01: 1 cm).
    #[arg(long, default_value_t = 0.01, value_name = "METRES")]
    pub mosaic_scale: f64,
    /// Frames per second of the mosaic view (stream time).
    #[arg(long, default_value_t = 10, value_name = "N")]
    pub mosaic_fps: u32,
    /// Write PNG snapshots of the mosaic view into DIR (with or without
    /// --mosaic), one every --every seconds of stream time.
    #[arg(long, value_name = "DIR")]
    pub snapshot: Option<PathBuf>,
    /// Seconds of stream time between --snapshot pictures.
    #[arg(long, default_value_t = 10.0, value_name = "SECONDS")]
    pub every: f64,
    /// Where the mosaic view warps: auto (the run's GPU if the backend has
    /// a real one, else the CPU), cpu, gpu (the run's, else one of its own;
    /// lavapipe will do, slower than the CPU).
    #[arg(long, value_enum, default_value_t = WarpChoice::Auto, value_name = "WHERE")]
    pub mosaic_warp: WarpChoice,
    /// Draw each camera's footprint border and the seams on the mosaic view.
    #[arg(long)]
    pub mosaic_outlines: bool,
    /// Publish every pose line on nadir/<site>/pose/<id> (its JSON) and
    /// the run's status on nadir/<site>/status once a second (per camera
    /// fps, drops, up or down; latency p50/p99), through zenoh: peer mode
    /// by default, or as --zenoh-config says. `nadir subscribe` prints them.
    #[arg(long)]
    pub publish: bool,
    #[command(flatten)]
    pub net: super::net::NetArgs,
    #[command(flatten)]
    pub web: super::web::WebArgs,
    /// No progress bar.
    #[arg(long, short)]
    pub quiet: bool,
    /// Set by `nadir edge` and `nadir fuse`: the part of the graph to run.
    #[arg(skip)]
    pub node: super::net::Node,
    /// Set by `nadir edge --clock auto`: UNIX time if a camera is live.
    #[arg(skip)]
    pub edge_clock_auto: bool,
    /// Set by `nadir mosaic`: the view alone, every frame set drawn (none
    /// skipped), its tracks drawn if true.
    #[arg(skip)]
    pub view_only: Option<bool>,
}

impl Args {
    /// `nadir run RIG` with every option at its default.
    pub fn defaults(rig: &std::path::Path) -> Self {
        #[derive(clap::Parser)]
        struct Line {
            #[command(flatten)]
            args: Args,
        }
        let line = [std::ffi::OsString::from("nadir"), rig.as_os_str().to_owned()];
        <Line as clap::Parser>::parse_from(line).args
    }

    /// `nadir run`'s arguments for `nadir mosaic`: poses to nowhere, the
    /// view lossless.
    pub fn for_mosaic(mosaic: &super::mosaic::Args) -> Self {
        let mut args = Self::defaults(&mosaic.rig);
        args.out = Some(PathBuf::from("/dev/null"));
        args.mosaic = mosaic.out.clone();
        args.mosaic_scale = mosaic.scale;
        args.mosaic_fps = mosaic.fps;
        args.snapshot = mosaic.snapshot.clone();
        args.every = mosaic.every;
        args.view_only = Some(mosaic.tracks);
        args.mosaic_outlines = mosaic.outlines;
        args.backend = mosaic.backend;
        args.mosaic_warp = mosaic.warp;
        args
    }

    /// The mosaic view these arguments ask for, if any.
    pub fn mosaic_settings(&self) -> anyhow::Result<Option<MosaicSettings>> {
        if self.mosaic.is_none() && self.snapshot.is_none() {
            return Ok(None);
        }
        if !(self.mosaic_scale.is_finite() && self.mosaic_scale > 0.0) {
            anyhow::bail!(
                "--mosaic-scale must be a positive number of metres, got {}",
                self.mosaic_scale
            );
        }
        if self.mosaic_fps == 0 || self.mosaic_fps > 120 {
            anyhow::bail!("--mosaic-fps must be 1 to 120, got {}", self.mosaic_fps);
        }
        if !(self.every.is_finite() && self.every > 0.0) {
            anyhow::bail!("--every must be a positive number of seconds, got {}", self.every);
        }
        Ok(Some(MosaicSettings {
            video: self.mosaic.clone(),
            snapshots: self.snapshot.clone(),
            snapshot_every_s: self.every,
            metres_per_px: self.mosaic_scale,
            fps: self.mosaic_fps,
            overlays: self.view_only.unwrap_or(true),
            lossless: self.view_only.is_some(),
            outlines: self.mosaic_outlines,
            cache_dir: nadir::pipeline::mosaic::cache::default_dir(),
            warp: self.mosaic_warp.into(),
            live: None,
        }))
    }
}

/// Where the mosaic view warps.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum WarpChoice {
    /// The run's GPU if it is a real one, else the CPU.
    Auto,
    /// The CPU.
    Cpu,
    /// A GPU (the run's, else one of its own).
    Gpu,
}

impl From<WarpChoice> for WarpOn {
    fn from(choice: WarpChoice) -> Self {
        match choice {
            WarpChoice::Auto => WarpOn::Auto,
            WarpChoice::Cpu => WarpOn::Cpu,
            WarpChoice::Gpu => WarpOn::Gpu,
        }
    }
}

/// Detection backends.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Backend {
    /// The Rust backend, run in each camera's thread.
    Cpu,
    /// The wgpu compute-shader backend (a Vulkan adapter; lavapipe works).
    Gpu,
    /// A real GPU if there is one, else the CPU backend.
    Auto,
}

impl From<Backend> for BackendChoice {
    fn from(backend: Backend) -> Self {
        match backend {
            Backend::Cpu => BackendChoice::Cpu,
            Backend::Gpu => BackendChoice::Gpu,
            Backend::Auto => BackendChoice::Auto,
        }
    }
}

/// Runs `nadir mosaic` (the arguments from [`Args::for_mosaic`]).
pub fn run_view(args: Args) -> anyhow::Result<ExitCode> {
    run(args)
}

/// Runs `nadir run`.
pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let (stats, _, signal) = run_rig(&args)?;
    Ok(match signal {
        // The shell's convention: 128 + the signal's number.
        Some(signal) => ExitCode::from(128 + signal as u8),
        None if stats.cameras.iter().all(|c| c.end.error().is_none()) => ExitCode::SUCCESS,
        None => ExitCode::from(3),
    })
}

/// Runs a rig as `nadir run` does; returns the stats, the output path and
/// the signal (SIGINT, SIGTERM) that stopped it, if one did.
pub fn run_rig(args: &Args) -> anyhow::Result<(RunStats, Option<PathBuf>, Option<i32>)> {
    if args.tag_full_scan_every == Some(0) {
        anyhow::bail!("--tag-full-scan-every must be at least 1 (got 0)");
    }
    let mut options = PipelineOptions {
        accept_flagged_calibration: args.accept_flagged,
        backend: args.backend.into(),
        ..Default::default()
    };
    site_options(&args.rig, args.max_sigma, &mut options)?;
    // The flags over the site section over the defaults.
    if let Some(every) = args.tag_full_scan_every {
        options.tags.full_scan_every = every;
    }
    if let Some(Decimation(decimate)) = args.tag_decimate {
        options.tags.decimate = decimate;
    }
    let mut pipeline = Pipeline::open(&args.rig, options)?;
    if let Some(path) = &args.record {
        pipeline.record_to(nadir::pipeline::wire::RecordWriter::create(path)?);
    }
    let mut network = super::net::Network::open(args, &mut pipeline)?;
    let web = super::web::Web::open(args, &pipeline)?;
    let sources = pipeline.sources();
    let format = PoseWriter::format_for(args.out.as_ref());
    let sink_options = SinkOptions { append: args.append, rotate: args.out_rotate };
    let mut sink = PoseWriter::open(args.out.as_deref(), format, &sink_options)?;
    network.attach(&mut sink);
    web.attach(&mut sink);
    let options = RunOptions {
        realtime: args.realtime,
        source: SourceOptions {
            decoder_threads: args.decoder_threads,
            skip_loop_filter: !args.deblock,
            network_timeout: Duration::from_millis(args.network_timeout_ms),
            ..SourceOptions::default()
        },
        stall_timeout: Duration::from_millis(args.stall_timeout_ms),
        max_frame_sets: args.max_frame_sets,
        gpu_sets_in_flight: args.gpu_sets_in_flight,
        loop_files: args.loop_files,
        mosaic: web.mosaic(args.mosaic_settings()?),
        only_cameras: network.only_cameras(),
        wall_clock: network.wall_clock(),
        ..RunOptions::default()
    };
    if let Some(seconds) = args.status_interval {
        if !(seconds.is_finite() && seconds > 0.0) {
            anyhow::bail!("--status-interval must be a positive number of seconds, got {seconds}");
        }
    }
    let mut interval_status = args.status_interval.map(IntervalStatus::new);
    let stop = Arc::new(AtomicBool::new(false));
    // Which signal stopped the run, for the exit status. A second signal
    // while draining is ignored: the drain is short and bounded.
    let signal = Arc::new(AtomicUsize::new(0));
    for number in [SIGINT, SIGTERM] {
        signal_hook::flag::register(number, stop.clone())
            .and_then(|_| {
                signal_hook::flag::register_usize(number, signal.clone(), number as usize)
            })
            .context("installing the signal handlers")?;
    }

    let here = |camera: usize| options.only_cameras.as_ref().is_none_or(|c| c.contains(&camera));
    let live = matches!(args.node, super::net::Node::Fuse { .. })
        || sources.iter().enumerate().any(|(c, (_, video))| here(c) && runner::streams_live(video));
    // Pose lines on stdout must stay clean: no bar then, unless live (the
    // status line goes to stderr, which a terminal shows apart).
    let bar = if args.quiet || (args.out.is_none() && !live) {
        ProgressBar::hidden()
    } else {
        let template = if live {
            "{spinner} {pos} frame sets, {elapsed}: {msg}"
        } else {
            "{spinner} {pos} frame sets, {per_sec}, t = {msg} s, {elapsed}"
        };
        let bar = ProgressBar::with_draw_target(None, indicatif::ProgressDrawTarget::stderr());
        bar.set_style(
            ProgressStyle::with_template(template)
                .unwrap_or_else(|_| ProgressStyle::default_spinner()),
        );
        bar
    };
    let mut status = LiveStatus::default();
    let remote = network.take_remote();
    let progress = |p: runner::Progress<'_>| {
        network.progress(&p);
        web.progress(&p);
        bar.set_position(p.frame_sets);
        if let Some(line) = interval_status.as_mut().and_then(|s| s.update(&p)) {
            bar.suspend(|| eprintln!("{line}"));
        }
        if live {
            if let Some(line) = status.update(&p) {
                bar.set_message(line);
            }
        } else if p.frame_sets % 16 == 0 {
            bar.set_message(format!("{:.1}", p.t_s));
        }
    };
    let stats =
        super::net::run_node(remote, &mut pipeline, &sources, &mut sink, &options, stop, progress)
            .with_context(|| format!("running {}", args.rig.display()))?;
    bar.finish_and_clear();
    let recorded = pipeline.finish_record()?;
    let signal = match signal.load(Ordering::Relaxed) {
        0 => None,
        number => Some(number as i32),
    };
    let command = match args.node {
        super::net::Node::Whole => "nadir run",
        super::net::Node::Edge { .. } => "nadir edge",
        super::net::Node::Fuse { .. } => "nadir fuse",
    };
    print_summary(command, &stats, signal, options.only_cameras.as_deref());
    network.finish(&stats);
    web.finish();
    if let (Some((messages, bytes)), Some(path)) = (recorded, &args.record) {
        eprintln!(
            "  recorded {messages} observations to {} ({bytes} bytes, {:.0} per table)",
            path.display(),
            bytes as f64 / messages.max(1) as f64
        );
    }
    Ok((stats, args.out.clone(), signal))
}

/// Puts the rig's site section into `options`, then `--max-sigma` if given.
pub fn site_options(
    rig: &std::path::Path,
    max_sigma: Option<f64>,
    options: &mut PipelineOptions,
) -> anyhow::Result<()> {
    nadir::pipeline::site::SiteConfig::load(rig)?.apply(options);
    if let Some(max_sigma) = max_sigma {
        if !(max_sigma.is_finite() && max_sigma > 0.0) {
            anyhow::bail!("--max-sigma must be a positive number of metres, got {max_sigma}");
        }
        options.tracker.max_sigma_m = max_sigma;
    }
    Ok(())
}

/// The status line of `--status-interval`: figures over the interval.
struct IntervalStatus {
    interval: Duration,
    started: std::time::Instant,
    since: std::time::Instant,
    sets_then: u64,
    latency: runner::LatencyHistogram,
}

impl IntervalStatus {
    fn new(seconds: f64) -> Self {
        let now = std::time::Instant::now();
        Self {
            interval: Duration::from_secs_f64(seconds),
            started: now,
            since: now,
            sets_then: 0,
            latency: runner::LatencyHistogram::default(),
        }
    }

    fn update(&mut self, progress: &runner::Progress<'_>) -> Option<String> {
        if let Some(latency_s) = progress.latency_s {
            self.latency.record(Duration::from_secs_f64(latency_s));
        }
        let now = std::time::Instant::now();
        let elapsed = now - self.since;
        if elapsed < self.interval {
            return None;
        }
        let ms =
            |p: f64| self.latency.percentile_s(p).map_or("-".into(), |s| format!("{:.1}", 1e3 * s));
        let rss = resident_memory_mb().map_or("-".into(), |mb| format!("{mb:.1}"));
        let line = format!(
            "nadir run: status at {:.0} s: {:.1} frame sets/s, latency p50 {} ms, p99 {} ms, resident {rss} MB, {} frame sets",
            (now - self.started).as_secs_f64(),
            (progress.frame_sets - self.sets_then) as f64 / elapsed.as_secs_f64(),
            ms(50.0),
            ms(99.0),
            progress.frame_sets,
        );
        self.since = now;
        self.sets_then = progress.frame_sets;
        self.latency.clear();
        Some(line)
    }
}

/// This process's resident memory, MB (Linux: /proc/self/status).
fn resident_memory_mb() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmRSS:"))?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb / 1024.0)
}

/// The live status line: per camera fps and drops over the last second,
/// and the latest decode-to-pose latency.
#[derive(Default)]
struct LiveStatus {
    since: Option<std::time::Instant>,
    frames_then: Vec<u64>,
}

impl LiveStatus {
    fn update(&mut self, progress: &runner::Progress<'_>) -> Option<String> {
        let now = std::time::Instant::now();
        let since = *self.since.get_or_insert(now);
        let elapsed_s = (now - since).as_secs_f64();
        if elapsed_s < 1.0 && !self.frames_then.is_empty() {
            return None;
        }
        self.frames_then.resize(progress.cameras.len(), 0);
        let cameras: Vec<String> = progress
            .cameras
            .iter()
            .zip(&mut self.frames_then)
            .map(|(camera, then)| {
                let fps = (camera.frames - *then) as f64 / elapsed_s.max(1e-3);
                *then = camera.frames;
                format!("{} {:.1} fps, {} dropped", camera.name, fps, camera.dropped)
            })
            .collect();
        self.since = Some(now);
        let latency = progress.latency_s.map_or("-".into(), |s| format!("{:.0} ms", 1e3 * s));
        Some(format!("{} | latency {latency}", cameras.join(" | ")))
    }
}

fn print_summary(
    command: &str,
    stats: &RunStats,
    signal: Option<i32>,
    only_cameras: Option<&[usize]>,
) {
    let stopped_by = match signal {
        Some(SIGINT) => ", interrupted (SIGINT)",
        Some(_) => ", interrupted (SIGTERM)",
        None if stats.stopped => ", stopped at --max-frame-sets",
        None => "",
    };
    let sets_per_s = stats.frame_sets as f64 / stats.wall_s.max(1e-9);
    let frames: u64 = stats.cameras.iter().map(|c| c.frames).sum();
    eprintln!(
        "{command}: {} frame sets in {:.2} s ({:.1} sets/s, {:.1} camera frames/s), {} pose lines, {} track{}{stopped_by}",
        stats.frame_sets,
        stats.wall_s,
        sets_per_s,
        frames as f64 / stats.wall_s.max(1e-9),
        stats.pose_lines,
        stats.tracks,
        if stats.tracks == 1 { "" } else { "s" },
    );
    eprintln!(
        "  camera      frames  dropped  missed sets  decode ms/frame  detect ms/frame  tag scatter px  ended"
    );
    for (index, camera) in stats.cameras.iter().enumerate() {
        if only_cameras.is_some_and(|here| !here.contains(&index)) {
            continue;
        }
        let per = |s: f64| 1e3 * s / camera.frames.max(1) as f64;
        let scatter = camera.tag_scatter_px.map_or("-".to_string(), |px| format!("{px:.3}"));
        eprintln!(
            "  {:<10} {:>7} {:>8} {:>12} {:>16.3} {:>16.3} {:>15}  {}",
            camera.name,
            camera.frames,
            camera.dropped,
            camera.missed_sets,
            per(camera.decode_s),
            per(camera.detect_s),
            scatter,
            match &camera.end {
                CameraEnd::EndOfStream => "at end of stream",
                CameraEnd::Failed(why) => why,
                CameraEnd::Stopped if signal.is_some() => "interrupted",
                CameraEnd::Stopped => "stopped",
            },
        );
    }
    if stats.out_of_order > 0 {
        eprintln!("  {} frames dropped for arriving after a later frame set", stats.out_of_order);
    }
    if stats.withheld_lines > 0 {
        eprintln!(
            "  {} pose lines withheld: sigma above --max-sigma (their tracks went on)",
            stats.withheld_lines
        );
    }
    let latency = |p: f64| {
        stats.latency_percentile_s(p).map_or("-".to_string(), |s| format!("{:.1}", 1e3 * s))
    };
    eprintln!(
        "  tracking {:.3} ms per frame set; decode-to-pose latency p50 {} ms, p99 {} ms",
        1e3 * stats.track_s / stats.frame_sets.max(1) as f64,
        latency(50.0),
        latency(99.0),
    );
    if let Some(mosaic) = &stats.mosaic {
        let per = |s: f64| 1e3 * s / mosaic.drawn.max(1) as f64;
        eprintln!(
            "  mosaic view: {} video frames, {} snapshots, {} due frame sets skipped (view busy, or faster than real time); {} drawn: warp {:.1} ms ({}, table {}), overlays {:.1} ms, encoding {:.1} ms each",
            mosaic.frames,
            mosaic.snapshots,
            mosaic.dropped,
            mosaic.drawn,
            per(mosaic.warp_s),
            if mosaic.gpu_warps == mosaic.drawn && mosaic.drawn > 0 {
                "gpu".to_string()
            } else if mosaic.gpu_warps > 0 {
                format!("{} on the gpu, then cpu", mosaic.gpu_warps)
            } else {
                "cpu".to_string()
            },
            if mosaic.table_cached { "cached" } else { "built" },
            per(mosaic.draw_s),
            per(mosaic.encode_s)
        );
    }
}

/// `--tag-decimate`: a factor, or `None` for `auto`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Decimation(pub Option<f32>);

fn parse_decimation(text: &str) -> Result<Decimation, String> {
    if text == "auto" {
        return Ok(Decimation(None));
    }
    let factor: f32 =
        text.parse().map_err(|_| format!("{text:?} is neither `auto` nor a number"))?;
    if nadir::pipeline::detect::is_tag_decimation(f64::from(factor)) {
        Ok(Decimation(Some(factor)))
    } else {
        Err(format!("{text} is not 1.5 or a whole number from 1 to 8 (or `auto`)"))
    }
}
