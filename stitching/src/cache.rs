//! The calibration cache: every camera is fitted once and the result kept
//! beside the rig, `<rig file stem>.calib.json` (`rig.json` ->
//! `rig.calib.json`).
//!
//! Each entry carries a fingerprint, FNV-1a (64 bit) over the canonical
//! JSON of everything the fit depends on: the cache format, the camera's
//! name, its floor points (world and pixel), its camera_info intrinsics as
//! parsed (so reformatting the YAML refits nothing, while any changed value
//! does) and the [`FitOptions`]. An entry whose fingerprint differs from
//! the rig's is stale and is fitted again.
//!
//! Every later run calls [`load_or_fit`] once at start-up: fresh entries
//! are loaded, the others fitted (and the cache rewritten), and each
//! camera's [`CameraOutcome`] says which happened. Nothing is fitted per
//! frame and no image features are ever matched. Robot-mounted cameras have
//! no floor points; they are listed as [`CameraOutcome::RobotMounted`] and
//! localise from beacons instead.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::calibration::{calibrate_camera, CameraCalibration, FitOptions};
use crate::rig::{FloorReference, Mount, Rig, RigCamera};
use crate::Error;

/// The `format` value of cache files this version reads and writes (2:
/// intrinsics name their lens model, `distortion.model`).
pub const CACHE_FORMAT: &str = "nadir-calibration/2";

/// The cache file of a rig file: same folder, `<stem>.calib.json`.
pub fn cache_path(rig_path: &Path) -> PathBuf {
    let stem = rig_path.file_stem().map(|s| s.to_string_lossy().into_owned());
    let name = format!("{}.calib.json", stem.as_deref().unwrap_or("rig"));
    rig_path.with_file_name(name)
}

/// A camera's fingerprint (`fnv1a64:` and 16 hex digits), or `None` for a
/// robot-mounted camera, which is not calibrated from floor points.
pub fn fingerprint(camera: &RigCamera, options: &FitOptions) -> Option<String> {
    match &camera.mount {
        Mount::Ceiling { floor_points } => Some(ceiling_fingerprint(camera, floor_points, options)),
        Mount::Robot { .. } => None,
    }
}

fn ceiling_fingerprint(
    camera: &RigCamera,
    floor_points: &[FloorReference],
    options: &FitOptions,
) -> String {
    let points: Vec<[f64; 4]> =
        floor_points.iter().map(|p| [p.world.0.x, p.world.0.y, p.pixel.0.x, p.pixel.0.y]).collect();
    let canonical = serde_json::json!({
        "format": CACHE_FORMAT,
        "name": camera.name,
        "floor_points": points,
        "intrinsics": camera.intrinsics,
        "options": options,
    });
    // `Value` serialises object keys in one fixed order and floats in their
    // shortest round-trip form: the same input always hashes the same.
    format!("fnv1a64:{:016x}", fnv1a64(canonical.to_string().as_bytes()))
}

/// FNV-1a, 64 bit.
fn fnv1a64(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |hash, &b| {
        (hash ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

/// A cache file as written.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CalibrationCache {
    /// Always [`CACHE_FORMAT`].
    pub format: String,
    /// The rig file's name, for people reading the cache.
    pub rig: String,
    /// One entry per calibrated camera, rig order.
    pub cameras: Vec<CachedCamera>,
}

/// One camera's cache entry.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CachedCamera {
    /// The camera's name in the rig.
    pub camera: String,
    /// [`fingerprint`] of the rig entry this was fitted from.
    pub fingerprint: String,
    /// The options it was fitted with (also inside the fingerprint).
    pub options: FitOptions,
    /// The fit: homography, refined intrinsics, pose, residuals.
    pub calibration: CameraCalibration,
}

impl CalibrationCache {
    /// Reads a cache file; `Ok(None)` when there is none.
    pub fn read(path: &Path) -> Result<Option<Self>, Error> {
        let text = match std::fs::read_to_string(path) {
            Ok(text) => text,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(io_error) => return Err(Error::Io { path: path.to_path_buf(), io_error }),
        };
        let bad = |reason: String| Error::CalibrationCache { path: path.to_path_buf(), reason };
        let cache: Self = serde_json::from_str(&text).map_err(|e| bad(e.to_string()))?;
        if cache.format != CACHE_FORMAT {
            return Err(bad(format!(
                "format {:?}, this nadir reads {CACHE_FORMAT:?}",
                cache.format
            )));
        }
        Ok(Some(cache))
    }

    /// Writes the cache (through a temporary file and a rename, so a reader
    /// never sees half a file).
    pub fn write(&self, path: &Path) -> Result<(), Error> {
        let text = serde_json::to_string_pretty(self).map_err(|e| Error::CalibrationCache {
            path: path.to_path_buf(),
            reason: e.to_string(),
        })?;
        let temporary = path.with_extension("json.tmp");
        let io = |path: &Path| {
            let path = path.to_path_buf();
            move |io_error| Error::Io { path, io_error }
        };
        std::fs::write(&temporary, text + "\n").map_err(io(&temporary))?;
        std::fs::rename(&temporary, path).map_err(io(path))
    }

    /// The entry for `camera` if its fingerprint is `fingerprint`.
    pub fn fresh(&self, camera: &str, fingerprint: &str) -> Option<&CameraCalibration> {
        self.cameras
            .iter()
            .find(|c| c.camera == camera && c.fingerprint == fingerprint)
            .map(|c| &c.calibration)
    }
}

/// Whether fresh cache entries may be used.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reuse {
    /// Load fresh entries, fit the rest.
    IfFresh,
    /// Fit every camera.
    Never,
}

/// Why a camera was fitted rather than loaded.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum FitReason {
    /// There was no cache file.
    NoCache,
    /// The cache could not be read; the reason.
    UnreadableCache(String),
    /// The cache has no entry for this camera.
    NotInCache,
    /// The entry's fingerprint differs: the floor points, camera_info or
    /// fit options changed.
    Stale,
    /// Refitting was asked for.
    Forced,
}

impl std::fmt::Display for FitReason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            FitReason::NoCache => write!(f, "no cache yet"),
            FitReason::UnreadableCache(reason) => write!(f, "cache unreadable ({reason})"),
            FitReason::NotInCache => write!(f, "not in the cache"),
            FitReason::Stale => {
                write!(f, "cache stale (floor points, camera_info or options changed)")
            }
            FitReason::Forced => write!(f, "refit forced"),
        }
    }
}

/// What became of one camera.
#[derive(Debug)]
pub enum CameraOutcome {
    /// Loaded from a fresh cache entry.
    Cached(CameraCalibration),
    /// Fitted now.
    Fitted {
        /// The fit.
        calibration: CameraCalibration,
        /// Why it was not loaded.
        reason: FitReason,
    },
    /// Carried by a robot: localised from beacons, not calibrated here.
    RobotMounted {
        /// The carrying robot.
        robot_id: String,
    },
    /// The fit failed (degenerate floor points, impossible pose).
    Failed(Error),
}

/// One camera's entry of a [`RigCalibration`].
#[derive(Debug)]
pub struct CameraStatus {
    /// The camera's name.
    pub camera_name: String,
    /// Its [`fingerprint`]; `None` when robot-mounted.
    pub fingerprint: Option<String>,
    /// What happened.
    pub outcome: CameraOutcome,
}

impl CameraStatus {
    /// The calibration, when loaded or fitted.
    pub fn calibration(&self) -> Option<&CameraCalibration> {
        match &self.outcome {
            CameraOutcome::Cached(c) | CameraOutcome::Fitted { calibration: c, .. } => Some(c),
            CameraOutcome::RobotMounted { .. } | CameraOutcome::Failed(_) => None,
        }
    }
}

/// The calibration of every camera of a rig, in rig order.
#[derive(Debug)]
pub struct RigCalibration {
    /// The cache file read and written.
    pub cache_path: PathBuf,
    /// One per rig camera.
    pub cameras: Vec<CameraStatus>,
    /// Set by [`load_or_fit`] when the refreshed cache could not be
    /// written: not fatal, the fits are in hand, but the next run fits
    /// again.
    pub cache_write_error: Option<Error>,
}

impl RigCalibration {
    /// Whether any camera was fitted now (so the cache needs writing).
    pub fn any_fitted(&self) -> bool {
        self.cameras.iter().any(|c| matches!(c.outcome, CameraOutcome::Fitted { .. }))
    }

    /// The cameras whose fit `nadir calibrate` flags (its verdict is not
    /// ok), with the verdict: their poses would be off.
    pub fn flagged(&self) -> Vec<(&str, crate::calibration::Verdict)> {
        self.cameras
            .iter()
            .filter_map(|c| Some((c.camera_name.as_str(), c.calibration()?.residuals().verdict())))
            .filter(|(_, verdict)| verdict.is_suspicious())
            .collect()
    }

    /// The calibration of the named camera, when it has one.
    pub fn calibration(&self, camera_name: &str) -> Option<&CameraCalibration> {
        self.cameras.iter().find(|c| c.camera_name == camera_name)?.calibration()
    }

    /// The cache holding every loaded or fitted camera.
    pub fn to_cache(&self, rig_path: &Path, options: &FitOptions) -> CalibrationCache {
        let cameras = self
            .cameras
            .iter()
            .filter_map(|status| {
                Some(CachedCamera {
                    camera: status.camera_name.clone(),
                    fingerprint: status.fingerprint.clone()?,
                    options: *options,
                    calibration: status.calibration()?.clone(),
                })
            })
            .collect();
        let rig =
            rig_path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        CalibrationCache { format: CACHE_FORMAT.to_string(), rig, cameras }
    }
}

/// Calibrates every ceiling camera of `rig`, loading fresh cache entries
/// when `reuse` allows. Never fails as a whole: a camera that cannot be
/// fitted is [`CameraOutcome::Failed`], so a report can show them all.
/// Writes nothing.
pub fn calibrate_rig(rig: &Rig, options: &FitOptions, reuse: Reuse) -> RigCalibration {
    let cache_path = cache_path(&rig.path);
    let (cache, miss) = match reuse {
        Reuse::Never => (None, FitReason::Forced),
        Reuse::IfFresh => match CalibrationCache::read(&cache_path) {
            Ok(Some(cache)) => (Some(cache), FitReason::Stale),
            Ok(None) => (None, FitReason::NoCache),
            Err(e) => (None, FitReason::UnreadableCache(e.to_string())),
        },
    };
    let cameras = rig
        .cameras
        .iter()
        .map(|camera| {
            let floor_points = match &camera.mount {
                Mount::Ceiling { floor_points } => floor_points,
                Mount::Robot { robot_id, .. } => {
                    return CameraStatus {
                        camera_name: camera.name.clone(),
                        fingerprint: None,
                        outcome: CameraOutcome::RobotMounted { robot_id: robot_id.clone() },
                    };
                }
            };
            let fingerprint = ceiling_fingerprint(camera, floor_points, options);
            let cached = cache.as_ref().and_then(|c| c.fresh(&camera.name, &fingerprint));
            let outcome = match cached {
                Some(cached) => CameraOutcome::Cached(cached.clone()),
                None => {
                    let listed = cache
                        .as_ref()
                        .is_some_and(|c| c.cameras.iter().any(|e| e.camera == camera.name));
                    let reason = if cache.is_some() && !listed {
                        FitReason::NotInCache
                    } else {
                        miss.clone()
                    };
                    let intrinsics = camera.intrinsics.as_ref();
                    match calibrate_camera(&camera.name, intrinsics, floor_points, options) {
                        Ok(calibration) => CameraOutcome::Fitted { calibration, reason },
                        Err(e) => CameraOutcome::Failed(e),
                    }
                }
            };
            CameraStatus {
                camera_name: camera.name.clone(),
                fingerprint: Some(fingerprint),
                outcome,
            }
        })
        .collect();
    RigCalibration { cache_path, cameras, cache_write_error: None }
}

/// What every run calls once at start-up: loads fresh cache entries, fits
/// the others and, when anything was fitted, rewrites the cache (a failure
/// to write lands in [`RigCalibration::cache_write_error`]). The first
/// camera that cannot be fitted is the error.
pub fn load_or_fit(rig: &Rig, options: &FitOptions) -> Result<RigCalibration, Error> {
    let mut calibration = calibrate_rig(rig, options, Reuse::IfFresh);
    let failed = |c: &CameraStatus| matches!(c.outcome, CameraOutcome::Failed(_));
    if let Some(index) = calibration.cameras.iter().position(failed) {
        if let CameraOutcome::Failed(e) = calibration.cameras.swap_remove(index).outcome {
            return Err(e);
        }
    }
    if calibration.any_fitted() {
        let cache = calibration.to_cache(&rig.path, options);
        calibration.cache_write_error = cache.write(&calibration.cache_path).err();
    }
    Ok(calibration)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::calibration::testkit::{
        ceiling_camera, grid_floor_points, lens_1280x720, SplitMix64,
    };
    use crate::points::FloorPoint;

    fn temp_dir(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("nadir-cache-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    fn rig_in(dir: &Path) -> Rig {
        let camera = ceiling_camera(lens_1280x720(-0.08), 3.0);
        let points = grid_floor_points(&camera, 3, 3, 0.08, 0.5, &mut SplitMix64::new(21));
        Rig {
            path: dir.join("site.json"),
            cameras: vec![
                RigCamera {
                    name: "cam0".into(),
                    video: "cam0.mp4".into(),
                    camera_info_path: Some(dir.join("cam0.yaml")),
                    intrinsics: Some(camera.intrinsics.clone()),
                    mount: Mount::Ceiling { floor_points: points.clone() },
                    time_offset_s: 0.0,
                    colour_matrix: None,
                    colour_range: None,
                },
                RigCamera {
                    name: "cam1".into(),
                    video: "cam1.mp4".into(),
                    camera_info_path: None,
                    intrinsics: None,
                    mount: Mount::Ceiling { floor_points: points },
                    time_offset_s: 0.0,
                    colour_matrix: None,
                    colour_range: None,
                },
                RigCamera {
                    name: "up".into(),
                    video: "/dev/video0".into(),
                    camera_info_path: None,
                    intrinsics: None,
                    mount: Mount::Robot { robot_id: "amr-01".into(), height_m: 0.3 },
                    time_offset_s: 0.0,
                    colour_matrix: None,
                    colour_range: None,
                },
            ],
            fleet: vec![],
            beacons: vec![],
        }
    }

    #[test]
    fn cache_path_is_the_stem_beside_the_rig() {
        assert_eq!(cache_path(Path::new("/a/b/rig.json")), PathBuf::from("/a/b/rig.calib.json"));
        assert_eq!(cache_path(Path::new("site.toml")), PathBuf::from("site.calib.json"));
    }

    #[test]
    fn fnv1a64_matches_the_reference_values() {
        assert_eq!(fnv1a64(b""), 0xcbf29ce484222325);
        assert_eq!(fnv1a64(b"a"), 0xaf63dc4c8601ec8c);
        assert_eq!(fnv1a64(b"foobar"), 0x85944171f73967e8);
    }

    #[test]
    fn fresh_cache_is_reused_and_a_changed_point_refits() {
        let dir = temp_dir("reuse");
        let mut rig = rig_in(&dir);
        let options = FitOptions::default();

        let first = load_or_fit(&rig, &options).unwrap();
        assert!(first.cache_write_error.is_none(), "{:?}", first.cache_write_error);
        assert!(matches!(
            first.cameras[0].outcome,
            CameraOutcome::Fitted { reason: FitReason::NoCache, .. }
        ));
        assert!(matches!(first.cameras[2].outcome, CameraOutcome::RobotMounted { .. }));
        let path = dir.join("site.calib.json");
        let written = CalibrationCache::read(&path).unwrap().unwrap();
        assert_eq!(written.cameras.len(), 2, "robot-mounted cameras are not cached");
        assert!(written.cameras[0].calibration.camera().is_some());
        assert!(written.cameras[1].calibration.camera().is_none());

        // Unchanged: everything from the cache, identical to the fit.
        let second = load_or_fit(&rig, &options).unwrap();
        assert!(!second.any_fitted());
        match &second.cameras[0].outcome {
            CameraOutcome::Cached(c) => {
                let fitted = first.calibration("cam0").unwrap();
                let p = crate::PixelPoint::new(100.0, 650.0);
                let (a, b) = (c.camera().unwrap(), fitted.camera().unwrap());
                assert!(
                    a.pixel_to_plane(p, 0.2).unwrap().distance_m(b.pixel_to_plane(p, 0.2).unwrap())
                        < 1e-9
                );
            }
            other => panic!("expected a cached camera, got {other:?}"),
        }

        // One floor point moved by 1 mm: cam0 is stale, cam1 still fresh.
        if let Mount::Ceiling { floor_points } = &mut rig.cameras[0].mount {
            floor_points[4].world =
                FloorPoint::new(floor_points[4].world.0.x + 0.001, floor_points[4].world.0.y);
        }
        let third = load_or_fit(&rig, &options).unwrap();
        assert!(matches!(
            third.cameras[0].outcome,
            CameraOutcome::Fitted { reason: FitReason::Stale, .. }
        ));
        assert!(matches!(third.cameras[1].outcome, CameraOutcome::Cached(_)));
        // And the rewritten cache is fresh again.
        assert!(!load_or_fit(&rig, &options).unwrap().any_fitted());

        // Other fit options or intrinsics change the fingerprint too.
        let pose_only = FitOptions { refinement: crate::IntrinsicsRefinement::PoseOnly, ..options };
        assert_ne!(
            fingerprint(&rig.cameras[0], &options),
            fingerprint(&rig.cameras[0], &pose_only)
        );
        let mut retuned = rig.cameras[0].clone();
        *retuned.intrinsics.as_mut().unwrap().distortion.k1_mut() += 1e-9;
        assert_ne!(fingerprint(&rig.cameras[0], &options), fingerprint(&retuned, &options));
        assert_eq!(fingerprint(&rig.cameras[2], &options), None);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_corrupt_cache_is_refitted_and_a_degenerate_camera_is_an_error() {
        let dir = temp_dir("corrupt");
        let mut rig = rig_in(&dir);
        std::fs::write(dir.join("site.calib.json"), "{ not json").unwrap();
        let err = CalibrationCache::read(&dir.join("site.calib.json")).unwrap_err();
        assert!(err.to_string().contains("site.calib.json"), "{err}");
        let refit = calibrate_rig(&rig, &FitOptions::default(), Reuse::IfFresh);
        assert!(matches!(
            refit.cameras[0].outcome,
            CameraOutcome::Fitted { reason: FitReason::UnreadableCache(_), .. }
        ));

        if let Mount::Ceiling { floor_points } = &mut rig.cameras[1].mount {
            floor_points.truncate(3);
        }
        let report = calibrate_rig(&rig, &FitOptions::default(), Reuse::Never);
        assert!(matches!(report.cameras[1].outcome, CameraOutcome::Failed(_)));
        let err = load_or_fit(&rig, &FitOptions::default()).unwrap_err();
        assert!(err.to_string().contains("cam1"), "{err}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn the_example_rig_calibrates_to_sub_pixel_residuals() {
        let rig_path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/data/example/rig.json");
        let rig = Rig::load(&rig_path).unwrap();
        // Fit without touching the example folder: calibrate_rig writes nothing.
        let report = calibrate_rig(&rig, &FitOptions::default(), Reuse::Never);
        assert_eq!(report.cameras.len(), 2);
        for status in &report.cameras {
            let calibration = status.calibration().unwrap_or_else(|| panic!("{status:?}"));
            let residuals = calibration.residuals();
            let height_m = match &calibration.geometry {
                crate::CameraGeometry::Posed(fit) => fit.camera_height_m(),
                crate::CameraGeometry::HomographyOnly => panic!("the example has camera_info"),
            };
            eprintln!(
                "{}: {} points, RMS {:.4} px, max {:.4} px, floor RMS {:.4} cm, height {:.4} m, \
                 homography RMS {:.4} px",
                status.camera_name,
                residuals.points,
                residuals.rms_px,
                residuals.max_px,
                residuals.rms_floor_cm,
                height_m,
                calibration.homography_residuals.rms_px
            );
            assert!(residuals.rms_px < 1.0 && residuals.max_px < 2.0, "{residuals:?}");
            assert!(!residuals.verdict().is_suspicious(), "{:?}", residuals.verdict());
            assert!(height_m > 1.0 && height_m < 10.0);
        }
    }
}
