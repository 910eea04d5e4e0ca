//! Robot motion: a [`Trajectory`] built from a scene's [`PathSpec`] gives
//! the pose at any time, forever (paths repeat), never NaN.
//!
//! Waypoint polylines are driven at constant speed with their corners
//! rounded by circular arcs, so position and heading are continuous; a
//! reversal (a ping-pong end, or a corner sharper than 179 degrees) is a
//! turn on the spot at the path's turn rate.
//!
//! A park path is driven once: in along a line, parked (turning in place,
//! then holding), turned on the spot to face the way out, out along a
//! line, then parked for good; before t = 0 it is already driving in along
//! the line's extension. Position and heading are continuous throughout.

use std::f64::consts::PI;

use nadir_tracking::wrap_angle;
use nalgebra::{Point2, Vector2};

use crate::sim::scene::{Direction, PathSpec, WaypointMode};

/// A robot's reference point on the floor and its heading.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    /// World x, y, metres.
    pub position_m: Point2<f64>,
    /// Counter-clockwise from world +x, radians, in (-pi, pi].
    pub heading_rad: f64,
}

/// One piece of a waypoint path, driven in `duration_s`.
#[derive(Debug, Clone, PartialEq)]
enum Piece {
    Line { from: Point2<f64>, to: Point2<f64>, heading_rad: f64 },
    Arc { centre: Point2<f64>, radius_m: f64, start_angle_rad: f64, sweep_rad: f64 },
    Turn { at: Point2<f64>, from_heading_rad: f64, sweep_rad: f64 },
}

/// The pose of one robot as a function of time.
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory(Kind);

#[derive(Debug, Clone, PartialEq)]
enum Kind {
    Still(Pose),
    /// Constant speed on a circle; `rate` signed, + is counter-clockwise.
    Circle {
        centre_m: Point2<f64>,
        radius_m: f64,
        rate_rad_s: f64,
        start_rad: f64,
    },
    /// A repeating sequence of pieces with their durations.
    Pieces {
        pieces: Vec<(Piece, f64)>,
        period_s: f64,
        offset_s: f64,
    },
    /// Pieces driven once from t = 0, the last one's end held after them;
    /// before t = 0 the first line, extended back, at `speed_mps`.
    Once {
        pieces: Vec<(Piece, f64)>,
        speed_mps: f64,
    },
}

impl Trajectory {
    /// Builds the trajectory of a validated path.
    pub fn new(path: &PathSpec) -> Self {
        match *path {
            PathSpec::Still { at_m, heading_deg } => Trajectory(Kind::Still(Pose {
                position_m: Point2::new(at_m[0], at_m[1]),
                heading_rad: wrap_angle(heading_deg.to_radians()),
            })),
            PathSpec::Circle { centre_m, radius_m, speed_mps, direction, start_deg } => {
                let sign = if direction == Direction::Ccw { 1.0 } else { -1.0 };
                Trajectory(Kind::Circle {
                    centre_m: Point2::new(centre_m[0], centre_m[1]),
                    radius_m,
                    rate_rad_s: sign * speed_mps / radius_m,
                    start_rad: start_deg.to_radians(),
                })
            }
            PathSpec::Waypoints {
                ref points_m,
                speed_mps,
                mode,
                turn_radius_m,
                turn_rate_dps,
                start_m,
            } => waypoints(
                points_m,
                speed_mps,
                mode,
                turn_radius_m,
                turn_rate_dps.to_radians(),
                start_m,
            ),
            PathSpec::Park { .. } => park(path),
        }
    }

    /// The pose at time `t_s` (any finite time, negative included).
    pub fn pose_at(&self, t_s: f64) -> Pose {
        match &self.0 {
            Kind::Still(pose) => *pose,
            Kind::Circle { centre_m, radius_m, rate_rad_s, start_rad } => {
                let angle = start_rad + rate_rad_s * t_s;
                let along = if *rate_rad_s >= 0.0 { PI / 2.0 } else { -PI / 2.0 };
                Pose {
                    position_m: centre_m + Vector2::new(angle.cos(), angle.sin()) * *radius_m,
                    heading_rad: wrap_angle(angle + along),
                }
            }
            Kind::Pieces { pieces, period_s, offset_s } => {
                pose_along(pieces, (t_s + offset_s).rem_euclid(*period_s))
            }
            Kind::Once { pieces, speed_mps } => {
                let mut tau = t_s;
                if tau < 0.0 {
                    // Already driving in: the first line, extended back.
                    if let Some((Piece::Line { from, to, heading_rad }, _)) = pieces.first() {
                        let along = (to - from).normalize() * (speed_mps * tau);
                        return Pose { position_m: from + along, heading_rad: *heading_rad };
                    }
                    tau = 0.0;
                }
                pose_along(pieces, tau)
            }
        }
    }

    /// Whether the robot never moves.
    pub fn is_still(&self) -> bool {
        match &self.0 {
            Kind::Still(_) => true,
            Kind::Circle { rate_rad_s, .. } => *rate_rad_s == 0.0,
            Kind::Pieces { .. } | Kind::Once { .. } => false,
        }
    }

    /// Duration of one cycle of a repeating path, seconds; `None` for a
    /// robot standing still or on a circle.
    pub fn period_s(&self) -> Option<f64> {
        match &self.0 {
            Kind::Pieces { period_s, .. } => Some(*period_s),
            Kind::Still(_) | Kind::Circle { .. } | Kind::Once { .. } => None,
        }
    }
}

impl Piece {
    /// Pose at fraction `f` (0..=1) of the piece.
    fn pose_at(&self, f: f64) -> Pose {
        match *self {
            Piece::Line { from, to, heading_rad } => {
                Pose { position_m: from + (to - from) * f, heading_rad }
            }
            Piece::Arc { centre, radius_m, start_angle_rad, sweep_rad } => {
                let angle = start_angle_rad + sweep_rad * f;
                let along = if sweep_rad >= 0.0 { PI / 2.0 } else { -PI / 2.0 };
                Pose {
                    position_m: centre + Vector2::new(angle.cos(), angle.sin()) * radius_m,
                    heading_rad: wrap_angle(angle + along),
                }
            }
            Piece::Turn { at, from_heading_rad, sweep_rad } => {
                Pose { position_m: at, heading_rad: wrap_angle(from_heading_rad + sweep_rad * f) }
            }
        }
    }
}

fn waypoints(
    points_m: &[[f64; 2]],
    speed_mps: f64,
    mode: WaypointMode,
    turn_radius_m: f64,
    turn_rate_rad_s: f64,
    start_m: f64,
) -> Trajectory {
    let mut vertices: Vec<Point2<f64>> = Vec::new();
    for p in points_m {
        let p = Point2::new(p[0], p[1]);
        if vertices.last().is_none_or(|last| (p - last).norm() > 1e-6) {
            vertices.push(p);
        }
    }
    if mode == WaypointMode::Loop
        && vertices.len() > 2
        && (vertices[0] - vertices[vertices.len() - 1]).norm() <= 1e-6
    {
        vertices.pop();
    }
    if mode == WaypointMode::Pingpong {
        // Out and back as one closed sequence: the two ends become reversals.
        let back: Vec<_> = vertices[1..vertices.len() - 1].iter().rev().copied().collect();
        vertices.extend(back);
    }
    let first_heading = {
        let d = vertices[1] - vertices[0];
        d.y.atan2(d.x)
    };
    if speed_mps <= 0.0 {
        return Trajectory(Kind::Still(Pose {
            position_m: vertices[0],
            heading_rad: wrap_angle(first_heading),
        }));
    }
    let n = vertices.len();
    // Per vertex: the corner's tangent length (how much it cuts off each
    // adjacent segment) and the corner piece itself.
    let mut cut = vec![0.0; n];
    let mut corners: Vec<Option<Piece>> = vec![None; n];
    for i in 0..n {
        let prev = vertices[(i + n - 1) % n];
        let here = vertices[i];
        let next = vertices[(i + 1) % n];
        let (d_in, d_out) = ((here - prev).normalize(), (next - here).normalize());
        let turn = d_in.perp(&d_out).atan2(d_in.dot(&d_out));
        let heading_in = d_in.y.atan2(d_in.x);
        if turn.abs() < 1e-9 {
            continue;
        }
        if turn.abs() > 179f64.to_radians() || turn_radius_m <= 0.0 {
            // Reversal or sharp corner: stop and turn on the spot.
            let sweep = if turn.abs() > 179f64.to_radians() { PI } else { turn };
            corners[i] =
                Some(Piece::Turn { at: here, from_heading_rad: heading_in, sweep_rad: sweep });
            continue;
        }
        let half_tan = (turn.abs() / 2.0).tan();
        let limit = 0.5 * (here - prev).norm().min((next - here).norm());
        let tangent = (turn_radius_m * half_tan).min(limit);
        let radius = tangent / half_tan;
        let start = here - d_in * tangent;
        // The centre lies on the inside of the turn.
        let normal =
            if turn > 0.0 { Vector2::new(-d_in.y, d_in.x) } else { Vector2::new(d_in.y, -d_in.x) };
        let centre = start + normal * radius;
        let start_angle = (start - centre).y.atan2((start - centre).x);
        cut[i] = tangent;
        corners[i] = Some(Piece::Arc {
            centre,
            radius_m: radius,
            start_angle_rad: start_angle,
            sweep_rad: turn,
        });
    }
    let mut pieces = Vec::new();
    for i in 0..n {
        let (a, b) = (vertices[i], vertices[(i + 1) % n]);
        let d = (b - a).normalize();
        let (from, to) = (a + d * cut[i], b - d * cut[(i + 1) % n]);
        let length = (to - from).norm();
        pieces.push((
            Piece::Line { from, to, heading_rad: wrap_angle(d.y.atan2(d.x)) },
            length / speed_mps,
        ));
        if let Some(corner) = corners[(i + 1) % n].clone() {
            let duration = match corner {
                Piece::Arc { radius_m, sweep_rad, .. } => radius_m * sweep_rad.abs() / speed_mps,
                Piece::Turn { sweep_rad, .. } => sweep_rad.abs() / turn_rate_rad_s,
                Piece::Line { .. } => 0.0,
            };
            pieces.push((corner, duration));
        }
    }
    let period_s: f64 = pieces.iter().map(|(_, d)| d).sum();
    Trajectory(Kind::Pieces {
        pieces,
        period_s,
        offset_s: (start_m / speed_mps).rem_euclid(period_s),
    })
}

/// The pose `tau` seconds into timed `pieces`; past their end (rounding
/// can leave tau a hair beyond), the end of the last one.
fn pose_along(pieces: &[(Piece, f64)], mut tau: f64) -> Pose {
    for (piece, duration) in pieces {
        if tau <= *duration {
            return piece.pose_at(if *duration > 0.0 { tau / duration } else { 0.0 });
        }
        tau -= duration;
    }
    pieces.last().map_or(Pose { position_m: Point2::origin(), heading_rad: 0.0 }, |(last, _)| {
        last.pose_at(1.0)
    })
}

/// The pieces of a validated park path.
fn park(path: &PathSpec) -> Trajectory {
    let PathSpec::Park {
        from_m,
        at_m,
        to_m,
        speed_mps,
        heading_deg,
        dwell_s,
        turn_rate_dps,
        turn_deg,
        align_rate_dps,
    } = *path
    else {
        return Trajectory(Kind::Still(Pose { position_m: Point2::origin(), heading_rad: 0.0 }));
    };
    let at = Point2::new(at_m[0], at_m[1]);
    let heading_of = |d: Vector2<f64>| wrap_angle(d.y.atan2(d.x));
    let mut pieces = Vec::new();
    let mut heading = wrap_angle(heading_deg.unwrap_or(0.0).to_radians());
    if let Some(from_m) = from_m {
        let from = Point2::new(from_m[0], from_m[1]);
        heading = heading_of(at - from);
        pieces.push((
            Piece::Line { from, to: at, heading_rad: heading },
            (at - from).norm() / speed_mps,
        ));
    }
    // Parked: turning at the rate until the angle (or the dwell) is used
    // up, then holding for what is left of the dwell.
    let rate = turn_rate_dps.to_radians();
    let turning_s = match turn_deg {
        Some(angle) if rate != 0.0 => (angle.to_radians() / rate.abs()).min(dwell_s),
        Some(_) => 0.0,
        None => dwell_s,
    };
    let sweep = rate * turning_s;
    pieces.push((Piece::Turn { at, from_heading_rad: heading, sweep_rad: sweep }, turning_s));
    heading = wrap_angle(heading + sweep);
    pieces
        .push((Piece::Turn { at, from_heading_rad: heading, sweep_rad: 0.0 }, dwell_s - turning_s));
    if let Some(to_m) = to_m {
        let to = Point2::new(to_m[0], to_m[1]);
        let out = heading_of(to - at);
        // The shorter way round to face the way out.
        let align = wrap_angle(out - heading);
        pieces.push((
            Piece::Turn { at, from_heading_rad: heading, sweep_rad: align },
            align.abs() / align_rate_dps.to_radians(),
        ));
        pieces.push((Piece::Line { from: at, to, heading_rad: out }, (to - at).norm() / speed_mps));
    }
    let moves = from_m.is_some() || to_m.is_some() || sweep != 0.0;
    if !moves {
        return Trajectory(Kind::Still(Pose { position_m: at, heading_rad: heading }));
    }
    Trajectory(Kind::Once { pieces, speed_mps })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square(mode: WaypointMode, turn_radius_m: f64) -> Trajectory {
        Trajectory::new(&PathSpec::Waypoints {
            points_m: vec![[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]],
            speed_mps: 1.0,
            mode,
            turn_radius_m,
            turn_rate_dps: 90.0,
            start_m: 0.0,
        })
    }

    #[test]
    fn wrap_angle_lands_in_the_half_open_interval() {
        for (angle, want) in
            [(PI, PI), (-PI, PI), (3.0 * PI, PI), (0.5, 0.5), (-0.5 - 2.0 * PI, -0.5)]
        {
            assert!((wrap_angle(angle) - want).abs() < 1e-12, "{angle}");
        }
    }

    #[test]
    fn loop_speed_is_constant_and_pose_is_continuous() {
        let trajectory = square(WaypointMode::Loop, 0.3);
        let dt = 0.001;
        let mut last = trajectory.pose_at(0.0);
        for k in 1..20_000 {
            let pose = trajectory.pose_at(k as f64 * dt);
            let speed = (pose.position_m - last.position_m).norm() / dt;
            assert!((speed - 1.0).abs() < 1e-3, "speed {speed} at {}", k as f64 * dt);
            let turn = wrap_angle(pose.heading_rad - last.heading_rad).abs();
            assert!(turn < 1.0 / 0.3 * dt * 1.01, "heading jumps by {turn} at step {k}");
            last = pose;
        }
        // Rounded corners: the path never reaches the square's corner.
        let corner = Point2::new(2.0, 0.0);
        let closest =
            (0..10_000).map(|k| (trajectory.pose_at(k as f64 * 0.001).position_m - corner).norm());
        assert!(closest.fold(f64::MAX, f64::min) > 0.1);
    }

    #[test]
    fn heading_follows_the_direction_of_travel() {
        let trajectory = square(WaypointMode::Loop, 0.3);
        // The loop starts after the rounded corner at the first vertex.
        let pose = trajectory.pose_at(0.7);
        assert!((pose.position_m - Point2::new(1.0, 0.0)).norm() < 1e-9, "{pose:?}");
        assert!(pose.heading_rad.abs() < 1e-9);
        let pose = trajectory.pose_at(1.4 + 0.3 * PI / 2.0 + 0.7);
        assert!((pose.position_m - Point2::new(2.0, 1.0)).norm() < 1e-9, "{pose:?}");
        assert!((pose.heading_rad - PI / 2.0).abs() < 1e-9);
    }

    #[test]
    fn pingpong_turns_on_the_spot_at_the_ends() {
        let trajectory = Trajectory::new(&PathSpec::Waypoints {
            points_m: vec![[0.0, 0.0], [3.0, 0.0]],
            speed_mps: 1.5,
            mode: WaypointMode::Pingpong,
            turn_radius_m: 0.3,
            turn_rate_dps: 180.0,
            start_m: 0.0,
        });
        // 2 s out, 1 s turning, 2 s back, 1 s turning.
        assert!((trajectory.period_s().unwrap() - 6.0).abs() < 1e-9);
        let at_end = trajectory.pose_at(2.5);
        assert!((at_end.position_m - Point2::new(3.0, 0.0)).norm() < 1e-9);
        assert!((at_end.heading_rad - PI / 2.0).abs() < 1e-9);
        let back = trajectory.pose_at(4.0);
        assert!((back.position_m - Point2::new(1.5, 0.0)).norm() < 1e-9);
        assert!((back.heading_rad - PI).abs() < 1e-9);
    }

    fn park_path(to_m: Option<[f64; 2]>, turn_deg: Option<f64>) -> PathSpec {
        PathSpec::Park {
            from_m: Some([0.0, 0.0]),
            at_m: [1.5, 0.0],
            to_m,
            speed_mps: 1.5,
            heading_deg: None,
            dwell_s: 5.0,
            turn_rate_dps: 40.0,
            turn_deg,
            align_rate_dps: 90.0,
        }
    }

    #[test]
    fn a_parked_robot_holds_its_place_while_it_turns_at_the_rate() {
        let trajectory = Trajectory::new(&park_path(Some([1.5, 2.0]), None));
        let at = Point2::new(1.5, 0.0);
        // In at 1.5 m/s: there after 1 s, heading +x.
        let arriving = trajectory.pose_at(0.5);
        assert!((arriving.position_m - Point2::new(0.75, 0.0)).norm() < 1e-12);
        assert_eq!(arriving.heading_rad, 0.0);
        for k in 0..=500 {
            let t = 1.0 + k as f64 * 0.01;
            let pose = trajectory.pose_at(t);
            assert!((pose.position_m - at).norm() < 1e-3, "moved at {t}: {pose:?}");
            let want = wrap_angle(40f64.to_radians() * (t - 1.0));
            assert!(wrap_angle(pose.heading_rad - want).abs() < 1e-9, "heading at {t}");
        }
        // 200 degrees turned, then 110 degrees back (the short way) to
        // face +y, the way out: 110 / 90 s on the spot, then 2 m at 1.5 m/s.
        let align_s = 110.0 / 90.0;
        let facing = trajectory.pose_at(6.0 + align_s);
        assert!((facing.position_m - at).norm() < 1e-12);
        assert!((facing.heading_rad - PI / 2.0).abs() < 1e-9, "{facing:?}");
        let gone = trajectory.pose_at(6.0 + align_s + 2.0 / 1.5 + 3.0);
        assert!((gone.position_m - Point2::new(1.5, 2.0)).norm() < 1e-12, "stays at the end");
        // Before t = 0 it is already driving in.
        let before = trajectory.pose_at(-0.1);
        assert!((before.position_m - Point2::new(-0.15, 0.0)).norm() < 1e-12);
    }

    #[test]
    fn a_park_path_is_continuous_at_every_joint() {
        for path in [
            park_path(Some([1.5, 2.0]), None),
            park_path(None, Some(90.0)),
            park_path(Some([0.0, 0.0]), Some(0.0)),
        ] {
            let trajectory = Trajectory::new(&path);
            let dt = 0.001;
            let mut last = trajectory.pose_at(-0.5);
            for k in 1..12_000 {
                let t = -0.5 + k as f64 * dt;
                let pose = trajectory.pose_at(t);
                let step = (pose.position_m - last.position_m).norm();
                assert!(step <= 1.5 * dt * 1.001, "position jumps {step} m at {t} ({path:?})");
                let turn = wrap_angle(pose.heading_rad - last.heading_rad).abs();
                assert!(turn <= 90f64.to_radians() * dt * 1.001, "heading jumps {turn} at {t}");
                last = pose;
            }
        }
    }

    #[test]
    fn a_park_turns_through_turn_deg_then_holds_and_parks_for_good_without_to_m() {
        let trajectory = Trajectory::new(&park_path(None, Some(90.0)));
        // 90 degrees at 40 deg/s: 2.25 s of turning, then still.
        for t in [3.25, 4.0, 6.0, 60.0] {
            let pose = trajectory.pose_at(t);
            assert!((pose.position_m - Point2::new(1.5, 0.0)).norm() < 1e-12);
            assert!((pose.heading_rad - PI / 2.0).abs() < 1e-9, "{t}: {pose:?}");
        }
        let still = Trajectory::new(&PathSpec::Park {
            from_m: None,
            at_m: [2.0, 1.0],
            to_m: None,
            speed_mps: 1.0,
            heading_deg: Some(30.0),
            dwell_s: 5.0,
            turn_rate_dps: 0.0,
            turn_deg: None,
            align_rate_dps: 120.0,
        });
        assert!(still.is_still());
        assert!((still.pose_at(3.0).heading_rad - 30f64.to_radians()).abs() < 1e-12);
    }

    #[test]
    fn circle_moves_at_its_speed_with_the_tangent_heading() {
        let trajectory = Trajectory::new(&PathSpec::Circle {
            centre_m: [1.0, 1.0],
            radius_m: 0.5,
            speed_mps: 0.5,
            direction: Direction::Cw,
            start_deg: 90.0,
        });
        let pose = trajectory.pose_at(0.0);
        assert!((pose.position_m - Point2::new(1.0, 1.5)).norm() < 1e-12);
        assert!(pose.heading_rad.abs() < 1e-12, "clockwise from the top heads along +x");
        let quarter = trajectory.pose_at(PI / 2.0);
        assert!((quarter.position_m - Point2::new(1.5, 1.0)).norm() < 1e-9);
    }

    #[test]
    fn poses_are_finite_for_degenerate_but_valid_paths() {
        let paths = [
            PathSpec::Waypoints {
                points_m: vec![[0.0, 0.0], [0.0, 0.0], [1.0, 0.0], [1.0, 0.0]],
                speed_mps: 1.0,
                mode: WaypointMode::Loop,
                turn_radius_m: 5.0,
                turn_rate_dps: 90.0,
                start_m: -3.0,
            },
            PathSpec::Waypoints {
                points_m: vec![[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]],
                speed_mps: 0.0,
                mode: WaypointMode::Pingpong,
                turn_radius_m: 0.0,
                turn_rate_dps: 90.0,
                start_m: 0.0,
            },
        ];
        for path in paths {
            let trajectory = Trajectory::new(&path);
            for k in -100..1000 {
                let pose = trajectory.pose_at(k as f64 * 0.037);
                assert!(
                    pose.position_m.x.is_finite()
                        && pose.position_m.y.is_finite()
                        && pose.heading_rad.is_finite()
                );
            }
        }
    }
}
