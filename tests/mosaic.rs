//! The stitched floor view end to end: `nadir mosaic` and `nadir run
//! --mosaic --snapshot` on the example scene, the MP4 decoded back.

use nadir::pipeline::ingest::{SourceOptions, VideoSource};

use crate::util::{copy_dir, example_dir, nadir, temp_dir};

/// Every frame of a video: (time, width, height).
fn frames_of(path: &std::path::Path) -> Vec<(f64, u32, u32)> {
    let mut source = VideoSource::open("mosaic", path.to_str().unwrap(), &SourceOptions::default())
        .expect("the mosaic video opens");
    std::iter::from_fn(|| source.next_frame().unwrap())
        .map(|f| (f.t_s, f.size().0, f.size().1))
        .collect()
}

#[test]
fn nadir_mosaic_writes_every_frame_set_at_its_rate_and_the_mp4_plays() {
    let dir = temp_dir("mosaic-view");
    copy_dir(&example_dir(), &dir);
    let rig = dir.join("rig.json");
    let video = dir.join("floor.mp4");
    // The example is 30 frames at 15 fps: 2 s, so 10 frames at 5 fps.
    let output =
        nadir(&["mosaic", rig.to_str().unwrap(), "--out", video.to_str().unwrap(), "--fps", "5"]);
    let log = String::from_utf8_lossy(&output.stderr);
    assert!(
        log.contains("mosaic view: 10 video frames") && log.contains("0 due frame sets skipped"),
        "{log}"
    );
    let frames = frames_of(&video);
    assert_eq!(frames.len(), 10, "{frames:?}");
    for (k, (t_s, width, height)) in frames.iter().enumerate() {
        assert!((t_s - k as f64 / 5.0).abs() < 1e-3, "frame {k} at {t_s} s");
        assert_eq!((width % 2, height % 2), (0, 0));
        assert!(*width > 100 && *height > 50, "{width}x{height}");
    }
}

#[test]
fn nadir_run_writes_poses_a_mosaic_and_snapshots_and_its_poses_do_not_change() {
    let dir = temp_dir("mosaic-run");
    copy_dir(&example_dir(), &dir);
    let rig = dir.join("rig.json");
    let (plain, with_view) = (dir.join("plain.jsonl"), dir.join("view.jsonl"));
    let (video, shots) = (dir.join("run.mp4"), dir.join("shots"));
    nadir(&["run", rig.to_str().unwrap(), "--out", plain.to_str().unwrap()]);
    let args = [
        "run",
        rig.to_str().unwrap(),
        "--out",
        with_view.to_str().unwrap(),
        "--mosaic",
        video.to_str().unwrap(),
        "--snapshot",
        shots.to_str().unwrap(),
        "--every",
        "1",
    ];
    let output = nadir(&args);
    let log = String::from_utf8_lossy(&output.stderr);
    assert!(log.contains("mosaic view:"), "{log}");
    assert_eq!(std::fs::read(&plain).unwrap(), std::fs::read(&with_view).unwrap());
    // At the default 10 fps: pictures at k / 10 s, the last one held to the
    // run's last due set (1.9 s); sets skipped in between are gaps.
    let frames = frames_of(&video);
    assert!(!frames.is_empty() && frames.len() <= 20, "{} frames", frames.len());
    for pair in frames.windows(2) {
        assert!(pair[1].0 > pair[0].0, "{frames:?}");
    }
    for (t_s, ..) in &frames {
        assert!((t_s * 10.0 - (t_s * 10.0).round()).abs() < 1e-2, "{t_s} off the 1/10 s grid");
    }
    assert!((frames.last().unwrap().0 - 1.9).abs() < 0.15, "{frames:?}");
    let mut pictures: Vec<_> =
        std::fs::read_dir(&shots).unwrap().map(|e| e.unwrap().file_name()).collect();
    pictures.sort();
    assert_eq!(pictures.len(), 2, "{pictures:?}");
    let png = std::fs::read(shots.join(&pictures[0])).unwrap();
    assert_eq!(&png[1..4], b"PNG");
}

#[test]
fn the_gpu_warp_gives_the_cpu_s_video_and_the_table_is_cached() {
    let dir = temp_dir("mosaic-gpu");
    copy_dir(&example_dir(), &dir);
    let rig = dir.join("rig.json");
    let cache = dir.join("cache");
    let run = |backend: &str| {
        let video = dir.join(format!("{backend}.mp4"));
        let args = ["mosaic", rig.to_str().unwrap(), "--out", video.to_str().unwrap()];
        let output = crate::util::nadir_command(&[&args[..], &["--warp", backend]].concat())
            .env("NADIR_CACHE_DIR", &cache)
            .output()
            .unwrap();
        let log = String::from_utf8_lossy(&output.stderr).to_string();
        assert!(output.status.success(), "{log}");
        (std::fs::read(&video).unwrap(), log)
    };
    let (on_cpu, log) = run("cpu");
    assert!(log.contains("(cpu, table built)"), "{log}");
    let (on_gpu, log) = run("gpu");
    assert!(log.contains("(gpu, table cached)"), "{log}");
    // Every frame set drawn, the same integers, one x264 thread: the same file.
    assert_eq!(on_gpu, on_cpu, "the GPU warp's video differs from the CPU's");
}

#[test]
fn a_bad_mosaic_option_is_an_error_naming_it() {
    let dir = temp_dir("mosaic-bad");
    copy_dir(&example_dir(), &dir);
    let rig = dir.join("rig.json");
    let output = crate::util::nadir_unchecked(&[
        "run",
        rig.to_str().unwrap(),
        "--snapshot",
        "x",
        "--mosaic-scale",
        "0",
    ]);
    assert!(!output.status.success());
    assert!(String::from_utf8_lossy(&output.stderr).contains("--mosaic-scale"));
    let output = crate::util::nadir_unchecked(&["mosaic", rig.to_str().unwrap()]);
    assert!(String::from_utf8_lossy(&output.stderr).contains("nothing to write"));
}
