//! A rig file's text to a [`RigFile`]: JSON or TOML, parsed to a value tree
//! first so that unknown keys and mistyped fields are reported with the
//! camera or robot they sit in (serde's `deny_unknown_fields` message names
//! only the key).

use std::path::{Path, PathBuf};

use serde::de::DeserializeOwned;

use super::{
    BeaconEntry, CameraEntry, ColourMatrix, ColourRange, FleetEntry, MarkerFamily, RigFile,
};
use crate::Error;

/// Parses rig text: JSON for `.json`, TOML for `.toml` (any case); for any
/// other extension, JSON when the text starts with `{`, else TOML, else
/// [`Error::UnknownRigFormat`].
pub(super) fn parse_rig_text(text: &str, rig: &Path) -> Result<RigFile, Error> {
    let extension =
        rig.extension().map(|e| e.to_string_lossy().to_ascii_lowercase()).unwrap_or_default();
    match extension.as_str() {
        "json" => parse_json(text, rig),
        "toml" => parse_toml(text, rig),
        _ if text.trim_start().starts_with('{') => parse_json(text, rig),
        _ => match toml::from_str::<toml::Table>(text) {
            Ok(table) => from_tree(&toml::Value::Table(table), rig),
            Err(e) => Err(Error::UnknownRigFormat {
                rig: rig.to_path_buf(),
                extension,
                reason: e.message().trim().to_string(),
            }),
        },
    }
}

fn parse_json(text: &str, rig: &Path) -> Result<RigFile, Error> {
    let tree: serde_json::Value = serde_json::from_str(text).map_err(|e| {
        // serde_json appends the position to its message; it goes into the
        // typed fields instead.
        let message = e.to_string();
        let suffix = format!(" at line {} column {}", e.line(), e.column());
        Error::RigSyntax {
            rig: rig.to_path_buf(),
            format: "JSON",
            line: (e.line() > 0).then_some(e.line()),
            column: (e.column() > 0).then_some(e.column()),
            reason: message.strip_suffix(&suffix).unwrap_or(&message).to_string(),
        }
    })?;
    from_tree(&tree, rig)
}

fn parse_toml(text: &str, rig: &Path) -> Result<RigFile, Error> {
    let table: toml::Table = toml::from_str(text).map_err(|e| {
        let (line, column) = e.span().map(|span| line_column(text, span.start)).unzip();
        Error::RigSyntax {
            rig: rig.to_path_buf(),
            format: "TOML",
            line,
            column,
            reason: e.message().trim().to_string(),
        }
    })?;
    from_tree(&toml::Value::Table(table), rig)
}

/// 1-based line and column (in characters) of a byte offset.
fn line_column(text: &str, byte: usize) -> (usize, usize) {
    let before = text.get(..byte).unwrap_or(text);
    let line = before.matches('\n').count() + 1;
    let column = before.rsplit('\n').next().unwrap_or("").chars().count() + 1;
    (line, column)
}

/// The parts of a parsed JSON or TOML document the checks need.
trait Tree: Sized {
    /// The keys of a table (object), or `None` when this is not one.
    fn keys(&self) -> Option<Vec<&str>>;
    /// A table's field.
    fn field(&self, key: &str) -> Option<&Self>;
    /// The items of a list, or `None` when this is not one.
    fn items(&self) -> Option<&[Self]>;
    /// A string's text.
    fn text(&self) -> Option<&str>;
    /// What kind of value this is, for messages.
    fn describe(&self) -> &'static str;
    /// Deserialises this value; the error is serde's message.
    fn decode<T: DeserializeOwned>(&self) -> Result<T, String>;
}

impl Tree for serde_json::Value {
    fn keys(&self) -> Option<Vec<&str>> {
        self.as_object().map(|map| map.keys().map(String::as_str).collect())
    }
    fn field(&self, key: &str) -> Option<&Self> {
        self.get(key)
    }
    fn items(&self) -> Option<&[Self]> {
        self.as_array().map(Vec::as_slice)
    }
    fn text(&self) -> Option<&str> {
        self.as_str()
    }
    fn describe(&self) -> &'static str {
        match self {
            serde_json::Value::Null => "null",
            serde_json::Value::Bool(_) => "a boolean",
            serde_json::Value::Number(_) => "a number",
            serde_json::Value::String(_) => "a string",
            serde_json::Value::Array(_) => "a list",
            serde_json::Value::Object(_) => "an object",
        }
    }
    fn decode<T: DeserializeOwned>(&self) -> Result<T, String> {
        T::deserialize(self).map_err(|e| e.to_string())
    }
}

impl Tree for toml::Value {
    fn keys(&self) -> Option<Vec<&str>> {
        self.as_table().map(|table| table.keys().map(String::as_str).collect())
    }
    fn field(&self, key: &str) -> Option<&Self> {
        self.get(key)
    }
    fn items(&self) -> Option<&[Self]> {
        self.as_array().map(Vec::as_slice)
    }
    fn text(&self) -> Option<&str> {
        self.as_str()
    }
    fn describe(&self) -> &'static str {
        match self {
            toml::Value::String(_) => "a string",
            toml::Value::Integer(_) => "an integer",
            toml::Value::Float(_) => "a float",
            toml::Value::Boolean(_) => "a boolean",
            toml::Value::Datetime(_) => "a datetime",
            toml::Value::Array(_) => "a list",
            toml::Value::Table(_) => "a table",
        }
    }
    fn decode<T: DeserializeOwned>(&self) -> Result<T, String> {
        // toml's owned Value is the deserializer; entries are small.
        T::deserialize(self.clone()).map_err(|e| e.message().trim().to_string())
    }
}

/// The type a field must have.
#[derive(Clone, Copy)]
enum Kind {
    Text,
    Number,
    /// `[a, b]`, two numbers.
    Pair,
    Path,
    Family,
    /// `bt601` or `bt709`.
    Matrix,
    /// `limited` or `full`.
    Range,
    /// A list of floor point tables.
    FloorPoints,
    /// A mount table.
    Mount,
}

/// One field of an entry: key, type, required.
type Field = (&'static str, Kind, bool);

const CAMERA_FIELDS: &[Field] = &[
    ("name", Kind::Text, true),
    ("video", Kind::Text, true),
    ("camera_info", Kind::Path, false),
    ("floor_points", Kind::FloorPoints, false),
    ("mount", Kind::Mount, false),
    ("time_offset_s", Kind::Number, false),
    ("colour_matrix", Kind::Matrix, false),
    ("colour_range", Kind::Range, false),
];
const FLOOR_POINT_FIELDS: &[Field] = &[("world", Kind::Pair, true), ("pixel", Kind::Pair, true)];
const MOUNT_FIELDS: &[Field] = &[("robot", Kind::Text, true), ("height", Kind::Number, true)];
const FLEET_FIELDS: &[Field] = &[
    ("id", Kind::Text, true),
    ("family", Kind::Family, true),
    // Required for the colour families; checked with the family.
    ("code", Kind::Text, false),
    ("s", Kind::Number, false),
    ("p", Kind::Number, false),
    ("h", Kind::Number, false),
    ("r", Kind::Number, false),
    ("tag_family", Kind::Text, false),
    ("tag_id", Kind::Number, false),
    ("dictionary", Kind::Text, false),
    ("text", Kind::Text, false),
    ("size", Kind::Number, false),
];
const BEACON_FIELDS: &[Field] = &[
    ("code", Kind::Text, true),
    ("x", Kind::Number, true),
    ("y", Kind::Number, true),
    ("z", Kind::Number, true),
    ("r", Kind::Number, true),
];

const TOP_LEVEL: &str = "top level";

/// Checks every entry's keys and field types, then deserialises.
fn from_tree<V: Tree>(tree: &V, rig: &Path) -> Result<RigFile, Error> {
    if tree.keys().is_none() {
        return Err(Error::RigSyntax {
            rig: rig.to_path_buf(),
            format: "JSON",
            line: None,
            column: None,
            reason: format!(
                "the top level is {}, need an object with a cameras list",
                tree.describe()
            ),
        });
    }
    let checker = Checker { rig };
    let Some(cameras) = tree.field("cameras") else {
        return Err(checker.field_error(TOP_LEVEL, "cameras", "missing (required)".into()));
    };
    let cameras = checker.list(cameras, TOP_LEVEL, "cameras", |i, camera: &V| {
        match camera.field("name").and_then(Tree::text) {
            Some(name) => format!("camera {name:?}"),
            None => format!("cameras[{i}]"),
        }
    })?;
    let fleet = match tree.field("fleet") {
        Some(fleet) => checker.list(fleet, TOP_LEVEL, "fleet", |i, robot: &V| {
            match robot.field("id").and_then(Tree::text) {
                Some(id) => format!("robot {id:?}"),
                None => format!("fleet[{i}]"),
            }
        })?,
        None => Vec::new(),
    };
    let beacons = match tree.field("beacons") {
        Some(beacons) => {
            checker.list(beacons, TOP_LEVEL, "beacons", |i, _: &V| format!("beacons[{i}]"))?
        }
        None => Vec::new(),
    };

    let mut file = RigFile {
        cameras: Vec::new(),
        fleet: Vec::new(),
        beacons: Vec::new(),
        fps: None,
        site: None,
    };
    for (entry, camera) in cameras {
        checker.entry(camera, CAMERA_FIELDS, &entry)?;
        file.cameras.push(checker.decode::<CameraEntry, V>(camera, &entry)?);
    }
    for (entry, robot) in fleet {
        checker.entry(robot, FLEET_FIELDS, &entry)?;
        file.fleet.push(checker.decode::<FleetEntry, V>(robot, &entry)?);
    }
    for (entry, beacon) in beacons {
        checker.entry(beacon, BEACON_FIELDS, &entry)?;
        file.beacons.push(checker.decode::<BeaconEntry, V>(beacon, &entry)?);
    }
    // rig.md: other top-level keys, the frame rate among them, are ignored;
    // so an fps that is not a number is ignored too rather than an error.
    file.fps = tree.field("fps").and_then(|fps| fps.decode::<f64>().ok());
    // The site section is read as it is written; nadir_pipeline::site checks it.
    if let Some(site) = tree.field("site") {
        file.site = Some(
            site.decode::<serde_json::Value>()
                .map_err(|reason| checker.field_error(TOP_LEVEL, "site", reason))?,
        );
    }
    Ok(file)
}

struct Checker<'a> {
    rig: &'a Path,
}

impl Checker<'_> {
    fn field_error(&self, entry: &str, field: &str, reason: String) -> Error {
        Error::RigField {
            rig: self.rig.to_path_buf(),
            entry: entry.to_string(),
            field: field.to_string(),
            reason,
        }
    }

    /// The tables of a list field, each with its label for messages.
    fn list<'v, V: Tree>(
        &self,
        value: &'v V,
        entry: &str,
        field: &str,
        label: impl Fn(usize, &V) -> String,
    ) -> Result<Vec<(String, &'v V)>, Error> {
        let items = value.items().ok_or_else(|| {
            self.field_error(
                entry,
                field,
                format!("need a list of tables, got {}", value.describe()),
            )
        })?;
        items
            .iter()
            .enumerate()
            .map(|(i, item)| match item.keys() {
                Some(_) => Ok((label(i, item), item)),
                None => Err(self.field_error(
                    entry,
                    &format!("{field}[{i}]"),
                    format!("need a table, got {}", item.describe()),
                )),
            })
            .collect()
    }

    /// Unknown keys first (a misspelt key also shows up as a missing one),
    /// then required fields, then each field's type.
    fn entry<V: Tree>(&self, value: &V, fields: &[Field], entry: &str) -> Result<(), Error> {
        let keys = value.keys().unwrap_or_default();
        if let Some(key) = keys.iter().find(|key| !fields.iter().any(|(name, ..)| name == *key)) {
            return Err(Error::UnknownRigKey {
                rig: self.rig.to_path_buf(),
                entry: entry.to_string(),
                key: key.to_string(),
                known: fields.iter().map(|(name, ..)| *name).collect::<Vec<_>>().join(", "),
            });
        }
        for &(name, kind, required) in fields {
            match value.field(name) {
                None if required => {
                    return Err(self.field_error(entry, name, "missing (required)".into()))
                }
                None => {}
                Some(field) => self.kind(field, kind, entry, name)?,
            }
        }
        Ok(())
    }

    fn kind<V: Tree>(&self, value: &V, kind: Kind, entry: &str, name: &str) -> Result<(), Error> {
        let checked = match kind {
            Kind::Text => value.decode::<String>().map(drop),
            Kind::Number => value.decode::<f64>().map(drop),
            Kind::Pair => value.decode::<[f64; 2]>().map(drop),
            Kind::Path => value.decode::<PathBuf>().map(drop),
            Kind::Family => value.decode::<MarkerFamily>().map(drop),
            Kind::Matrix => value.decode::<ColourMatrix>().map(drop),
            Kind::Range => value.decode::<ColourRange>().map(drop),
            Kind::FloorPoints => {
                let points =
                    self.list(value, entry, name, |i, _: &V| format!("{entry} {name}[{i}]"))?;
                for (label, point) in points {
                    self.entry(point, FLOOR_POINT_FIELDS, &label)?;
                }
                Ok(())
            }
            Kind::Mount => match value.keys() {
                Some(_) => return self.entry(value, MOUNT_FIELDS, &format!("{entry} {name}")),
                None => Err(format!("need a table, got {}", value.describe())),
            },
        };
        checked.map_err(|reason| self.field_error(entry, name, reason))
    }

    /// Deserialises an entry whose fields [`Checker::entry`] has checked.
    fn decode<T: DeserializeOwned, V: Tree>(&self, value: &V, entry: &str) -> Result<T, Error> {
        value.decode().map_err(|reason| self.field_error(entry, "(entry)", reason))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(name: &str, text: &str) -> Result<RigFile, Error> {
        parse_rig_text(text, Path::new(name))
    }

    const MINIMAL_JSON: &str = r#"{"cameras": [{"name": "cam0", "video": "cam0.mp4",
        "floor_points": [{"world": [0, 0], "pixel": [1, 2]}]}],
        "notes": {"anything": [1, 2, 3]}, "fps": "15/1"}"#;

    #[test]
    fn unknown_top_level_keys_and_odd_fps_are_ignored() {
        let file = parse("/r/rig.json", MINIMAL_JSON).unwrap();
        assert_eq!(file.cameras.len(), 1);
        assert_eq!(file.cameras[0].floor_points[0].pixel, [1.0, 2.0]);
        assert_eq!(file.fps, None);
    }

    #[test]
    fn format_follows_extension_then_content() {
        let toml = "[[cameras]]\nname = \"cam0\"\nvideo = \"v.mp4\"\n";
        assert_eq!(parse("/r/rig.TOML", toml).unwrap().cameras[0].name, "cam0");
        assert_eq!(parse("/r/rig.conf", toml).unwrap().cameras[0].name, "cam0");
        assert_eq!(parse("/r/rig", MINIMAL_JSON).unwrap().cameras[0].name, "cam0");
        // A .json file is JSON even when TOML would parse.
        let err = parse("/r/rig.json", toml).unwrap_err();
        assert!(matches!(err, Error::RigSyntax { format: "JSON", line: Some(1), .. }), "{err:?}");
    }

    #[test]
    fn toml_keeps_non_finite_numbers_for_validation() {
        let toml = "[[cameras]]\nname = \"c\"\nvideo = \"v\"\n\
                    floor_points = [{world = [nan, 0], pixel = [1, inf]}]\n";
        let file = parse("/r/rig.toml", toml).unwrap();
        assert!(file.cameras[0].floor_points[0].world[0].is_nan());
        assert_eq!(file.cameras[0].floor_points[0].pixel[1], f64::INFINITY);
    }

    #[test]
    fn line_column_counts_characters() {
        assert_eq!(line_column("ab\ncdé\nx", 0), (1, 1));
        assert_eq!(line_column("ab\ncdé\nx", 3), (2, 1));
        assert_eq!(line_column("ab\ncdé\nx", 8), (3, 1));
        assert_eq!(line_column("ab\ncdé\nx", 9), (3, 2));
        assert_eq!(line_column("ab\ncdé\nx", 7), (2, 4));
    }

    /// `name: file name, text => pattern, [words the message must contain]`.
    macro_rules! rejects {
        ($($test:ident: $file:expr, $text:expr => $variant:pat, [$($needle:expr),* $(,)?];)*) => {
            $(
                #[test]
                fn $test() {
                    let path = format!("/rigs/{}", $file);
                    let err = parse(&path, $text).unwrap_err();
                    assert!(matches!(err, $variant), "{err:?}");
                    let message = err.to_string();
                    for needle in [path.as_str(), $($needle),*] {
                        assert!(message.contains(needle), "{message:?} lacks {needle:?}");
                    }
                }
            )*
        };
    }

    rejects! {
        malformed_json_names_line_and_column: "rig.json", "{\n  \"cameras\": [\n    {\"name\": }\n]}"
            => Error::RigSyntax { format: "JSON", line: Some(3), column: Some(14), .. },
            ["malformed JSON", "line 3, column 14"];
        malformed_toml_names_line_and_column: "rig.toml", "[[cameras]]\nname = \"cam0\nvideo = 1\n"
            => Error::RigSyntax { format: "TOML", line: Some(2), .. },
            ["malformed TOML", "line 2, column"];
        json_top_level_must_be_an_object: "rig.json", "[1, 2]"
            => Error::RigSyntax { line: None, .. }, ["a list", "cameras"];
        neither_json_nor_toml: "rig.yaml", "cameras:\n  - name: cam0\n"
            => Error::UnknownRigFormat { .. }, ["\"yaml\"", ".json", ".toml"];
        missing_cameras: "rig.json", r#"{"fleet": []}"#
            => Error::RigField { .. }, ["top level", "\"cameras\"", "missing"];
        cameras_not_a_list: "rig.json", r#"{"cameras": {"name": "cam0"}}"#
            => Error::RigField { .. }, ["\"cameras\"", "an object"];
        camera_not_a_table: "rig.json", r#"{"cameras": ["cam0"]}"#
            => Error::RigField { .. }, ["\"cameras[0]\"", "a string"];
        unknown_camera_key: "rig.json",
            r#"{"cameras": [{"name": "cam0", "video": "v", "camera_inf": "c.yaml"}]}"#
            => Error::UnknownRigKey { .. }, ["camera \"cam0\"", "\"camera_inf\"", "camera_info"];
        unknown_key_in_unnamed_camera: "rig.json", r#"{"cameras": [{"video": "v", "nmae": "c"}]}"#
            => Error::UnknownRigKey { .. }, ["cameras[0]", "\"nmae\""];
        unknown_floor_point_key: "rig.json",
            r#"{"cameras": [{"name": "cam0", "video": "v",
                "floor_points": [{"world": [0, 0], "pixel": [0, 0]},
                                 {"world": [1, 0], "pixels": [0, 0]}]}]}"#
            => Error::UnknownRigKey { .. },
            ["camera \"cam0\" floor_points[1]", "\"pixels\"", "world, pixel"];
        unknown_mount_key: "rig.toml",
            "[[cameras]]\nname = \"up\"\nvideo = \"v\"\nmount = {robot = \"a\", hieght = 0.3}\n"
            => Error::UnknownRigKey { .. }, ["camera \"up\" mount", "\"hieght\""];
        unknown_fleet_key: "rig.json",
            r#"{"cameras": [{"name": "c", "video": "v"}],
                "fleet": [{"id": "amr-01", "family": "strip", "code": "RG", "radius": 0.1}]}"#
            => Error::UnknownRigKey { .. }, ["robot \"amr-01\"", "\"radius\""];
        unknown_beacon_key: "rig.toml",
            "[[cameras]]\nname = \"c\"\nvideo = \"v\"\n\
             [[beacons]]\ncode = \"RGB\"\nx = 0\ny = 0\nz = 3\nr = 0.1\nradius = 0.1\n"
            => Error::UnknownRigKey { .. }, ["beacons[0]", "\"radius\""];
        missing_video: "rig.json", r#"{"cameras": [{"name": "cam0"}]}"#
            => Error::RigField { .. }, ["camera \"cam0\"", "\"video\"", "missing"];
        mistyped_mount_height: "rig.json",
            r#"{"cameras": [{"name": "up", "video": "v", "mount": {"robot": "a", "height": "high"}}]}"#
            => Error::RigField { .. }, ["camera \"up\" mount", "\"height\"", "invalid type"];
        mistyped_floor_point: "rig.toml",
            "[[cameras]]\nname = \"cam0\"\nvideo = \"v\"\nfloor_points = [{world = [1, 2, 3], pixel = [0, 0]}]\n"
            => Error::RigField { .. }, ["camera \"cam0\" floor_points[0]", "\"world\"", "length"];
        unknown_family: "rig.json",
            r#"{"cameras": [{"name": "c", "video": "v"}],
                "fleet": [{"id": "amr-01", "family": "stripe", "code": "RG"}]}"#
            => Error::RigField { .. }, ["robot \"amr-01\"", "\"family\"", "stripe"];
        mount_not_a_table: "rig.json", r#"{"cameras": [{"name": "up", "video": "v", "mount": "amr-01"}]}"#
            => Error::RigField { .. }, ["camera \"up\"", "\"mount\"", "a string"];
    }
}
