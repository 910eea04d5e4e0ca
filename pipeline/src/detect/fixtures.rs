//! Synthetic camera frames for the detection tests and benches: a noisy
//! grey floor seen from above, strips of colour tags and a yellow lane
//! marking, as yuv420p.

use nadir_stitching::rig::Colour;

use crate::frame::OwnedYuvFrame;
use crate::video::yuv::rgb_to_ycbcr;

/// What to draw on the floor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FloorScene {
    /// Frame width, pixels (even).
    pub width: u32,
    /// Frame height, pixels (even).
    pub height: u32,
    /// Strips of three touching tags, laid out on a grid.
    pub strips: usize,
    /// Tag side, cells (2 x 2 pixel blocks).
    pub tag_cells: usize,
    /// Height of the horizontal yellow lane, cells; 0 for none.
    pub lane_cells: usize,
    /// Seed of the noise and of the tag colours.
    pub seed: u64,
}

impl FloorScene {
    /// A 720p floor with 12 strips of 3 tags of 14 x 14 cells and a
    /// 2-cell lane: about 3.5 % of the cells coloured.
    pub fn hd(seed: u64) -> Self {
        Self { width: 1280, height: 720, strips: 12, tag_cells: 14, lane_cells: 2, seed }
    }

    /// Renders the scene.
    pub fn render(&self) -> OwnedYuvFrame {
        let mut random = XorShift(self.seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1);
        let (width, height) = (self.width as usize, self.height as usize);
        let (cell_width, cell_height) = (width / 2, height / 2);
        let mut frame = OwnedYuvFrame::filled(self.width, self.height, [0, 128, 128]);
        // The floor: mid grey with sensor noise.
        for y in frame.y.iter_mut() {
            *y = (100 + random.below(21) as i32 - 10) as u8;
        }
        for (u, v) in frame.u.iter_mut().zip(frame.v.iter_mut()) {
            *u = (128 + random.below(7) as i32 - 3) as u8;
            *v = (128 + random.below(7) as i32 - 3) as u8;
        }
        let paint = |frame: &mut OwnedYuvFrame,
                     cx: usize,
                     cy: usize,
                     colour: Colour,
                     random: &mut XorShift| {
            let [y, u, v] = rgb_to_ycbcr(colour.print_srgb().map(f64::from));
            for (dx, dy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                let noisy = y + random.below(5) as f64 - 2.0;
                frame.y[(2 * cy + dy) * width + 2 * cx + dx] =
                    noisy.round().clamp(0.0, 255.0) as u8;
            }
            frame.u[cy * cell_width + cx] =
                (u + random.below(3) as f64 - 1.0).round().clamp(0.0, 255.0) as u8;
            frame.v[cy * cell_width + cx] =
                (v + random.below(3) as f64 - 1.0).round().clamp(0.0, 255.0) as u8;
        };
        // Strips on a grid of columns x rows, alternately horizontal and
        // vertical, away from the lane.
        let columns = (self.strips as f64).sqrt().ceil().max(1.0) as usize + 1;
        let rows = self.strips.div_ceil(columns).max(1);
        let strip_long = 3 * self.tag_cells;
        for strip in 0..self.strips {
            let (column, row) = (strip % columns, strip / columns);
            let x0 = (column * cell_width) / columns + random.below(8) as usize;
            let y0 = (row * cell_height) / rows + random.below(8) as usize;
            let horizontal = strip % 2 == 0;
            // Adjacent tags differ: step 1..=5 through the palette.
            let mut colours = [Colour::ALL[0]; 3];
            let mut palette_index = random.below(6) as usize;
            for colour in colours.iter_mut() {
                *colour = Colour::ALL[palette_index];
                palette_index = (palette_index + 1 + random.below(5) as usize) % 6;
            }
            let (span_x, span_y) = if horizontal {
                (strip_long, self.tag_cells)
            } else {
                (self.tag_cells, strip_long)
            };
            for cy in y0..(y0 + span_y).min(cell_height) {
                for cx in x0..(x0 + span_x).min(cell_width) {
                    let along = if horizontal { cx - x0 } else { cy - y0 };
                    paint(&mut frame, cx, cy, colours[along / self.tag_cells], &mut random);
                }
            }
        }
        // The lane: a horizontal yellow band between the strip rows.
        let lane_top = (4 * cell_height / 7).min(cell_height.saturating_sub(self.lane_cells));
        for cy in lane_top..lane_top + self.lane_cells.min(cell_height) {
            for cx in 0..cell_width {
                paint(&mut frame, cx, cy, Colour::Yellow, &mut random);
            }
        }
        frame
    }
}

/// A strip of touching square tags on a black margin, for the sub-cell
/// tests: where it lies in the image, pixels (markers.md: the centre of the
/// top-left pixel is (0, 0)).
#[derive(Debug, Clone, PartialEq)]
pub struct TagStrip {
    /// Centre of the strip, pixels.
    pub centre_px: (f64, f64),
    /// Direction from the last tag to the first, radians from the image's
    /// +u axis towards +v.
    pub angle_rad: f64,
    /// Tag side, pixels.
    pub side_px: f64,
    /// Black margin around the strip, pixels.
    pub margin_px: f64,
    /// The tags' colours, first (front) to last.
    pub colours: Vec<Colour>,
    /// What lies beyond the margin: the floor, or the robot's top.
    pub surround: Surround,
}

/// What lies around a strip's black margin.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Surround {
    /// The grey floor of [`render_strips`].
    Floor,
    /// The simulator's robot top (sRGB 62, 62, 65), `width_px` wide
    /// beyond the margin, then the floor.
    RobotTop {
        /// Width of the top beyond the margin, pixels.
        width_px: f64,
    },
    /// A textured floor: luma stripes of `period_px` across the strip's
    /// length between sRGB grey 40 and 200.
    Texture {
        /// Period of the stripes, pixels.
        period_px: f64,
    },
}

impl TagStrip {
    /// The true centre of tag `index`, pixels.
    pub fn tag_centre_px(&self, index: usize) -> (f64, f64) {
        let along = ((self.colours.len() as f64 - 1.0) / 2.0 - index as f64) * self.side_px;
        let (sin, cos) = self.angle_rad.sin_cos();
        (self.centre_px.0 + along * cos, self.centre_px.1 + along * sin)
    }

    /// What covers image point (u, v): a tag's colour, the margin (black),
    /// or the surround's sRGB (`Err`), or nothing (the plain floor).
    fn at(&self, u: f64, v: f64) -> Option<Result<Option<Colour>, [u8; 3]>> {
        let (sin, cos) = self.angle_rad.sin_cos();
        let (du, dv) = (u - self.centre_px.0, v - self.centre_px.1);
        // Along from the back towards the front, across to the side.
        let (along, across) = (du * cos + dv * sin, -du * sin + dv * cos);
        let half_length = self.colours.len() as f64 * self.side_px / 2.0;
        let half_width = self.side_px / 2.0;
        if along.abs() < half_length && across.abs() < half_width {
            let from_front = ((half_length - along) / self.side_px) as usize;
            return Some(Ok(Some(self.colours[from_front.min(self.colours.len() - 1)])));
        }
        let m = self.margin_px;
        if along.abs() < half_length + m && across.abs() < half_width + m {
            return Some(Ok(None));
        }
        match self.surround {
            Surround::Floor => None,
            Surround::RobotTop { width_px } => {
                let m = m + width_px;
                (along.abs() < half_length + m && across.abs() < half_width + m)
                    .then_some(Err([62, 62, 65]))
            }
            Surround::Texture { period_px } => {
                let phase = (along / period_px).rem_euclid(1.0);
                let grey = if phase < 0.5 { 40 } else { 200 };
                Some(Err([grey; 3]))
            }
        }
    }

    /// How far from the centre [`TagStrip::at`] may cover, pixels.
    fn reach_px(&self) -> f64 {
        let extra = match self.surround {
            Surround::Floor => 0.0,
            Surround::RobotTop { width_px } => width_px,
            Surround::Texture { .. } => f64::INFINITY,
        };
        self.colours.len() as f64 * self.side_px + 2.0 * (self.margin_px + extra) + 2.0
    }
}

/// How [`random_strips`] draws its strips.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RandomStrips {
    /// Least and greatest tag side, pixels.
    pub side_px: (f64, f64),
    /// The margin is side / 8 plus up to this, pixels.
    pub extra_margin_px: f64,
    /// Whether some strips have a striped floor beyond their margin (on a
    /// full frame it covers the other strips).
    pub textured: bool,
}

/// `count` strips of 1 to 3 anti-aliased tags at random poses (some on
/// the frame's edges and chunk borders, touching each other or not) and
/// sizes, their colours two hues apart, on margins thick and thin with
/// the floor, the robot's top or (`textured`) stripes beyond, rendered by
/// [`render_strips`] (the same `seed` draws the same frame).
pub fn random_strips(
    width: u32,
    height: u32,
    count: usize,
    seed: u64,
    style: RandomStrips,
) -> OwnedYuvFrame {
    let mut state = seed | 1;
    // xorshift64: uniform in [0, 1).
    let mut uniform = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    let (low, high) = style.side_px;
    let strips: Vec<TagStrip> = (0..count)
        .map(|_| {
            let side_px = low + (high - low) * uniform();
            let tags = 1 + (uniform() * 3.0) as usize;
            let first = (uniform() * 6.0) as usize;
            let kinds = if style.textured { 3.0 } else { 2.0 };
            let surround = match (uniform() * kinds) as u32 {
                0 => Surround::Floor,
                1 => Surround::RobotTop { width_px: 6.0 },
                _ => Surround::Texture { period_px: 3.0 },
            };
            TagStrip {
                centre_px: (uniform() * f64::from(width), uniform() * f64::from(height)),
                angle_rad: uniform() * std::f64::consts::TAU,
                side_px,
                margin_px: side_px / 8.0 + style.extra_margin_px * uniform(),
                colours: (0..tags).map(|k| Colour::ALL[(first + 2 * k) % 6]).collect(),
                surround,
            }
        })
        .collect();
    render_strips(width, height, &strips, 1.5, seed)
}

/// Renders `strips` on a grey floor, anti-aliased (8 x 8 samples per
/// pixel, mixed in Y'CbCr as a camera's box filter mixes its R'G'B'), with
/// Gaussian-like luma noise of `noise_sigma` levels; chroma is each 2 x 2
/// block's mean, as 4:2:0 subsampling takes it.
pub fn render_strips(
    width: u32,
    height: u32,
    strips: &[TagStrip],
    noise_sigma: f64,
    seed: u64,
) -> OwnedYuvFrame {
    const SAMPLES: usize = 8;
    let ycbcr = |rgb: [u8; 3]| rgb_to_ycbcr(rgb.map(f64::from));
    let floor = ycbcr([120, 120, 120]);
    let black = ycbcr([20, 20, 20]);
    let (w, h) = (width as usize, height as usize);
    let mut pixels = vec![floor; w * h];
    for strip in strips {
        let reach = strip.reach_px().min((w + h) as f64);
        let lo = |c: f64| (c - reach).floor().max(0.0) as usize;
        let (u0, v0) = (lo(strip.centre_px.0), lo(strip.centre_px.1));
        let (u1, v1) = (
            ((strip.centre_px.0 + reach).max(0.0) as usize).min(w),
            ((strip.centre_px.1 + reach).max(0.0) as usize).min(h),
        );
        for v in v0..v1 {
            for u in u0..u1 {
                let mut sum = [0.0; 3];
                let mut covered = 0;
                for sv in 0..SAMPLES {
                    for su in 0..SAMPLES {
                        let offset = |s: usize| (s as f64 + 0.5) / SAMPLES as f64 - 0.5;
                        let here = strip.at(u as f64 + offset(su), v as f64 + offset(sv));
                        let colour = match here {
                            Some(Ok(Some(colour))) => ycbcr(colour.print_srgb()),
                            Some(Ok(None)) => black,
                            Some(Err(rgb)) => ycbcr(rgb),
                            None => continue,
                        };
                        covered += 1;
                        for k in 0..3 {
                            sum[k] += colour[k];
                        }
                    }
                }
                let total = (SAMPLES * SAMPLES) as f64;
                let rest = (total - covered as f64) / total;
                let pixel = &mut pixels[v * w + u];
                for k in 0..3 {
                    pixel[k] = sum[k] / total + rest * pixel[k];
                }
            }
        }
    }
    let mut random = XorShift(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1);
    let mut frame = OwnedYuvFrame::filled(width, height, [0, 128, 128]);
    for (out, pixel) in frame.y.iter_mut().zip(&pixels) {
        // Sum of four uniforms: variance 4/12 per unit of spread.
        let noise =
            (0..4).map(|_| random.below(1 << 20) as f64 / (1 << 20) as f64 - 0.5).sum::<f64>()
                * noise_sigma
                * 3f64.sqrt();
        *out = (pixel[0] + noise).round().clamp(0.0, 255.0) as u8;
    }
    let cell_width = w / 2;
    for cy in 0..h / 2 {
        for cx in 0..cell_width {
            let mean = |k: usize| {
                [(0, 0), (1, 0), (0, 1), (1, 1)]
                    .iter()
                    .map(|(dx, dy)| pixels[(2 * cy + dy) * w + 2 * cx + dx][k])
                    .sum::<f64>()
                    / 4.0
            };
            frame.u[cy * cell_width + cx] = mean(1).round().clamp(0.0, 255.0) as u8;
            frame.v[cy * cell_width + cx] = mean(2).round().clamp(0.0, 255.0) as u8;
        }
    }
    frame
}

/// Marsaglia's xorshift64: deterministic noise without a dependency.
struct XorShift(u64);

impl XorShift {
    fn below(&mut self, bound: u64) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0 % bound
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::detect::{Blob, ColourTable, CpuLabeller};

    #[test]
    fn the_hd_scene_has_its_tags_and_lane_and_a_colourless_floor() {
        let table = ColourTable::default();
        let frame = FloorScene::hd(0).render();
        let mut blobs: Vec<Blob> = Vec::new();
        CpuLabeller::new().label(&table, &frame.as_frame(), &mut blobs);
        // 36 tags and the lane; the noisy floor adds nothing.
        assert_eq!(blobs.len(), 37);
        let coloured = blobs.iter().map(|b| b.m00).sum::<u64>() as f64 / (640.0 * 360.0);
        assert!((0.03..0.045).contains(&coloured), "{coloured}");
        let lane = blobs.iter().find(|b| b.bbox.x_max - b.bbox.x_min == 639).expect("the lane");
        assert_eq!(lane.m00, 2 * 640);
    }
}
