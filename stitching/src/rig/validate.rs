//! [`RigFile`] to [`Rig`]: every rule of the module doc of [`crate::rig`],
//! checked in file order (fleet, beacons, then cameras), the first broken
//! rule returned.

use std::path::{Path, PathBuf};

use super::{
    AprilFamily, ArucoDictionary, Beacon, BeaconEntry, CameraEntry, Colour, FleetEntry,
    FloorReference, Marker, MarkerFamily, Mount, Rig, RigCamera, RigFile, Robot, TagCode,
    DEFAULT_MARKER_HEIGHT_M, DEFAULT_PRINTED_TAG_SIZE_M, DEFAULT_RING_RADIUS_M, DEFAULT_TAG_SIDE_M,
};
use crate::camera::Intrinsics;
use crate::points::{FloorPoint, PixelPoint, WorldPoint};
use crate::Error;

/// Smallest allowed ratio of the centred floor points' singular values
/// (spread across the best-fit line over spread along it).
pub(super) const MIN_FLOOR_SPREAD_RATIO: f64 = 1e-3;

pub(super) fn validate(file: RigFile, rig_path: &Path) -> Result<Rig, Error> {
    let check = Check { rig: rig_path };
    let fleet = check.fleet(&file.fleet)?;
    let beacons = file
        .beacons
        .iter()
        .enumerate()
        .map(|(index, beacon)| check.beacon(index, beacon))
        .collect::<Result<Vec<_>, _>>()?;
    if file.cameras.is_empty() {
        return Err(Error::NoCameras { rig: rig_path.to_path_buf() });
    }
    let mut cameras: Vec<RigCamera> = Vec::with_capacity(file.cameras.len());
    for (index, entry) in file.cameras.iter().enumerate() {
        if entry.name.is_empty() {
            return Err(Error::EmptyRigField {
                rig: rig_path.to_path_buf(),
                entry: format!("cameras[{index}]"),
                field: "name",
            });
        }
        if cameras.iter().any(|camera| camera.name == entry.name) {
            return Err(Error::DuplicateCamera {
                rig: rig_path.to_path_buf(),
                camera: entry.name.clone(),
            });
        }
        cameras.push(check.camera(entry)?);
    }
    Ok(Rig { path: rig_path.to_path_buf(), cameras, fleet, beacons })
}

struct Check<'a> {
    rig: &'a Path,
}

impl Check<'_> {
    fn rig(&self) -> PathBuf {
        self.rig.to_path_buf()
    }

    fn folder(&self) -> &Path {
        self.rig.parent().unwrap_or(Path::new(""))
    }

    fn fleet(&self, entries: &[FleetEntry]) -> Result<Vec<Robot>, Error> {
        let mut fleet: Vec<Robot> = Vec::with_capacity(entries.len());
        for (index, entry) in entries.iter().enumerate() {
            if entry.id.is_empty() {
                return Err(Error::EmptyRigField {
                    rig: self.rig(),
                    entry: format!("fleet[{index}]"),
                    field: "id",
                });
            }
            if fleet.iter().any(|robot| robot.id == entry.id) {
                return Err(Error::DuplicateRobot { rig: self.rig(), robot: entry.id.clone() });
            }
            let robot = Robot { id: entry.id.clone(), marker: self.marker(entry)? };
            self.code_is_unique(&robot, &fleet)?;
            fleet.push(robot);
        }
        Ok(fleet)
    }

    fn marker(&self, entry: &FleetEntry) -> Result<Marker, Error> {
        let label = format!("robot {:?}", entry.id);
        let family_name = entry.family.name();
        let not_for = |field: &'static str| Error::FieldNotForFamily {
            rig: self.rig(),
            robot: entry.id.clone(),
            field,
            family: family_name,
        };
        let height_m = self.size(entry.h.unwrap_or(DEFAULT_MARKER_HEIGHT_M), &label, "h")?;
        let printed =
            matches!(entry.family, MarkerFamily::Apriltag | MarkerFamily::Aruco | MarkerFamily::Qr);
        // Fields of the other kind of marker are likely mistakes.
        let foreign: [(&'static str, bool); 9] = if printed {
            [
                ("code", entry.code.is_some()),
                ("s", entry.s.is_some()),
                ("p", entry.p.is_some()),
                ("r", entry.r.is_some()),
                (
                    "tag_family",
                    entry.tag_family.is_some() && entry.family != MarkerFamily::Apriltag,
                ),
                ("tag_id", entry.tag_id.is_some() && entry.family == MarkerFamily::Qr),
                ("dictionary", entry.dictionary.is_some() && entry.family != MarkerFamily::Aruco),
                ("text", entry.text.is_some() && entry.family != MarkerFamily::Qr),
                ("", false),
            ]
        } else {
            [
                ("tag_family", entry.tag_family.is_some()),
                ("tag_id", entry.tag_id.is_some()),
                ("dictionary", entry.dictionary.is_some()),
                ("text", entry.text.is_some()),
                ("size", entry.size.is_some()),
                ("r", entry.r.is_some() && entry.family == MarkerFamily::Strip),
                ("s", entry.s.is_some() && entry.family == MarkerFamily::Rings),
                ("p", entry.p.is_some() && entry.family == MarkerFamily::Rings),
                ("", false),
            ]
        };
        if let Some((field, _)) = foreign.iter().find(|(_, present)| *present) {
            return Err(not_for(field));
        }
        if printed {
            let tag = self.tag_code(entry)?;
            let size_m =
                self.size(entry.size.unwrap_or(DEFAULT_PRINTED_TAG_SIZE_M), &label, "size")?;
            return Ok(Marker::Tag { code: tag, size_m, height_m });
        }
        let Some(code_text) = &entry.code else {
            return Err(self.robot_field(
                entry,
                "code",
                format!("missing: a {family_name} marker needs its colour letters"),
            ));
        };
        let code = self.code(code_text, entry.family, &label)?;
        match entry.family {
            MarkerFamily::Strip => {
                if code.iter().eq(code.iter().rev()) {
                    return Err(Error::PalindromeCode {
                        rig: self.rig(),
                        robot: entry.id.clone(),
                        code: code_text.clone(),
                    });
                }
                let side_m = self.size(entry.s.unwrap_or(DEFAULT_TAG_SIDE_M), &label, "s")?;
                let pitch_m = self.size(entry.p.unwrap_or(side_m), &label, "p")?;
                if pitch_m < side_m {
                    return Err(Error::PitchBelowSide {
                        rig: self.rig(),
                        robot: entry.id.clone(),
                        pitch_m,
                        side_m,
                    });
                }
                Ok(Marker::Strip { code, side_m, pitch_m, height_m })
            }
            MarkerFamily::Rings => {
                let radius_m = self.size(entry.r.unwrap_or(DEFAULT_RING_RADIUS_M), &label, "r")?;
                Ok(Marker::Rings { code, radius_m, height_m })
            }
            MarkerFamily::Apriltag | MarkerFamily::Aruco | MarkerFamily::Qr => {
                unreachable!("printed tags returned above")
            }
        }
    }

    fn robot_field(&self, entry: &FleetEntry, field: &'static str, reason: String) -> Error {
        Error::RobotField { rig: self.rig(), robot: entry.id.clone(), field, reason }
    }

    /// A printed tag's code from its family's fields (markers.md, Printed tags).
    fn tag_code(&self, entry: &FleetEntry) -> Result<TagCode, Error> {
        let id_in = |count: u32, of: &str| -> Result<u32, Error> {
            let id = entry.tag_id.ok_or_else(|| {
                self.robot_field(entry, "tag_id", format!("missing: the tag's number in {of}"))
            })?;
            if id >= count {
                return Err(self.robot_field(
                    entry,
                    "tag_id",
                    format!(
                        "{id} is not in {of}, which numbers its {count} codes 0 to {}",
                        count - 1
                    ),
                ));
            }
            Ok(id)
        };
        match entry.family {
            MarkerFamily::Apriltag => {
                let names = AprilFamily::ALL.map(AprilFamily::name).join(", ");
                let name = entry.tag_family.as_deref().ok_or_else(|| {
                    self.robot_field(entry, "tag_family", format!("missing: one of {names}"))
                })?;
                let family = AprilFamily::from_name(name).ok_or_else(|| {
                    self.robot_field(entry, "tag_family", format!("{name:?} is not one of {names}"))
                })?;
                let id = id_in(family.codes(), &format!("family {name}"))?;
                Ok(TagCode::AprilTag { family, id })
            }
            MarkerFamily::Aruco => {
                let name = entry.dictionary.as_deref().ok_or_else(|| {
                    self.robot_field(entry, "dictionary", "missing: e.g. DICT_4X4_50".into())
                })?;
                let dictionary = ArucoDictionary::from_name(name).ok_or_else(|| {
                    self.robot_field(
                        entry,
                        "dictionary",
                        format!(
                            "{name:?} is not one nadir carries: DICT_{{4,5,6}}X{{4,5,6}}_{{50,100,250,1000}} \
                             (OpenCV's predefined names, e.g. DICT_4X4_50, DICT_6X6_250)"
                        ),
                    )
                })?;
                let id = id_in(dictionary.count, &format!("dictionary {name}"))?;
                Ok(TagCode::Aruco { dictionary, id })
            }
            MarkerFamily::Qr => match entry.text.as_deref() {
                None | Some("") => Err(self.robot_field(
                    entry,
                    "text",
                    "missing: the QR symbol's content, which is the robot's code".into(),
                )),
                Some(text) => Ok(TagCode::Qr { text: text.to_string() }),
            },
            MarkerFamily::Strip | MarkerFamily::Rings => unreachable!("printed families only"),
        }
    }

    /// Codes must tell robots apart from either end of a strip: no two
    /// robots share a code, and where either is a strip, neither code is the
    /// other's reverse. Two rings codes may be each other's reverse (rings
    /// read outside in, so they never flip).
    fn code_is_unique(&self, robot: &Robot, earlier: &[Robot]) -> Result<(), Error> {
        if let Some(tag) = robot.marker.tag() {
            if let Some(other) = earlier.iter().find(|other| other.marker.tag() == Some(tag)) {
                return Err(Error::DuplicateCode {
                    rig: self.rig(),
                    robot: robot.id.clone(),
                    code: robot.marker.code_string(),
                    other: other.id.clone(),
                });
            }
            return Ok(());
        }
        let code = robot.marker.code();
        for other in earlier.iter().filter(|other| other.marker.tag().is_none()) {
            let other_code = other.marker.code();
            if other_code == code {
                return Err(Error::DuplicateCode {
                    rig: self.rig(),
                    robot: robot.id.clone(),
                    code: robot.marker.code_string(),
                    other: other.id.clone(),
                });
            }
            let either_strip = robot.marker.family() == MarkerFamily::Strip
                || other.marker.family() == MarkerFamily::Strip;
            if either_strip && other_code.iter().eq(code.iter().rev()) {
                return Err(Error::ReversedCode {
                    rig: self.rig(),
                    robot: robot.id.clone(),
                    code: robot.marker.code_string(),
                    other: other.id.clone(),
                    other_code: other.marker.code_string(),
                });
            }
        }
        Ok(())
    }

    /// Letters, then length, then adjacent colours.
    fn code(&self, text: &str, family: MarkerFamily, entry: &str) -> Result<Vec<Colour>, Error> {
        let mut code = Vec::with_capacity(text.len());
        for (position, letter) in text.chars().enumerate() {
            let colour = Colour::from_letter(letter).ok_or_else(|| Error::BadCodeLetter {
                rig: self.rig(),
                entry: entry.to_string(),
                code: text.to_string(),
                letter,
                position,
            })?;
            code.push(colour);
        }
        let (family_name, lengths, need) = match family {
            MarkerFamily::Strip => ("strip", 2..=4, "2 to 4"),
            MarkerFamily::Rings => ("rings", 3..=3, "3"),
            MarkerFamily::Apriltag | MarkerFamily::Aruco | MarkerFamily::Qr => {
                unreachable!("printed tags have no colour code")
            }
        };
        if !lengths.contains(&code.len()) {
            return Err(Error::BadCodeLength {
                rig: self.rig(),
                entry: entry.to_string(),
                family: family_name,
                code: text.to_string(),
                got: code.len(),
                need,
            });
        }
        if let Some(position) = code.windows(2).position(|pair| pair[0] == pair[1]) {
            return Err(Error::AdjacentSameColour {
                rig: self.rig(),
                entry: entry.to_string(),
                code: text.to_string(),
                position,
                letter: code[position].letter(),
            });
        }
        Ok(code)
    }

    fn size(&self, value: f64, entry: &str, field: &'static str) -> Result<f64, Error> {
        if value.is_finite() && value > 0.0 {
            Ok(value)
        } else {
            Err(Error::NonPositiveSize { rig: self.rig(), entry: entry.to_string(), field, value })
        }
    }

    fn beacon(&self, index: usize, entry: &BeaconEntry) -> Result<Beacon, Error> {
        let label = format!("beacons[{index}]");
        let code = self.code(&entry.code, MarkerFamily::Rings, &label)?;
        for (field, value) in [("x", entry.x), ("y", entry.y), ("z", entry.z)] {
            if !value.is_finite() {
                return Err(Error::NonFiniteCoordinate {
                    rig: self.rig(),
                    entry: label,
                    field,
                    value,
                });
            }
        }
        let radius_m = self.size(entry.r, &label, "r")?;
        Ok(Beacon { code, centre: WorldPoint::new(entry.x, entry.y, entry.z), radius_m })
    }

    fn camera(&self, entry: &CameraEntry) -> Result<RigCamera, Error> {
        let camera = entry.name.clone();
        if entry.video.is_empty() {
            return Err(Error::EmptyRigField {
                rig: self.rig(),
                entry: format!("camera {camera:?}"),
                field: "video",
            });
        }
        let mount = match &entry.mount {
            Some(mount) => {
                if !entry.floor_points.is_empty() {
                    return Err(Error::MountWithFloorPoints {
                        rig: self.rig(),
                        camera,
                        robot: mount.robot.clone(),
                    });
                }
                // The robot need not be in the fleet (rig.md): one that
                // wears no marker is localised by its own camera alone.
                if mount.robot.trim().is_empty() {
                    return Err(Error::EmptyRigField {
                        rig: self.rig(),
                        entry: format!("camera {camera:?} mount"),
                        field: "robot",
                    });
                }
                let height_m =
                    self.size(mount.height, &format!("camera {camera:?} mount"), "height")?;
                if entry.camera_info.is_none() {
                    return Err(Error::MountWithoutCameraInfo { rig: self.rig(), camera });
                }
                Mount::Robot { robot_id: mount.robot.clone(), height_m }
            }
            None => Mount::Ceiling { floor_points: self.floor_points(entry)? },
        };
        let camera_info_path = entry.camera_info.as_ref().map(|path| self.folder().join(path));
        let intrinsics = match &camera_info_path {
            Some(path) => Some(Intrinsics::from_camera_info_file(path).map_err(|source| {
                Error::RigCameraInfo {
                    rig: self.rig(),
                    camera: camera.clone(),
                    source: Box::new(source),
                }
            })?),
            None => None,
        };
        if let (Some(intrinsics), Mount::Ceiling { floor_points }) = (&intrinsics, &mount) {
            if let Some(index) =
                floor_points.iter().position(|point| !intrinsics.contains(point.pixel))
            {
                let pixel = floor_points[index].pixel.0;
                return Err(Error::FloorPointOutsideImage {
                    rig: self.rig(),
                    camera,
                    index,
                    u: pixel.x,
                    v: pixel.y,
                    width: intrinsics.width,
                    height: intrinsics.height,
                });
            }
        }
        let time_offset_s = entry.time_offset_s.unwrap_or(0.0);
        if !time_offset_s.is_finite() {
            return Err(Error::NonFiniteCoordinate {
                rig: self.rig(),
                entry: format!("camera {camera:?}"),
                field: "time_offset_s",
                value: time_offset_s,
            });
        }
        Ok(RigCamera {
            video: self.video(&entry.video, &camera)?,
            name: camera,
            camera_info_path,
            intrinsics,
            mount,
            time_offset_s,
            colour_matrix: entry.colour_matrix,
            colour_range: entry.colour_range,
        })
    }

    /// URLs (`://`) and devices (`/dev/`) as written, paths against the
    /// rig's folder.
    fn video(&self, video: &str, camera: &str) -> Result<String, Error> {
        if super::is_live_source(video) {
            return Ok(video.to_string());
        }
        self.folder()
            .join(video)
            .into_os_string()
            .into_string()
            .map_err(|_| Error::VideoPathNotUtf8 { rig: self.rig(), camera: camera.to_string() })
    }

    fn floor_points(&self, entry: &CameraEntry) -> Result<Vec<FloorReference>, Error> {
        let camera = &entry.name;
        let points = &entry.floor_points;
        if points.is_empty() {
            return Err(Error::NoFloorPointsNorMount { rig: self.rig(), camera: camera.clone() });
        }
        if points.len() < 4 {
            return Err(Error::TooFewFloorPoints {
                rig: self.rig(),
                camera: camera.clone(),
                got: points.len(),
            });
        }
        for (index, point) in points.iter().enumerate() {
            for (field, values) in [("world", point.world), ("pixel", point.pixel)] {
                if !values.iter().all(|v| v.is_finite()) {
                    return Err(Error::NonFiniteFloorPoint {
                        rig: self.rig(),
                        camera: camera.clone(),
                        index,
                        field,
                    });
                }
            }
        }
        for field in ["world", "pixel"] {
            let ratio = spread_ratio(points.iter().map(|point| match field {
                "world" => point.world,
                _ => point.pixel,
            }));
            if ratio < MIN_FLOOR_SPREAD_RATIO {
                return Err(Error::CollinearFloorPoints {
                    rig: self.rig(),
                    camera: camera.clone(),
                    field,
                    ratio,
                });
            }
        }
        Ok(points
            .iter()
            .map(|point| FloorReference {
                world: FloorPoint::new(point.world[0], point.world[1]),
                pixel: PixelPoint::new(point.pixel[0], point.pixel[1]),
            })
            .collect())
    }
}

/// Smallest over largest singular value of the centred 2-D points: 0 when
/// they are collinear (or all coincide), 1 for an isotropic spread. Scale
/// free, so one threshold serves metres and pixels.
pub(super) fn spread_ratio(points: impl Iterator<Item = [f64; 2]> + Clone) -> f64 {
    let (count, sum_x, sum_y) =
        points.clone().fold((0.0, 0.0, 0.0), |(n, x, y), p| (n + 1.0, x + p[0], y + p[1]));
    if count == 0.0 {
        return 0.0;
    }
    let (mean_x, mean_y) = (sum_x / count, sum_y / count);
    // Scatter matrix [[a, b], [b, d]]; its eigenvalues are the squared
    // singular values of the centred points.
    let (a, b, d) = points.fold((0.0, 0.0, 0.0), |(a, b, d), p| {
        let (x, y) = (p[0] - mean_x, p[1] - mean_y);
        (a + x * x, b + x * y, d + y * y)
    });
    let largest = 0.5 * (a + d) + (0.25 * (a - d) * (a - d) + b * b).sqrt();
    if largest <= 0.0 {
        return 0.0;
    }
    // det / largest avoids the cancellation of the `- sqrt` root.
    let smallest = ((a * d - b * b) / largest).max(0.0);
    (smallest / largest).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rig::{FloorPointEntry, MountEntry};

    const RIG: &str = "/rigs/site/rig.json";

    fn example_camera_info() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/data/example/cam0.yaml")
    }

    fn ceiling_camera(name: &str) -> CameraEntry {
        let points = [
            ([0.0, 0.0], [10.0, 10.0]),
            ([2.0, 0.0], [300.0, 12.0]),
            ([2.0, 1.5], [305.0, 220.0]),
            ([0.0, 1.5], [8.0, 225.0]),
            ([1.0, 0.7], [150.0, 120.0]),
        ];
        CameraEntry {
            name: name.into(),
            video: format!("{name}.mp4"),
            camera_info: None,
            floor_points: points
                .iter()
                .map(|&(world, pixel)| FloorPointEntry { world, pixel })
                .collect(),
            mount: None,
            time_offset_s: None,
            colour_matrix: None,
            colour_range: None,
        }
    }

    fn strip(id: &str, code: &str) -> FleetEntry {
        FleetEntry { code: Some(code.into()), ..FleetEntry::new(id, MarkerFamily::Strip) }
    }

    fn rings(id: &str, code: &str) -> FleetEntry {
        FleetEntry { family: MarkerFamily::Rings, ..strip(id, code) }
    }

    /// A valid rig: two ceiling cameras, one carried camera, three robots, a beacon.
    fn base() -> RigFile {
        let up = CameraEntry {
            name: "up".into(),
            video: "/dev/video0".into(),
            camera_info: Some(example_camera_info()),
            floor_points: Vec::new(),
            mount: Some(MountEntry { robot: "amr-03".into(), height: 0.3 }),
            time_offset_s: None,
            colour_matrix: None,
            colour_range: None,
        };
        RigFile {
            cameras: vec![ceiling_camera("cam0"), ceiling_camera("cam1"), up],
            fleet: vec![strip("amr-01", "RGB"), strip("amr-02", "CM"), rings("amr-03", "RGR")],
            beacons: vec![BeaconEntry { code: "YBY".into(), x: 1.0, y: 2.0, z: 3.0, r: 0.1 }],
            fps: None,
            site: None,
        }
    }

    #[test]
    fn a_mounted_camera_may_carry_a_robot_that_is_not_in_the_fleet() {
        let mut file = base();
        file.cameras[2].mount.as_mut().unwrap().robot = "amr-99".into();
        let rig = validate(file, Path::new(RIG)).unwrap();
        assert!(
            matches!(&rig.cameras[2].mount, Mount::Robot { robot_id, .. } if robot_id == "amr-99")
        );
        assert!(rig.robot("amr-99").is_none());
    }

    #[test]
    fn base_rig_is_valid_with_defaults_and_resolved_paths() {
        let rig = validate(base(), Path::new(RIG)).unwrap();
        assert_eq!(rig.cameras[0].video, "/rigs/site/cam0.mp4");
        assert_eq!(rig.cameras[2].video, "/dev/video0");
        assert!(rig.cameras[2].intrinsics.is_some());
        assert_eq!(
            rig.fleet[0].marker,
            Marker::Strip {
                code: vec![Colour::Red, Colour::Green, Colour::Blue],
                side_m: 0.08,
                pitch_m: 0.08,
                height_m: 0.20
            }
        );
        assert_eq!(
            rig.fleet[2].marker,
            Marker::Rings {
                code: vec![Colour::Red, Colour::Green, Colour::Red],
                radius_m: DEFAULT_RING_RADIUS_M,
                height_m: 0.20
            }
        );
        assert_eq!(rig.cameras[2].mount, Mount::Robot { robot_id: "amr-03".into(), height_m: 0.3 });
        let mut file = base();
        file.cameras[2].video = "rtsp://10.0.0.5/stream".into();
        file.fleet[0].s = Some(0.05);
        let rig = validate(file, Path::new("rig.json")).unwrap();
        assert_eq!(rig.cameras[2].video, "rtsp://10.0.0.5/stream");
        assert_eq!(rig.cameras[0].video, "cam0.mp4");
        assert!(matches!(rig.fleet[0].marker, Marker::Strip { side_m: 0.05, pitch_m: 0.05, .. }));
    }

    #[test]
    fn spread_ratio_is_scale_free_and_zero_on_a_line() {
        let square = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]];
        assert!((spread_ratio(square.into_iter()) - 1.0).abs() < 1e-12);
        let scaled = square.map(|[x, y]| [1000.0 * x + 7.0, 1000.0 * y]);
        assert!((spread_ratio(scaled.into_iter()) - 1.0).abs() < 1e-12);
        let line = [[0.0, 0.0], [1.0, 2.0], [2.0, 4.0], [3.0, 6.0]];
        assert_eq!(spread_ratio(line.into_iter()), 0.0);
        // A 2 m by 1 mm rectangle: ratio 5e-4.
        let thin = [[0.0, 0.0], [2.0, 0.0], [2.0, 0.001], [0.0, 0.001]];
        assert!((spread_ratio(thin.into_iter()) - 5e-4).abs() < 1e-9);
    }

    /// How many strips of `length` tags one fleet can hold: every code with
    /// distinct adjacent colours offered in turn, kept where validation
    /// accepts it.
    fn strip_capacity(length: usize) -> usize {
        let check = Check { rig: Path::new(RIG) };
        let mut codes = vec![String::new()];
        for _ in 0..length {
            codes = codes
                .iter()
                .flat_map(|code| Colour::ALL.iter().map(move |c| format!("{code}{}", c.letter())))
                .collect();
        }
        let mut fleet: Vec<Robot> = Vec::new();
        for code in codes {
            let entry = strip(&format!("robot-{}", fleet.len()), &code);
            let Ok(marker) = check.marker(&entry) else { continue };
            let robot = Robot { id: entry.id, marker };
            if check.code_is_unique(&robot, &fleet).is_ok() {
                fleet.push(robot);
            }
        }
        fleet.len()
    }

    #[test]
    fn fleet_capacity_matches_markers_md() {
        assert_eq!([2, 3, 4].map(strip_capacity), [15, 60, 375]);
    }

    #[test]
    fn rings_codes_may_be_each_others_reverse_but_not_a_strips() {
        let mut file = base();
        // Rings RGB repeats amr-01's strip code exactly.
        file.fleet.push(rings("amr-04", "RGB"));
        assert!(matches!(validate(file.clone(), Path::new(RIG)), Err(Error::DuplicateCode { .. })));
        // Rings BGR is amr-01's strip RGB read from its rear.
        file.fleet[3].code = Some("BGR".into());
        assert!(matches!(validate(file.clone(), Path::new(RIG)), Err(Error::ReversedCode { .. })));
        // Two rings BGR and RGB never flip, so both may be registered.
        file.fleet[0].code = Some("RGY".into());
        file.fleet.push(rings("amr-05", "RGB"));
        let rig = validate(file, Path::new(RIG)).unwrap();
        assert_eq!(rig.fleet.len(), 5);
    }

    fn april(id: &str, family: &str, tag_id: u32) -> FleetEntry {
        FleetEntry {
            tag_family: Some(family.into()),
            tag_id: Some(tag_id),
            ..FleetEntry::new(id, MarkerFamily::Apriltag)
        }
    }

    #[test]
    fn printed_tags_mix_with_colour_markers() {
        let mut file = base();
        file.fleet.push(FleetEntry { size: Some(0.12), ..april("amr-09", "36h11", 9) });
        file.fleet.push(FleetEntry {
            dictionary: Some("DICT_4X4_50".into()),
            tag_id: Some(7),
            h: Some(0.3),
            ..FleetEntry::new("amr-10", MarkerFamily::Aruco)
        });
        file.fleet.push(FleetEntry {
            text: Some("forklift 2".into()),
            ..FleetEntry::new("amr-11", MarkerFamily::Qr)
        });
        let rig = validate(file, Path::new(RIG)).unwrap();
        let tag = |i: usize| (rig.fleet[i].marker.code_string(), rig.fleet[i].marker.family());
        assert_eq!(
            rig.fleet[3].marker,
            Marker::Tag {
                code: TagCode::AprilTag { family: AprilFamily::Tag36h11, id: 9 },
                size_m: 0.12,
                height_m: DEFAULT_MARKER_HEIGHT_M,
            }
        );
        assert_eq!(tag(3), ("36h11:9".to_string(), MarkerFamily::Apriltag));
        assert_eq!(tag(4), ("DICT_4X4_50:7".to_string(), MarkerFamily::Aruco));
        assert_eq!(tag(5), ("forklift 2".to_string(), MarkerFamily::Qr));
        assert!(matches!(rig.fleet[5].marker, Marker::Tag { size_m: 0.1, .. }));
        assert_eq!(rig.fleet[4].marker.height_m(), 0.3);
        // A colour code never matches a printed tag.
        assert_eq!(rig.robot_by_code(&[]), None);
    }

    #[test]
    fn printed_tag_fields_are_checked_naming_the_field() {
        let error = |entry: FleetEntry| {
            let mut file = base();
            file.fleet.push(entry);
            validate(file, Path::new(RIG)).unwrap_err().to_string()
        };
        let says = |message: String, words: &[&str]| {
            for word in words {
                assert!(message.contains(word), "{message:?} lacks {word:?}");
            }
        };
        says(
            error(april("amr-09", "36h12", 1)),
            &["amr-09", "\"tag_family\"", "36h11, 25h9, 16h5"],
        );
        says(
            error(april("amr-09", "16h5", 30)),
            &["\"tag_id\"", "30 is not in family 16h5", "0 to 29"],
        );
        says(
            error(FleetEntry { tag_id: None, ..april("amr-09", "36h11", 0) }),
            &["\"tag_id\"", "missing"],
        );
        says(
            error(FleetEntry { code: Some("RG".into()), ..april("amr-09", "36h11", 0) }),
            &["\"code\"", "apriltag"],
        );
        says(
            error(FleetEntry {
                dictionary: Some("DICT_ARUCO_ORIGINAL".into()),
                tag_id: Some(1),
                ..FleetEntry::new("amr-09", MarkerFamily::Aruco)
            }),
            &["\"dictionary\"", "DICT_ARUCO_ORIGINAL", "DICT_4X4_50"],
        );
        says(
            error(FleetEntry {
                dictionary: Some("DICT_4X4_50".into()),
                tag_id: Some(50),
                ..FleetEntry::new("amr-09", MarkerFamily::Aruco)
            }),
            &["50 is not in dictionary DICT_4X4_50"],
        );
        says(error(FleetEntry::new("amr-09", MarkerFamily::Qr)), &["\"text\"", "missing"]);
        says(
            error(FleetEntry { size: Some(-0.1), ..april("amr-09", "36h11", 0) }),
            &["amr-09", "size"],
        );
        says(
            error(FleetEntry { size: Some(0.1), ..strip("amr-09", "CY") }),
            &["\"size\"", "strip"],
        );
        says(error(FleetEntry::new("amr-09", MarkerFamily::Strip)), &["\"code\"", "missing"]);
        let mut file = base();
        file.fleet.push(april("amr-09", "36h11", 4));
        file.fleet.push(april("amr-10", "36h11", 4));
        says(
            validate(file, Path::new(RIG)).unwrap_err().to_string(),
            &["amr-10", "36h11:4", "amr-09"],
        );
    }

    fn write_temp(name: &str, text: &str) -> PathBuf {
        let dir =
            std::env::temp_dir().join(format!("nadir-rig-validate-{}-{name}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("bad.yaml");
        std::fs::write(&path, text).unwrap();
        path
    }

    /// `name: |file| edit => pattern, [words the message must contain]`;
    /// every message must also name the rig file.
    macro_rules! rejects {
        ($($test:ident: |$file:ident| $edit:expr => $variant:pat, [$($needle:expr),* $(,)?];)*) => {
            $(
                #[test]
                fn $test() {
                    let mut $file = base();
                    $edit;
                    let err = validate($file, Path::new(RIG)).unwrap_err();
                    assert!(matches!(err, $variant), "{err:?}");
                    let message = err.to_string();
                    for needle in [RIG, $($needle),*] {
                        assert!(message.contains(needle), "{message:?} lacks {needle:?}");
                    }
                }
            )*
        };
    }

    rejects! {
        no_cameras: |file| file.cameras.clear() => Error::NoCameras { .. }, ["no cameras"];
        empty_camera_name: |file| file.cameras[1].name.clear()
            => Error::EmptyRigField { field: "name", .. }, ["cameras[1]", "\"name\""];
        empty_video: |file| file.cameras[1].video.clear()
            => Error::EmptyRigField { field: "video", .. }, ["camera \"cam1\"", "\"video\""];
        duplicate_camera_names: |file| file.cameras[2] = ceiling_camera("cam0")
            => Error::DuplicateCamera { .. }, ["camera \"cam0\"", "twice"];
        too_few_floor_points: |file| file.cameras[1].floor_points.truncate(3)
            => Error::TooFewFloorPoints { got: 3, .. }, ["camera \"cam1\"", "3 floor points"];
        neither_floor_points_nor_mount: |file| file.cameras[1].floor_points.clear()
            => Error::NoFloorPointsNorMount { .. }, ["camera \"cam1\"", "floor_points", "mount"];
        collinear_world_points: |file| {
            for (i, point) in file.cameras[0].floor_points.iter_mut().enumerate() {
                point.world = [i as f64, 0.5 * i as f64 + 1e-6 * (i % 2) as f64];
            }
        } => Error::CollinearFloorPoints { field: "world", .. }, ["camera \"cam0\"", "collinear in world"];
        collinear_pixels: |file| {
            for (i, point) in file.cameras[0].floor_points.iter_mut().enumerate() {
                point.pixel = [100.0, 20.0 * i as f64];
            }
        } => Error::CollinearFloorPoints { field: "pixel", .. }, ["camera \"cam0\"", "collinear in pixel"];
        non_finite_world: |file| file.cameras[0].floor_points[2].world[1] = f64::NAN
            => Error::NonFiniteFloorPoint { index: 2, field: "world", .. },
            ["camera \"cam0\"", "floor_points[2].world"];
        non_finite_pixel: |file| file.cameras[1].floor_points[4].pixel[0] = f64::INFINITY
            => Error::NonFiniteFloorPoint { index: 4, field: "pixel", .. },
            ["camera \"cam1\"", "floor_points[4].pixel"];
        floor_point_outside_image: |file| {
            file.cameras[0].camera_info = Some(example_camera_info());
            file.cameras[0].floor_points[3].pixel = [8.0, 250.0];
        } => Error::FloorPointOutsideImage { index: 3, .. },
            ["camera \"cam0\"", "floor_points[3]", "320x240"];
        missing_camera_info: |file| file.cameras[1].camera_info = Some("nowhere/cam1.yaml".into())
            => Error::RigCameraInfo { .. }, ["camera \"cam1\"", "/rigs/site/nowhere/cam1.yaml"];
        malformed_camera_info: |file| file.cameras[1].camera_info = Some(write_temp("malformed", "image_width: [\n"))
            => Error::RigCameraInfo { .. }, ["camera \"cam1\"", "bad.yaml", "camera_info"];
        mount_with_floor_points: |file| file.cameras[2].floor_points = ceiling_camera("x").floor_points
            => Error::MountWithFloorPoints { .. }, ["camera \"up\"", "amr-03", "floor_points"];
        mount_robot_empty: |file| file.cameras[2].mount.as_mut().unwrap().robot = " ".into()
            => Error::EmptyRigField { field: "robot", .. }, ["camera \"up\" mount", "\"robot\""];
        mount_height_not_positive: |file| file.cameras[2].mount.as_mut().unwrap().height = 0.0
            => Error::NonPositiveSize { field: "height", .. }, ["camera \"up\" mount", "height = 0"];
        mount_without_camera_info: |file| file.cameras[2].camera_info = None
            => Error::MountWithoutCameraInfo { .. }, ["camera \"up\"", "camera_info"];
        empty_robot_id: |file| file.fleet[1].id.clear()
            => Error::EmptyRigField { field: "id", .. }, ["fleet[1]", "\"id\""];
        duplicate_robot_ids: |file| file.fleet[1].id = "amr-01".into()
            => Error::DuplicateRobot { .. }, ["robot \"amr-01\"", "twice"];
        duplicate_codes: |file| file.fleet[1].code = Some("RGB".into())
            => Error::DuplicateCode { .. }, ["robot \"amr-02\"", "\"RGB\"", "\"amr-01\""];
        reversed_code: |file| file.fleet[1].code = Some("BGR".into())
            => Error::ReversedCode { .. }, ["robot \"amr-02\"", "\"BGR\"", "\"amr-01\"", "backwards"];
        palindrome_code: |file| file.fleet[1].code = Some("CMC".into())
            => Error::PalindromeCode { .. }, ["robot \"amr-02\"", "\"CMC\"", "palindrome"];
        letter_outside_palette: |file| file.fleet[1].code = Some("CW".into())
            => Error::BadCodeLetter { letter: 'W', position: 1, .. }, ["robot \"amr-02\"", "'W'"];
        lowercase_letter: |file| file.fleet[1].code = Some("cm".into())
            => Error::BadCodeLetter { letter: 'c', position: 0, .. }, ["robot \"amr-02\"", "'c'"];
        strip_code_too_short: |file| file.fleet[1].code = Some("C".into())
            => Error::BadCodeLength { got: 1, .. }, ["robot \"amr-02\"", "strip", "2 to 4"];
        strip_code_too_long: |file| file.fleet[1].code = Some("CMCMC".into())
            => Error::BadCodeLength { got: 5, .. }, ["robot \"amr-02\"", "5 colours"];
        rings_code_not_three: |file| file.fleet[2].code = Some("RGBY".into())
            => Error::BadCodeLength { got: 4, .. }, ["robot \"amr-03\"", "rings", "need 3"];
        adjacent_tags_same_colour: |file| file.fleet[1].code = Some("CMMR".into())
            => Error::AdjacentSameColour { position: 1, letter: 'M', .. },
            ["robot \"amr-02\"", "\"CMMR\"", "colours 1 and 2"];
        adjacent_rings_same_colour: |file| file.fleet[2].code = Some("RRG".into())
            => Error::AdjacentSameColour { position: 0, .. }, ["robot \"amr-03\"", "colours 0 and 1"];
        negative_side: |file| file.fleet[0].s = Some(-0.08)
            => Error::NonPositiveSize { field: "s", .. }, ["robot \"amr-01\"", "s = -0.08"];
        nan_pitch: |file| file.fleet[0].p = Some(f64::NAN)
            => Error::NonPositiveSize { field: "p", .. }, ["robot \"amr-01\"", "p = NaN"];
        zero_height: |file| file.fleet[1].h = Some(0.0)
            => Error::NonPositiveSize { field: "h", .. }, ["robot \"amr-02\"", "h = 0"];
        infinite_radius: |file| file.fleet[2].r = Some(f64::INFINITY)
            => Error::NonPositiveSize { field: "r", .. }, ["robot \"amr-03\"", "r = inf"];
        pitch_below_side: |file| { file.fleet[0].s = Some(0.08); file.fleet[0].p = Some(0.05) }
            => Error::PitchBelowSide { .. }, ["robot \"amr-01\"", "p = 0.05", "s = 0.08"];
        pitch_below_default_side: |file| file.fleet[0].p = Some(0.079)
            => Error::PitchBelowSide { .. }, ["robot \"amr-01\"", "s = 0.08"];
        radius_on_a_strip: |file| file.fleet[0].r = Some(0.1)
            => Error::FieldNotForFamily { field: "r", .. }, ["robot \"amr-01\"", "\"r\"", "strip"];
        side_on_rings: |file| file.fleet[2].s = Some(0.1)
            => Error::FieldNotForFamily { field: "s", .. }, ["robot \"amr-03\"", "\"s\"", "rings"];
        beacon_code_letter: |file| file.beacons[0].code = "YBX".into()
            => Error::BadCodeLetter { .. }, ["beacons[0]", "'X'"];
        beacon_code_length: |file| file.beacons[0].code = "YB".into()
            => Error::BadCodeLength { got: 2, .. }, ["beacons[0]", "rings"];
        beacon_adjacent_colours: |file| file.beacons[0].code = "YBB".into()
            => Error::AdjacentSameColour { .. }, ["beacons[0]", "\"YBB\""];
        beacon_radius: |file| file.beacons[0].r = -1.0
            => Error::NonPositiveSize { field: "r", .. }, ["beacons[0]", "r = -1"];
        beacon_position_not_finite: |file| file.beacons[0].z = f64::NAN
            => Error::NonFiniteCoordinate { field: "z", .. }, ["beacons[0]", "z = NaN"];
    }
}
