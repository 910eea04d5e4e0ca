//! Issue 5's acceptance scenes and issue 14's fisheye scene, rendered
//! with `nadir sim --calib-noise`, run with `nadir run` and scored against
//! their truth: recall >= 99 % of visible robot-frames, mean error <= 1 cm,
//! no wrong ids, no id switches, every frame of an uncovered gap still has
//! a (coasted) line, and that line is near the robot (mean <= 3 cm, max
//! <= 6 cm).

use std::path::{Path, PathBuf};

use nadir::score::{read_poses, read_truth, score, Score};

use crate::util::{nadir, temp_dir};

fn scene_file(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/scenes").join(name)
}

/// Renders (sim args), runs and scores a scene.
fn render_run_score(name: &str, sim_args: &[&str]) -> Score {
    let dir = temp_dir(name);
    let dir_arg = dir.to_str().unwrap();
    let mut args = vec!["sim"];
    args.extend_from_slice(sim_args);
    args.extend_from_slice(&[dir_arg, "--calib-noise", "--seed", "7"]);
    nadir(&args);
    let rig = dir.join("rig.json");
    let poses = dir.join("poses.jsonl");
    nadir(&["run", rig.to_str().unwrap(), "--out", poses.to_str().unwrap(), "--quiet"]);
    let result = score(&read_truth(&dir.join("truth.csv")).unwrap(), &read_poses(&poses).unwrap());
    eprintln!("{name}: {result}");
    std::fs::remove_dir_all(&dir).ok();
    result
}

fn assert_accepted(name: &str, result: &Score, expect_gap: bool) {
    assert!(result.visible_robot_frames > 0, "{name}: {result}");
    assert!(result.recall() >= 0.99, "{name}: {result}");
    assert!(result.mean_error_m <= 0.01, "{name}: {result}");
    assert_eq!(result.wrong_ids, 0, "{name}: {result}");
    assert_eq!(result.id_switches, 0, "{name}: {result}");
    assert_eq!(result.gap_frames_with_line, result.gap_robot_frames, "{name}: {result}");
    // Where the coasted lines are: measured (seed 7) gap 1.02 cm mean, 2.27
    // cm max; default 1.23 and 2.18 cm. Bounds at about 2.5x.
    assert_eq!(result.gap_hits, result.gap_frames_with_line, "{name}: {result}");
    assert!(result.gap_mean_error_m <= 0.03, "{name}: {result}");
    assert!(result.gap_max_error_m <= 0.06, "{name}: {result}");
    if expect_gap {
        assert!(result.gap_robot_frames > 0, "{name}: the scene must cross a gap: {result}");
    }
}

#[test]
fn a_two_overlapping_cameras_with_robots_crossing_the_seam() {
    let scene = scene_file("seam.toml");
    let result = render_run_score("seam", &[scene.to_str().unwrap()]);
    assert_accepted("seam", &result, false);
}

#[test]
fn b_two_cameras_with_an_uncovered_gap() {
    let scene = scene_file("gap.toml");
    let result = render_run_score("gap", &[scene.to_str().unwrap()]);
    assert_accepted("gap", &result, true);
}

#[test]
fn c_strong_barrel_distortion_and_two_tag_strips_of_separate_patches() {
    let scene = scene_file("barrel.toml");
    let result = render_run_score("barrel", &[scene.to_str().unwrap()]);
    assert_accepted("barrel", &result, false);
}

#[test]
fn d_the_default_four_camera_scene() {
    // The first 5 s of the 20 s scene: amr-02 crosses the uncovered strip
    // at 1.5 m/s at t ~ 1.7 s; seams are crossed throughout.
    let result = render_run_score("default", &["--default", "--duration", "5"]);
    assert_accepted("default", &result, true);
}

#[test]
fn e_a_150_degree_fisheye_with_robots_near_the_image_edges() {
    // Issue 14: an equidistant lens (149.6 degrees across the diagonal),
    // robots out to 57 degrees off axis, the calibration's k1 perturbed as
    // for every scene (the theta^3 term here). Measured (seed 7): recall
    // 100 % of 300, mean 0.37 cm; seeds 1 to 5: 0.28 to 0.85 cm; 0.14 cm
    // with exact calibration.
    let scene = scene_file("fisheye.toml");
    let result = render_run_score("fisheye", &[scene.to_str().unwrap()]);
    assert_accepted("fisheye", &result, false);
}
