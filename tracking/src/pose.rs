//! The output line (markers.md, "Pose output").
//!
//! Serialised with serde, a [`PoseLine`] is exactly the JSON object of the
//! contract, fields in its order: `t`, `frame`, `track`, `id`, `code`,
//! `x`, `y`, `heading`, `cameras`, then `sigma` and `coasting`; `id`,
//! `code` and `heading` are `null` where absent. Numbers are rounded for
//! the line, not in the struct: `t` to the microsecond, `x`, `y` and
//! `sigma` to 0.1 mm, `heading` to 1e-4 rad and kept inside (-pi, pi].

use serde::{Serialize, Serializer};

/// One track's pose in one frame set.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PoseLine {
    /// Stream time of the frame set, seconds.
    #[serde(rename = "t", serialize_with = "micro")]
    pub t_s: f64,
    /// Index of the frame set, from 0.
    pub frame: u64,
    /// Track number, unique within the run.
    pub track: u64,
    /// The robot's id; `None` for a track without one.
    pub id: Option<String>,
    /// The robot's marker code, once its marker has been decoded by this
    /// track; `None` for a robot seen only by the camera it carries.
    pub code: Option<String>,
    /// Floor x of the marker centre (or the carried camera's reference point), metres.
    #[serde(rename = "x", serialize_with = "tenth_mm")]
    pub x_m: f64,
    /// Floor y, metres.
    #[serde(rename = "y", serialize_with = "tenth_mm")]
    pub y_m: f64,
    /// Heading, radians counter-clockwise from +x in (-pi, pi]; `None`
    /// where nothing has measured one (a rings robot seen from above).
    #[serde(rename = "heading", serialize_with = "heading")]
    pub heading_rad: Option<f64>,
    /// Names of the cameras that saw it in this frame set, in rig order;
    /// empty while the track coasts.
    pub cameras: Vec<String>,
    /// The line's 1-sigma position uncertainty, metres: the track filter's
    /// along its least certain direction, after this set's measurements,
    /// with the calibration's error on the floor added in quadrature
    /// (`TrackerConfig::calibration_sigma_m`).
    #[serde(rename = "sigma", serialize_with = "tenth_mm")]
    pub sigma_m: f64,
    /// True while no camera measures the track (then `cameras` is empty).
    pub coasting: bool,
}

fn round_to(value: f64, scale: f64) -> f64 {
    (value * scale).round() / scale
}

fn micro<S: Serializer>(value: &f64, serializer: S) -> Result<S::Ok, S::Error> {
    serializer.serialize_f64(round_to(*value, 1e6))
}

fn tenth_mm<S: Serializer>(value: &f64, serializer: S) -> Result<S::Ok, S::Error> {
    serializer.serialize_f64(round_to(*value, 1e4))
}

/// pi rounded down to the line's 1e-4 rad: the largest heading written.
const LARGEST_INSIDE_PI: f64 = 31415.0 / 1e4;

fn heading<S: Serializer>(value: &Option<f64>, serializer: S) -> Result<S::Ok, S::Error> {
    use std::f64::consts::PI;
    match value {
        None => serializer.serialize_none(),
        Some(h) => {
            let rounded = round_to(*h, 1e4);
            // Rounding must not push pi or -pi out of (-pi, pi]: both are
            // the direction of pi, written as the largest value inside.
            let inside = if rounded > PI || rounded <= -PI { LARGEST_INSIDE_PI } else { rounded };
            serializer.serialize_f64(inside)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn line() -> PoseLine {
        PoseLine {
            t_s: 371.0 / 30.0,
            frame: 371,
            track: 4,
            id: Some("amr-07".into()),
            code: Some("RGB".into()),
            x_m: 1.23400000001,
            y_m: 0.567149,
            heading_rad: Some(std::f64::consts::FRAC_PI_2),
            cameras: vec!["cam0".into(), "cam1".into()],
            sigma_m: 0.00312,
            coasting: false,
        }
    }

    #[test]
    fn serialises_to_the_markers_md_line() {
        assert_eq!(
            serde_json::to_string(&line()).unwrap(),
            r#"{"t":12.366667,"frame":371,"track":4,"id":"amr-07","code":"RGB","x":1.234,"y":0.5671,"heading":1.5708,"cameras":["cam0","cam1"],"sigma":0.0031,"coasting":false}"#
        );
    }

    #[test]
    fn absent_fields_are_null_and_coasting_has_no_cameras() {
        let coasting = PoseLine {
            id: None,
            code: None,
            heading_rad: None,
            cameras: vec![],
            sigma_m: 0.0421,
            coasting: true,
            ..line()
        };
        assert_eq!(
            serde_json::to_string(&coasting).unwrap(),
            r#"{"t":12.366667,"frame":371,"track":4,"id":null,"code":null,"x":1.234,"y":0.5671,"heading":null,"cameras":[],"sigma":0.0421,"coasting":true}"#
        );
    }

    #[test]
    fn rounding_keeps_the_heading_inside_minus_pi_to_pi() {
        use std::f64::consts::PI;
        for (heading, written) in
            [(PI, "3.1415"), (-PI + 1e-9, "3.1415"), (-3.14154, "-3.1415"), (0.0, "0.0")]
        {
            let json =
                serde_json::to_string(&PoseLine { heading_rad: Some(heading), ..line() }).unwrap();
            assert!(json.contains(&format!("\"heading\":{written},")), "{heading}: {json}");
        }
    }
}
