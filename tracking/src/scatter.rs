//! The measured noise of strip headings.
//!
//! The precision model (`observe.rs`) gives every tag centroid an error
//! from one configured pixel figure, and a strip's heading error follows
//! from it. The real noise depends on the video (its encoding, focus and
//! light) and on the tags' size in pixels, so it differs from camera to
//! camera and site to site. A strip of n tags at a known pitch is fitted
//! with 3 parameters, so its 2n tag coordinates leave 2n - 3 residuals
//! that measure its centroids' scatter in that very frame, with no motion
//! in them. Per camera and strip group (one tag size: one size in pixels
//! there), the tracker keeps a running mean of the fits' chi2 / dof and
//! scales the model's heading error by its square root.
//!
//! The residuals along the strip count too: with two tags they are the
//! only ones, though they also see the cell-quantised edges between
//! touching tags, which move tags along a strip, not its heading. So the
//! factor errs high (the seam scene: 0.20 px with them, 0.13 px across
//! the strip alone).
//!
//! Positions keep the model's error: theirs is dominated by calibration
//! and lens errors that the tags of one strip share, which the scatter
//! cannot see and which cancel in a heading.

use crate::strip::Scatter;

/// Weight of the model itself, degrees of freedom: the first strips
/// seen move the estimate without jumping it.
const PRIOR_DOF: f64 = 30.0;
/// The running mean forgets with this time constant, in degrees of
/// freedom (200 strips of 3 tags: a few seconds of a busy camera), so
/// it follows a change of light or encoding.
const MEMORY_DOF: f64 = 600.0;
/// One fit counts at most this many times the mean per degree of
/// freedom (three sigma): a strip half hidden by a neighbour, or one with
/// a smeared tag, is not noise of the camera.
const OUTLIER_CHI2_FACTOR: f64 = 9.0;
/// The scale factor stays within these bounds of the model's error.
const FACTOR_RANGE: (f64, f64) = (0.1, 3.0);

/// Running mean of chi2 / dof of one camera's fits of one strip group.
#[derive(Debug, Clone, Copy, PartialEq)]
struct RunningScatter {
    chi2: f64,
    dof: f64,
    /// Fits taken in.
    fits: u64,
}

impl RunningScatter {
    const PRIOR: Self = Self { chi2: PRIOR_DOF, dof: PRIOR_DOF, fits: 0 };

    fn mean(&self) -> f64 {
        self.chi2 / self.dof
    }

    fn add(&mut self, scatter: Scatter) {
        if scatter.dof == 0 || !scatter.chi2.is_finite() || scatter.chi2 < 0.0 {
            return;
        }
        let dof = f64::from(scatter.dof);
        // The floor keeps a long run of near-zero fits from capping every
        // later one at zero.
        let floor = FACTOR_RANGE.0 * FACTOR_RANGE.0;
        let chi2 = scatter.chi2.min(OUTLIER_CHI2_FACTOR * self.mean().max(floor) * dof);
        let kept = (-dof / MEMORY_DOF).exp();
        self.chi2 = self.chi2 * kept + chi2;
        self.dof = self.dof * kept + dof;
        self.fits += 1;
    }
}

/// Every camera's measured scatter of every strip group (module doc).
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct StripScatter {
    groups: usize,
    running: Vec<RunningScatter>,
}

impl StripScatter {
    pub fn new(cameras: usize, groups: usize) -> Self {
        Self { groups, running: vec![RunningScatter::PRIOR; cameras * groups] }
    }

    /// What the model's heading error of `group`'s strips in `camera` is
    /// multiplied by: the square root of the measured chi2 / dof.
    pub fn heading_factor(&self, camera: usize, group: usize) -> f64 {
        let mean = self.of(camera, group).mean();
        mean.sqrt().clamp(FACTOR_RANGE.0, FACTOR_RANGE.1)
    }

    /// The heading factor of the strip group with the most fits in
    /// `camera`; `None` before its first fit with a degree of freedom.
    pub fn measured_factor(&self, camera: usize) -> Option<f64> {
        let busiest = (0..self.groups).max_by_key(|&g| self.of(camera, g).fits)?;
        (self.of(camera, busiest).fits > 0).then(|| self.heading_factor(camera, busiest))
    }

    /// Takes in the scatter of one fit of `group`'s strip in `camera`.
    pub fn add(&mut self, camera: usize, group: usize, scatter: Scatter) {
        let slot = camera * self.groups + group;
        self.running[slot].add(scatter);
    }

    fn of(&self, camera: usize, group: usize) -> &RunningScatter {
        &self.running[camera * self.groups + group]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Fits of 3 dof whose chi2 cycles through values of mean
    /// 3 * `mean_per_dof` (a deterministic stand-in for chi2 draws).
    fn draws(mean_per_dof: f64) -> impl Iterator<Item = Scatter> {
        [0.5, 1.5, 2.5, 4.0, 6.5]
            .into_iter()
            .cycle()
            .map(move |u| Scatter { chi2: u * mean_per_dof, dof: 3 })
    }

    #[test]
    fn starts_at_the_model_and_converges_to_the_measured_scatter() {
        let mut scatter = StripScatter::new(2, 1);
        assert_eq!(scatter.heading_factor(0, 0), 1.0);
        // Camera 0 sees tags 4 times steadier than the model says
        // (chi2 / dof = 1 / 16), camera 1 as the model says.
        for (quiet, loud) in draws(1.0 / 16.0).zip(draws(1.0)).take(1000) {
            scatter.add(0, 0, quiet);
            scatter.add(1, 0, loud);
        }
        let factor = scatter.heading_factor(0, 0);
        assert!((factor - 0.25).abs() < 0.02, "{factor}");
        assert!((scatter.heading_factor(1, 0) - 1.0).abs() < 0.05);
        assert_eq!(scatter.measured_factor(0), Some(factor));
    }

    #[test]
    fn a_camera_without_fits_has_no_measured_factor() {
        let mut scatter = StripScatter::new(2, 2);
        assert_eq!(scatter.measured_factor(0), None);
        scatter.add(1, 1, Scatter { chi2: 5.0, dof: 0 });
        assert_eq!(scatter.measured_factor(1), None);
        scatter.add(1, 1, Scatter { chi2: 0.3, dof: 3 });
        assert_eq!(scatter.measured_factor(1), Some(scatter.heading_factor(1, 1)));
        assert_eq!(StripScatter::new(1, 0).measured_factor(0), None);
    }

    #[test]
    fn one_wild_fit_does_not_move_it_far_and_a_fit_without_freedom_not_at_all() {
        let mut scatter = StripScatter::new(1, 1);
        for draw in draws(1.0 / 16.0).take(1000) {
            scatter.add(0, 0, draw);
        }
        let settled = scatter.heading_factor(0, 0);
        scatter.add(0, 0, Scatter { chi2: 1e6, dof: 3 });
        let after = scatter.heading_factor(0, 0);
        assert!(after < settled * 1.05, "{settled} -> {after}");
        scatter.add(0, 0, Scatter { chi2: 5.0, dof: 0 });
        scatter.add(0, 0, Scatter { chi2: f64::NAN, dof: 3 });
        assert_eq!(scatter.heading_factor(0, 0), after);
    }

    #[test]
    fn the_factor_stays_within_its_bounds() {
        let mut scatter = StripScatter::new(1, 2);
        for _ in 0..2000 {
            scatter.add(0, 0, Scatter { chi2: 0.0, dof: 3 });
            scatter.add(0, 1, Scatter { chi2: 1e3, dof: 3 });
        }
        assert_eq!(scatter.heading_factor(0, 0), FACTOR_RANGE.0);
        assert_eq!(scatter.heading_factor(0, 1), FACTOR_RANGE.1);
    }
}
