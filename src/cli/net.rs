//! The network side of `nadir run --publish`, and the `nadir edge`,
//! `nadir fuse` and `nadir subscribe` nodes: the run's own graph, split
//! across processes by zenoh (feature `zenoh`).

use std::path::PathBuf;
use std::process::ExitCode;

use nadir::pipeline::engine::Pipeline;
use nadir::pipeline::runner::{self, Progress, RunOptions, RunStats};
use nadir::pipeline::sink::PoseWriter;

use super::run::{self as run_cli, Backend};

/// The network options every node shares.
#[derive(Debug, Clone, clap::Args)]
pub struct NetArgs {
    /// The site: every key is under nadir/<SITE>/ (letters, digits, - _ .).
    #[arg(long, default_value = "default", value_name = "NAME", env = "NADIR_SITE")]
    pub site: String,
    /// A zenoh configuration file (JSON5): mode, routers to connect to,
    /// endpoints to listen on, user/password, access control (README,
    /// "Network"). Without one: peer mode, peers found by multicast.
    #[arg(long, value_name = "FILE", env = "NADIR_ZENOH_CONFIG")]
    pub zenoh_config: Option<PathBuf>,
}

/// What a run is, in the graph decode -> detection -> fusion and tracking
/// -> sinks.
#[derive(Debug, Clone, Default, PartialEq)]
pub enum Node {
    /// All of it in this process (`nadir run`).
    #[default]
    Whole,
    /// Decode and detection of these cameras, observations published
    /// (`nadir edge`).
    Edge {
        /// The cameras' names.
        cameras: Vec<String>,
        /// The run's clock is UNIX time.
        wall_clock: bool,
    },
    /// Fusion and tracking of published observations (`nadir fuse`).
    Fuse {
        /// Longest wait at the start for every camera's first observation.
        startup_wait_s: f64,
    },
}

/// Run ingest and detection for some of a rig's cameras; publish their observations.
///
///   nadir edge rig.json --cameras cam0,cam1     on the machine of cam0 and cam1
///   nadir edge rig.json --cameras cam2,cam3     on another
///   nadir fuse rig.json --out poses.jsonl       anywhere on the network
///
/// Each camera's blob tables (nadir's wire format, a few hundred bytes a
/// frame) go out on nadir/<site>/obs/<camera>, stamped with the camera's
/// own capture time; a liveliness token nadir/<site>/alive/<camera> lives
/// as long as this process, so that the fuse node sees the cameras go down
/// within a second however it ends. A camera whose file ends is announced
/// on nadir/<site>/end/<camera>. Nothing is tracked here.
///
/// Clocks: frame sets are assembled by the capture times of the edge
/// nodes' cameras, so they must share a clock. Files recorded on a common
/// clock share their PTS (--clock stream); live cameras (and files played
/// --realtime as if live, with --clock wall) are stamped with UNIX time
/// (keep the machines' clocks in step with NTP or PTP). auto: wall if a
/// camera of this node is live, else stream.
#[derive(Debug, clap::Args)]
#[command(verbatim_doc_comment)]
pub struct EdgeArgs {
    /// The rig file (the same one as the fuse node's).
    pub rig: PathBuf,
    /// The cameras this node runs, by name, comma-separated.
    #[arg(long, value_delimiter = ',', required = true, value_name = "NAMES")]
    pub cameras: Vec<String>,
    #[command(flatten)]
    pub net: NetArgs,
    /// The clock the capture times are on: auto, stream (PTS), wall (UNIX time).
    #[arg(long, value_enum, default_value_t = Clock::Auto)]
    pub clock: Clock,
    /// Detection backend, as for `nadir run`.
    #[arg(long, value_enum, default_value_t = Backend::Auto)]
    pub backend: Backend,
    /// Pace file sources at their recorded speed (as live cameras would
    /// deliver; the fuse node drops what it cannot take).
    #[arg(long)]
    pub realtime: bool,
    /// Play file sources over and over, as `nadir run --loop`.
    #[arg(long = "loop")]
    pub loop_files: bool,
    /// Stop after this many frame sets.
    #[arg(long, value_name = "N")]
    pub max_frame_sets: Option<u64>,
    /// Decoder threads per camera (0: FFmpeg decides).
    #[arg(long, default_value_t = 1, value_name = "N")]
    pub decoder_threads: usize,
    /// No progress bar.
    #[arg(long, short)]
    pub quiet: bool,
}

/// Where capture times come from on an edge node.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Clock {
    /// wall if any of the node's cameras is live, else stream.
    Auto,
    /// The sources' own times (files: PTS).
    Stream,
    /// UNIX time.
    Wall,
}

/// Fuse the observations of every camera's edge node: track, publish and write poses.
///
///   nadir fuse rig.json --out poses.jsonl
///
/// Subscribes to nadir/<site>/obs/<camera> for each camera of its rig (a
/// fuse node of one zone of a site hears only that zone's cameras) and assembles frame sets by the
/// cameras' capture times, as `nadir run` does with its own cameras; the
/// poses go to --out (or stdout) and to nadir/<site>/pose/<id>, the status
/// to nadir/<site>/status once a second. A camera whose edge node vanishes
/// (its liveliness token goes) is reported down at once, and frame sets go
/// on without it after --stall-timeout-ms; when its node comes back it is
/// taken in again. Messages that do not decode, are of another format
/// version, name another camera than their key or hold an impossible
/// table are counted and dropped.
///
/// It starts once every camera has sent its first observation (or after
/// --startup-wait), and ends when every camera's stream has ended (their
/// edge nodes say so), at --max-frame-sets, or on Ctrl-C / SIGTERM.
#[derive(Debug, clap::Args)]
#[command(verbatim_doc_comment)]
pub struct FuseArgs {
    /// The rig file (the same one as the edge nodes').
    pub rig: PathBuf,
    /// Where pose lines go: a file (.csv for CSV, else JSON lines) or '-' for stdout.
    #[arg(long, short, value_name = "FILE")]
    pub out: Option<PathBuf>,
    #[command(flatten)]
    pub net: NetArgs,
    /// Do not publish the poses and the status (write them only).
    #[arg(long)]
    pub no_publish: bool,
    /// Record the observations tracked, as `nadir run --record`.
    #[arg(long, value_name = "FILE")]
    pub record: Option<PathBuf>,
    /// As `nadir run --max-sigma`.
    #[arg(long, value_name = "METRES")]
    pub max_sigma: Option<f64>,
    /// Longest wait for a camera's observation before a frame set goes on
    /// without it, ms (the network's jitter and the edge nodes' skew).
    #[arg(long, default_value_t = 500, value_name = "MS")]
    pub stall_timeout_ms: u64,
    /// Longest wait at the start for every camera's first observation, seconds.
    #[arg(long, default_value_t = 10.0, value_name = "SECONDS")]
    pub startup_wait: f64,
    /// Stop after this many frame sets.
    #[arg(long, value_name = "N")]
    pub max_frame_sets: Option<u64>,
    /// As `nadir run --status-interval`.
    #[arg(long, value_name = "SECONDS")]
    pub status_interval: Option<f64>,
    /// No progress bar.
    #[arg(long, short)]
    pub quiet: bool,
}

/// Print a site's poses (and status) from the network, one JSON line each.
///
///   nadir subscribe                 every pose of site "default"
///   nadir subscribe --status        and the status, once a second
///
/// Lines go to stdout as they arrive; with --with-keys each is prefixed by
/// its key and a tab.
#[derive(Debug, clap::Args)]
#[command(verbatim_doc_comment)]
pub struct SubscribeArgs {
    #[command(flatten)]
    pub net: NetArgs,
    /// Print the status messages too.
    #[arg(long)]
    pub status: bool,
    /// Prefix each line by its key and a tab.
    #[arg(long)]
    pub with_keys: bool,
    /// Stop after this many lines.
    #[arg(long, value_name = "N")]
    pub count: Option<u64>,
    /// Stop after this many seconds.
    #[arg(long, value_name = "SECONDS")]
    pub timeout: Option<f64>,
}

/// Runs `nadir edge`.
pub fn edge(args: EdgeArgs) -> anyhow::Result<ExitCode> {
    let mut run = run_cli::Args::defaults(&args.rig);
    run.out = Some(PathBuf::from("/dev/null"));
    run.net = args.net.clone();
    run.backend = args.backend;
    run.realtime = args.realtime;
    run.loop_files = args.loop_files;
    run.max_frame_sets = args.max_frame_sets;
    run.decoder_threads = args.decoder_threads;
    run.quiet = args.quiet;
    run.node = Node::Edge { cameras: args.cameras.clone(), wall_clock: args.clock == Clock::Wall };
    run.edge_clock_auto = args.clock == Clock::Auto;
    run_cli::run(run)
}

/// Runs `nadir fuse`.
pub fn fuse(args: FuseArgs) -> anyhow::Result<ExitCode> {
    if !(0.0..=86_400.0).contains(&args.startup_wait) {
        anyhow::bail!("--startup-wait must be 0 to 86400 seconds, got {}", args.startup_wait);
    }
    let mut run = run_cli::Args::defaults(&args.rig);
    run.out = args.out.clone();
    run.net = args.net.clone();
    run.publish = !args.no_publish;
    run.record = args.record.clone();
    run.max_sigma = args.max_sigma;
    run.stall_timeout_ms = args.stall_timeout_ms;
    run.max_frame_sets = args.max_frame_sets;
    run.status_interval = args.status_interval;
    run.quiet = args.quiet;
    run.node = Node::Fuse { startup_wait_s: args.startup_wait };
    run_cli::run(run)
}

#[cfg(feature = "zenoh")]
pub use with_zenoh::{run_node, subscribe, Network};

#[cfg(not(feature = "zenoh"))]
pub use without_zenoh::{run_node, subscribe, Network};

#[cfg(not(feature = "zenoh"))]
mod without_zenoh {
    use super::*;

    /// Without the `zenoh` feature: only the whole graph, unpublished.
    pub struct Network;

    impl Network {
        pub fn open(args: &run_cli::Args, _: &mut Pipeline) -> anyhow::Result<Self> {
            if args.publish || args.node != Node::Whole {
                anyhow::bail!("this nadir was built without the network (cargo feature zenoh)");
            }
            Ok(Self)
        }
        pub fn attach(&mut self, _: &mut PoseWriter) {}
        pub fn only_cameras(&self) -> Option<Vec<usize>> {
            None
        }
        pub fn wall_clock(&self) -> bool {
            false
        }
        pub fn progress(&self, _: &Progress<'_>) {}
        pub fn take_remote(&mut self) -> Option<Remote> {
            None
        }
        pub fn finish(self, _: &RunStats) {}
    }

    /// Nothing remote without the network.
    pub enum Remote {}

    pub fn run_node(
        _: Option<Remote>,
        pipeline: &mut Pipeline,
        sources: &[(String, String)],
        sink: &mut PoseWriter,
        options: &RunOptions,
        stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
        progress: impl FnMut(Progress<'_>),
    ) -> nadir::pipeline::Result<RunStats> {
        runner::run(pipeline, sources, sink, options, stop, progress)
    }

    pub fn subscribe(_: SubscribeArgs) -> anyhow::Result<ExitCode> {
        anyhow::bail!("this nadir was built without the network (cargo feature zenoh)")
    }
}

#[cfg(feature = "zenoh")]
mod with_zenoh {
    use std::io::Write as _;
    use std::sync::atomic::{AtomicBool, Ordering};
    use std::sync::Arc;
    use std::time::{Duration, Instant};

    use anyhow::Context as _;
    use nadir::pipeline::net::{
        open_session, BadMessages, FuseCamera, FuseInput, NetOptions, ObservationPublisher,
        PosePublisher, StatusPublisher,
    };
    use nadir::pipeline::runner::{CameraEnd, RemoteCameras};
    use zenoh::Wait as _;

    use super::*;

    /// A run's network side: its session, what it publishes, and for a
    /// fuse node what it subscribes to.
    pub struct Network {
        node: Node,
        site: String,
        session: Option<zenoh::Session>,
        only_cameras: Option<Vec<usize>>,
        wall_clock: bool,
        status: Option<StatusPublisher>,
        poses: Option<PosePublisher>,
        pose_failures: Option<Arc<std::sync::atomic::AtomicU64>>,
        sent: Option<Arc<(std::sync::atomic::AtomicU64, std::sync::atomic::AtomicU64)>>,
        remote: Option<(RemoteCameras, FuseInput, f64)>,
        bad_messages: Option<BadMessages>,
        started: Instant,
    }

    impl Network {
        /// Opens the session these arguments ask for (none for an
        /// unpublished `nadir run`) and hooks the pipeline up to it.
        pub fn open(args: &run_cli::Args, pipeline: &mut Pipeline) -> anyhow::Result<Self> {
            let mut network = Self {
                node: args.node.clone(),
                site: args.net.site.clone(),
                session: None,
                only_cameras: None,
                wall_clock: false,
                status: None,
                poses: None,
                pose_failures: None,
                sent: None,
                remote: None,
                bad_messages: None,
                started: Instant::now(),
            };
            if !args.publish && args.node == Node::Whole {
                return Ok(network);
            }
            let options = NetOptions {
                site: args.net.site.clone(),
                config_file: args.net.zenoh_config.clone(),
                overrides: Vec::new(),
            };
            let session = open_session(&options)?;
            let names = pipeline.camera_names().to_vec();
            match &args.node {
                Node::Whole => {}
                Node::Edge { cameras, wall_clock } => {
                    let mut indices = Vec::new();
                    for camera in cameras {
                        let index = names.iter().position(|n| n == camera).with_context(|| {
                            format!(
                                "--cameras: {camera:?} is not a camera of {} (it has {})",
                                args.rig.display(),
                                names.join(", ")
                            )
                        })?;
                        indices.push(index);
                    }
                    let publisher =
                        ObservationPublisher::new(session.clone(), &args.net.site, cameras)?;
                    network.sent = Some(publisher.sent());
                    pipeline.observe_to(Box::new(publisher));
                    pipeline.detect_only();
                    let sources = pipeline.sources();
                    let any_live = indices.iter().any(|&c| runner::streams_live(&sources[c].1));
                    network.wall_clock = *wall_clock || (args.edge_clock_auto && any_live);
                    network.only_cameras = Some(indices);
                }
                Node::Fuse { startup_wait_s } => {
                    // About 2 s of a 30 fps camera: the edge nodes' skew
                    // and the network's jitter fit, and latency stays bounded.
                    let remote = RemoteCameras::new(&names, 64);
                    let cameras: Vec<FuseCamera> = names
                        .iter()
                        .enumerate()
                        .map(|(c, name)| FuseCamera {
                            name: name.clone(),
                            image_size: pipeline.image_size(c),
                            feed: remote.feed(c),
                        })
                        .collect();
                    if args.publish {
                        network.status =
                            Some(StatusPublisher::start(session.clone(), &args.net.site, &names)?);
                    }
                    let input = FuseInput::subscribe(
                        &session,
                        &args.net.site,
                        cameras,
                        network.status.as_ref(),
                    )?;
                    network.bad_messages = network.status.as_ref().map(|s| input.report_to(s));
                    network.remote = Some((remote, input, *startup_wait_s));
                }
            }
            if args.publish && network.status.is_none() {
                network.status =
                    Some(StatusPublisher::start(session.clone(), &args.net.site, &names)?);
            }
            if args.publish && !matches!(args.node, Node::Edge { .. }) {
                let publisher = PosePublisher::new(session.clone(), &args.net.site);
                network.pose_failures = Some(publisher.failures());
                network.poses = Some(publisher);
            }
            network.session = Some(session);
            Ok(network)
        }

        /// Hands the pose writer's lines to the pose publisher, if any.
        pub fn attach(&mut self, sink: &mut PoseWriter) {
            if let Some(poses) = self.poses.take() {
                sink.add_tap(Box::new(poses));
            }
        }

        /// An edge node's cameras (rig indices).
        pub fn only_cameras(&self) -> Option<Vec<usize>> {
            self.only_cameras.clone()
        }

        /// Whether the run's clock is UNIX time.
        pub fn wall_clock(&self) -> bool {
            self.wall_clock
        }

        /// Takes the run's progress (for the status).
        pub fn progress(&self, progress: &Progress<'_>) {
            if let Some(status) = &self.status {
                status.progress(progress);
            }
            if let Some(bad) = &self.bad_messages {
                bad.update();
            }
        }

        /// A fuse node's remote cameras, for [`run_node`].
        pub fn take_remote(&mut self) -> Option<Remote> {
            self.remote.take().map(|(cameras, input, startup_wait_s)| Remote {
                cameras,
                input,
                startup_wait_s,
            })
        }

        /// After the run: an edge node announces the cameras that ended,
        /// the status stops, the session closes.
        pub fn finish(mut self, stats: &RunStats) {
            if let Some(status) = self.status.take() {
                status.finish();
            }
            let Some(session) = self.session.take() else { return };
            if let (Node::Edge { .. }, Some(cameras)) = (&self.node, &self.only_cameras) {
                for &camera in cameras {
                    let camera = &stats.cameras[camera];
                    if !matches!(camera.end, CameraEnd::Stopped) {
                        ObservationPublisher::announce_end(
                            &session,
                            &self.site,
                            &camera.name,
                            &camera.end,
                        );
                    }
                }
                if let Some(sent) = &self.sent {
                    let (messages, bytes) =
                        (sent.0.load(Ordering::Relaxed), sent.1.load(Ordering::Relaxed));
                    let wall_s = self.started.elapsed().as_secs_f64().max(1e-9);
                    eprintln!(
                        "nadir edge: published {messages} observations ({bytes} bytes, {:.0} per message, {:.0} bytes/s per camera)",
                        bytes as f64 / messages.max(1) as f64,
                        bytes as f64 / wall_s / cameras.len().max(1) as f64
                    );
                }
            }
            if let Some(failures) = &self.pose_failures {
                let failures = failures.load(Ordering::Relaxed);
                if failures > 0 {
                    eprintln!("  {failures} pose lines could not be published");
                }
            }
            if let Err(e) = session.close().wait() {
                tracing::warn!("closing the zenoh session: {e}");
            }
        }
    }

    /// A fuse node's remote cameras and their subscribers.
    pub struct Remote {
        cameras: RemoteCameras,
        input: FuseInput,
        startup_wait_s: f64,
    }

    /// Runs the node: the runner over this process's cameras, or (a fuse
    /// node) over the remote ones.
    pub fn run_node(
        remote: Option<Remote>,
        pipeline: &mut Pipeline,
        sources: &[(String, String)],
        sink: &mut PoseWriter,
        options: &RunOptions,
        stop: Arc<AtomicBool>,
        progress: impl FnMut(Progress<'_>),
    ) -> nadir::pipeline::Result<RunStats> {
        let Some(Remote { cameras, input, startup_wait_s }) = remote else {
            return runner::run(pipeline, sources, sink, options, stop, progress);
        };
        let silent = cameras.wait_for_all(Duration::from_secs_f64(startup_wait_s), &stop);
        if !silent.is_empty() && !stop.load(Ordering::Relaxed) {
            tracing::warn!(
                "no observations yet of {} after {startup_wait_s} s: tracking without them until they come",
                silent.join(", ")
            );
        }
        let stats = runner::run_remote(pipeline, cameras, sink, options, stop, progress);
        let counters = input.counters();
        let load = |c: &std::sync::atomic::AtomicU64| c.load(Ordering::Relaxed);
        let (messages, bytes) = (load(&counters.messages), load(&counters.bytes));
        eprintln!(
            "nadir fuse: {messages} observation messages taken in ({bytes} bytes, {:.0} per message), {} dropped as malformed, of another version, camera or image size, {} missing by sequence number",
            bytes as f64 / messages.max(1) as f64,
            load(&counters.bad),
            load(&counters.gaps)
        );
        stats
    }

    /// Runs `nadir subscribe`.
    pub fn subscribe(args: SubscribeArgs) -> anyhow::Result<ExitCode> {
        let options = NetOptions {
            site: args.net.site.clone(),
            config_file: args.net.zenoh_config.clone(),
            overrides: Vec::new(),
        };
        let session = open_session(&options)?;
        let (_subscribers, lines) =
            nadir::pipeline::net::subscribe_poses(&session, &args.net.site, args.status)?;
        let stop = Arc::new(AtomicBool::new(false));
        for number in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
            signal_hook::flag::register(number, stop.clone())
                .context("installing the signal handlers")?;
        }
        if let Some(seconds) = args.timeout.filter(|s| !(0.0..=1e7).contains(s)) {
            anyhow::bail!("--timeout must be 0 to 1e7 seconds, got {seconds}");
        }
        let until = args.timeout.map(|s| Instant::now() + Duration::from_secs_f64(s));
        let mut printed = 0u64;
        let mut out = std::io::stdout().lock();
        while !stop.load(Ordering::Relaxed)
            && args.count.is_none_or(|count| printed < count)
            && until.is_none_or(|until| Instant::now() < until)
        {
            let Ok((key, text)) = lines.recv_timeout(Duration::from_millis(50)) else { continue };
            let written = if args.with_keys {
                writeln!(out, "{key}\t{text}")
            } else {
                writeln!(out, "{text}")
            };
            if written.and_then(|()| out.flush()).is_err() {
                break; // stdout closed (a pipe's reader went)
            }
            printed += 1;
        }
        drop(out);
        let _ = session.close().wait();
        Ok(ExitCode::SUCCESS)
    }
}
