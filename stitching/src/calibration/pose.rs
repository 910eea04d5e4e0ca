//! A ceiling camera's pose from its floor homography and camera matrix,
//! refined through the full distortion model.
//!
//! 1. Decompose: for floor points (x, y, 0), `H ~ K [r1 r2 t]` with H the
//!    floor-to-undistorted-pixel homography. Scale by the mean norm of
//!    `K^-1 h1`, `K^-1 h2`, pick the sign that puts the floor points in
//!    front of the camera, complete `r3 = r1 x r2` and orthonormalise
//!    through the SVD (`R = U V^T`). The camera must then be above the
//!    floor (z up); below it means the floor points' x, y are mirrored.
//! 2. Refine by Levenberg-Marquardt on the floor points' raw-pixel
//!    reprojection error through [`Camera::world_to_pixel`] (distortion
//!    included): the decomposition alone spreads hand-measured point noise
//!    into the camera centre, which sets the parallax of markers at height
//!    h; the least-squares pose roughly halves that error.
//! 3. Optionally refine the focal scale (fx, fy together) and k1 with the
//!    pose ([`IntrinsicsRefinement`]): the MAP fit adds the residuals
//!    `s / sigma_f` and `(k1 - k1_given) / sigma_k1` to the pixel residuals
//!    divided by the assumed pixel noise.

use nalgebra::{DVector, Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use super::{lsq, FitOptions, IntrinsicsRefinement, Residuals};
use crate::camera::{Camera, CameraPose, Intrinsics};
use crate::homography::FloorHomography;
use crate::rig::FloorReference;
use crate::Error;

/// A camera model fitted to one camera's floor points.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PoseFit {
    /// The camera: intrinsics (refined as `refinement` says) and pose.
    pub camera: Camera,
    /// How the intrinsics were treated.
    pub refinement: IntrinsicsRefinement,
    /// Fitted focal length over the given one, minus one (0.003 = +0.3 %).
    pub focal_change_ratio: f64,
    /// Fitted k1 minus the given k1.
    pub k1_change: f64,
    /// Residuals through the full model.
    pub residuals: Residuals,
}

impl PoseFit {
    /// Height of the optical centre above the floor, metres.
    pub fn camera_height_m(&self) -> f64 {
        self.camera.pose.centre_in_world().0.z
    }
}

/// The camera pose from the floor homography and the camera matrix K (step
/// 1 of the module doc). `camera` names it in errors.
pub fn pose_from_homography(
    camera: &str,
    k: &Matrix3<f64>,
    homography: &FloorHomography,
    floor_points: &[FloorReference],
) -> Result<CameraPose, Error> {
    let fail = |reason: &str| Error::PoseFit { camera: camera.to_string(), reason: reason.into() };
    let k_inv = k.try_inverse().ok_or_else(|| fail("the camera matrix K is singular"))?;
    let m = k_inv * homography.undist_from_floor().matrix();
    let (m1, m2, m3) = (m.column(0), m.column(1), m.column(2));
    let norm = 0.5 * (m1.norm() + m2.norm());
    if !(norm > 0.0 && norm.is_finite()) {
        return Err(fail("the homography has no rotation part"));
    }
    // Depth of a floor point is lambda * (M (x, y, 1))_z: choose the sign of
    // lambda that puts the points in front.
    let depth_sum: f64 =
        floor_points.iter().map(|p| (m * Vector3::new(p.world.0.x, p.world.0.y, 1.0)).z).sum();
    let lambda = if depth_sum < 0.0 { -1.0 / norm } else { 1.0 / norm };
    let (r1, r2, t) = (m1 * lambda, m2 * lambda, m3 * lambda);
    let r3 = r1.cross(&r2);
    let q = Matrix3::from_columns(&[r1, r2, r3]);
    let svd = q.svd(true, true);
    let (Some(u), Some(v_t)) = (svd.u, svd.v_t) else {
        return Err(fail("the rotation part has no SVD"));
    };
    let mut rotation = u * v_t;
    if rotation.determinant() < 0.0 {
        // det(q) = |r1 x r2|^2 > 0, so this only guards rounding.
        rotation = u * Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, -1.0)) * v_t;
    }
    let rotation = Rotation3::from_matrix_unchecked(rotation);
    let pose = CameraPose {
        camera_from_world: Isometry3::from_parts(
            Translation3::from(t.into_owned()),
            UnitQuaternion::from_rotation_matrix(&rotation),
        ),
    };
    check_pose(camera, &pose)?;
    Ok(pose)
}

fn check_pose(camera: &str, pose: &CameraPose) -> Result<(), Error> {
    let centre = pose.centre_in_world().0;
    if !(centre.x.is_finite() && centre.y.is_finite() && centre.z.is_finite()) {
        return Err(Error::PoseFit {
            camera: camera.into(),
            reason: "the pose is not finite".into(),
        });
    }
    if centre.z <= 0.0 {
        return Err(Error::PoseFit {
            camera: camera.into(),
            reason: format!(
                "the camera comes out {:.2} m below the floor: are the floor points' world x, y \
                 mirrored (left-handed)?",
                -centre.z
            ),
        });
    }
    Ok(())
}

/// Fits the full camera model: decomposition, pose refinement, then the
/// intrinsics refinement of `options` (steps 1-3 of the module doc).
pub fn fit_camera(
    camera: &str,
    intrinsics: &Intrinsics,
    homography: &FloorHomography,
    floor_points: &[FloorReference],
    options: &FitOptions,
) -> Result<PoseFit, Error> {
    let initial = pose_from_homography(camera, &intrinsics.k(), homography, floor_points)?;
    let model = Model { base: intrinsics, initial_rotation: initial.camera_from_world.rotation };
    let translation = initial.camera_from_world.translation.vector;
    let mut x = DVector::from_vec(vec![
        0.0,
        0.0,
        0.0,
        translation.x,
        translation.y,
        translation.z,
        0.0,
        0.0,
    ]);
    // The pose alone first: it is the answer for `PoseOnly` and a start
    // close to the minimum for the others.
    let pose_only = lsq::minimize(x.rows(0, 6).into_owned(), |p| {
        model.residuals(&pad_intrinsics(p), floor_points, options, IntrinsicsRefinement::PoseOnly)
    });
    x.rows_mut(0, 6).copy_from(&pose_only.x);
    if options.refinement != IntrinsicsRefinement::PoseOnly {
        let refined = lsq::minimize(x.clone(), |p| {
            model.residuals(p, floor_points, options, options.refinement)
        });
        x = refined.x;
    }
    let fitted = model.camera(&x);
    check_pose(camera, &fitted.pose)?;
    if !(fitted.intrinsics.fx > 0.0 && fitted.intrinsics.fy > 0.0) {
        return Err(Error::PoseFit {
            camera: camera.into(),
            reason: "the focal length went negative".into(),
        });
    }
    let residuals = Residuals::measure(
        floor_points,
        |w| fitted.plane_to_pixel(w, 0.0),
        |p| fitted.pixel_to_plane(p, 0.0),
    );
    Ok(PoseFit {
        focal_change_ratio: x[6],
        k1_change: x[7],
        camera: fitted,
        refinement: options.refinement,
        residuals,
    })
}

fn pad_intrinsics(pose: &DVector<f64>) -> DVector<f64> {
    let mut x = DVector::zeros(8);
    x.rows_mut(0, 6).copy_from(pose);
    x
}

/// The parametrised camera: x = (rotation vector applied before the
/// initial rotation (3), translation of camera_from_world (3), focal
/// scale s with f = f_given (1 + s), k1 - k1_given).
struct Model<'a> {
    base: &'a Intrinsics,
    initial_rotation: UnitQuaternion<f64>,
}

impl Model<'_> {
    fn camera(&self, x: &DVector<f64>) -> Camera {
        let rotation = UnitQuaternion::from_scaled_axis(Vector3::new(x[0], x[1], x[2]))
            * self.initial_rotation;
        let mut intrinsics = self.base.clone();
        intrinsics.fx *= 1.0 + x[6];
        intrinsics.fy *= 1.0 + x[6];
        *intrinsics.distortion.k1_mut() += x[7];
        Camera {
            intrinsics,
            pose: CameraPose {
                camera_from_world: Isometry3::from_parts(
                    Translation3::new(x[3], x[4], x[5]),
                    rotation,
                ),
            },
        }
    }

    fn residuals(
        &self,
        x: &DVector<f64>,
        points: &[FloorReference],
        options: &FitOptions,
        refinement: IntrinsicsRefinement,
    ) -> DVector<f64> {
        let priors = if refinement == IntrinsicsRefinement::Map { 2 } else { 0 };
        let mut r = DVector::zeros(2 * points.len() + priors);
        if x[6] <= -0.9 {
            // A focal length near zero or negative: not a camera.
            r.fill(lsq::PENALTY_RESIDUAL);
            return r;
        }
        let camera = self.camera(x);
        let sigma_px = options.pixel_noise_px.max(1e-6);
        for (i, p) in points.iter().enumerate() {
            match camera.world_to_pixel(p.world.at_height(0.0)) {
                Some(q) => {
                    r[2 * i] = (q.0.x - p.pixel.0.x) / sigma_px;
                    r[2 * i + 1] = (q.0.y - p.pixel.0.y) / sigma_px;
                }
                None => {
                    r[2 * i] = lsq::PENALTY_RESIDUAL;
                    r[2 * i + 1] = lsq::PENALTY_RESIDUAL;
                }
            }
        }
        if priors > 0 {
            let n = 2 * points.len();
            r[n] = x[6] / options.focal_prior_sigma_ratio.max(1e-9);
            r[n + 1] = x[7] / options.k1_prior_sigma.max(1e-9);
        }
        r
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::calibration::testkit::{
        ceiling_camera, fisheye_1280x960, grid_floor_points, lens_1280x720, SplitMix64,
    };
    use crate::points::{FloorPoint, PixelPoint};

    fn fit(given: &Intrinsics, points: &[FloorReference], how: IntrinsicsRefinement) -> PoseFit {
        let homography = FloorHomography::fit("sim", Some(given), points).unwrap();
        let options = FitOptions { refinement: how, ..FitOptions::default() };
        fit_camera("sim", given, &homography, points, &options).unwrap()
    }

    #[test]
    fn recovers_a_known_pose_from_noise_free_points() {
        for k1 in [-0.05, -0.3] {
            let truth = ceiling_camera(lens_1280x720(k1), 3.0);
            let points = grid_floor_points(&truth, 4, 3, 0.08, 0.0, &mut SplitMix64::new(11));
            for how in [
                IntrinsicsRefinement::PoseOnly,
                IntrinsicsRefinement::Map,
                IntrinsicsRefinement::Free,
            ] {
                let fitted = fit(&truth.intrinsics, &points, how);
                let centre_error = (fitted.camera.pose.centre_in_world().0
                    - truth.pose.centre_in_world().0)
                    .norm();
                assert!(centre_error < 1e-4, "k1 {k1} {how:?}: centre off by {centre_error} m");
                assert!(fitted.residuals.rms_px < 0.01, "{:?}", fitted.residuals);
                assert!(fitted.focal_change_ratio.abs() < 1e-5 && fitted.k1_change.abs() < 1e-4);
            }
        }
    }

    #[test]
    fn every_lens_model_is_fitted_exactly_from_noise_free_points() {
        use crate::lens::{Distortion, RationalPolynomial};
        let rational: Distortion = RationalPolynomial::wide_test_lens().into();
        for intrinsics in [
            lens_1280x720(-0.3),
            Intrinsics { fx: 640.0, fy: 640.0, distortion: rational, ..fisheye_1280x960(0.0) },
            fisheye_1280x960(0.021),
        ] {
            let model = intrinsics.distortion.model_name();
            let truth = ceiling_camera(intrinsics, 2.8);
            let points = grid_floor_points(&truth, 4, 3, 0.08, 0.0, &mut SplitMix64::new(22));
            let fitted = fit(&truth.intrinsics, &points, IntrinsicsRefinement::Map);
            let centre_error =
                (fitted.camera.pose.centre_in_world().0 - truth.pose.centre_in_world().0).norm();
            assert!(centre_error < 1e-4, "{model}: centre off by {centre_error} m");
            assert!(fitted.residuals.rms_px < 0.01, "{model}: {:?}", fitted.residuals);
            assert!(fitted.k1_change.abs() < 1e-4, "{model}: k1 moved {}", fitted.k1_change);
        }
    }

    #[test]
    fn a_fisheye_is_fitted_through_its_own_model_and_its_k1_refined() {
        let truth = ceiling_camera(fisheye_1280x960(0.021), 2.8);
        let points = grid_floor_points(&truth, 4, 3, 0.08, 0.0, &mut SplitMix64::new(21));
        for how in
            [IntrinsicsRefinement::PoseOnly, IntrinsicsRefinement::Map, IntrinsicsRefinement::Free]
        {
            let fitted = fit(&truth.intrinsics, &points, how);
            assert_eq!(fitted.camera.intrinsics.distortion.model_name(), "equidistant");
            let centre_error =
                (fitted.camera.pose.centre_in_world().0 - truth.pose.centre_in_world().0).norm();
            assert!(centre_error < 1e-4, "{how:?}: centre off by {centre_error} m");
            assert!(fitted.residuals.rms_px < 0.01, "{:?}", fitted.residuals);
        }
        // camera_info off by +0.5 % in f and +0.01 in k1 (the first
        // radial coefficient, the theta^3 term here), 1 px point noise:
        // the MAP fit must win back most of what that costs on the floor.
        let (mut pose_cm, mut map_cm, mut k1_error) = (0.0, 0.0, 0.0);
        let trials = 16;
        for seed in 0..trials {
            let mut rng = SplitMix64::new(2100 + seed);
            let mut given = truth.intrinsics.clone();
            given.fx *= 1.005;
            given.fy *= 1.005;
            *given.distortion.k1_mut() += 0.01;
            let points = grid_floor_points(&truth, 4, 3, 0.08, 1.0, &mut rng);
            pose_cm += mean_floor_error_cm(
                &truth,
                &fit(&given, &points, IntrinsicsRefinement::PoseOnly).camera,
                0.2,
            );
            let map = fit(&given, &points, IntrinsicsRefinement::Map);
            map_cm += mean_floor_error_cm(&truth, &map.camera, 0.2);
            k1_error += (map.camera.intrinsics.distortion.k1() - 0.021).abs();
        }
        let (pose_cm, map_cm, k1_error) =
            (pose_cm / trials as f64, map_cm / trials as f64, k1_error / trials as f64);
        eprintln!(
            "fisheye, h = 0.2 m floor error: pose-only {pose_cm:.3} cm, MAP {map_cm:.3} cm; \
             MAP k1 error {k1_error:.4} (given 0.01 off)"
        );
        assert!(map_cm < 0.7 * pose_cm, "MAP {map_cm} cm vs pose-only {pose_cm} cm");
        assert!(k1_error < 0.006, "k1 still {k1_error} off");
    }

    #[test]
    fn decomposition_alone_is_close_and_refinement_is_closer() {
        let truth = ceiling_camera(lens_1280x720(-0.05), 3.0);
        let mut rng = SplitMix64::new(12);
        let (mut decomposed_cm, mut refined_cm) = (0.0, 0.0);
        for _ in 0..20 {
            let points = grid_floor_points(&truth, 3, 3, 0.08, 1.0, &mut rng);
            let homography = FloorHomography::fit("sim", Some(&truth.intrinsics), &points).unwrap();
            let pose =
                pose_from_homography("sim", &truth.intrinsics.k(), &homography, &points).unwrap();
            let decomposed = Camera { intrinsics: truth.intrinsics.clone(), pose };
            let options =
                FitOptions { refinement: IntrinsicsRefinement::PoseOnly, ..FitOptions::default() };
            let refined =
                fit_camera("sim", &truth.intrinsics, &homography, &points, &options).unwrap();
            decomposed_cm += mean_floor_error_cm(&truth, &decomposed, 0.2);
            refined_cm += mean_floor_error_cm(&truth, &refined.camera, 0.2);
        }
        eprintln!(
            "h = 0.2 m floor error: decomposition {:.3} cm, LM pose {:.3} cm",
            decomposed_cm / 20.0,
            refined_cm / 20.0
        );
        assert!(refined_cm < decomposed_cm, "{refined_cm} vs {decomposed_cm}");
    }

    #[test]
    fn mirrored_floor_points_are_an_error() {
        let truth = ceiling_camera(lens_1280x720(-0.05), 3.0);
        let mut points = grid_floor_points(&truth, 3, 3, 0.08, 0.0, &mut SplitMix64::new(13));
        for p in &mut points {
            p.world = FloorPoint::new(p.world.0.x, -p.world.0.y);
        }
        let homography = FloorHomography::fit("cam9", Some(&truth.intrinsics), &points).unwrap();
        let err =
            pose_from_homography("cam9", &truth.intrinsics.k(), &homography, &points).unwrap_err();
        assert!(err.to_string().contains("cam9") && err.to_string().contains("mirrored"), "{err}");
    }

    /// Mean distance, over a 16 x 9 grid spanning the image, between where
    /// the true and the fitted camera place a pixel on the plane z = h.
    fn mean_floor_error_cm(truth: &Camera, fitted: &Camera, height_m: f64) -> f64 {
        let (w, h) = (truth.intrinsics.width as f64, truth.intrinsics.height as f64);
        let mut sum = 0.0;
        let mut count = 0;
        for j in 0..9 {
            for i in 0..16 {
                let pixel = PixelPoint::new(
                    (0.02 + 0.96 * i as f64 / 15.0) * (w - 1.0),
                    (0.02 + 0.96 * j as f64 / 8.0) * (h - 1.0),
                );
                let a = truth.pixel_to_plane(pixel, height_m).unwrap();
                let b = fitted.pixel_to_plane(pixel, height_m).unwrap();
                sum += 100.0 * a.distance_m(b);
                count += 1;
            }
        }
        sum / count as f64
    }

    /// Mean floor error at h = 0.2 m (cm) of pose-only, MAP and free fits
    /// over `trials` simulated installations: a 1280x720 camera 3 m up,
    /// its camera_info off by +-0.5 % in focal length and +-0.01 in k1
    /// (`perturbation` 1; 0 for exact camera_info), `cols` x `rows` floor
    /// points with 1 px pixel noise.
    fn monte_carlo(k1: f64, perturbation: f64, cols: usize, rows: usize, trials: u64) -> [f64; 3] {
        let truth = ceiling_camera(lens_1280x720(k1), 3.0);
        let mut sums = [0.0; 3];
        for seed in 0..trials {
            let mut rng = SplitMix64::new(1000 + seed);
            let sign = |rng: &mut SplitMix64| if rng.uniform() < 0.5 { -1.0 } else { 1.0 };
            let mut given = truth.intrinsics.clone();
            let focal = 1.0 + perturbation * 0.005 * sign(&mut rng);
            given.fx *= focal;
            given.fy *= focal;
            *given.distortion.k1_mut() += perturbation * 0.01 * sign(&mut rng);
            let points = grid_floor_points(&truth, cols, rows, 0.08, 1.0, &mut rng);
            let methods = [
                IntrinsicsRefinement::PoseOnly,
                IntrinsicsRefinement::Map,
                IntrinsicsRefinement::Free,
            ];
            for (sum, how) in sums.iter_mut().zip(methods) {
                *sum += mean_floor_error_cm(&truth, &fit(&given, &points, how).camera, 0.2);
            }
        }
        sums.map(|s| s / trials as f64)
    }

    #[test]
    fn map_prior_keeps_the_gain_without_the_harm() {
        eprintln!("mean floor error at h = 0.2 m, cm, 64 seeds (pose-only / MAP / free):");
        for (cols, rows) in [(3, 3), (4, 3)] {
            let [mild_pose, mild_map, mild_free] = monte_carlo(-0.05, 1.0, cols, rows, 64);
            let [strong_pose, strong_map, strong_free] = monte_carlo(-0.3, 1.0, cols, rows, 64);
            let grid = format!("{cols}x{rows} points");
            eprintln!("  {grid}, k1 = -0.05: {mild_pose:.3} / {mild_map:.3} / {mild_free:.3}");
            eprintln!(
                "  {grid}, k1 = -0.30: {strong_pose:.3} / {strong_map:.3} / {strong_free:.3}"
            );
            assert!(
                mild_map <= 1.1 * mild_pose,
                "{cols}x{rows}: MAP harms a mild lens: {mild_map} vs {mild_pose}"
            );
            assert!(
                mild_free > 1.5 * mild_pose,
                "{cols}x{rows}: a free fit should overfit a mild lens: {mild_free} vs {mild_pose}"
            );
            assert!(
                strong_map < 0.9 * strong_pose,
                "{cols}x{rows}: MAP should help a strong lens: {strong_map} vs {strong_pose}"
            );
        }
        // With exact camera_info there is nothing to gain: the priors must
        // keep the refinement from doing harm.
        let [exact_pose, exact_map, exact_free] = monte_carlo(-0.05, 0.0, 3, 3, 64);
        eprintln!(
            "  3x3 points, k1 = -0.05, exact camera_info: {exact_pose:.3} / {exact_map:.3} / \
             {exact_free:.3}"
        );
        assert!(
            exact_map <= 1.25 * exact_pose,
            "MAP harms exact intrinsics: {exact_map} vs {exact_pose}"
        );
        assert!(exact_free > 2.0 * exact_pose, "free fit: {exact_free} vs {exact_pose}");
    }
}
