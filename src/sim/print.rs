//! Printed codes as cells: the simulator draws AprilTag and ArUco codes
//! from the same bit patterns the detector reads (the AprilTag library's
//! families, OpenCV's dictionaries: `nadir_pipeline::detect::tags`), and
//! QR codes through the `qrcode` encoder (error correction level M, the
//! smallest version that holds the text), with their quiet zone of four
//! modules.

use crate::pipeline::detect::tags::PrintedPattern;
use crate::stitching::rig::TagCode;

/// A print: `cells` per side in all, `black_cells` of them spanning the
/// code's `size` (markers.md), white or black per cell from the top-left.
pub type PrintLook = PrintedPattern;

/// QR's quiet zone, modules (markers.md, ISO/IEC 18004).
const QR_QUIET_MODULES: usize = 4;

/// What `code` looks like printed; `None` for a QR text too long to encode.
pub fn look_of(code: &TagCode) -> Option<PrintLook> {
    match code {
        TagCode::Qr { text } => {
            let qr =
                qrcode::QrCode::with_error_correction_level(text.as_bytes(), qrcode::EcLevel::M)
                    .ok()?;
            let modules = qr.width();
            let cells = modules + 2 * QR_QUIET_MODULES;
            let mut white = vec![true; cells * cells];
            for y in 0..modules {
                for x in 0..modules {
                    let dark = qr[(x, y)] == qrcode::Color::Dark;
                    white[(y + QR_QUIET_MODULES) * cells + x + QR_QUIET_MODULES] = !dark;
                }
            }
            Some(PrintedPattern { cells, black_cells: modules, white })
        }
        _ => PrintedPattern::of(code),
    }
}
