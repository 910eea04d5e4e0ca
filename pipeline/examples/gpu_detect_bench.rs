//! Times the GPU and CPU detection backends on rendered 720p floor frames
//! (`FloorScene`: noisy grey floor, 12 strips of 3 tags, a yellow lane)
//! and prints medians and minima, in ms per frame set:
//!
//! ```text
//! cargo run --release -p nadir-pipeline --example gpu_detect_bench [repetitions] [--staged-uploads]
//! ```
//!
//! - GPU blocking: `detect` (upload, four kernels, read-back, one wait);
//! - GPU pipelined: two frame sets in flight, submit k + 1 then collect k;
//! - CPU: one `CpuLabeller` running the cameras one after another, one
//!   thread;
//! - CPU time: what the GPU backend costs the process's CPUs (lavapipe's
//!   threads included) per frame set, Linux only; on a shared machine it
//!   is steadier than wall time.

use std::time::{Duration, Instant};

use nadir_pipeline::detect::gpu::fixtures::FloorScene;
use nadir_pipeline::detect::gpu::GpuDetector;
use nadir_pipeline::detect::{Blob, ColourTable, CpuLabeller};
use nadir_pipeline::frame::{OwnedYuvFrame, YuvFrame};
use nadir_pipeline::gpu::{GpuContext, GpuOptions};

/// Median and minimum of `repetitions` timed runs, after one warm-up.
fn time<F: FnMut()>(repetitions: usize, mut run: F) -> (f64, f64) {
    run();
    let mut samples: Vec<Duration> = (0..repetitions)
        .map(|_| {
            let start = Instant::now();
            run();
            start.elapsed()
        })
        .collect();
    samples.sort_unstable();
    let ms = |d: Duration| d.as_secs_f64() * 1e3;
    (ms(samples[samples.len() / 2]), ms(samples[0]))
}

/// CPU time of every thread of this process, nanoseconds.
fn process_cpu_ns() -> Option<u64> {
    let mut total = 0;
    for task in std::fs::read_dir("/proc/self/task").ok()? {
        let stat = std::fs::read_to_string(task.ok()?.path().join("schedstat")).ok()?;
        total += stat.split_whitespace().next()?.parse::<u64>().ok()?;
    }
    Some(total)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let repetitions: usize = args.iter().find_map(|a| a.parse().ok()).unwrap_or(100).max(1);
    let mapped_uploads = !args.iter().any(|a| a == "--staged-uploads");
    let table = ColourTable::default();
    let context = GpuContext::with_options(GpuOptions { mapped_uploads, ..GpuOptions::default() })?;
    println!(
        "adapter: {} ({:?}), {repetitions} repetitions, {} uploads",
        context.adapter_name(),
        context.adapter_kind(),
        if context.features().contains(wgpu::Features::MAPPABLE_PRIMARY_BUFFERS) {
            "mapped"
        } else {
            "staged"
        },
    );
    let mut detector = GpuDetector::new(context, &table)?;
    let mut labeller = CpuLabeller::new();
    let mut blobs: Vec<Blob> = Vec::new();

    for (name, scene) in [
        ("14-cell tags, 2-cell lane", FloorScene::hd(0)),
        (
            "20-cell tags, 6-cell lane",
            FloorScene { tag_cells: 20, lane_cells: 6, ..FloorScene::hd(0) },
        ),
    ] {
        let frames: Vec<OwnedYuvFrame> =
            (0..4).map(|seed| FloorScene { seed: scene.seed + seed, ..scene }.render()).collect();
        let views: Vec<YuvFrame<'_>> = frames.iter().map(|f| f.as_frame()).collect();
        labeller.label(&table, &views[0], &mut blobs);
        let coloured = blobs.iter().map(|b| b.m00).sum::<u64>() as f64 / (640.0 * 360.0);
        println!(
            "\n{name}: {:.1} % of cells coloured, {} blobs in camera 0",
            100.0 * coloured,
            blobs.len()
        );
        for cameras in [1, 4] {
            let set = &views[..cameras];
            let blocking = time(repetitions, || {
                detector.detect(set).expect("GPU detection");
            });
            let cpu_time = {
                let before = process_cpu_ns();
                for _ in 0..repetitions {
                    detector.detect(set).expect("GPU detection");
                }
                before.zip(process_cpu_ns()).map(|(b, a)| (a - b) as f64 / 1e6 / repetitions as f64)
            };
            let pipelined = {
                let mut in_flight = detector.submit(set)?;
                let start = Instant::now();
                for _ in 0..repetitions {
                    let next = detector.submit(set)?;
                    detector.collect(in_flight)?;
                    in_flight = next;
                }
                detector.collect(in_flight)?;
                start.elapsed().as_secs_f64() * 1e3 / repetitions as f64
            };
            let cpu = time(repetitions, || {
                for frame in set {
                    labeller.label(&table, frame, &mut blobs);
                }
            });
            println!(
                "{cameras} camera(s): GPU blocking {:.2} (min {:.2}), GPU pipelined {pipelined:.2}, \
                 GPU CPU time {}, CPU backend {:.2} (min {:.2}) ms per frame set",
                blocking.0,
                blocking.1,
                cpu_time.map_or("n/a".to_string(), |ms| format!("{ms:.2}")),
                cpu.0,
                cpu.1,
            );
        }
    }
    Ok(())
}
