//! Lens distortion models on the normalised image plane, the three of
//! markers.md, with OpenCV's and ROS's coefficient names and order:
//!
//! - `plumb_bob` ([`PlumbBob`], Brown-Conrady): k1, k2, p1, p2, k3;
//! - `rational_polynomial` ([`RationalPolynomial`]): k1, k2, p1, p2, k3,
//!   k4, k5, k6, radial factor `(1 + k1 r^2 + k2 r^4 + k3 r^6) /
//!   (1 + k4 r^2 + k5 r^4 + k6 r^6)` and plumb_bob's tangential terms
//!   (OpenCV calib3d, "Camera Calibration and 3D Reconstruction");
//! - `equidistant` ([`Equidistant`], Kannala-Brandt as OpenCV's fisheye
//!   module and ROS write it): k1, k2, k3, k4, `theta_d = theta (1 + k1
//!   theta^2 + k2 theta^4 + k3 theta^6 + k4 theta^8)` with `theta =
//!   atan(r)`, the distorted point `(theta_d / r) (x, y)`.
//!
//! A normalised point is `(x / z, y / z)` of a point in the camera frame:
//! it cannot stand for a direction 90 degrees or more off the optical
//! axis. A fisheye can see that far, a ceiling camera's view of the floor
//! never needs it; where a distorted point would need it, undistortion
//! gives NaN (and camera_info naming such a pixel is refused, see
//! [`Intrinsics::lens_domain_problem`](crate::Intrinsics::lens_domain_problem)).

use std::f64::consts::FRAC_PI_2;

#[cfg(test)]
use nalgebra::Vector2;
use nalgebra::{Matrix2, Point2};
use serde::{Deserialize, Serialize};

/// Newton's stopping test on the squared residual, normalised units
/// (1e-13 on the plane, under 1e-9 px for any real focal length).
const NEWTON_RESIDUAL2: f64 = 1e-26;
/// Newton steps before giving up (converged points take 3 to 6).
const NEWTON_STEPS: usize = 60;
/// Below this normalised radius the equidistant factors use their series
/// (the closed forms divide 0 by 0 at r = 0); OpenCV's own cut is 1e-8.
const EQUIDISTANT_SERIES_RADIUS: f64 = 1e-6;
/// Samples of the angle off axis (0 to 90 degrees) in the fold search.
const FOLD_SCAN_STEPS: usize = 8192;

/// `plumb_bob` distortion coefficients (k1, k2, p1, p2, k3), OpenCV order.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlumbBob {
    /// Radial r^2 coefficient.
    pub k1: f64,
    /// Radial r^4 coefficient.
    pub k2: f64,
    /// Tangential coefficient p1.
    pub p1: f64,
    /// Tangential coefficient p2.
    pub p2: f64,
    /// Radial r^6 coefficient.
    pub k3: f64,
}

impl PlumbBob {
    /// No distortion.
    pub const NONE: PlumbBob = PlumbBob { k1: 0.0, k2: 0.0, p1: 0.0, p2: 0.0, k3: 0.0 };

    /// Whether every coefficient is zero.
    pub fn is_none(&self) -> bool {
        *self == Self::NONE
    }

    /// The radial factor and its derivative with respect to r^2.
    fn radial(&self, r2: f64) -> (f64, f64) {
        let radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3));
        let d_radial = self.k1 + r2 * (2.0 * self.k2 + 3.0 * r2 * self.k3);
        (radial, d_radial)
    }

    /// Applies the distortion to a normalised point.
    pub fn distort(&self, p: Point2<f64>) -> Point2<f64> {
        let (radial, _) = self.radial(p.coords.norm_squared());
        brown_distort(p, radial, self.p1, self.p2)
    }

    /// Jacobian of [`PlumbBob::distort`] at `p`.
    pub fn jacobian(&self, p: Point2<f64>) -> Matrix2<f64> {
        let (radial, d_radial) = self.radial(p.coords.norm_squared());
        brown_jacobian(p, radial, d_radial, self.p1, self.p2)
    }

    /// Inverts [`PlumbBob::distort`] by Newton's method, which converges to
    /// machine precision in a few steps where OpenCV's fixed-point iteration
    /// leaves hundredths of a pixel at strong distortion.
    pub fn undistort(&self, distorted: Point2<f64>) -> Point2<f64> {
        if self.is_none() {
            return distorted;
        }
        newton_undistort(distorted, |p| (self.distort(p), self.jacobian(p)))
    }

    /// d(distorted radius)/d(radius) of the radial part at radius `r`.
    fn radial_slope(&self, r: f64) -> f64 {
        let r2 = r * r;
        1.0 + r2 * (3.0 * self.k1 + r2 * (5.0 * self.k2 + r2 * 7.0 * self.k3))
    }
}

/// `rational_polynomial` distortion coefficients, OpenCV order (k1, k2,
/// p1, p2, k3, k4, k5, k6): k1..k3 over the radial numerator, k4..k6 over
/// its denominator.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RationalPolynomial {
    /// Numerator r^2 coefficient.
    pub k1: f64,
    /// Numerator r^4 coefficient.
    pub k2: f64,
    /// Tangential coefficient p1.
    pub p1: f64,
    /// Tangential coefficient p2.
    pub p2: f64,
    /// Numerator r^6 coefficient.
    pub k3: f64,
    /// Denominator r^2 coefficient.
    pub k4: f64,
    /// Denominator r^4 coefficient.
    pub k5: f64,
    /// Denominator r^6 coefficient.
    pub k6: f64,
}

impl RationalPolynomial {
    /// A wide-angle lens whose denominator matters (k4 = 0.95), shared
    /// by the tests of the camera model, the fits and the mosaic.
    #[cfg(test)]
    pub(crate) fn wide_test_lens() -> Self {
        Self {
            k1: 0.6,
            k2: 0.05,
            p1: 0.0008,
            p2: -0.0004,
            k3: 0.0015,
            k4: 0.95,
            k5: 0.15,
            k6: 0.006,
        }
    }

    /// Whether every coefficient is zero (no distortion).
    pub fn is_none(&self) -> bool {
        *self == Self::default()
    }

    /// Numerator, denominator and their derivatives with respect to r^2.
    fn parts(&self, r2: f64) -> [f64; 4] {
        let numerator = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3));
        let denominator = 1.0 + r2 * (self.k4 + r2 * (self.k5 + r2 * self.k6));
        let d_numerator = self.k1 + r2 * (2.0 * self.k2 + 3.0 * r2 * self.k3);
        let d_denominator = self.k4 + r2 * (2.0 * self.k5 + 3.0 * r2 * self.k6);
        [numerator, denominator, d_numerator, d_denominator]
    }

    /// The radial factor and its derivative with respect to r^2.
    fn radial(&self, r2: f64) -> (f64, f64) {
        let [n, d, dn, dd] = self.parts(r2);
        (n / d, (dn * d - n * dd) / (d * d))
    }

    /// Applies the distortion to a normalised point.
    pub fn distort(&self, p: Point2<f64>) -> Point2<f64> {
        let (radial, _) = self.radial(p.coords.norm_squared());
        brown_distort(p, radial, self.p1, self.p2)
    }

    /// Jacobian of [`RationalPolynomial::distort`] at `p`.
    pub fn jacobian(&self, p: Point2<f64>) -> Matrix2<f64> {
        let (radial, d_radial) = self.radial(p.coords.norm_squared());
        brown_jacobian(p, radial, d_radial, self.p1, self.p2)
    }

    /// Inverts [`RationalPolynomial::distort`] by Newton's method.
    pub fn undistort(&self, distorted: Point2<f64>) -> Point2<f64> {
        if self.is_none() {
            return distorted;
        }
        newton_undistort(distorted, |p| (self.distort(p), self.jacobian(p)))
    }

    /// d(distorted radius)/d(radius) of the radial part at radius `r`;
    /// -1 where the denominator is not positive (the model has a pole
    /// there: as good as a fold).
    fn radial_slope(&self, r: f64) -> f64 {
        let r2 = r * r;
        let [n, d, dn, dd] = self.parts(r2);
        if d <= 0.0 {
            return -1.0;
        }
        // d(r n / d)/dr = n / d + 2 r^2 (n' d - n d') / d^2, primes on r^2.
        n / d + 2.0 * r2 * (dn * d - n * dd) / (d * d)
    }
}

/// `equidistant` (Kannala-Brandt fisheye) coefficients k1..k4 of
/// `theta_d = theta (1 + k1 theta^2 + k2 theta^4 + k3 theta^6 + k4 theta^8)`,
/// OpenCV's fisheye module and ROS. All zero is not "no distortion": it is
/// the ideal equidistant fisheye, distorted radius = angle off axis.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Equidistant {
    /// theta^3 coefficient.
    pub k1: f64,
    /// theta^5 coefficient.
    pub k2: f64,
    /// theta^7 coefficient.
    pub k3: f64,
    /// theta^9 coefficient.
    pub k4: f64,
}

impl Equidistant {
    /// The distorted radius of a ray `theta_rad` off the optical axis.
    pub fn theta_d(&self, theta_rad: f64) -> f64 {
        let t2 = theta_rad * theta_rad;
        theta_rad * (1.0 + t2 * (self.k1 + t2 * (self.k2 + t2 * (self.k3 + t2 * self.k4))))
    }

    /// d(theta_d)/d(theta).
    fn theta_d_slope(&self, theta_rad: f64) -> f64 {
        let t2 = theta_rad * theta_rad;
        1.0 + t2
            * (3.0 * self.k1 + t2 * (5.0 * self.k2 + t2 * (7.0 * self.k3 + t2 * 9.0 * self.k4)))
    }

    /// Applies the distortion to a normalised point: scales it by
    /// `theta_d / r` (1 at r = 0).
    pub fn distort(&self, p: Point2<f64>) -> Point2<f64> {
        let r = p.coords.norm();
        let scale = if r < EQUIDISTANT_SERIES_RADIUS {
            // theta_d / r = 1 + (k1 - 1/3) r^2 + O(r^4).
            1.0 + (self.k1 - 1.0 / 3.0) * r * r
        } else {
            self.theta_d(r.atan()) / r
        };
        p * scale
    }

    /// Jacobian of [`Equidistant::distort`] at `p`: with s(r) = theta_d / r,
    /// `s I + (s'(r) / r) p p^T`.
    pub fn jacobian(&self, p: Point2<f64>) -> Matrix2<f64> {
        let r = p.coords.norm();
        let (s, ds_over_r) = if r < EQUIDISTANT_SERIES_RADIUS {
            let c = self.k1 - 1.0 / 3.0;
            (1.0 + c * r * r, 2.0 * c)
        } else {
            let theta = r.atan();
            let s = self.theta_d(theta) / r;
            // s' = (theta_d'(theta) / (1 + r^2) - s) / r.
            let ds = (self.theta_d_slope(theta) / (1.0 + r * r) - s) / r;
            (s, ds / r)
        };
        let (x, y) = (p.x, p.y);
        Matrix2::new(
            s + ds_over_r * x * x,
            ds_over_r * x * y,
            ds_over_r * x * y,
            s + ds_over_r * y * y,
        )
    }

    /// Inverts [`Equidistant::distort`]: the model is purely radial, so
    /// Newton's method runs on the angle, `theta_d(theta) = |distorted|`,
    /// safeguarded by bisection within 0..90 degrees. NaN where no angle
    /// under 90 degrees distorts that far.
    pub fn undistort(&self, distorted: Point2<f64>) -> Point2<f64> {
        let distorted_radius = distorted.coords.norm();
        if distorted_radius == 0.0 {
            return distorted;
        }
        match self.theta_of_distorted_radius(distorted_radius) {
            Some(theta) => distorted * (theta.tan() / distorted_radius),
            None => Point2::new(f64::NAN, f64::NAN),
        }
    }

    /// The angle off axis (radians, under 90 degrees) whose distorted radius
    /// is `distorted_radius`, or `None` when there is none.
    fn theta_of_distorted_radius(&self, distorted_radius: f64) -> Option<f64> {
        let f = |theta: f64| self.theta_d(theta) - distorted_radius;
        // theta_d(0) = 0 < rd: bracket the first crossing. Usually 90
        // degrees brackets it; a lens that folds back before 90 degrees
        // may cross and come back, so look for the crossing coarsely then.
        let mut hi = FRAC_PI_2;
        let at_90_deg = f(hi);
        if at_90_deg.is_nan() || at_90_deg <= 0.0 {
            let steps = 64;
            hi = (1..steps)
                .map(|i| FRAC_PI_2 * i as f64 / steps as f64)
                .find(|&theta| f(theta) > 0.0)?;
        }
        let mut lo = 0.0;
        let mut theta = if distorted_radius < hi { distorted_radius } else { 0.5 * hi };
        for _ in 0..NEWTON_STEPS {
            let value = f(theta);
            if value == 0.0 {
                return Some(theta);
            }
            if value < 0.0 {
                lo = theta;
            } else {
                hi = theta;
            }
            let slope = self.theta_d_slope(theta);
            let mut next = theta - value / slope;
            if !(next > lo && next < hi) {
                next = 0.5 * (lo + hi);
            }
            if (next - theta).abs() <= 2.0 * f64::EPSILON * next {
                return Some(next);
            }
            theta = next;
        }
        Some(theta)
    }
}

/// A lens model with its coefficients: what `distortion_model` and
/// `distortion_coefficients` of a camera_info file say.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "model", rename_all = "snake_case")]
pub enum Distortion {
    /// `plumb_bob`.
    PlumbBob(PlumbBob),
    /// `rational_polynomial`.
    RationalPolynomial(RationalPolynomial),
    /// `equidistant` (fisheye).
    Equidistant(Equidistant),
}

impl Default for Distortion {
    fn default() -> Self {
        Self::NONE
    }
}

impl From<PlumbBob> for Distortion {
    fn from(d: PlumbBob) -> Self {
        Self::PlumbBob(d)
    }
}

impl From<RationalPolynomial> for Distortion {
    fn from(d: RationalPolynomial) -> Self {
        Self::RationalPolynomial(d)
    }
}

impl From<Equidistant> for Distortion {
    fn from(d: Equidistant) -> Self {
        Self::Equidistant(d)
    }
}

/// The model names camera_info may give, for error messages.
pub const SUPPORTED_MODELS: &str = "plumb_bob, rational_polynomial or equidistant";

/// Which lens model, without its coefficients; serialised as its ROS name.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LensModel {
    /// `plumb_bob`.
    #[default]
    PlumbBob,
    /// `rational_polynomial`.
    RationalPolynomial,
    /// `equidistant` (fisheye).
    Equidistant,
}

impl LensModel {
    /// The ROS `distortion_model` name.
    pub fn ros_name(self) -> &'static str {
        match self {
            LensModel::PlumbBob => "plumb_bob",
            LensModel::RationalPolynomial => "rational_polynomial",
            LensModel::Equidistant => "equidistant",
        }
    }

    /// The model of a ROS `distortion_model` name.
    pub fn from_ros_name(name: &str) -> Option<Self> {
        [LensModel::PlumbBob, LensModel::RationalPolynomial, LensModel::Equidistant]
            .into_iter()
            .find(|m| m.ros_name() == name)
    }

    /// The coefficients' names in ROS and OpenCV order.
    pub fn coefficient_names(self) -> &'static [&'static str] {
        match self {
            LensModel::PlumbBob => &["k1", "k2", "p1", "p2", "k3"],
            LensModel::RationalPolynomial => &["k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6"],
            LensModel::Equidistant => &["k1", "k2", "k3", "k4"],
        }
    }

    /// "8 (k1, k2, p1, p2, k3, k4, k5, k6)": how many coefficients, which.
    pub fn takes(self) -> String {
        let names = self.coefficient_names();
        format!("{} ({})", names.len(), names.join(", "))
    }
}

impl Distortion {
    /// No distortion (plumb_bob with zero coefficients).
    pub const NONE: Distortion = Distortion::PlumbBob(PlumbBob::NONE);

    /// Whether the model is the identity: plumb_bob or rational_polynomial
    /// with every coefficient zero. Never for equidistant, which bends
    /// every ray off the axis whatever its coefficients.
    pub fn is_none(&self) -> bool {
        match self {
            Distortion::PlumbBob(d) => d.is_none(),
            Distortion::RationalPolynomial(d) => d.is_none(),
            Distortion::Equidistant(_) => false,
        }
    }

    /// The lens model.
    pub fn model(&self) -> LensModel {
        match self {
            Distortion::PlumbBob(_) => LensModel::PlumbBob,
            Distortion::RationalPolynomial(_) => LensModel::RationalPolynomial,
            Distortion::Equidistant(_) => LensModel::Equidistant,
        }
    }

    /// The ROS `distortion_model` name.
    pub fn model_name(&self) -> &'static str {
        self.model().ros_name()
    }

    /// `model` with exactly its coefficients ([`LensModel::coefficient_names`]
    /// order); `None` for another count.
    pub fn from_coefficients(model: LensModel, c: &[f64]) -> Option<Self> {
        Some(match (model, c) {
            (LensModel::PlumbBob, &[k1, k2, p1, p2, k3]) => PlumbBob { k1, k2, p1, p2, k3 }.into(),
            (LensModel::RationalPolynomial, &[k1, k2, p1, p2, k3, k4, k5, k6]) => {
                RationalPolynomial { k1, k2, p1, p2, k3, k4, k5, k6 }.into()
            }
            (LensModel::Equidistant, &[k1, k2, k3, k4]) => Equidistant { k1, k2, k3, k4 }.into(),
            _ => return None,
        })
    }

    /// The coefficients in ROS and OpenCV order, as `distortion_coefficients`
    /// lists them.
    pub fn coefficients(&self) -> Vec<f64> {
        match *self {
            Distortion::PlumbBob(PlumbBob { k1, k2, p1, p2, k3 }) => vec![k1, k2, p1, p2, k3],
            Distortion::RationalPolynomial(RationalPolynomial {
                k1,
                k2,
                p1,
                p2,
                k3,
                k4,
                k5,
                k6,
            }) => vec![k1, k2, p1, p2, k3, k4, k5, k6],
            Distortion::Equidistant(Equidistant { k1, k2, k3, k4 }) => vec![k1, k2, k3, k4],
        }
    }

    /// The model named `model` (a ROS `distortion_model`) with coefficients
    /// `data` (`distortion_coefficients.data`, `None` when the file has
    /// none). The error names the field and says what the model takes.
    ///
    /// - plumb_bob: no coefficients (no distortion), 4 (OpenCV's k1, k2,
    ///   p1, p2), 5, or more where those after the fifth are zero (some
    ///   tools write 8);
    /// - rational_polynomial: 8;
    /// - equidistant: 4.
    pub fn from_ros(model: &str, data: Option<&[f64]>) -> Result<Self, String> {
        let Some(lens) = LensModel::from_ros_name(model) else {
            return Err(format!(
                "distortion_model {model:?} is not supported: use {SUPPORTED_MODELS}"
            ));
        };
        let count = match data {
            Some(d) => format!("has {} values", d.len()),
            None => "is missing".to_string(),
        };
        let d = data.unwrap_or_default();
        if lens == LensModel::PlumbBob {
            if d.is_empty() {
                return Ok(Distortion::NONE);
            }
            if let Some(extra) = d.iter().skip(5).position(|&c| c != 0.0) {
                return Err(format!(
                    "distortion_coefficients.data[{}] = {}: plumb_bob has 5 coefficients (k1, k2, p1, p2, k3), any after them must be zero",
                    5 + extra,
                    d[5 + extra]
                ));
            }
            // OpenCV's 4-vector leaves k3 out.
            let mut five = [0.0; 5];
            if d.len() >= 4 {
                let n = d.len().min(5);
                five[..n].copy_from_slice(&d[..n]);
                let [k1, k2, p1, p2, k3] = five;
                return Ok(PlumbBob { k1, k2, p1, p2, k3 }.into());
            }
            return Err(format!(
                "distortion_coefficients {count}: plumb_bob takes {}, or 4 without k3, or more where those after the fifth are zero",
                lens.takes()
            ));
        }
        Distortion::from_coefficients(lens, d).filter(|_| data.is_some()).ok_or_else(|| {
            format!("distortion_coefficients {count}: {model} takes {}", lens.takes())
        })
    }

    /// The first radial coefficient, k1 in every model: what calibration
    /// refines and what a calibration's k1 error is about.
    pub fn k1(&self) -> f64 {
        match self {
            Distortion::PlumbBob(d) => d.k1,
            Distortion::RationalPolynomial(d) => d.k1,
            Distortion::Equidistant(d) => d.k1,
        }
    }

    /// The first radial coefficient, to change it (see [`Distortion::k1`]).
    pub fn k1_mut(&mut self) -> &mut f64 {
        match self {
            Distortion::PlumbBob(d) => &mut d.k1,
            Distortion::RationalPolynomial(d) => &mut d.k1,
            Distortion::Equidistant(d) => &mut d.k1,
        }
    }

    /// Applies the distortion to a normalised point.
    pub fn distort(&self, p: Point2<f64>) -> Point2<f64> {
        match self {
            Distortion::PlumbBob(d) => d.distort(p),
            Distortion::RationalPolynomial(d) => d.distort(p),
            Distortion::Equidistant(d) => d.distort(p),
        }
    }

    /// Jacobian of [`Distortion::distort`] at `p`.
    pub fn jacobian(&self, p: Point2<f64>) -> Matrix2<f64> {
        match self {
            Distortion::PlumbBob(d) => d.jacobian(p),
            Distortion::RationalPolynomial(d) => d.jacobian(p),
            Distortion::Equidistant(d) => d.jacobian(p),
        }
    }

    /// Inverts [`Distortion::distort`] (Newton's method); NaN or a point
    /// that does not distort back where the model has no inverse there
    /// (see [`crate::Intrinsics::lens_domain_problem`]).
    pub fn undistort(&self, distorted: Point2<f64>) -> Point2<f64> {
        match self {
            Distortion::PlumbBob(d) => d.undistort(distorted),
            Distortion::RationalPolynomial(d) => d.undistort(distorted),
            Distortion::Equidistant(d) => d.undistort(distorted),
        }
    }

    /// The sign of d(distorted radius)/d(radius) of the radial part at
    /// normalised radius `r` (positive: the model still opens out).
    fn radial_slope(&self, r: f64) -> f64 {
        match self {
            Distortion::PlumbBob(d) => d.radial_slope(r),
            Distortion::RationalPolynomial(d) => d.radial_slope(r),
            // d(theta_d)/dr = theta_d'(theta) / (1 + r^2): theta_d' has its sign.
            Distortion::Equidistant(d) => d.theta_d_slope(r.atan()),
        }
    }

    /// The normalised radius where the radial part of the model stops
    /// opening out (its distorted radius stops growing with the radius):
    /// beyond it the model folds back, so that two radii share a distorted
    /// one, and it is no lens. Infinite where it opens out all the way to
    /// 90 degrees off axis. Tangential terms are left out (they are small).
    pub fn fold_radius(&self) -> f64 {
        if self.is_none() {
            return f64::INFINITY;
        }
        // Sampled over the angle off axis, so that one scan covers the
        // narrow lens and the 150-degree fisheye alike.
        let radius = |i: usize| (FRAC_PI_2 * i as f64 / FOLD_SCAN_STEPS as f64).tan();
        let opens_out = |r: f64| self.radial_slope(r) > 0.0;
        let Some(first_bad) = (1..FOLD_SCAN_STEPS).find(|&i| !opens_out(radius(i))) else {
            return f64::INFINITY;
        };
        // Bisect between the last good sample and the first bad one.
        let (mut good, mut bad) = (radius(first_bad - 1), radius(first_bad));
        for _ in 0..60 {
            let mid = 0.5 * (good + bad);
            if opens_out(mid) {
                good = mid;
            } else {
                bad = mid;
            }
        }
        good
    }
}

/// `p` scaled by `radial` plus plumb_bob's tangential terms.
fn brown_distort(p: Point2<f64>, radial: f64, p1: f64, p2: f64) -> Point2<f64> {
    let (x, y) = (p.x, p.y);
    let r2 = x * x + y * y;
    Point2::new(
        x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x),
        y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y,
    )
}

/// Jacobian of [`brown_distort`] given the radial factor and its
/// derivative with respect to r^2.
fn brown_jacobian(p: Point2<f64>, radial: f64, d_radial: f64, p1: f64, p2: f64) -> Matrix2<f64> {
    let (x, y) = (p.x, p.y);
    let cross = 2.0 * x * y * d_radial + 2.0 * p1 * x + 2.0 * p2 * y;
    Matrix2::new(
        radial + 2.0 * x * x * d_radial + 2.0 * p1 * y + 6.0 * p2 * x,
        cross,
        cross,
        radial + 2.0 * y * y * d_radial + 6.0 * p1 * y + 2.0 * p2 * x,
    )
}

/// Newton's method on `model(p) = distorted` from `p = distorted`, with
/// the step halved while it does not reduce the residual (strong barrel
/// distortion near the image corners overshoots otherwise). Returns the
/// last iterate if it does not converge: callers check the round trip.
fn newton_undistort(
    distorted: Point2<f64>,
    model: impl Fn(Point2<f64>) -> (Point2<f64>, Matrix2<f64>),
) -> Point2<f64> {
    let mut p = distorted;
    let (value, mut jacobian) = model(p);
    let mut residual2 = (value - distorted).norm_squared();
    let mut residual = value - distorted;
    for _ in 0..NEWTON_STEPS {
        if residual2.is_nan() || residual2 < NEWTON_RESIDUAL2 {
            // Converged, or NaN: nothing more to do either way.
            break;
        }
        let Some(inverse) = jacobian.try_inverse() else { break };
        let step = inverse * residual;
        let mut fraction = 1.0;
        let accepted = loop {
            let candidate = p - step * fraction;
            let (value, candidate_jacobian) = model(candidate);
            let candidate_residual = value - distorted;
            let candidate_residual2 = candidate_residual.norm_squared();
            if candidate_residual2 < residual2 {
                break Some((
                    candidate,
                    candidate_jacobian,
                    candidate_residual,
                    candidate_residual2,
                ));
            }
            fraction *= 0.5;
            if fraction < 1e-4 {
                break None;
            }
        };
        let Some((candidate, candidate_jacobian, candidate_residual, candidate_residual2)) =
            accepted
        else {
            break;
        };
        p = candidate;
        jacobian = candidate_jacobian;
        residual = candidate_residual;
        residual2 = candidate_residual2;
    }
    p
}

#[cfg(test)]
mod tests {
    use super::*;

    fn models() -> [Distortion; 3] {
        [
            PlumbBob { k1: -0.3, k2: 0.09, p1: 0.001, p2: -0.0007, k3: -0.01 }.into(),
            RationalPolynomial::wide_test_lens().into(),
            Equidistant { k1: 0.021, k2: -0.0074, k3: 0.0011, k4: -0.00013 }.into(),
        ]
    }

    #[test]
    fn jacobians_match_central_differences() {
        let h = 1e-6;
        for d in models() {
            // From the axis (the equidistant series) to 70 degrees off it.
            for p in [(0.0, 0.0), (3e-7, -2e-7), (0.2, -0.1), (-0.6, 0.5), (1.1, 0.9), (-2.0, 1.8)]
            {
                let p = Point2::new(p.0, p.1);
                let j = d.jacobian(p);
                for (axis, step) in [(0, Vector2::new(h, 0.0)), (1, Vector2::new(0.0, h))] {
                    let numeric = (d.distort(p + step) - d.distort(p - step)) / (2.0 * h);
                    let analytic = j.column(axis);
                    assert!(
                        (numeric - analytic).norm() < 1e-7,
                        "{} at {p:?}, d/d{axis}: {numeric:?} vs {analytic:?}",
                        d.model_name()
                    );
                }
            }
        }
    }

    #[test]
    fn undistort_inverts_distort_from_the_axis_to_the_lens_domain() {
        for d in models() {
            let widest = match d {
                // 45, 68 and 80 degrees off axis.
                Distortion::PlumbBob(_) => 1.0,
                Distortion::RationalPolynomial(_) => 2.5,
                Distortion::Equidistant(_) => 5.7,
            };
            for i in 0..=200 {
                let r = widest * i as f64 / 200.0;
                let angle = 0.7 + i as f64;
                let p = Point2::new(r * angle.cos(), r * angle.sin());
                let back = d.undistort(d.distort(p));
                // Relative: 1e-12 of a radius of 5.7 is far below a micropixel.
                assert!(
                    (back - p).norm() <= 1e-12 * r.max(1.0),
                    "{} at {p:?}: {back:?}",
                    d.model_name()
                );
            }
            assert_eq!(d.undistort(Point2::origin()), Point2::origin());
        }
    }

    #[test]
    fn the_equidistant_model_has_no_inverse_at_90_degrees_or_more() {
        let d = Equidistant::default();
        // theta_d = theta: a distorted radius of pi / 2 is 90 degrees.
        assert!(d.undistort(Point2::new(FRAC_PI_2 - 1e-4, 0.0)).x > 1e3);
        assert!(d.undistort(Point2::new(FRAC_PI_2 + 1e-4, 0.0)).x.is_nan());
        assert!(d.undistort(Point2::new(0.0, 3.0)).y.is_nan());
    }

    #[test]
    fn fold_radius_of_each_model() {
        // r (1 + k1 r^2) peaks at r = 1 / sqrt(-3 k1).
        let barrel: Distortion = PlumbBob { k1: -0.08, ..PlumbBob::NONE }.into();
        assert!((barrel.fold_radius() - 1.0 / 0.24f64.sqrt()).abs() < 1e-9);
        assert_eq!(Distortion::NONE.fold_radius(), f64::INFINITY);
        // theta (1 - 0.3 theta^2) peaks at theta = 1 / sqrt(0.9).
        let fisheye: Distortion = Equidistant { k1: -0.3, ..Equidistant::default() }.into();
        let want = (1.0 / 0.9f64.sqrt()).tan();
        assert!((fisheye.fold_radius() - want).abs() < 1e-9, "{}", fisheye.fold_radius());
        assert_eq!(Distortion::from(Equidistant::default()).fold_radius(), f64::INFINITY);
        // A denominator that reaches zero at r^2 = 2 is a fold at the latest there.
        let pole: Distortion = RationalPolynomial { k4: -0.5, ..Default::default() }.into();
        assert!(pole.fold_radius() <= 2f64.sqrt(), "{}", pole.fold_radius());
        // k3 < 0 turns the test plumb_bob back at r = 2.04, far outside
        // its image; the other two open out to 90 degrees.
        let [plumb_bob, rational, equidistant] = models();
        assert!((plumb_bob.fold_radius() - 2.0409).abs() < 1e-4, "{}", plumb_bob.fold_radius());
        assert_eq!(rational.fold_radius(), f64::INFINITY);
        assert_eq!(equidistant.fold_radius(), f64::INFINITY);
    }

    #[test]
    fn ros_names_and_coefficients_read_back() {
        for d in models() {
            let back = Distortion::from_ros(d.model_name(), Some(&d.coefficients())).unwrap();
            assert_eq!(back, d);
            let json = serde_json::to_string(&d).unwrap();
            assert!(json.contains(&format!("\"model\":\"{}\"", d.model_name())), "{json}");
            assert_eq!(serde_json::from_str::<Distortion>(&json).unwrap(), d);
        }
        assert!(!Distortion::from(Equidistant::default()).is_none());
        assert!(Distortion::from(RationalPolynomial::default()).is_none());
        let mut d = models()[2];
        *d.k1_mut() += 0.5;
        assert_eq!(d.k1(), 0.521);
    }
}
