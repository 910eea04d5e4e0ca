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
//!
//! `detect_720p_decoded` times the CPU stage, for 1 and 4 cameras, on the
//! same frames as `nadir run` sees them: encoded as `nadir sim` encodes
//! the scene (crf 27, a keyframe every 60 frames; frames 120 to 158, so
//! that frame 150 is 30 frames into its group and not the last one the
//! encoder sees, as in the scene's video) and decoded as `nadir run`
//! decodes. The codec's noise makes ragged blob edges, which cost the
//! sub-cell refinement more than clean renders do.

use std::path::Path;

use criterion::measurement::WallTime;
use criterion::{
    criterion_group, criterion_main, BenchmarkGroup, BenchmarkId, Criterion, Throughput,
};
use nadir::pipeline::detect::cpu::classify_frame;
use nadir::pipeline::detect::gpu::GpuDetector;
use nadir::pipeline::detect::{Blob, ColourTable, CpuBackend, CpuLabeller};
use nadir::pipeline::frame::YuvFrame;
use nadir::pipeline::gpu::GpuContext;
use nadir::pipeline::ingest::{DecodedFrame, SourceOptions, VideoSource};
use nadir::pipeline::video::{H264Writer, RgbImage, Yuv420Image};
use nadir::sim::{h264_settings, CameraRenderer, Scene, SimModel};

/// The frame of the default scene both groups detect in.
const FRAME: u64 = 150;
/// Frames encoded after it, so that the encoder's lookahead treats it as
/// a frame in the middle of the video.
const FRAMES_AFTER: u64 = 8;

fn default_model() -> SimModel {
    let scene = Scene::default_scene();
    SimModel::new(&scene, 1, Path::new("<default>")).expect("the default scene is valid")
}

/// Frame 150 (t = 5 s) of each default-scene camera, as yuv420p.
fn rendered_frames() -> Vec<Yuv420Image> {
    let model = default_model();
    (0..model.cameras.len())
        .map(|camera| {
            let mut renderer = CameraRenderer::new(&model, camera);
            let mut rgb = RgbImage::new(1, 1);
            renderer.render_frame(FRAME, &mut rgb);
            Yuv420Image::from_rgb_bt601(&rgb).expect("even frame size")
        })
        .collect()
}

/// Frame 150 of each default-scene camera through the scene's encoder
/// and `nadir run`'s decoder (module doc).
fn decoded_frames() -> Vec<DecodedFrame> {
    let model = default_model();
    let first = FRAME - FRAME % u64::from(model.scene.video.gop);
    let dir = std::env::temp_dir().join(format!("nadir-bench-detect-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("a temporary directory");
    let frames = (0..model.cameras.len())
        .map(|camera| {
            let settings = h264_settings(&model, camera);
            let mut renderer = CameraRenderer::new(&model, camera);
            let (width, height) = renderer.size();
            let path = dir.join(format!("{camera}.mp4"));
            let mut writer = H264Writer::create(&path, width, height, &settings).expect("encoder");
            let (mut rgb, mut yuv) =
                (RgbImage::new(width, height), Yuv420Image::new(width, height));
            for frame in first..=FRAME + FRAMES_AFTER {
                renderer.render_frame(frame, &mut rgb);
                yuv.set_from_rgb(&rgb, settings.colour);
                writer.write(&yuv).expect("encoding");
            }
            writer.finish().expect("encoding");
            let path = path.to_str().expect("a UTF-8 path");
            let mut source =
                VideoSource::open("bench", path, &SourceOptions::default()).expect("decoder");
            let mut wanted = None;
            while let Some(frame) = source.next_frame().expect("decoding") {
                if frame.index == FRAME - first {
                    wanted = Some(frame);
                }
            }
            wanted.expect("frame 150 decoded")
        })
        .collect();
    // Best effort: the files are a few hundred kB.
    let _ = std::fs::remove_dir_all(&dir);
    frames
}

/// `cpu_one_core`: the whole CPU stage on this thread, frame after frame.
fn bench_cpu_one_core(
    group: &mut BenchmarkGroup<'_, WallTime>,
    table: &ColourTable,
    frames: &[YuvFrame<'_>],
) {
    let mut labeller = CpuLabeller::new();
    let mut blobs: Vec<Blob> = Vec::new();
    group.bench_with_input(BenchmarkId::new("cpu_one_core", frames.len()), frames, |b, frames| {
        b.iter(|| {
            for frame in frames {
                labeller.label(table, frame, &mut blobs);
            }
        })
    });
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
        bench_cpu_one_core(&mut group, &table, &frames);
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

    let decoded = decoded_frames();
    let mut group = c.benchmark_group("detect_720p_decoded");
    group.sample_size(20);
    for cameras in [1usize, 4] {
        let frames: Vec<YuvFrame<'_>> =
            (0..cameras).map(|i| decoded[i % decoded.len()].as_yuv()).collect();
        group.throughput(Throughput::Elements(pixels_per_frame * cameras as u64));
        bench_cpu_one_core(&mut group, &table, &frames);
    }
    group.finish();
}

criterion_group!(benches, detect);
criterion_main!(benches);
