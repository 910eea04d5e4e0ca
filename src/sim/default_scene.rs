//! The built-in default scene (`default_scene.toml`, compiled in): four
//! cameras in a 2x2 grid with ~20 % overlaps and one uncovered strip,
//! twelve robots. `nadir sim --write-default FILE` writes exactly this text.

use crate::sim::scene::{default_scene_origin, Scene};

/// The default scene's TOML text, comments included.
pub const DEFAULT_SCENE_TOML: &str = include_str!("default_scene.toml");

impl Scene {
    /// The built-in default scene.
    pub fn default_scene() -> Scene {
        // The text is part of the binary and covered by the tests below.
        Scene::from_toml_str(DEFAULT_SCENE_TOML, &default_scene_origin())
            .expect("the built-in default scene is valid")
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::model::SimModel;
    use crate::stitching::WorldPoint;

    fn model() -> SimModel {
        SimModel::new(&Scene::default_scene(), 0, &default_scene_origin()).unwrap()
    }

    /// Which cameras see each floor point of a 2 cm grid at height `h`:
    /// one bit per camera.
    fn coverage(model: &SimModel, h: f64) -> (Vec<u8>, usize, usize) {
        let step = 0.02;
        let [sx, sy] = model.scene.floor.size_m;
        let (nx, ny) = ((sx / step) as usize, (sy / step) as usize);
        let mut bits = vec![0u8; nx * ny];
        for j in 0..ny {
            for i in 0..nx {
                let p = WorldPoint::new((i as f64 + 0.5) * step, (j as f64 + 0.5) * step, h);
                for (c, cam) in model.cameras.iter().enumerate() {
                    if cam.pixel_if_visible(p).is_some() {
                        bits[j * nx + i] |= 1 << c;
                    }
                }
            }
        }
        (bits, nx, ny)
    }

    #[test]
    fn default_scene_has_four_cameras_and_twelve_valid_robots() {
        let scene = Scene::default_scene();
        assert_eq!(scene.cameras.len(), 4);
        assert_eq!(scene.robots.len(), 12);
        assert!(scene.cameras.iter().all(|c| c.size_px == [1280, 720]));
        assert_eq!((scene.fps, scene.duration_s), (30, 20.0));
        for cam in &scene.cameras {
            let k1 = cam.distortion[0];
            assert!((-0.08..=-0.03).contains(&k1), "{}: k1 {k1}", cam.name);
        }
        // Codes (validated on parsing): 3 tags each, all distinct.
        assert!(scene.robots.iter().all(|r| r.marker.code.len() == 3));
        assert!(scene
            .robots
            .iter()
            .any(|r| matches!(r.path, crate::sim::scene::PathSpec::Still { .. })));
        assert!(!scene.floor.tapes.is_empty());
    }

    #[test]
    fn neighbours_overlap_about_twenty_percent_and_a_strip_is_uncovered() {
        let model = model();
        let (bits, nx, ny) = coverage(&model, 0.0);
        let area = |mask: u8| bits.iter().filter(|&&b| b & mask == mask).count() as f64;
        for (a, b) in [(0, 1), (0, 2), (1, 3)] {
            let both = area((1 << a) | (1 << b));
            let fraction = both / area(1 << a).min(area(1 << b));
            assert!((0.14..=0.26).contains(&fraction), "cam{a}/cam{b}: overlap {fraction:.3}");
        }
        assert_eq!(area(0b1100), 0.0, "cam2 and cam3 must not overlap");
        // The uncovered strip between cam2 and cam3: on every row below the
        // top row's coverage, the run between cam2's last and cam3's first
        // point is seen by no camera.
        let (mut narrowest_m, mut widest_m, mut rows) = (f64::MAX, 0.0f64, 0);
        for j in 0..ny {
            let row = &bits[j * nx..(j + 1) * nx];
            if row.iter().any(|b| b & 0b0011 != 0) {
                continue;
            }
            let last_cam2 = row.iter().rposition(|&b| b & 0b0100 != 0);
            let first_cam3 = row.iter().position(|&b| b & 0b1000 != 0);
            if let (Some(a), Some(b)) = (last_cam2, first_cam3) {
                assert!(a < b && row[a + 1..b].iter().all(|&bits| bits == 0), "row {j}");
                let width_m = (b - a - 1) as f64 * 0.02;
                narrowest_m = narrowest_m.min(width_m);
                widest_m = widest_m.max(width_m);
                rows += 1;
            }
        }
        // The strip runs from the floor's edge up to the top row, ~2 m.
        assert!(rows as f64 * 0.02 > 1.8, "strip {} m long", rows as f64 * 0.02);
        assert!(narrowest_m >= 0.2, "uncovered strip only {narrowest_m} m wide");
        assert!(widest_m <= 0.4, "uncovered strip {widest_m} m wide");
    }

    #[test]
    fn robots_never_overlap_and_cross_seams_and_the_gap() {
        let model = model();
        let frames = model.scene.frame_count();
        let mut seen_by_two = std::collections::BTreeSet::new();
        let mut fast_in_gap = false;
        let radii: Vec<f64> =
            model.robots.iter().map(|r| r.spec.body.bounding_radius_m()).collect();
        for frame in 0..frames {
            let t = model.frame_time_s(frame);
            let poses: Vec<_> = model.robots.iter().map(|r| r.trajectory.pose_at(t)).collect();
            for i in 0..poses.len() {
                for j in i + 1..poses.len() {
                    let d = (poses[i].position_m - poses[j].position_m).norm();
                    assert!(
                        d > radii[i] + radii[j] + 0.05,
                        "frame {frame}: robots {i} and {j} {d:.3} m apart"
                    );
                }
            }
            for (robot, pose) in model.robots.iter().zip(&poses) {
                let centre = WorldPoint::new(
                    pose.position_m.x,
                    pose.position_m.y,
                    robot.spec.marker.height_m(),
                );
                let seen =
                    model.cameras.iter().filter(|c| c.pixel_if_visible(centre).is_some()).count();
                if seen >= 2 {
                    seen_by_two.insert(robot.spec.id.clone());
                }
                let moving_fast = model.robots.iter().any(|r| {
                    r.spec.id == robot.spec.id
                        && (r.trajectory.pose_at(t + 0.01).position_m - pose.position_m).norm()
                            / 0.01
                            > 1.4
                });
                if seen == 0 && moving_fast && (5.0..5.45).contains(&pose.position_m.x) {
                    fast_in_gap = true;
                }
            }
        }
        assert!(seen_by_two.len() >= 4, "robots crossing seams: {seen_by_two:?}");
        assert!(fast_in_gap, "no robot crosses the uncovered strip at speed");
    }
}
