//! The rig's site section, end to end.

use std::path::Path;

use crate::util::{copy_dir, example_dir, nadir, nadir_unchecked, temp_dir};

/// The example rig with `site` as its site section.
fn example_with_site(
    name: &str,
    site: serde_json::Value,
) -> (std::path::PathBuf, std::path::PathBuf) {
    let dir = temp_dir(name);
    copy_dir(&example_dir(), &dir);
    let rig = dir.join("rig.json");
    let mut file: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&rig).unwrap()).unwrap();
    file["site"] = site;
    std::fs::write(&rig, serde_json::to_string_pretty(&file).unwrap()).unwrap();
    (dir, rig)
}

fn ids(poses: &Path) -> Vec<String> {
    let mut ids: Vec<String> = std::fs::read_to_string(poses)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap())
        .filter_map(|l| l["id"].as_str().map(str::to_string))
        .collect();
    ids.sort();
    ids.dedup();
    ids
}

#[test]
fn a_narrower_colour_range_in_the_site_section_loses_the_robot_that_wears_it() {
    let (dir, rig) = example_with_site("site-colours", serde_json::json!({}));
    let poses = dir.join("poses.jsonl");
    nadir(&["run", rig.to_str().unwrap(), "--out", poses.to_str().unwrap(), "-q"]);
    assert_eq!(ids(&poses), ["amr-01", "amr-02"]);
    // amr-01's strip is RGM, amr-02's CBG: magenta within 1 degree of its
    // hue only, and amr-01 is no longer read.
    let (dir, rig) = example_with_site(
        "site-colours-narrow",
        serde_json::json!({"colours": {"magenta": {"hue_tolerance_deg": 1.0}}}),
    );
    let poses = dir.join("poses.jsonl");
    nadir(&["run", rig.to_str().unwrap(), "--out", poses.to_str().unwrap(), "-q"]);
    assert_eq!(ids(&poses), ["amr-02"]);
    std::fs::remove_dir_all(&dir).ok();
    // The decoder's tolerances: tags must be 1.6 times their area, and
    // none is read.
    let (dir, rig) = example_with_site(
        "site-decoder",
        serde_json::json!({"decoder": {"tag_area_ratio_min": 1.6}}),
    );
    let poses = dir.join("poses.jsonl");
    nadir(&["run", rig.to_str().unwrap(), "--out", poses.to_str().unwrap(), "-q"]);
    assert!(ids(&poses).is_empty(), "{:?}", ids(&poses));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_bad_site_key_or_value_is_named_by_every_command() {
    for (site, named) in [
        (serde_json::json!({"tracker": {"coast": 1.0}}), ["site.tracker", "\"coast\"", "coast_s"]),
        (
            serde_json::json!({"colours": {"red": {"min_value": 2.0}}}),
            ["site.colours.red.min_value", "0 to 1", "2"],
        ),
    ] {
        let (dir, rig) = example_with_site("site-bad", site);
        let rig_arg = rig.to_str().unwrap();
        for args in [
            vec!["run", rig_arg, "--out", "/dev/null"],
            vec!["calibrate", rig_arg],
            vec!["config", rig_arg],
        ] {
            let output = nadir_unchecked(&args);
            let stderr = String::from_utf8_lossy(&output.stderr);
            assert!(!output.status.success(), "{args:?} passed");
            for part in named {
                assert!(
                    stderr.contains(part) && stderr.contains("rig.json"),
                    "{args:?}: {stderr} lacks {part}"
                );
            }
        }
        std::fs::remove_dir_all(&dir).ok();
    }
}

#[test]
fn the_printed_defaults_make_a_valid_site_section() {
    let output = nadir(&["config", "--print-defaults"]);
    let text = String::from_utf8(output.stdout).unwrap();
    assert!(text.contains("[site.tracker]") && text.contains("coast_s = 2.0"), "{text}");
    let table: toml::Table = toml::from_str(&text).unwrap();
    let (dir, rig) =
        example_with_site("site-defaults", serde_json::to_value(&table["site"]).unwrap());
    let output = nadir(&["config", rig.to_str().unwrap()]);
    assert!(String::from_utf8_lossy(&output.stdout).contains("is valid"));
    std::fs::remove_dir_all(&dir).ok();
}
