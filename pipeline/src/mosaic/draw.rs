//! Drawing on a YUV 4:2:0 mosaic: the tracks (a ring at the marker, the
//! heading arrow, a trail, the id), camera footprints and the time, in the
//! planes the encoder takes (no RGB round trip). Text is rasterised by
//! fontdue from DejaVu Sans.

use std::collections::{HashMap, VecDeque};

use nadir_stitching::{FloorPoint, MosaicLayout};
use nadir_tracking::PoseLine;

use crate::frame::OwnedYuvFrame;

/// A colour as BT.601 limited-range (Y, Cb, Cr).
pub type Yuv = [u8; 3];

/// White, for labels.
pub const WHITE: Yuv = [235, 128, 128];
/// Black, for label outlines.
pub const BLACK: Yuv = [16, 128, 128];

/// Distinct track colours (saturated, readable on grey floor), by track
/// number.
const TRACK_COLOURS: [Yuv; 6] = [
    [82, 90, 240],   // red
    [145, 54, 34],   // green
    [41, 240, 110],  // blue
    [210, 16, 146],  // yellow
    [170, 166, 16],  // cyan
    [107, 202, 222], // magenta
];

/// The colour of track `track`.
pub fn track_colour(track: u64) -> Yuv {
    TRACK_COLOURS[(track % TRACK_COLOURS.len() as u64) as usize]
}

/// Sets one pixel; chroma for its 2x2 block. Outside the image: nothing.
fn plot(image: &mut OwnedYuvFrame, col: i64, row: i64, colour: Yuv) {
    let (w, h) = (image.width as i64, image.height as i64);
    if col < 0 || row < 0 || col >= w || row >= h {
        return;
    }
    let (col, row) = (col as usize, row as usize);
    image.y[row * w as usize + col] = colour[0];
    let c = (row / 2) * (w as usize / 2) + col / 2;
    image.u[c] = colour[1];
    image.v[c] = colour[2];
}

/// A disc of radius `r` pixels at (x, y).
fn dot(image: &mut OwnedYuvFrame, x: f64, y: f64, r: f64, colour: Yuv) {
    let (c0, r0) = ((x - r).floor() as i64, (y - r).floor() as i64);
    let (c1, r1) = ((x + r).ceil() as i64, (y + r).ceil() as i64);
    for row in r0..=r1 {
        let dy = row as f64 - y;
        for col in c0..=c1 {
            let dx = col as f64 - x;
            if dx * dx + dy * dy <= r * r {
                plot(image, col, row, colour);
            }
        }
    }
}

/// A line `width` pixels wide from (x0, y0) to (x1, y1); `dash` > 0 draws
/// dashes of that many pixels.
pub fn line(
    image: &mut OwnedYuvFrame,
    from: (f64, f64),
    to: (f64, f64),
    width: f64,
    dash: f64,
    colour: Yuv,
) {
    let length = (to.0 - from.0).hypot(to.1 - from.1);
    let steps = (length * 2.0).ceil().max(1.0) as usize;
    for step in 0..=steps {
        let t = step as f64 / steps as f64;
        if dash > 0.0 && ((t * length) / dash) as u64 % 2 == 1 {
            continue;
        }
        let (x, y) = (from.0 + t * (to.0 - from.0), from.1 + t * (to.1 - from.1));
        dot(image, x, y, width / 2.0, colour);
    }
}

/// A ring of radius `r` pixels; `dashed` draws it as dashes and gaps of
/// about 6 pixels of arc each (wide enough to show past the line width).
pub fn ring(
    image: &mut OwnedYuvFrame,
    centre: (f64, f64),
    r: f64,
    width: f64,
    dashed: bool,
    colour: Yuv,
) {
    let steps = (r * 8.0).ceil().max(16.0) as usize;
    let point = |k: usize| {
        let a = k as f64 / steps as f64 * std::f64::consts::TAU;
        (centre.0 + r * a.cos(), centre.1 + r * a.sin())
    };
    // An even count of dash-or-gap pieces, so that the ring closes on a gap.
    let pieces = ((std::f64::consts::TAU * r / 6.0 / 2.0).round().max(4.0) * 2.0) as usize;
    for k in 0..steps {
        if dashed && (k * pieces / steps) % 2 == 1 {
            continue;
        }
        line(image, point(k), point(k + 1), width, 0.0, colour);
    }
}

/// Text rasterised from DejaVu Sans, `size` pixels high, its top-left at
/// (x, y), with a dark outline so that it reads on any floor.
pub struct Labels {
    font: fontdue::Font,
    glyphs: HashMap<(char, u32), (fontdue::Metrics, Vec<u8>)>,
}

impl std::fmt::Debug for Labels {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Labels").field("glyphs", &self.glyphs.len()).finish()
    }
}

impl Default for Labels {
    fn default() -> Self {
        let font =
            fontdue::Font::from_bytes(dejavu::sans::regular(), fontdue::FontSettings::default())
                .expect("the bundled DejaVu Sans parses");
        Self { font, glyphs: HashMap::new() }
    }
}

impl Labels {
    /// Draws `text` at (x, y) (its top-left), `size` pixels, in `colour`,
    /// over a dark outline.
    pub fn text(
        &mut self,
        image: &mut OwnedYuvFrame,
        x: f64,
        y: f64,
        size: f32,
        text: &str,
        colour: Yuv,
    ) {
        let mut pixels = Vec::new();
        let mut pen = x;
        let baseline = y + size as f64;
        for ch in text.chars() {
            let font = &self.font;
            let (metrics, coverage) =
                self.glyphs.entry((ch, size.to_bits())).or_insert_with(|| font.rasterize(ch, size));
            let left = (pen + metrics.xmin as f64) as i64;
            let top = (baseline - metrics.height as f64 - metrics.ymin as f64) as i64;
            for (i, &alpha) in coverage.iter().enumerate() {
                if alpha >= 96 {
                    pixels.push((
                        left + (i % metrics.width) as i64,
                        top + (i / metrics.width) as i64,
                    ));
                }
            }
            pen += metrics.advance_width as f64;
        }
        // The outline of the whole text first, so that it never covers a
        // neighbouring glyph.
        for &(col, row) in &pixels {
            for (dc, dr) in [(-1, 0), (1, 0), (0, -1), (0, 1), (1, 1)] {
                plot(image, col + dc, row + dr, BLACK);
            }
        }
        for &(col, row) in &pixels {
            plot(image, col, row, colour);
        }
    }
}

/// The overlays of a run's mosaic: each track's ring, heading arrow, trail
/// and id; the time stamp.
#[derive(Debug, Default)]
pub struct TrackOverlay {
    labels: Labels,
}

/// Each track's recent floor positions, from every frame set (the view
/// draws only some): its trail.
#[derive(Debug, Default, Clone)]
pub struct Trails {
    tracks: HashMap<u64, VecDeque<(f64, f64, f64)>>,
}

/// Stream seconds of trail drawn behind a robot.
const TRAIL_S: f64 = 1.5;

impl Trails {
    /// Adds one frame set's lines at `t_s`, forgetting what is older than
    /// the trail.
    pub fn add(&mut self, t_s: f64, lines: &[PoseLine]) {
        for line in lines {
            self.tracks.entry(line.track).or_default().push_back((t_s, line.x_m, line.y_m));
        }
        self.tracks.retain(|_, points| {
            while points.front().is_some_and(|p| t_s - p.0 > TRAIL_S) {
                points.pop_front();
            }
            !points.is_empty()
        });
    }

    /// Each track's trail, oldest point first, floor metres.
    pub fn snapshot(&self) -> Vec<(u64, Vec<(f64, f64)>)> {
        self.tracks
            .iter()
            .map(|(track, p)| (*track, p.iter().map(|&(_, x, y)| (x, y)).collect()))
            .collect()
    }
}
/// Marker ring radius, metres (a robot's marker, about).
const RING_M: f64 = 0.12;

impl TrackOverlay {
    /// Draws `lines` (one frame set's), their `trails` and the time `t_s`
    /// on `image`, which is `layout`'s mosaic.
    pub fn draw(
        &mut self,
        image: &mut OwnedYuvFrame,
        layout: &MosaicLayout,
        t_s: f64,
        lines: &[PoseLine],
        trails: &[(u64, Vec<(f64, f64)>)],
    ) {
        let px = |x: f64, y: f64| {
            let p = layout.floor_to_pixel(FloorPoint::new(x, y));
            (p.0.x, p.0.y)
        };
        let scale = 1.0 / layout.metres_per_px;
        for (track, trail) in trails {
            let colour = track_colour(*track);
            let points: Vec<_> = trail.iter().map(|&(x, y)| px(x, y)).collect();
            for pair in points.windows(2) {
                line(image, pair[0], pair[1], 2.0, 0.0, colour);
            }
        }
        for pose in lines {
            let colour = track_colour(pose.track);
            let centre = px(pose.x_m, pose.y_m);
            let r = RING_M * scale;
            // A track no camera measures now (it coasts on its prediction)
            // is drawn dashed, without the arrow's head.
            let coasting = pose.cameras.is_empty();
            ring(image, centre, r, 3.0, coasting, colour);
            if let Some(heading) = pose.heading_rad {
                let tip = px(
                    pose.x_m + 1.8 * RING_M * heading.cos(),
                    pose.y_m + 1.8 * RING_M * heading.sin(),
                );
                line(image, centre, tip, 3.0, if coasting { 6.0 } else { 0.0 }, colour);
                if !coasting {
                    dot(image, tip.0, tip.1, 4.0, colour);
                }
            }
            let label = pose.id.clone().unwrap_or_else(|| format!("#{}", pose.track));
            // Above the ring's right, clear of its arrow but at a turn up.
            self.labels.text(image, centre.0 + 0.7 * r, centre.1 - r - 20.0, 16.0, &label, WHITE);
        }
        self.labels.text(image, 8.0, 6.0, 18.0, &format!("t = {t_s:8.3} s"), WHITE);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grey(width: u32, height: u32) -> OwnedYuvFrame {
        OwnedYuvFrame::filled(width, height, [126, 128, 128])
    }

    /// Track `track`'s line at floor (1, 1) heading +x, seen by `cameras`
    /// (none: coasting).
    fn pose_at(track: u64, id: &str, cameras: Vec<String>) -> PoseLine {
        PoseLine {
            t_s: 1.0,
            frame: 30,
            track,
            id: Some(id.into()),
            code: None,
            x_m: 1.0,
            y_m: 1.0,
            heading_rad: Some(0.0),
            coasting: cameras.is_empty(),
            cameras,
            sigma_m: 0.01,
        }
    }

    #[test]
    fn a_track_is_drawn_at_its_pose_ring_arrow_and_label() {
        // 1 cm per pixel, the floor's (0, 2) at the top-left pixel.
        let layout = MosaicLayout::new(FloorPoint::new(0.0, 2.0), 0.01, 300, 200).unwrap();
        let mut image = grey(300, 200);
        let pose = pose_at(2, "amr-07", vec!["cam0".into()]);
        TrackOverlay::default().draw(&mut image, &layout, 1.0, &[pose], &[]);
        let colour = track_colour(2);
        let at = |col: usize, row: usize| image.y[row * 300 + col];
        // The pose is mosaic pixel (100, 100); the ring has a 12 px radius.
        assert_eq!(at(100, 100 - 12), colour[0], "ring above the centre");
        assert_eq!(at(100 - 12, 100), colour[0], "ring left of the centre");
        // Heading 0 points along +x: the arrow's tip at 1.8 ring radii.
        assert_eq!(at(100 + 21, 100), colour[0], "arrow tip");
        assert_eq!(at(100, 100 + 21), 126, "nothing below");
        // The label right of the ring: white glyph pixels there.
        let label = (60..90).flat_map(|row| (100..180).map(move |col| (col, row)));
        assert!(label.filter(|&(c, r)| at(c, r) == WHITE[0]).count() > 20);
        // The time at the top left.
        assert!((0..30)
            .flat_map(|r| (0..120).map(move |c| (c, r)))
            .any(|(c, r)| at(c, r) == WHITE[0]));
        assert_eq!(ring_coverage(&image, colour), 1.0, "a seen track's ring is whole");
    }

    /// The share of 96 points round the 12 px ring at (100, 100) drawn in
    /// `colour`.
    fn ring_coverage(image: &OwnedYuvFrame, colour: Yuv) -> f64 {
        let drawn = (0..96)
            .filter(|k| {
                let a = *k as f64 / 96.0 * std::f64::consts::TAU;
                let (c, r) = (100.0 + 12.0 * a.cos(), 100.0 + 12.0 * a.sin());
                image.y[r.round() as usize * image.width as usize + c.round() as usize] == colour[0]
            })
            .count();
        drawn as f64 / 96.0
    }

    #[test]
    fn a_coasting_track_is_drawn_dashed_without_the_arrow_head() {
        let layout = MosaicLayout::new(FloorPoint::new(0.0, 2.0), 0.01, 300, 200).unwrap();
        let mut image = grey(300, 200);
        let pose = pose_at(3, "amr-08", vec![]);
        TrackOverlay::default().draw(&mut image, &layout, 1.0, &[pose], &[]);
        let colour = track_colour(3);
        let coverage = ring_coverage(&image, colour);
        assert!((0.5..0.85).contains(&coverage), "dashed ring: {coverage} of it drawn");
        // The head's disc reaches 4 px past the tip; a coasting arrow has none.
        assert_eq!(image.y[100 * 300 + 100 + 24], 126, "no arrow head");
        let shaft = (100..121).filter(|&c| image.y[100 * 300 + c] == colour[0]).count();
        assert!((5..18).contains(&shaft), "dashed shaft: {shaft} of 21 px");
    }
}
