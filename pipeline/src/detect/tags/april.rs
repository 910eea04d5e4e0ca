//! The AprilRobotics AprilTag library (C, through `apriltag-sys`, built from
//! its bundled source): families, their decode tables, one detector per
//! camera.
//!
//! A family's quick-decode table is large (tag36h11 with two corrected bits:
//! about 36 MB), so [`Families`] builds each once and every camera's
//! [`QuadDetector`] shares it read-only. ArUco dictionaries become families
//! of the same library (`super::aruco`): its quad finder, edge refinement
//! and decoder then serve both.

use std::sync::Arc;

use apriltag_sys as sys;
use nadir_stitching::rig::{AprilFamily, ArucoDictionary, TagCode};

use super::aruco;

/// One family handed to the library, and how to name its codes.
struct Family {
    raw: *mut sys::apriltag_family_t,
    kind: FamilyKind,
    /// Bits corrected when decoding.
    bits_corrected: i32,
    /// Backing memory of a family built here (ArUco): the library points
    /// into it.
    _owned: Option<aruco::OwnedFamily>,
}

#[derive(Clone, Copy)]
enum FamilyKind {
    April(AprilFamily),
    Aruco(ArucoDictionary),
}

/// The families a fleet wears, with their decode tables built.
pub(crate) struct Families {
    families: Vec<Family>,
    /// The detector that built the decode tables; it frees them on drop.
    holder: *mut sys::apriltag_detector_t,
}

// The families are written once, in `new`, and only read after (the
// library's detection reads the decode tables); `holder` is used again only
// in `drop`.
unsafe impl Send for Families {}
unsafe impl Sync for Families {}

impl std::fmt::Debug for Families {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Families").field("count", &self.families.len()).finish()
    }
}

/// Bits the library corrects at most: its decode table grows with the cube
/// of this, and three bits of tag36h11 would take gigabytes.
pub(crate) const MAX_BITS_CORRECTED: u32 = 2;

impl Families {
    /// The families of these codes (each once); `None` if there are none.
    pub fn of_codes<'a>(codes: impl IntoIterator<Item = &'a TagCode>) -> Option<Arc<Self>> {
        let mut april: Vec<AprilFamily> = Vec::new();
        let mut dictionaries: Vec<ArucoDictionary> = Vec::new();
        for code in codes {
            match code {
                TagCode::AprilTag { family, .. } if !april.contains(family) => april.push(*family),
                TagCode::Aruco { dictionary, .. } if !dictionaries.contains(dictionary) => {
                    dictionaries.push(*dictionary)
                }
                _ => {}
            }
        }
        if april.is_empty() && dictionaries.is_empty() {
            return None;
        }
        // SAFETY: plain constructors of the library; every pointer is
        // checked and owned by the returned value.
        unsafe {
            let holder = sys::apriltag_detector_create();
            assert!(!holder.is_null(), "apriltag_detector_create: out of memory");
            let mut families = Vec::new();
            for family in april {
                let raw = match family {
                    AprilFamily::Tag36h11 => sys::tag36h11_create(),
                    AprilFamily::Tag25h9 => sys::tag25h9_create(),
                    AprilFamily::Tag16h5 => sys::tag16h5_create(),
                };
                assert!(!raw.is_null(), "apriltag family create: out of memory");
                // 16h5 has a Hamming distance of 5: corrected bits would let
                // noise decode, so none are.
                let bits = if family == AprilFamily::Tag16h5 { 0 } else { MAX_BITS_CORRECTED };
                families.push(Family {
                    raw,
                    kind: FamilyKind::April(family),
                    bits_corrected: bits as i32,
                    _owned: None,
                });
            }
            for dictionary in dictionaries {
                let Some(mut owned) = aruco::OwnedFamily::new(dictionary) else { continue };
                let bits = owned.max_correction_bits.min(MAX_BITS_CORRECTED);
                let raw = owned.raw();
                families.push(Family {
                    raw,
                    kind: FamilyKind::Aruco(dictionary),
                    bits_corrected: bits as i32,
                    _owned: Some(owned),
                });
            }
            for family in &families {
                sys::apriltag_detector_add_family_bits(holder, family.raw, family.bits_corrected);
            }
            Some(Arc::new(Self { families, holder }))
        }
    }

    /// The code of detection `id` of family `raw`, if it is one of ours.
    fn code(&self, raw: *const sys::apriltag_family_t, id: i32) -> Option<TagCode> {
        let family = self.families.iter().find(|f| std::ptr::eq(f.raw, raw))?;
        let id = u32::try_from(id).ok()?;
        Some(match family.kind {
            FamilyKind::April(family) => TagCode::AprilTag { family, id },
            FamilyKind::Aruco(dictionary) => TagCode::Aruco { dictionary, id },
        })
    }
}

impl Drop for Families {
    fn drop(&mut self) {
        // SAFETY: every detector sharing the families holds an Arc of
        // self, so none is left; clearing the holder frees the decode
        // tables, then the library's own families are destroyed (ours are
        // freed with `_owned`).
        unsafe {
            sys::apriltag_detector_destroy(self.holder);
            for family in &self.families {
                match family.kind {
                    FamilyKind::April(AprilFamily::Tag36h11) => sys::tag36h11_destroy(family.raw),
                    FamilyKind::April(AprilFamily::Tag25h9) => sys::tag25h9_destroy(family.raw),
                    FamilyKind::April(AprilFamily::Tag16h5) => sys::tag16h5_destroy(family.raw),
                    FamilyKind::Aruco(_) => {}
                }
            }
        }
    }
}

/// One decoded quad: code, corners (top-left, top-right, bottom-right,
/// bottom-left of the code's reference image), and the library's decision
/// margin (mean contrast of its bits against the threshold).
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Decoded {
    pub code: TagCode,
    pub corners_px: [[f64; 2]; 4],
    pub decision_margin: f32,
    pub hamming: i32,
}

/// One camera's AprilTag detector.
pub(crate) struct QuadDetector {
    raw: *mut sys::apriltag_detector_t,
    families: Arc<Families>,
    /// The factor the library shrinks images by (1, 1.5 or a whole number).
    decimate: f32,
}

// Used by one thread at a time (it is owned by one camera's backend);
// with one thread the library starts none of its own.
unsafe impl Send for QuadDetector {}

impl std::fmt::Debug for QuadDetector {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("QuadDetector").finish_non_exhaustive()
    }
}

impl QuadDetector {
    /// A detector of `families`, finding quads on an image decimated by
    /// `decimate` (1: full resolution; corners are refined at full
    /// resolution either way). The library shrinks by 1.5 or by a whole
    /// factor and scales corners back by the factor as given, so another
    /// factor is rounded to a whole one.
    pub fn new(families: Arc<Families>, decimate: f32) -> Self {
        let decimate = if (decimate - 1.5).abs() < 1e-6 { 1.5 } else { decimate.round().max(1.0) };
        // SAFETY: the families outlive the detector (it holds the Arc) and
        // their decode tables exist, so adding them builds nothing.
        unsafe {
            let raw = sys::apriltag_detector_create();
            assert!(!raw.is_null(), "apriltag_detector_create: out of memory");
            (*raw).nthreads = 1;
            (*raw).quad_decimate = decimate;
            (*raw).quad_sigma = 0.0;
            (*raw).refine_edges = true;
            for family in &families.families {
                sys::apriltag_detector_add_family_bits(raw, family.raw, family.bits_corrected);
            }
            Self { raw, families, decimate }
        }
    }

    /// Decodes the quads of a grey image of `width` x `height` pixels whose
    /// rows are `stride` bytes apart.
    pub fn detect(
        &mut self,
        grey: &mut [u8],
        width: usize,
        height: usize,
        stride: usize,
    ) -> Vec<Decoded> {
        let needed = stride * height.saturating_sub(1) + width;
        // The library's thresholding tiles need a decimated image of at
        // least 4 x 4 pixels (fewer reads outside its tile arrays).
        let shrunk = |n: usize| match self.decimate {
            d if d == 1.5 => n * 2 / 3,
            d => 1 + n.saturating_sub(1) / d as usize,
        };
        if width < 8 || height < 8 || shrunk(width) < 8 || shrunk(height) < 8 {
            return Vec::new();
        }
        if grey.len() < needed || stride < width {
            return Vec::new();
        }
        let (Ok(w), Ok(h), Ok(s)) =
            (i32::try_from(width), i32::try_from(height), i32::try_from(stride))
        else {
            return Vec::new();
        };
        let mut image = sys::image_u8_t { width: w, height: h, stride: s, buf: grey.as_mut_ptr() };
        let mut out = Vec::new();
        // SAFETY: `image` points into `grey`, which outlives the call and
        // is as large as width, height and stride say (checked above). The
        // detections are read, then freed by the library.
        unsafe {
            let detections = sys::apriltag_detector_detect(self.raw, &mut image);
            if detections.is_null() {
                return out;
            }
            let list = &*detections;
            let items = list.data as *const *mut sys::apriltag_detection_t;
            for k in 0..usize::try_from(list.size).unwrap_or(0) {
                let detection = &**items.add(k);
                let Some(code) = self.families.code(detection.family, detection.id) else {
                    continue;
                };
                // The library's p[0..4] are its tag corners (-1, 1), (1, 1),
                // (1, -1), (-1, -1) with y down the reference image: bottom
                // left, bottom right, top right, top left.
                // Its pixel (i, j) spans i..i + 1 (centre i + 0.5);
                // markers.md's is centred on i.
                let p = detection.p.map(|[u, v]| [u - 0.5, v - 0.5]);
                out.push(Decoded {
                    code,
                    corners_px: [p[3], p[2], p[1], p[0]],
                    decision_margin: detection.decision_margin,
                    hamming: detection.hamming,
                });
            }
            sys::apriltag_detections_destroy(detections);
        }
        out
    }
}

impl Drop for QuadDetector {
    fn drop(&mut self) {
        // SAFETY: the families' decode tables belong to `Families`: empty
        // the family list first so that destroying this detector frees
        // none of them.
        unsafe {
            (*(*self.raw).tag_families).size = 0;
            sys::apriltag_detector_destroy(self.raw);
        }
    }
}

/// The printed cells of tag `id` of `family`, drawn as the library draws
/// its own reference images (`apriltag_to_image`): a white ring, the black
/// border, bit i of the code word (most significant first) white where set
/// at (bit_x[i], bit_y[i]) inside the border.
pub(crate) fn pattern(family: AprilFamily, id: u32) -> Option<super::PrintedPattern> {
    // SAFETY: the family is created, read and destroyed here; indices are
    // checked against its own counts.
    unsafe {
        let (raw, destroy): (_, unsafe extern "C" fn(*mut sys::apriltag_family_t)) = match family {
            AprilFamily::Tag36h11 => (sys::tag36h11_create(), sys::tag36h11_destroy),
            AprilFamily::Tag25h9 => (sys::tag25h9_create(), sys::tag25h9_destroy),
            AprilFamily::Tag16h5 => (sys::tag16h5_create(), sys::tag16h5_destroy),
        };
        if raw.is_null() {
            return None;
        }
        let f = &*raw;
        let result = (id < f.ncodes).then(|| {
            let cells = f.total_width as usize;
            let black = f.width_at_border as usize;
            let start = (cells - black) / 2;
            let code = *f.codes.add(id as usize);
            let mut white = vec![false; cells * cells];
            for row in 0..cells {
                for column in 0..cells {
                    let outside = |v: usize| v < start || v >= start + black;
                    white[row * cells + column] = outside(row) || outside(column);
                }
            }
            for i in 0..f.nbits as usize {
                if (code >> (f.nbits as usize - 1 - i)) & 1 == 1 {
                    let (x, y) = (*f.bit_x.add(i) as usize, *f.bit_y.add(i) as usize);
                    white[(y + start) * cells + x + start] = true;
                }
            }
            super::PrintedPattern { cells, black_cells: black, white }
        });
        destroy(raw);
        result
    }
}
