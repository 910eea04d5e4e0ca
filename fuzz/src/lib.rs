//! What nadir's fuzz targets share: the checks run on rig and camera_info
//! text, and blob tables built from arbitrary bytes for the strip and rings
//! decoders, fed through the public [`Tracker`] as the pipeline feeds it.
//!
//! A panic anywhere below is a finding: bad input must come back as an
//! error naming the field, never as a crash, a hang or a huge allocation.

use std::path::Path;

use arbitrary::Arbitrary;
use nadir_stitching::homography::Homography;
use nadir_stitching::rig::{Beacon, Colour, Marker, Robot};
use nadir_stitching::{
    Camera, CameraPose, FloorHomography, FloorPoint, Intrinsics, PlumbBob, Rig, RigFile, WorldPoint,
};
use nadir_tracking::inside_out::carried_camera_pose;
use nadir_tracking::synth::{paint_beacon, paint_marker, paint_plane_polygon, CellCanvas};
use nadir_tracking::{
    Blob, BlobTable, CameraMount, CameraView, CeilingCamera, FrameSet, RigView, Tracker,
    TrackerConfig,
};

// --- rig and camera_info text ---

/// Parses rig text as if read from `name` (the extension picks the format);
/// where it parses, the JSON the simulator would write must read back
/// equal, and validation must return, not panic.
pub fn check_rig_text(text: &str, name: &str) {
    let path = Path::new("/fuzz").join(name);
    let file = match RigFile::parse(text, &path) {
        Ok(file) => file,
        Err(error) => {
            let _ = error.to_string();
            return;
        }
    };
    // JSON has no NaN or infinity (to_json_pretty writes null), so only a
    // finite rig must survive the round trip.
    if all_finite(&file) {
        let json = file.to_json_pretty();
        let again = RigFile::parse(&json, Path::new("/fuzz/again.json"))
            .unwrap_or_else(|e| panic!("written rig does not read back: {e}\n{json}"));
        assert_eq!(again, file, "JSON round trip changed the rig\n{json}");
    }
    // camera_info names a file to open; the fuzzer must not read the
    // machine's files (or /dev/zero). camera_info parsing has its own target.
    let mut file = file;
    for camera in &mut file.cameras {
        camera.camera_info = None;
    }
    match Rig::from_file(file, &path) {
        Ok(rig) => {
            for robot in &rig.fleet {
                let _ = rig.robot_by_code(robot.marker.code());
            }
        }
        Err(error) => {
            let _ = error.to_string();
        }
    }
}

fn all_finite(file: &RigFile) -> bool {
    let cameras = file.cameras.iter().all(|camera| {
        camera.floor_points.iter().all(|p| p.world.iter().chain(&p.pixel).all(|v| v.is_finite()))
            && camera.mount.as_ref().is_none_or(|m| m.height.is_finite())
    });
    let fleet =
        file.fleet.iter().all(|r| [r.s, r.p, r.h, r.r].iter().flatten().all(|v| v.is_finite()));
    let beacons = file.beacons.iter().all(|b| [b.x, b.y, b.z, b.r].iter().all(|v| v.is_finite()));
    cameras && fleet && beacons && file.fps.is_none_or(f64::is_finite)
}

/// Parses camera_info YAML; what parses must write and read back equal and
/// undistort the image border without panicking.
pub fn check_camera_info(text: &str) {
    let intrinsics = match Intrinsics::from_camera_info_str(text) {
        Ok(intrinsics) => intrinsics,
        Err(_) => return,
    };
    let written = intrinsics.to_camera_info_string("fuzz");
    let again = Intrinsics::from_camera_info_str(&written)
        .unwrap_or_else(|e| panic!("written camera_info does not read back: {e}\n{written}"));
    assert_eq!(again, intrinsics, "camera_info round trip changed it\n{written}");
    let corner = nadir_stitching::PixelPoint::new(
        f64::from(intrinsics.width) - 1.0,
        f64::from(intrinsics.height) - 1.0,
    );
    let _ = intrinsics.distort_pixel(intrinsics.undistort_pixel(corner));
}

// --- blob tables ---

/// A palette colour.
#[derive(Arbitrary, Debug, Clone, Copy)]
pub enum ColourInput {
    R,
    Y,
    G,
    C,
    B,
    M,
}

impl From<ColourInput> for Colour {
    fn from(colour: ColourInput) -> Colour {
        match colour {
            ColourInput::R => Colour::Red,
            ColourInput::Y => Colour::Yellow,
            ColourInput::G => Colour::Green,
            ColourInput::C => Colour::Cyan,
            ColourInput::B => Colour::Blue,
            ColourInput::M => Colour::Magenta,
        }
    }
}

/// One blob: raw fields (mostly inconsistent, for [`BlobTable::check`]) or
/// accumulated from cells (consistent, so they reach the decoders).
#[derive(Arbitrary, Debug)]
pub enum BlobInput {
    /// Every field as given.
    Raw { class: ColourInput, area_px: u32, moments: [u64; 6], bbox: [u32; 4] },
    /// A filled rectangle of cells.
    Rect { class: ColourInput, i: u16, j: u16, w: u8, h: u8 },
    /// An annulus (a disc where `inner` is 0) of cells: rings-shaped.
    Ring { class: ColourInput, i: u16, j: u16, inner: u8, outer: u8 },
    /// Cells at offsets from (i, j).
    Cells { class: ColourInput, i: u16, j: u16, offsets: Vec<(u8, u8)> },
}

/// Most cells one generated blob has (keeps an input's run time short).
const MAX_SIDE_CELLS: u32 = 64;
/// Most blobs taken from one table input, beside the painted ones.
const MAX_BLOBS: usize = 256;

impl BlobInput {
    fn blob(&self, cell_size_px: u32) -> Option<Blob> {
        let cells: Vec<(u32, u32)> = match *self {
            BlobInput::Raw { class, area_px, moments: m, bbox } => {
                return Some(Blob {
                    class: class.into(),
                    area_px,
                    m00: m[0],
                    m10: m[1],
                    m01: m[2],
                    m20: m[3],
                    m11: m[4],
                    m02: m[5],
                    bbox: nadir_tracking::CellBox {
                        min_i: bbox[0],
                        min_j: bbox[1],
                        max_i: bbox[2],
                        max_j: bbox[3],
                    },
                    fine: Default::default(),
                });
            }
            BlobInput::Rect { i, j, w, h, .. } => {
                let (w, h) = (u32::from(w) % MAX_SIDE_CELLS + 1, u32::from(h) % MAX_SIDE_CELLS + 1);
                let (i, j) = (u32::from(i), u32::from(j));
                (j..j + h).flat_map(|y| (i..i + w).map(move |x| (x, y))).collect()
            }
            BlobInput::Ring { i, j, inner, outer, .. } => {
                let outer = i64::from(u32::from(outer) % (MAX_SIDE_CELLS / 2) + 1);
                let inner = i64::from(inner) % outer;
                let (ci, cj) = (i64::from(i) + outer, i64::from(j) + outer);
                let mut cells = Vec::new();
                for dy in -outer..=outer {
                    for dx in -outer..=outer {
                        let d2 = dx * dx + dy * dy;
                        if d2 >= inner * inner && d2 < outer * outer {
                            cells.push(((ci + dx) as u32, (cj + dy) as u32));
                        }
                    }
                }
                cells
            }
            BlobInput::Cells { i, j, ref offsets, .. } => {
                let mut cells: Vec<(u32, u32)> = offsets
                    .iter()
                    .take(MAX_BLOBS)
                    .map(|&(di, dj)| (u32::from(i) + u32::from(di), u32::from(j) + u32::from(dj)))
                    .collect();
                // Each cell once, as the detection stage counts them.
                cells.sort_unstable();
                cells.dedup();
                cells
            }
        };
        let class = match *self {
            BlobInput::Raw { class, .. }
            | BlobInput::Rect { class, .. }
            | BlobInput::Ring { class, .. }
            | BlobInput::Cells { class, .. } => class,
        };
        Blob::from_cells(class.into(), cell_size_px, &cells)
    }
}

/// Something painted through a camera model onto the table's cell grid, so
/// that tables hold markers the decoders can actually read.
#[derive(Arbitrary, Debug)]
pub enum PaintInput {
    /// A fleet robot's marker at (x, y) millimetres, heading in milliradians.
    Marker { robot: u8, x_mm: i16, y_mm: i16, heading_mrad: i16 },
    /// A flat polygon (corners in millimetres) at a height, in a colour or
    /// black.
    Polygon { class: Option<ColourInput>, height_cm: u8, corners: Vec<(i16, i16)> },
    /// A rig beacon (seen by a carried camera).
    Beacon { beacon: u8 },
}

/// The grid a table claims.
#[derive(Arbitrary, Debug)]
pub enum GridInput {
    /// The camera's own image at a small cell size (what a detection stage sends).
    Camera { cell_size_px: u8 },
    /// Anything.
    Any { cell_size_px: u32, width_cells: u32, height_cells: u32 },
}

/// One blob table.
#[derive(Arbitrary, Debug)]
pub struct TableInput {
    /// Camera index (mostly one of the rig's).
    pub camera: u8,
    /// A carried camera's robot pose for painting: x, y mm, heading mrad.
    pub carrier_pose: (i16, i16, i16),
    pub grid: GridInput,
    pub paint: Vec<PaintInput>,
    pub blobs: Vec<BlobInput>,
}

/// A frame set's time.
#[derive(Arbitrary, Debug)]
pub enum TimeInput {
    /// Milliseconds after the previous frame set.
    Step(u16),
    /// Any time at all (NaN, backwards).
    Raw(f64),
}

/// One frame set.
#[derive(Arbitrary, Debug)]
pub struct FrameInput {
    pub time: TimeInput,
    pub tables: Vec<TableInput>,
}

/// A run of frame sets through one tracker.
#[derive(Arbitrary, Debug)]
pub struct SessionInput {
    pub frames: Vec<FrameInput>,
}

/// Most frame sets, tables per frame set, and paint operations per table
/// taken from an input.
const MAX_FRAMES: usize = 6;
const MAX_TABLES: usize = 4;
const MAX_PAINT: usize = 16;

/// The rig a decoder target runs: its view, and per camera the model that
/// paints its tables (a carried camera's is placed per table).
pub struct FuzzRig {
    pub view: RigView,
    pub painters: Vec<Option<Camera>>,
}

/// A 320x240 ceiling camera, the size of the spec's example videos.
fn ceiling_camera(x_m: f64, yaw_rad: f64, distortion: PlumbBob) -> Camera {
    Camera {
        intrinsics: Intrinsics {
            width: 320,
            height: 240,
            fx: 210.0,
            fy: 210.0,
            cx: 159.5,
            cy: 119.5,
            skew: 0.0,
            distortion: distortion.into(),
        },
        pose: CameraPose::looking_down(WorldPoint::new(x_m, 0.0, 2.8), yaw_rad),
    }
}

/// The homography-only view of a distortion-free camera: H = K [r1 r2 t].
fn homography_of(camera: &Camera) -> CeilingCamera {
    let m = camera.pose.camera_from_world.to_homogeneous();
    let rt = nalgebra::Matrix3::from_columns(&[
        m.fixed_view::<3, 1>(0, 0).into_owned(),
        m.fixed_view::<3, 1>(0, 1).into_owned(),
        m.fixed_view::<3, 1>(0, 3).into_owned(),
    ]);
    let homography =
        FloorHomography::new(Homography::from_matrix(camera.intrinsics.k() * rt), None)
            .expect("a camera looking down has a regular floor homography");
    CeilingCamera::Homography { homography, image_size: None }
}

fn robot(id: &str, marker: Marker) -> Robot {
    Robot { id: id.into(), marker }
}

fn code(letters: &str) -> Vec<Colour> {
    letters.chars().map(|c| Colour::from_letter(c).expect("a palette letter")).collect()
}

fn strip(letters: &str, side_m: f64, pitch_m: f64, height_m: f64) -> Marker {
    Marker::Strip { code: code(letters), side_m, pitch_m, height_m }
}

fn rings(letters: &str, radius_m: f64, height_m: f64) -> Marker {
    Marker::Rings { code: code(letters), radius_m, height_m }
}

/// Two ceiling cameras, one posed with distortion and one homography-only
/// (it learns its image size from its first table), and `fleet`; with
/// `beacons`, a third camera carried by the fleet's first robot.
fn fuzz_rig(fleet: Vec<Robot>, beacons: Vec<Beacon>) -> FuzzRig {
    let posed = ceiling_camera(0.0, 0.3, PlumbBob { k1: -0.08, k2: 0.01, ..PlumbBob::NONE });
    let flat = ceiling_camera(1.6, 0.0, PlumbBob::NONE);
    let mut cameras = vec![
        CameraView { name: "posed".into(), mount: CameraMount::Ceiling(posed.clone().into()) },
        CameraView { name: "flat".into(), mount: CameraMount::Ceiling(homography_of(&flat)) },
    ];
    let mut painters = vec![Some(posed), Some(flat)];
    if !beacons.is_empty() {
        let mut intrinsics = ceiling_camera(0.0, 0.0, PlumbBob::NONE).intrinsics;
        intrinsics.fx = 160.0;
        intrinsics.fy = 160.0;
        cameras.push(CameraView {
            name: "up".into(),
            mount: CameraMount::Carried {
                robot_id: fleet[0].id.clone(),
                height_m: 0.4,
                intrinsics,
            },
        });
        painters.push(None);
    }
    FuzzRig { view: RigView { cameras, fleet, beacons }, painters }
}

/// Strip robots in two geometry groups; `RG` is held in `RGB`, so the
/// longer-code checks run.
pub fn strip_rig() -> FuzzRig {
    fuzz_rig(
        vec![
            robot("s2", strip("RG", 0.08, 0.08, 0.2)),
            robot("s3", strip("RGB", 0.08, 0.08, 0.2)),
            robot("s4", strip("YCMB", 0.08, 0.08, 0.2)),
            robot("tall", strip("CMY", 0.1, 0.12, 0.35)),
        ],
        Vec::new(),
    )
}

/// Rings robots (one carries an upward camera), a strip robot beside them,
/// and fixed beacons for the carried camera.
pub fn rings_rig() -> FuzzRig {
    let beacon = |letters: &str, x: f64, y: f64| Beacon {
        code: code(letters),
        centre: WorldPoint::new(x, y, 3.0),
        radius_m: 0.15,
    };
    fuzz_rig(
        vec![
            robot("carrier", rings("RGB", 0.1, 0.3)),
            robot("same-ends", rings("CMC", 0.1, 0.3)),
            robot("wide", rings("YBR", 0.15, 0.25)),
            robot("strip", strip("GM", 0.08, 0.08, 0.2)),
        ],
        vec![beacon("RGB", 0.0, 0.0), beacon("MYC", 1.0, 0.0), beacon("BCG", 0.0, 1.0)],
    )
}

impl FuzzRig {
    /// Feeds a session's frame sets to a fresh tracker; errors are fine,
    /// panics are findings.
    pub fn run(&self, session: &SessionInput) {
        let mut tracker = Tracker::new(self.view.clone(), TrackerConfig::default())
            .expect("the fuzz rig is valid");
        let mut t_s = 0.0;
        for (frame, input) in session.frames.iter().take(MAX_FRAMES).enumerate() {
            t_s = match input.time {
                TimeInput::Step(ms) => t_s + f64::from(ms) / 1000.0,
                TimeInput::Raw(t) => t,
            };
            let tables = input.tables.iter().take(MAX_TABLES).map(|t| self.table(t)).collect();
            let frame_set = FrameSet { t_s, frame: frame as u64, tables };
            match tracker.process(&frame_set) {
                Ok(lines) => {
                    for line in lines {
                        // A NaN would be written as null: the line contract breaks.
                        let finite = line.x_m.is_finite()
                            && line.y_m.is_finite()
                            && line.heading_rad.is_none_or(f64::is_finite);
                        assert!(finite, "pose line with a non-finite number: {line:?}");
                        serde_json::to_string(&line).expect("a pose line serialises");
                    }
                }
                Err(error) => {
                    let _ = error.to_string();
                }
            }
        }
    }

    fn table(&self, input: &TableInput) -> BlobTable {
        let cameras = self.painters.len();
        // Mostly a rig camera; now and then one past the end.
        let camera = usize::from(input.camera) % (cameras + 1);
        let cell_size_px = match input.grid {
            GridInput::Camera { cell_size_px } => u32::from(cell_size_px % 4 + 1),
            GridInput::Any { cell_size_px, .. } => cell_size_px.clamp(1, 8),
        };
        let mut canvas = CellCanvas::new(320, 240, cell_size_px);
        let painter = match self.painters.get(camera) {
            Some(Some(camera)) => Some(camera.clone()),
            Some(None) => {
                let (x, y, heading) = input.carrier_pose;
                let CameraMount::Carried { height_m, intrinsics, .. } =
                    &self.view.cameras[camera].mount
                else {
                    unreachable!("only carried cameras have no fixed painter")
                };
                Some(Camera {
                    intrinsics: intrinsics.clone(),
                    pose: carried_camera_pose(
                        FloorPoint::new(f64::from(x) / 1000.0, f64::from(y) / 1000.0),
                        f64::from(heading) / 1000.0,
                        *height_m,
                    ),
                })
            }
            None => None,
        };
        if let Some(painter) = &painter {
            for paint in input.paint.iter().take(MAX_PAINT) {
                self.paint(&mut canvas, painter, paint);
            }
        }
        let mut table = canvas.blob_table(camera);
        table.blobs.extend(input.blobs.iter().take(MAX_BLOBS).filter_map(|b| b.blob(cell_size_px)));
        if let GridInput::Any { cell_size_px, width_cells, height_cells } = input.grid {
            table.cell_size_px = cell_size_px;
            table.width_cells = width_cells;
            table.height_cells = height_cells;
        }
        table
    }

    fn paint(&self, canvas: &mut CellCanvas, camera: &Camera, paint: &PaintInput) {
        let mm = |v: i16| f64::from(v) / 1000.0;
        match paint {
            PaintInput::Marker { robot, x_mm, y_mm, heading_mrad } => {
                let fleet = &self.view.fleet;
                let marker = &fleet[usize::from(*robot) % fleet.len()].marker;
                let centre = FloorPoint::new(mm(*x_mm), mm(*y_mm));
                paint_marker(canvas, camera, marker, centre, mm(*heading_mrad));
            }
            PaintInput::Polygon { class, height_cm, corners } => {
                let corners: Vec<FloorPoint> =
                    corners.iter().take(8).map(|&(x, y)| FloorPoint::new(mm(x), mm(y))).collect();
                let height_m = f64::from(*height_cm) / 100.0;
                paint_plane_polygon(canvas, camera, &corners, height_m, class.map(Colour::from));
            }
            PaintInput::Beacon { beacon } => {
                let beacons = &self.view.beacons;
                if !beacons.is_empty() {
                    paint_beacon(canvas, camera, &beacons[usize::from(*beacon) % beacons.len()]);
                }
            }
        }
    }
}
