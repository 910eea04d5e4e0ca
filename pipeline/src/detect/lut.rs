//! Colour classification by lookup table from quantised (Y, U, V).
//!
//! The HSV ranges of markers.md (or a deployment's own) are turned once, on
//! the CPU, into a table indexed by `(Y >> 3, U >> 2, V >> 2)`: 32 x 64 x 64
//! entries, one byte each (128 KiB). Every backend, CPU or GPU, classifies
//! through this same table, so their class images are identical by
//! construction. Each entry holds the class of its bin's centre, converted
//! to 8-bit RGB with the camera's [`ColourStandard`] (matrix and range, as
//! its stream says; BT.601 limited range, what H.264 streams carry when
//! they say nothing, by default) and then to HSV. A rig whose cameras
//! differ has one table per standard in use.
//!
//! Class 0 is "no colour"; classes 1..=6 are [`Colour::ALL`] in hue order.

use nadir_stitching::rig::Colour;

use crate::video::yuv::ColourStandard;

/// Bits of Y kept in the table index.
pub const Y_BITS: u32 = 5;
/// Bits of U and of V kept in the table index.
pub const UV_BITS: u32 = 6;
/// Number of table entries.
pub const TABLE_LEN: usize = 1 << (Y_BITS + 2 * UV_BITS);

/// One colour's HSV acceptance range. Bounds are inclusive.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HsvRange {
    /// The colour this range classifies to.
    pub colour: Colour,
    /// Centre hue, degrees.
    pub hue_deg: f64,
    /// Accepted distance from the centre hue, degrees.
    pub hue_tolerance_deg: f64,
    /// Minimum saturation, 0..=1.
    pub min_saturation: f64,
    /// Minimum value (brightness), 0..=1.
    pub min_value: f64,
}

impl HsvRange {
    /// markers.md's default for a colour: hue +-25 degrees, S >= 0.45, V >= 0.25.
    pub fn default_for(colour: Colour) -> Self {
        Self {
            colour,
            hue_deg: colour.hue_deg(),
            hue_tolerance_deg: 25.0,
            min_saturation: 0.45,
            min_value: 0.25,
        }
    }

    fn accepts(&self, hsv: Hsv) -> bool {
        let diff = (hsv.hue_deg - self.hue_deg).rem_euclid(360.0);
        let distance = diff.min(360.0 - diff);
        distance <= self.hue_tolerance_deg
            && hsv.saturation >= self.min_saturation
            && hsv.value >= self.min_value
    }
}

/// The default ranges of markers.md, one per palette colour.
pub fn default_ranges() -> Vec<HsvRange> {
    Colour::ALL.iter().map(|&c| HsvRange::default_for(c)).collect()
}

/// HSV with hue in degrees [0, 360) and S, V in [0, 1].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hsv {
    /// Hue, degrees.
    pub hue_deg: f64,
    /// Saturation.
    pub saturation: f64,
    /// Value.
    pub value: f64,
}

/// The HSV of an 8-bit RGB colour.
pub fn rgb_to_hsv(rgb: [u8; 3]) -> Hsv {
    let [r, g, b] = rgb.map(|c| c as f64 / 255.0);
    let max = r.max(g).max(b);
    let min = r.min(g).min(b);
    let chroma = max - min;
    let hue_deg = if chroma == 0.0 {
        0.0
    } else if max == r {
        60.0 * ((g - b) / chroma).rem_euclid(6.0)
    } else if max == g {
        60.0 * ((b - r) / chroma + 2.0)
    } else {
        60.0 * ((r - g) / chroma + 4.0)
    };
    Hsv { hue_deg, saturation: if max == 0.0 { 0.0 } else { chroma / max }, value: max }
}

/// The class lookup table shared by every backend.
#[derive(Clone)]
pub struct ColourTable {
    classes: Box<[u8]>,
    /// Per (U >> 2, V >> 2): whether any luma gives a colour there. Floor
    /// cells are grey, so most cells stop at this 4 KiB table (it stays in
    /// L1) instead of reaching the 128 KiB one; results are identical by
    /// construction.
    chroma_may_colour: Box<[bool]>,
    grey_box: Option<GreyBox>,
    ranges: Vec<HsvRange>,
    standard: ColourStandard,
}

/// A box of chroma around the neutral U = V = 128 where every luma
/// classifies as 0: a classifier may skip whole chunks of cells inside it
/// (the CPU backend 16 cells at a time, the GPU's first kernel likewise).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct GreyBox {
    /// Lowest U of the box.
    pub u_low: u8,
    /// U range above `u_low` (at most 127).
    pub u_span: u8,
    /// Lowest V of the box.
    pub v_low: u8,
    /// V range above `v_low` (at most 127).
    pub v_span: u8,
}

impl GreyBox {
    /// The largest box of chroma bins around U = V = 128, grown one side
    /// at a time, whose bins classify as 0 at every luma; `None` when the
    /// neutral bin itself has a colour. `classes` is indexed by
    /// [`table_index`].
    pub fn of_table(classes: &[u8]) -> Option<Self> {
        let (y_bins, uv_bins) = (1usize << Y_BITS, 1usize << UV_BITS);
        let clear = |u_bin: usize, v_bin: usize| {
            (0..y_bins).all(|y_bin| classes[(y_bin * uv_bins + u_bin) * uv_bins + v_bin] == 0)
        };
        let centre = 128 >> (8 - UV_BITS);
        if !clear(centre, centre) {
            return None;
        }
        let (mut u0, mut u1, mut v0, mut v1) = (centre, centre, centre, centre);
        // At most 128 values a side, so that spans fit below 128.
        let max_bins = 128 >> (8 - UV_BITS);
        loop {
            let grown = (u0, u1, v0, v1);
            if u1 - u0 + 1 < max_bins && u0 > 0 && (v0..=v1).all(|v| clear(u0 - 1, v)) {
                u0 -= 1;
            }
            if u1 - u0 + 1 < max_bins && u1 + 1 < uv_bins && (v0..=v1).all(|v| clear(u1 + 1, v)) {
                u1 += 1;
            }
            if v1 - v0 + 1 < max_bins && v0 > 0 && (u0..=u1).all(|u| clear(u, v0 - 1)) {
                v0 -= 1;
            }
            if v1 - v0 + 1 < max_bins && v1 + 1 < uv_bins && (u0..=u1).all(|u| clear(u, v1 + 1)) {
                v1 += 1;
            }
            if grown == (u0, u1, v0, v1) {
                break;
            }
        }
        let bin = 1usize << (8 - UV_BITS);
        Some(Self {
            u_low: (u0 * bin) as u8,
            u_span: ((u1 - u0 + 1) * bin - 1) as u8,
            v_low: (v0 * bin) as u8,
            v_span: ((v1 - v0 + 1) * bin - 1) as u8,
        })
    }

    /// Whether (U, V) lies in the box.
    #[inline]
    pub fn contains(&self, u: u8, v: u8) -> bool {
        u.wrapping_sub(self.u_low) <= self.u_span && v.wrapping_sub(self.v_low) <= self.v_span
    }
}

impl std::fmt::Debug for ColourTable {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ColourTable")
            .field("ranges", &self.ranges)
            .field("standard", &self.standard)
            .finish_non_exhaustive()
    }
}

impl Default for ColourTable {
    fn default() -> Self {
        Self::new(&default_ranges())
    }
}

impl ColourTable {
    /// Builds the table from HSV ranges for BT.601 limited-range video.
    /// Where ranges overlap, the first listed wins.
    pub fn new(ranges: &[HsvRange]) -> Self {
        Self::with_standard(ranges, ColourStandard::BT601_LIMITED)
    }

    /// Builds the table from HSV ranges for video in `standard`.
    pub fn with_standard(ranges: &[HsvRange], standard: ColourStandard) -> Self {
        let mut classes = vec![0u8; TABLE_LEN].into_boxed_slice();
        for (index, class) in classes.iter_mut().enumerate() {
            let (y, u, v) = bin_centre(index);
            *class = classify_hsv(ranges, rgb_to_hsv(standard.ycbcr_to_rgb(y, u, v)));
        }
        let chroma_bins = 1 << (2 * UV_BITS);
        let mut chroma_may_colour = vec![false; chroma_bins].into_boxed_slice();
        for (index, &class) in classes.iter().enumerate() {
            chroma_may_colour[index & (chroma_bins - 1)] |= class != 0;
        }
        let grey_box = GreyBox::of_table(&classes);
        Self { classes, chroma_may_colour, grey_box, ranges: ranges.to_vec(), standard }
    }

    /// The same ranges for video in `standard` (this table if it is).
    pub fn for_standard(&self, standard: ColourStandard) -> Self {
        if standard == self.standard {
            self.clone()
        } else {
            Self::with_standard(&self.ranges, standard)
        }
    }

    /// The colour standard the table reads.
    pub fn standard(&self) -> ColourStandard {
        self.standard
    }

    /// The table's [`GreyBox`], if the neutral chroma has no colour.
    pub fn grey_box(&self) -> Option<GreyBox> {
        self.grey_box
    }

    /// The ranges this table was built from.
    pub fn ranges(&self) -> &[HsvRange] {
        &self.ranges
    }

    /// The raw table, indexed by [`table_index`]; uploaded as is to the GPU.
    pub fn as_bytes(&self) -> &[u8] {
        &self.classes
    }

    /// The class of one (Y, U, V) sample.
    #[inline]
    pub fn classify(&self, y: u8, u: u8, v: u8) -> u8 {
        self.classes[table_index(y, u, v)]
    }

    /// Whether some luma gives a colour at this chroma: when not, the
    /// class is 0 whatever the luma, and the luma need not be computed.
    #[inline]
    pub fn chroma_may_colour(&self, u: u8, v: u8) -> bool {
        self.chroma_may_colour[table_index(0, u, v)]
    }
}

/// Index of (Y, U, V) in the table.
#[inline]
pub fn table_index(y: u8, u: u8, v: u8) -> usize {
    ((y as usize >> (8 - Y_BITS)) << (2 * UV_BITS))
        | ((u as usize >> (8 - UV_BITS)) << UV_BITS)
        | (v as usize >> (8 - UV_BITS))
}

fn bin_centre(index: usize) -> (f64, f64, f64) {
    let uv_mask = (1 << UV_BITS) - 1;
    let qy = index >> (2 * UV_BITS);
    let qu = (index >> UV_BITS) & uv_mask;
    let qv = index & uv_mask;
    let centre =
        |q: usize, bits: u32| ((q << (8 - bits)) as f64) + ((1 << (8 - bits)) as f64 - 1.0) / 2.0;
    (centre(qy, Y_BITS), centre(qu, UV_BITS), centre(qv, UV_BITS))
}

/// Class of an HSV colour under `ranges`: 0 for none, else 1 + the colour's
/// index in [`Colour::ALL`].
pub fn classify_hsv(ranges: &[HsvRange], hsv: Hsv) -> u8 {
    ranges.iter().find(|range| range.accepts(hsv)).map(|range| class_of(range.colour)).unwrap_or(0)
}

/// The class number of a colour (1..=6).
pub fn class_of(colour: Colour) -> u8 {
    1 + Colour::ALL.iter().position(|&c| c == colour).expect("Colour::ALL holds every colour") as u8
}

/// The colour of a class number, `None` for 0 or out of range.
pub fn colour_of(class: u8) -> Option<Colour> {
    Colour::ALL.get((class as usize).checked_sub(1)?).copied()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::video::yuv::{ColourMatrix, ColourRange};

    /// What a camera makes of a print colour: gain and white balance per
    /// channel, then BT.601 limited-range YUV, rounded.
    fn seen(rgb: [u8; 3], gain: [f64; 3]) -> (u8, u8, u8) {
        let lit = [0, 1, 2].map(|i| (rgb[i] as f64 * gain[i]).clamp(0.0, 255.0));
        let [y, u, v] =
            crate::video::yuv::rgb_to_ycbcr(lit).map(|x| x.round().clamp(0.0, 255.0) as u8);
        (y, u, v)
    }

    #[test]
    fn palette_colours_classify_under_gain_and_white_balance_shifts() {
        let table = ColourTable::default();
        for colour in Colour::ALL {
            for gr in [0.92, 1.0, 1.08] {
                for gg in [0.92, 1.0, 1.08] {
                    for gb in [0.92, 1.0, 1.08] {
                        let (y, u, v) = seen(colour.print_srgb(), [gr, gg, gb]);
                        assert_eq!(
                            colour_of(table.classify(y, u, v)),
                            Some(colour),
                            "{colour:?} under gains ({gr}, {gg}, {gb}): yuv ({y}, {u}, {v})"
                        );
                    }
                }
            }
        }
    }

    /// The print colour's HSV after encoding in `written` and reading back
    /// in `read`.
    fn read_back(colour: Colour, written: ColourStandard, read: ColourStandard) -> Hsv {
        let yuv = written.rgb_to_ycbcr(colour.print_srgb().map(f64::from)).map(|x| x.round());
        rgb_to_hsv(read.ycbcr_to_rgb(yuv[0], yuv[1], yuv[2]))
    }

    fn hue_distance(a: f64, b: f64) -> f64 {
        let diff = (a - b).rem_euclid(360.0);
        diff.min(360.0 - diff)
    }

    #[test]
    fn each_standard_reads_its_own_video_back_and_the_wrong_one_moves_the_palette() {
        for standard in ColourStandard::ALL {
            let table = ColourTable::with_standard(&default_ranges(), standard);
            assert_eq!(table.standard(), standard);
            for colour in Colour::ALL {
                let print = rgb_to_hsv(colour.print_srgb());
                let back = read_back(colour, standard, standard);
                // One 8-bit level of rounding on each side.
                assert!(hue_distance(back.hue_deg, print.hue_deg) < 1.5, "{colour:?} {standard}");
                assert!((back.saturation - print.saturation).abs() < 0.02, "{colour:?} {standard}");
                let yuv = standard.rgb_to_ycbcr(colour.print_srgb().map(f64::from));
                let [y, u, v] = yuv.map(|x| x.round() as u8);
                assert_eq!(colour_of(table.classify(y, u, v)), Some(colour), "{standard}");
            }
        }
        // What a table that ignored the stream would make of it (the
        // issue's measurement: hues 2.4 to 6.8 degrees off for BT.709).
        let bt709 = ColourStandard { matrix: ColourMatrix::Bt709, ..ColourStandard::BT601_LIMITED };
        let worst_hue = Colour::ALL
            .iter()
            .map(|&c| {
                let wrong = read_back(c, bt709, ColourStandard::BT601_LIMITED);
                hue_distance(wrong.hue_deg, rgb_to_hsv(c.print_srgb()).hue_deg)
            })
            .fold(0.0, f64::max);
        assert!(worst_hue > 4.0, "BT.709 read as BT.601 moves hues by at most {worst_hue}");
        let full = ColourStandard { range: ColourRange::Full, ..ColourStandard::BT601_LIMITED };
        let worst_saturation = Colour::ALL
            .iter()
            .map(|&c| {
                let wrong = read_back(c, ColourStandard::BT601_LIMITED, full);
                (wrong.saturation - rgb_to_hsv(c.print_srgb()).saturation).abs()
            })
            .fold(0.0, f64::max);
        assert!(worst_saturation > 0.05, "limited read as full: {worst_saturation}");
    }

    #[test]
    fn bt601_limited_is_the_table_it_always_was() {
        // The conversion the table had before standards were chosen.
        let old = |y: f64, cb: f64, cr: f64| -> [u8; 3] {
            let c = 255.0 / 219.0 * (y - 16.0);
            let d = 255.0 / 224.0 * (cb - 128.0);
            let e = 255.0 / 224.0 * (cr - 128.0);
            let r = c + 1.402 * e;
            let g = c - (1.772 * 0.114 / 0.587 * d + 1.402 * 0.299 / 0.587 * e);
            let b = c + 1.772 * d;
            [r, g, b].map(|x| (x + 0.5).floor().clamp(0.0, 255.0) as u8)
        };
        let table = ColourTable::default();
        for index in (0..TABLE_LEN).step_by(7) {
            let (y, u, v) = bin_centre(index);
            let class = classify_hsv(table.ranges(), rgb_to_hsv(old(y, u, v)));
            assert_eq!(table.as_bytes()[index], class, "bin {index}");
        }
    }

    #[test]
    fn the_grey_box_holds_only_chroma_without_colour_at_any_luma() {
        let table = ColourTable::default();
        let grey = table.grey_box().expect("the default table has a grey box");
        assert!(grey.contains(128, 128));
        // Wide enough for a noisy floor under tinted light.
        assert!(grey.u_span >= 15 && grey.v_span >= 15, "{grey:?}");
        for u in 0..=255u8 {
            for v in 0..=255u8 {
                if grey.contains(u, v) {
                    assert!((0..=255u8).all(|y| table.classify(y, u, v) == 0), "({u}, {v})");
                }
            }
        }
        // A table that colours the neutral chroma has none.
        let mut classes = vec![0u8; TABLE_LEN];
        classes[table_index(100, 128, 128)] = 1;
        assert_eq!(GreyBox::of_table(&classes), None);
    }

    #[test]
    fn greys_white_and_black_are_no_colour() {
        let table = ColourTable::default();
        for level in (0..=255).step_by(5) {
            for gain in [[0.92, 1.0, 1.08], [1.08, 1.0, 0.92], [1.0, 1.0, 1.0], [1.0, 1.08, 0.92]] {
                let (y, u, v) = seen([level as u8; 3], gain);
                assert_eq!(table.classify(y, u, v), 0, "grey {level} under {gain:?}");
            }
        }
    }

    #[test]
    fn the_chroma_shortcut_agrees_with_the_table() {
        let table = ColourTable::default();
        for u in 0..=255u8 {
            for v in 0..=255u8 {
                let any = (0..=255u8).any(|y| table.classify(y, u, v) != 0);
                assert_eq!(table.chroma_may_colour(u, v), any, "u {u} v {v}");
            }
        }
        // Greys never reach the big table.
        assert!(!table.chroma_may_colour(128, 128));
    }

    #[test]
    fn hsv_of_the_palette_is_its_documented_hue() {
        for colour in Colour::ALL {
            let hsv = rgb_to_hsv(colour.print_srgb());
            let diff = (hsv.hue_deg - colour.hue_deg()).abs();
            assert!(diff.min(360.0 - diff) < 3.0, "{colour:?}: {hsv:?}");
        }
    }
}
