//! `nadir mosaic`: the stitched floor view of a rig's videos alone.

use std::path::PathBuf;
use std::process::ExitCode;

/// Write the stitched floor view of a rig's videos: H.264 MP4, PNG snapshots.
///
/// Every camera is warped onto the floor through its cached calibration
/// and blended across the seams, the time drawn on, and no tracks unless
/// --tracks (`nadir run --mosaic` draws them beside the poses).
///
///   nadir mosaic rig.json --out floor.mp4
///   nadir mosaic rig.json --out floor.mp4 --scale 0.02 --fps 15
///   nadir mosaic rig.json --snapshot shots/ --every 5
///
/// Every frame set of the videos is drawn (nothing is skipped as `nadir
/// run` may), at --fps of stream time. Cameras need camera_info (the
/// image size); one without is left out, with a warning. The warp table
/// is computed once per calibration and cached in NADIR_CACHE_DIR (else
/// $XDG_CACHE_HOME/nadir, else ~/.cache/nadir).
#[derive(Debug, clap::Args)]
#[command(verbatim_doc_comment)]
pub struct Args {
    /// The rig file (JSON or TOML, see docs/spec/rig.md).
    pub rig: PathBuf,
    /// The MP4 to write.
    #[arg(long, short, value_name = "FILE.mp4")]
    pub out: Option<PathBuf>,
    /// Floor metres per pixel.
    #[arg(long, default_value_t = 0.01, value_name = "METRES")]
    pub scale: f64,
    /// Frames per second of stream time.
    #[arg(long, default_value_t = 10, value_name = "N")]
    pub fps: u32,
    /// Write PNG snapshots into DIR, one every --every seconds.
    #[arg(long, value_name = "DIR")]
    pub snapshot: Option<PathBuf>,
    /// Seconds of stream time between --snapshot pictures.
    #[arg(long, default_value_t = 10.0, value_name = "SECONDS")]
    pub every: f64,
    /// Draw the tracks too (detecting and tracking as `nadir run` does).
    #[arg(long)]
    pub tracks: bool,
    /// Draw each camera's footprint border and the seams between cameras.
    #[arg(long)]
    pub outlines: bool,
    /// Where to detect: cpu, gpu, auto (a real GPU if there is one, else
    /// cpu).
    #[arg(long, value_enum, default_value_t = super::run::Backend::Auto)]
    pub backend: super::run::Backend,
    /// Where to warp: auto (the backend's GPU if it is a real one, else the
    /// CPU), cpu, gpu (all cameras in one dispatch; lavapipe will do).
    #[arg(long, value_enum, default_value_t = super::run::WarpChoice::Auto, value_name = "WHERE")]
    pub warp: super::run::WarpChoice,
}

/// Runs `nadir mosaic`.
pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    if args.out.is_none() && args.snapshot.is_none() {
        anyhow::bail!("nothing to write: give --out FILE.mp4, --snapshot DIR, or both");
    }
    super::run::run_view(super::run::Args::for_mosaic(&args))
}
