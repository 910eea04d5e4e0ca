//! The warp kernel's uniforms, `#[repr(C)]` mirrors of the WGSL structs in
//! `shaders/mosaic.wgsl` (a naga test checks size and offsets), and where
//! each camera's planes lie in the packed frame buffer.

use bytemuck::{Pod, Zeroable};
use nadir_stitching::{MosaicCamera, MosaicLayout};

/// `MosaicParams` of the shader: the mosaic size and camera count.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct GpuMosaicParams {
    /// Mosaic columns.
    pub width: u32,
    /// Mosaic rows.
    pub height: u32,
    /// Cameras in the `cameras` array.
    pub camera_count: u32,
    /// Keeps the size a multiple of 16 (uniform layout).
    pub _pad: u32,
}

/// `CameraParams` of the shader: one camera's floor mapping, lens, image
/// size and plane offsets.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct GpuCameraParams {
    /// Mosaic pixel -> normalised image homography, row-major: h00.
    pub h00: f32,
    /// h01.
    pub h01: f32,
    /// h02.
    pub h02: f32,
    /// h10.
    pub h10: f32,
    /// h11.
    pub h11: f32,
    /// h12.
    pub h12: f32,
    /// h20 (the third row gives the depth).
    pub h20: f32,
    /// h21.
    pub h21: f32,
    /// h22.
    pub h22: f32,
    /// Focal length along u, pixels.
    pub fx: f32,
    /// Skew, pixels.
    pub skew: f32,
    /// Principal point u, pixels.
    pub cx: f32,
    /// Focal length along v, pixels.
    pub fy: f32,
    /// Principal point v, pixels.
    pub cy: f32,
    /// plumb_bob k1.
    pub k1: f32,
    /// plumb_bob k2.
    pub k2: f32,
    /// plumb_bob p1.
    pub p1: f32,
    /// plumb_bob p2.
    pub p2: f32,
    /// plumb_bob k3.
    pub k3: f32,
    /// Lens domain: largest squared normalised radius projected.
    pub max_radius2: f32,
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// Byte offset of the luma plane (`width` bytes per row).
    pub y_offset: u32,
    /// Byte offset of the Cb plane (`width / 2` bytes per row).
    pub u_offset: u32,
    /// Byte offset of the Cr plane.
    pub v_offset: u32,
    /// Unused; keeps the WGSL struct and this one alike.
    pub _pad: u32,
}

/// Where one camera's planes lie in the packed frame buffer, bytes. Planes
/// are tight (no row padding) and start on 4-byte boundaries, since the
/// shader reads the buffer as 32-bit words.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PlaneOffsets {
    /// Luma plane.
    pub y: usize,
    /// Cb plane.
    pub u: usize,
    /// Cr plane.
    pub v: usize,
}

/// Lays out every camera's planes one after another; returns the offsets
/// and the total length, a multiple of 4.
pub fn pack_planes(cameras: &[MosaicCamera]) -> (Vec<PlaneOffsets>, usize) {
    let align = |n: usize| n.div_ceil(4) * 4;
    let mut offsets = Vec::with_capacity(cameras.len());
    let mut end = 0;
    for cam in cameras {
        let luma = cam.width_px() as usize * cam.height_px() as usize;
        let chroma = luma / 4;
        let y = end;
        let u = align(y + luma);
        let v = align(u + chroma);
        end = align(v + chroma);
        offsets.push(PlaneOffsets { y, u, v });
    }
    (offsets, end.max(4))
}

impl GpuCameraParams {
    /// The uniforms of `camera` rendering into `layout`, its planes at
    /// `planes`. Offsets must fit in u32 (the kernel checks buffer sizes
    /// against the device's limits first).
    pub fn new(camera: &MosaicCamera, layout: &MosaicLayout, planes: PlaneOffsets) -> Self {
        let h = camera.normalized_from_mosaic(layout);
        let h = h.matrix();
        let k = camera.intrinsics();
        let d = camera.distortion();
        // f32::MAX, not infinity: "no limit" without relying on the GPU's
        // handling of infinities.
        let max_radius2 = camera.max_normalized_radius2().min(f32::MAX as f64) as f32;
        Self {
            h00: h[(0, 0)] as f32,
            h01: h[(0, 1)] as f32,
            h02: h[(0, 2)] as f32,
            h10: h[(1, 0)] as f32,
            h11: h[(1, 1)] as f32,
            h12: h[(1, 2)] as f32,
            h20: h[(2, 0)] as f32,
            h21: h[(2, 1)] as f32,
            h22: h[(2, 2)] as f32,
            fx: k.fx as f32,
            skew: k.skew as f32,
            cx: k.cx as f32,
            fy: k.fy as f32,
            cy: k.cy as f32,
            k1: d.k1 as f32,
            k2: d.k2 as f32,
            p1: d.p1 as f32,
            p2: d.p2 as f32,
            k3: d.k3 as f32,
            max_radius2,
            width: camera.width_px(),
            height: camera.height_px(),
            y_offset: planes.y as u32,
            u_offset: planes.u as u32,
            v_offset: planes.v as u32,
            _pad: 0,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::mem::{offset_of, size_of};

    /// The shader's struct layouts as naga computes them.
    fn wgsl_struct(name: &str) -> (u32, Vec<(String, u32)>) {
        let module = naga::front::wgsl::parse_str(crate::mosaic::gpu::MOSAIC_WGSL)
            .expect("mosaic.wgsl parses");
        for (_, ty) in module.types.iter() {
            if ty.name.as_deref() == Some(name) {
                if let naga::TypeInner::Struct { members, span } = &ty.inner {
                    let members = members
                        .iter()
                        .map(|m| (m.name.clone().unwrap_or_default(), m.offset))
                        .collect();
                    return (*span, members);
                }
            }
        }
        panic!("struct {name} not in mosaic.wgsl");
    }

    #[test]
    fn camera_params_match_the_wgsl_layout() {
        let (span, members) = wgsl_struct("CameraParams");
        assert_eq!(span as usize, size_of::<GpuCameraParams>());
        let rust = [
            ("h00", offset_of!(GpuCameraParams, h00)),
            ("h12", offset_of!(GpuCameraParams, h12)),
            ("h22", offset_of!(GpuCameraParams, h22)),
            ("fx", offset_of!(GpuCameraParams, fx)),
            ("cy", offset_of!(GpuCameraParams, cy)),
            ("k1", offset_of!(GpuCameraParams, k1)),
            ("k3", offset_of!(GpuCameraParams, k3)),
            ("max_radius2", offset_of!(GpuCameraParams, max_radius2)),
            ("width", offset_of!(GpuCameraParams, width)),
            ("y_offset", offset_of!(GpuCameraParams, y_offset)),
            ("v_offset", offset_of!(GpuCameraParams, v_offset)),
            ("_pad", offset_of!(GpuCameraParams, _pad)),
        ];
        assert_eq!(members.len(), size_of::<GpuCameraParams>() / 4, "one member per field");
        for (name, offset) in rust {
            let wgsl = members.iter().find(|(n, _)| n == name).map(|(_, o)| *o);
            assert_eq!(wgsl, Some(offset as u32), "member {name}");
        }
    }

    #[test]
    fn mosaic_params_match_the_wgsl_layout() {
        let (span, members) = wgsl_struct("MosaicParams");
        assert_eq!(span as usize, size_of::<GpuMosaicParams>());
        let want = [("width", 0), ("height", 4), ("camera_count", 8), ("_pad", 12)];
        let got: Vec<(&str, u32)> = members.iter().map(|(n, o)| (n.as_str(), *o)).collect();
        assert_eq!(got, want);
    }

    #[test]
    fn planes_are_packed_on_word_boundaries() {
        use nadir_stitching::camera::{CameraPose, Intrinsics, PlumbBob};
        use nadir_stitching::{Camera, WorldPoint};
        let cam = |w: u32, h: u32| {
            let intrinsics = Intrinsics {
                width: w,
                height: h,
                fx: 100.0,
                fy: 100.0,
                cx: w as f64 / 2.0,
                cy: h as f64 / 2.0,
                skew: 0.0,
                distortion: PlumbBob::NONE,
            };
            let pose = CameraPose::looking_down(WorldPoint::new(0.0, 0.0, 2.0), 0.0);
            MosaicCamera::from_camera("c", &Camera { intrinsics, pose }).unwrap()
        };
        // 6 x 2: luma 12 bytes, chroma 3 bytes each, padded to 4.
        let (offsets, total) = pack_planes(&[cam(6, 2), cam(4, 4)]);
        assert_eq!(offsets[0], PlaneOffsets { y: 0, u: 12, v: 16 });
        assert_eq!(offsets[1], PlaneOffsets { y: 20, u: 36, v: 40 });
        assert_eq!(total, 44);
    }
}
