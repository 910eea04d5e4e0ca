//! What a robot looks like to a ray: a dark grey vertical cylinder or box
//! whose top, at the marker height h, carries the marker of markers.md
//! (a strip of square tags on a black margin of s/4, or three concentric
//! discs on a black disc), and a soft contact shadow on the floor around it.
//!
//! Everything here is in the robot's frame: x forward (the strip's first
//! tag is at +x), y to the left, z up, origin on the floor under the
//! marker centre. Colours are 8-bit sRGB values before lighting.

use crate::sim::scene::{BodySpec, MarkerSpec, RobotSpec};
use crate::stitching::rig::{Colour, MarkerFamily};

/// The printed black of the margins.
const MARGIN_BLACK: [f32; 3] = [24.0, 24.0, 24.0];
/// How far the contact shadow reaches beyond the body, metres.
pub const SHADOW_WIDTH_M: f32 = 0.06;
/// Darkening of the floor right at the body's foot.
const SHADOW_DEPTH: f32 = 0.4;

/// Region labels of [`RobotLook::trace`]: equal labels mean the same
/// surface, so a pixel whose corners all share one is not supersampled.
pub mod region {
    /// The body's top around the marker.
    pub const TOP: u32 = 1;
    /// The marker's black margin (and gaps between tags).
    pub const MARGIN: u32 = 2;
    /// Tag or ring `i` is `TAG + i`.
    pub const TAG: u32 = 3;
    /// Side face `i` is `SIDE + i`.
    pub const SIDE: u32 = 16;
}

#[derive(Debug, Clone)]
enum Body {
    Cylinder { radius: f32 },
    Box { half_length: f32, half_width: f32 },
}

#[derive(Debug, Clone)]
enum Pattern {
    Strip {
        tag_x: Vec<f32>,
        half_side: f32,
        margin: [f32; 2],
        colours: Vec<[f32; 3]>,
    },
    Rings {
        radii_sq: [f32; 4],
        colours: [[f32; 3]; 3],
    },
    /// A printed code: `cells` per side over `2 half` metres, white or
    /// black per cell from the print's top-left (its top towards +x, its
    /// left towards +y).
    Printed {
        half: f32,
        cells: usize,
        white: Vec<bool>,
    },
}

/// The printed white of codes.
const PRINT_WHITE: [f32; 3] = [235.0, 235.0, 235.0];

/// One robot's geometry and colours, ready to trace.
#[derive(Debug, Clone)]
pub struct RobotLook {
    body: Body,
    height: f32,
    colour: [f32; 3],
    pattern: Pattern,
}

/// A ray's first hit on a robot.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobotHit {
    /// Ray parameter of the hit (the ray's direction need not be unit).
    pub t: f32,
    /// Colour before lighting.
    pub colour: [f32; 3],
    /// Region label (see [`region`]).
    pub region: u32,
}

fn palette(colour: Colour) -> [f32; 3] {
    colour.print_srgb().map(f32::from)
}

impl RobotLook {
    /// The look of a validated robot.
    pub fn new(robot: &RobotSpec) -> Self {
        let marker: &MarkerSpec = &robot.marker;
        let colours: Vec<[f32; 3]> =
            marker.colours().unwrap_or_default().into_iter().map(palette).collect();
        let pattern = match marker.family {
            MarkerFamily::Apriltag | MarkerFamily::Aruco | MarkerFamily::Qr => {
                // Validated scenes always have a look.
                let look =
                    marker.tag_code().ok().flatten().and_then(|c| crate::sim::print::look_of(&c));
                match look {
                    Some(look) => {
                        // The print with its margin, from the look at hand
                        // (half_extent_with_margin_m would encode it again).
                        let cell_m = marker.size_m() / look.black_cells as f64;
                        let half = (cell_m * look.cells as f64 / 2.0) as f32;
                        Pattern::Printed { half, cells: look.cells, white: look.white }
                    }
                    None => {
                        let half = marker.size_m() as f32 / 2.0;
                        Pattern::Printed { half, cells: 1, white: vec![false] }
                    }
                }
            }
            MarkerFamily::Strip => {
                let n = colours.len();
                let pitch = marker.pitch_m() as f32;
                let tag_x = (0..n).map(|i| ((n as f32 - 1.0) / 2.0 - i as f32) * pitch).collect();
                let [mx, my] = marker.half_extent_with_margin_m();
                Pattern::Strip {
                    tag_x,
                    half_side: marker.side_m() as f32 / 2.0,
                    margin: [mx as f32, my as f32],
                    colours,
                }
            }
            MarkerFamily::Rings => {
                let r = marker.radius_m() as f32;
                let get = |i: usize| colours.get(i).copied().unwrap_or(MARGIN_BLACK);
                Pattern::Rings {
                    radii_sq: [
                        (1.25 * r).powi(2),
                        r * r,
                        (2.0 * r / 3.0).powi(2),
                        (r / 3.0).powi(2),
                    ],
                    colours: [get(0), get(1), get(2)],
                }
            }
        };
        let (body, colour) = match robot.body {
            BodySpec::Cylinder { radius_m, colour } => {
                (Body::Cylinder { radius: radius_m as f32 }, colour)
            }
            BodySpec::Box { length_m, width_m, colour } => (
                Body::Box { half_length: length_m as f32 / 2.0, half_width: width_m as f32 / 2.0 },
                colour,
            ),
        };
        Self { body, height: marker.height_m() as f32, colour: colour.map(f32::from), pattern }
    }

    /// Half extents of the footprint's bounding rectangle in the robot frame, metres.
    pub fn half_extent_m(&self) -> [f32; 2] {
        match self.body {
            Body::Cylinder { radius } => [radius; 2],
            Body::Box { half_length, half_width } => [half_length, half_width],
        }
    }

    /// Height of the top (the marker plane), metres.
    pub fn height_m(&self) -> f32 {
        self.height
    }

    /// Traces a ray from `origin` along `dir` (robot frame, pointing down).
    /// `light_xy` is the horizontal direction towards the main light, in
    /// the robot frame, for shading the sides.
    pub fn trace(&self, origin: [f32; 3], dir: [f32; 3], light_xy: [f32; 2]) -> Option<RobotHit> {
        if dir[2] >= 0.0 || origin[2] <= self.height {
            return None;
        }
        let t_top = (self.height - origin[2]) / dir[2];
        let (x, y) = (origin[0] + dir[0] * t_top, origin[1] + dir[1] * t_top);
        if self.footprint_contains(x, y) {
            let (colour, region) = self.top_colour(x, y);
            return Some(RobotHit { t: t_top, colour, region });
        }
        // Missed the top: the ray may still enter through a side below it.
        let (t, normal, face) = match self.body {
            Body::Cylinder { radius } => {
                let a = dir[0] * dir[0] + dir[1] * dir[1];
                let b = 2.0 * (origin[0] * dir[0] + origin[1] * dir[1]);
                let c = origin[0] * origin[0] + origin[1] * origin[1] - radius * radius;
                let disc = b * b - 4.0 * a * c;
                if a <= 0.0 || disc < 0.0 {
                    return None;
                }
                let t = (-b - disc.sqrt()) / (2.0 * a);
                let n = [(origin[0] + dir[0] * t) / radius, (origin[1] + dir[1] * t) / radius];
                (t, n, 0)
            }
            Body::Box { half_length, half_width } => {
                let mut enter = f32::MIN;
                let mut exit = f32::MAX;
                let mut normal = [0.0, 0.0];
                let mut face = 0;
                for (axis, half) in [(0, half_length), (1, half_width)] {
                    if dir[axis] == 0.0 {
                        if origin[axis].abs() > half {
                            return None;
                        }
                        continue;
                    }
                    let (t0, t1) =
                        ((-half - origin[axis]) / dir[axis], (half - origin[axis]) / dir[axis]);
                    let (near, far) = if t0 < t1 { (t0, t1) } else { (t1, t0) };
                    if near > enter {
                        enter = near;
                        normal = [0.0, 0.0];
                        normal[axis] = -dir[axis].signum();
                        face = 2 * axis as u32 + u32::from(dir[axis] < 0.0);
                    }
                    exit = exit.min(far);
                }
                if enter > exit {
                    return None;
                }
                (enter, normal, face)
            }
        };
        let z = origin[2] + dir[2] * t;
        if !(0.0..=self.height).contains(&z) || t <= 0.0 {
            return None;
        }
        // Sides: mostly ambient, lit a little from the main light's side.
        let lambert = (normal[0] * light_xy[0] + normal[1] * light_xy[1]).max(0.0);
        let shade = 0.55 + 0.3 * lambert;
        Some(RobotHit { t, colour: self.colour.map(|c| c * shade), region: region::SIDE + face })
    }

    /// Floor brightness factor of the contact shadow at robot-frame (x, y).
    pub fn shadow_factor(&self, x: f32, y: f32) -> f32 {
        let outside = match self.body {
            Body::Cylinder { radius } => (x * x + y * y).sqrt() - radius,
            Body::Box { half_length, half_width } => {
                let (ex, ey) = ((x.abs() - half_length).max(0.0), (y.abs() - half_width).max(0.0));
                (ex * ex + ey * ey).sqrt()
            }
        };
        if outside >= SHADOW_WIDTH_M {
            1.0
        } else {
            let near = 1.0 - outside.max(0.0) / SHADOW_WIDTH_M;
            1.0 - SHADOW_DEPTH * near * near
        }
    }

    fn footprint_contains(&self, x: f32, y: f32) -> bool {
        match self.body {
            Body::Cylinder { radius } => x * x + y * y <= radius * radius,
            Body::Box { half_length, half_width } => {
                x.abs() <= half_length && y.abs() <= half_width
            }
        }
    }

    fn top_colour(&self, x: f32, y: f32) -> ([f32; 3], u32) {
        match &self.pattern {
            Pattern::Strip { tag_x, half_side, margin, colours } => {
                if x.abs() > margin[0] || y.abs() > margin[1] {
                    return (self.colour, region::TOP);
                }
                if y.abs() <= *half_side {
                    for (i, (cx, colour)) in tag_x.iter().zip(colours).enumerate() {
                        if (x - cx).abs() <= *half_side {
                            return (*colour, region::TAG + i as u32);
                        }
                    }
                }
                (MARGIN_BLACK, region::MARGIN)
            }
            Pattern::Printed { half, cells, white } => {
                if x.abs() > *half || y.abs() > *half {
                    return (self.colour, region::TOP);
                }
                let cell = 2.0 * half / *cells as f32;
                let row = (((half - x) / cell) as usize).min(cells - 1);
                let column = (((half - y) / cell) as usize).min(cells - 1);
                if white[row * cells + column] {
                    (PRINT_WHITE, region::TAG)
                } else {
                    (MARGIN_BLACK, region::MARGIN)
                }
            }
            Pattern::Rings { radii_sq, colours } => {
                let r2 = x * x + y * y;
                if r2 > radii_sq[0] {
                    (self.colour, region::TOP)
                } else if r2 > radii_sq[1] {
                    (MARGIN_BLACK, region::MARGIN)
                } else if r2 > radii_sq[2] {
                    (colours[0], region::TAG)
                } else if r2 > radii_sq[3] {
                    (colours[1], region::TAG + 1)
                } else {
                    (colours[2], region::TAG + 2)
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::scene::PathSpec;

    fn robot(code: &str, body: BodySpec) -> RobotLook {
        RobotLook::new(&RobotSpec {
            id: "r".into(),
            marker: MarkerSpec {
                family: MarkerFamily::Strip,
                code: code.into(),
                s: None,
                p: None,
                h: None,
                r: None,
                tag_family: None,
                tag_id: None,
                dictionary: None,
                text: None,
                size: None,
            },
            body,
            path: PathSpec::Still { at_m: [0.0, 0.0], heading_deg: 0.0 },
        })
    }

    fn down_at(x: f32, y: f32) -> ([f32; 3], [f32; 3]) {
        ([x, y, 3.0], [0.0, 0.0, -1.0])
    }

    #[test]
    fn strip_tags_run_front_to_back_along_x() {
        let look = robot("RGB", BodySpec::default());
        let light = [1.0, 0.0];
        for (x, colour) in [(0.08, Colour::Red), (0.0, Colour::Green), (-0.08, Colour::Blue)] {
            let (o, d) = down_at(x, 0.01);
            let hit = look.trace(o, d, light).unwrap();
            assert_eq!(hit.colour, palette(colour), "x = {x}");
            assert!((hit.t - 2.8).abs() < 1e-5);
        }
        // Margin: s/4 = 2 cm beyond the last tag's edge (x = -0.12 .. -0.14).
        let (o, d) = down_at(-0.13, 0.0);
        assert_eq!(look.trace(o, d, light).unwrap().region, region::MARGIN);
        let (o, d) = down_at(-0.15, 0.0);
        assert_eq!(look.trace(o, d, light).unwrap().region, region::TOP);
        let (o, d) = down_at(0.0, 0.21);
        assert_eq!(look.trace(o, d, light), None);
    }

    #[test]
    fn oblique_rays_hit_the_side_below_the_top() {
        for body in [
            BodySpec::default(),
            BodySpec::Box { length_m: 0.4, width_m: 0.4, colour: [62, 62, 65] },
        ] {
            let look = robot("RG", body);
            // From above x = 1, heading for the body's foot at x = 0.2: it
            // passes beside the top and meets the side at z = 0.1.
            let origin = [1.2, 0.0, 1.0];
            let target = [0.19, 0.0, 0.1];
            let dir = [target[0] - origin[0], 0.0, target[2] - origin[2]];
            let hit = look.trace(origin, dir, [1.0, 0.0]).unwrap();
            let z = origin[2] + dir[2] * hit.t;
            assert!(hit.region >= region::SIDE && z > 0.0 && z < 0.2, "{hit:?} z = {z}");
            assert!(hit.colour[0] < 62.0);
        }
    }

    #[test]
    fn shadow_darkens_only_near_the_foot() {
        let look = robot("RG", BodySpec::default());
        assert!((look.shadow_factor(0.2, 0.0) - 0.6).abs() < 1e-6);
        assert!(look.shadow_factor(0.23, 0.0) > 0.6 && look.shadow_factor(0.23, 0.0) < 1.0);
        assert_eq!(look.shadow_factor(0.27, 0.0), 1.0);
    }
}
