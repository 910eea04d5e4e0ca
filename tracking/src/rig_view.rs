//! What the tracker needs to know of a rig: each camera's name and how it
//! sees the world, the fleet and the beacons.
//!
//! Blob tables name their camera by its index in [`RigView::cameras`],
//! which is the rig file's camera order when built with
//! [`RigView::from_rig`].

use nadir_stitching::rig::{Beacon, Mount, Rig, Robot};
use nadir_stitching::Intrinsics;

use crate::{CeilingCamera, Error};

/// How one camera sees the world.
#[derive(Debug, Clone, PartialEq)]
pub enum CameraMount {
    /// A fixed ceiling camera looking down, calibrated: it sees the robots'
    /// markers.
    Ceiling(CeilingCamera),
    /// A camera carried by a robot, looking up at the beacons (rig.md `mount`).
    Carried {
        /// The carrying robot's id.
        robot_id: String,
        /// Optical centre height above the floor, metres.
        height_m: f64,
        /// Its intrinsics.
        intrinsics: Intrinsics,
    },
}

/// One camera: its name (as written into pose lines) and mount.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraView {
    /// The rig's camera name.
    pub name: String,
    /// How it sees the world.
    pub mount: CameraMount,
}

/// The rig as the tracker sees it.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct RigView {
    /// Cameras; a blob table's `camera` indexes this list.
    pub cameras: Vec<CameraView>,
    /// The robots and their markers.
    pub fleet: Vec<Robot>,
    /// Fixed ceiling beacons.
    pub beacons: Vec<Beacon>,
}

impl RigView {
    /// The view of a validated rig, taking each ceiling camera's calibrated
    /// [`CeilingCamera`] from `calibrated` by name (the floor-fitting step
    /// makes them) and each carried camera's intrinsics from its camera_info.
    pub fn from_rig(rig: &Rig, calibrated: &[(String, CeilingCamera)]) -> Result<Self, Error> {
        let mut cameras = Vec::with_capacity(rig.cameras.len());
        for rig_camera in &rig.cameras {
            let mount = match &rig_camera.mount {
                Mount::Ceiling { .. } => {
                    let camera = calibrated
                        .iter()
                        .find(|(name, _)| *name == rig_camera.name)
                        .map(|(_, camera)| camera.clone())
                        .ok_or_else(|| Error::MissingCalibration {
                            camera: rig_camera.name.clone(),
                        })?;
                    CameraMount::Ceiling(camera)
                }
                Mount::Robot { robot_id, height_m } => CameraMount::Carried {
                    robot_id: robot_id.clone(),
                    height_m: *height_m,
                    intrinsics: rig_camera.intrinsics.clone().ok_or_else(|| {
                        Error::MissingIntrinsics { camera: rig_camera.name.clone() }
                    })?,
                },
            };
            cameras.push(CameraView { name: rig_camera.name.clone(), mount });
        }
        Ok(Self { cameras, fleet: rig.fleet.clone(), beacons: rig.beacons.clone() })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nadir_stitching::rig::RigCamera;
    use nadir_stitching::Camera;
    use nadir_stitching::{CameraPose, PlumbBob, WorldPoint};

    fn intrinsics() -> Intrinsics {
        Intrinsics {
            width: 320,
            height: 240,
            fx: 210.0,
            fy: 210.0,
            cx: 160.0,
            cy: 120.0,
            skew: 0.0,
            distortion: PlumbBob::NONE.into(),
        }
    }

    fn rig(carried_intrinsics: Option<Intrinsics>) -> Rig {
        let camera = |name: &str, mount: Mount, intrinsics: Option<Intrinsics>| RigCamera {
            name: name.into(),
            video: format!("{name}.mp4"),
            camera_info_path: None,
            intrinsics,
            mount,
            time_offset_s: 0.0,
            colour_matrix: None,
            colour_range: None,
        };
        Rig {
            path: "/rigs/rig.json".into(),
            cameras: vec![
                camera("cam0", Mount::Ceiling { floor_points: vec![] }, Some(intrinsics())),
                camera(
                    "up",
                    Mount::Robot { robot_id: "amr-01".into(), height_m: 0.3 },
                    carried_intrinsics,
                ),
            ],
            fleet: vec![],
            beacons: vec![],
        }
    }

    #[test]
    fn from_rig_takes_calibrated_cameras_by_name_in_rig_order() {
        let calibrated = Camera {
            intrinsics: intrinsics(),
            pose: CameraPose::looking_down(WorldPoint::new(1.0, 1.0, 2.0), 0.0),
        };
        let view = RigView::from_rig(
            &rig(Some(intrinsics())),
            &[("cam0".into(), calibrated.clone().into())],
        )
        .unwrap();
        assert_eq!(
            view.cameras[0],
            CameraView { name: "cam0".into(), mount: CameraMount::Ceiling(calibrated.into()) }
        );
        assert!(matches!(&view.cameras[1].mount, CameraMount::Carried { robot_id, height_m, .. }
            if robot_id == "amr-01" && *height_m == 0.3));
    }

    #[test]
    fn from_rig_names_the_camera_it_cannot_build() {
        let error = RigView::from_rig(&rig(Some(intrinsics())), &[]).unwrap_err();
        assert_eq!(error, Error::MissingCalibration { camera: "cam0".into() });
        let calibrated = Camera {
            intrinsics: intrinsics(),
            pose: CameraPose::looking_down(WorldPoint::new(0.0, 0.0, 2.0), 0.0),
        };
        let error =
            RigView::from_rig(&rig(None), &[("cam0".into(), calibrated.into())]).unwrap_err();
        assert!(error.to_string().contains("\"up\""), "{error}");
    }
}
