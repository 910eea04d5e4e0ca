//! 8-bit RGB <-> YUV 4:2:0 with the BT.601 matrix in limited ("TV", MPEG)
//! range, the colour the videos of nadir are tagged with.
//!
//! Contract: Y in 16..=235 for RGB black..white, U and V in 16..=240, 128
//! for greys. Chroma is the mean of each 2x2 block (centre siting); both
//! image sides must be even. The integer forward matrix is the usual
//! 8-bit one (`(66 R + 129 G + 25 B + 128) >> 8) + 16` ...), accurate to one
//! level against the exact BT.601 coefficients.

pub use nadir_stitching::rig::{ColourMatrix, ColourRange};

/// An 8-bit RGB image, rows top to bottom, 3 bytes per pixel, no padding.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RgbImage {
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// `width * height * 3` bytes, R G B per pixel.
    pub data: Vec<u8>,
}

impl RgbImage {
    /// A black image.
    pub fn new(width: u32, height: u32) -> Self {
        Self { width, height, data: vec![0; width as usize * height as usize * 3] }
    }

    /// An image of one colour.
    pub fn filled(width: u32, height: u32, rgb: [u8; 3]) -> Self {
        let data = rgb.iter().copied().cycle().take(width as usize * height as usize * 3).collect();
        Self { width, height, data }
    }

    /// The colour of pixel (u, v); `None` outside the image.
    pub fn get(&self, u: u32, v: u32) -> Option<[u8; 3]> {
        if u >= self.width || v >= self.height {
            return None;
        }
        let i = (v as usize * self.width as usize + u as usize) * 3;
        Some([self.data[i], self.data[i + 1], self.data[i + 2]])
    }
}

/// A YUV 4:2:0 planar image (yuv420p), planes without padding: the
/// pipeline's owned frame, [`crate::frame::OwnedYuvFrame`].
pub use crate::frame::OwnedYuvFrame as Yuv420Image;

impl Yuv420Image {
    /// An image of the given even size, mid grey.
    pub fn new(width: u32, height: u32) -> Self {
        let luma = width as usize * height as usize;
        Self { width, height, y: vec![126; luma], u: vec![128; luma / 4], v: vec![128; luma / 4] }
    }

    /// Converts RGB to BT.601 limited-range 4:2:0. `None` when a side is
    /// odd (4:2:0 needs even sides).
    pub fn from_rgb_bt601(rgb: &RgbImage) -> Option<Self> {
        let mut out = Self::new(rgb.width, rgb.height);
        out.set_from_rgb_bt601(rgb).then_some(out)
    }

    /// Like [`Yuv420Image::from_rgb_bt601`] into this image's buffers (no
    /// allocation per frame). Returns false, leaving the image as it was,
    /// when the sizes differ or a side is odd.
    pub fn set_from_rgb_bt601(&mut self, rgb: &RgbImage) -> bool {
        let (w, h) = (rgb.width as usize, rgb.height as usize);
        if w % 2 != 0 || h % 2 != 0 || rgb.width != self.width || rgb.height != self.height {
            return false;
        }
        let cw = w / 2;
        for by in 0..h / 2 {
            let row0 = &rgb.data[(2 * by) * w * 3..(2 * by + 1) * w * 3];
            let row1 = &rgb.data[(2 * by + 1) * w * 3..(2 * by + 2) * w * 3];
            let (y_top, y_rest) = self.y[(2 * by) * w..(2 * by + 2) * w].split_at_mut(w);
            let u_row = &mut self.u[by * cw..(by + 1) * cw];
            let v_row = &mut self.v[by * cw..(by + 1) * cw];
            for bx in 0..cw {
                let mut sum = [0i32; 3];
                for (row, y_out) in [(row0, &mut *y_top), (row1, &mut *y_rest)] {
                    for dx in 0..2 {
                        let i = (2 * bx + dx) * 3;
                        let (r, g, b) = (row[i] as i32, row[i + 1] as i32, row[i + 2] as i32);
                        y_out[2 * bx + dx] = luma_bt601(r, g, b);
                        sum[0] += r;
                        sum[1] += g;
                        sum[2] += b;
                    }
                }
                // Chroma of the block mean; the +2 rounds the division by 4.
                let (r, g, b) = ((sum[0] + 2) >> 2, (sum[1] + 2) >> 2, (sum[2] + 2) >> 2);
                u_row[bx] = (((-38 * r - 74 * g + 112 * b + 128) >> 8) + 128) as u8;
                v_row[bx] = (((112 * r - 94 * g - 18 * b + 128) >> 8) + 128) as u8;
            }
        }
        true
    }

    /// Converts back to RGB (BT.601 limited range, chroma replicated over
    /// each 2x2 block), the inverse a decoder applies.
    pub fn to_rgb_bt601(&self) -> RgbImage {
        let (w, h) = (self.width as usize, self.height as usize);
        let mut rgb = RgbImage::new(self.width, self.height);
        for v in 0..h {
            for u in 0..w {
                let c = (v / 2) * (w / 2) + u / 2;
                let px = ycbcr_to_rgb(self.y[v * w + u].into(), self.u[c].into(), self.v[c].into());
                rgb.data[(v * w + u) * 3..(v * w + u) * 3 + 3].copy_from_slice(&px);
            }
        }
        rgb
    }
}

/// BT.601 limited-range luma of one 8-bit RGB pixel.
#[inline]
pub fn luma_bt601(r: i32, g: i32, b: i32) -> u8 {
    (((66 * r + 129 * g + 25 * b + 128) >> 8) + 16) as u8
}

/// BT.601 limited-range Y, Cb, Cr (any real values: decoded levels, or
/// interpolated ones) to 8-bit RGB, rounded half up and clamped: the one
/// YCbCr -> RGB conversion of nadir (the colour table, the mosaic's CPU
/// reference, pictures; `shaders/mosaic.wgsl` follows it on the GPU).
pub fn ycbcr_to_rgb(y: f64, cb: f64, cr: f64) -> [u8; 3] {
    ColourStandard::BT601_LIMITED.ycbcr_to_rgb(y, cb, cr)
}

/// 8-bit RGB to BT.601 limited-range Y, Cb, Cr, exact (unrounded): the
/// inverse of [`ycbcr_to_rgb`] before its rounding, and the oracle of the
/// integer path of [`Yuv420Image::from_rgb_bt601`].
pub fn rgb_to_ycbcr(rgb: [f64; 3]) -> [f64; 3] {
    ColourStandard::BT601_LIMITED.rgb_to_ycbcr(rgb)
}

/// How a video's YUV values mean RGB: matrix and range (markers.md,
/// Palette: HSV is taken of the RGB the stream's own matrix and range
/// give). The default, BT.601 limited range, is what a stream that says
/// nothing is taken to be.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct ColourStandard {
    /// The YCbCr matrix.
    pub matrix: ColourMatrix,
    /// The value range.
    pub range: ColourRange,
}

impl ColourStandard {
    /// BT.601 limited range: nadir's own videos, and streams that say nothing.
    pub const BT601_LIMITED: Self =
        Self { matrix: ColourMatrix::Bt601, range: ColourRange::Limited };

    /// Every standard, in [`ColourStandard::index`] order.
    pub const ALL: [Self; 4] = [
        Self::BT601_LIMITED,
        Self { matrix: ColourMatrix::Bt601, range: ColourRange::Full },
        Self { matrix: ColourMatrix::Bt709, range: ColourRange::Limited },
        Self { matrix: ColourMatrix::Bt709, range: ColourRange::Full },
    ];

    /// This standard with a rig's `colour_matrix` and `colour_range`
    /// (each where given) in place of its own.
    pub fn overridden(self, matrix: Option<ColourMatrix>, range: Option<ColourRange>) -> Self {
        Self { matrix: matrix.unwrap_or(self.matrix), range: range.unwrap_or(self.range) }
    }

    /// Position in [`ColourStandard::ALL`] (a table slot).
    pub fn index(self) -> usize {
        2 * (self.matrix == ColourMatrix::Bt709) as usize
            + (self.range == ColourRange::Full) as usize
    }

    /// (Kr, Kg, Kb, 2 (1 - Kr), 2 (1 - Kb)) as literals, so that BT.601's
    /// conversion is bit for bit the one the colour table always had.
    fn coefficients(self) -> [f64; 5] {
        match self.matrix {
            ColourMatrix::Bt601 => [0.299, 0.587, 0.114, 1.402, 1.772],
            ColourMatrix::Bt709 => [0.2126, 0.7152, 0.0722, 1.5748, 1.8556],
        }
    }

    /// (luma scale, chroma scale, black level) from code values to [0,
    /// 255], and the inverse scales (literals too, for the same reason).
    fn scales(self) -> (f64, f64, f64, [f64; 2]) {
        match self.range {
            ColourRange::Limited => {
                (255.0 / 219.0, 255.0 / 224.0, 16.0, [219.0 / 255.0, 224.0 / 255.0])
            }
            ColourRange::Full => (1.0, 1.0, 0.0, [1.0, 1.0]),
        }
    }

    /// Y, Cb, Cr (any real values) to 8-bit RGB, rounded half up and
    /// clamped.
    pub fn ycbcr_to_rgb(self, y: f64, cb: f64, cr: f64) -> [u8; 3] {
        let [kr, kg, kb, cr_to_r, cb_to_b] = self.coefficients();
        let (luma_scale, chroma_scale, black, _) = self.scales();
        let c = luma_scale * (y - black);
        let d = chroma_scale * (cb - 128.0);
        let e = chroma_scale * (cr - 128.0);
        let r = c + cr_to_r * e;
        let g = c - (cb_to_b * kb / kg * d + cr_to_r * kr / kg * e);
        let b = c + cb_to_b * d;
        [r, g, b].map(|x| (x + 0.5).floor().clamp(0.0, 255.0) as u8)
    }

    /// 8-bit RGB (as reals) to exact, unrounded Y, Cb, Cr.
    pub fn rgb_to_ycbcr(self, rgb: [f64; 3]) -> [f64; 3] {
        let [kr, kg, kb, cr_to_r, cb_to_b] = self.coefficients();
        let (.., black, [to_luma, to_chroma]) = self.scales();
        let [r, g, b] = rgb;
        let y = kr * r + kg * g + kb * b;
        let u = (b - y) / cb_to_b;
        let v = (r - y) / cr_to_r;
        [black + to_luma * y, 128.0 + to_chroma * u, 128.0 + to_chroma * v]
    }

    /// "BT.709 full range", for logs.
    pub fn describe(self) -> String {
        let matrix = match self.matrix {
            ColourMatrix::Bt601 => "BT.601",
            ColourMatrix::Bt709 => "BT.709",
        };
        let range = match self.range {
            ColourRange::Limited => "limited",
            ColourRange::Full => "full",
        };
        format!("{matrix} {range} range")
    }
}

impl std::fmt::Display for ColourStandard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.describe())
    }
}

impl Yuv420Image {
    /// Converts RGB to 4:2:0 in `standard` (exact conversion, rounded; the
    /// chroma of each 2x2 block's mean RGB). BT.601 limited range takes the
    /// integer path of [`Yuv420Image::set_from_rgb_bt601`]. Returns false
    /// as that does on a size mismatch.
    pub fn set_from_rgb(&mut self, rgb: &RgbImage, standard: ColourStandard) -> bool {
        if standard == ColourStandard::BT601_LIMITED {
            return self.set_from_rgb_bt601(rgb);
        }
        let (w, h) = (rgb.width as usize, rgb.height as usize);
        if w % 2 != 0 || h % 2 != 0 || rgb.width != self.width || rgb.height != self.height {
            return false;
        }
        let level = |x: f64| x.round().clamp(0.0, 255.0) as u8;
        let cw = w / 2;
        for by in 0..h / 2 {
            for bx in 0..cw {
                let mut sum = [0.0f64; 3];
                for (dy, dx) in [(0, 0), (0, 1), (1, 0), (1, 1)] {
                    let (row, col) = (2 * by + dy, 2 * bx + dx);
                    let i = (row * w + col) * 3;
                    let px = [0, 1, 2].map(|k| f64::from(rgb.data[i + k]));
                    self.y[row * w + col] = level(standard.rgb_to_ycbcr(px)[0]);
                    for k in 0..3 {
                        sum[k] += px[k];
                    }
                }
                let [_, u, v] = standard.rgb_to_ycbcr(sum.map(|x| x / 4.0));
                self.u[by * cw + bx] = level(u);
                self.v[by * cw + bx] = level(v);
            }
        }
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Exact BT.601 limited range, the scalar oracle of the integer path.
    fn exact(rgb: [u8; 3]) -> [f64; 3] {
        rgb_to_ycbcr(rgb.map(f64::from))
    }

    #[test]
    fn the_exact_conversions_invert_each_other() {
        for rgb in [[220u8, 35, 35], [35, 200, 200], [128, 128, 128], [0, 0, 0], [255, 255, 255]] {
            let [y, u, v] = rgb_to_ycbcr(rgb.map(f64::from));
            assert_eq!(ycbcr_to_rgb(y, u, v), rgb);
        }
        // Out of range levels clamp; ties round up.
        assert_eq!(ycbcr_to_rgb(0.0, 128.0, 128.0), [0, 0, 0]);
        assert_eq!(ycbcr_to_rgb(255.0, 128.0, 128.0), [255, 255, 255]);
        assert_eq!(ycbcr_to_rgb(16.0 + 0.5 * 219.0 / 255.0, 128.0, 128.0), [1, 1, 1]);
    }

    #[test]
    fn black_white_and_grey_land_on_the_limited_range_ends() {
        for (rgb, y) in [([0, 0, 0], 16), ([255, 255, 255], 235), ([128, 128, 128], 126)] {
            let image = Yuv420Image::from_rgb_bt601(&RgbImage::filled(4, 2, rgb)).unwrap();
            assert!(image.y.iter().all(|&v| v == y), "{rgb:?}: {:?}", image.y);
            assert!(image.u.iter().chain(&image.v).all(|&c| c == 128), "{rgb:?}");
        }
    }

    #[test]
    fn integer_matrix_is_within_one_level_of_the_exact_one() {
        for r in (0..=255).step_by(15) {
            for g in (0..=255).step_by(15) {
                for b in (0..=255).step_by(15) {
                    let rgb = [r as u8, g as u8, b as u8];
                    let image = Yuv420Image::from_rgb_bt601(&RgbImage::filled(2, 2, rgb)).unwrap();
                    let want = exact(rgb);
                    let got = [image.y[0], image.u[0], image.v[0]];
                    for (got, want) in got.iter().zip(want) {
                        assert!((*got as f64 - want).abs() <= 1.0, "{rgb:?}: {got} vs {want}");
                    }
                }
            }
        }
    }

    #[test]
    fn round_trip_keeps_palette_colours_within_a_few_levels() {
        for rgb in [[220, 35, 35], [35, 180, 35], [35, 35, 220], [220, 220, 35], [90, 90, 88]] {
            let back =
                Yuv420Image::from_rgb_bt601(&RgbImage::filled(2, 2, rgb)).unwrap().to_rgb_bt601();
            let px = back.get(1, 1).unwrap();
            for (a, b) in px.iter().zip(rgb) {
                assert!((*a as i32 - b as i32).abs() <= 3, "{rgb:?} -> {px:?}");
            }
        }
    }

    #[test]
    fn chroma_is_the_block_mean_and_odd_sizes_are_refused() {
        let mut rgb = RgbImage::new(2, 2);
        rgb.data[0..3].copy_from_slice(&[255, 0, 0]);
        let image = Yuv420Image::from_rgb_bt601(&rgb).unwrap();
        // A quarter-red block: Cr a quarter of full red's 240 - 128.
        assert!((image.v[0] as i32 - (128 + 112 / 4)).abs() <= 1, "{}", image.v[0]);
        assert_eq!(Yuv420Image::from_rgb_bt601(&RgbImage::new(3, 2)), None);
    }
}
