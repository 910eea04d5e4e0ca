//! The web side of `nadir run --web` and `nadir view` (feature `web`): the
//! page, its stream, `/metrics` and `/healthz` (nadir_pipeline::web).

use std::path::PathBuf;
use std::process::ExitCode;

use nadir::pipeline::engine::Pipeline;
use nadir::pipeline::mosaic::view::MosaicSettings;
use nadir::pipeline::runner::Progress;
use nadir::pipeline::sink::PoseWriter;

/// The options of `nadir run` for the web view.
#[derive(Debug, Clone, clap::Args)]
pub struct WebArgs {
    /// Serve the live view (a page in the browser: the floor to scale, the
    /// mosaic behind it, every track, the cameras' footprints and health,
    /// the run's figures), /metrics (Prometheus) and /healthz on ADDR
    /// (default 127.0.0.1:8080, this machine only; port 0 picks a free
    /// one). An address beyond this machine (0.0.0.0, a LAN address) needs
    /// a bearer token: --web-token, else one is generated and printed.
    #[arg(long, value_name = "ADDR", num_args = 0..=1, require_equals = false,
          default_missing_value = "127.0.0.1:8080")]
    pub web: Option<String>,
    /// The bearer token the web view asks for (at least 16 characters;
    /// `Authorization: Bearer TOKEN`, or ?token=TOKEN in the page's URL).
    #[arg(long, value_name = "TOKEN", env = "NADIR_WEB_TOKEN", hide_env_values = true)]
    pub web_token: Option<String>,
    /// Keep serving the web view this many seconds after the run ends.
    #[arg(long, value_name = "SECONDS", default_value_t = 0.0)]
    pub web_linger: f64,
}

/// See an earlier run again in the browser: its pose lines, and its mosaic video.
///
///   nadir view DIR/rig.json --poses poses.jsonl
///   nadir view DIR/rig.json --poses poses.jsonl --mosaic floor.mp4 --web 127.0.0.1:8081
///
/// Serves the page of `nadir run --web` with the recorded frame sets:
/// play, pause and a time slider; frame sets at their stream time. The
/// cameras' footprints come from the rig. A mosaic video (`nadir run
/// --mosaic`) is shown behind the tracks, its frame k at the first frame
/// set's time + k / fps. Ctrl-C ends it.
#[derive(Debug, clap::Args)]
#[command(verbatim_doc_comment)]
pub struct ViewArgs {
    /// The rig file of the run.
    pub rig: PathBuf,
    /// The run's pose lines (JSON lines, as `nadir run --out` writes).
    #[arg(long, value_name = "FILE")]
    pub poses: PathBuf,
    /// The run's mosaic video (`nadir run --mosaic`), if any.
    #[arg(long, value_name = "FILE.mp4")]
    pub mosaic: Option<PathBuf>,
    /// Floor metres per pixel the mosaic video was made at (`--mosaic-scale`).
    #[arg(long, default_value_t = 0.01, value_name = "METRES")]
    pub mosaic_scale: f64,
    /// Where to serve, as `nadir run --web`.
    #[arg(long, value_name = "ADDR", default_value = "127.0.0.1:8080")]
    pub web: String,
    /// As `nadir run --web-token`.
    #[arg(long, value_name = "TOKEN", env = "NADIR_WEB_TOKEN", hide_env_values = true)]
    pub web_token: Option<String>,
    /// Stop after this many seconds (tests, screenshots); default: at Ctrl-C.
    #[arg(long, value_name = "SECONDS")]
    pub for_seconds: Option<f64>,
}

#[cfg(not(feature = "web"))]
mod imp {
    use super::*;

    /// Without the feature: nothing, and `--web` is refused.
    pub struct Web;

    impl Web {
        pub fn open(args: &super::super::run::Args, _: &Pipeline) -> anyhow::Result<Self> {
            if args.web.web.is_some() {
                anyhow::bail!("--web: this nadir was built without the `web` feature");
            }
            Ok(Self)
        }
        pub fn attach(&self, _: &mut PoseWriter) {}
        pub fn progress(&self, _: &Progress<'_>) {}
        pub fn mosaic(&self, settings: Option<MosaicSettings>) -> Option<MosaicSettings> {
            settings
        }
        pub fn finish(self) {}
    }

    pub fn view(_: ViewArgs) -> anyhow::Result<ExitCode> {
        anyhow::bail!("nadir view: this nadir was built without the `web` feature")
    }
}

#[cfg(feature = "web")]
mod imp {
    use std::net::SocketAddr;
    use std::time::Duration;

    use anyhow::Context as _;
    use nadir::pipeline::mosaic::view::LiveMosaic;
    use nadir::pipeline::web::{Mode, ReplayFrame, Scene, WebOptions, WebServer};
    use nadir::stitching::footprint::FloorBox;
    use nadir::stitching::FloorPoint;

    use super::*;

    /// The floor drawn when no camera has a footprint (no camera_info).
    /// The fleet of the rig at `path` for the page's marker outlines (the
    /// pipeline has read it already; a second read cannot fail differently,
    /// and if it did the page draws rings).
    fn fleet_of(path: &std::path::Path) -> Vec<nadir::stitching::rig::Robot> {
        nadir::stitching::rig::Rig::load(path).map(|rig| rig.fleet).unwrap_or_default()
    }

    fn fallback_floor() -> FloorBox {
        FloorBox { min: FloorPoint::new(-1.0, -1.0), max: FloorPoint::new(6.0, 6.0) }
    }

    /// The address and token from the command line; a token generated
    /// (and printed by the caller) where one is due and not given.
    fn options(what: &str, addr: &str, token: Option<&str>) -> anyhow::Result<(WebOptions, bool)> {
        let addr: SocketAddr = addr.parse().with_context(|| {
            format!("{what}: {addr:?} is not an address (HOST:PORT, e.g. 127.0.0.1:8080); put --web after the rig, or write --web=ADDR")
        })?;
        let (token, generated) = match token {
            Some(token) => (Some(token.to_string()), false),
            None if WebOptions::needs_token(&addr) => (Some(generate_token()?), true),
            None => (None, false),
        };
        Ok((WebOptions { addr, token }, generated))
    }

    /// 128 random bits, hex.
    fn generate_token() -> anyhow::Result<String> {
        use std::io::Read as _;
        let mut bytes = [0u8; 16];
        std::fs::File::open("/dev/urandom")
            .and_then(|mut f| f.read_exact(&mut bytes))
            .context("generating a web token from /dev/urandom (or give --web-token)")?;
        Ok(bytes.iter().map(|b| format!("{b:02x}")).collect())
    }

    fn announce(command: &str, server: &WebServer, options: &WebOptions, generated: bool) {
        let host = server.local_addr();
        let any =
            if host.ip().is_unspecified() { " (on any of this machine's addresses)" } else { "" };
        match (&options.token, generated) {
            (Some(token), true) => eprintln!(
                "{command}: web view at http://{host}/?token={token}{any}; the token was generated: --web-token chooses it"
            ),
            (Some(_), false) => {
                eprintln!("{command}: web view at http://{host}/?token=<your --web-token>{any}")
            }
            (None, _) => eprintln!("{command}: web view at http://{host}/{any}"),
        }
    }

    /// The web view of a run, if asked for.
    pub struct Web {
        server: Option<WebServer>,
        live: Option<LiveMosaic>,
        linger: Duration,
        metres_per_px: f64,
        warp: nadir::pipeline::mosaic::view::WarpOn,
    }

    impl Web {
        /// Starts the server if `--web` is given.
        pub fn open(args: &super::super::run::Args, pipeline: &Pipeline) -> anyhow::Result<Self> {
            let Some(addr) = &args.web.web else {
                return Ok(Self {
                    server: None,
                    live: None,
                    linger: Duration::ZERO,
                    metres_per_px: args.mosaic_scale,
                    warp: args.mosaic_warp.into(),
                });
            };
            let linger = Duration::try_from_secs_f64(args.web.web_linger).map_err(|_| {
                anyhow::anyhow!(
                    "--web-linger must be zero or a positive number of seconds, got {}",
                    args.web.web_linger
                )
            })?;
            let (options, generated) = options("--web", addr, args.web.web_token.as_deref())?;
            let names = pipeline.camera_names().to_vec();
            let cameras = match pipeline.mosaic_cameras() {
                Ok(cameras) => cameras,
                Err(e) => {
                    tracing::warn!("web view: no mosaic picture and no footprints: {e}");
                    Vec::new()
                }
            };
            let scene = Scene::new(
                &args.rig.display().to_string(),
                &names,
                &cameras,
                args.mosaic_scale,
                fallback_floor(),
            )?
            .with_fleet(&fleet_of(&args.rig));
            let live = (!cameras.is_empty()).then(LiveMosaic::default);
            let server =
                WebServer::start(&options, scene, Mode::Live { names, mosaic: live.clone() })?;
            announce("nadir run", &server, &options, generated);
            Ok(Self {
                server: Some(server),
                live,
                linger,
                metres_per_px: args.mosaic_scale,
                warp: args.mosaic_warp.into(),
            })
        }

        /// Hands the pose lines to the pages.
        pub fn attach(&self, sink: &mut PoseWriter) {
            if let Some(server) = &self.server {
                sink.add_tap(server.pose_tap());
            }
        }

        /// Takes the run's progress (the cameras' health, the figures).
        pub fn progress(&self, progress: &Progress<'_>) {
            if let Some(server) = &self.server {
                server.progress(progress);
            }
        }

        /// The run's mosaic settings with the live picture added: the
        /// view asked for, or one for the page alone (4 pictures a second,
        /// no tracks drawn: the page draws them).
        pub fn mosaic(&self, settings: Option<MosaicSettings>) -> Option<MosaicSettings> {
            let Some(live) = &self.live else { return settings };
            let mut settings = settings.unwrap_or_else(|| MosaicSettings {
                fps: 4,
                overlays: false,
                metres_per_px: self.metres_per_px,
                warp: self.warp,
                cache_dir: nadir::pipeline::mosaic::cache::default_dir(),
                ..MosaicSettings::default()
            });
            settings.live = Some(live.clone());
            Some(settings)
        }

        /// After the run: the pages are told, the server lingers if asked, then stops.
        pub fn finish(self) {
            if let Some(server) = self.server {
                let (clients, dropped) = (server.clients(), server.dropped_messages());
                if dropped > 0 {
                    eprintln!(
                        "  web view: {dropped} messages dropped for pages too slow to take them"
                    );
                }
                if !self.linger.is_zero() {
                    eprintln!(
                        "  web view: serving {:.0} s more ({clients} pages open)",
                        self.linger.as_secs_f64()
                    );
                }
                server.finish(self.linger);
            }
        }
    }

    /// Runs `nadir view`.
    pub fn view(args: ViewArgs) -> anyhow::Result<ExitCode> {
        let (options, generated) = options("--web", &args.web, args.web_token.as_deref())?;
        let frames = read_poses(&args.poses)?;
        let pipeline = Pipeline::open(
            &args.rig,
            nadir::pipeline::engine::PipelineOptions {
                backend: nadir::pipeline::detect::BackendChoice::Cpu,
                accept_flagged_calibration: true,
                ..Default::default()
            },
        )?;
        let names = pipeline.camera_names().to_vec();
        let cameras = pipeline.mosaic_cameras().unwrap_or_else(|e| {
            tracing::warn!("nadir view: no footprints: {e}");
            Vec::new()
        });
        let scene = Scene::new(
            &args.poses.display().to_string(),
            &names,
            &cameras,
            args.mosaic_scale,
            fallback_floor(),
        )?
        .with_fleet(&fleet_of(&args.rig));
        let first_t = frames.first().map_or(0.0, |f| f.t);
        let pictures = match &args.mosaic {
            Some(video) => mosaic_pictures(video, first_t)?,
            None => Vec::new(),
        };
        let (frame_count, picture_count) = (frames.len(), pictures.len());
        let server = WebServer::start(&options, scene, Mode::Replay { frames, pictures })?;
        announce("nadir view", &server, &options, generated);
        eprintln!("  {frame_count} frame sets, {picture_count} mosaic pictures");
        let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        for number in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
            signal_hook::flag::register(number, stop.clone())
                .context("installing the signal handlers")?;
        }
        let started = std::time::Instant::now();
        while !stop.load(std::sync::atomic::Ordering::Relaxed)
            && args.for_seconds.is_none_or(|s| started.elapsed().as_secs_f64() < s)
        {
            std::thread::sleep(Duration::from_millis(100));
        }
        server.finish(Duration::ZERO);
        Ok(ExitCode::SUCCESS)
    }

    /// A pose file's lines grouped by frame set, in file order.
    fn read_poses(path: &std::path::Path) -> anyhow::Result<Vec<ReplayFrame>> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("--poses: reading {}", path.display()))?;
        let mut frames: Vec<ReplayFrame> = Vec::new();
        for (number, line) in text.lines().enumerate() {
            if line.trim().is_empty() {
                continue;
            }
            let at = || format!("--poses: {} line {}", path.display(), number + 1);
            let value: serde_json::Value = serde_json::from_str(line)
                .with_context(|| format!("{}: not a JSON pose line", at()))?;
            let (Some(t), Some(frame)) = (
                value.get("t").and_then(|t| t.as_f64()),
                value.get("frame").and_then(|f| f.as_u64()),
            ) else {
                anyhow::bail!("{}: a pose line needs a numeric \"t\" and \"frame\"", at());
            };
            for field in ["x", "y"] {
                if !value.get(field).is_some_and(|v| v.is_f64() || v.is_i64() || v.is_u64()) {
                    anyhow::bail!("{}: {field:?} must be a number", at());
                }
            }
            match frames.last_mut() {
                Some(last) if last.frame == frame => last.lines.push(value),
                _ => frames.push(ReplayFrame { t, frame, lines: vec![value] }),
            }
        }
        if frames.is_empty() {
            anyhow::bail!("--poses: {} holds no pose line", path.display());
        }
        Ok(frames)
    }

    /// The mosaic video's frames as JPEGs with their stream times (frame k
    /// at `first_t + k / fps`), at most 4 a second (what the page shows).
    fn mosaic_pictures(
        video: &std::path::Path,
        first_t: f64,
    ) -> anyhow::Result<Vec<(f64, Vec<u8>)>> {
        use nadir::pipeline::ingest::{SourceOptions, VideoSource};
        let name = video.display().to_string();
        let mut source = VideoSource::open("mosaic", &name, &SourceOptions::default())
            .with_context(|| format!("--mosaic {name}"))?;
        let mut pictures: Vec<(f64, Vec<u8>)> = Vec::new();
        let mut first_pts: Option<f64> = None;
        while let Some(frame) = source.next_frame().with_context(|| format!("--mosaic {name}"))? {
            let pts = frame.t_s;
            let first = *first_pts.get_or_insert(pts);
            let t = first_t + (pts - first);
            if pictures.last().is_some_and(|(last, _)| t - last < 0.25 - 1e-6) {
                continue;
            }
            let mut image = nadir::pipeline::frame::OwnedYuvFrame::filled(0, 0, [0; 3]);
            image.copy_from(&frame.as_yuv());
            let jpeg = nadir::pipeline::web::encode_jpeg(&image)
                .map_err(|e| anyhow::anyhow!("--mosaic {name}: {e}"))?;
            pictures.push((t, jpeg));
        }
        Ok(pictures)
    }
}

pub use imp::*;
