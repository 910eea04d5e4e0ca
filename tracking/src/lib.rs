//! The CPU stage of nadir: from colour blobs to robot poses.
//!
//! Feed a [`Tracker`] one [`FrameSet`] per timestamp (per camera a
//! [`BlobTable`], the contract with the detection stage: see [`blob`]) and
//! get one [`PoseLine`] per track (markers.md, "Pose output"). It decodes
//! colour-code strips and rings markers (strip.rs, rings.rs), takes the
//! printed tags the detection stage decoded ([`TagSighting`], printed.rs),
//! carries them
//! onto the plane of each marker through the calibrated camera model
//! (observe.rs), fuses the cameras that see one robot (fusion.rs), follows
//! each robot with a constant-velocity Kalman filter (kalman.rs), keeps
//! robots across seams and borders by matching undecodable blobs to
//! tracks with a global assignment (fragments.rs, assign.rs), coasts
//! through gaps, and localises robots that carry an upward camera from the
//! rig's beacons ([`inside_out`]). The lifecycle of tracks is written down
//! at [`Tracker`].
//!
//! No threads, no GPU, no video: a frame set in, lines out. [`synth`]
//! makes blob tables from rendered geometry for tests and benches.
//!
//! ```
//! use nadir_stitching::rig::{Colour, Marker, Robot};
//! use nadir_stitching::{Camera, CameraPose, FloorPoint, Intrinsics, PlumbBob, WorldPoint};
//! use nadir_tracking::synth::{paint_marker, CellCanvas};
//! use nadir_tracking::{CameraMount, CameraView, FrameSet, RigView, Tracker, TrackerConfig};
//!
//! let camera = Camera {
//!     intrinsics: Intrinsics {
//!         width: 640, height: 480, fx: 420.0, fy: 420.0, cx: 320.0, cy: 240.0,
//!         skew: 0.0, distortion: PlumbBob::NONE.into(),
//!     },
//!     pose: CameraPose::looking_down(WorldPoint::new(1.0, 1.0, 2.8), 0.0),
//! };
//! let marker = Marker::Strip {
//!     code: vec![Colour::Red, Colour::Green, Colour::Blue],
//!     side_m: 0.08, pitch_m: 0.08, height_m: 0.20,
//! };
//! let rig = RigView {
//!     cameras: vec![CameraView { name: "cam0".into(), mount: CameraMount::Ceiling(camera.clone().into()) }],
//!     fleet: vec![Robot { id: "amr-01".into(), marker: marker.clone() }],
//!     beacons: vec![],
//! };
//! let mut tracker = Tracker::new(rig, TrackerConfig::default())?;
//!
//! // Render the robot at (1.2, 0.8) heading 1 rad into camera 0's blob table.
//! let mut canvas = CellCanvas::for_camera(&camera, 2);
//! paint_marker(&mut canvas, &camera, &marker, FloorPoint::new(1.2, 0.8), 1.0);
//! let frame_set = FrameSet { t_s: 0.0, frame: 0, tables: vec![canvas.blob_table(0)] };
//!
//! let lines = tracker.process(&frame_set)?;
//! assert_eq!(lines.len(), 1);
//! assert_eq!(lines[0].id.as_deref(), Some("amr-01"));
//! assert_eq!(lines[0].code.as_deref(), Some("RGB"));
//! assert!((lines[0].x_m - 1.2).abs() < 0.005 && (lines[0].y_m - 0.8).abs() < 0.005);
//! assert!((lines[0].heading_rad.unwrap() - 1.0).abs() < 0.05);
//! assert_eq!(lines[0].cameras, ["cam0"]);
//! # Ok::<(), nadir_tracking::Error>(())
//! ```
#![deny(missing_docs)]

mod assign;
pub mod blob;
mod ceiling;
mod clipped;
mod error;
mod fleet;
mod fragments;
mod fusion;
pub mod inside_out;
mod kalman;
mod observe;
mod pose;
mod printed;
mod rig_view;
mod rings;
mod scatter;
mod strip;
#[cfg(any(test, feature = "testkit"))]
pub mod synth;
mod tracker;

pub use blob::{Blob, BlobTable, CellBox, PixelMoments};
pub use ceiling::CeilingCamera;
pub use error::Error;
pub use kalman::wrap_angle;
pub use pose::PoseLine;
pub use printed::{print_corners, TagSighting, SIZE_TOLERANCE as TAG_SIZE_TOLERANCE};
pub use rig_view::{CameraMount, CameraView, RigView};
pub use strip::DecoderTolerances;
pub use tracker::{FrameSet, Tracker, TrackerConfig, MAX_CAPTURE_LEAD_S};
