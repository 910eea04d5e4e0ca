//! Frames as the decoder hands them over: YUV 4:2:0 planes, borrowed.

/// One camera frame in planar YUV 4:2:0 (yuv420p), borrowed from its owner
/// (the decoder, or an embedding host). Width and height are even; the
/// chroma planes are `width / 2` x `height / 2` samples.
#[derive(Debug, Clone, Copy)]
pub struct YuvFrame<'a> {
    /// Luma width, pixels.
    pub width: u32,
    /// Luma height, pixels.
    pub height: u32,
    /// Luma plane, `y_stride` bytes per row, at least `height` rows.
    pub y: &'a [u8],
    /// Bytes per luma row (>= width).
    pub y_stride: usize,
    /// Cb plane, `uv_stride` bytes per row.
    pub u: &'a [u8],
    /// Cr plane, `uv_stride` bytes per row.
    pub v: &'a [u8],
    /// Bytes per chroma row (>= width / 2).
    pub uv_stride: usize,
}

/// Why a frame's planes do not fit its declared size: the reason carried
/// by [`Error::Frame`](crate::Error::Frame), which names the camera.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum FrameFault {
    /// Odd or zero sizes cannot be 4:2:0 cells.
    OddSize {
        /// Declared width.
        width: u32,
        /// Declared height.
        height: u32,
    },
    /// A plane is shorter than its stride and rows require.
    ShortPlane {
        /// "Y", "U" or "V".
        plane: &'static str,
        /// Bytes given.
        got: usize,
        /// Bytes required.
        need: usize,
        /// Declared width.
        width: u32,
        /// Declared height.
        height: u32,
    },
}

impl std::fmt::Display for FrameFault {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            FrameFault::OddSize { width, height } => {
                write!(f, "frame size {width}x{height}: width and height must be even and non-zero")
            }
            FrameFault::ShortPlane { plane, got, need, width, height } => {
                write!(f, "{plane} plane has {got} bytes, {need} needed for {width}x{height}")
            }
        }
    }
}

impl<'a> YuvFrame<'a> {
    /// Chroma (cell) width: one cell per 2x2 luma block.
    pub fn cell_width(&self) -> usize {
        self.width as usize / 2
    }

    /// Chroma (cell) height.
    pub fn cell_height(&self) -> usize {
        self.height as usize / 2
    }

    /// The cell grid, (width, height) in cells.
    pub fn cell_grid(&self) -> (u32, u32) {
        (self.cell_width() as u32, self.cell_height() as u32)
    }

    /// Checks sizes and strides against the planes' lengths.
    pub fn validate(&self) -> Result<(), FrameFault> {
        let (width, height) = (self.width, self.height);
        if width == 0 || height == 0 || width % 2 == 1 || height % 2 == 1 {
            return Err(FrameFault::OddSize { width, height });
        }
        let need = |stride: usize, row: usize, rows: usize| stride * (rows - 1) + row;
        let checks = [
            ("Y", self.y.len(), self.y_stride, width as usize, height as usize),
            ("U", self.u.len(), self.uv_stride, self.cell_width(), self.cell_height()),
            ("V", self.v.len(), self.uv_stride, self.cell_width(), self.cell_height()),
        ];
        for (plane, got, stride, row, rows) in checks {
            let need = if stride < row { usize::MAX } else { need(stride, row, rows) };
            if got < need {
                return Err(FrameFault::ShortPlane { plane, got, need, width, height });
            }
        }
        Ok(())
    }
}

/// An owned yuv420p frame with tight strides, for tests, benches and the
/// simulator.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct OwnedYuvFrame {
    /// Luma width.
    pub width: u32,
    /// Luma height.
    pub height: u32,
    /// `width * height` bytes.
    pub y: Vec<u8>,
    /// `width / 2 * height / 2` bytes.
    pub u: Vec<u8>,
    /// `width / 2 * height / 2` bytes.
    pub v: Vec<u8>,
}

impl OwnedYuvFrame {
    /// A frame filled with one colour.
    pub fn filled(width: u32, height: u32, yuv: [u8; 3]) -> Self {
        let luma = width as usize * height as usize;
        Self {
            width,
            height,
            y: vec![yuv[0]; luma],
            u: vec![yuv[1]; luma / 4],
            v: vec![yuv[2]; luma / 4],
        }
    }

    /// Makes this a tight copy of `frame` (any strides), reusing this
    /// frame's buffers.
    pub fn copy_from(&mut self, frame: &YuvFrame<'_>) {
        let (width, cell_width) = (frame.width as usize, frame.cell_width());
        self.width = frame.width;
        self.height = frame.height;
        let rows = frame.height as usize;
        self.y.resize(width * rows, 0);
        copy_plane_rows(&mut self.y, width, frame.y, frame.y_stride, width, rows);
        let rows = frame.cell_height();
        for (out, plane) in [(&mut self.u, frame.u), (&mut self.v, frame.v)] {
            out.resize(cell_width * rows, 0);
            copy_plane_rows(out, cell_width, plane, frame.uv_stride, cell_width, rows);
        }
    }

    /// Borrows it as a [`YuvFrame`].
    pub fn as_frame(&self) -> YuvFrame<'_> {
        YuvFrame {
            width: self.width,
            height: self.height,
            y: &self.y,
            y_stride: self.width as usize,
            u: &self.u,
            v: &self.v,
            uv_stride: self.width as usize / 2,
        }
    }
}

/// Copies `rows` rows of `width` bytes from `src`, rows `src_stride`
/// apart, to `dst`, rows `dst_stride` apart: the one plane packer (padded
/// to tight, tight to padded; one copy when both are tight).
///
/// # Panics
/// If either plane is too short for its rows.
pub fn copy_plane_rows(
    dst: &mut [u8],
    dst_stride: usize,
    src: &[u8],
    src_stride: usize,
    width: usize,
    rows: usize,
) {
    if rows == 0 || width == 0 {
        return;
    }
    if dst_stride == width && src_stride == width {
        dst[..width * rows].copy_from_slice(&src[..width * rows]);
        return;
    }
    for row in 0..rows {
        let (to, from) = (row * dst_stride, row * src_stride);
        dst[to..to + width].copy_from_slice(&src[from..from + width]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_padded_frame_copies_to_the_same_tight_frame_and_back() {
        let tight = OwnedYuvFrame {
            width: 4,
            height: 2,
            y: (0..8).collect(),
            u: vec![100, 101],
            v: vec![200, 201],
        };
        // The same frame with 3 bytes of padding per row, as decoders give.
        let mut padded_y = vec![0xEE; 2 * 7];
        copy_plane_rows(&mut padded_y, 7, &tight.y, 4, 4, 2);
        assert_eq!(&padded_y[7..11], &[4, 5, 6, 7]);
        let (u, v) = ([100, 101, 0xEE, 0xEE], [200, 201, 0xEE, 0xEE]);
        let padded =
            YuvFrame { y: &padded_y, y_stride: 7, u: &u, v: &v, uv_stride: 4, ..tight.as_frame() };
        padded.validate().unwrap();
        let mut copy = OwnedYuvFrame::filled(64, 64, [1, 2, 3]);
        copy.copy_from(&padded);
        assert_eq!(copy, tight);
    }
}
