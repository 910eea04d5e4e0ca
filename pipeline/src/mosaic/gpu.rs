//! The GPU warp: `shaders/mosaic.wgsl`, one invocation per mosaic pixel,
//! every camera in one dispatch.
//!
//! [`MosaicKernel`] is built once for a layout and a set of cameras: it
//! owns the pipeline, bind group layout, bind group and every buffer
//! (parameters, camera uniforms, packed frame planes, output, readback).
//! Each [`MosaicKernel::render`] packs the frames into a reused host
//! buffer, writes it, dispatches, copies to the readback buffer and
//! waits for the map, so no allocation happens per frame set.
//!
//! wgpu reports validation and out-of-memory errors through the device's
//! uncaptured-error handler, not from these calls; with a
//! [`crate::gpu::GpuContext`] call its `check` after rendering. (Error
//! scopes would return them here, but without wgpu's `std` feature their
//! stack is global to all threads, so two stages pushing scopes at once
//! would pop each other's.)

use std::sync::mpsc;

use nadir_stitching::{MosaicCamera, MosaicLayout};
use wgpu::util::DeviceExt;

use super::params::{pack_planes, GpuCameraParams, GpuMosaicParams, PlaneOffsets};
use super::MosaicImage;
use crate::error::Error;
use crate::frame::copy_plane_rows;
use crate::frame::YuvFrame;

/// The WGSL source, validated by naga in this module's tests.
pub const MOSAIC_WGSL: &str = include_str!("../../../shaders/mosaic.wgsl");
/// Workgroup side (8 x 8 = 64 invocations), as in the shader.
const WORKGROUP_SIDE: u32 = 8;

/// The mosaic warp on the GPU for one layout and camera set.
#[derive(Debug)]
pub struct MosaicKernel {
    layout: MosaicLayout,
    camera_sizes: Vec<(String, u32, u32)>,
    plane_offsets: Vec<PlaneOffsets>,
    pipeline: wgpu::ComputePipeline,
    bind_group_layout: wgpu::BindGroupLayout,
    bind_group: wgpu::BindGroup,
    cameras_buffer: wgpu::Buffer,
    planes_buffer: wgpu::Buffer,
    output_buffer: wgpu::Buffer,
    readback_buffer: wgpu::Buffer,
    planes_staging: Vec<u8>,
}

impl MosaicKernel {
    /// Builds the pipeline and allocates every buffer for mosaics of
    /// `layout` from `cameras` (frames must later come in this order and
    /// at these sizes). Errors when a camera's size is odd or a buffer or
    /// the dispatch exceeds the device's limits.
    pub fn new(
        device: &wgpu::Device,
        layout: &MosaicLayout,
        cameras: &[MosaicCamera],
    ) -> Result<Self, Error> {
        if cameras.is_empty() {
            return Err(Error::Mosaic { reason: "no cameras".into() });
        }
        for cam in cameras {
            let (width, height) = (cam.width_px(), cam.height_px());
            if width % 2 == 1 || height % 2 == 1 {
                let camera = cam.camera_name().to_string();
                return Err(Error::Mosaic {
                    reason: format!(
                        "camera {camera:?}: image size {width}x{height} is not even (yuv420p)"
                    ),
                });
            }
        }
        let (plane_offsets, planes_len) = pack_planes(cameras);
        let output_len = layout.pixel_count() as u64 * 4;
        let cameras_len = (cameras.len() * std::mem::size_of::<GpuCameraParams>()) as u64;
        check_limits(device, planes_len as u64, output_len, cameras_len, layout)?;

        let params = GpuMosaicParams {
            width: layout.width_px,
            height: layout.height_px,
            camera_count: cameras.len() as u32,
            _pad: 0,
        };
        let params_buffer = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("mosaic params"),
            contents: bytemuck::bytes_of(&params),
            usage: wgpu::BufferUsages::UNIFORM,
        });
        let uniforms = camera_uniforms(cameras, layout, &plane_offsets);
        let cameras_buffer = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("mosaic cameras"),
            contents: bytemuck::cast_slice(&uniforms),
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
        });
        let planes_buffer = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("mosaic frame planes"),
            size: planes_len as u64,
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let output_buffer = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("mosaic rgba"),
            size: output_len,
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
            mapped_at_creation: false,
        });
        let readback_buffer = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("mosaic readback"),
            size: output_len,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });

        let storage = |binding: u32, read_only: bool| wgpu::BindGroupLayoutEntry {
            binding,
            visibility: wgpu::ShaderStages::COMPUTE,
            ty: wgpu::BindingType::Buffer {
                ty: wgpu::BufferBindingType::Storage { read_only },
                has_dynamic_offset: false,
                min_binding_size: None,
            },
            count: None,
        };
        let bind_group_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("mosaic bind group layout"),
            entries: &[
                wgpu::BindGroupLayoutEntry {
                    binding: 0,
                    visibility: wgpu::ShaderStages::COMPUTE,
                    ty: wgpu::BindingType::Buffer {
                        ty: wgpu::BufferBindingType::Uniform,
                        has_dynamic_offset: false,
                        min_binding_size: wgpu::BufferSize::new(
                            std::mem::size_of::<GpuMosaicParams>() as u64,
                        ),
                    },
                    count: None,
                },
                storage(1, true),
                storage(2, true),
                storage(3, false),
            ],
        });
        let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("mosaic bind group"),
            layout: &bind_group_layout,
            entries: &[
                wgpu::BindGroupEntry { binding: 0, resource: params_buffer.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 1, resource: cameras_buffer.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 2, resource: planes_buffer.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 3, resource: output_buffer.as_entire_binding() },
            ],
        });
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("mosaic.wgsl"),
            source: wgpu::ShaderSource::Wgsl(MOSAIC_WGSL.into()),
        });
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("mosaic pipeline layout"),
            bind_group_layouts: &[Some(&bind_group_layout)],
            immediate_size: 0,
        });
        let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some("mosaic pipeline"),
            layout: Some(&pipeline_layout),
            module: &module,
            entry_point: Some("main"),
            compilation_options: Default::default(),
            cache: None,
        });
        Ok(Self {
            layout: *layout,
            camera_sizes: cameras
                .iter()
                .map(|c| (c.camera_name().to_string(), c.width_px(), c.height_px()))
                .collect(),
            plane_offsets,
            pipeline,
            bind_group_layout,
            bind_group,
            cameras_buffer,
            planes_buffer,
            output_buffer,
            readback_buffer,
            planes_staging: vec![0; planes_len],
        })
    }

    /// The layout this kernel renders.
    pub fn layout(&self) -> &MosaicLayout {
        &self.layout
    }

    /// The bind group layout (binding 0 parameters, 1 cameras, 2 planes,
    /// 3 output).
    pub fn bind_group_layout(&self) -> &wgpu::BindGroupLayout {
        &self.bind_group_layout
    }

    /// Replaces the cameras' calibrations (a refit), keeping the buffers:
    /// the count and each image size must stay as built.
    pub fn set_cameras(
        &mut self,
        queue: &wgpu::Queue,
        cameras: &[MosaicCamera],
    ) -> Result<(), Error> {
        if cameras.len() != self.camera_sizes.len() {
            return Err(Error::Mosaic {
                reason: format!("{} frames for {} cameras", cameras.len(), self.camera_sizes.len()),
            });
        }
        for (index, (cam, (name, w, h))) in cameras.iter().zip(&self.camera_sizes).enumerate() {
            if (cam.width_px(), cam.height_px()) != (*w, *h) {
                return Err(Error::Mosaic {
                    reason: format!(
                        "camera {index}: {:?} is {}x{}, the kernel was built for {name:?} at {w}x{h}",
                        cam.camera_name(),
                        cam.width_px(),
                        cam.height_px()
                    ),
                });
            }
        }
        let uniforms = camera_uniforms(cameras, &self.layout, &self.plane_offsets);
        queue.write_buffer(&self.cameras_buffer, 0, bytemuck::cast_slice(&uniforms));
        let names = cameras.iter().map(|c| c.camera_name().to_string());
        for ((name, _, _), new_name) in self.camera_sizes.iter_mut().zip(names) {
            *name = new_name;
        }
        Ok(())
    }

    /// Renders the mosaic of one frame set (one frame per camera, in the
    /// kernel's camera order) into `out`, resized to the layout. Blocks
    /// until the result is read back.
    pub fn render(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        frames: &[YuvFrame<'_>],
        out: &mut MosaicImage,
    ) -> Result<(), Error> {
        self.check(frames)?;
        for (frame, offsets) in frames.iter().zip(&self.plane_offsets) {
            pack_frame(frame, *offsets, &mut self.planes_staging);
        }
        queue.write_buffer(&self.planes_buffer, 0, &self.planes_staging);

        let mut encoder = device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("mosaic") });
        {
            let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("mosaic warp"),
                timestamp_writes: None,
            });
            pass.set_pipeline(&self.pipeline);
            pass.set_bind_group(0, &self.bind_group, &[]);
            pass.dispatch_workgroups(
                self.layout.width_px.div_ceil(WORKGROUP_SIDE),
                self.layout.height_px.div_ceil(WORKGROUP_SIDE),
                1,
            );
        }
        encoder.copy_buffer_to_buffer(&self.output_buffer, 0, &self.readback_buffer, 0, None);
        let submission_index = queue.submit([encoder.finish()]);

        let (sender, receiver) = mpsc::channel();
        self.readback_buffer.map_async(wgpu::MapMode::Read, .., move |result| {
            // The receiver outlives the poll below; a failed send cannot happen.
            let _ = sender.send(result);
        });
        device
            .poll(wgpu::PollType::Wait { submission_index: Some(submission_index), timeout: None })
            .map_err(|e| Error::Readback {
                adapter: "the mosaic's device".into(),
                buffer: "mosaic read-back".into(),
                reason: e.to_string(),
            })?;
        receiver
            .recv()
            .map_err(|e| Error::Readback {
                adapter: "the mosaic's device".into(),
                buffer: "mosaic read-back".into(),
                reason: e.to_string(),
            })?
            .map_err(|e| Error::Readback {
                adapter: "the mosaic's device".into(),
                buffer: "mosaic read-back".into(),
                reason: e.to_string(),
            })?;
        out.resize(self.layout.width_px, self.layout.height_px);
        let copied = match self.readback_buffer.get_mapped_range(..) {
            Ok(mapped) => {
                out.rgba.copy_from_slice(&mapped);
                Ok(())
            }
            Err(e) => Err(Error::Readback {
                adapter: "the mosaic's device".into(),
                buffer: "mosaic read-back".into(),
                reason: e.to_string(),
            }),
        };
        // Unmapped on failure too, so that the next frame set can map it.
        self.readback_buffer.unmap();
        copied
    }

    fn check(&self, frames: &[YuvFrame<'_>]) -> Result<(), Error> {
        if frames.len() != self.camera_sizes.len() {
            return Err(Error::Mosaic {
                reason: format!("{} frames for {} cameras", frames.len(), self.camera_sizes.len()),
            });
        }
        for ((camera, width, height), frame) in self.camera_sizes.iter().zip(frames) {
            if (frame.width, frame.height) != (*width, *height) {
                return Err(Error::ImageSize {
                    camera: camera.clone(),
                    got: (frame.width, frame.height),
                    expected: (*width, *height),
                });
            }
            frame
                .validate()
                .map_err(|fault| Error::Frame { camera: format!("{camera:?}"), fault })?;
        }
        Ok(())
    }
}

fn camera_uniforms(
    cameras: &[MosaicCamera],
    layout: &MosaicLayout,
    offsets: &[PlaneOffsets],
) -> Vec<GpuCameraParams> {
    cameras.iter().zip(offsets).map(|(c, o)| GpuCameraParams::new(c, layout, *o)).collect()
}

/// Copies a (validated) frame's planes, dropping row padding, to `offsets`.
fn pack_frame(frame: &YuvFrame<'_>, offsets: PlaneOffsets, staging: &mut [u8]) {
    let (w, h) = (frame.width as usize, frame.height as usize);
    let planes = [
        (frame.y, frame.y_stride, w, h, offsets.y),
        (frame.u, frame.uv_stride, w / 2, h / 2, offsets.u),
        (frame.v, frame.uv_stride, w / 2, h / 2, offsets.v),
    ];
    for (plane, stride, row_len, rows, start) in planes {
        copy_plane_rows(&mut staging[start..], row_len, plane, stride, row_len, rows);
    }
}

fn check_limits(
    device: &wgpu::Device,
    planes_len: u64,
    output_len: u64,
    cameras_len: u64,
    layout: &MosaicLayout,
) -> Result<(), Error> {
    let limits = device.limits();
    let binding = limits.max_storage_buffer_binding_size.min(limits.max_buffer_size);
    for (what, need) in [
        ("frame buffer bytes", planes_len),
        ("output buffer bytes", output_len),
        ("camera buffer bytes", cameras_len),
    ] {
        if need > binding {
            return Err(Error::TooLarge { what: format!("mosaic {what}"), need, limit: binding });
        }
    }
    // Plane offsets are u32 in the shader.
    if planes_len > u32::MAX as u64 {
        return Err(Error::TooLarge {
            what: "mosaic frame buffer bytes".into(),
            need: planes_len,
            limit: u32::MAX as u64,
        });
    }
    let groups = layout.width_px.max(layout.height_px).div_ceil(WORKGROUP_SIDE);
    if groups > limits.max_compute_workgroups_per_dimension {
        return Err(Error::TooLarge {
            what: "mosaic workgroups per dimension".into(),
            need: groups as u64,
            limit: limits.max_compute_workgroups_per_dimension as u64,
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use std::time::Instant;

    use nadir_stitching::camera::PlumbBob;
    use nadir_stitching::{Camera, FloorPoint};
    use proptest::prelude::*;

    use super::*;
    use crate::frame::OwnedYuvFrame;
    use crate::mosaic::render_mosaic_cpu;
    use crate::mosaic::testkit::{self, barrel, camera, compare, gpu, noise_frame, render_frame};

    fn mosaic_cameras(cameras: &[(String, Camera)]) -> Vec<MosaicCamera> {
        cameras.iter().map(|(n, c)| MosaicCamera::from_camera(n, c).unwrap()).collect()
    }

    /// GPU and CPU mosaics of one frame set, after checking the device
    /// recorded no error.
    fn render_both(
        layout: &MosaicLayout,
        cameras: &[MosaicCamera],
        frames: &[YuvFrame<'_>],
    ) -> (MosaicImage, MosaicImage) {
        let context = gpu();
        let mut kernel = MosaicKernel::new(context.device(), layout, cameras).unwrap();
        let mut on_gpu = MosaicImage::default();
        kernel.render(context.device(), context.queue(), frames, &mut on_gpu).unwrap();
        context.check().unwrap();
        let mut on_cpu = MosaicImage::default();
        render_mosaic_cpu(layout, cameras, frames, &mut on_cpu).unwrap();
        (on_gpu, on_cpu)
    }

    #[test]
    fn wgsl_validates_with_naga() {
        let module = naga::front::wgsl::parse_str(MOSAIC_WGSL).expect("mosaic.wgsl parses");
        naga::valid::Validator::new(
            naga::valid::ValidationFlags::all(),
            naga::valid::Capabilities::empty(),
        )
        .validate(&module)
        .expect("mosaic.wgsl validates");
        let entry = module.entry_points.iter().find(|e| e.name == "main").expect("entry main");
        assert_eq!(entry.workgroup_size, [WORKGROUP_SIDE, WORKGROUP_SIDE, 1]);
    }

    #[test]
    fn gpu_equals_cpu_on_a_fixed_rig_with_strided_frames() {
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
        let frames = [owned[0].as_frame(), strided];
        let (on_gpu, on_cpu) = render_both(&layout, &mosaic, &frames);
        let agreement = compare(&on_gpu, &on_cpu, &layout, &mosaic);
        eprintln!("fixed rig {}x{}: {agreement:?}", layout.width_px, layout.height_px);
        assert!(agreement.both_seen > layout.pixel_count() / 2, "{agreement:?}");
        assert!(agreement.coverage_mismatches <= 8, "{agreement:?}");
        // The padding (7) must not leak in: the tight frames give the same mosaic.
        let tight = [owned[0].as_frame(), owned[1].as_frame()];
        let mut from_tight = MosaicImage::default();
        render_mosaic_cpu(&layout, &mosaic, &tight, &mut from_tight).unwrap();
        assert_eq!(from_tight, on_cpu);
    }

    proptest! {
        // lavapipe is slow to build pipelines: few cases.
        #![proptest_config(ProptestConfig::with_cases(6))]
        #[test]
        fn gpu_equals_cpu_on_random_rigs(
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
            let layout = MosaicLayout::around_cameras(&mosaic, metres_per_px, 0.05).unwrap();
            let owned: Vec<OwnedYuvFrame> = cameras
                .iter()
                .enumerate()
                .map(|(i, (_, c))| {
                    noise_frame(c.intrinsics.width, c.intrinsics.height, seed.wrapping_add(i as u64))
                })
                .collect();
            let frames: Vec<YuvFrame<'_>> = owned.iter().map(OwnedYuvFrame::as_frame).collect();
            let (on_gpu, on_cpu) = render_both(&layout, &mosaic, &frames);
            let agreement = compare(&on_gpu, &on_cpu, &layout, &mosaic);
            prop_assert!(agreement.both_seen > 0, "{:?}", agreement);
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
        let owned: Vec<OwnedYuvFrame> =
            cameras.iter().map(|(_, c)| render_frame(c, floor)).collect();
        let frames: Vec<YuvFrame<'_>> = owned.iter().map(OwnedYuvFrame::as_frame).collect();
        let (on_gpu, on_cpu) = render_both(&layout, &mosaic, &frames);
        for image in [&on_gpu, &on_cpu] {
            let at = |x: f64, y: f64| {
                let p = layout.floor_to_pixel(FloorPoint::new(x, y));
                image.get(p.0.x.round() as u32, p.0.y.round() as u32).unwrap()
            };
            // Inside the square, 3 cm from its edges: white. 3 cm outside: the floor.
            for (x, y) in [(1.7, 1.1), (1.63, 1.03), (1.77, 1.17), (1.63, 1.17), (1.77, 1.03)] {
                let px = at(x, y);
                assert!(px[..3].iter().all(|&c| c >= 250) && px[3] == 255, "({x}, {y}): {px:?}");
            }
            for (x, y) in [(1.57, 1.1), (1.83, 1.1), (1.7, 0.97), (1.7, 1.23)] {
                let px = at(x, y);
                assert!(px[..3].iter().all(|&c| c.abs_diff(40) <= 2), "({x}, {y}): {px:?}");
            }
            // The square's centroid in the mosaic is the floor point's pixel.
            let (mut n, mut sum_c, mut sum_r) = (0.0, 0.0, 0.0);
            for row in 0..image.height {
                for col in 0..image.width {
                    if image.get(col, row).unwrap()[0] > 147 {
                        n += 1.0;
                        sum_c += col as f64;
                        sum_r += row as f64;
                    }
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
    }

    #[test]
    fn render_names_the_camera_whose_frame_is_wrong() {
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
        let context = gpu();
        let mut kernel = MosaicKernel::new(context.device(), &layout, &mosaic).unwrap();
        let good = OwnedYuvFrame::filled(40, 30, [100, 128, 128]);
        let small = OwnedYuvFrame::filled(40, 28, [100, 128, 128]);
        let mut out = MosaicImage::default();
        let (d, q) = (context.device(), context.queue());
        let err = kernel.render(d, q, &[good.as_frame()], &mut out).unwrap_err();
        assert!(err.to_string().contains("1 frames for 2 cameras"), "{err}");
        let err = kernel.render(d, q, &[good.as_frame(), small.as_frame()], &mut out).unwrap_err();
        assert!(err.to_string().contains("\"b\"") && err.to_string().contains("40x28"), "{err}");
        let short = YuvFrame { y: &good.y[..100], ..good.as_frame() };
        let err = kernel.render(d, q, &[short, good.as_frame()], &mut out).unwrap_err();
        assert!(matches!(&err, Error::Frame { camera, .. } if camera == "\"a\""), "{err}");
        let err =
            render_mosaic_cpu(&layout, &mosaic, &[good.as_frame(), small.as_frame()], &mut out)
                .unwrap_err();
        assert!(err.to_string().contains("\"b\""), "{err}");
        // A refit with another image size is refused; a moved camera is not.
        let odd = mosaic_cameras(&[(
            "a".to_string(),
            camera([1.0, 1.0, 2.5], 0.0, [0.0; 2], [42, 30], 30.0, PlumbBob::NONE),
        )]);
        assert!(matches!(MosaicKernel::new(d, &layout, &[]), Err(Error::Mosaic { .. })));
        let moved = mosaic_cameras(&[
            (
                "a".to_string(),
                camera([1.1, 1.0, 2.5], 0.2, [0.0; 2], [40, 30], 30.0, PlumbBob::NONE),
            ),
            cameras[1].clone(),
        ]);
        let err = kernel.set_cameras(q, &[odd[0].clone(), mosaic[1].clone()]).unwrap_err();
        assert!(err.to_string().contains("camera 0: "), "{err}");
        kernel.set_cameras(q, &moved).unwrap();
        let noise = noise_frame(40, 30, 9);
        let frames = [good.as_frame(), noise.as_frame()];
        kernel.render(d, q, &frames, &mut out).unwrap();
        let mut want = MosaicImage::default();
        render_mosaic_cpu(&layout, &moved, &frames, &mut want).unwrap();
        compare(&out, &want, &layout, &moved);
        context.check().unwrap();
    }

    fn median_ms(mut samples: Vec<f64>) -> f64 {
        samples.sort_by(f64::total_cmp);
        samples[samples.len() / 2]
    }

    /// Median GPU and CPU milliseconds for one layout, and both mosaics.
    fn time_layout(
        layout: &MosaicLayout,
        cameras: &[MosaicCamera],
        frames: &[YuvFrame<'_>],
    ) -> (f64, f64, MosaicImage, MosaicImage) {
        let context = gpu();
        let (d, q) = (context.device(), context.queue());
        let mut kernel = MosaicKernel::new(d, layout, cameras).unwrap();
        let mut on_gpu = MosaicImage::default();
        kernel.render(d, q, frames, &mut on_gpu).unwrap();
        let gpu_ms: Vec<f64> = (0..7)
            .map(|_| {
                let start = Instant::now();
                kernel.render(d, q, frames, &mut on_gpu).unwrap();
                start.elapsed().as_secs_f64() * 1e3
            })
            .collect();
        context.check().unwrap();
        let mut on_cpu = MosaicImage::default();
        let cpu_ms: Vec<f64> = (0..3)
            .map(|_| {
                let start = Instant::now();
                render_mosaic_cpu(layout, cameras, frames, &mut on_cpu).unwrap();
                start.elapsed().as_secs_f64() * 1e3
            })
            .collect();
        (median_ms(gpu_ms), median_ms(cpu_ms), on_gpu, on_cpu)
    }

    /// Timing: 4 cameras of 1280 x 720 at 10 mm/px into (a) the default
    /// extent (footprints plus 0.1 m), (b) the 6 m x 4.5 m working area,
    /// (c) a 1 x 1 mosaic (the cost of packing, uploading and reading
    /// back, nearly no warp). GPU times include upload, dispatch and
    /// readback. Writes the default-extent picture to `$NADIR_MOSAIC_PPM`
    /// (default /tmp/nadir-mosaic.ppm). Run with
    /// `cargo test -p nadir-pipeline --lib mosaic::gpu::tests::bench -- --ignored --nocapture`.
    #[test]
    #[ignore]
    fn bench_four_cameras_720p_at_10_mm() {
        let cameras = testkit::four_cameras_720p();
        let mosaic = mosaic_cameras(&cameras);
        let owned: Vec<OwnedYuvFrame> =
            cameras.iter().map(|(_, c)| render_frame(c, testkit::floor_pattern)).collect();
        let frames: Vec<YuvFrame<'_>> = owned.iter().map(OwnedYuvFrame::as_frame).collect();
        let layouts = [
            ("default extent", MosaicLayout::around_cameras(&mosaic, 0.01, 0.10).unwrap()),
            (
                "6 m x 4.5 m working area",
                MosaicLayout::new(FloorPoint::new(0.005, 4.495), 0.01, 600, 450).unwrap(),
            ),
            (
                "1 x 1 (transfers only)",
                MosaicLayout::new(FloorPoint::new(3.0, 2.0), 0.01, 1, 1).unwrap(),
            ),
        ];
        eprintln!("adapter: {}", gpu().adapter_name());
        for (i, (name, layout)) in layouts.iter().enumerate() {
            let (gpu_ms, cpu_ms, on_gpu, on_cpu) = time_layout(layout, &mosaic, &frames);
            let agreement = compare(&on_gpu, &on_cpu, layout, &mosaic);
            eprintln!(
                "{name}: {}x{} px: GPU {gpu_ms:.1} ms (median of 7), CPU reference {cpu_ms:.1} ms \
                 (median of 3); {agreement:?}",
                layout.width_px, layout.height_px
            );
            if i == 0 {
                let path = std::env::var_os("NADIR_MOSAIC_PPM")
                    .map(std::path::PathBuf::from)
                    .unwrap_or_else(|| "/tmp/nadir-mosaic.ppm".into());
                on_gpu.write_ppm(&path).unwrap();
                eprintln!("picture: {}", path.display());
            }
        }
    }
}
