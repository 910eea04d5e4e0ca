//! The embedding example (examples/embed.rs, compiled in here as it is)
//! against `nadir run`, on both backends.

use nadir::pipeline::detect::BackendChoice;
use nadir::pipeline::sink::{PoseFormat, PoseWriter, SinkOptions};

use crate::util::{copy_dir, example_dir, nadir, temp_dir};

#[path = "../examples/embed.rs"]
#[allow(dead_code)]
mod example;

/// The example's output on `backend`, as the bytes it writes.
fn embedded(dir: &std::path::Path, backend: BackendChoice, name: &str) -> String {
    let path = dir.join(name);
    let mut out = PoseWriter::open(Some(&path), PoseFormat::JsonLines, &SinkOptions::default())
        .expect("the pose file opens");
    example::track(&dir.join("rig.json"), backend, |lines| Ok(out.write_frame_set(lines)?))
        .unwrap_or_else(|e| panic!("embedding on {backend:?}: {e}"));
    drop(out);
    std::fs::read_to_string(path).unwrap()
}

#[test]
fn the_embedding_example_gives_nadir_runs_poses_on_the_cpu_and_the_gpu_backend() {
    let dir = temp_dir("embedding");
    copy_dir(&example_dir(), &dir);
    let rig = dir.join("rig.json");
    let run_out = dir.join("run.jsonl");
    nadir(&["run", rig.to_str().unwrap(), "--out", run_out.to_str().unwrap()]);
    let run = std::fs::read_to_string(&run_out).unwrap();
    assert_eq!(run.lines().count(), 60, "both robots in each of the 30 frame sets");
    let cpu = embedded(&dir, BackendChoice::Cpu, "cpu.jsonl");
    assert_eq!(cpu, run, "the CPU backend embedded differs from nadir run");
    // lavapipe here; three sets in flight (the example's setting).
    let gpu = embedded(&dir, BackendChoice::Gpu, "gpu.jsonl");
    assert_eq!(gpu, run, "the GPU backend embedded differs from nadir run");
}
