//! Printed-tag detection per 720p frame on one core: a frame of the
//! AprilTag acceptance scene (`tests/scenes/tags_seam.toml`, six 36h11 tags
//! of 0.10 m, ~35 px), rendered by the simulator, encoded to H.264 and
//! decoded as `nadir run` sees it (the rendered frame before the codec
//! carries its sensor noise, which makes the library's segmentation some
//! 4 times slower than on the decoded one).
//!
//!     cargo bench --bench tags
//!
//! - `full_scan`: the whole frame every frame (`full_scan_every = 1`); the
//!   library alone plus one copy of the luma plane into its image.
//! - `windowed`: windows around the tags of the frame before only (the
//!   scanner's state after one full scan; full scans held off).
//! - `decimated_2`: the whole frame, quads found at half resolution (what
//!   `--tag-decimate auto` chooses for tags of this size).
//! - `colour_cpu`: the colour stage (CPU backend, one core) on the same
//!   frame, for scale.

use std::path::Path;

use criterion::{criterion_group, criterion_main, Criterion};
use nadir::pipeline::detect::tags::{TagConfig, TagScanner, TagSettings};
use nadir::pipeline::detect::{ColourTable, CpuBackend};
use nadir::pipeline::ingest::{SourceOptions, VideoSource};
use nadir::sim::{write_videos, Scene, SimModel};

fn scene() -> (Scene, SimModel) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/scenes/tags_seam.toml");
    let scene = Scene::from_file(&path).expect("the acceptance scene loads");
    let model = SimModel::new(&scene, 7, &path).expect("valid");
    (scene, model)
}

fn tags(c: &mut Criterion) {
    let (scene, model) = scene();
    // Frame 20 of the first camera: three robots in its view.
    let dir = std::env::temp_dir().join(format!("nadir-bench-tags-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("a temporary folder");
    write_videos(&model, &dir, &|_| {}).expect("the scene renders");
    let video = dir.join(format!("{}.mp4", model.cameras[0].name));
    let mut source =
        VideoSource::open("bench", video.to_str().expect("utf-8"), &SourceOptions::default())
            .expect("the video opens");
    let decoded =
        std::iter::from_fn(|| source.next_frame().expect("decodes")).nth(20).expect("frame 20");
    std::fs::remove_dir_all(&dir).ok();
    let frame = decoded.as_yuv();
    let codes: Vec<_> =
        scene.robots.iter().filter_map(|r| r.marker.tag_code().ok().flatten()).collect();
    let config = |settings: TagSettings| TagConfig::for_codes(&codes, settings).expect("tags");

    let mut group = c.benchmark_group("tags_720p");
    group.sample_size(20);
    let full =
        config(TagSettings { full_scan_every: 1, decimate: Some(1.0), ..TagSettings::default() });
    let mut scanner = TagScanner::new(&full);
    eprintln!("tags in the frame: {}", scanner.scan(&frame).len());
    group.bench_function("full_scan", |b| b.iter(|| scanner.scan(&frame).len()));

    let windowed = config(TagSettings {
        full_scan_every: u32::MAX,
        decimate: Some(1.0),
        ..TagSettings::default()
    });
    let mut scanner = TagScanner::new(&windowed);
    let found = scanner.scan(&frame).len();
    group.bench_function("windowed", |b| {
        b.iter(|| {
            let seen = scanner.scan(&frame).len();
            assert_eq!(seen, found, "a window lost its tag");
            seen
        })
    });

    let decimated =
        config(TagSettings { full_scan_every: 1, decimate: Some(2.0), ..TagSettings::default() });
    let mut scanner = TagScanner::new(&decimated);
    eprintln!("tags found decimated: {}", scanner.scan(&frame).len());
    group.bench_function("decimated_2", |b| b.iter(|| scanner.scan(&frame).len()));

    let mut colour = CpuBackend::new(ColourTable::default(), 1);
    group.bench_function("colour_cpu", |b| {
        b.iter(|| {
            colour.detect_frame(0, &frame, ColourTable::default().standard(), 0.0).blobs.len()
        })
    });
    group.finish();
}

criterion_group!(benches, tags);
criterion_main!(benches);
