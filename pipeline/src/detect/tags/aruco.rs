//! OpenCV's ArUco dictionaries as families of the AprilTag library.
//!
//! An ArUco marker is an n x n grid of bits inside a one-bit black border,
//! like an AprilTag, so the library's quad finder and decoder read it once
//! it is described as a family: its codes, where each bit lies, and the
//! border. The library tries the four rotations of a code by rotating the
//! code word a quarter of its bits at a time, so the bits are listed in
//! four runs, each the previous one turned a quarter (as the library's own
//! families are laid out; the centre bit of an odd grid last). The code
//! words are the dictionary's bits (`aruco_data`, 1 = white, row-major)
//! read in that order.

use std::ffi::CString;

use apriltag_sys as sys;
use nadir_stitching::rig::ArucoDictionary;

use super::aruco_data::{ArucoDictionaryData, ARUCO_DICTIONARIES};

/// The data of a dictionary nadir carries.
pub(crate) fn data(dictionary: ArucoDictionary) -> Option<&'static ArucoDictionaryData> {
    let name = dictionary.name();
    ARUCO_DICTIONARIES.iter().find(|d| d.name == name)
}

/// The bit positions (column, row within the data grid, from 0) in the
/// library's order: four runs, each the previous turned a quarter
/// clockwise in image coordinates ((x, y) -> (n - 1 - y, x)), then the
/// centre of an odd grid.
pub(crate) fn bit_order(n: u32) -> Vec<(u32, u32)> {
    // One position of each orbit of four: the top-left block, one column
    // narrower than tall where n is odd.
    let (columns, rows) = (n / 2, n.div_ceil(2));
    let mut first: Vec<(u32, u32)> = Vec::new();
    for y in 0..rows {
        for x in 0..columns {
            first.push((x, y));
        }
    }
    let turn = |(x, y): (u32, u32)| (n - 1 - y, x);
    let mut order = Vec::with_capacity((n * n) as usize);
    let mut run = first;
    for _ in 0..4 {
        order.extend_from_slice(&run);
        run = run.into_iter().map(turn).collect();
    }
    if n % 2 == 1 {
        order.push((n / 2, n / 2));
    }
    order
}

/// The dictionary's bit at (column, row) of marker `code` (1 = white).
pub(crate) fn bit(code: u64, n: u32, (x, y): (u32, u32)) -> bool {
    (code >> (n * n - 1 - (y * n + x))) & 1 == 1
}

/// A family built here, and the memory the library's struct points into.
pub(crate) struct OwnedFamily {
    family: Box<sys::apriltag_family_t>,
    _codes: Vec<u64>,
    _bit_x: Vec<u32>,
    _bit_y: Vec<u32>,
    _name: CString,
    pub max_correction_bits: u32,
}

impl OwnedFamily {
    /// The family of `dictionary`; `None` if nadir does not carry it.
    pub fn new(dictionary: ArucoDictionary) -> Option<Self> {
        let data = data(dictionary)?;
        let n = data.marker_bits;
        let order = bit_order(n);
        let mut codes: Vec<u64> = data
            .codes
            .iter()
            .map(|&code| {
                order.iter().fold(0u64, |word, &at| (word << 1) | u64::from(bit(code, n, at)))
            })
            .collect();
        // Border coordinates: the data grid starts one bit in.
        let mut bit_x: Vec<u32> = order.iter().map(|&(x, _)| x + 1).collect();
        let mut bit_y: Vec<u32> = order.iter().map(|&(_, y)| y + 1).collect();
        let name = CString::new(data.name).ok()?;
        let family = Box::new(sys::apriltag_family_t {
            ncodes: codes.len() as u32,
            codes: codes.as_mut_ptr(),
            width_at_border: (n + 2) as i32,
            total_width: (n + 4) as i32,
            reversed_border: false,
            nbits: n * n,
            bit_x: bit_x.as_mut_ptr(),
            bit_y: bit_y.as_mut_ptr(),
            // Not read by the detector; OpenCV's correction is.
            h: 2 * data.max_correction_bits + 1,
            name: name.as_ptr() as *mut _,
            impl_: std::ptr::null_mut(),
        });
        Some(Self {
            family,
            _codes: codes,
            _bit_x: bit_x,
            _bit_y: bit_y,
            _name: name,
            max_correction_bits: data.max_correction_bits,
        })
    }

    /// The library's struct (valid as long as `self`).
    pub fn raw(&mut self) -> *mut sys::apriltag_family_t {
        &mut *self.family
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_bit_order_covers_the_grid_once_in_turning_runs() {
        for n in 4..=7 {
            let order = bit_order(n);
            assert_eq!(order.len(), (n * n) as usize, "n = {n}");
            let mut seen = order.clone();
            seen.sort_unstable();
            seen.dedup();
            assert_eq!(seen.len(), order.len(), "n = {n}: a position twice");
            let quarter = (n * n / 4) as usize;
            for i in 0..3 * quarter {
                let (x, y) = order[i];
                assert_eq!(order[i + quarter], (n - 1 - y, x), "n = {n}, bit {i}");
            }
        }
    }
}
