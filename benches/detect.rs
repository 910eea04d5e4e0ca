//! The detection stage on frames of the built-in default scene (rendered by
//! `nadir sim`'s renderer, 1280x720), for 1, 4, 8 and 16 cameras, CPU
//! backend and GPU backend (lavapipe here) side by side in one run.
//!
//!     cargo bench --bench detect
//!
//! Throughput is camera pixels (luma) per second. The 4 rendered cameras
//! are repeated to make 8 and 16. Stages: `cpu_classify_one_core` is the
//! colour table pass alone; `cpu_one_core` adds labelling and statistics
//! (the whole CPU stage); `gpu` is the whole GPU stage with upload and
//! read-back.

use std::path::Path;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use nadir::pipeline::detect::cpu::classify_frame;
use nadir::pipeline::detect::gpu::GpuDetector;
use nadir::pipeline::detect::{Blob, ColourTable, CpuBackend, CpuLabeller};
use nadir::pipeline::frame::YuvFrame;
use nadir::pipeline::gpu::GpuContext;
use nadir::pipeline::video::{RgbImage, Yuv420Image};
use nadir::sim::{CameraRenderer, Scene, SimModel};

/// Frame 150 (t = 5 s) of each default-scene camera, as yuv420p.
fn rendered_frames() -> Vec<Yuv420Image> {
    let scene = Scene::default_scene();
    let model =
        SimModel::new(&scene, 1, Path::new("<default>")).expect("the default scene is valid");
    (0..scene.cameras.len())
        .map(|camera| {
            let mut renderer = CameraRenderer::new(&model, camera);
            let mut rgb = RgbImage::new(1, 1);
            renderer.render_frame(150, &mut rgb);
            Yuv420Image::from_rgb_bt601(&rgb).expect("even frame size")
        })
        .collect()
}

fn detect(c: &mut Criterion) {
    let images = rendered_frames();
    let table = ColourTable::default();
    let pixels_per_frame = u64::from(images[0].width) * u64::from(images[0].height);
    let gpu = GpuContext::new()
        .map_err(|e| e.to_string())
        .and_then(|context| GpuDetector::new(context, &table).map_err(|e| e.to_string()));
    if let Err(e) = &gpu {
        eprintln!("GPU backend skipped: {e}");
    }
    let mut gpu = gpu.ok();

    let mut group = c.benchmark_group("detect_720p");
    group.sample_size(20);
    for cameras in [1usize, 4, 8, 16] {
        let frames: Vec<YuvFrame<'_>> =
            (0..cameras).map(|i| images[i % images.len()].as_frame()).collect();
        let optional: Vec<Option<YuvFrame<'_>>> = frames.iter().copied().map(Some).collect();
        group.throughput(Throughput::Elements(pixels_per_frame * cameras as u64));

        let mut classes = Vec::new();
        group.bench_with_input(
            BenchmarkId::new("cpu_classify_one_core", cameras),
            &frames,
            |b, frames| {
                b.iter(|| {
                    for frame in frames {
                        classify_frame(&table, frame, &mut classes);
                    }
                })
            },
        );
        let mut labeller = CpuLabeller::new();
        let mut blobs: Vec<Blob> = Vec::new();
        group.bench_with_input(BenchmarkId::new("cpu_one_core", cameras), &frames, |b, frames| {
            b.iter(|| {
                for frame in frames {
                    labeller.label(&table, frame, &mut blobs);
                }
            })
        });
        let mut backend = CpuBackend::new(table.clone(), 0);
        let mut tables = Vec::new();
        group.bench_with_input(
            BenchmarkId::new("cpu_all_cores", cameras),
            &optional,
            |b, frames| b.iter(|| backend.detect(frames, &mut tables)),
        );
        if let Some(gpu) = gpu.as_mut() {
            group.bench_with_input(BenchmarkId::new("gpu", cameras), &frames, |b, frames| {
                b.iter(|| gpu.detect(frames).expect("GPU detection"))
            });
        }
    }
    group.finish();
}

criterion_group!(benches, detect);
criterion_main!(benches);
