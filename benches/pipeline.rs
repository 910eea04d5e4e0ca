//! End to end (decode, detection, tracking, poses to a null sink) through
//! the threaded runner of `nadir run`, for 2, 4, 8 and 16 cameras at 720p.
//!
//!     cargo bench --bench pipeline
//!
//! The first 4 s of the built-in default scene are rendered once into a
//! temporary folder; rigs of N cameras reuse its 4 videos round-robin.
//! Throughput is camera frames per second. Two ceilings, the same files
//! decoded on a thread per camera with nothing else
//! (`ingest::decode_to_end`, as `nadir bench` does): `decode_plain`, the
//! plain decoder (deblocking on), and `decode_skipping`, deblocking skipped
//! as `nadir run` decodes by default; `nadir_run` runs as `nadir run` does.
//! nadir_run / decode_skipping is what detection, tracking and scheduling
//! cost; nadir_run / decode_plain compares with a plain decoder.

mod common;

use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

use criterion::{criterion_group, criterion_main, BatchSize, BenchmarkId, Criterion, Throughput};
use nadir::pipeline::ingest::{decode_to_end, SourceOptions};
use nadir::pipeline::runner::{self, RunOptions};
use nadir::pipeline::sink::{PoseFormat, PoseWriter};
use nadir::pipeline::{Pipeline, PipelineOptions};
use nadir::stitching::rig::RigFile;

const SECONDS: f64 = 4.0;

/// A rig of `cameras` cameras cycling through the scene's four.
fn rig_with(dir: &Path, cameras: usize) -> PathBuf {
    let base = RigFile::load(&dir.join("rig.json")).expect("rendered rig");
    let mut rig = base.clone();
    rig.cameras = (0..cameras)
        .map(|i| {
            let mut camera = base.cameras[i % base.cameras.len()].clone();
            camera.name = format!("cam{i}");
            camera
        })
        .collect();
    let path = dir.join(format!("rig-{cameras}.json"));
    std::fs::write(&path, rig.to_json_pretty()).expect("rig written");
    path
}

fn sources(rig: &Path) -> Vec<(String, String)> {
    let rig = nadir::stitching::Rig::load(rig).expect("rig");
    rig.cameras.iter().map(|c| (c.name.clone(), c.video.clone())).collect()
}

fn pipeline(c: &mut Criterion) {
    let dir = common::render_default_scene("pipeline", SECONDS);
    let frames_per_camera = (SECONDS * 30.0).round() as u64;
    let mut group = c.benchmark_group("end_to_end_720p");
    group.sample_size(10);
    for cameras in [2usize, 4, 8, 16] {
        let rig = rig_with(&dir, cameras);
        let sources = sources(&rig);
        // Fit once here, so that the runs below load the cache.
        Pipeline::open(&rig, PipelineOptions::default()).expect("calibration");
        group.throughput(Throughput::Elements(frames_per_camera * cameras as u64));
        for (name, skip_loop_filter) in [("decode_plain", false), ("decode_skipping", true)] {
            let options = SourceOptions { skip_loop_filter, ..SourceOptions::default() };
            group.bench_with_input(BenchmarkId::new(name, cameras), &sources, |b, sources| {
                b.iter(|| decode_to_end(sources, &options).expect("decoding"))
            });
        }
        group.bench_with_input(BenchmarkId::new("nadir_run", cameras), &sources, |b, sources| {
            // Start-up (rig, calibration cache, colour table) is not timed.
            b.iter_batched(
                || Pipeline::open(&rig, PipelineOptions::default()).expect("pipeline"),
                |mut pipeline| {
                    let mut sink = PoseWriter::new(
                        Box::new(std::io::sink()),
                        "null".into(),
                        PoseFormat::JsonLines,
                    );
                    let stats = runner::run(
                        &mut pipeline,
                        sources,
                        &mut sink,
                        &RunOptions::default(),
                        Arc::new(AtomicBool::new(false)),
                        |_| {},
                    )
                    .expect("run");
                    assert_eq!(stats.frame_sets, frames_per_camera);
                },
                BatchSize::PerIteration,
            )
        });
    }
    group.finish();
    std::fs::remove_dir_all(&dir).ok();
}

criterion_group!(benches, pipeline);
criterion_main!(benches);
