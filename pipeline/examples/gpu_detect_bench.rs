//! Times the GPU and CPU detection backends on rendered 720p floor frames
//! and prints medians:
//!
//! ```text
//! cargo run --release -p nadir-pipeline --example gpu_detect_bench [repetitions]
//! ```
//!
//! GPU "blocking" is submit + collect per frame set (upload, four kernels,
//! read-back, one wait); "pipelined" keeps two frame sets in flight, as
//! the pipeline will. CPU is one `CpuLabeller` running the cameras one
//! after another on one thread.

use std::time::{Duration, Instant};

use nadir_pipeline::detect::gpu::fixtures::FloorScene;
use nadir_pipeline::detect::gpu::GpuDetector;
use nadir_pipeline::detect::{Blob, ColourTable, CpuLabeller};
use nadir_pipeline::frame::{OwnedYuvFrame, YuvFrame};
use nadir_pipeline::gpu::GpuContext;

fn median_ms(mut samples: Vec<Duration>) -> f64 {
    samples.sort_unstable();
    samples[samples.len() / 2].as_secs_f64() * 1e3
}

fn time<F: FnMut()>(repetitions: usize, mut run: F) -> f64 {
    run();
    median_ms(
        (0..repetitions)
            .map(|_| {
                let start = Instant::now();
                run();
                start.elapsed()
            })
            .collect(),
    )
}

fn main() -> anyhow_free::Result {
    let repetitions: usize = std::env::args().nth(1).and_then(|n| n.parse().ok()).unwrap_or(60);
    let table = ColourTable::default();
    let context = GpuContext::new()?;
    println!("adapter: {} ({:?})", context.adapter_name(), context.adapter_kind());
    let mut detector = GpuDetector::new(context, &table)?;
    let mut labeller = CpuLabeller::new();
    let mut blobs: Vec<Blob> = Vec::new();

    for (name, scene) in [
        ("14-cell tags, 2-cell lane", FloorScene::hd(0)),
        ("20-cell tags, 6-cell lane", FloorScene { tag_cells: 20, lane_cells: 6, ..FloorScene::hd(0) }),
    ] {
        let frames: Vec<OwnedYuvFrame> =
            (0..4).map(|seed| FloorScene { seed: scene.seed + seed, ..scene }.render()).collect();
        let views: Vec<YuvFrame<'_>> = frames.iter().map(|f| f.as_frame()).collect();
        let coloured = {
            labeller.label(&table, &views[0], &mut blobs);
            blobs.iter().map(|b| b.m00).sum::<u64>() as f64 / (640.0 * 360.0)
        };
        println!("\n{name}: {:.1} % of cells coloured, {} blobs in camera 0", 100.0 * coloured, blobs.len());
        for cameras in [1, 4] {
            let set = &views[..cameras];
            let blocking = time(repetitions, || {
                detector.detect(set).expect("GPU detection");
            });
            let pipelined = {
                let mut in_flight = detector.submit(set).expect("submit");
                let start = Instant::now();
                for _ in 0..repetitions {
                    let next = detector.submit(set).expect("submit");
                    detector.collect(in_flight).expect("collect");
                    in_flight = next;
                }
                detector.collect(in_flight).expect("collect");
                start.elapsed().as_secs_f64() * 1e3 / repetitions as f64
            };
            let cpu = time(repetitions, || {
                for frame in set {
                    labeller.label(&table, frame, &mut blobs);
                }
            });
            println!(
                "{cameras} camera(s): GPU blocking {blocking:.2} ms, GPU pipelined {pipelined:.2} ms, \
                 CPU {cpu:.2} ms per frame set ({:.2} / {:.2} / {:.2} ms per camera)",
                blocking / cameras as f64,
                pipelined / cameras as f64,
                cpu / cameras as f64,
            );
        }
    }
    Ok(())
}

/// `main`'s error type without a dependency on anyhow.
mod anyhow_free {
    /// Any error, printed by the runtime.
    pub type Result = std::result::Result<(), Box<dyn std::error::Error>>;
}
