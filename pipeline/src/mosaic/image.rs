//! The rendered mosaic: RGBA8 rows, and a binary PPM writer (no image
//! crate: PPM needs none, and any viewer or `convert` reads it).

use std::io::Write;
use std::path::Path;

use crate::error::Error;

/// An RGBA8 mosaic, rows top to bottom, 4 bytes per pixel, no padding.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct MosaicImage {
    /// Columns.
    pub width: u32,
    /// Rows.
    pub height: u32,
    /// `width * height * 4` bytes, R G B A per pixel.
    pub rgba: Vec<u8>,
}

impl MosaicImage {
    /// Sets the size, keeping the buffer's allocation where it suffices.
    pub fn resize(&mut self, width: u32, height: u32) {
        self.width = width;
        self.height = height;
        self.rgba.resize(width as usize * height as usize * 4, 0);
    }

    /// The pixel at (col, row); `None` outside the image.
    pub fn get(&self, col: u32, row: u32) -> Option<[u8; 4]> {
        if col >= self.width || row >= self.height {
            return None;
        }
        let i = (row as usize * self.width as usize + col as usize) * 4;
        Some([self.rgba[i], self.rgba[i + 1], self.rgba[i + 2], self.rgba[i + 3]])
    }

    /// Binary PPM (P6) bytes: RGB, the alpha dropped (unseen pixels are
    /// black).
    pub fn to_ppm(&self) -> Vec<u8> {
        let mut out = format!("P6\n{} {}\n255\n", self.width, self.height).into_bytes();
        out.reserve(self.rgba.len() / 4 * 3);
        for px in self.rgba.chunks_exact(4) {
            out.extend_from_slice(&px[..3]);
        }
        out
    }

    /// Writes [`MosaicImage::to_ppm`] to `path`.
    pub fn write_ppm(&self, path: &Path) -> Result<(), Error> {
        let io = |source| Error::Io { path: path.to_path_buf(), source };
        let mut file = std::fs::File::create(path).map_err(io)?;
        file.write_all(&self.to_ppm()).map_err(io)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ppm_has_a_header_and_rgb_triples() {
        let mut image = MosaicImage::default();
        image.resize(2, 1);
        image.rgba.copy_from_slice(&[1, 2, 3, 255, 4, 5, 6, 0]);
        assert_eq!(image.to_ppm(), b"P6\n2 1\n255\n\x01\x02\x03\x04\x05\x06");
        assert_eq!(image.get(1, 0), Some([4, 5, 6, 0]));
        assert_eq!(image.get(2, 0), None);
        let path = std::env::temp_dir().join(format!("nadir-mosaic-{}.ppm", std::process::id()));
        image.write_ppm(&path).unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), image.to_ppm());
        std::fs::remove_file(&path).unwrap();
        let err = image.write_ppm(Path::new("/nonexistent-dir/m.ppm")).unwrap_err();
        assert!(err.to_string().contains("/nonexistent-dir/m.ppm"), "{err}");
    }
}
