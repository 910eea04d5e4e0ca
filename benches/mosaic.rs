//! The floor mosaic of the built-in default scene (4 x 1280x720, frame
//! 150) at 1 cm per pixel: the table warp on one core (CPU backend) and
//! the same table on the GPU (lavapipe here), side by side in one run.
//!
//!     cargo bench --bench mosaic

use std::path::Path;
use std::time::Instant;

use criterion::{criterion_group, criterion_main, Criterion};
use nadir::pipeline::frame::OwnedYuvFrame;
use nadir::pipeline::gpu::GpuContext;
use nadir::pipeline::mosaic::{TableWarpKernel, WarpTable};
use nadir::pipeline::video::{RgbImage, Yuv420Image};
use nadir::sim::{CameraRenderer, Scene, SimModel};
use nadir::stitching::{MosaicCamera, MosaicLayout};

fn mosaic(c: &mut Criterion) {
    let scene = Scene::default_scene();
    let model = SimModel::new(&scene, 1, Path::new("<default>")).expect("the default scene");
    let frames: Vec<Yuv420Image> = (0..model.cameras.len())
        .map(|camera| {
            let mut renderer = CameraRenderer::new(&model, camera);
            let mut rgb = RgbImage::new(1, 1);
            renderer.render_frame(150, &mut rgb);
            Yuv420Image::from_rgb_bt601(&rgb).expect("even frame size")
        })
        .collect();
    let cameras: Vec<MosaicCamera> = model
        .cameras
        .iter()
        .map(|c| MosaicCamera::from_camera(&c.name, &c.camera).expect("a ceiling camera"))
        .collect();
    let layout = MosaicLayout::around_cameras(&cameras, 0.01, 0.0).expect("a layout");
    let built = Instant::now();
    let table = WarpTable::new(&layout, &cameras).expect("a table");
    eprintln!(
        "mosaic {}x{} from {} cameras; table built in {:.0} ms",
        table.width,
        table.height,
        cameras.len(),
        built.elapsed().as_secs_f64() * 1e3
    );
    let views: Vec<_> = frames.iter().map(|f| Some(f.as_frame())).collect();
    let gains = table.measure_overlaps(&views).expect("frames fit").solve();
    // CPU time of this thread, which other load on a shared machine does
    // not inflate the way it does wall time.
    let mut out = OwnedYuvFrame::filled(0, 0, [0; 3]);
    let runs = 100;
    for _ in 0..10 {
        table.warp(&views, &gains, &mut out).expect("frames fit");
    }
    let cpu = thread_cpu_s();
    for _ in 0..runs {
        table.warp(&views, &gains, &mut out).expect("frames fit");
    }
    if let (Some(before), Some(after)) = (cpu, thread_cpu_s()) {
        eprintln!(
            "table warp: {:.2} ms of thread CPU time per mosaic",
            (after - before) / runs as f64 * 1e3
        );
    }
    let mut group = c.benchmark_group("mosaic_default_scene_1cm");
    group.sample_size(20);
    group.bench_function("table_warp_cpu_one_core", |b| {
        b.iter(|| table.warp(&views, &gains, &mut out).expect("frames fit"))
    });
    group.bench_function("measure_overlaps", |b| {
        b.iter(|| table.measure_overlaps(&views).expect("frames fit").solve())
    });
    match GpuContext::new() {
        Ok(context) => {
            let mut kernel = TableWarpKernel::new(&context, &table).expect("kernel");
            let mut on_gpu = OwnedYuvFrame::filled(0, 0, [0; 3]);
            kernel.warp(&views, &gains, &mut on_gpu).expect("frames fit");
            assert_eq!(on_gpu, out, "the GPU warp equals the CPU's");
            eprintln!("GPU warp on {}", context.adapter_name());
            group.bench_function("table_warp_gpu", |b| {
                b.iter(|| kernel.warp(&views, &gains, &mut on_gpu).expect("frames fit"))
            });
        }
        Err(e) => eprintln!("GPU mosaic skipped: {e}"),
    }
    group.finish();
}

/// This thread's time on a CPU, seconds (Linux: /proc/thread-self/schedstat).
fn thread_cpu_s() -> Option<f64> {
    let text = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    let ns: f64 = text.split_whitespace().next()?.parse().ok()?;
    Some(ns * 1e-9)
}

criterion_group!(benches, mosaic);
criterion_main!(benches);
