//! Embedding nadir as one stage of a host's own software: the host owns
//! the frames (here decoded with nadir's own FFmpeg source for brevity;
//! any yuv420p planes will do) and the loop; nadir starts no thread of
//! its own that outlives a call.
//!
//!     cargo run --example embed -- tests/data/example/rig.json [cpu|gpu|auto]
//!
//! Writes the pose lines to stdout as JSON lines, byte for byte what
//! `nadir run RIG --out poses.jsonl` writes. With `gpu`, detection runs on
//! a wgpu device (lavapipe will do) with three frame sets in flight; a
//! host with its own device passes it as `PipelineOptions::gpu_device`
//! (`GpuContext::from_host`).

use std::path::{Path, PathBuf};

use nadir::pipeline::detect::BackendChoice;
use nadir::pipeline::ingest::{SourceOptions, VideoSource};
use nadir::pipeline::sink::{PoseFormat, PoseWriter};
use nadir::pipeline::{Pipeline, PipelineOptions};
use nadir::tracking::PoseLine;

type Error = Box<dyn std::error::Error>;

fn main() -> Result<(), Error> {
    let mut args = std::env::args().skip(1);
    let rig_path: PathBuf = args.next().unwrap_or_else(|| "rig.json".into()).into();
    let backend = match args.next().as_deref() {
        None | Some("cpu") => BackendChoice::Cpu,
        Some("gpu") => BackendChoice::Gpu,
        Some("auto") => BackendChoice::Auto,
        Some(other) => return Err(format!("backend {other:?}: cpu, gpu or auto").into()),
    };
    let stdout = Box::new(std::io::stdout());
    let mut out = PoseWriter::new(stdout, "stdout".into(), PoseFormat::JsonLines);
    track(&rig_path, backend, |lines| Ok(out.write_frame_set(lines)?))
}

/// Tracks the rig's videos through an embedded [`Pipeline`], handing each
/// batch of pose lines to `each` as it comes.
pub fn track(
    rig_path: &Path,
    backend: BackendChoice,
    mut each: impl FnMut(&[PoseLine]) -> Result<(), Error>,
) -> Result<(), Error> {
    // Calibration is loaded from (or fitted once into) rig.calib.json.
    let options = PipelineOptions { backend, sets_in_flight: 3, ..PipelineOptions::default() };
    let mut pipeline = Pipeline::open(rig_path, options)?;
    let mut sources = pipeline
        .sources()
        .iter()
        .map(|(name, video)| VideoSource::open(name, video, &SourceOptions::default()))
        .collect::<Result<Vec<_>, _>>()?;
    if let Some(fps) = sources.first().and_then(|s| s.declared_fps()) {
        pipeline.set_frame_period(1.0 / fps);
    }
    let mut lines = Vec::new();
    loop {
        let mut any = false;
        for (camera, source) in sources.iter_mut().enumerate() {
            if let Some(frame) = source.next_frame()? {
                // The planes are borrowed for the call: the CPU backend
                // detects them at once, the GPU backend copies them until
                // their frame set is complete.
                pipeline.push(camera, frame.t_s, &frame.as_yuv())?;
                any = true;
            }
        }
        lines.extend(std::iter::from_fn(|| pipeline.pull()));
        each(&std::mem::take(&mut lines))?;
        if !any {
            break;
        }
    }
    each(&pipeline.finish()?)
}
