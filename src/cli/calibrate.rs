//! `nadir calibrate RIG`: fit every ceiling camera once, print the residual
//! table, write the calibration cache beside the rig.

use std::fmt::Write as _;
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context as _;
use nadir_stitching::cache::{self, CameraOutcome, Reuse, RigCalibration};
use nadir_stitching::{CameraGeometry, FitOptions, IntrinsicsRefinement, Rig};

/// Fit each camera of a rig to its floor points once and cache the result beside the rig.
///
/// The cache is `rig.calib.json` beside `rig.json`; every run loads it and
/// fits a camera again only when its rig entry or camera_info changed. The
/// residual table's columns and the exit status are explained below.
#[derive(Debug, clap::Args)]
#[command(after_long_help = AFTER_HELP)]
pub struct Args {
    /// The rig file (rig.json or rig.toml).
    pub rig: PathBuf,
    /// Fit every camera again, even when its cache entry is fresh.
    #[arg(long)]
    pub force: bool,
    /// How camera_info's focal length and k1 are treated: map (refined with
    /// Gaussian priors of 0.5 % on f and 0.01 on k1), pose-only (taken as
    /// given), or free (unconstrained; overfits, for comparison only).
    /// Default: the rig's site.calibration.refinement, else map.
    #[arg(long, value_enum)]
    pub intrinsics: Option<Refinement>,
    /// Assumed pixel noise of the floor points, px per axis: weighs the
    /// image residuals against the priors. Default: the rig's
    /// site.calibration.pixel_noise_px, else 1.0.
    #[arg(long, value_name = "PX")]
    pub pixel_noise_px: Option<f64>,
    /// Print the table only; write no cache.
    #[arg(long)]
    pub dry_run: bool,
}

/// The long help after the options: what the command does, the table's
/// columns, the exit status.
pub const AFTER_HELP: &str = "\
For every ceiling camera, nadir fits the floor homography to the floor points
and, when the rig gives camera_info, the camera's pose above the floor,
refining focal length and k1 cautiously (Gaussian priors on both). The fits go
to <rig stem>.calib.json beside the rig (rig.json -> rig.calib.json); every
later run loads that file and fits nothing, unless a camera's floor points,
camera_info or these options have changed since.

The table, one row per camera:
  camera    the camera's name in the rig
  points    number of floor reference points
  RMS px    root-mean-square reprojection error of the floor points, raw pixels
  max px    the largest reprojection error, and that point's index (#i, 0-based)
  RMS cm    RMS floor distance between each point's pixel mapped to the floor
            and its world position
  height m  fitted height of the camera above the floor; '-' without
            camera_info, where only the floor homography exists and markers at
            height h cannot be corrected for parallax
  f %       focal length change against camera_info, percent
  dk1       k1 change against camera_info
  model     map, pose-only or free (see --intrinsics), or homography
  source    fitted now, or cached
  verdict   ok, or SUSPICIOUS and why: RMS over 2 px; one point over 3 px and
            over 3 times the other points' RMS (probably mismeasured; named);
            floor RMS over 2 cm
Robot-mounted cameras have no floor points: they are listed as
'robot-mounted: localised from beacons'.

Exit status: 0 when every camera fits well; 2 when any camera is suspicious or
cannot be fitted (the cache is still written for the others, so fix the rig
and run again); 1 when the rig cannot be read or the cache cannot be written.

Example:
  nadir calibrate site/rig.json          # fit, print, write site/rig.calib.json
  nadir calibrate --dry-run --intrinsics pose-only site/rig.json";

/// `--intrinsics` values.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Refinement {
    /// Maximum a posteriori: focal length and k1 refined under priors.
    Map,
    /// Intrinsics as camera_info gives them; only the pose is fitted.
    PoseOnly,
    /// Focal length and k1 fitted freely.
    Free,
}

impl From<Refinement> for IntrinsicsRefinement {
    fn from(r: Refinement) -> Self {
        match r {
            Refinement::Map => IntrinsicsRefinement::Map,
            Refinement::PoseOnly => IntrinsicsRefinement::PoseOnly,
            Refinement::Free => IntrinsicsRefinement::Free,
        }
    }
}

/// The fit options: the rig's site section's, then the flags given.
pub fn fit_options(args: &Args) -> anyhow::Result<FitOptions> {
    let mut options = nadir::pipeline::PipelineOptions::default();
    nadir::pipeline::site::SiteConfig::load(&args.rig)?.apply(&mut options);
    let mut fit = options.fit;
    if let Some(refinement) = args.intrinsics {
        fit.refinement = refinement.into();
    }
    if let Some(noise) = args.pixel_noise_px {
        if !(noise > 0.0 && noise.is_finite()) {
            anyhow::bail!("--pixel-noise-px must be positive, got {noise}");
        }
        fit.pixel_noise_px = noise;
    }
    Ok(fit)
}

/// Runs `nadir calibrate`.
pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let rig = Rig::load(&args.rig)?;
    let options = fit_options(&args)?;
    let reuse = if args.force { Reuse::Never } else { Reuse::IfFresh };
    let report = cache::calibrate_rig(&rig, &options, reuse);
    let table = render_table(&report);
    print!("{}", table.text);
    if !args.dry_run {
        report
            .to_cache(&rig.path, &options)
            .write(&report.cache_path)
            .context("writing the calibration cache")?;
        tracing::info!("calibration cache written to {}", report.cache_path.display());
    }
    Ok(if table.flagged { ExitCode::from(2) } else { ExitCode::SUCCESS })
}

/// `x` with a sign and `decimals` decimals, never "-0.00".
fn signed(x: f64, decimals: usize) -> String {
    let text = format!("{x:+.decimals$}");
    if text[1..].bytes().all(|b| b == b'0' || b == b'.') {
        format!("{:+.decimals$}", 0.0)
    } else {
        text
    }
}

/// The residual table and whether any camera deserves a look.
struct Table {
    text: String,
    flagged: bool,
}

fn render_table(report: &RigCalibration) -> Table {
    let mut text = String::new();
    let mut flagged = false;
    let header = ["camera", "points", "RMS px", "max px", "RMS cm", "height m", "f %", "dk1"];
    let width = report.cameras.iter().map(|c| c.camera_name.len()).max().unwrap_or(0).max(6);
    let _ = writeln!(
        text,
        "{:<width$} {:>6} {:>7} {:>11} {:>7} {:>8} {:>7} {:>8}  {:<10} {:<7} verdict",
        header[0],
        header[1],
        header[2],
        header[3],
        header[4],
        header[5],
        header[6],
        header[7],
        "model",
        "source",
    );
    for status in &report.cameras {
        let name = &status.camera_name;
        let (calibration, source) = match &status.outcome {
            CameraOutcome::Cached(c) => (c, "cached"),
            CameraOutcome::Fitted { calibration, .. } => (calibration, "fitted"),
            CameraOutcome::RobotMounted { robot_id } => {
                let _ = writeln!(
                    text,
                    "{name:<width$} robot-mounted on {robot_id}: localised from beacons"
                );
                continue;
            }
            CameraOutcome::Failed(e) => {
                flagged = true;
                let _ = writeln!(text, "{name:<width$} FAILED: {e}");
                continue;
            }
        };
        let r = calibration.residuals();
        let (height, focal, dk1, model) = match &calibration.geometry {
            CameraGeometry::Posed(fit) => (
                format!("{:.3}", fit.camera_height_m()),
                signed(100.0 * fit.focal_change_ratio, 2),
                signed(fit.k1_change, 4),
                fit.refinement.name(),
            ),
            CameraGeometry::HomographyOnly => ("-".into(), "-".into(), "-".into(), "homography"),
        };
        let verdict = r.verdict();
        flagged |= verdict.is_suspicious();
        let max = format!("{:.2} #{}", r.max_px, r.worst_point);
        let _ = writeln!(
            text,
            "{name:<width$} {:>6} {:>7.3} {:>11} {:>7.3} {height:>8} {focal:>7} {dk1:>8}  \
             {model:<10} {source:<7} {verdict}",
            r.points, r.rms_px, max, r.rms_floor_cm,
        );
    }
    for status in &report.cameras {
        if let CameraOutcome::Fitted { reason, .. } = &status.outcome {
            let _ = writeln!(text, "{}: fitted: {reason}", status.camera_name);
        }
    }
    Table { text, flagged }
}

#[cfg(test)]
mod tests {
    use std::path::Path;

    use nadir_stitching::cache::{load_or_fit, CalibrationCache};
    use nadir_stitching::{
        Camera, CameraPose, FloorPoint, Intrinsics, PixelPoint, PlumbBob, WorldPoint,
    };

    use super::*;

    fn temp_dir(name: &str) -> PathBuf {
        let dir =
            std::env::temp_dir().join(format!("nadir-calibrate-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    fn known_camera() -> Camera {
        let intrinsics = Intrinsics {
            width: 640,
            height: 480,
            fx: 420.0,
            fy: 420.5,
            cx: 321.0,
            cy: 238.5,
            skew: 0.0,
            distortion: PlumbBob { k1: -0.12, k2: 0.03, p1: 0.0004, p2: -0.0002, k3: 0.0 }.into(),
        };
        let pose =
            CameraPose::looking_down_tilted(WorldPoint::new(1.5, 1.0, 2.8), 0.2, 0.02, -0.01);
        Camera { intrinsics, pose }
    }

    fn round_to(x: f64, step: f64) -> f64 {
        (x / step).round() * step
    }

    /// A rig with one camera seen through `known_camera` (3 x 3 floor
    /// points, point 4's pixel moved `nudge_px` along u) and one
    /// robot-mounted camera.
    fn write_rig(dir: &Path, nudge_px: f64) -> PathBuf {
        let camera = known_camera();
        std::fs::write(dir.join("cam0.yaml"), camera.intrinsics.to_camera_info_string("cam0"))
            .unwrap();
        let mut points = Vec::new();
        for v in [65.0, 260.0, 455.0] {
            for u in [50.0, 320.0, 590.0] {
                // World rounded to the millimetre, its pixel to 0.001 px.
                let seen = camera.pixel_to_plane(PixelPoint::new(u, v), 0.0).unwrap();
                let (x, y) = (round_to(seen.0.x, 1e-3), round_to(seen.0.y, 1e-3));
                let pixel = camera.plane_to_pixel(FloorPoint::new(x, y), 0.0).unwrap();
                let nudge = if points.len() == 4 { nudge_px } else { 0.0 };
                let pixel = [round_to(pixel.0.x, 1e-3) + nudge, round_to(pixel.0.y, 1e-3)];
                points.push(serde_json::json!({"world": [x, y], "pixel": pixel}));
            }
        }
        let rig = serde_json::json!({
            "cameras": [
                {
                    "name": "cam0", "video": "cam0.mp4", "camera_info": "cam0.yaml",
                    "floor_points": points,
                },
                {
                    "name": "up0", "video": "/dev/video0", "camera_info": "cam0.yaml",
                    "mount": {"robot": "amr-01", "height": 0.3},
                },
            ],
            "fleet": [{"id": "amr-01", "family": "strip", "code": "RGB"}],
        });
        let path = dir.join("rig.json");
        std::fs::write(&path, serde_json::to_string_pretty(&rig).unwrap()).unwrap();
        path
    }

    fn args(rig: PathBuf) -> Args {
        Args { rig, force: false, intrinsics: None, pixel_noise_px: None, dry_run: false }
    }

    #[test]
    fn calibrates_caches_and_reuses() {
        let dir = temp_dir("e2e");
        let rig_path = write_rig(&dir, 0.0);
        assert_eq!(run(args(rig_path.clone())).unwrap(), ExitCode::SUCCESS);

        let cache_path = dir.join("rig.calib.json");
        let cache = CalibrationCache::read(&cache_path).unwrap().expect("cache written");
        assert_eq!(cache.rig, "rig.json");
        assert_eq!(cache.cameras.len(), 1, "the robot-mounted camera is not cached");
        let fitted = cache.cameras[0].calibration.camera().expect("camera_info gives a camera");
        let truth = known_camera();
        let centre_error =
            (fitted.pose.centre_in_world().0 - truth.pose.centre_in_world().0).norm();
        assert!(centre_error < 0.01, "camera centre off by {centre_error} m");
        assert!(cache.cameras[0].calibration.residuals().rms_px < 0.01);

        // A later run loads it and fits nothing.
        let rig = Rig::load(&rig_path).unwrap();
        let later = load_or_fit(&rig, &FitOptions::default()).unwrap();
        assert!(!later.any_fitted());
        assert!(matches!(later.cameras[0].outcome, CameraOutcome::Cached(_)));
        assert!(matches!(later.cameras[1].outcome, CameraOutcome::RobotMounted { .. }));
        let table = render_table(&later);
        assert!(
            table.text.contains("cached") && table.text.contains("localised from beacons"),
            "{}",
            table.text
        );
        assert!(!table.flagged);

        // A floor point edited by 0.5 px: stale, fitted again, still fine.
        write_rig(&dir, 0.5);
        let rig = Rig::load(&rig_path).unwrap();
        let report = cache::calibrate_rig(&rig, &FitOptions::default(), Reuse::IfFresh);
        assert!(matches!(
            report.cameras[0].outcome,
            CameraOutcome::Fitted { reason: cache::FitReason::Stale, .. }
        ));
        assert_eq!(run(args(rig_path)).unwrap(), ExitCode::SUCCESS);
        assert!(!load_or_fit(&rig, &FitOptions::default()).unwrap().any_fitted());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_mismeasured_point_is_flagged_with_exit_code_2() {
        let dir = temp_dir("flag");
        let rig_path = write_rig(&dir, 12.0);
        let rig = Rig::load(&rig_path).unwrap();
        let report = cache::calibrate_rig(&rig, &FitOptions::default(), Reuse::Never);
        let table = render_table(&report);
        assert!(table.flagged);
        assert!(table.text.contains("SUSPICIOUS: point 4"), "{}", table.text);
        assert_eq!(run(Args { dry_run: true, ..args(rig_path) }).unwrap(), ExitCode::from(2));
        assert!(!dir.join("rig.calib.json").exists(), "--dry-run writes nothing");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn the_example_rig_fits_well() {
        // Copied, so that the example is never written.
        let example = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/example");
        let dir = temp_dir("example");
        for file in ["rig.json", "cam0.yaml", "cam1.yaml"] {
            std::fs::copy(example.join(file), dir.join(file)).unwrap();
        }
        let rig = Rig::load(&dir.join("rig.json")).unwrap();
        let report = cache::calibrate_rig(&rig, &FitOptions::default(), Reuse::Never);
        let table = render_table(&report);
        eprintln!("{}", table.text);
        assert!(!table.flagged, "{}", table.text);
        for status in &report.cameras {
            let residuals = status.calibration().unwrap().residuals();
            assert!(residuals.rms_px < 1.0, "{}: {residuals:?}", status.camera_name);
        }
        assert_eq!(run(args(dir.join("rig.json"))).unwrap(), ExitCode::SUCCESS);
        assert!(dir.join("rig.calib.json").exists());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
