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
