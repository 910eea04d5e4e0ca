//! The table warp on the GPU: `shaders/mosaic_warp.wgsl`, every camera of
//! a frame set in one dispatch, one invocation per four output bytes, the
//! same integers as [`WarpTable::warp`] (the contract is in
//! [`super::table`]).
//!
//! [`TableWarpKernel`] is built once for a table: it uploads the table
//! (never again: the calibration does not change per frame) and owns the
//! pipeline, bind group layout, bind group and every buffer (parameters,
//! per-camera uniforms, packed frame planes, output, read-back). Each
//! [`TableWarpKernel::warp`] packs the present frames into a reused host
//! buffer, writes them, dispatches, copies to the read-back buffer and
//! waits for the map, so nothing is allocated per frame set.
//!
//! wgpu reports validation and out-of-memory errors through the device's
//! uncaptured-error handler, not from these calls: [`GpuContext::check`]
//! after warping.

use std::sync::mpsc;

use wgpu::util::DeviceExt;

use super::table::{check_frames, CameraGains, SampleTaps, TableCamera, WarpTable};
use crate::error::Error;
use crate::frame::{copy_plane_rows, OwnedYuvFrame, YuvFrame};
use crate::gpu::GpuContext;

/// The WGSL source, validated by naga in this module's tests.
pub const MOSAIC_WARP_WGSL: &str = include_str!("../../../shaders/mosaic_warp.wgsl");
/// Invocations per workgroup, as in the shader.
const WORKGROUP_SIZE: u32 = 64;
/// Output words per invocation, about: fewer workgroups, less overhead.
const WORDS_PER_INVOCATION: u64 = 16;

/// The shader's `Params`.
#[repr(C)]
#[derive(Debug, Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct GpuWarpParams {
    luma_words: u32,
    chroma_words: u32,
    chroma_samples: u32,
    width: u32,
    u_word: u32,
    v_word: u32,
    invocations: u32,
    _pad: u32,
}

/// Slots of the shader's per-camera tables (`luma_cams`, `chroma_cams`):
/// every camera index a tap can name.
const CAMERA_SLOTS: usize = 256;

/// One camera's entries in the shader's `luma_cams` and `chroma_cams`.
fn camera_entries(offsets: PlaneOffsets, width: usize, gain: CameraGains) -> ([u32; 4], [u32; 4]) {
    let luma = [offsets.y as u32, width as u32, u32::from(gain.luma_q8), 1];
    let present_and_offsets =
        1 | ((i32::from(gain.cb) + 128) as u32) << 8 | ((i32::from(gain.cr) + 128) as u32) << 16;
    (luma, [offsets.u as u32, offsets.v as u32, (width / 2) as u32, present_and_offsets])
}

/// Where one camera's planes lie in the packed frame buffer, bytes. Planes
/// are tight (no row padding) and start on 4-byte boundaries, since the
/// shader reads the buffer as 32-bit words.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct PlaneOffsets {
    y: usize,
    u: usize,
    v: usize,
}

/// Lays out every camera's planes one after another; returns the offsets
/// and the total length, a multiple of 4.
fn pack_planes(cameras: &[TableCamera]) -> (Vec<PlaneOffsets>, usize) {
    let align = |n: usize| n.div_ceil(4) * 4;
    let mut offsets = Vec::with_capacity(cameras.len());
    let mut end = 0;
    for cam in cameras {
        let luma = cam.width as usize * cam.height as usize;
        let y = end;
        let u = align(y + luma);
        let v = align(u + luma / 4);
        end = align(v + luma / 4);
        offsets.push(PlaneOffsets { y, u, v });
    }
    (offsets, end.max(4))
}

/// The table warp on a GPU for one [`WarpTable`].
#[derive(Debug)]
pub struct TableWarpKernel {
    context: GpuContext,
    cameras: Vec<TableCamera>,
    width: u32,
    height: u32,
    plane_offsets: Vec<PlaneOffsets>,
    /// Workgroups dispatched.
    groups: u32,
    pipeline: wgpu::ComputePipeline,
    bind_group: wgpu::BindGroup,
    /// The shader's `luma_cams` and `chroma_cams`, and their contents
    /// (rewritten each warp: gains and which cameras have frames change).
    luma_cams_buffer: wgpu::Buffer,
    chroma_cams_buffer: wgpu::Buffer,
    luma_cams: Vec<[u32; 4]>,
    chroma_cams: Vec<[u32; 4]>,
    planes_buffer: wgpu::Buffer,
    output_buffer: wgpu::Buffer,
    readback_buffer: wgpu::Buffer,
    /// Bytes of each output plane (Y, U, V) and where U and V start.
    luma_len: usize,
    chroma_len: usize,
    u_start: usize,
    v_start: usize,
    planes_staging: Vec<u8>,
}

impl TableWarpKernel {
    /// Uploads `table` and builds the pipeline on `context`'s device.
    /// Errors when a buffer or the dispatch exceeds the device's limits.
    pub fn new(context: &GpuContext, table: &WarpTable) -> Result<Self, Error> {
        let device = context.device();
        let luma_samples = table.luma.len();
        let chroma_samples = table.chroma.len();
        let luma_words = (luma_samples / 4) as u32;
        let chroma_words = chroma_samples.div_ceil(4) as u32;
        let words = luma_words as u64 + 2 * chroma_words as u64;
        let (plane_offsets, planes_len) = pack_planes(&table.cameras);
        let taps_len = ((luma_samples + chroma_samples) * std::mem::size_of::<SampleTaps>()) as u64;
        let limits = device.limits();
        let binding = limits.max_storage_buffer_binding_size.min(limits.max_buffer_size);
        for (what, need) in [
            ("table bytes", taps_len),
            ("frame buffer bytes", planes_len as u64),
            ("output buffer bytes", words * 4),
        ] {
            if need > binding.min(u32::MAX as u64) {
                return Err(Error::TooLarge {
                    what: format!("mosaic {what}"),
                    need,
                    limit: binding,
                });
            }
        }
        // Each invocation loops over words a dispatch apart: a few thousand
        // invocations keep any GPU busy, and lavapipe pays per workgroup.
        let max_groups = limits.max_compute_workgroups_per_dimension.min(4096) as u64;
        let groups =
            words.div_ceil(WORDS_PER_INVOCATION * WORKGROUP_SIZE as u64).clamp(1, max_groups);
        let groups = groups as u32;
        let params = GpuWarpParams {
            luma_words,
            chroma_words,
            chroma_samples: chroma_samples as u32,
            width: table.width,
            u_word: luma_words,
            v_word: luma_words + chroma_words,
            invocations: groups * WORKGROUP_SIZE,
            _pad: 0,
        };
        let params_buffer = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("mosaic warp params"),
            contents: bytemuck::bytes_of(&params),
            usage: wgpu::BufferUsages::UNIFORM,
        });
        let mut taps: Vec<SampleTaps> = Vec::with_capacity(luma_samples + chroma_samples);
        taps.extend_from_slice(&table.luma);
        taps.extend_from_slice(&table.chroma);
        let taps_buffer = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("mosaic warp table"),
            contents: bytemuck::cast_slice(&taps),
            usage: wgpu::BufferUsages::STORAGE,
        });
        drop(taps);
        let camera_table = |label: &str| {
            device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some(label),
                contents: bytemuck::cast_slice(&[[0u32; 4]; CAMERA_SLOTS]),
                usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            })
        };
        let luma_cams_buffer = camera_table("mosaic warp luma cameras");
        let chroma_cams_buffer = camera_table("mosaic warp chroma cameras");
        let buffer = |label: &str, size: u64, usage: wgpu::BufferUsages| {
            device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size,
                usage,
                mapped_at_creation: false,
            })
        };
        use wgpu::BufferUsages as U;
        let planes_buffer =
            buffer("mosaic warp frame planes", planes_len as u64, U::STORAGE | U::COPY_DST);
        let output_buffer = buffer("mosaic warp output", words * 4, U::STORAGE | U::COPY_SRC);
        let readback_buffer = buffer("mosaic warp read-back", words * 4, U::MAP_READ | U::COPY_DST);

        let entry = |binding: u32, ty: wgpu::BufferBindingType| wgpu::BindGroupLayoutEntry {
            binding,
            visibility: wgpu::ShaderStages::COMPUTE,
            ty: wgpu::BindingType::Buffer { ty, has_dynamic_offset: false, min_binding_size: None },
            count: None,
        };
        let read_only = wgpu::BufferBindingType::Storage { read_only: true };
        let bind_group_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("mosaic warp bind group layout"),
            entries: &[
                entry(0, wgpu::BufferBindingType::Uniform),
                entry(1, wgpu::BufferBindingType::Uniform),
                entry(2, read_only),
                entry(3, read_only),
                entry(4, wgpu::BufferBindingType::Storage { read_only: false }),
                entry(5, wgpu::BufferBindingType::Uniform),
            ],
        });
        let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("mosaic warp bind group"),
            layout: &bind_group_layout,
            entries: &[
                wgpu::BindGroupEntry { binding: 0, resource: params_buffer.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 1, resource: luma_cams_buffer.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 2, resource: taps_buffer.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 3, resource: planes_buffer.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 4, resource: output_buffer.as_entire_binding() },
                wgpu::BindGroupEntry {
                    binding: 5,
                    resource: chroma_cams_buffer.as_entire_binding(),
                },
            ],
        });
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("mosaic_warp.wgsl"),
            source: wgpu::ShaderSource::Wgsl(MOSAIC_WARP_WGSL.into()),
        });
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("mosaic warp pipeline layout"),
            bind_group_layouts: &[Some(&bind_group_layout)],
            immediate_size: 0,
        });
        let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some("mosaic warp pipeline"),
            layout: Some(&pipeline_layout),
            module: &module,
            entry_point: Some("main"),
            compilation_options: Default::default(),
            cache: None,
        });
        Ok(Self {
            context: context.clone(),
            cameras: table.cameras.clone(),
            width: table.width,
            height: table.height,
            plane_offsets,
            groups,
            pipeline,
            bind_group,
            luma_cams_buffer,
            chroma_cams_buffer,
            luma_cams: vec![[0; 4]; CAMERA_SLOTS],
            chroma_cams: vec![[0; 4]; CAMERA_SLOTS],
            planes_buffer,
            output_buffer,
            readback_buffer,
            luma_len: luma_samples,
            chroma_len: chroma_samples,
            u_start: luma_words as usize * 4,
            v_start: (luma_words + chroma_words) as usize * 4,
            planes_staging: vec![0; planes_len],
        })
    }

    /// The device's adapter, as the log names it.
    pub fn adapter_name(&self) -> &str {
        self.context.adapter_name()
    }

    /// Warps one frame set as [`WarpTable::warp`] does, byte for byte.
    /// Blocks until the mosaic is read back.
    pub fn warp(
        &mut self,
        frames: &[Option<YuvFrame<'_>>],
        gains: &[CameraGains],
        out: &mut OwnedYuvFrame,
    ) -> Result<(), Error> {
        check_frames(&self.cameras, frames)?;
        let queue = self.context.queue();
        for (camera, (frame, offsets)) in frames.iter().zip(&self.plane_offsets).enumerate() {
            let gain = gains.get(camera).copied().unwrap_or_default();
            let Some(frame) = frame else {
                // No frame: not present (a tap falls to the other camera).
                (self.luma_cams[camera], self.chroma_cams[camera]) = ([0; 4], [0; 4]);
                continue;
            };
            let (w, h) = (frame.width as usize, frame.height as usize);
            let planes = [
                (frame.y, frame.y_stride, w, h, offsets.y),
                (frame.u, frame.uv_stride, w / 2, h / 2, offsets.u),
                (frame.v, frame.uv_stride, w / 2, h / 2, offsets.v),
            ];
            for (plane, stride, row_len, rows, start) in planes {
                copy_plane_rows(
                    &mut self.planes_staging[start..],
                    row_len,
                    plane,
                    stride,
                    row_len,
                    rows,
                );
            }
            let end = offsets.v + (w / 2 * h / 2).next_multiple_of(4);
            let packed = &self.planes_staging[offsets.y..end];
            queue.write_buffer(&self.planes_buffer, offsets.y as u64, packed);
            (self.luma_cams[camera], self.chroma_cams[camera]) = camera_entries(*offsets, w, gain);
        }
        queue.write_buffer(&self.luma_cams_buffer, 0, bytemuck::cast_slice(&self.luma_cams));
        queue.write_buffer(&self.chroma_cams_buffer, 0, bytemuck::cast_slice(&self.chroma_cams));

        let device = self.context.device();
        let mut encoder = device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("mosaic warp") });
        {
            let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("mosaic warp"),
                timestamp_writes: None,
            });
            pass.set_pipeline(&self.pipeline);
            pass.set_bind_group(0, &self.bind_group, &[]);
            pass.dispatch_workgroups(self.groups, 1, 1);
        }
        encoder.copy_buffer_to_buffer(&self.output_buffer, 0, &self.readback_buffer, 0, None);
        let submission_index = queue.submit([encoder.finish()]);

        let failed = |reason: String| Error::Readback {
            adapter: self.context.adapter_name().to_string(),
            buffer: "mosaic warp read-back".into(),
            reason,
        };
        let (sender, receiver) = mpsc::channel();
        self.readback_buffer.map_async(wgpu::MapMode::Read, .., move |result| {
            // The receiver outlives the poll below; a failed send cannot happen.
            let _ = sender.send(result);
        });
        device
            .poll(wgpu::PollType::Wait { submission_index: Some(submission_index), timeout: None })
            .map_err(|e| failed(e.to_string()))?;
        receiver.recv().map_err(|e| failed(e.to_string()))?.map_err(|e| failed(e.to_string()))?;
        out.width = self.width;
        out.height = self.height;
        let copied = match self.readback_buffer.get_mapped_range(..) {
            Ok(mapped) => {
                out.y.clear();
                out.y.extend_from_slice(&mapped[..self.luma_len]);
                out.u.clear();
                out.u.extend_from_slice(&mapped[self.u_start..self.u_start + self.chroma_len]);
                out.v.clear();
                out.v.extend_from_slice(&mapped[self.v_start..self.v_start + self.chroma_len]);
                Ok(())
            }
            Err(e) => Err(failed(e.to_string())),
        };
        // Unmapped on failure too, so that the next frame set can map it.
        self.readback_buffer.unmap();
        copied
    }
}

#[cfg(test)]
mod tests {
    use nadir_stitching::camera::PlumbBob;
    use nadir_stitching::{Camera, FloorPoint, MosaicCamera, MosaicLayout};
    use std::mem::{offset_of, size_of};

    use proptest::prelude::*;

    use super::*;
    use crate::mosaic::testkit::{self, barrel, camera, gpu, noise_frame, render_frame};

    fn mosaic_cameras(cameras: &[(String, Camera)]) -> Vec<MosaicCamera> {
        cameras.iter().map(|(n, c)| MosaicCamera::from_camera(n, c).unwrap()).collect()
    }

    /// GPU and CPU warps of one frame set, after checking the device
    /// recorded no error.
    fn warp_both(
        table: &WarpTable,
        frames: &[Option<YuvFrame<'_>>],
        gains: &[CameraGains],
    ) -> (OwnedYuvFrame, OwnedYuvFrame) {
        let context = gpu();
        let mut kernel = TableWarpKernel::new(context, table).unwrap();
        let mut on_gpu = OwnedYuvFrame::filled(0, 0, [0; 3]);
        kernel.warp(frames, gains, &mut on_gpu).unwrap();
        context.check().unwrap();
        let mut on_cpu = OwnedYuvFrame::filled(0, 0, [0; 3]);
        table.warp(frames, gains, &mut on_cpu).unwrap();
        (on_gpu, on_cpu)
    }

    /// The first sample where two mosaics differ, by plane.
    fn first_difference(a: &OwnedYuvFrame, b: &OwnedYuvFrame) -> Option<String> {
        assert_eq!((a.width, a.height), (b.width, b.height));
        for (name, pa, pb) in [("Y", &a.y, &b.y), ("U", &a.u, &b.u), ("V", &a.v, &b.v)] {
            assert_eq!(pa.len(), pb.len(), "{name} plane lengths");
            if let Some(i) = pa.iter().zip(pb.iter()).position(|(x, y)| x != y) {
                return Some(format!("{name}[{i}]: GPU {} vs CPU {}", pa[i], pb[i]));
            }
        }
        None
    }

    #[test]
    fn camera_entries_carry_the_extreme_gains_as_the_shader_reads_them() {
        let offsets = PlaneOffsets { y: 4, u: 1000, v: 2000 };
        for (luma_q8, cb, cr) in [(65535, -128, 127), (0, 127, -128), (256, 0, -1)] {
            let gain = CameraGains { luma_q8, cb, cr };
            let (luma, chroma) = camera_entries(offsets, 640, gain);
            assert_eq!(luma, [4, 640, u32::from(luma_q8), 1]);
            assert_eq!(chroma[..3], [1000, 2000, 320]);
            // As chroma_pair and chroma_value decode the last word.
            let w = chroma[3];
            assert_eq!(w & 0xff, 1, "present");
            assert_eq!(((w >> 8) & 0xff) as i32 - 128, i32::from(cb));
            assert_eq!(((w >> 16) & 0xff) as i32 - 128, i32::from(cr));
        }
    }

    #[test]
    fn wgsl_validates_with_naga() {
        let module =
            naga::front::wgsl::parse_str(MOSAIC_WARP_WGSL).expect("mosaic_warp.wgsl parses");
        naga::valid::Validator::new(
            naga::valid::ValidationFlags::all(),
            naga::valid::Capabilities::empty(),
        )
        .validate(&module)
        .expect("mosaic_warp.wgsl validates");
        let entry = module.entry_points.iter().find(|e| e.name == "main").expect("entry main");
        assert_eq!(entry.workgroup_size, [WORKGROUP_SIZE, 1, 1]);
        // The per-camera tables hold a slot for every camera index.
        for name in ["luma_cams", "chroma_cams"] {
            let global = module
                .global_variables
                .iter()
                .find(|(_, g)| g.name.as_deref() == Some(name))
                .map(|(_, g)| g)
                .expect("table in the shader");
            match &module.types[global.ty].inner {
                naga::TypeInner::Array { size: naga::ArraySize::Constant(n), .. } => {
                    assert_eq!(n.get() as usize, CAMERA_SLOTS, "{name}")
                }
                other => panic!("{name}: {other:?}"),
            }
        }
        // Every member at the offset of the Rust field of its name.
        let rust_params = [
            ("luma_words", offset_of!(GpuWarpParams, luma_words)),
            ("chroma_words", offset_of!(GpuWarpParams, chroma_words)),
            ("chroma_samples", offset_of!(GpuWarpParams, chroma_samples)),
            ("width", offset_of!(GpuWarpParams, width)),
            ("u_word", offset_of!(GpuWarpParams, u_word)),
            ("v_word", offset_of!(GpuWarpParams, v_word)),
            ("invocations", offset_of!(GpuWarpParams, invocations)),
            ("_pad", offset_of!(GpuWarpParams, _pad)),
        ];
        let structs: [(&str, usize, &[(&str, usize)]); 1] =
            [("Params", size_of::<GpuWarpParams>(), &rust_params)];
        for (name, size, fields) in structs {
            let (span, members) = module
                .types
                .iter()
                .find_map(|(_, t)| match &t.inner {
                    naga::TypeInner::Struct { members, span }
                        if t.name.as_deref() == Some(name) =>
                    {
                        Some((*span, members.clone()))
                    }
                    _ => None,
                })
                .expect("struct in the shader");
            assert_eq!(span as usize, size, "{name}: WGSL and Rust sizes");
            assert_eq!(members.len(), fields.len(), "{name}: one member per field");
            for (field, offset) in fields {
                let wgsl = members.iter().find(|m| m.name.as_deref() == Some(*field));
                assert_eq!(wgsl.map(|m| m.offset as usize), Some(*offset), "{name}.{field}");
            }
        }
    }

    #[test]
    fn gpu_equals_cpu_on_a_fixed_rig_with_strided_frames_and_gains() {
        let cameras = vec![
            (
                "left".to_string(),
                camera([1.0, 1.0, 2.5], 0.1, [0.03, -0.02], [160, 120], 110.0, barrel()),
            ),
            (
                "right".to_string(),
                camera([2.6, 1.2, 2.4], -0.4, [0.0, 0.04], [162, 118], 105.0, barrel()),
            ),
        ];
        let mosaic = mosaic_cameras(&cameras);
        let layout = MosaicLayout::around_cameras(&mosaic, 0.02, 0.1).unwrap();
        let table = WarpTable::new(&layout, &mosaic).unwrap();
        let owned: Vec<OwnedYuvFrame> =
            cameras.iter().map(|(_, c)| render_frame(c, testkit::floor_pattern)).collect();
        // The second frame with padded rows, as decoders hand them over.
        let (w, h) = (owned[1].width as usize, owned[1].height as usize);
        let (ys, uvs) = (w + 10, w / 2 + 6);
        let mut y = vec![7u8; ys * h];
        let mut u = vec![7u8; uvs * h / 2];
        let mut v = vec![7u8; uvs * h / 2];
        for r in 0..h {
            y[r * ys..r * ys + w].copy_from_slice(&owned[1].y[r * w..(r + 1) * w]);
        }
        for r in 0..h / 2 {
            u[r * uvs..r * uvs + w / 2].copy_from_slice(&owned[1].u[r * w / 2..(r + 1) * w / 2]);
            v[r * uvs..r * uvs + w / 2].copy_from_slice(&owned[1].v[r * w / 2..(r + 1) * w / 2]);
        }
        let strided =
            YuvFrame { y: &y, y_stride: ys, u: &u, v: &v, uv_stride: uvs, ..owned[1].as_frame() };
        let frames = [Some(owned[0].as_frame()), Some(strided)];
        let gains = [CameraGains { luma_q8: 300, cb: -3, cr: 5 }, CameraGains::default()];
        let (on_gpu, on_cpu) = warp_both(&table, &frames, &gains);
        assert_eq!(first_difference(&on_gpu, &on_cpu), None);
        // The padding (7) must not leak in: the tight frames give the same mosaic.
        let tight = [Some(owned[0].as_frame()), Some(owned[1].as_frame())];
        let mut from_tight = OwnedYuvFrame::filled(0, 0, [0; 3]);
        table.warp(&tight, &gains, &mut from_tight).unwrap();
        assert_eq!(from_tight, on_cpu);
        // Both cameras are in it: most samples are seen.
        let seen = table.luma.iter().filter(|t| t.leading().is_some()).count();
        assert!(seen > table.luma.len() / 2, "{seen} of {}", table.luma.len());
    }

    proptest! {
        // lavapipe is slow to build pipelines: few cases.
        #![proptest_config(ProptestConfig::with_cases(8))]
        #[test]
        fn gpu_equals_cpu_on_random_rigs_gains_and_missing_frames(
            poses in prop::collection::vec(
                (0.0f64..2.0, 0.0f64..2.0, 1.5f64..3.0, -3.1f64..3.1, -0.1f64..0.1, -0.1f64..0.1),
                1..=3,
            ),
            sizes in prop::collection::vec((24u32..80, 18u32..60), 3),
            focal in prop::collection::vec(0.8f64..1.6, 3),
            lens in prop::collection::vec(
                (-0.15f64..0.05, -0.02f64..0.04, -0.002f64..0.002, -0.002f64..0.002),
                3,
            ),
            gains in prop::collection::vec((128u16..=512, -40i8..=40, -40i8..=40), 3),
            present in prop::collection::vec(prop::bool::weighted(0.8), 3),
            metres_per_px in 0.01f64..0.03,
            seed in any::<u64>(),
        ) {
            let cameras: Vec<(String, Camera)> = poses
                .iter()
                .enumerate()
                .map(|(i, &(x, y, z, yaw, tx, ty))| {
                    let size = [sizes[i].0 * 2, sizes[i].1 * 2];
                    let (k1, k2, p1, p2) = lens[i];
                    let distortion = PlumbBob { k1, k2, p1, p2, k3: 0.0 };
                    let f = focal[i] * size[0] as f64;
                    (format!("cam{i}"), camera([x, y, z], yaw, [tx, ty], size, f, distortion))
                })
                .collect();
            let mosaic = mosaic_cameras(&cameras);
            // A strong barrel lens can stretch a footprint past what a
            // layout takes (hundreds of metres): such rigs are not drawn.
            let layout = MosaicLayout::around_cameras(&mosaic, metres_per_px, 0.05);
            prop_assume!(layout.is_ok(), "layout refused: {:?}", layout.err());
            let layout = layout.unwrap();
            let table = WarpTable::new(&layout, &mosaic).unwrap();
            let owned: Vec<OwnedYuvFrame> = cameras
                .iter()
                .enumerate()
                .map(|(i, (_, c))| {
                    noise_frame(c.intrinsics.width, c.intrinsics.height, seed.wrapping_add(i as u64))
                })
                .collect();
            let frames: Vec<Option<YuvFrame<'_>>> = owned
                .iter()
                .zip(&present)
                .map(|(f, &p)| p.then(|| f.as_frame()))
                .collect();
            let gains: Vec<CameraGains> = gains
                .iter()
                .map(|&(luma_q8, cb, cr)| CameraGains { luma_q8, cb, cr })
                .collect();
            let (on_gpu, on_cpu) = warp_both(&table, &frames, &gains);
            prop_assert_eq!(first_difference(&on_gpu, &on_cpu), None);
        }
    }

    #[test]
    fn a_floor_square_lands_at_its_floor_point_in_the_mosaic() {
        // A 0.2 m white square centred on (1.7, 1.1), seen by both cameras.
        let centre = FloorPoint::new(1.7, 1.1);
        let floor = |p: FloorPoint| {
            let inside = (p.0.x - 1.7).abs() <= 0.1 && (p.0.y - 1.1).abs() <= 0.1;
            if inside {
                [255, 255, 255]
            } else {
                [40, 40, 40]
            }
        };
        let cameras = vec![
            (
                "a".to_string(),
                camera([1.2, 1.0, 2.5], 0.3, [0.02, 0.0], [200, 150], 140.0, barrel()),
            ),
            (
                "b".to_string(),
                camera([2.3, 1.3, 2.6], 2.0, [0.0, -0.03], [200, 150], 150.0, barrel()),
            ),
        ];
        let mosaic = mosaic_cameras(&cameras);
        for cam in &mosaic {
            let raw = cam.floor_to_pixel(centre).unwrap();
            assert!(
                cam.border_distance_px(raw) > 20.0,
                "{} must see the square",
                cam.camera_name()
            );
        }
        let layout = MosaicLayout::around_cameras(&mosaic, 0.01, 0.1).unwrap();
        let table = WarpTable::new(&layout, &mosaic).unwrap();
        let owned: Vec<OwnedYuvFrame> =
            cameras.iter().map(|(_, c)| render_frame(c, floor)).collect();
        let frames: Vec<_> = owned.iter().map(|f| Some(f.as_frame())).collect();
        let (on_gpu, _) = warp_both(&table, &frames, &[]);
        let rgb = on_gpu.to_rgb_bt601();
        let at = |x: f64, y: f64| {
            let p = layout.floor_to_pixel(FloorPoint::new(x, y));
            let i = (p.0.y.round() as usize * rgb.width as usize + p.0.x.round() as usize) * 3;
            [rgb.data[i], rgb.data[i + 1], rgb.data[i + 2]]
        };
        // Inside the square, 3 cm from its edges: white. 3 cm outside: the floor.
        for (x, y) in [(1.7, 1.1), (1.63, 1.03), (1.77, 1.17), (1.63, 1.17), (1.77, 1.03)] {
            let px = at(x, y);
            assert!(px.iter().all(|&c| c >= 248), "({x}, {y}): {px:?}");
        }
        for (x, y) in [(1.57, 1.1), (1.83, 1.1), (1.7, 0.97), (1.7, 1.23)] {
            let px = at(x, y);
            assert!(px.iter().all(|&c| c.abs_diff(40) <= 3), "({x}, {y}): {px:?}");
        }
        // The square's centroid in the mosaic is the floor point's pixel.
        let (mut n, mut sum_c, mut sum_r) = (0.0, 0.0, 0.0);
        let w = on_gpu.width as usize;
        for (i, &y) in on_gpu.y.iter().enumerate() {
            if y > 130 {
                n += 1.0;
                sum_c += (i % w) as f64;
                sum_r += (i / w) as f64;
            }
        }
        let want = layout.floor_to_pixel(centre);
        let got = (sum_c / n, sum_r / n);
        assert!(
            (got.0 - want.0.x).abs() < 0.3 && (got.1 - want.0.y).abs() < 0.3,
            "{got:?} vs {want:?}"
        );
        assert!((n - 400.0).abs() < 30.0, "square area {n} px, want 20 x 20");
    }

    #[test]
    fn warp_names_the_camera_whose_frame_is_wrong() {
        let cameras = vec![
            (
                "a".to_string(),
                camera([1.0, 1.0, 2.5], 0.0, [0.0; 2], [40, 30], 30.0, PlumbBob::NONE),
            ),
            (
                "b".to_string(),
                camera([1.5, 1.0, 2.5], 0.0, [0.0; 2], [40, 30], 30.0, PlumbBob::NONE),
            ),
        ];
        let mosaic = mosaic_cameras(&cameras);
        let layout = MosaicLayout::around_cameras(&mosaic, 0.05, 0.0).unwrap();
        let table = WarpTable::new(&layout, &mosaic).unwrap();
        let mut kernel = TableWarpKernel::new(gpu(), &table).unwrap();
        let good = OwnedYuvFrame::filled(40, 30, [100, 128, 128]);
        let small = OwnedYuvFrame::filled(40, 28, [100, 128, 128]);
        let mut out = OwnedYuvFrame::filled(0, 0, [0; 3]);
        let err = kernel.warp(&[Some(good.as_frame())], &[], &mut out).unwrap_err();
        assert!(err.to_string().contains("1 frames for 2 cameras"), "{err}");
        let frames = [Some(good.as_frame()), Some(small.as_frame())];
        let err = kernel.warp(&frames, &[], &mut out).unwrap_err();
        assert!(err.to_string().contains('b') && err.to_string().contains("40x28"), "{err}");
        let err = table.warp(&frames, &[], &mut out).unwrap_err();
        assert!(err.to_string().contains("40x28"), "{err}");
        let short = YuvFrame { y: &good.y[..100], ..good.as_frame() };
        let err = kernel.warp(&[Some(short), None], &[], &mut out).unwrap_err();
        assert!(matches!(&err, Error::Frame { camera, .. } if camera == "a"), "{err}");
        // The kernel still warps after refusing.
        let noise = noise_frame(40, 30, 9);
        let frames = [Some(good.as_frame()), Some(noise.as_frame())];
        kernel.warp(&frames, &[], &mut out).unwrap();
        let mut want = OwnedYuvFrame::filled(0, 0, [0; 3]);
        table.warp(&frames, &[], &mut want).unwrap();
        assert_eq!(out, want);
        gpu().check().unwrap();
    }

    #[test]
    fn planes_are_packed_on_word_boundaries() {
        let cameras = [
            TableCamera { name: "a".into(), width: 6, height: 2 },
            TableCamera { name: "b".into(), width: 2, height: 2 },
        ];
        let (offsets, len) = pack_planes(&cameras);
        assert_eq!(offsets[0], PlaneOffsets { y: 0, u: 12, v: 16 });
        assert_eq!(offsets[1], PlaneOffsets { y: 20, u: 24, v: 28 });
        assert_eq!(len, 32);
    }
}
