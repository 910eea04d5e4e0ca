//! Every input answered: a source that never delivers, a stop by signal,
//! a flagged calibration, truncated, colourless and timestamp-less videos,
//! odd file names and sizes; each is named, counted or refused, never
//! silent.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Output, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use ffmpeg_next as ffmpeg;

use crate::util::{copy_dir, example_dir, nadir_command, temp_dir};

/// A writable copy of the example scene: (folder, rig).
fn example_copy(name: &str) -> (PathBuf, PathBuf) {
    let dir = temp_dir(name);
    copy_dir(&example_dir(), &dir);
    let rig = dir.join("rig.json");
    (dir, rig)
}

/// Points camera `camera`'s video in the rig at `video` (as written).
fn set_video(rig: &Path, camera: &str, video: &str) {
    let text = std::fs::read_to_string(rig).unwrap();
    let from = format!("\"{camera}.mp4\"");
    assert!(text.contains(&from), "{from} not in the rig");
    std::fs::write(rig, text.replace(&from, &format!("{video:?}"))).unwrap();
}

/// `nadir run RIG --out OUT --quiet EXTRA...` in `dir`, to its end.
fn run_in(dir: &Path, rig: &str, out: &str, extra: &[&str]) -> Output {
    let mut args = vec!["run", rig, "--out", out, "--quiet"];
    args.extend_from_slice(extra);
    nadir_command(&args).current_dir(dir).output().expect("nadir runs")
}

fn stderr_of(output: &Output) -> String {
    String::from_utf8_lossy(&output.stderr).into_owned()
}

/// The pose lines of a JSON-lines file, each parsed (so each is whole).
fn pose_lines(path: &Path) -> Vec<serde_json::Value> {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    text.lines()
        .map(|line| serde_json::from_str(line).unwrap_or_else(|e| panic!("{line:?}: {e}")))
        .collect()
}

/// Waits (bounded, generously: the machine may be loaded) until `path`
/// holds a pose line of robot `id`.
fn wait_for_pose_of(path: &Path, id: &str, child: &mut Child) {
    let started = Instant::now();
    loop {
        let text = std::fs::read_to_string(path).unwrap_or_default();
        if text.lines().any(|l| l.contains(&format!("\"id\":\"{id}\""))) {
            return;
        }
        if let Some(status) = child.try_wait().unwrap() {
            panic!("nadir ended ({status}) before writing a pose of {id}");
        }
        assert!(started.elapsed() < Duration::from_secs(120), "no pose of {id} in 120 s");
        std::thread::sleep(Duration::from_millis(50));
    }
}

fn signal(child: &Child, name: &str) {
    let status = std::process::Command::new("kill")
        .args([&format!("-{name}"), &child.id().to_string()])
        .status()
        .unwrap();
    assert!(status.success());
}

/// Waits for a child that was told to stop (or must end by itself);
/// panics if it hangs on.
fn wait_bounded(mut child: Child) -> (std::process::ExitStatus, String) {
    let started = Instant::now();
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            let mut stderr = String::new();
            std::io::Read::read_to_string(child.stderr.as_mut().unwrap(), &mut stderr).unwrap();
            return (status, stderr);
        }
        if started.elapsed() > Duration::from_secs(30) {
            child.kill().unwrap();
            panic!("nadir did not end within 30 s of its stop signal");
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

fn mkfifo(path: &Path) {
    let status = std::process::Command::new("mkfifo").arg(path).status().unwrap();
    assert!(status.success());
}

#[test]
fn a_fifo_without_a_writer_holds_up_nobody_and_a_signal_ends_the_run_with_its_status() {
    for (name, code) in [("INT", 130), ("TERM", 143)] {
        let (dir, rig) = example_copy(&format!("fifo-{name}"));
        mkfifo(&dir.join("cam0.fifo"));
        set_video(&rig, "cam0", "cam0.fifo");
        let out = dir.join("p.jsonl");
        let mut child = nadir_command(&[
            "run",
            rig.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--quiet",
        ])
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
        // cam1 is read while cam0's open blocks (no writer ever comes).
        wait_for_pose_of(&out, "amr-02", &mut child);
        signal(&child, name);
        let (status, stderr) = wait_bounded(child);
        assert_eq!(status.code(), Some(code), "SIG{name}: {stderr}");
        assert!(stderr.contains(&format!("interrupted (SIG{name})")), "{stderr}");
        let lines = pose_lines(&out);
        let cam1 = lines.iter().filter(|l| l["id"] == "amr-02").count();
        // cam1's 30 frames are all tracked before the stop (it is a file).
        assert!(cam1 >= 1, "{lines:?}");
        assert!(!stderr.contains("at end of stream\n  cam0"), "{stderr}");
    }
}

#[test]
fn a_flagged_calibration_is_refused_unless_accepted_and_then_warned_about() {
    let (dir, _) = example_copy("flagged");
    let yaml = dir.join("cam0.yaml");
    let text = std::fs::read_to_string(&yaml).unwrap();
    // The focal length 24 % off: `nadir calibrate` flags the fit.
    std::fs::write(&yaml, text.replace("[210, 0, 162.6", "[260, 0, 162.6")).unwrap();
    let refused = run_in(&dir, "rig.json", "p.jsonl", &[]);
    let stderr = stderr_of(&refused);
    assert_eq!(refused.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("camera \"cam0\": calibration SUSPICIOUS")
            && stderr.contains("--accept-flagged"),
        "{stderr}"
    );
    assert!(!stderr.contains("cam1"), "only cam0 is flagged: {stderr}");
    assert!(pose_lines(&dir.join("p.jsonl")).is_empty());

    let accepted = run_in(&dir, "rig.json", "p.jsonl", &["--accept-flagged"]);
    let stderr = stderr_of(&accepted);
    assert!(accepted.status.success(), "{stderr}");
    assert!(stderr.contains("camera \"cam0\": calibration SUSPICIOUS"), "{stderr}");
    assert!(stderr.contains("running with it as asked"), "{stderr}");
    assert!(!pose_lines(&dir.join("p.jsonl")).is_empty());
}

#[test]
fn a_truncated_file_is_named_with_its_frame_count_and_the_run_says_so_in_its_status() {
    let (dir, _) = example_copy("truncated");
    let video = dir.join("cam0.mp4");
    let bytes = std::fs::read(&video).unwrap();
    std::fs::write(&video, &bytes[..bytes.len() * 3 / 10]).unwrap();
    let output = run_in(&dir, "rig.json", "p.jsonl", &[]);
    let stderr = stderr_of(&output);
    assert_eq!(output.status.code(), Some(3), "{stderr}");
    let named = stderr
        .lines()
        .find(|l| l.contains("truncated or corrupt after"))
        .unwrap_or_else(|| panic!("{stderr}"));
    assert!(named.contains("cam0") && named.contains("the container declares 30"), "{named}");
    // cam1 is whole: every one of its frames is tracked.
    let lines = pose_lines(&dir.join("p.jsonl"));
    assert_eq!(lines.iter().filter(|l| l["id"] == "amr-02").count(), 30);
}

/// Writes `frames` frames of `width` x `height` in `format` as raw video
/// in NUT, each filled by `fill(frame index, frame)`.
fn write_raw_nut(
    path: &Path,
    format: ffmpeg::format::Pixel,
    (width, height): (u32, u32),
    frames: i64,
    mut fill: impl FnMut(i64, &mut ffmpeg::frame::Video),
) {
    use ffmpeg::{codec, encoder, Packet, Rational};
    ffmpeg::init().unwrap();
    let mut output = ffmpeg::format::output(&path).unwrap();
    let codec = encoder::find(codec::Id::RAWVIDEO).unwrap();
    let mut context = codec::context::Context::new_with_codec(codec).encoder().video().unwrap();
    context.set_width(width);
    context.set_height(height);
    context.set_format(format);
    context.set_time_base(Rational(1, 15));
    let mut encoder = context.open().unwrap();
    let index = {
        let mut stream = output.add_stream(codec).unwrap();
        stream.set_parameters(&encoder);
        stream.set_time_base(Rational(1, 15));
        stream.index()
    };
    output.write_header().unwrap();
    let time_base = output.stream(index).unwrap().time_base();
    let mut packet = Packet::empty();
    let mut drain = |encoder: &mut encoder::Video, output: &mut ffmpeg::format::context::Output| {
        while encoder.receive_packet(&mut packet).is_ok() {
            packet.set_stream(index);
            packet.rescale_ts(Rational(1, 15), time_base);
            packet.write_interleaved(output).unwrap();
        }
    };
    for k in 0..frames {
        let mut frame = ffmpeg::frame::Video::new(format, width, height);
        fill(k, &mut frame);
        frame.set_pts(Some(k));
        encoder.send_frame(&frame).unwrap();
        drain(&mut encoder, &mut output);
    }
    encoder.send_eof().unwrap();
    drain(&mut encoder, &mut output);
    output.write_trailer().unwrap();
}

#[test]
fn a_grey_video_is_named_colourless_instead_of_giving_no_detections_silently() {
    let (dir, _) = example_copy("grey");
    write_raw_nut(&dir.join("grey.nut"), ffmpeg::format::Pixel::GRAY8, (320, 240), 5, |_, f| {
        f.data_mut(0).fill(128);
    });
    set_video(&dir.join("rig.json"), "cam0", "grey.nut");
    let output = run_in(&dir, "rig.json", "p.jsonl", &[]);
    let stderr = stderr_of(&output);
    assert_eq!(output.status.code(), Some(3), "{stderr}");
    let named = stderr.lines().find(|l| l.contains("no colour in this stream")).unwrap_or("");
    assert!(
        named.contains("cam0")
            && named.contains("gray")
            && named.contains("colour markers cannot be read"),
        "{stderr}"
    );
}

#[test]
fn a_tiny_video_is_reported_at_its_real_size() {
    let (dir, _) = example_copy("tiny");
    write_raw_nut(&dir.join("tiny.nut"), ffmpeg::format::Pixel::YUV420P, (1, 1), 3, |_, f| {
        for plane in 0..3 {
            f.data_mut(plane).fill(128);
        }
    });
    set_video(&dir.join("rig.json"), "cam0", "tiny.nut");
    let output = run_in(&dir, "rig.json", "p.jsonl", &[]);
    let stderr = stderr_of(&output);
    assert_eq!(output.status.code(), Some(3), "{stderr}");
    assert!(stderr.contains("frame 0 is 1x1, its camera_info says 320x240"), "{stderr}");
    // Paced, the cameras start their clock together once each has its
    // first frame: one that fails on it must not hold the other up.
    let child = nadir_command(&["run", "rig.json", "--out", "p.jsonl", "--quiet", "--realtime"])
        .current_dir(&dir)
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let (status, stderr) = wait_bounded(child);
    assert_eq!(status.code(), Some(3), "{stderr}");
    let lines = pose_lines(&dir.join("p.jsonl"));
    assert_eq!(lines.iter().filter(|l| l["id"] == "amr-02").count(), 30, "{stderr}");
}

#[test]
fn a_raw_h264_stream_is_stamped_from_its_frame_rate_with_a_warning() {
    let (dir, _) = example_copy("annexb");
    // cam0.mp4's packets as an H.264 elementary stream: no container, no
    // timestamps (FFmpeg's h264 muxer converts to Annex B itself).
    {
        ffmpeg::init().unwrap();
        let mut input = ffmpeg::format::input(&dir.join("cam0.mp4")).unwrap();
        let mut output = ffmpeg::format::output(&dir.join("cam0.h264")).unwrap();
        let in_stream = input.streams().best(ffmpeg::media::Type::Video).unwrap();
        let (in_index, in_time_base) = (in_stream.index(), in_stream.time_base());
        let mut out_stream =
            output.add_stream(ffmpeg::encoder::find(ffmpeg::codec::Id::None)).unwrap();
        out_stream.set_parameters(in_stream.parameters());
        unsafe { (*out_stream.parameters().as_mut_ptr()).codec_tag = 0 };
        output.write_header().unwrap();
        let out_time_base = output.stream(0).unwrap().time_base();
        for (stream, mut packet) in input.packets() {
            if stream.index() == in_index {
                packet.set_stream(0);
                packet.rescale_ts(in_time_base, out_time_base);
                packet.write_interleaved(&mut output).unwrap();
            }
        }
        output.write_trailer().unwrap();
    }
    set_video(&dir.join("rig.json"), "cam0", "cam0.h264");
    let output = run_in(&dir, "rig.json", "p.jsonl", &[]);
    let stderr = stderr_of(&output);
    assert!(output.status.success(), "{stderr}");
    let warning = stderr.lines().find(|l| l.contains("has no timestamps")).unwrap_or("");
    assert!(warning.contains("cam0") && warning.contains("stamped from"), "{stderr}");
    let fps: f64 = warning
        .split("its frame rate, ")
        .nth(1)
        .and_then(|rest| rest.split(' ').next())
        .and_then(|n| n.parse().ok())
        .or_else(|| warning.contains("30 fps").then_some(30.0))
        .unwrap_or_else(|| panic!("no rate in {warning:?}"));
    // amr-01 (cam0 alone sees it) is stamped frame / fps, not 1e-6 x frame.
    let lines = pose_lines(&dir.join("p.jsonl"));
    let amr01: Vec<_> = lines.iter().filter(|l| l["id"] == "amr-01").collect();
    assert!(amr01.len() >= 20, "{}", amr01.len());
    let last = amr01.last().unwrap();
    let t = last["t"].as_f64().unwrap();
    assert!(t > 1.0, "the last of ~30 frames at {fps} fps is at {t} s");
}

#[test]
fn an_existing_file_whose_name_has_a_colon_is_a_file_not_a_protocol() {
    let (dir, _) = example_copy("colon");
    std::fs::rename(dir.join("cam0.mp4"), dir.join("cam0:a.mp4")).unwrap();
    set_video(&dir.join("rig.json"), "cam0", "cam0:a.mp4");
    let output = run_in(&dir, "rig.json", "p.jsonl", &[]);
    assert!(output.status.success(), "{}", stderr_of(&output));
    let lines = pose_lines(&dir.join("p.jsonl"));
    assert_eq!(lines.iter().filter(|l| l["id"] == "amr-01").count(), 30);
}

#[test]
fn errors_say_each_cause_once() {
    let (dir, _) = example_copy("twice");
    // A camera_info error: the reason appears once, not once per layer.
    std::fs::write(dir.join("cam0.yaml"), "image_width: 320\n").unwrap();
    let output = run_in(&dir, "rig.json", "p.jsonl", &[]);
    let stderr = stderr_of(&output);
    assert_eq!(output.status.code(), Some(1), "{stderr}");
    let reason = "missing field";
    assert_eq!(stderr.matches(reason).count(), 1, "{stderr}");
    assert!(stderr.contains("cam0.yaml"), "{stderr}");
    // An OS error: said once too.
    let (dir, _) = example_copy("twice-os");
    let output = run_in(&dir, "rig.json", "no/such/folder/p.jsonl", &[]);
    let stderr = stderr_of(&output);
    assert_eq!(output.status.code(), Some(1), "{stderr}");
    assert_eq!(stderr.matches("No such file or directory").count(), 1, "{stderr}");
}

#[test]
fn a_camera_url_password_never_reaches_the_log() {
    let (dir, rig) = example_copy("password");
    // Nothing listens on port 9: the camera is retried until the stop.
    set_video(&rig, "cam0", "rtsp://operator:hunter2@127.0.0.1:9/stream");
    let mut child = nadir_command(&["run", rig.to_str().unwrap(), "--out", "p.jsonl", "--quiet"])
        .current_dir(&dir)
        .env("RUST_LOG", "debug")
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let (lines_tx, lines_rx) = mpsc::channel();
    let stderr = child.stderr.take().unwrap();
    let reader = std::thread::spawn(move || {
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            let _ = lines_tx.send(line);
        }
    });
    let mut seen = Vec::new();
    // The first failed connection is logged: then stop.
    while !seen.iter().any(|l: &String| l.contains("retrying")) {
        match lines_rx.recv_timeout(Duration::from_secs(120)) {
            Ok(line) => seen.push(line),
            Err(e) => panic!("no retry logged ({e}): {seen:#?}"),
        }
    }
    signal(&child, "INT");
    let status = child.wait().unwrap();
    reader.join().unwrap();
    seen.extend(lines_rx.try_iter());
    let log = seen.join("\n");
    assert_eq!(status.code(), Some(130), "{log}");
    assert!(!log.contains("hunter2"), "{log}");
    assert!(log.contains("rtsp://operator:***@127.0.0.1:9/stream"), "{log}");
}

#[test]
fn files_in_a_loop_run_on_with_rising_times_and_a_status_line_per_interval() {
    let (dir, _) = example_copy("loop");
    // 75 frame sets from 30-frame files: two and a half passes.
    let output = run_in(
        &dir,
        "rig.json",
        "p.jsonl",
        &["--loop", "--max-frame-sets", "75", "--status-interval", "0.000001"],
    );
    let stderr = stderr_of(&output);
    assert!(output.status.success(), "{stderr}");
    let lines = pose_lines(&dir.join("p.jsonl"));
    let frames: Vec<u64> = lines.iter().map(|l| l["frame"].as_u64().unwrap()).collect();
    assert_eq!(frames.iter().max(), Some(&74), "{stderr}");
    let times: Vec<f64> =
        lines.iter().filter(|l| l["id"] == "amr-02").map(|l| l["t"].as_f64().unwrap()).collect();
    assert_eq!(times.len(), 75, "amr-02 in every set: {stderr}");
    // At 15 fps the passes join one frame apart: t = frame / 15 throughout.
    for (k, t) in times.iter().enumerate() {
        assert!((t - k as f64 / 15.0).abs() < 1e-6, "set {k}: t = {t}");
    }
    let status: Vec<&str> =
        stderr.lines().filter(|l| l.starts_with("nadir run: status at")).collect();
    assert!(status.len() >= 2, "{stderr}");
    assert!(
        status
            .iter()
            .all(|l| l.contains("frame sets/s") && l.contains("p99") && l.contains("resident")),
        "{status:?}"
    );
    assert!(stderr.contains("stopped at --max-frame-sets"), "{stderr}");
}
