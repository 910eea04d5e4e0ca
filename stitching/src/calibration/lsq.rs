//! A small adapter from "a function of a parameter vector returning a
//! residual vector" to the `levenberg-marquardt` crate, with a central
//! finite-difference Jacobian.
//!
//! Every fit in this crate is tiny (at most a few dozen residuals and nine
//! parameters), so numerical derivatives cost nothing that matters and keep
//! each residual function a plain closure that cannot disagree with its
//! analytic Jacobian.

use levenberg_marquardt::{LeastSquaresProblem, LevenbergMarquardt};
use nalgebra::{storage::Owned, DMatrix, DVector, Dyn};

/// A residual that stands in for "undefined here" (a point behind the
/// camera, a homography sending a point to infinity): large and finite, so
/// that the minimiser rejects the step instead of stopping on a `None`.
pub(crate) const PENALTY_RESIDUAL: f64 = 1e6;

/// The result of one minimisation.
#[derive(Debug, Clone)]
pub(crate) struct Minimum {
    /// The parameters at the minimum (never worse than the start).
    pub x: DVector<f64>,
}

struct NumericProblem<F> {
    residuals_of: F,
    x: DVector<f64>,
}

impl<F> LeastSquaresProblem<f64, Dyn, Dyn> for NumericProblem<F>
where
    F: Fn(&DVector<f64>) -> DVector<f64>,
{
    type ResidualStorage = Owned<f64, Dyn>;
    type JacobianStorage = Owned<f64, Dyn, Dyn>;
    type ParameterStorage = Owned<f64, Dyn>;

    fn set_params(&mut self, x: &DVector<f64>) {
        self.x.copy_from(x);
    }

    fn params(&self) -> DVector<f64> {
        self.x.clone()
    }

    fn residuals(&self) -> Option<DVector<f64>> {
        let r = (self.residuals_of)(&self.x);
        r.iter().all(|v| v.is_finite()).then_some(r)
    }

    fn jacobian(&self) -> Option<DMatrix<f64>> {
        let n = self.x.len();
        // Sized by the first column: the residual count is the problem's.
        let mut jacobian = DMatrix::zeros(0, n);
        let mut probe = self.x.clone();
        for j in 0..n {
            // Relative step: the cube root of machine epsilon is the optimum
            // for central differences; 1e-6 is close and reads plainly.
            let step = 1e-6 * (1.0 + self.x[j].abs());
            probe[j] = self.x[j] + step;
            let plus = (self.residuals_of)(&probe);
            probe[j] = self.x[j] - step;
            let minus = (self.residuals_of)(&probe);
            probe[j] = self.x[j];
            let column = (plus - minus) / (2.0 * step);
            if column.iter().any(|v| !v.is_finite()) {
                return None;
            }
            if j == 0 {
                jacobian = DMatrix::zeros(column.len(), n);
            }
            jacobian.set_column(j, &column);
        }
        Some(jacobian)
    }
}

/// Half the squared norm of a residual vector, `inf` when any is not finite.
pub(crate) fn cost(residuals: &DVector<f64>) -> f64 {
    if residuals.iter().all(|v| v.is_finite()) {
        0.5 * residuals.norm_squared()
    } else {
        f64::INFINITY
    }
}

/// Minimises `0.5 * |residuals_of(x)|^2` from `x0` by Levenberg-Marquardt.
///
/// The returned parameters are never worse than `x0`: if the minimiser
/// stops on a numerical failure at a worse point, `x0` comes back.
pub(crate) fn minimize<F>(x0: DVector<f64>, residuals_of: F) -> Minimum
where
    F: Fn(&DVector<f64>) -> DVector<f64>,
{
    let initial_cost = cost(&residuals_of(&x0));
    let problem = NumericProblem { residuals_of, x: x0.clone() };
    let (problem, _report) = LevenbergMarquardt::new().with_patience(200).minimize(problem);
    let final_cost = cost(&(problem.residuals_of)(&problem.x));
    if final_cost <= initial_cost {
        Minimum { x: problem.x }
    } else {
        Minimum { x: x0 }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fits_an_exponential_decay() {
        // y = a * exp(-b t), a = 2, b = 0.7, exact data.
        let t: Vec<f64> = (0..12).map(|i| i as f64 * 0.5).collect();
        let y: Vec<f64> = t.iter().map(|t| 2.0 * (-0.7 * t).exp()).collect();
        let residuals = |x: &DVector<f64>| {
            DVector::from_iterator(
                t.len(),
                t.iter().zip(&y).map(|(t, y)| x[0] * (-x[1] * t).exp() - y),
            )
        };
        let x0 = DVector::from_vec(vec![1.0, 0.1]);
        assert!(cost(&residuals(&x0)) > 1.0);
        let minimum = minimize(x0, residuals);
        assert!((minimum.x[0] - 2.0).abs() < 1e-7, "{}", minimum.x);
        assert!((minimum.x[1] - 0.7).abs() < 1e-7, "{}", minimum.x);
        assert!(cost(&residuals(&minimum.x)) < 1e-14);
    }

    #[test]
    fn never_returns_a_worse_point_than_the_start() {
        // Residuals that are NaN everywhere except at the start.
        let minimum = minimize(DVector::from_vec(vec![0.0]), |x| {
            DVector::from_vec(vec![if x[0] == 0.0 { 1.0 } else { f64::NAN }])
        });
        assert_eq!(minimum.x[0], 0.0);
    }
}
