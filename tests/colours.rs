//! `nadir colours`: tuning the colour ranges to a site's light.

use std::path::Path;

use nadir::score::{read_poses, read_truth, score, Score};

use crate::util::{nadir, nadir_unchecked, temp_dir};

fn run_and_score(dir: &Path) -> Score {
    let poses = dir.join("poses.jsonl");
    let rig = dir.join("rig.json");
    nadir(&["run", rig.to_str().unwrap(), "--out", poses.to_str().unwrap(), "--quiet"]);
    score(&read_truth(&dir.join("truth.csv")).unwrap(), &read_poses(&poses).unwrap())
}

#[test]
fn suggested_ranges_recover_the_robots_that_a_tinted_light_hides() {
    let dir = temp_dir("colours-tinted");
    let scene = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/scenes/tinted.toml");
    let dir_arg = dir.to_str().unwrap();
    nadir(&["sim", scene.to_str().unwrap(), dir_arg, "--calib-noise", "--seed", "7"]);
    let before = run_and_score(&dir);
    eprintln!("default ranges: {before}");
    assert!(before.recall() < 0.9, "the scene must defeat the default ranges: {before}");

    let rig = dir.join("rig.json");
    let out = nadir(&["colours", rig.to_str().unwrap(), "--frames", "60", "--write", "-q"]);
    let report = String::from_utf8_lossy(&out.stdout).to_string();
    eprintln!("{report}");
    // Per camera and class: what the configured ranges miss.
    let magenta = report
        .lines()
        .find(|l| l.starts_with("left") && l.contains("magenta"))
        .unwrap_or_else(|| panic!("no left/magenta row in\n{report}"));
    let outside: u64 = magenta.split_whitespace().nth(3).unwrap().parse().unwrap();
    assert!(outside > 0, "{magenta}");
    assert!(report.contains("suggested ranges"), "{report}");
    assert!(dir.join("rig.json.bak").exists());

    let after = run_and_score(&dir);
    eprintln!("suggested ranges: {after}");
    assert!(after.recall() >= 0.99, "{after}");
    assert_eq!((after.wrong_ids, after.id_switches), (0, 0), "{after}");
    // The written section is the rig's own now, checked like any other.
    nadir(&["config", rig.to_str().unwrap()]);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_rig_whose_robots_cannot_be_found_is_said_so() {
    let dir = temp_dir("colours-none");
    crate::util::copy_dir(&crate::util::example_dir(), &dir);
    let rig = dir.join("rig.json");
    let mut file: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&rig).unwrap()).unwrap();
    // A fleet whose codes are nowhere in the videos.
    for (robot, code) in file["fleet"].as_array_mut().unwrap().iter_mut().zip(["YMC", "MYC"]) {
        robot["code"] = code.into();
    }
    std::fs::write(&rig, serde_json::to_string_pretty(&file).unwrap()).unwrap();
    let out = nadir_unchecked(&["colours", rig.to_str().unwrap(), "--frames", "10", "-q"]);
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("no fleet robot was found in 10 frame sets"), "{stderr}");
    std::fs::remove_dir_all(&dir).ok();
}
