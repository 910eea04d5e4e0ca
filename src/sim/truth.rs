//! Ground truth: `truth.csv`, one row per robot per frame, in the layout
//! of `tests/data/example/truth.csv`:
//!
//! `frame,t,id,code,x,y,heading,visible_cams`
//!
//! - Rows follow the reference camera (the highest frame rate, ties the
//!   first: [`Scene::reference_camera`](crate::sim::Scene::reference_camera)),
//!   as the runner's frame sets follow the fastest camera: `frame` is its
//!   frame index, `t` its capture time in scene time (k / fps when no
//!   camera has a clock of its own), 6 decimals.
//! - `x`, `y`: the marker centre (strip midpoint; the robot's reference
//!   point) at `t` projected to the floor, metres, 5 decimals;
//!   `heading`: from the last tag to the first, in (-pi, pi], 5 decimals,
//!   empty for rings (no heading); a printed tag's from its centre to the
//!   middle of its top edge.
//! - `code`: the colour letters, or a printed tag's code as pose lines
//!   write it (`36h11:7`, `DICT_4X4_50:7`, the QR text).
//! - `visible_cams`: the cameras whose image fully contains every tag
//!   corner (rings: the outer circle) through the true camera model, in
//!   that camera's frame nearest `t` (at its own capture time), counted
//!   only when that frame is within half the reference camera's period of
//!   `t` (a frame set's window; exactly half counts), joined by `;`,
//!   empty when none.

use std::fmt::Write as _;

use crate::sim::model::SimModel;
use crate::sim::scene::Scene;
use crate::stitching::rig::MarkerFamily;

/// The header line of `truth.csv`.
pub const TRUTH_HEADER: &str = "frame,t,id,code,x,y,heading,visible_cams";

/// One row of `truth.csv`.
#[derive(Debug, Clone, PartialEq)]
pub struct TruthRow {
    /// Frame index from 0.
    pub frame: u64,
    /// Scene time, seconds: the reference camera's capture of `frame`
    /// (frame / fps when no camera has a clock of its own).
    pub t_s: f64,
    /// Robot id.
    pub id: String,
    /// Marker code.
    pub code: String,
    /// Marker centre on the floor, world x, metres.
    pub x_m: f64,
    /// Marker centre on the floor, world y, metres.
    pub y_m: f64,
    /// Heading, radians in (-pi, pi]; `None` for rings.
    pub heading_rad: Option<f64>,
    /// Names of the cameras that see the whole marker.
    pub visible_cams: Vec<String>,
}

impl TruthRow {
    /// The CSV line (RFC 4180: a field with a comma or quote is quoted),
    /// without the newline.
    pub fn csv_line(&self) -> String {
        let heading = self.heading_rad.map(fixed5).unwrap_or_default();
        let fields = [
            self.frame.to_string(),
            format!("{:.6}", self.t_s),
            self.id.clone(),
            self.code.clone(),
            fixed5(self.x_m),
            fixed5(self.y_m),
            heading,
            self.visible_cams.join(";"),
        ];
        let mut line = Vec::new();
        {
            let mut writer = csv::WriterBuilder::new()
                .terminator(csv::Terminator::Any(b'\n'))
                .from_writer(&mut line);
            // Writing to a Vec cannot fail.
            let _ = writer.write_record(&fields);
            let _ = writer.flush();
        }
        line.pop();
        String::from_utf8(line).unwrap_or_default()
    }
}

/// Five decimals, without a "-0.00000".
fn fixed5(x: f64) -> String {
    let text = format!("{x:.5}");
    if text == "-0.00000" {
        "0.00000".into()
    } else {
        text
    }
}

/// Slack on "within half a period": a frame exactly half a period away
/// counts, whatever the rounding of its offset and PTS (a 90 kHz tick is 11 us).
const WINDOW_SLACK_S: f64 = 1e-5;

/// Capture time of camera `camera`'s frame nearest `t_s`, if it is within
/// `half_window_s` of it.
fn nearest_capture_s(scene: &Scene, camera: usize, t_s: f64, half_window_s: f64) -> Option<f64> {
    let frames = scene.camera_frame_count(camera);
    let fps = scene.camera_fps(camera) as f64;
    let k = ((t_s - scene.camera_time_offset_s(camera)) * fps).round();
    let k = k.clamp(0.0, frames.checked_sub(1)? as f64) as u64;
    let capture_s = scene.capture_time_s(camera, k);
    ((capture_s - t_s).abs() <= half_window_s + WINDOW_SLACK_S).then_some(capture_s)
}

/// The truth of every frame of the reference camera, frame by frame,
/// robots in scene order.
pub fn truth_rows(model: &SimModel) -> Vec<TruthRow> {
    let scene = &model.scene;
    let reference = scene.reference_camera();
    let frames = scene.camera_frame_count(reference);
    let half_window_s = 0.5 / scene.camera_fps(reference) as f64;
    let mut rows = Vec::with_capacity(frames as usize * model.robots.len());
    for frame in 0..frames {
        let t_s = scene.capture_time_s(reference, frame);
        let captures: Vec<Option<f64>> = (0..model.cameras.len())
            .map(|camera| nearest_capture_s(scene, camera, t_s, half_window_s))
            .collect();
        for robot in &model.robots {
            let pose = robot.trajectory.pose_at(t_s);
            let outline = robot.marker_outline(&pose);
            let visible_cams = model
                .cameras
                .iter()
                .zip(&captures)
                .filter(|(cam, capture)| {
                    let inside =
                        |points: &[_]| points.iter().all(|&p| cam.pixel_if_visible(p).is_some());
                    // Each camera sees the robot where it is at its own capture.
                    match **capture {
                        Some(capture_s) if capture_s == t_s => inside(&outline),
                        Some(capture_s) => {
                            inside(&robot.marker_outline(&robot.trajectory.pose_at(capture_s)))
                        }
                        None => false,
                    }
                })
                .map(|(cam, _)| cam.name.clone())
                .collect();
            rows.push(TruthRow {
                frame,
                t_s,
                id: robot.spec.id.clone(),
                code: truth_code(&robot.spec.marker),
                x_m: pose.position_m.x,
                y_m: pose.position_m.y,
                heading_rad: (robot.spec.marker.family != MarkerFamily::Rings)
                    .then_some(pose.heading_rad),
                visible_cams,
            });
        }
    }
    rows
}

/// The whole `truth.csv` text, header included.
pub fn truth_csv(rows: &[TruthRow]) -> String {
    let mut text = String::with_capacity(64 * (rows.len() + 1));
    text.push_str(TRUTH_HEADER);
    text.push('\n');
    for row in rows {
        // Writing to a String cannot fail.
        let _ = writeln!(text, "{}", row.csv_line());
    }
    text
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn without_camera_clocks_the_default_scene_keeps_its_truth() {
        // The rule before cameras had clocks: frame k at k / fps, every
        // camera judged at that instant.
        let scene = Scene::default_scene();
        let model = SimModel::new(&scene, 1, std::path::Path::new("<default>")).unwrap();
        let mut old = Vec::new();
        for frame in 0..scene.frame_count() {
            let t_s = model.frame_time_s(frame);
            for robot in &model.robots {
                let pose = robot.trajectory.pose_at(t_s);
                let outline = robot.marker_outline(&pose);
                let visible_cams = model
                    .cameras
                    .iter()
                    .filter(|cam| outline.iter().all(|&p| cam.pixel_if_visible(p).is_some()))
                    .map(|cam| cam.name.clone())
                    .collect();
                old.push(TruthRow {
                    frame,
                    t_s,
                    id: robot.spec.id.clone(),
                    code: truth_code(&robot.spec.marker),
                    x_m: pose.position_m.x,
                    y_m: pose.position_m.y,
                    heading_rad: (robot.spec.marker.family != MarkerFamily::Rings)
                        .then_some(pose.heading_rad),
                    visible_cams,
                });
            }
        }
        assert_eq!(truth_rows(&model), old);
    }

    #[test]
    fn csv_line_matches_the_example_layout() {
        let row = TruthRow {
            frame: 1,
            t_s: 1.0 / 15.0,
            id: "amr-01".into(),
            code: "RGM".into(),
            x_m: 1.421_864,
            y_m: 0.712_47,
            heading_rad: Some(-2.381_254),
            visible_cams: vec!["cam0".into()],
        };
        assert_eq!(row.csv_line(), "1,0.066667,amr-01,RGM,1.42186,0.71247,-2.38125,cam0");
        let row =
            TruthRow { visible_cams: vec![], heading_rad: None, x_m: -0.000001, ..row.clone() };
        assert_eq!(row.csv_line(), "1,0.066667,amr-01,RGM,0.00000,0.71247,,");
        let row = TruthRow { visible_cams: vec!["cam0".into(), "cam1".into()], ..row };
        assert!(row.csv_line().ends_with(",cam0;cam1"));
        let row = TruthRow { id: "amr,01".into(), code: "say \"RGB\"".into(), ..row };
        assert_eq!(
            row.csv_line(),
            r#"1,0.066667,"amr,01","say ""RGB""",0.00000,0.71247,,cam0;cam1"#
        );
    }
}

/// The truth's `code` of a marker: as pose lines write it.
fn truth_code(marker: &crate::sim::scene::MarkerSpec) -> String {
    match marker.tag_code() {
        Ok(Some(tag)) => tag.code_string(),
        _ => marker.code.clone(),
    }
}
