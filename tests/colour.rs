//! Colour standards from the stream (markers.md, Palette): one scene
//! encoded BT.601 and BT.709, limited and full range, read through the
//! colour table each camera's stream selects.

use std::path::{Path, PathBuf};

use nadir::score::{read_poses, read_truth, score, Score};

use crate::util::{nadir, temp_dir};

/// A hue tolerance this tight (markers.md's default is 25 degrees) leaves
/// no room for BT.709 read as BT.601, which moves the palette's hues by
/// 2.4 to 6.8 degrees: so that reading the wrong standard shows.
const TIGHT_HUE_TOLERANCE_DEG: f64 = 7.0;

/// Renders the seam scene (3 s) in one colour standard into `dir`.
fn render(dir: &Path, matrix: &str, range: &str) {
    let scene = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/scenes/seam.toml");
    let (scene, dir) = (scene.to_str().unwrap(), dir.to_str().unwrap());
    nadir(&[
        "sim",
        scene,
        dir,
        "--calib-noise",
        "--seed",
        "7",
        "--duration",
        "3",
        "--colour-matrix",
        matrix,
        "--colour-range",
        range,
    ]);
}

/// The rendered rig with the tight colour ranges and, where given, every
/// camera's colour fields set to `camera_fields`.
fn tight_rig(dir: &Path, camera_fields: serde_json::Value) -> PathBuf {
    let mut rig: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("rig.json")).unwrap()).unwrap();
    let colours: serde_json::Map<String, serde_json::Value> = [
        ("red", 0),
        ("yellow", 60),
        ("green", 120),
        ("cyan", 180),
        ("blue", 240),
        ("magenta", 300),
    ]
    .into_iter()
    .map(|(name, hue)| {
        let range = serde_json::json!({
            "hue_deg": hue,
            "hue_tolerance_deg": TIGHT_HUE_TOLERANCE_DEG,
        });
        (name.to_string(), range)
    })
    .collect();
    rig["site"] = serde_json::json!({ "colours": colours });
    if let Some(fields) = camera_fields.as_object() {
        for camera in rig["cameras"].as_array_mut().unwrap() {
            for (key, value) in fields {
                camera[key] = value.clone();
            }
        }
    }
    let path = dir.join("rig-tight.json");
    std::fs::write(&path, serde_json::to_string_pretty(&rig).unwrap()).unwrap();
    path
}

/// Runs a rig, returning its score and the run's log.
fn run(dir: &Path, rig: &Path) -> (Score, String) {
    let poses = dir.join("poses.jsonl");
    let out = nadir(&["run", rig.to_str().unwrap(), "--out", poses.to_str().unwrap()]);
    let truth = read_truth(&dir.join("truth.csv")).unwrap();
    (score(&truth, &read_poses(&poses).unwrap()), String::from_utf8_lossy(&out.stderr).into())
}

#[test]
fn bt709_and_full_range_videos_of_one_scene_track_as_the_bt601_original() {
    let original_dir = temp_dir("colour-bt601-limited");
    render(&original_dir, "bt601", "limited");
    let (original, log) = run(&original_dir, &original_dir.join("rig.json"));
    eprintln!("BT.601 limited range: {original}");
    assert!(original.recall() >= 0.99, "{original}");
    let said = "camera \"left\": colours read as BT.601 limited range (as its stream says)";
    assert!(log.contains(said), "{log}");
    for (matrix, range, said) in [
        ("bt709", "limited", "BT.709 limited range"),
        ("bt601", "full", "BT.601 full range"),
        ("bt709", "full", "BT.709 full range"),
    ] {
        let dir = temp_dir(&format!("colour-{matrix}-{range}"));
        render(&dir, matrix, range);
        let (result, log) = run(&dir, &dir.join("rig.json"));
        eprintln!("{said}: {result}");
        for camera in ["left", "right"] {
            let line = format!("camera \"{camera}\": colours read as {said} (as its stream says)");
            assert!(log.contains(&line), "{said}: no {line:?} in\n{log}");
        }
        assert_eq!(result.recall(), original.recall(), "{said}: {result}\nagainst {original}");
        assert_eq!((result.wrong_ids, result.id_switches), (0, 0), "{said}: {result}");
        // The encodings differ, so the poses differ by compression noise.
        let difference_m = (result.mean_error_m - original.mean_error_m).abs();
        assert!(difference_m <= 0.0003, "{said}: {result}\nagainst {original}");
        if matrix == "bt709" && range == "limited" {
            // Under tight hue ranges the stream's own matrix still finds
            // every robot; the same video read as BT.601 (the rig
            // overriding the stream) loses them.
            let (tight, _) = run(&dir, &tight_rig(&dir, serde_json::json!({})));
            eprintln!("BT.709, tight ranges: {tight}");
            assert!(tight.recall() >= 0.99, "{tight}");
            let rig = tight_rig(&dir, serde_json::json!({ "colour_matrix": "bt601" }));
            let (misread, log) = run(&dir, &rig);
            eprintln!("BT.709 read as BT.601, tight ranges: {misread}");
            assert!(misread.recall() < 0.9, "{misread}");
            assert!(
                log.contains("colours read as BT.601 limited range (the rig's colour_matrix/colour_range over the stream's BT.709 limited range)"),
                "{log}"
            );
        }
        std::fs::remove_dir_all(&dir).ok();
    }
    std::fs::remove_dir_all(&original_dir).ok();
}
