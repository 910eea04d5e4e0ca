//! Embedding nadir as one stage of a host's own software: the host owns
//! the frames (here decoded with nadir's own FFmpeg source for brevity;
//! any yuv420p planes will do) and the loop; nadir starts no thread.
//!
//!     cargo run --example embed -- tests/data/example/rig.json
//!
//! Prints one line per robot per frame set: frame, id, x, y, heading.

use std::path::PathBuf;

use nadir::pipeline::ingest::{SourceOptions, VideoSource};
use nadir::pipeline::{Pipeline, PipelineOptions};
use nadir::stitching::Rig;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let rig_path: PathBuf = std::env::args().nth(1).unwrap_or_else(|| "rig.json".into()).into();
    let rig = Rig::load(&rig_path)?;
    // Calibration is loaded from (or fitted once into) rig.calib.json.
    let mut pipeline = Pipeline::open(&rig_path, PipelineOptions::default())?;

    let mut sources = rig
        .cameras
        .iter()
        .map(|camera| VideoSource::open(&camera.name, &camera.video, &SourceOptions::default()))
        .collect::<Result<Vec<_>, _>>()?;
    if let Some(fps) = sources.first().and_then(|s| s.declared_fps()) {
        pipeline.set_frame_period(1.0 / fps);
    }
    loop {
        let mut any = false;
        for (camera, source) in sources.iter_mut().enumerate() {
            if let Some(frame) = source.next_frame()? {
                // The planes are borrowed for the call: nothing is copied.
                pipeline.push(camera, frame.t_s, &frame.as_yuv())?;
                any = true;
            }
        }
        while let Some(pose) = pipeline.pull() {
            print_pose(&pose);
        }
        if !any {
            break;
        }
    }
    for pose in pipeline.finish()? {
        print_pose(&pose);
    }
    Ok(())
}

fn print_pose(pose: &nadir::tracking::PoseLine) {
    println!(
        "frame {:>4} {:<8} x {:>7.3} m  y {:>7.3} m  heading {:>7.3} rad  seen by {:?}",
        pose.frame,
        pose.id.as_deref().unwrap_or("-"),
        pose.x_m,
        pose.y_m,
        pose.heading_rad.unwrap_or(f64::NAN),
        pose.cameras
    );
}
