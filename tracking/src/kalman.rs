//! Constant-velocity Kalman filter on floor x, y and heading.
//!
//! State `[x, y, heading, vx, vy, omega]` (metres, radians, per second).
//! Process noise is white acceleration (continuous model) on each axis.
//! Measurements have independent errors, so they are applied one scalar at
//! a time, which is exact for a diagonal R. The heading innovation is
//! wrapped to (-pi, pi] and the state's heading is wrapped after each
//! update, so a robot turning through +-pi never sees a 2 pi jump.

use nadir_stitching::FloorPoint;
use nalgebra::{SMatrix, SVector};

use crate::fragments::LooseBlob;
use crate::fusion::Observation;

type State = SVector<f64, 6>;
type Covariance = SMatrix<f64, 6, 6>;

const HEADING: usize = 2;
/// Initial velocity uncertainty: about a walking robot, m/s.
const INITIAL_SPEED_SIGMA_MPS: f64 = 1.0;
/// Initial turn-rate uncertainty, rad/s.
const INITIAL_TURN_SIGMA_RADPS: f64 = 2.0;
/// Speed and turn uncertainty of a track held at rest, m/s and rad/s.
const HELD_SPEED_SIGMA_MPS: f64 = 0.3;
const HELD_TURN_SIGMA_RADPS: f64 = 1.0;

/// Wraps an angle to (-pi, pi].
pub fn wrap_angle(angle_rad: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    let wrapped = (angle_rad + PI).rem_euclid(TAU) - PI;
    if wrapped <= -PI {
        wrapped + TAU
    } else {
        wrapped
    }
}

/// Time constants with which an unmeasured track's rates die down,
/// seconds; 0: that rate is kept.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct CoastDecay {
    /// Of its speed.
    pub speed_s: f64,
    /// Of its turn rate.
    pub turn_s: f64,
}

impl CoastDecay {
    /// Every rate kept (a measured track).
    pub const NONE: Self = Self { speed_s: 0.0, turn_s: 0.0 };
}

/// The motion model's allowance for a robot that starts, stops or
/// changes a turn: the quiet model's angular acceleration noise lets a
/// steady heading be averaged over many frames, but would lag a turn
/// that starts dead. A heading measurement more than `gate_sigmas` from
/// the prediction (in sigmas of their joint error), or more than
/// `gate_rad` and half the measurement's own sigma (a noisy camera's
/// sigmas would let the lag grow large; a weak heading, sigma 20 degrees,
/// 4 off, is no turn), is
/// taken for such a change: the angular acceleration noise `sigma_radps2`
/// over the frame's `dt_s` is added before it is applied, so the filter
/// follows at once.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct TurnChange {
    pub sigma_radps2: f64,
    pub gate_sigmas: f64,
    pub gate_rad: f64,
    pub dt_s: f64,
}

/// The filter of one track.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct PoseFilter {
    state: State,
    covariance: Covariance,
}

impl PoseFilter {
    /// A filter at rest at a first measurement; without a heading the
    /// heading starts at 0 with a variance of pi^2.
    pub fn new(centre: FloorPoint, sigma_m: f64, heading: Option<(f64, f64)>) -> Self {
        let (heading_rad, heading_sigma) = heading.unwrap_or((0.0, std::f64::consts::PI));
        let state = State::from([centre.0.x, centre.0.y, wrap_angle(heading_rad), 0.0, 0.0, 0.0]);
        let variances = [
            sigma_m * sigma_m,
            sigma_m * sigma_m,
            heading_sigma * heading_sigma,
            INITIAL_SPEED_SIGMA_MPS.powi(2),
            INITIAL_SPEED_SIGMA_MPS.powi(2),
            INITIAL_TURN_SIGMA_RADPS.powi(2),
        ];
        Self { state, covariance: Covariance::from_diagonal(&SVector::from(variances)) }
    }

    /// Moves the state `dt_s` ahead.
    ///
    /// `coast_decay`: for a track nothing measures, its speed and turn
    /// rate decay with these time constants (robots stop and turn in
    /// place; a pose is not extrapolated at the last speed and turn rate
    /// for ever): over `dt` each axis advances by `rate tau (1 - e^(-dt/tau))`
    /// and its rate shrinks by `e^(-dt/tau)`.
    pub fn predict(
        &mut self,
        dt_s: f64,
        acceleration_sigma_mps2: f64,
        angular_sigma_radps2: f64,
        coast_decay: CoastDecay,
    ) {
        if dt_s <= 0.0 {
            return;
        }
        let mut transition = Covariance::identity();
        for axis in 0..3 {
            transition[(axis, axis + 3)] = dt_s;
        }
        // The rate a decay takes away becomes uncertainty: the robot may
        // have stopped or kept going, so mean^2 + variance of each rate
        // stays what its mean^2 was (the decay is a mean-reverting walk).
        let mut decay_noise = [0.0; 3];
        let decay = coast_decay;
        for (axis, tau) in [(0, decay.speed_s), (1, decay.speed_s), (HEADING, decay.turn_s)] {
            if tau > 0.0 {
                let kept = (-dt_s / tau).exp();
                transition[(axis, axis + 3)] = tau * (1.0 - kept);
                transition[(axis + 3, axis + 3)] = kept;
                decay_noise[axis] = self.state[axis + 3].powi(2) * (1.0 - kept * kept);
            }
        }
        self.state = transition * self.state;
        self.state[HEADING] = wrap_angle(self.state[HEADING]);
        let mut noise = Covariance::zeros();
        for (axis, sigma) in
            [(0, acceleration_sigma_mps2), (1, acceleration_sigma_mps2), (2, angular_sigma_radps2)]
        {
            let q = sigma * sigma;
            noise[(axis, axis)] = q * dt_s.powi(3) / 3.0;
            noise[(axis, axis + 3)] = q * dt_s.powi(2) / 2.0;
            noise[(axis + 3, axis)] = q * dt_s.powi(2) / 2.0;
            noise[(axis + 3, axis + 3)] = q * dt_s + decay_noise[axis];
        }
        self.covariance = transition * self.covariance * transition.transpose() + noise;
    }

    /// Keeps the heading within `max_rad` of `reference` (its last
    /// measurement): beyond it, the heading stops there and so does the
    /// turn.
    pub fn hold_heading_within(&mut self, reference_rad: f64, max_rad: f64) {
        let off = wrap_angle(self.state[HEADING] - reference_rad);
        if off.abs() > max_rad {
            self.state[HEADING] = wrap_angle(reference_rad + max_rad.copysign(off));
            self.state[HEADING + 3] = 0.0;
        }
    }

    /// Applies a position measurement.
    pub fn update_position(&mut self, centre: FloorPoint, sigma_m: f64) {
        for (axis, measured) in [(0, centre.0.x), (1, centre.0.y)] {
            let innovation = measured - self.state[axis];
            self.update_row(&State::ith(axis, 1.0), innovation, sigma_m * sigma_m);
        }
    }

    /// Applies a heading measurement of the filter's time, whatever its
    /// innovation.
    #[cfg(test)]
    pub fn update_heading(&mut self, heading_rad: f64, sigma_rad: f64) {
        let never = TurnChange { sigma_radps2: 0.0, gate_sigmas: 0.0, gate_rad: 0.0, dt_s: 0.0 };
        self.update_heading_or_turn(heading_rad, sigma_rad, 0.0, never);
    }

    /// Applies a heading measurement, first widening the heading and turn
    /// rate's uncertainty where it shows a change of turn ([`TurnChange`]).
    ///
    /// A heading measured `lead_s` before the filter's time and moved on
    /// by its turn rate is off by the rate's error times the lead: it is
    /// applied as a measurement of heading - lead * rate, so that it
    /// corrects the rate too (a camera half a period late sees a turn
    /// start or stop before the rate knows it).
    pub fn update_heading_or_turn(
        &mut self,
        heading_rad: f64,
        sigma_rad: f64,
        lead_s: f64,
        turn: TurnChange,
    ) {
        let mut row = SVector::<f64, 6>::zeros();
        row[HEADING] = 1.0;
        row[HEADING + 3] = -lead_s;
        let innovation = wrap_angle(heading_rad - self.state[HEADING]);
        let joint_variance =
            (row.transpose() * self.covariance * row)[(0, 0)] + sigma_rad * sigma_rad;
        let gate = turn.gate_sigmas;
        let changed = innovation * innovation > gate * gate * joint_variance
            || innovation.abs() > turn.gate_rad.max(0.5 * sigma_rad);
        if changed && turn.dt_s > 0.0 {
            let q = turn.sigma_radps2 * turn.sigma_radps2;
            let dt = turn.dt_s;
            self.covariance[(HEADING, HEADING)] += q * dt.powi(3) / 3.0;
            self.covariance[(HEADING, HEADING + 3)] += q * dt.powi(2) / 2.0;
            self.covariance[(HEADING + 3, HEADING)] += q * dt.powi(2) / 2.0;
            self.covariance[(HEADING + 3, HEADING + 3)] += q * dt;
        }
        self.update_row(&row, innovation, sigma_rad * sigma_rad);
    }

    /// Applies a measurement of the state along `row` (`row . state`),
    /// `innovation` off the prediction, of error variance `variance`.
    fn update_row(&mut self, row: &State, innovation: f64, variance: f64) {
        let row_covariance = row.transpose() * self.covariance;
        let s = (row_covariance * row)[(0, 0)] + variance;
        if !(s > 0.0 && s.is_finite() && innovation.is_finite()) {
            return;
        }
        let gain: State = self.covariance * row / s;
        self.state += gain * innovation;
        self.state[HEADING] = wrap_angle(self.state[HEADING]);
        self.covariance -= gain * row_covariance;
        // Keep it symmetric against rounding.
        self.covariance = (self.covariance + self.covariance.transpose()) * 0.5;
    }

    /// Stops the estimate at `at` (negative information: the robot is
    /// somewhere in the unseen floor around it): no velocity, no turn,
    /// position sigma `sigma_along_m` along the direction `along_rad` and
    /// no more than that across it; the heading keeps its estimate.
    pub fn hold_at(&mut self, at: FloorPoint, along_rad: f64, sigma_along_m: f64) {
        self.state[0] = at.0.x;
        self.state[1] = at.0.y;
        for axis in 3..6 {
            self.state[axis] = 0.0;
        }
        let across_var = self.position_sigma_m().min(sigma_along_m).powi(2);
        let (c, s) = (along_rad.cos(), along_rad.sin());
        let along_var = sigma_along_m * sigma_along_m;
        let heading_var = self.covariance[(HEADING, HEADING)];
        let mut covariance = Covariance::zeros();
        covariance[(0, 0)] = along_var * c * c + across_var * s * s;
        covariance[(1, 1)] = along_var * s * s + across_var * c * c;
        covariance[(0, 1)] = (along_var - across_var) * c * s;
        covariance[(1, 0)] = covariance[(0, 1)];
        covariance[(HEADING, HEADING)] = heading_var;
        // Held means at rest: a small speed and turn uncertainty, so that
        // the next measurement moves it there rather than sets it moving.
        covariance[(3, 3)] = HELD_SPEED_SIGMA_MPS.powi(2);
        covariance[(4, 4)] = HELD_SPEED_SIGMA_MPS.powi(2);
        covariance[(5, 5)] = HELD_TURN_SIGMA_RADPS.powi(2);
        self.covariance = covariance;
    }

    /// Estimated velocity, metres per second.
    pub fn velocity_mps(&self) -> nalgebra::Vector2<f64> {
        nalgebra::Vector2::new(self.state[3], self.state[4])
    }

    /// Estimated position.
    pub fn position(&self) -> FloorPoint {
        FloorPoint::new(self.state[0], self.state[1])
    }

    /// Standard deviation of the heading, radians.
    pub fn heading_sigma_rad(&self) -> f64 {
        self.covariance[(HEADING, HEADING)].max(0.0).sqrt()
    }

    /// A heading seen `lead_s` before the filter's time, moved on to it by
    /// the estimated turn rate (apply it with that lead:
    /// [`Self::update_heading_or_turn`]).
    pub fn heading_moved_on(&self, heading_rad: f64, lead_s: f64) -> f64 {
        wrap_angle(heading_rad + self.state[HEADING + 3] * lead_s)
    }

    /// Estimated heading in (-pi, pi].
    pub fn heading_rad(&self) -> f64 {
        wrap_angle(self.state[HEADING])
    }

    /// `observation`, made `lead_s` before the filter's time, moved to it
    /// by the estimated velocity and turn rate; its error grows by their
    /// uncertainty over that time.
    ///
    /// An observation made after the filter's time (`lead_s` < 0) with
    /// `anchor`, the track's measured estimate of an earlier time (how
    /// long before the filter's time, where, sigma), is instead
    /// interpolated between the two: the filter's velocity lags a robot
    /// that stops or starts dead, a straight line between two measured
    /// points does not.
    pub fn carry_forward(
        &self,
        observation: &Observation,
        lead_s: f64,
        anchor: Option<(f64, FloorPoint, f64)>,
    ) -> Observation {
        if let Some((before_s, at, sigma_m)) = anchor.filter(|a| lead_s < 0.0 && a.0 > 0.0) {
            // Weight of the observation at the filter's time.
            let w = before_s / (before_s - lead_s);
            let centre = FloorPoint(at.0 + (observation.centre.0 - at.0) * w);
            let sigma_m = (w * observation.sigma_m).hypot((1.0 - w) * sigma_m);
            let moved = self.carry_forward(observation, lead_s, None);
            return Observation { centre, sigma_m, ..moved };
        }
        let (vx, vy) = (self.state[3], self.state[4]);
        let speed_var = self.covariance[(3, 3)].max(self.covariance[(4, 4)]);
        let lead2 = lead_s * lead_s;
        let centre = FloorPoint::new(
            observation.centre.0.x + vx * lead_s,
            observation.centre.0.y + vy * lead_s,
        );
        let sigma_m = (observation.sigma_m.powi(2) + speed_var * lead2).sqrt();
        // The heading keeps its error: the turn rate's is the filter's
        // own, which the update takes in through the lead.
        let heading = observation.heading.map(|(heading_rad, sigma_rad)| {
            (self.heading_moved_on(heading_rad, lead_s), sigma_rad)
        });
        Observation { centre, sigma_m, heading, heading_lead_s: lead_s, ..observation.clone() }
    }

    /// A loose blob seen `lead_s` before the filter's time, moved to it by
    /// the estimated velocity; its error grows by the velocity's.
    pub fn carry_blob_forward(&self, blob: &LooseBlob, lead_s: f64) -> LooseBlob {
        if lead_s == 0.0 {
            return *blob;
        }
        let speed_var = self.covariance[(3, 3)].max(self.covariance[(4, 4)]);
        let centre = FloorPoint::new(
            blob.centre.0.x + self.state[3] * lead_s,
            blob.centre.0.y + self.state[4] * lead_s,
        );
        let sigma_m = (blob.sigma_m.powi(2) + speed_var * lead_s * lead_s).sqrt();
        LooseBlob { centre, sigma_m, ..*blob }
    }

    /// Standard deviation of the position along its least certain
    /// direction (the major semi-axis of the 1-sigma ellipse), metres.
    pub fn position_sigma_m(&self) -> f64 {
        let (a, b, c) = (self.covariance[(0, 0)], self.covariance[(0, 1)], self.covariance[(1, 1)]);
        let major = 0.5 * (a + c) + (0.25 * (a - c) * (a - c) + b * b).sqrt();
        major.max(0.0).sqrt()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn wrap_angle_lands_in_the_half_open_interval() {
        assert_eq!(wrap_angle(PI), PI);
        assert_eq!(wrap_angle(-PI), PI);
        assert!((wrap_angle(3.0 * PI / 2.0) + PI / 2.0).abs() < 1e-12);
        assert!((wrap_angle(-7.0) - (-7.0 + 2.0 * PI)).abs() < 1e-12);
        assert_eq!(wrap_angle(0.25), 0.25);
    }

    #[test]
    fn a_heading_at_pi_measured_on_both_sides_stays_at_pi() {
        let mut filter = PoseFilter::new(FloorPoint::new(0.0, 0.0), 0.002, Some((PI, 0.05)));
        for k in 0..100 {
            filter.predict(1.0 / 30.0, 1.0, 3.0, CoastDecay::NONE);
            let measured = if k % 2 == 0 { PI - 0.02 } else { -PI + 0.02 };
            filter.update_heading(measured, 0.05);
            assert!(
                wrap_angle(filter.heading_rad() - PI).abs() < 0.03,
                "{k}: {}",
                filter.heading_rad()
            );
        }
    }

    #[test]
    fn a_late_observation_is_interpolated_from_the_last_measured_estimate() {
        // The filter believes 1.5 m/s east; the robot stopped dead at
        // x = 1.0 just after the last set (its estimate there: 1.0). An
        // observation 1/30 s after this set's time (1/15 s on) says 1.0.
        let mut filter = PoseFilter::new(FloorPoint::new(1.0, 0.0), 0.002, Some((0.0, 0.01)));
        filter.state[3] = 1.5;
        filter.predict(1.0 / 15.0, 0.5, 3.0, CoastDecay::NONE);
        let seen = Observation {
            robot: 0,
            camera: 0,
            centre: FloorPoint::new(1.0, 0.0),
            sigma_m: 0.002,
            heading: Some((0.0, 0.01)),
            from_marker: true,
            heading_lead_s: 0.0,
        };
        let lead_s = -1.0 / 30.0;
        // By the filter's velocity: 5 cm back, where the robot never was.
        let by_velocity = filter.carry_forward(&seen, lead_s, None);
        assert!((by_velocity.centre.0.x - 0.95).abs() < 1e-9, "{by_velocity:?}");
        // Between the two measured points: where it is.
        let anchor = Some((1.0 / 15.0, FloorPoint::new(1.0, 0.0), 0.002));
        let between = filter.carry_forward(&seen, lead_s, anchor);
        assert!((between.centre.0.x - 1.0).abs() < 1e-9, "{between:?}");
        assert!(between.sigma_m < 0.002 && between.sigma_m > 0.001, "{between:?}");
        // At steady speed both agree: x = 1.0 + 1.5 t.
        let moving = Observation { centre: FloorPoint::new(1.15, 0.0), ..seen };
        let between = filter.carry_forward(&moving, lead_s, anchor);
        let by_velocity = filter.carry_forward(&moving, lead_s, None);
        assert!((between.centre.0.x - 1.1).abs() < 1e-9, "{between:?}");
        assert!((by_velocity.centre.0.x - 1.1).abs() < 1e-9, "{by_velocity:?}");
    }

    #[test]
    fn a_late_heading_that_sees_a_turn_start_corrects_the_turn_rate() {
        // A robot at rest starts turning at 2 rad/s at t = 0.5 s; each
        // frame's heading is taken half a period before the filter's
        // time and moved on by the filter's turn rate, as the tracker does.
        let (dt, lead) = (1.0 / 15.0, 1.0 / 30.0);
        let truth = |t: f64| 2.0 * (t - 0.5).max(0.0);
        let turn = TurnChange { sigma_radps2: 10.0, gate_sigmas: 2.5, gate_rad: 0.05, dt_s: dt };
        let worst_after_start = |lead_in_update: f64| {
            let mut filter = PoseFilter::new(FloorPoint::new(0.0, 0.0), 0.002, Some((0.0, 0.01)));
            let mut worst = 0.0f64;
            for k in 1..=30 {
                let t = k as f64 * dt;
                filter.predict(dt, 0.5, 0.1, CoastDecay::NONE);
                let measured = filter.heading_moved_on(truth(t - lead), lead);
                filter.update_heading_or_turn(measured, 0.01, lead_in_update, turn);
                if t > 0.5 + 3.0 * dt {
                    worst = worst.max(wrap_angle(filter.heading_rad() - truth(t)).abs());
                }
            }
            worst
        };
        let (told, untold) = (worst_after_start(lead), worst_after_start(0.0));
        // As a measurement of heading - lead * rate it corrects the rate;
        // taken for the filter's time it leaves a lag of rate * lead.
        assert!(told < 0.5 * untold, "{told} against {untold}");
        assert!(worst_after_start(-lead) > untold, "the lead's sign matters");
    }

    #[test]
    fn a_weak_heading_off_by_more_than_the_gate_does_not_start_a_turn() {
        // A robot driving straight, measured to 1 degree; then one heading
        // of two cut tags (sigma 20 degrees) 4 degrees off: more than the
        // 0.05 rad gate, well within its own sigma.
        let dt = 1.0 / 15.0;
        let turn = TurnChange { sigma_radps2: 10.0, gate_sigmas: 2.5, gate_rad: 0.05, dt_s: dt };
        let mut filter = PoseFilter::new(FloorPoint::new(0.0, 0.0), 0.002, Some((0.0, 0.02)));
        for _ in 0..30 {
            filter.predict(dt, 0.5, 0.03, CoastDecay::NONE);
            filter.update_heading_or_turn(0.0, 1f64.to_radians(), 0.0, turn);
        }
        filter.predict(dt, 0.5, 0.03, CoastDecay::NONE);
        filter.update_heading_or_turn(-4f64.to_radians(), 20f64.to_radians(), 0.0, turn);
        // Before its sigma bounded the gate it opened the turn rate to
        // -0.12 rad/s, which a coasting track then kept turning by.
        let rate = filter.state[HEADING + 3];
        assert!(rate.abs() < 0.01, "turn rate {rate} rad/s");
        assert!(filter.heading_rad().abs() < 0.2f64.to_radians(), "{}", filter.heading_rad());
        // A sharp heading as far off still shows a turn starting.
        let mut sharp = filter.clone();
        sharp.predict(dt, 0.5, 0.03, CoastDecay::NONE);
        sharp.update_heading_or_turn(-4f64.to_radians(), 1f64.to_radians(), 0.0, turn);
        assert!(sharp.state[HEADING + 3] < -0.2, "{}", sharp.state[HEADING + 3]);
    }

    #[test]
    fn learns_a_constant_velocity_and_turn_through_pi() {
        let mut filter = PoseFilter::new(FloorPoint::new(0.0, 0.0), 0.002, Some((3.0, 0.01)));
        let dt = 1.0 / 30.0;
        for k in 1..=90 {
            let t = k as f64 * dt;
            filter.predict(dt, 1.0, 3.0, CoastDecay::NONE);
            filter.update_position(FloorPoint::new(0.5 * t, -0.2 * t), 0.002);
            // A noisy heading (the gain stays well below 1, so an unwrapped
            // innovation of -2 pi would show).
            filter.update_heading(wrap_angle(3.0 + 0.4 * t), 0.05);
            let heading = filter.heading_rad();
            assert!(heading > -PI && heading <= PI);
            // The heading passes pi at t = 0.35 s; it must stay near the truth.
            assert!(wrap_angle(heading - (3.0 + 0.4 * t)).abs() < 0.03, "t = {t}: {heading}");
        }
        // After 3 s, one more second of coasting follows the learnt velocity.
        let learnt = filter.clone();
        filter.predict(1.0, 1.0, 3.0, CoastDecay::NONE);
        let p = filter.position();
        assert!((p.0.x - 2.0).abs() < 0.01 && (p.0.y + 0.8).abs() < 0.01, "{p:?}");
        assert!(filter.position_sigma_m() > 0.002);

        // Coasting, speed and turn die down: the same second covers
        // tau (1 - 1/e) of it at tau = 1 s, and a long coast stops at
        // speed times tau (0.5 m/s east: 0.5 m farther at most).
        let mut coasting = learnt.clone();
        let decay = CoastDecay { speed_s: 1.0, turn_s: 0.5 };
        coasting.predict(1.0, 1.0, 3.0, decay);
        let advanced = coasting.position().0.x - 1.5;
        assert!((advanced - 0.5 * (1.0 - (-1.0f64).exp())).abs() < 0.005, "{advanced}");
        for _ in 0..100 {
            coasting.predict(1.0 / 3.0, 1.0, 3.0, decay);
        }
        let p = coasting.position();
        assert!((p.0.x - 2.0).abs() < 0.01 && (p.0.y + 0.8).abs() < 0.01, "{p:?}");
        // The heading stopped turning: 0.4 rad/s for 0.5 s at most.
        let turned = wrap_angle(coasting.heading_rad() - learnt.heading_rad());
        assert!((turned - 0.2).abs() < 0.01, "{turned}");
    }
}
