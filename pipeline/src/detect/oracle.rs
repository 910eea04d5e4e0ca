//! Scalar oracles the fast backends are held equal to, and frames made
//! from class images for their tests.

use std::collections::VecDeque;

use super::lut::{table_index, ColourTable, TABLE_LEN};
use super::subcell::{self, CellRole};
use super::Blob;
use crate::frame::{OwnedYuvFrame, YuvFrame};

/// Connected components of a class image (`width * height` cells, 0 =
/// background) by breadth-first flood fill, 8-connected, with the same
/// cell statistics as the backends (no sub-cell moments: see
/// [`flood_fill_frame`]); raster order of first cells.
pub fn flood_fill_blobs(classes: &[u8], width: usize, height: usize) -> Vec<Blob> {
    flood_fill_labels(classes, width, height).0
}

/// [`flood_fill_blobs`] with each blob's sub-cell moments from `frame`'s
/// luma and chroma (its cell grid `width` x `height`, classes `classes`), through a
/// whole-frame label image: what the backends compute.
pub fn flood_fill_frame(
    frame: &YuvFrame<'_>,
    classes: &[u8],
    width: usize,
    height: usize,
) -> Vec<Blob> {
    let (mut blobs, labels) = flood_fill_labels(classes, width, height);
    for (index, blob) in blobs.iter_mut().enumerate() {
        let role = |x: i64, y: i64| {
            if x < 0 || y < 0 || x >= width as i64 || y >= height as i64 {
                return CellRole::Other;
            }
            let cell = y as usize * width + x as usize;
            if labels[cell] == index as u32 {
                CellRole::Member
            } else if classes[cell] == 0 {
                CellRole::Zero
            } else {
                CellRole::Other
            }
        };
        let luma = |u: u32, v: u32| frame.y[v as usize * frame.y_stride + u as usize];
        let chroma = |x: u32, y: u32| {
            let i = y as usize * frame.uv_stride + x as usize;
            (frame.u[i], frame.v[i])
        };
        blob.fine = subcell::refine_blob(blob, role, luma, chroma);
    }
    blobs
}

/// The blobs and each cell's blob index (`u32::MAX` for class 0).
fn flood_fill_labels(classes: &[u8], width: usize, height: usize) -> (Vec<Blob>, Vec<u32>) {
    assert_eq!(classes.len(), width * height, "class image size");
    let mut labels = vec![u32::MAX; classes.len()];
    let mut seen = vec![false; classes.len()];
    let mut blobs = Vec::new();
    let mut queue = VecDeque::new();
    for start in 0..classes.len() {
        if seen[start] || classes[start] == 0 {
            continue;
        }
        let class = classes[start];
        let (x0, y0) = ((start % width) as u32, (start / width) as u32);
        let mut blob = Blob::empty(class, x0, y0);
        seen[start] = true;
        queue.push_back(start);
        while let Some(cell) = queue.pop_front() {
            labels[cell] = blobs.len() as u32;
            let (x, y) = ((cell % width) as u64, (cell / width) as u64);
            blob.m00 += 1;
            blob.m10 += x;
            blob.m01 += y;
            blob.m20 += x * x;
            blob.m11 += x * y;
            blob.m02 += y * y;
            blob.bbox.x_min = blob.bbox.x_min.min(x as u32);
            blob.bbox.x_max = blob.bbox.x_max.max(x as u32);
            blob.bbox.y_min = blob.bbox.y_min.min(y as u32);
            blob.bbox.y_max = blob.bbox.y_max.max(y as u32);
            for dy in -1i64..=1 {
                for dx in -1i64..=1 {
                    let (nx, ny) = (x as i64 + dx, y as i64 + dy);
                    if nx < 0 || ny < 0 || nx >= width as i64 || ny >= height as i64 {
                        continue;
                    }
                    let next = ny as usize * width + nx as usize;
                    if !seen[next] && classes[next] == class {
                        seen[next] = true;
                        queue.push_back(next);
                    }
                }
            }
        }
        blobs.push(blob);
    }
    (blobs, labels)
}

/// A (Y, U, V) sample that `table` classifies as `class`, for each class
/// 0..=6 the table produces; `None` where no bin has that class.
pub fn representative_samples(table: &ColourTable) -> [Option<[u8; 3]>; 7] {
    let mut samples = [None; 7];
    // Prefer mid-bin, mid-brightness samples: scan from bright to dark.
    for y in (0..=255u8).rev().step_by(8) {
        for u in (2..=255u8).step_by(4) {
            for v in (2..=255u8).step_by(4) {
                let class = table.classify(y, u, v) as usize;
                debug_assert!(table_index(y, u, v) < TABLE_LEN);
                if class < samples.len() && samples[class].is_none() {
                    samples[class] = Some([y, u, v]);
                }
            }
        }
    }
    samples
}

/// A yuv420p frame of `2 * width` x `2 * height` pixels whose cell classes
/// under `table` are exactly `classes`; luma varies inside each 2x2 block
/// (the block mean stays the sample's) to exercise the averaging rule.
pub fn frame_from_classes(
    table: &ColourTable,
    classes: &[u8],
    width: usize,
    height: usize,
) -> OwnedYuvFrame {
    let samples = representative_samples(table);
    let mut frame = OwnedYuvFrame::filled(2 * width as u32, 2 * height as u32, [0, 128, 128]);
    let luma_width = 2 * width;
    for (cell, &class) in classes.iter().enumerate() {
        let [y, u, v] = samples[class as usize].expect("table has a sample for every class used");
        let (cx, cy) = (cell % width, cell / width);
        // +1, -1, +1, -1 around the mean keeps the rounded mean at y.
        let (hi, lo) = (y.saturating_add(1), y.saturating_sub(1));
        let (hi, lo) = if hi as u16 + lo as u16 == 2 * y as u16 { (hi, lo) } else { (y, y) };
        frame.y[2 * cy * luma_width + 2 * cx] = hi;
        frame.y[2 * cy * luma_width + 2 * cx + 1] = lo;
        frame.y[(2 * cy + 1) * luma_width + 2 * cx] = lo;
        frame.y[(2 * cy + 1) * luma_width + 2 * cx + 1] = hi;
        frame.u[cell] = u;
        frame.v[cell] = v;
    }
    frame
}

/// An adversarial class image: a square spiral of class 1 with 1-cell
/// walls and corridors, one blob whose union-find merges arrive late.
pub fn spiral(size: usize) -> Vec<u8> {
    let mut cells = vec![0u8; size * size];
    let (mut x0, mut y0, mut x1, mut y1) = (0i64, 0i64, size as i64 - 1, size as i64 - 1);
    while x0 <= x1 && y0 <= y1 {
        for x in x0..=x1 {
            cells[y0 as usize * size + x as usize] = 1;
            cells[y1 as usize * size + x as usize] = 1;
        }
        for y in y0..=y1 {
            cells[y as usize * size + x1 as usize] = 1;
        }
        for y in (y0 + 2)..=y1 {
            cells[y as usize * size + x0 as usize] = 1;
        }
        if x0 + 2 <= x1 {
            cells[(y0 + 2) as usize * size + (x0 + 1) as usize] = 1;
        }
        (x0, y0, x1, y1) = (x0 + 2, y0 + 2, x1 - 2, y1 - 2);
    }
    cells
}

/// A U of class 1 around a bar of class 2 (5 x 4 cells): the U's two arms
/// meet only in its last row, so their runs merge late.
#[rustfmt::skip]
pub const U_SHAPE: [u8; 20] = [
    1, 0, 0, 0, 1,
    1, 0, 2, 0, 1,
    1, 0, 2, 0, 1,
    1, 1, 1, 1, 1,
];

/// A random class image, raster order: each cell is one of classes
/// 1..=`classes` with probability `density`, else 0 (xorshift64 from `seed`).
pub fn noise(width: usize, height: usize, density: f64, classes: u8, seed: u64) -> Vec<u8> {
    let mut state = seed | 1;
    (0..width * height)
        .map(|_| {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            let r = (state >> 11) as f64 / (1u64 << 53) as f64;
            if r < density {
                1 + (state % classes as u64) as u8
            } else {
                0
            }
        })
        .collect()
}
