//! Issue 16's acceptance scenes: printed tags (AprilTag, ArUco, QR)
//! rendered with `nadir sim --calib-noise`, run with `nadir run` and scored
//! against their truth.

use std::path::{Path, PathBuf};

use nadir::score::Score;
use nadir::tracking::PoseLine;

use crate::util::{render_and_score, temp_dir};

fn scene_file(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/scenes").join(name)
}

/// `scene` with each `(from, to)` replaced, written to a temporary file.
fn variant(scene: &Path, name: &str, edits: &[(&str, &str)]) -> PathBuf {
    let mut text = std::fs::read_to_string(scene).unwrap();
    for (from, to) in edits {
        assert!(text.contains(from), "{} has no {from:?}", scene.display());
        text = text.replace(from, to);
    }
    let path = temp_dir(&format!("{name}-scene")).join("scene.toml");
    std::fs::write(&path, text).unwrap();
    path
}

/// Renders `scene`, lets `edit` change the rig, runs and scores it.
fn render_run(name: &str, scene: &Path, edit: impl FnOnce(&Path)) -> (Score, Vec<PoseLine>) {
    let (result, lines, _) = render_and_score(name, &[scene.to_str().unwrap()], edit);
    (result, lines)
}

/// The issue's bounds for printed tags crossing a seam.
fn assert_accepted(name: &str, result: &Score) {
    assert!(result.visible_robot_frames > 0, "{name}: {result}");
    assert!(result.recall() >= 0.99, "{name}: {result}");
    assert!(result.mean_error_m <= 0.006, "{name}: {result}");
    assert!(result.p95_heading_error_rad.to_degrees() <= 0.8, "{name}: {result}");
    assert_eq!((result.wrong_ids, result.id_switches), (0, 0), "{name}: {result}");
}

/// Every line of a robot of the scene carries its own code.
fn assert_codes(lines: &[PoseLine], expected: &[(&str, &str)]) {
    for line in lines {
        let id = line.id.as_deref().unwrap_or("");
        if let Some((_, code)) = expected.iter().find(|(robot, _)| *robot == id) {
            assert_eq!(line.code.as_deref(), Some(*code), "{line:?}");
        }
    }
    for (robot, _) in expected {
        assert!(lines.iter().any(|l| l.id.as_deref() == Some(robot)), "no line of {robot}");
    }
}

#[test]
fn a_apriltag_36h11_robots_crossing_a_seam() {
    let (result, lines) = render_run("tags-april", &scene_file("tags_seam.toml"), |_| ());
    assert_accepted("tags-april", &result);
    assert_codes(&lines, &[("amr-01", "36h11:0"), ("amr-06", "36h11:5")]);
}

#[test]
fn b_aruco_4x4_50_robots_crossing_a_seam() {
    let scene = variant(
        &scene_file("tags_seam.toml"),
        "tags-aruco",
        &[(
            r#"family = "apriltag", tag_family = "36h11""#,
            r#"family = "aruco", dictionary = "DICT_4X4_50""#,
        )],
    );
    let (result, lines) = render_run("tags-aruco", &scene, |_| ());
    assert_accepted("tags-aruco", &result);
    assert_codes(&lines, &[("amr-01", "DICT_4X4_50:0"), ("amr-06", "DICT_4X4_50:5")]);
}

#[test]
fn c_a_mixed_fleet_in_the_default_scene() {
    let default_scene = Path::new(env!("CARGO_MANIFEST_DIR")).join("src/sim/default_scene.toml");
    let tag = |id: u32| {
        format!(r#"marker = {{ family = "apriltag", tag_family = "36h11", tag_id = {id} }}"#)
    };
    let scene = variant(
        &default_scene,
        "tags-mixed",
        &[
            (r#"marker = { family = "strip", code = "CMY" }"#, &tag(12)),
            (r#"marker = { family = "strip", code = "GRC" }"#, &tag(13)),
            (r#"marker = { family = "strip", code = "RMC" }"#, &tag(14)),
        ],
    );
    let (result, lines) = render_run("tags-mixed", &scene, |_| ());
    assert!(result.recall() >= 0.99, "{result}");
    assert!(result.mean_error_m <= 0.01, "{result}");
    assert_eq!((result.wrong_ids, result.id_switches), (0, 0), "{result}");
    assert_codes(
        &lines,
        &[
            ("amr-01", "RGB"),
            ("amr-02", "36h11:12"),
            ("amr-03", "36h11:13"),
            ("amr-08", "36h11:14"),
        ],
    );
}

#[test]
fn d_a_minute_of_floor_clutter_gives_no_printed_tag_track() {
    // The seam scene's floor (tape, tile joints, bright patches, sensor
    // noise) and colour strips whose black margins are quads, for 60 s;
    // the rig's fleet gains printed tags of every family that nothing wears.
    let scene = variant(
        &scene_file("seam.toml"),
        "tags-clutter",
        &[("duration_s = 6.0", "duration_s = 60.0")],
    );
    let (result, lines) = render_run("tags-clutter", &scene, |rig| {
        let mut json: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(rig).unwrap()).unwrap();
        let fleet = json["fleet"].as_array_mut().unwrap();
        for (k, entry) in [
            r#"{"family": "apriltag", "tag_family": "36h11", "tag_id": 0}"#,
            r#"{"family": "apriltag", "tag_family": "16h5", "tag_id": 1}"#,
            r#"{"family": "apriltag", "tag_family": "25h9", "tag_id": 2}"#,
            r#"{"family": "aruco", "dictionary": "DICT_4X4_50", "tag_id": 3}"#,
            r#"{"family": "aruco", "dictionary": "DICT_6X6_250", "tag_id": 4}"#,
            r#"{"family": "qr", "text": "amr-90"}"#,
        ]
        .into_iter()
        .enumerate()
        {
            let mut entry: serde_json::Value = serde_json::from_str(entry).unwrap();
            entry["id"] = format!("ghost-{k}").into();
            fleet.push(entry);
        }
        std::fs::write(rig, serde_json::to_string_pretty(&json).unwrap()).unwrap();
    });
    assert!(result.visible_robot_frames >= 2500, "{result}");
    let ghosts: Vec<&PoseLine> = lines
        .iter()
        .filter(|l| l.id.as_deref().is_some_and(|id| id.starts_with("ghost")))
        .collect();
    assert!(
        ghosts.is_empty(),
        "{} lines of tags no robot wears: {:?}",
        ghosts.len(),
        ghosts.first()
    );
}

#[test]
fn e_qr_codes_across_an_uncovered_gap() {
    // Measured (seed 7, 7 runs): recall 99.69 % of 323 in each (the one
    // miss: a code quirc cannot read in its camera's first frame, even
    // magnified), mean 0.28 cm, heading p95 0.70 to 0.73 degrees, no wrong
    // id or switch; 32 of 37 gap frames have a line. Before the hints
    // were moved to each frame's time, still codes were looked for along
    // their heading and first frames read magnified: 98.45 %, 0.35 cm,
    // 0.74 to 0.84 degrees, 2 lines more than 10 cm off; before QR codes
    // were followed where quirc misses them and cornered from their
    // edges: 95.98 %, 0.41 cm, 2.58 degrees. Modules are 2 px here, the
    // most a calibratable 720p camera gives a 0.12 m code.
    let (result, lines) = render_run("tags-qr", &scene_file("tags_gap.toml"), |_| ());
    assert!(result.gap_robot_frames > 0, "{result}");
    // Issue 16's bounds, as for AprilTags.
    assert!(result.recall() >= 0.99, "{result}");
    assert!(result.mean_error_m <= 0.006, "{result}");
    assert!(result.p95_heading_error_rad.to_degrees() <= 0.8, "{result}");
    assert_eq!(result.wrong_ids, 0, "{result}");
    assert_eq!(result.id_switches, 0, "{result}");
    assert_codes(&lines, &[("amr-01", "amr-01"), ("amr-03", "forklift 3")]);
}
