//! The three lens models against OpenCV, and each through the camera
//! model's pixel -> plane -> pixel round trip over the whole image.
//!
//! Reference pixels: OpenCV 5.1.0 (opencv-python-headless 5.1.0.95, numpy
//! 2.4.6) projecting the world points below, printed by
//! `stitching/tests/data/lens_reference.py` (not run by CI; its docstring
//! says how to run it): `cv2.projectPoints(world, rvec, tvec, K, D)` for
//! plumb_bob (D = k1, k2, p1, p2, k3) and rational_polynomial (D = k1, k2,
//! p1, p2, k3, k4, k5, k6), `cv2.fisheye.projectPoints(world, rvec, tvec, K,
//! D)` for equidistant (D = k1..k4, alpha 0). The constants are that
//! script's output, pasted unchanged.

use nadir_stitching::{
    Camera, CameraPose, Distortion, FloorPoint, Intrinsics, PixelPoint, WorldPoint,
};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};

struct Reference {
    size_px: [u32; 2],
    /// fx, fy, cx, cy.
    k: [f64; 4],
    model: &'static str,
    coefficients: &'static [f64],
    /// OpenCV's pose: camera = R(rvec) world + tvec.
    rvec: [f64; 3],
    tvec: [f64; 3],
    /// World point (metres) and the pixel OpenCV projects it to.
    points: &'static [([f64; 3], [f64; 2])],
}

impl Reference {
    fn intrinsics(&self) -> Intrinsics {
        let [fx, fy, cx, cy] = self.k;
        Intrinsics {
            width: self.size_px[0],
            height: self.size_px[1],
            fx,
            fy,
            cx,
            cy,
            skew: 0.0,
            distortion: Distortion::from_ros(self.model, Some(self.coefficients)).unwrap(),
        }
    }

    fn camera(&self) -> Camera {
        let [rx, ry, rz] = self.rvec;
        let [tx, ty, tz] = self.tvec;
        Camera {
            intrinsics: self.intrinsics(),
            pose: CameraPose {
                camera_from_world: Isometry3::from_parts(
                    Translation3::new(tx, ty, tz),
                    UnitQuaternion::from_scaled_axis(Vector3::new(rx, ry, rz)),
                ),
            },
        }
    }
}

const PLUMB_BOB: Reference = Reference {
    size_px: [1280, 720],
    k: [700.5, 702.25, 641.3, 358.2],
    model: "plumb_bob",
    coefficients: &[-0.3, 0.09, 0.001, -0.0007, -0.01],
    rvec: [3.05, 0.04, -0.3],
    tvec: [-2.1, 1.3, 2.9],
    points: &[
        // 0 degrees off axis
        (
            [2.035129359828345, 1.3659415921648124, -0.3040592961231944],
            [641.3000000000003, 358.20000000000005],
        ),
        // 1e-07 degrees off axis
        (
            [2.035129364041422, 1.3659415895590654, -0.3040592971616512],
            [641.3000010253618, 358.2000006675409],
        ),
        // 10 degrees off axis
        (
            [1.4889314032440986, 1.549835239635677, -0.3855294765062145],
            [526.2763149070435, 316.25761069737433],
        ),
        // 25 degrees off axis
        (
            [2.395517800917441, 0.03857329326059676, -0.578283764541845],
            [720.6342020921032, 655.5705589574709],
        ),
        // 35 degrees off axis
        (
            [3.937019289821895, 2.658122890933302, -1.0983145961380076],
            [1011.3924355772263, 144.19838828994867],
        ),
        // 42 degrees off axis
        (
            [-0.8243569074290227, -0.2917873959585156, -0.5729469128432811],
            [197.03516709027116, 615.6764442358023],
        ),
        // 46 degrees off axis
        (
            [-1.5507131683240143, 3.7015424286767824, -0.5361596801074201],
            [183.557335410412, 38.00655775594856],
        ),
    ],
};
const RATIONAL_POLYNOMIAL: Reference = Reference {
    size_px: [1280, 960],
    k: [640.25, 639.5, 643.7, 476.1],
    model: "rational_polynomial",
    coefficients: &[0.6, 0.05, 0.0008, -0.0004, 0.0015, 0.95, 0.15, 0.006],
    rvec: [3.0, -0.05, 0.7],
    tvec: [1.2, -0.4, 2.6],
    points: &[
        // 0 degrees off axis
        (
            [-1.0827207109288448, -0.3446527790526441, -0.5558150088087086],
            [643.7000000000003, 476.1],
        ),
        // 1e-07 degrees off axis
        (
            [-1.0827207094617437, -0.3446527748688885, -0.5558150078412681],
            [643.7000003821897, 476.09999895117335],
        ),
        // 15 degrees off axis
        (
            [-0.43347174291165697, -0.6171670381455703, -0.36188149594621305],
            [801.0136874185405, 533.3338429948678],
        ),
        // 35 degrees off axis
        (
            [-2.141441596068471, -1.9144768148304323, -1.7290392913139339],
            [392.67944003129867, 775.005586487902],
        ),
        // 50 degrees off axis
        (
            [-1.8440649571164767, 4.270458395411587, -2.23078658872034],
            [452.3387310922768, -47.320089322341346],
        ),
        // 60 degrees off axis
        (
            [4.244581022291378, 7.366938698050087, -0.37914261847770336],
            [981.48026789821, -108.06162079592286],
        ),
        // 68 degrees off axis
        (
            [13.4105632845786, -10.675087683003595, 1.1065704418478273],
            [1290.3939139135073, 932.6208585782178],
        ),
    ],
};
const EQUIDISTANT: Reference = Reference {
    size_px: [1280, 960],
    k: [611.4, 610.9, 642.3, 477.8],
    model: "equidistant",
    coefficients: &[0.021, -0.0074, 0.0011, -0.00013],
    rvec: [3.1, 0.02, -1.2],
    tvec: [0.5, 2.2, 2.5],
    points: &[
        // 0 degrees off axis
        (
            [-0.5394454069321287, 2.190473342757917, -0.028726078862034155],
            [642.3, 477.8000000000001],
        ),
        // 1e-07 degrees off axis
        (
            [-0.5394454082599894, 2.190473339161025, -0.02872607677930955],
            [642.2999994664528, 477.8000009233751],
        ),
        // 20 degrees off axis
        (
            [-0.21081223408190697, 2.8011996419542675, -0.7531234154875257],
            [793.5797862361685, 326.64392965051456],
        ),
        // 45 degrees off axis
        (
            [-0.49106630043157096, -1.4055364930205083, -0.5911962763294417],
            [726.5498637088228, 955.213973938768],
        ),
        // 60 degrees off axis
        (
            [-8.414365967035833, 0.7418036649431037, 4.110957766147848],
            [2.064847324772927, 590.5984099136526],
        ),
        // 70 degrees off axis
        (
            [-13.528850245236606, 18.138047555658204, 1.4735545314035754],
            [206.20112942054953, -144.5043986643887],
        ),
        // 75 degrees off axis
        (
            [17.00767131045053, -23.45022412871016, -19.953533983075893],
            [1266.82736172057, 1001.4121209154407],
        ),
        // 85 degrees off axis
        (
            [-34.57448347471076, -309.128645760353, 70.6735458038303],
            [481.79533319246593, 1387.3227866615307],
        ),
    ],
};

const ALL: [&Reference; 3] = [&PLUMB_BOB, &RATIONAL_POLYNOMIAL, &EQUIDISTANT];

#[test]
fn every_model_projects_as_opencv_does() {
    for reference in ALL {
        let camera = reference.camera();
        assert_eq!(camera.intrinsics.distortion.model_name(), reference.model);
        for (i, &([x, y, z], [u, v])) in reference.points.iter().enumerate() {
            let pixel = camera.world_to_pixel(WorldPoint(Point3::new(x, y, z))).unwrap();
            let error_px = (pixel.0.x - u).hypot(pixel.0.y - v);
            eprintln!("{} point {i}: {error_px:.2e} px from OpenCV", reference.model);
            assert!(error_px < 1e-6, "{} point {i}: {pixel:?} vs ({u}, {v})", reference.model);
        }
    }
}

#[test]
fn every_model_undistorts_the_reference_pixels_back_to_their_rays() {
    for reference in ALL {
        let camera = reference.camera();
        for (i, &([x, y, z], [u, v])) in reference.points.iter().enumerate() {
            let ray = camera.ray_in_world(PixelPoint::new(u, v));
            let want = (Point3::new(x, y, z) - camera.pose.centre_in_world().0).normalize();
            let angle_rad = ray.angle(&want);
            assert!(
                angle_rad < 1e-9,
                "{} point {i}: ray off by {angle_rad:e} rad",
                reference.model
            );
        }
    }
}

/// Worst pixel -> plane -> pixel error over every 4th pixel of the image,
/// its last row and column and the outer pixel edges, on the floor and at
/// a marker height of 0.2 m, for a ceiling camera 2.8 m up, slightly
/// tilted.
fn worst_round_trip_px(intrinsics: &Intrinsics) -> f64 {
    let camera = Camera {
        intrinsics: intrinsics.clone(),
        pose: CameraPose::looking_down_tilted(WorldPoint::new(1.0, 2.0, 2.8), 0.3, 0.03, -0.02),
    };
    let (w, h) = (intrinsics.width as f64, intrinsics.height as f64);
    let axis = |n: f64| {
        let mut values: Vec<f64> = (0..n as usize).step_by(4).map(|i| i as f64).collect();
        values.extend([-0.5, n - 1.0, n - 0.5]);
        values
    };
    let mut worst: f64 = 0.0;
    for v in axis(h) {
        for u in axis(w) {
            let pixel = PixelPoint::new(u, v);
            for height_m in [0.0, 0.2] {
                let floor: FloorPoint = camera.pixel_to_plane(pixel, height_m).unwrap();
                let back = camera.plane_to_pixel(floor, height_m).unwrap();
                worst = worst.max((back.0 - pixel.0).norm());
            }
        }
    }
    worst
}

#[test]
fn pixel_to_floor_to_pixel_round_trips_over_the_whole_image_for_every_model() {
    for reference in ALL {
        let intrinsics = reference.intrinsics();
        assert_eq!(intrinsics.lens_domain_problem(), None, "{}", reference.model);
        let worst = worst_round_trip_px(&intrinsics);
        eprintln!("{}: worst pixel -> plane -> pixel error {worst:.2e} px", reference.model);
        assert!(worst < 0.01, "{}: {worst} px", reference.model);
    }
}

#[test]
fn the_fisheye_reference_lens_sees_about_150_degrees_across_its_diagonal() {
    let intrinsics = EQUIDISTANT.intrinsics();
    let off_axis_deg = |u: f64, v: f64| {
        let n = intrinsics.pixel_to_normalized(PixelPoint::new(u, v)).0;
        n.coords.norm().atan().to_degrees()
    };
    let diagonal_deg = off_axis_deg(-0.5, -0.5) + off_axis_deg(1279.5, 959.5);
    let horizontal_deg = off_axis_deg(-0.5, 477.8) + off_axis_deg(1279.5, 477.8);
    eprintln!("fisheye reference: {diagonal_deg:.1} deg diagonal, {horizontal_deg:.1} deg across");
    assert!((140.0..155.0).contains(&diagonal_deg), "{diagonal_deg}");
}
