//! Fusion: the observations of one robot by several cameras in one frame
//! set become one measurement.
//!
//! Each observation carries its expected error (observe.rs: worse towards
//! image edges and farther from the camera); the fused position is the
//! inverse-variance weighted mean and the fused heading the weighted
//! circular mean. Observations farther than a gate from the seed (the one
//! nearest the track's prediction, or the most precise one for a new
//! track) are left out, so one bad decode cannot drag a good one.

use nadir_stitching::FloorPoint;
use nalgebra::Vector2;

/// One camera's measurement of one robot.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Observation {
    /// Fleet index of the robot.
    pub robot: usize,
    /// Rig index of the camera.
    pub camera: usize,
    /// Position on the floor, metres.
    pub centre: FloorPoint,
    /// Expected error of `centre`, metres.
    pub sigma_m: f64,
    /// Heading and its expected error, radians, where the marker has one.
    pub heading: Option<(f64, f64)>,
    /// Whether it came from the robot's own marker (not a carried camera).
    pub from_marker: bool,
    /// How long before the filter's time the heading was measured,
    /// seconds: it was moved on by the track's turn rate over that time,
    /// so it also measures that rate (`PoseFilter::update_heading_or_turn`).
    pub heading_lead_s: f64,
}

/// The fused measurement of one robot.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Fused {
    pub centre: FloorPoint,
    pub sigma_m: f64,
    pub heading: Option<(f64, f64)>,
    /// The headings' lead, weighted as they are (`Observation::heading_lead_s`).
    pub heading_lead_s: f64,
    /// Rig indices of the cameras that contributed, ascending.
    pub cameras: Vec<usize>,
    pub from_marker: bool,
}

/// Fuses observations of one robot (at least one). `anchor`: the track's
/// predicted position, if there is a track.
pub(crate) fn fuse(
    observations: &[&Observation],
    anchor: Option<FloorPoint>,
    gate_m: f64,
) -> Option<Fused> {
    let seed = match anchor {
        Some(anchor) => observations
            .iter()
            .min_by(|a, b| a.centre.distance_m(anchor).total_cmp(&b.centre.distance_m(anchor))),
        None => observations.iter().min_by(|a, b| a.sigma_m.total_cmp(&b.sigma_m)),
    }?;
    let kept: Vec<&&Observation> =
        observations.iter().filter(|o| o.centre.distance_m(seed.centre) <= gate_m).collect();
    let mut weight_sum = 0.0;
    let mut position = Vector2::zeros();
    let (mut heading_weight, mut heading_vector) = (0.0, Vector2::zeros());
    let mut weighted_lead_s = 0.0;
    let mut cameras: Vec<usize> = Vec::new();
    for o in &kept {
        let w = 1.0 / (o.sigma_m * o.sigma_m);
        weight_sum += w;
        position += o.centre.0.coords * w;
        if let Some((heading_rad, sigma_rad)) = o.heading {
            let w = 1.0 / (sigma_rad * sigma_rad);
            heading_weight += w;
            heading_vector += Vector2::new(heading_rad.cos(), heading_rad.sin()) * w;
            weighted_lead_s += o.heading_lead_s * w;
        }
        cameras.push(o.camera);
    }
    cameras.sort_unstable();
    cameras.dedup();
    let heading = (heading_weight > 0.0 && heading_vector.norm() > 0.0)
        .then(|| (heading_vector.y.atan2(heading_vector.x), 1.0 / heading_weight.sqrt()));
    Some(Fused {
        centre: FloorPoint((position / weight_sum).into()),
        sigma_m: 1.0 / weight_sum.sqrt(),
        heading,
        heading_lead_s: if heading_weight > 0.0 { weighted_lead_s / heading_weight } else { 0.0 },
        cameras,
        from_marker: kept.iter().any(|o| o.from_marker),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn observation(camera: usize, x: f64, sigma_m: f64, heading_rad: f64) -> Observation {
        Observation {
            robot: 0,
            camera,
            centre: FloorPoint::new(x, 0.0),
            sigma_m,
            heading: Some((heading_rad, sigma_m * 10.0)),
            from_marker: true,
            heading_lead_s: 0.0,
        }
    }

    #[test]
    fn weighs_by_precision_and_wraps_headings() {
        let a = observation(2, 1.00, 0.001, 3.1);
        let b = observation(0, 1.03, 0.002, -3.1);
        let fused = fuse(&[&a, &b], None, 0.25).unwrap();
        // Weights 4:1.
        assert!((fused.centre.0.x - 1.006).abs() < 1e-12, "{:?}", fused.centre);
        assert!((fused.sigma_m - (1.0f64 / (1e6 + 2.5e5)).sqrt()).abs() < 1e-12);
        let (heading, _) = fused.heading.unwrap();
        assert!(heading.abs() > 3.1, "the mean of 3.1 and -3.1 is near pi, not 0: {heading}");
        assert_eq!(fused.cameras, vec![0, 2]);
    }

    #[test]
    fn leaves_out_an_observation_far_from_the_track() {
        let good = observation(0, 1.0, 0.005, 0.0);
        let stray = observation(1, 3.0, 0.001, 0.0);
        let fused = fuse(&[&good, &stray], Some(FloorPoint::new(1.02, 0.0)), 0.25).unwrap();
        assert_eq!(fused.centre.0.x, 1.0);
        assert_eq!(fused.cameras, vec![0]);
    }
}
