//! A site's own settings: the rig file's optional `site` section.
//!
//! ```toml
//! [site.colours.red]        # per colour class (red, yellow, green, cyan, blue, magenta)
//! hue_tolerance_deg = 20.0  # any of hue_deg, hue_tolerance_deg, min_saturation, min_value
//! [site.tracker]            # any field of nadir_tracking::TrackerConfig
//! coast_s = 3.0
//! [site.decoder]            # the strip decoder's tolerances (nadir_tracking::DecoderTolerances)
//! pitch_tolerance = 0.3
//! [site.calibration]        # refinement, pixel_noise_px, focal_prior_sigma_ratio, k1_prior_sigma
//! pixel_noise_px = 2.0
//! [site.tags]               # printed tags: full_scan_every, decimate ("auto" or a factor), min_decision_margin
//! full_scan_every = 5
//! ```
//!
//! (In a JSON rig: `"site": {"colours": {"red": {...}}, "tracker": {...}}`.)
//! Every key is checked: an unknown one is named with the known ones, a
//! value out of range is named with its range. What is not given keeps
//! its default ([`defaults_toml`] writes them all, commented).
//!
//! ```
//! use nadir_pipeline::site::SiteConfig;
//! let site: serde_json::Value = serde_json::json!({"tracker": {"coast_s": 3.0}});
//! let config = SiteConfig::from_value(Some(&site), "rig.json").unwrap();
//! let mut options = nadir_pipeline::PipelineOptions::default();
//! config.apply(&mut options);
//! assert_eq!(options.tracker.coast_s, 3.0);
//! assert!(SiteConfig::from_value(Some(&serde_json::json!({"trakcer": {}})), "rig.json").is_err());
//! ```

use std::collections::BTreeMap;
use std::path::Path;

use nadir_stitching::calibration::{FitOptions, IntrinsicsRefinement};
use nadir_stitching::rig::{Colour, RigFile};
use nadir_tracking::{DecoderTolerances, TrackerConfig};
use serde::Deserialize;
use serde_json::Value;

use crate::detect::lut::{default_ranges, HsvRange};
use crate::detect::ColourTable;
use crate::engine::PipelineOptions;
use crate::error::Error;

/// The checked `site` section: what it changes from the defaults.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SiteConfig {
    /// Per colour, its range (defaults where the section says nothing).
    colours: Option<Vec<HsvRange>>,
    tracker: Option<TrackerConfig>,
    decoder: Option<DecoderTolerances>,
    fit: Option<FitOptions>,
    tags: TagsEntry,
}

/// The `site.tags` entry: how printed tags are looked for (each field
/// `None` where the section does not set it; `decimate: Some(None)` is
/// `"auto"`).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct TagsEntry {
    full_scan_every: Option<u32>,
    decimate: Option<Option<f32>>,
    min_decision_margin: Option<f32>,
}

/// One colour's entry: any of its range's fields.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ColourEntry {
    hue_deg: Option<f64>,
    hue_tolerance_deg: Option<f64>,
    min_saturation: Option<f64>,
    min_value: Option<f64>,
}

/// The calibration entry.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct CalibrationEntry {
    refinement: Option<String>,
    pixel_noise_px: Option<f64>,
    focal_prior_sigma_ratio: Option<f64>,
    k1_prior_sigma: Option<f64>,
}

/// The colour classes' names in the section.
const COLOUR_NAMES: [(&str, Colour); 6] = [
    ("red", Colour::Red),
    ("yellow", Colour::Yellow),
    ("green", Colour::Green),
    ("cyan", Colour::Cyan),
    ("blue", Colour::Blue),
    ("magenta", Colour::Magenta),
];

/// A colour class's name in the section (`red`, ...).
pub fn colour_name(colour: Colour) -> &'static str {
    COLOUR_NAMES.iter().find(|(_, c)| *c == colour).map_or("?", |(name, _)| name)
}

/// The tracker's settings by name, with what each means (for the
/// defaults file) and how to reach it.
type TrackerField = (&'static str, &'static str, fn(&mut TrackerConfig) -> &mut f64);
const TRACKER_FIELDS: [TrackerField; 18] = [
    ("coast_s", "seconds a track is kept unseen", |c| &mut c.coast_s),
    ("centroid_sigma_px", "a tag centroid's error, pixels", |c| &mut c.centroid_sigma_px),
    ("edge_sigma_gain", "growth of that error towards the image corners", |c| {
        &mut c.edge_sigma_gain
    }),
    ("acceleration_sigma_mps2", "the motion model's acceleration noise, m/s^2", |c| {
        &mut c.acceleration_sigma_mps2
    }),
    ("angular_acceleration_sigma_radps2", "its angular acceleration noise, rad/s^2", |c| {
        &mut c.angular_acceleration_sigma_radps2
    }),
    ("turn_change_sigma_radps2", "that noise added where a heading shows a turn change", |c| {
        &mut c.turn_change_sigma_radps2
    }),
    ("turn_change_gate_sigmas", "a heading this many sigmas off shows a turn change", |c| {
        &mut c.turn_change_gate_sigmas
    }),
    ("turn_change_gate_rad", "so does one this far off (and half its sigma), rad", |c| {
        &mut c.turn_change_gate_rad
    }),
    ("fusion_gate_m", "observations of one robot farther apart are not fused, m", |c| {
        &mut c.fusion_gate_m
    }),
    ("association_gate_m", "a loose blob's largest distance to a track's tag, m", |c| {
        &mut c.association_gate_m
    }),
    ("reacquire_jump_m", "a decode farther from the prediction restarts the track, m", |c| {
        &mut c.reacquire_jump_m
    }),
    ("max_sigma_m", "lines less sure than this are not written, m", |c| &mut c.max_sigma_m),
    ("calibration_sigma_m", "the calibration's error on the floor, added to each sigma, m", |c| {
        &mut c.calibration_sigma_m
    }),
    ("coast_speed_hold_s", "a coasting track keeps its speed this long, s", |c| {
        &mut c.coast_speed_hold_s
    }),
    ("coast_speed_decay_s", "then its speed decays with this time, s", |c| {
        &mut c.coast_speed_decay_s
    }),
    ("coast_turn_decay_s", "a coasting track's turn rate decays with this time, s", |c| {
        &mut c.coast_turn_decay_s
    }),
    ("coast_max_turn_rad", "a coasting track turns at most this far, rad", |c| {
        &mut c.coast_max_turn_rad
    }),
    ("unseen_coast_s", "seconds a track is kept where no camera sees its marker, s", |c| {
        &mut c.unseen_coast_s
    }),
];

impl SiteConfig {
    /// The `site` section of the rig file at `rig_path` (defaults if it has none).
    pub fn load(rig_path: &Path) -> Result<Self, Error> {
        let file = RigFile::load(rig_path)?;
        Self::from_value(file.site.as_ref(), &rig_path.display().to_string())
    }

    /// Checks a `site` section (`None`: absent) of the rig named `rig`.
    pub fn from_value(site: Option<&Value>, rig: &str) -> Result<Self, Error> {
        let fail = |at: &str, reason: String| Error::Setup(format!("{rig}: {at}: {reason}"));
        let Some(site) = site else { return Ok(Self::default()) };
        let Value::Object(sections) = site else {
            return Err(fail("site", "must be a table of sections".into()));
        };
        let mut config = Self::default();
        for (name, value) in sections {
            match name.as_str() {
                "colours" => config.colours = Some(colours(value, &fail)?),
                "tracker" => config.tracker = Some(tracker(value, &fail)?),
                "calibration" => config.fit = Some(calibration(value, &fail)?),
                "decoder" => config.decoder = Some(decoder(value, &fail)?),
                "tags" => config.tags = tags(value, &fail)?,
                other => {
                    return Err(fail(
                        "site",
                        format!(
                            "unknown key {other:?} (known keys: colours, tracker, decoder, calibration, tags)"
                        ),
                    ))
                }
            }
        }
        Ok(config)
    }

    /// Puts the section's settings into `options` (the rest stays).
    pub fn apply(&self, options: &mut PipelineOptions) {
        if let Some(ranges) = &self.colours {
            options.colours = Some(ColourTable::new(ranges));
        }
        if let Some(tracker) = &self.tracker {
            options.tracker = tracker.clone();
        }
        if let Some(decoder) = self.decoder {
            options.tracker.decoder = decoder;
        }
        if let Some(fit) = self.fit {
            options.fit = fit;
        }
        #[cfg(feature = "tags")]
        {
            let tags = &mut options.tags;
            tags.full_scan_every = self.tags.full_scan_every.unwrap_or(tags.full_scan_every);
            tags.decimate = self.tags.decimate.unwrap_or(tags.decimate);
            tags.min_decision_margin =
                self.tags.min_decision_margin.unwrap_or(tags.min_decision_margin);
        }
    }

    /// The colour ranges in force: the section's, markers.md's defaults
    /// for what it does not set.
    pub fn colour_ranges(&self) -> Vec<HsvRange> {
        self.colours.clone().unwrap_or_else(default_ranges)
    }

    /// The tracker settings the section gives, if it has a tracker entry.
    pub fn tracker(&self) -> Option<&TrackerConfig> {
        self.tracker.as_ref()
    }
}

type Fail<'a> = &'a dyn Fn(&str, String) -> Error;

fn colours(value: &Value, fail: Fail<'_>) -> Result<Vec<HsvRange>, Error> {
    let Value::Object(entries) = value else {
        return Err(fail("site.colours", "must be a table of colours".into()));
    };
    let known = COLOUR_NAMES.map(|(name, _)| name).join(", ");
    let mut ranges = default_ranges();
    for (name, entry) in entries {
        let at = format!("site.colours.{name}");
        let Some((_, colour)) = COLOUR_NAMES.iter().find(|(n, _)| n == name) else {
            return Err(fail("site.colours", format!("unknown colour {name:?} (known: {known})")));
        };
        let entry: ColourEntry =
            serde_json::from_value(entry.clone()).map_err(|e| fail(&at, e.to_string()))?;
        let range = ranges.iter_mut().find(|r| r.colour == *colour).expect("every colour");
        let fields = [
            ("hue_deg", entry.hue_deg, 0.0, 360.0, &mut range.hue_deg),
            (
                "hue_tolerance_deg",
                entry.hue_tolerance_deg,
                0.0,
                180.0,
                &mut range.hue_tolerance_deg,
            ),
            ("min_saturation", entry.min_saturation, 0.0, 1.0, &mut range.min_saturation),
            ("min_value", entry.min_value, 0.0, 1.0, &mut range.min_value),
        ];
        for (field, given, low, high, slot) in fields {
            let Some(given) = given else { continue };
            if !(given.is_finite() && (low..=high).contains(&given)) {
                return Err(fail(
                    &format!("{at}.{field}"),
                    format!("{given} is not in {low} to {high}"),
                ));
            }
            *slot = given;
        }
    }
    Ok(ranges)
}

/// Reads a section that is a table of numbers, each named in `known`,
/// handing each to `set`; an unknown name or a value that is not a number
/// is named.
fn numbers(
    value: &Value,
    section: &str,
    known: &[&str],
    fail: Fail<'_>,
    mut set: impl FnMut(&str, f64),
) -> Result<(), Error> {
    let Value::Object(entries) = value else {
        return Err(fail(section, "must be a table of settings".into()));
    };
    for (name, value) in entries {
        if !known.contains(&name.as_str()) {
            return Err(fail(
                section,
                format!("unknown key {name:?} (known keys: {})", known.join(", ")),
            ));
        }
        let Some(number) = value.as_f64() else {
            return Err(fail(&format!("{section}.{name}"), format!("{value} is not a number")));
        };
        set(name, number);
    }
    Ok(())
}

fn tracker(value: &Value, fail: Fail<'_>) -> Result<TrackerConfig, Error> {
    let mut config = TrackerConfig::default();
    let known: Vec<&str> = TRACKER_FIELDS.iter().map(|(n, _, _)| *n).collect();
    numbers(value, "site.tracker", &known, fail, |name, number| {
        if let Some((_, _, field)) = TRACKER_FIELDS.iter().find(|(n, _, _)| *n == name) {
            *field(&mut config) = number;
        }
    })?;
    config.check().map_err(|e| fail("site.tracker", e.to_string()))?;
    Ok(config)
}

fn tags(value: &Value, fail: Fail<'_>) -> Result<TagsEntry, Error> {
    let Value::Object(entries) = value else {
        return Err(fail("site.tags", "must be a table of settings".into()));
    };
    let mut entry = TagsEntry::default();
    for (name, value) in entries {
        let at = format!("site.tags.{name}");
        match name.as_str() {
            "full_scan_every" => {
                let every = value.as_u64().filter(|&n| (1..=u64::from(u32::MAX)).contains(&n));
                let Some(every) = every else {
                    return Err(fail(&at, format!("{value} is not a whole number of frames from 1")));
                };
                entry.full_scan_every = Some(every as u32);
            }
            "decimate" => {
                entry.decimate = Some(match value {
                    Value::String(text) if text == "auto" => None,
                    _ => {
                        let factor = value
                            .as_f64()
                            .filter(|&f| crate::detect::is_tag_decimation(f));
                        let Some(factor) = factor else {
                            return Err(fail(
                                &at,
                                format!("{value} is not \"auto\", 1.5 or a whole number from 1 to 8"),
                            ));
                        };
                        Some(factor as f32)
                    }
                });
            }
            "min_decision_margin" => {
                let margin = value.as_f64().filter(|m| (0.0..=255.0).contains(m));
                let Some(margin) = margin else {
                    return Err(fail(&at, format!("{value} is not a number from 0 to 255")));
                };
                entry.min_decision_margin = Some(margin as f32);
            }
            _ => {
                return Err(fail(
                    "site.tags",
                    format!(
                        "unknown key {name:?} (known keys: full_scan_every, decimate, min_decision_margin)"
                    ),
                ))
            }
        }
    }
    Ok(entry)
}

fn decoder(value: &Value, fail: Fail<'_>) -> Result<DecoderTolerances, Error> {
    let mut tolerances = DecoderTolerances::default();
    let known: Vec<&str> = DecoderTolerances::default().fields_mut().map(|(n, _)| n).to_vec();
    numbers(value, "site.decoder", &known, fail, |name, number| {
        if let Some((_, slot)) = tolerances.fields_mut().into_iter().find(|(n, _)| *n == name) {
            *slot = number;
        }
    })?;
    tolerances.check().map_err(|(field, reason)| fail(&format!("site.decoder.{field}"), reason))?;
    Ok(tolerances)
}

fn calibration(value: &Value, fail: Fail<'_>) -> Result<FitOptions, Error> {
    let entry: CalibrationEntry = serde_json::from_value(value.clone())
        .map_err(|e| fail("site.calibration", e.to_string()))?;
    let mut fit = FitOptions::default();
    if let Some(name) = &entry.refinement {
        let all =
            [IntrinsicsRefinement::PoseOnly, IntrinsicsRefinement::Map, IntrinsicsRefinement::Free];
        fit.refinement = *all.iter().find(|r| r.name() == name).ok_or_else(|| {
            fail(
                "site.calibration.refinement",
                format!("{name:?} is not one of pose-only, map, free"),
            )
        })?;
    }
    let fields = [
        ("pixel_noise_px", entry.pixel_noise_px, &mut fit.pixel_noise_px),
        (
            "focal_prior_sigma_ratio",
            entry.focal_prior_sigma_ratio,
            &mut fit.focal_prior_sigma_ratio,
        ),
        ("k1_prior_sigma", entry.k1_prior_sigma, &mut fit.k1_prior_sigma),
    ];
    for (field, given, slot) in fields {
        let Some(given) = given else { continue };
        if !(given.is_finite() && given > 0.0) {
            return Err(fail(
                &format!("site.calibration.{field}"),
                format!("{given} is not a positive number"),
            ));
        }
        *slot = given;
    }
    Ok(fit)
}

/// The whole `site` section at its defaults, as TOML with a comment per
/// setting (`nadir config --print-defaults`).
pub fn defaults_toml() -> String {
    let mut out = String::from(
        "# The optional `site` section of a rig file, every setting at its default.\n\
         # In rig.toml put it as is; in rig.json as \"site\": {\"colours\": {...}, ...}.\n\
         # Leave out what you do not change.\n\n",
    );
    out.push_str("# Marker colour classes (markers.md, Palette): hue centre and tolerance in\n# degrees, minimum saturation and value 0 to 1, of the RGB of a pixel through\n# its camera's colour matrix and range (cameras[].colour_matrix, colour_range).\n");
    let defaults: BTreeMap<&str, HsvRange> = COLOUR_NAMES
        .iter()
        .map(|(name, colour)| {
            (*name, *default_ranges().iter().find(|r| r.colour == *colour).expect("every colour"))
        })
        .collect();
    for (name, _) in COLOUR_NAMES {
        let range = defaults[name];
        out.push_str(&format!(
            "[site.colours.{name}]\nhue_deg = {:.1}\nhue_tolerance_deg = {:.1}\nmin_saturation = {}\nmin_value = {}\n\n",
            range.hue_deg, range.hue_tolerance_deg, range.min_saturation, range.min_value
        ));
    }
    out.push_str("# The tracker (nadir_tracking::TrackerConfig).\n[site.tracker]\n");
    let mut tracker = TrackerConfig::default();
    for (name, meaning, field) in TRACKER_FIELDS {
        out.push_str(&format!("{name} = {:?}  # {meaning}\n", *field(&mut tracker)));
    }
    out.push_str(
        "\n# The strip decoder's tolerances: how far a blob may be from a perfect tag\n\
         # (area relative to s^2 on the marker's plane, aspect, squareness, fill of its\n\
         # bounding box) and neighbouring tags from the pitch (relative error).\n[site.decoder]\n",
    );
    let mut decoder = DecoderTolerances::default();
    for (name, value) in decoder.fields_mut() {
        out.push_str(&format!("{name} = {value:?}\n"));
    }
    let fit = FitOptions::default();
    out.push_str(&format!(
        "\n# Calibration: how each camera is fitted to its floor points (a change refits).\n[site.calibration]\n\
         refinement = \"{}\"  # pose-only, map (focal scale and k1 under priors), free\n\
         pixel_noise_px = {:?}  # a floor point's pixel error, per axis\n\
         focal_prior_sigma_ratio = {:?}  # prior sigma of the focal scale, fraction of f\n\
         k1_prior_sigma = {:?}  # prior sigma of k1\n",
        fit.refinement.name(),
        fit.pixel_noise_px,
        fit.focal_prior_sigma_ratio,
        fit.k1_prior_sigma
    ));
    out.push_str(
        "\n# Printed tags (AprilTag, ArUco, QR): a whole-frame scan every this many frames,\n\
         # windows around the tracked tags in between; quads found on a frame decimated by\n\
         # \"auto\" (per camera, by its smallest tag in pixels) or a factor (1, 1.5, 2..8);\n\
         # the least decision margin (0 to 255) of an AprilTag or ArUco decode.\n\
         [site.tags]\nfull_scan_every = 10\ndecimate = \"auto\"\nmin_decision_margin = 20.0\n",
    );
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn site(json: Value) -> Result<SiteConfig, String> {
        SiteConfig::from_value(Some(&json), "rig.json").map_err(|e| e.to_string())
    }

    #[test]
    fn a_section_changes_only_what_it_names() {
        let config = site(serde_json::json!({
            "colours": {"red": {"hue_tolerance_deg": 10.0}},
            "tracker": {"coast_s": 5.0},
            "calibration": {"refinement": "pose-only", "pixel_noise_px": 2.0},
            "decoder": {"pitch_tolerance": 0.1},
        }))
        .unwrap();
        let mut options = PipelineOptions::default();
        config.apply(&mut options);
        let ranges = options.colours.as_ref().unwrap().ranges();
        assert_eq!(ranges[0].hue_tolerance_deg, 10.0);
        assert_eq!(ranges[1], HsvRange::default_for(Colour::Yellow));
        let decoder = DecoderTolerances { pitch_tolerance: 0.1, ..Default::default() };
        assert_eq!(options.tracker, TrackerConfig { coast_s: 5.0, decoder, ..Default::default() });
        assert_eq!(options.fit.refinement, IntrinsicsRefinement::PoseOnly);
        assert_eq!(options.fit.pixel_noise_px, 2.0);
        assert_eq!(site(Value::Null).unwrap_err(), "rig.json: site: must be a table of sections");
        assert_eq!(SiteConfig::from_value(None, "rig.json").unwrap(), SiteConfig::default());
    }

    #[cfg(feature = "tags")]
    #[test]
    fn the_tags_entry_sets_the_scanners_and_its_defaults_are_theirs() {
        let config =
            site(serde_json::json!({"tags": {"full_scan_every": 4, "decimate": 1.5}})).unwrap();
        let mut options = PipelineOptions::default();
        config.apply(&mut options);
        let expected = crate::detect::tags::TagSettings {
            full_scan_every: 4,
            decimate: Some(1.5),
            ..Default::default()
        };
        assert_eq!(options.tags, expected);
        let auto = site(serde_json::json!({"tags": {"decimate": "auto"}})).unwrap();
        auto.apply(&mut options);
        assert_eq!(options.tags.decimate, None);
        // The printed defaults are the scanners' own.
        let text = defaults_toml();
        let table: toml::Table = toml::from_str(&text).unwrap();
        let printed = serde_json::to_value(&table["site"]["tags"]).unwrap();
        let mut options = PipelineOptions::default();
        site(serde_json::json!({ "tags": printed })).unwrap().apply(&mut options);
        assert_eq!(options.tags, crate::detect::tags::TagSettings::default());
        for (json, named) in [
            (serde_json::json!({"tags": {"full_scan_every": 0}}), "site.tags.full_scan_every"),
            (serde_json::json!({"tags": {"decimate": 2.5}}), "site.tags.decimate"),
            (serde_json::json!({"tags": {"decimate": "half"}}), "site.tags.decimate"),
            (
                serde_json::json!({"tags": {"min_decision_margin": 300}}),
                "site.tags.min_decision_margin",
            ),
            (serde_json::json!({"tags": {"every": 3}}), "full_scan_every, decimate"),
        ] {
            let error = site(json.clone()).unwrap_err();
            assert!(error.contains(named), "{json}: {error}");
        }
    }

    #[test]
    fn every_bad_key_and_value_is_named() {
        for (json, named) in [
            (serde_json::json!({"trackr": {}}), ["site:", "\"trackr\"", "tracker"]),
            (serde_json::json!({"colours": {"pink": {}}}), ["site.colours", "\"pink\"", "magenta"]),
            (
                serde_json::json!({"colours": {"red": {"hue": 3}}}),
                ["site.colours.red", "`hue`", "hue_deg"],
            ),
            (
                serde_json::json!({"colours": {"red": {"min_value": 1.5}}}),
                ["site.colours.red.min_value", "1.5", "0 to 1"],
            ),
            (
                serde_json::json!({"tracker": {"coast": 1}}),
                ["site.tracker", "\"coast\"", "coast_s"],
            ),
            (
                serde_json::json!({"tracker": {"coast_s": "long"}}),
                ["site.tracker.coast_s", "not a number", "long"],
            ),
            (
                serde_json::json!({"tracker": {"max_sigma_m": -1.0}}),
                ["site.tracker", "max_sigma_m", "-1"],
            ),
            (
                serde_json::json!({"calibration": {"refinement": "best"}}),
                ["site.calibration.refinement", "\"best\"", "pose-only"],
            ),
            (
                serde_json::json!({"calibration": {"pixel_noise_px": 0.0}}),
                ["site.calibration.pixel_noise_px", "positive", "0"],
            ),
            (
                serde_json::json!({"calibration": {"noise": 1}}),
                ["site.calibration", "`noise`", "pixel_noise_px"],
            ),
            (
                serde_json::json!({"decoder": {"pitch": 0.1}}),
                ["site.decoder", "\"pitch\"", "pitch_tolerance"],
            ),
            (
                serde_json::json!({"decoder": {"tag_min_fill": 1.5}}),
                ["site.decoder.tag_min_fill", "at most 1", "rig.json"],
            ),
        ] {
            let err = site(json.clone()).unwrap_err();
            for part in named {
                assert!(err.contains(part), "{json}: {err:?} lacks {part:?}");
            }
        }
    }

    #[test]
    fn the_defaults_file_reads_back_as_the_defaults() {
        let text = defaults_toml();
        let file: toml::Table = toml::from_str(&text).unwrap();
        let site = serde_json::to_value(&file["site"]).unwrap();
        let config = SiteConfig::from_value(Some(&site), "defaults").unwrap();
        let mut options = PipelineOptions::default();
        config.apply(&mut options);
        assert_eq!(options.colours.unwrap().ranges(), default_ranges().as_slice());
        assert_eq!(options.tracker, TrackerConfig::default());
        assert_eq!(options.fit, FitOptions::default());
    }
}
