//! `nadir run` on the example scene (tests/data/example), scored against its truth.

use std::path::Path;

use nadir::pipeline::sink::CSV_HEADER;
use nadir::score::{read_poses, read_truth, score};

use crate::util::{copy_dir, example_dir, nadir, nadir_command, temp_dir};

/// `nadir run RIG --out OUT --quiet EXTRA...`, whatever its exit status.
fn run_rig(rig: &Path, out: &Path, extra: &[&str]) -> std::process::Output {
    let mut args = vec!["run", rig.to_str().unwrap(), "--out", out.to_str().unwrap(), "--quiet"];
    args.extend_from_slice(extra);
    crate::util::nadir_unchecked(&args)
}

/// `run_rig` that must succeed; panics with its output otherwise.
fn run_rig_ok(rig: &Path, out: &Path, extra: &[&str]) -> std::process::Output {
    let output = run_rig(rig, out, extra);
    assert!(
        output.status.success(),
        "nadir run failed ({}):\n{}",
        output.status,
        String::from_utf8_lossy(&output.stderr)
    );
    output
}

/// A writable copy of the example scene in a fresh folder: (folder, rig).
fn example_copy(name: &str) -> (std::path::PathBuf, std::path::PathBuf) {
    let dir = temp_dir(name);
    copy_dir(&example_dir(), &dir);
    let rig = dir.join("rig.json");
    (dir, rig)
}

#[test]
fn run_on_the_example_finds_both_robots_within_a_centimetre() {
    let (dir, rig) = example_copy("example");
    let poses = dir.join("poses.jsonl");
    let output = run_rig_ok(&rig, &poses, &[]);
    let summary = String::from_utf8_lossy(&output.stderr);
    assert!(summary.contains("30 frame sets"), "{summary}");
    // The calibration was cached beside the rig on the way.
    assert!(dir.join("rig.calib.json").exists());

    let lines = read_poses(&poses).unwrap();
    let truth = read_truth(&dir.join("truth.csv")).unwrap();
    let result = score(&truth, &lines);
    assert_eq!(result.visible_robot_frames, 60);
    assert_eq!(result.hits, 60, "{result}");
    // Measured: every line within 0.33 cm, mean 0.11 cm (p95 0.22 cm);
    // the bounds leave about 3x, far below the 10 cm that makes a hit.
    assert!(result.mean_error_m < 0.003, "{result}");
    assert!(result.matched_max_error_m < 0.01, "{result}");
    assert_eq!((result.wrong_ids, result.id_switches), (0, 0), "{result}");
    // One line per robot per frame set, frames in order, t = k / 15.
    assert_eq!(lines.len(), 60);
    let text = std::fs::read_to_string(&poses).unwrap();
    let first: serde_json::Value = serde_json::from_str(text.lines().nth(2).unwrap()).unwrap();
    assert_eq!(first["frame"], 1);
    assert!((first["t"].as_f64().unwrap() - 1.0 / 15.0).abs() < 1e-6);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn csv_output_and_a_missing_video_named_in_the_error() {
    let (dir, rig) = example_copy("example-csv");
    let poses = dir.join("poses.csv");
    run_rig_ok(&rig, &poses, &[]);
    let text = std::fs::read_to_string(&poses).unwrap();
    assert!(
        text.starts_with("t,frame,track,id,code,x,y,heading,cameras,sigma,coasting\n"),
        "{text}"
    );
    assert_eq!(text.lines().count(), 61);

    // cam1's video vanishes: cam0 carries on, the summary names cam1 and its file.
    std::fs::remove_file(dir.join("cam1.mp4")).unwrap();
    let output = run_rig(&rig, &poses, &[]);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(3), "{stderr}");
    assert!(stderr.contains("cam1") && stderr.contains("cam1.mp4"), "{stderr}");
    let text = std::fs::read_to_string(&poses).unwrap();
    // amr-01 lives in cam0 and is still tracked in every frame set; amr-02
    // is seen only where it enters cam0's view.
    assert_eq!(text.lines().filter(|l| l.contains("amr-01")).count(), 30, "{text}");
    // The cameras column: cam0 alone.
    assert!(text.lines().skip(1).all(|l| l.split(',').nth(8) == Some("cam0")), "{text}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn gpu_and_cpu_backends_write_identical_poses() {
    let (dir, rig) = example_copy("example-backends");
    let mut outputs = Vec::new();
    for backend in ["cpu", "gpu"] {
        let poses = dir.join(format!("poses-{backend}.jsonl"));
        let output = run_rig_ok(&rig, &poses, &["--backend", backend]);
        let log = String::from_utf8_lossy(&output.stderr);
        assert!(log.contains(&format!("detection backend: {backend}")), "{log}");
        outputs.push(std::fs::read_to_string(&poses).unwrap());
    }
    assert_eq!(outputs[0].lines().count(), 60);
    assert_eq!(outputs[0], outputs[1]);
    // A stop after 7 sets writes exactly 7 on both (GPU sets are in flight).
    for backend in ["cpu", "gpu"] {
        let poses = dir.join(format!("poses-7-{backend}.jsonl"));
        run_rig(&rig, &poses, &["--backend", backend, "--max-frame-sets", "7"]);
        let text = std::fs::read_to_string(&poses).unwrap();
        assert_eq!(text, outputs[0].lines().take(14).map(|l| format!("{l}\n")).collect::<String>());
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn frames_of_another_size_than_the_calibration_end_that_camera_with_a_reason() {
    let (dir, rig) = example_copy("example-size");
    // cam1's camera_info now claims 640x480 while its video is 320x240, as
    // after a resolution change: its calibration must not be applied.
    let yaml = std::fs::read_to_string(dir.join("cam1.yaml")).unwrap();
    let yaml = yaml
        .replace("image_width: 320", "image_width: 640")
        .replace("image_height: 240", "image_height: 480");
    std::fs::write(dir.join("cam1.yaml"), yaml).unwrap();
    let poses = dir.join("poses.jsonl");
    let output = run_rig(&rig, &poses, &[]);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(3), "{stderr}");
    assert!(
        stderr.contains("cam1") && stderr.contains("320x240") && stderr.contains("640x480"),
        "{stderr}"
    );
    let text = std::fs::read_to_string(&poses).unwrap();
    assert!(!text.contains("\"cam1\""), "no pose from the mis-sized camera: {text}");
    assert_eq!(text.lines().filter(|l| l.contains("amr-01")).count(), 30);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn trace_records_every_stage_per_frame() {
    let (dir, rig) = example_copy("example-trace");
    let trace = dir.join("trace.json");
    let poses = dir.join("poses.jsonl");
    run_rig_ok(&rig, &poses, &["--trace", trace.to_str().unwrap()]);
    let events: Vec<serde_json::Value> =
        serde_json::from_str(&std::fs::read_to_string(&trace).unwrap()).unwrap();
    let count = |name: &str| events.iter().filter(|e| e["name"] == name && e["ph"] == "B").count();
    // 2 cameras x 30 frames decoded and detected (plus each stream's end),
    // 30 frame sets tracked and written.
    assert!(count("decode") >= 60, "{}", count("decode"));
    assert_eq!(count("detect"), 60);
    assert_eq!(count("track"), 30);
    assert_eq!(count("write"), 30);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_live_source_that_is_not_up_yet_is_connected_when_it_appears_and_ctrl_c_drains() {
    let (dir, rig) = example_copy("example-live");
    // cam1 becomes a live source (a URL) that does not exist yet.
    let late = dir.join("late.mp4");
    let rig_text = std::fs::read_to_string(dir.join("rig.json")).unwrap();
    let rig_text = rig_text.replace("\"cam1.mp4\"", &format!("\"file://{}\"", late.display()));
    std::fs::write(dir.join("rig.json"), rig_text).unwrap();
    let poses = dir.join("poses.jsonl");
    let child =
        nadir_command(&["run", rig.to_str().unwrap(), "--out", poses.to_str().unwrap(), "--quiet"])
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
    // Driven by what the run has written, not by the clock (bounded
    // generously against a hang): cam0 first, then cam1 once it is up.
    let wait_for = |robot_and_camera: &str| {
        let started = std::time::Instant::now();
        while !std::fs::read_to_string(&poses)
            .unwrap_or_default()
            .lines()
            .any(|l| l.contains(robot_and_camera))
        {
            assert!(started.elapsed().as_secs() < 120, "no {robot_and_camera} line in 120 s");
            std::thread::sleep(std::time::Duration::from_millis(50));
        }
    };
    wait_for("\"id\":\"amr-01\"");
    std::fs::copy(dir.join("cam1.mp4"), &late).unwrap();
    wait_for("\"cameras\":[\"cam1\"]");
    let status = std::process::Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(status.success());
    let output = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(130), "{stderr}");
    assert!(stderr.contains("connected to file://"), "{stderr}");
    assert!(stderr.contains("interrupted (SIGINT)"), "{stderr}");
    let text = std::fs::read_to_string(&poses).unwrap();
    // cam0 (a file) gave amr-01 from the start; cam1 joined once it was up.
    assert!(text.lines().any(|l| l.contains("amr-02") && l.contains("\"cam1\"")), "{text}");
    // Every line is whole: the stop drained and flushed.
    for line in text.lines() {
        serde_json::from_str::<serde_json::Value>(line).unwrap();
    }
    // Time never runs backwards across the frame sets written.
    let times: Vec<f64> = text
        .lines()
        .map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap()["t"].as_f64().unwrap())
        .collect();
    assert!(times.windows(2).all(|w| w[0] <= w[1]), "{times:?}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn cameras_without_camera_info_run_on_their_floor_homography() {
    let (dir, rig) = example_copy("example-homography");
    // rig.md: without camera_info a camera is distortion-free and its floor
    // mapping is the plain homography of its floor points.
    let mut rig_json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&rig).unwrap()).unwrap();
    for camera in rig_json["cameras"].as_array_mut().unwrap() {
        camera.as_object_mut().unwrap().remove("camera_info");
    }
    std::fs::write(&rig, serde_json::to_string_pretty(&rig_json).unwrap()).unwrap();
    let poses = dir.join("poses.jsonl");
    let output = run_rig(&rig, &poses, &[]);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(output.status.success(), "{stderr}");
    for camera in ["cam0", "cam1"] {
        assert!(stderr.contains(&format!("camera {camera:?} has no camera_info")), "{stderr}");
    }
    let lines = read_poses(&poses).unwrap();
    let truth = read_truth(&dir.join("truth.csv")).unwrap();
    let result = score(&truth, &lines);
    // Both robots in every frame set, one track each; placed where their
    // markers' rays meet the floor (h = 0.2 m, no parallax correction),
    // which costs centimetres here.
    assert_eq!(lines.len(), 60, "{result}");
    for id in ["amr-01", "amr-02"] {
        let tracks: std::collections::HashSet<u64> =
            lines.iter().filter(|l| l.id.as_deref() == Some(id)).map(|l| l.track).collect();
        assert_eq!(tracks.len(), 1, "{id}: {tracks:?}");
    }
    assert_eq!(result.id_switches, 0, "{result}");
    // Measured: 49 of 60 lines within the 10 cm of a hit (their mean 8.67
    // cm), all 60 lines' mean 9.23 cm, max 13.3 cm, 11 wrong ids (the
    // misses). The hits' mean is capped by the hit radius, so the bounds
    // are on the number of hits and on every matched line: poses 1 cm
    // further off than today fail them.
    assert_eq!(result.matched, 60, "{result}");
    assert!(result.hits >= 45, "{result}");
    assert!(result.matched_mean_error_m < 0.10, "{result}");
    assert!(result.matched_max_error_m < 0.15, "{result}");
    assert!(result.wrong_ids <= 15, "{result}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn bench_reports_every_job_and_both_ratios() {
    let (dir, _) = example_copy("example-bench");
    let output = nadir(&["bench", dir.to_str().unwrap(), "--rounds", "2"]);
    let stdout = String::from_utf8_lossy(&output.stdout);
    for label in [
        "decode only, plain decoder",
        "decode only, deblocking skipped",
        "end to end (nadir run)",
        "end to end with --deblock",
        "end to end / decode with the same settings",
        "end to end / the plain decoder",
    ] {
        assert!(stdout.contains(label), "{label}: {stdout}");
    }
    assert!(stdout.contains("2 cameras, 30 frame sets"), "{stdout}");
    std::fs::remove_dir_all(&dir).ok();
}

/// The example's rig with its robots renamed `amr,01` and `say "02"`.
fn rig_with_odd_ids(rig: &Path) {
    let text = std::fs::read_to_string(rig).unwrap();
    let text = text.replace("\"amr-01\"", r#""amr,01""#).replace("\"amr-02\"", r#""say \"02\"""#);
    std::fs::write(rig, text).unwrap();
}

#[test]
fn csv_round_trips_ids_with_commas_and_quotes_through_a_csv_reader() {
    let (dir, rig) = example_copy("example-csv-quoting");
    rig_with_odd_ids(&rig);
    let csv_path = dir.join("poses.csv");
    let json_path = dir.join("poses.jsonl");
    run_rig_ok(&rig, &csv_path, &[]);
    run_rig_ok(&rig, &json_path, &[]);
    let mut reader = csv::Reader::from_path(&csv_path).unwrap();
    assert_eq!(reader.headers().unwrap(), CSV_HEADER.as_slice());
    let records: Vec<csv::StringRecord> = reader.records().map(Result::unwrap).collect();
    let json = read_poses(&json_path).unwrap();
    assert_eq!(records.len(), 60);
    assert_eq!(records.len(), json.len());
    // Eleven fields each, the same values as the JSON lines.
    for (record, line) in records.iter().zip(&json) {
        assert_eq!(record.len(), 11, "{record:?}");
        assert_eq!(record[9].parse::<f64>().unwrap(), line.sigma_m);
        assert_eq!(record[10].parse::<bool>().unwrap(), line.coasting);
        assert_eq!(Some(&record[3]), line.id.as_deref(), "{record:?}");
        assert_eq!(record[1].parse::<u64>().unwrap(), line.frame);
        assert_eq!(record[5].parse::<f64>().unwrap(), line.x_m);
        assert_eq!(record[8], line.cameras.join(";"));
    }
    let ids: std::collections::BTreeSet<&str> = records.iter().map(|r| &r[3]).collect();
    assert_eq!(ids.into_iter().collect::<Vec<_>>(), ["amr,01", "say \"02\""]);
    let text = std::fs::read_to_string(&csv_path).unwrap();
    assert!(text.contains(r#","amr,01","#) && text.contains(r#","say ""02""","#), "{text}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn out_rotate_closes_files_between_frame_sets_and_append_continues_one() {
    let (dir, rig) = example_copy("example-rotate");
    let whole = dir.join("whole.csv");
    run_rig_ok(&rig, &whole, &[]);
    let whole_text = std::fs::read_to_string(&whole).unwrap();
    let header = format!("{}\n", CSV_HEADER.join(","));

    let out_dir = dir.join("out");
    std::fs::create_dir(&out_dir).unwrap();
    let poses = out_dir.join("poses.csv");
    let output = run_rig_ok(&rig, &poses, &["--out-rotate", "1KB"]);
    let log = String::from_utf8_lossy(&output.stderr);
    let mut names: Vec<String> = std::fs::read_dir(&out_dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    // poses.<UTC time>.csv in time order, then the current poses.csv.
    assert!(names.len() >= 3, "{names:?}");
    assert_eq!(names.last().unwrap(), "poses.csv");
    let mut joined = header.clone();
    let mut frames_before = std::collections::HashSet::new();
    for name in &names {
        assert!(name.starts_with("poses.") && name.ends_with(".csv"), "{name}");
        if name != "poses.csv" {
            assert!(log.contains(name.as_str()), "rotation to {name} not logged: {log}");
        }
        let text = std::fs::read_to_string(out_dir.join(name)).unwrap();
        let body = text.strip_prefix(header.as_str()).unwrap_or_else(|| panic!("{name}: {text}"));
        // Whole frame sets: no frame's lines in two files.
        let frames: std::collections::HashSet<&str> =
            body.lines().map(|l| l.split(',').nth(1).unwrap()).collect();
        assert!(!frames.is_empty(), "{name}: {text}");
        assert!(frames.iter().all(|f| !frames_before.contains(*f)), "{name}: {text}");
        frames_before.extend(frames.iter().map(|f| f.to_string()));
        if name != "poses.csv" {
            assert!(text.len() >= 1000, "{name} rotated at {} bytes", text.len());
        }
        joined.push_str(body);
    }
    assert_eq!(joined, whole_text);

    // --append continues poses.csv: no second header, 30 more frame sets.
    let before = std::fs::read_to_string(&poses).unwrap();
    run_rig_ok(&rig, &poses, &["--append"]);
    let after = std::fs::read_to_string(&poses).unwrap();
    assert_eq!(after, before + whole_text.strip_prefix(header.as_str()).unwrap());
    assert_eq!(after.matches("t,frame").count(), 1);

    // Mistakes are named: a limit that is no size, a file of another kind.
    let output = run_rig(&rig, &poses, &["--out-rotate", "10"]);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(!output.status.success() && stderr.contains("neither a size"), "{stderr}");
    let foreign = dir.join("foreign.csv");
    std::fs::write(&foreign, "a,b\n").unwrap();
    let output = run_rig(&rig, &foreign, &["--append"]);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(!output.status.success() && stderr.contains("foreign.csv"), "{stderr}");
    assert_eq!(std::fs::read_to_string(&foreign).unwrap(), "a,b\n");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn score_refuses_bad_truth_frames_and_non_finite_poses_by_file_and_line() {
    let (dir, rig) = example_copy("example-score-input");
    let poses = dir.join("poses.jsonl");
    run_rig_ok(&rig, &poses, &[]);
    let truth = dir.join("truth.csv");
    let score_of = |truth: &Path, poses: &Path| {
        crate::util::nadir_unchecked(&["score", truth.to_str().unwrap(), poses.to_str().unwrap()])
    };
    let output = score_of(&truth, &poses);
    assert!(output.status.success(), "{}", String::from_utf8_lossy(&output.stderr));

    let truth_text = std::fs::read_to_string(&truth).unwrap();
    // Line 62: one past the header and the 60 rows.
    for (bad_frame, says) in [("-1", r#"frame is "-1""#), ("1.5", r#"frame is "1.5""#)] {
        let bad = dir.join(format!("truth{bad_frame}.csv"));
        std::fs::write(&bad, format!("{truth_text}{bad_frame},0.1,amr-01,RGM,1.0,1.0,0.0,cam0\n"))
            .unwrap();
        let output = score_of(&bad, &poses);
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert!(!output.status.success(), "{stderr}");
        let named = format!("{}: line 62: {says}", bad.display());
        assert!(stderr.contains(&named), "{stderr}");
    }
    // A pose line with x NaN (as Python's json writes it), line 5.
    let poses_text = std::fs::read_to_string(&poses).unwrap();
    let mut lines: Vec<String> = poses_text.lines().map(str::to_string).collect();
    let x_at = lines[4].find("\"x\":").unwrap() + 4;
    let x_end = x_at + lines[4][x_at..].find(',').unwrap();
    lines[4].replace_range(x_at..x_end, "NaN");
    let bad = dir.join("nan.jsonl");
    std::fs::write(&bad, lines.join("\n")).unwrap();
    let output = score_of(&truth, &bad);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(!output.status.success(), "{stderr}");
    assert!(stderr.contains(&format!("{}: line 5: x is NaN", bad.display())), "{stderr}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_camera_s_time_offset_moves_its_frames_to_the_frame_sets_of_its_corrected_time() {
    let (dir, rig) = example_copy("example-time-offset");
    // cam1's clock said to run one frame period (1/15 s) behind: its frame
    // k is taken at (k + 1) / 15, so it joins frame set k + 1.
    let mut rig_json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&rig).unwrap()).unwrap();
    rig_json["cameras"][1]["time_offset_s"] = serde_json::json!(1.0 / 15.0);
    std::fs::write(&rig, serde_json::to_string_pretty(&rig_json).unwrap()).unwrap();
    let poses = dir.join("poses.jsonl");
    let output = run_rig_ok(&rig, &poses, &[]);
    let summary = String::from_utf8_lossy(&output.stderr);
    assert!(summary.contains("31 frame sets"), "{summary}");
    let lines = read_poses(&poses).unwrap();
    let cameras_at = |frame: u64| -> Vec<String> {
        let mut seen: Vec<String> =
            lines.iter().filter(|l| l.frame == frame).flat_map(|l| l.cameras.clone()).collect();
        seen.sort();
        seen.dedup();
        seen
    };
    assert!(!cameras_at(0).contains(&"cam1".to_string()), "{:?}", cameras_at(0));
    assert!(!cameras_at(30).contains(&"cam0".to_string()), "{:?}", cameras_at(30));
    let last = lines.iter().filter(|l| l.frame == 30).map(|l| l.t_s).next().unwrap();
    assert!((last - 30.0 / 15.0).abs() < 1e-6, "{last}");
    // A TOML rig's NaN offset is refused, naming the camera and the field.
    let toml_rig = dir.join("bad.toml");
    std::fs::write(
        &toml_rig,
        "[[cameras]]\nname = \"cam0\"\nvideo = \"cam0.mp4\"\ntime_offset_s = nan\n\
         floor_points = [{world = [0, 0], pixel = [0, 0]}, {world = [1, 0], pixel = [10, 0]},\n\
         {world = [1, 1], pixel = [10, 10]}, {world = [0, 1], pixel = [0, 10]}]\n",
    )
    .unwrap();
    let output = run_rig(&toml_rig, &poses, &[]);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(!output.status.success());
    assert!(stderr.contains("cam0") && stderr.contains("time_offset_s"), "{stderr}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn record_then_replay_gives_the_same_pose_file_and_bad_records_are_counted() {
    let (dir, rig) = example_copy("example-record");
    let (poses, record) = (dir.join("poses.jsonl"), dir.join("obs.bin"));
    let output = run_rig_ok(&rig, &poses, &["--record", record.to_str().unwrap()]);
    let summary = String::from_utf8_lossy(&output.stderr);
    assert!(summary.contains("recorded 60 observations"), "{summary}");
    let replay = |record: &Path, out: &Path| {
        nadir_command(&["replay", rig.to_str().unwrap(), record.to_str().unwrap()])
            .args(["--out", out.to_str().unwrap()])
            .output()
            .unwrap()
    };
    let again = dir.join("again.jsonl");
    let output = replay(&record, &again);
    assert!(output.status.success(), "{}", String::from_utf8_lossy(&output.stderr));
    assert_eq!(std::fs::read(&again).unwrap(), std::fs::read(&poses).unwrap());
    // Corrupt bytes in the middle of a message and a cut-off end: counted
    // and named, the rest replayed, never a panic.
    let mut bytes = std::fs::read(&record).unwrap();
    let middle = bytes.len() / 2;
    for b in &mut bytes[middle..middle + 3] {
        *b ^= 0xff;
    }
    bytes.truncate(bytes.len() - 7);
    let bad = dir.join("bad.bin");
    std::fs::write(&bad, &bytes).unwrap();
    let output = replay(&bad, &dir.join("bad.jsonl"));
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(output.status.success(), "{stderr}");
    assert!(stderr.contains("messages dropped"), "{stderr}");
    // Not a record at all: an error naming the file.
    let output = replay(&dir.join("cam0.mp4"), &dir.join("x.jsonl"));
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(!output.status.success() && stderr.contains("cam0.mp4"), "{stderr}");
    assert!(stderr.contains("not a nadir record"), "{stderr}");
    std::fs::remove_dir_all(&dir).ok();
}
