//! Calibrating one ceiling camera from its floor reference points: the floor
//! homography, then (with camera_info) the camera's pose and a cautious
//! refinement of its focal length and k1.
//!
//! [`calibrate_camera`] runs the whole fit once; its [`CameraCalibration`]
//! is what every later run loads from the cache (`crate::cache`).
//!
//! Two kinds of result, by what the rig gives ([`CameraGeometry`]):
//! - with camera_info, a full [`Camera`] (intrinsics + pose): pixels map to
//!   any horizontal plane z = h with [`Camera::pixel_to_plane`], so markers
//!   riding at h = 0.2 m are placed without parallax error;
//! - without camera_info, only the floor homography: pixels map to z = 0
//!   and nothing else, since a homography holds no camera centre and so no
//!   height correction.
//!
//! Intrinsics refinement ([`IntrinsicsRefinement`]): the default
//! [`IntrinsicsRefinement::Map`] refines the common focal scale of fx, fy
//! and k1 with the pose under Gaussian priors centred on the camera_info
//! values. A free fit of those to 7-9 floor points overfits (the focal
//! length trades against camera height for a camera looking straight down),
//! multiplying the floor error at h several times on a mild lens; the
//! priors keep the gain at strong distortion without that harm. The test
//! `map_prior_keeps_the_gain_without_the_harm` in `calibration::pose`
//! measures all three.

use serde::{Deserialize, Serialize};

use crate::camera::{Camera, Intrinsics};
use crate::homography::FloorHomography;
use crate::points::{FloorPoint, PixelPoint};
use crate::rig::FloorReference;
use crate::Error;

pub(crate) mod lsq;
pub mod pose;
#[cfg(test)]
pub(crate) mod testkit;

pub use pose::{pose_from_homography, PoseFit};

/// How the camera_info intrinsics are treated while fitting the pose.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum IntrinsicsRefinement {
    /// Intrinsics as given; only the pose (6 parameters) is fitted.
    PoseOnly,
    /// Focal scale and k1 fitted with the pose under Gaussian priors
    /// centred on the given values (maximum a posteriori). The default.
    #[default]
    Map,
    /// Focal scale and k1 fitted freely: for comparison only, it overfits.
    Free,
}

impl IntrinsicsRefinement {
    /// The name used on the command line and in the cache.
    pub fn name(self) -> &'static str {
        match self {
            IntrinsicsRefinement::PoseOnly => "pose-only",
            IntrinsicsRefinement::Map => "map",
            IntrinsicsRefinement::Free => "free",
        }
    }
}

/// Settings of one camera fit. They enter the cache fingerprint, so a
/// change refits.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FitOptions {
    /// Intrinsics treatment.
    pub refinement: IntrinsicsRefinement,
    /// Assumed standard deviation of a floor point's pixel, per axis: it
    /// weighs the image residuals against the priors (rig.md: "a pixel or
    /// two").
    pub pixel_noise_px: f64,
    /// Prior standard deviation of the focal scale, as a fraction of f.
    pub focal_prior_sigma_ratio: f64,
    /// Prior standard deviation of k1.
    pub k1_prior_sigma: f64,
}

impl Default for FitOptions {
    fn default() -> Self {
        Self {
            refinement: IntrinsicsRefinement::Map,
            pixel_noise_px: 1.0,
            focal_prior_sigma_ratio: 0.005,
            k1_prior_sigma: 0.01,
        }
    }
}

/// How well a fitted model reproduces the floor points.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Residuals {
    /// Number of floor points.
    pub points: usize,
    /// RMS reprojection error, raw pixels (distance, not per axis).
    pub rms_px: f64,
    /// Largest reprojection error, raw pixels.
    pub max_px: f64,
    /// Index (rig order, 0-based) of the point with the largest error.
    pub worst_point: usize,
    /// RMS distance on the floor between a point's pixel mapped to z = 0
    /// and its given world position, centimetres.
    pub rms_floor_cm: f64,
    /// Each point's reprojection error, raw pixels, rig order.
    pub per_point_px: Vec<f64>,
}

/// What a point that does not map at all counts as (px, cm): far beyond
/// any flag threshold, yet finite so that it survives JSON.
const UNMAPPED_ERROR: f64 = 1e6;

impl Residuals {
    /// Measures a model given as its two maps: floor to raw pixel and raw
    /// pixel to floor (z = 0).
    pub fn measure(
        points: &[FloorReference],
        floor_to_pixel: impl Fn(FloorPoint) -> Option<PixelPoint>,
        pixel_to_floor: impl Fn(PixelPoint) -> Option<FloorPoint>,
    ) -> Self {
        let per_point_px: Vec<f64> = points
            .iter()
            .map(|p| {
                floor_to_pixel(p.world)
                    .map(|q| (q.0 - p.pixel.0).norm())
                    .filter(|e| e.is_finite())
                    .unwrap_or(UNMAPPED_ERROR)
            })
            .collect();
        let floor_cm: Vec<f64> = points
            .iter()
            .map(|p| {
                pixel_to_floor(p.pixel)
                    .map(|w| 100.0 * w.distance_m(p.world))
                    .filter(|e| e.is_finite())
                    .unwrap_or(UNMAPPED_ERROR)
            })
            .collect();
        let (worst_point, max_px) = per_point_px
            .iter()
            .copied()
            .enumerate()
            .fold((0, 0.0), |best, (i, e)| if e > best.1 { (i, e) } else { best });
        Self {
            points: points.len(),
            rms_px: rms(&per_point_px),
            max_px,
            worst_point,
            rms_floor_cm: rms(&floor_cm),
            per_point_px,
        }
    }

    /// Judges the fit with the default [`Thresholds`].
    pub fn verdict(&self) -> Verdict {
        self.verdict_with(&Thresholds::default())
    }

    /// Judges the fit: one bad point first (it names the point), then a
    /// high RMS overall, then a high floor RMS.
    pub fn verdict_with(&self, thresholds: &Thresholds) -> Verdict {
        let others: Vec<f64> = self
            .per_point_px
            .iter()
            .enumerate()
            .filter(|(i, _)| *i != self.worst_point)
            .map(|(_, e)| *e)
            .collect();
        // The worst point against the RMS of the others, not of all: one bad
        // point inflates the overall RMS (and least squares spreads its
        // error), so max / RMS can never exceed sqrt(n).
        let rms_others = rms(&others);
        if self.max_px > thresholds.bad_point_px
            && self.max_px > thresholds.bad_point_ratio * rms_others
        {
            return Verdict::BadPoint { index: self.worst_point, error_px: self.max_px };
        }
        if self.rms_px > thresholds.rms_px {
            return Verdict::HighRms { rms_px: self.rms_px };
        }
        if self.rms_floor_cm > thresholds.rms_floor_cm {
            return Verdict::HighFloorRms { rms_cm: self.rms_floor_cm };
        }
        Verdict::Good
    }
}

fn rms(values: &[f64]) -> f64 {
    if values.is_empty() {
        return 0.0;
    }
    (values.iter().map(|v| v * v).sum::<f64>() / values.len() as f64).sqrt()
}

/// When a camera's fit is suspicious.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Thresholds {
    /// RMS reprojection above this (px) is suspicious. Default 2.
    pub rms_px: f64,
    /// A point is bad when its error exceeds this (px, default 3) ...
    pub bad_point_px: f64,
    /// ... and this many times the RMS of the other points (default 3).
    pub bad_point_ratio: f64,
    /// Floor RMS above this (cm) is suspicious. Default 2.
    pub rms_floor_cm: f64,
}

impl Default for Thresholds {
    fn default() -> Self {
        Self { rms_px: 2.0, bad_point_px: 3.0, bad_point_ratio: 3.0, rms_floor_cm: 2.0 }
    }
}

/// The judgement of one camera's fit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Verdict {
    /// Nothing suspicious.
    Good,
    /// One floor point is far off the others: probably mismeasured.
    BadPoint {
        /// Its index in the rig's list (0-based).
        index: usize,
        /// Its reprojection error, px.
        error_px: f64,
    },
    /// The points fit badly overall (wrong camera_info, moved camera).
    HighRms {
        /// RMS reprojection error, px.
        rms_px: f64,
    },
    /// The floor error is large although pixels fit (a coarse camera).
    HighFloorRms {
        /// RMS floor error, cm.
        rms_cm: f64,
    },
}

impl Verdict {
    /// Whether the camera should be looked at.
    pub fn is_suspicious(&self) -> bool {
        !matches!(self, Verdict::Good)
    }
}

impl std::fmt::Display for Verdict {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Verdict::Good => write!(f, "ok"),
            Verdict::BadPoint { index, error_px } => {
                write!(f, "SUSPICIOUS: point {index} is off by {error_px:.1} px")
            }
            Verdict::HighRms { rms_px } => write!(f, "SUSPICIOUS: RMS {rms_px:.2} px > 2 px"),
            Verdict::HighFloorRms { rms_cm } => {
                write!(f, "SUSPICIOUS: floor RMS {rms_cm:.2} cm > 2 cm")
            }
        }
    }
}

/// What a calibration knows of a camera beyond its floor homography.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CameraGeometry {
    /// With camera_info: the full camera (possibly refined intrinsics and
    /// the fitted pose). Maps pixels to any plane z = h.
    Posed(Box<PoseFit>),
    /// Without camera_info: the floor homography is all there is; pixels
    /// map to the floor z = 0 only, with no height (parallax) correction.
    HomographyOnly,
}

/// One camera, calibrated from its floor points.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraCalibration {
    /// The camera's name in the rig.
    pub camera_name: String,
    /// The fitted floor homography (raw pixels undistorted with the given
    /// camera_info, if any).
    pub homography: FloorHomography,
    /// The homography's residuals.
    pub homography_residuals: Residuals,
    /// The camera model, when camera_info allows one.
    pub geometry: CameraGeometry,
}

impl CameraCalibration {
    /// The calibrated camera (for mapping to z = h), or `None` when only
    /// the floor homography exists (no camera_info).
    pub fn camera(&self) -> Option<&Camera> {
        match &self.geometry {
            CameraGeometry::Posed(fit) => Some(&fit.camera),
            CameraGeometry::HomographyOnly => None,
        }
    }

    /// The residuals of the model in use: the camera's when posed, else the
    /// homography's.
    pub fn residuals(&self) -> &Residuals {
        match &self.geometry {
            CameraGeometry::Posed(fit) => &fit.residuals,
            CameraGeometry::HomographyOnly => &self.homography_residuals,
        }
    }

    /// A raw pixel to the floor z = 0 through the model in use.
    pub fn pixel_to_floor(&self, pixel: PixelPoint) -> Option<FloorPoint> {
        match self.camera() {
            Some(camera) => camera.pixel_to_plane(pixel, 0.0),
            None => self.homography.pixel_to_floor(pixel),
        }
    }
}

/// Calibrates one camera: homography, then (with `intrinsics`) pose and
/// refinement as `options` say. `camera` names it in errors.
pub fn calibrate_camera(
    camera: &str,
    intrinsics: Option<&Intrinsics>,
    floor_points: &[FloorReference],
    options: &FitOptions,
) -> Result<CameraCalibration, Error> {
    let homography = FloorHomography::fit(camera, intrinsics, floor_points)?;
    let homography_residuals = homography.residuals(floor_points);
    let geometry = match intrinsics {
        Some(intrinsics) => CameraGeometry::Posed(Box::new(pose::fit_camera(
            camera,
            intrinsics,
            &homography,
            floor_points,
            options,
        )?)),
        None => CameraGeometry::HomographyOnly,
    };
    if let CameraGeometry::Posed(fit) = &geometry {
        // A refined k1 must not make the lens fold inside the image, where
        // pixels would then map to nowhere (or to a wrong place).
        if let Some(pixel) = fit.camera.intrinsics.first_pixel_without_undistortion() {
            return Err(Error::PoseFit {
                camera: camera.to_string(),
                reason: format!(
                    "the refined distortion folds back inside the image (no undistortion for pixel ({:.0}, {:.0})); try --intrinsics pose-only",
                    pixel.0.x, pixel.0.y
                ),
            });
        }
    }
    Ok(CameraCalibration {
        camera_name: camera.to_string(),
        homography,
        homography_residuals,
        geometry,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::calibration::testkit::{
        ceiling_camera, grid_floor_points, lens_1280x720, SplitMix64,
    };

    fn residuals_of(per_point_px: Vec<f64>) -> Residuals {
        let (worst_point, max_px) = per_point_px
            .iter()
            .copied()
            .enumerate()
            .fold((0, 0.0), |b, (i, e)| if e > b.1 { (i, e) } else { b });
        Residuals {
            points: per_point_px.len(),
            rms_px: rms(&per_point_px),
            max_px,
            worst_point,
            rms_floor_cm: 0.3,
            per_point_px,
        }
    }

    #[test]
    fn verdicts() {
        assert_eq!(residuals_of(vec![0.4, 0.5, 0.3, 0.6, 0.5]).verdict(), Verdict::Good);
        let bad = residuals_of(vec![0.4, 0.5, 6.0, 0.6, 0.5, 0.4, 0.5, 0.3, 0.2]);
        assert!(matches!(bad.verdict(), Verdict::BadPoint { index: 2, .. }), "{:?}", bad.verdict());
        let high = residuals_of(vec![2.5, 2.9, 2.2, 2.6, 2.4]);
        assert!(matches!(high.verdict(), Verdict::HighRms { .. }));
        let floor = Residuals { rms_floor_cm: 2.5, ..residuals_of(vec![0.5; 6]) };
        assert!(matches!(floor.verdict(), Verdict::HighFloorRms { .. }));
        assert!(bad.verdict().to_string().contains("point 2"));
    }

    #[test]
    fn a_mismeasured_point_is_named() {
        let camera = ceiling_camera(lens_1280x720(-0.06), 3.0);
        let mut points = grid_floor_points(&camera, 3, 3, 0.08, 0.3, &mut SplitMix64::new(3));
        // Point 5 measured 4 cm off on the floor (about 9 px).
        points[5].world = FloorPoint::new(points[5].world.0.x + 0.04, points[5].world.0.y);
        let calibration =
            calibrate_camera("cam2", Some(&camera.intrinsics), &points, &FitOptions::default())
                .unwrap();
        let verdict = calibration.residuals().verdict();
        assert!(matches!(verdict, Verdict::BadPoint { index: 5, .. }), "{verdict:?}");
    }

    #[test]
    fn without_camera_info_only_the_homography_exists() {
        let camera = ceiling_camera(
            crate::Intrinsics { distortion: crate::Distortion::NONE, ..lens_1280x720(0.0) },
            3.0,
        );
        let points = grid_floor_points(&camera, 3, 3, 0.08, 0.0, &mut SplitMix64::new(4));
        let calibration = calibrate_camera("cam0", None, &points, &FitOptions::default()).unwrap();
        assert!(calibration.camera().is_none());
        assert_eq!(calibration.geometry, CameraGeometry::HomographyOnly);
        let pixel = PixelPoint::new(300.0, 200.0);
        let expected = camera.pixel_to_plane(pixel, 0.0).unwrap();
        assert!(calibration.pixel_to_floor(pixel).unwrap().distance_m(expected) < 1e-9);
    }

    #[test]
    fn json_round_trip() {
        let camera = ceiling_camera(lens_1280x720(-0.1), 3.0);
        let points = grid_floor_points(&camera, 3, 3, 0.08, 0.5, &mut SplitMix64::new(5));
        let calibration =
            calibrate_camera("cam0", Some(&camera.intrinsics), &points, &FitOptions::default())
                .unwrap();
        let json = serde_json::to_string_pretty(&calibration).unwrap();
        let back: CameraCalibration = serde_json::from_str(&json).unwrap();
        let pixel = PixelPoint::new(900.0, 100.0);
        let (a, b) = (
            calibration.camera().unwrap().pixel_to_plane(pixel, 0.2).unwrap(),
            back.camera().unwrap().pixel_to_plane(pixel, 0.2).unwrap(),
        );
        assert!(a.distance_m(b) < 1e-9);
    }
}
