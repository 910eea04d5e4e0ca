//! Colour classification by lookup table from quantised (Y, U, V).
//!
//! The HSV ranges of markers.md (or a deployment's own) are turned once, on
//! the CPU, into a table indexed by `(Y >> 3, U >> 2, V >> 2)`: 32 x 64 x 64
//! entries, one byte each (128 KiB). Every backend, CPU or GPU, classifies
//! through this same table, so their class images are identical by
//! construction. Each entry holds the class of its bin's centre, converted
//! to 8-bit RGB with BT.601 limited range (what H.264 streams carry when
//! they say nothing) and then to HSV.
//!
//! Class 0 is "no colour"; classes 1..=6 are [`Colour::ALL`] in hue order.

use nadir_stitching::rig::Colour;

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

/// BT.601 limited-range YCbCr to 8-bit RGB, rounded and clamped.
pub fn yuv_to_rgb(y: f64, u: f64, v: f64) -> [u8; 3] {
    let c = 255.0 / 219.0 * (y - 16.0);
    let d = u - 128.0;
    let e = v - 128.0;
    let r = c + 255.0 / 224.0 * 1.402 * e;
    let g = c - 255.0 / 224.0 * (1.772 * 0.114 / 0.587 * d + 1.402 * 0.299 / 0.587 * e);
    let b = c + 255.0 / 224.0 * 1.772 * d;
    [r, g, b].map(|x| x.round().clamp(0.0, 255.0) as u8)
}

/// 8-bit RGB to BT.601 limited-range YCbCr (the inverse of [`yuv_to_rgb`]
/// before rounding); the simulator and tests use it to make frames.
pub fn rgb_to_yuv(rgb: [f64; 3]) -> [f64; 3] {
    let [r, g, b] = rgb;
    let y = 0.299 * r + 0.587 * g + 0.114 * b;
    let u = (b - y) / 1.772;
    let v = (r - y) / 1.402;
    [16.0 + 219.0 / 255.0 * y, 128.0 + 224.0 / 255.0 * u, 128.0 + 224.0 / 255.0 * v]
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
    ranges: Vec<HsvRange>,
}

impl std::fmt::Debug for ColourTable {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ColourTable").field("ranges", &self.ranges).finish_non_exhaustive()
    }
}

impl Default for ColourTable {
    fn default() -> Self {
        Self::new(&default_ranges())
    }
}

impl ColourTable {
    /// Builds the table from HSV ranges. Where ranges overlap, the first
    /// listed wins.
    pub fn new(ranges: &[HsvRange]) -> Self {
        let mut classes = vec![0u8; TABLE_LEN].into_boxed_slice();
        for (index, class) in classes.iter_mut().enumerate() {
            let (y, u, v) = bin_centre(index);
            *class = classify_hsv(ranges, rgb_to_hsv(yuv_to_rgb(y, u, v)));
        }
        let chroma_bins = 1 << (2 * UV_BITS);
        let mut chroma_may_colour = vec![false; chroma_bins].into_boxed_slice();
        for (index, &class) in classes.iter().enumerate() {
            chroma_may_colour[index & (chroma_bins - 1)] |= class != 0;
        }
        Self { classes, chroma_may_colour, ranges: ranges.to_vec() }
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

    /// What a camera makes of a print colour: gain and white balance per
    /// channel, then BT.601 limited-range YUV, rounded.
    fn seen(rgb: [u8; 3], gain: [f64; 3]) -> (u8, u8, u8) {
        let lit = [0, 1, 2].map(|i| (rgb[i] as f64 * gain[i]).clamp(0.0, 255.0));
        let [y, u, v] = rgb_to_yuv(lit).map(|x| x.round().clamp(0.0, 255.0) as u8);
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
    fn yuv_rgb_conversions_invert_each_other() {
        for rgb in [[220u8, 35, 35], [35, 200, 200], [128, 128, 128], [0, 0, 0], [255, 255, 255]] {
            let [y, u, v] = rgb_to_yuv(rgb.map(|c| c as f64));
            assert_eq!(yuv_to_rgb(y, u, v), rgb);
        }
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
