//! What the web view knows of a run: per camera frames, drops, times and
//! liveness, the run's rates and latency; as the page's status (JSON) and
//! as Prometheus text.

use std::collections::VecDeque;
use std::fmt::Write as _;
use std::time::{Duration, Instant};

use serde::Serialize;

use crate::runner::{CameraEnd, Progress};

/// A camera is down once no frame of it has been tracked for this long (or
/// its stream ended or failed).
pub const DOWN_AFTER: Duration = Duration::from_secs(1);

/// Rates are taken over this much wall time.
const RATE_WINDOW: Duration = Duration::from_secs(1);

/// Upper bounds of the latency histogram's buckets, seconds.
pub const LATENCY_BUCKETS_S: [f64; 12] =
    [0.005, 0.01, 0.02, 0.03, 0.05, 0.075, 0.1, 0.2, 0.5, 1.0, 2.0, 5.0];

/// One camera on the page.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CameraState {
    /// The camera's name.
    pub name: String,
    /// Frames were tracked within the last second and its stream goes on.
    pub up: bool,
    /// Frames per second over the last second.
    pub fps: f64,
    /// Frames so far.
    pub frames: u64,
    /// Frames dropped because tracking fell behind.
    pub dropped: u64,
    /// Frame sets that went on without it.
    pub missed_sets: u64,
    /// Why its stream ended, if it did.
    pub ended: Option<String>,
}

/// The page's status, a few times a second.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct WebStatus {
    /// Seconds since the run started.
    pub uptime_s: f64,
    /// Stream time of the newest frame set.
    pub t: Option<f64>,
    /// Frame sets tracked so far.
    pub frame_sets: u64,
    /// Frame sets per second over the last second.
    pub sets_per_s: f64,
    /// Decode-to-pose latency over the last second, ms.
    pub latency_p50_ms: Option<f64>,
    /// See `latency_p50_ms`.
    pub latency_p99_ms: Option<f64>,
    /// Tracks in the newest frame set.
    pub tracks: usize,
    /// Per camera, rig order.
    pub cameras: Vec<CameraState>,
    /// Page streams now open.
    pub clients: u64,
    /// Messages dropped for page streams too slow to take them.
    pub dropped_messages: u64,
    /// The run has ended (the page stays until the server goes).
    pub finished: bool,
}

#[derive(Debug, Clone, Default)]
struct Camera {
    frames: u64,
    dropped: u64,
    missed_sets: u64,
    decode_s: f64,
    detect_s: f64,
    ended: Option<String>,
    last_frame: Option<Instant>,
}

/// The run as the progress callback reports it.
#[derive(Debug)]
pub struct Board {
    started: Instant,
    names: Vec<String>,
    cameras: Vec<Camera>,
    t: Option<f64>,
    frame_sets: u64,
    /// (when, frame sets, frames per camera), over the last [`RATE_WINDOW`].
    samples: VecDeque<(Instant, u64, Vec<u64>)>,
    /// (when, latency) over the last [`RATE_WINDOW`].
    recent_latency: VecDeque<(Instant, f64)>,
    /// Cumulative counts per [`LATENCY_BUCKETS_S`] bucket, then +Inf.
    latency_buckets: [u64; LATENCY_BUCKETS_S.len() + 1],
    latency_sum_s: f64,
    pub(super) tracks: usize,
    pub(super) pose_lines: u64,
    pub(super) finished: bool,
}

impl Board {
    /// A board for these cameras (rig order).
    pub fn new(names: &[String]) -> Self {
        Self {
            started: Instant::now(),
            names: names.to_vec(),
            cameras: vec![Camera::default(); names.len()],
            t: None,
            frame_sets: 0,
            samples: VecDeque::new(),
            recent_latency: VecDeque::new(),
            latency_buckets: [0; LATENCY_BUCKETS_S.len() + 1],
            latency_sum_s: 0.0,
            tracks: 0,
            pose_lines: 0,
            finished: false,
        }
    }

    /// Takes the run's progress after a frame set.
    pub fn progress(&mut self, progress: &Progress<'_>) {
        let now = Instant::now();
        for (camera, stats) in self.cameras.iter_mut().zip(progress.cameras) {
            if stats.frames > camera.frames {
                camera.last_frame = Some(now);
            }
            camera.frames = stats.frames;
            camera.dropped = stats.dropped;
            camera.missed_sets = stats.missed_sets;
            camera.decode_s = stats.decode_s;
            camera.detect_s = stats.detect_s;
            camera.ended = match &stats.end {
                CameraEnd::Stopped => None,
                CameraEnd::EndOfStream => Some("end of stream".into()),
                CameraEnd::Failed(why) => Some(why.clone()),
            };
        }
        self.t = Some(progress.t_s);
        self.frame_sets = progress.frame_sets;
        if let Some(latency_s) = progress.latency_s.filter(|s| s.is_finite()) {
            let latency_s = latency_s.max(0.0);
            self.recent_latency.push_back((now, latency_s));
            let bucket = LATENCY_BUCKETS_S
                .iter()
                .position(|&bound| latency_s <= bound)
                .unwrap_or(LATENCY_BUCKETS_S.len());
            self.latency_buckets[bucket] += 1;
            self.latency_sum_s += latency_s;
        }
        self.sample(now);
    }

    fn sample(&mut self, now: Instant) {
        let frames = self.cameras.iter().map(|c| c.frames).collect();
        self.samples.push_back((now, self.frame_sets, frames));
        // One sample older than the window stays, as the window's start.
        while self.samples.len() > 2 && now - self.samples[1].0 >= RATE_WINDOW {
            self.samples.pop_front();
        }
        while self.recent_latency.front().is_some_and(|(at, _)| now - *at > RATE_WINDOW) {
            self.recent_latency.pop_front();
        }
    }

    /// The cameras that are not up, by name.
    pub fn cameras_down(&self, now: Instant) -> Vec<String> {
        (0..self.names.len())
            .filter(|&c| !self.is_up(c, now))
            .map(|c| self.names[c].clone())
            .collect()
    }

    fn is_up(&self, camera: usize, now: Instant) -> bool {
        let camera = &self.cameras[camera];
        camera.ended.is_none() && camera.last_frame.is_some_and(|at| now - at < DOWN_AFTER)
    }

    /// The status now.
    pub fn status(&mut self, now: Instant, clients: u64, dropped_messages: u64) -> WebStatus {
        self.sample(now);
        let (start_at, start_sets, start_frames) = self.samples.front().cloned().expect("sampled");
        let span_s = (now - start_at).as_secs_f64();
        let rate = |count: u64| if span_s > 0.05 { count as f64 / span_s } else { 0.0 };
        let cameras = (0..self.names.len())
            .map(|c| {
                let camera = &self.cameras[c];
                CameraState {
                    name: self.names[c].clone(),
                    up: self.is_up(c, now),
                    fps: round_to(rate(camera.frames - start_frames[c]), 1),
                    frames: camera.frames,
                    dropped: camera.dropped,
                    missed_sets: camera.missed_sets,
                    ended: camera.ended.clone(),
                }
            })
            .collect();
        let mut latencies: Vec<f64> = self.recent_latency.iter().map(|(_, s)| *s).collect();
        latencies.sort_by(f64::total_cmp);
        let ms = |p: f64| {
            if latencies.is_empty() {
                return None;
            }
            let rank = ((p / 100.0) * latencies.len() as f64).ceil() as usize;
            Some(round_to(1e3 * latencies[rank.clamp(1, latencies.len()) - 1], 1))
        };
        WebStatus {
            uptime_s: round_to((now - self.started).as_secs_f64(), 2),
            t: self.t,
            frame_sets: self.frame_sets,
            sets_per_s: round_to(rate(self.frame_sets - start_sets), 1),
            latency_p50_ms: ms(50.0),
            latency_p99_ms: ms(99.0),
            tracks: self.tracks,
            cameras,
            clients,
            dropped_messages,
            finished: self.finished,
        }
    }

    /// The Prometheus text exposition of the run (format 0.0.4).
    pub fn metrics(&self, now: Instant, clients: u64, dropped_messages: u64) -> String {
        let mut text = String::new();
        let family = |text: &mut String, name: &str, kind: &str, help: &str| {
            let _ = writeln!(text, "# HELP {name} {help}\n# TYPE {name} {kind}");
            name.to_string()
        };
        let mut lines = Vec::new();
        let per_camera: [(&str, &str, &str, CameraFigure); 5] = [
            ("nadir_camera_frames_total", "counter", "Frames decoded and tracked.", |c| {
                c.frames as f64
            }),
            (
                "nadir_camera_dropped_frames_total",
                "counter",
                "Frames dropped because tracking fell behind.",
                |c| c.dropped as f64,
            ),
            (
                "nadir_camera_missed_sets_total",
                "counter",
                "Frame sets that went on without the camera.",
                |c| c.missed_sets as f64,
            ),
            ("nadir_camera_decode_seconds_total", "counter", "Time spent decoding.", |c| {
                c.decode_s
            }),
            ("nadir_camera_detect_seconds_total", "counter", "Time spent detecting.", |c| {
                c.detect_s
            }),
        ];
        for (name, kind, help, value) in per_camera {
            let name = family(&mut text, name, kind, help);
            for (camera, state) in self.names.iter().zip(&self.cameras) {
                lines.push(format!("{name}{{camera=\"{}\"}} {}", label(camera), value(state)));
            }
            text.push_str(&lines.join("\n"));
            text.push('\n');
            lines.clear();
        }
        let name = family(
            &mut text,
            "nadir_camera_up",
            "gauge",
            "1 while the camera delivers frames (within the last second), else 0.",
        );
        for (c, camera) in self.names.iter().enumerate() {
            let _ = writeln!(
                text,
                "{name}{{camera=\"{}\"}} {}",
                label(camera),
                u8::from(self.is_up(c, now))
            );
        }
        let scalars: [(&str, &str, &str, f64); 6] = [
            ("nadir_frame_sets_total", "counter", "Frame sets tracked.", self.frame_sets as f64),
            ("nadir_pose_lines_total", "counter", "Pose lines written.", self.pose_lines as f64),
            ("nadir_tracks", "gauge", "Tracks in the newest frame set.", self.tracks as f64),
            ("nadir_web_clients", "gauge", "Page streams open.", clients as f64),
            (
                "nadir_web_dropped_messages_total",
                "counter",
                "Messages dropped for page streams too slow to take them.",
                dropped_messages as f64,
            ),
            (
                "nadir_uptime_seconds",
                "gauge",
                "Seconds since the run started.",
                (now - self.started).as_secs_f64(),
            ),
        ];
        for (name, kind, help, value) in scalars {
            let name = family(&mut text, name, kind, help);
            let _ = writeln!(text, "{name} {value}");
        }
        let name = family(
            &mut text,
            "nadir_latency_seconds",
            "histogram",
            "Decode-to-pose latency per frame set.",
        );
        let mut cumulative = 0;
        for (bound, count) in LATENCY_BUCKETS_S.iter().zip(&self.latency_buckets) {
            cumulative += count;
            let _ = writeln!(text, "{name}_bucket{{le=\"{bound}\"}} {cumulative}");
        }
        cumulative += self.latency_buckets[LATENCY_BUCKETS_S.len()];
        let _ = writeln!(text, "{name}_bucket{{le=\"+Inf\"}} {cumulative}");
        let _ = writeln!(text, "{name}_sum {}", self.latency_sum_s);
        let _ = writeln!(text, "{name}_count {cumulative}");
        text
    }
}

/// A per-camera figure of the metrics.
type CameraFigure = fn(&Camera) -> f64;

/// A label value escaped as the exposition format asks.
fn label(value: &str) -> String {
    value.replace('\\', "\\\\").replace('"', "\\\"").replace('\n', "\\n")
}

/// `value` to `decimals` places (the JSON stays short: no 0.6000000000000001).
fn round_to(value: f64, decimals: i32) -> f64 {
    let scale = 10f64.powi(decimals);
    (value * scale).round() / scale
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::runner::CameraStats;

    fn stats(name: &str, frames: u64, end: CameraEnd) -> CameraStats {
        CameraStats {
            name: name.into(),
            frames,
            dropped: 2,
            missed_sets: 0,
            decode_s: 0.5,
            detect_s: 0.25,
            tag_scatter_px: None,
            end,
        }
    }

    #[test]
    fn a_camera_is_down_once_silent_for_a_second_or_ended_and_metrics_name_it() {
        let names = vec!["cam0".to_string(), "cam\"1".to_string()];
        let mut board = Board::new(&names);
        let start = Instant::now();
        let cameras =
            [stats("cam0", 10, CameraEnd::Stopped), stats("cam\"1", 10, CameraEnd::Stopped)];
        board.progress(&Progress {
            frame_sets: 10,
            t_s: 0.6,
            cameras: &cameras,
            latency_s: Some(0.04),
        });
        assert!(board.cameras_down(start).is_empty());
        // A second later nothing new: both down; then cam0 ends, still down.
        assert_eq!(board.cameras_down(start + Duration::from_millis(1100)), names);
        let cameras =
            [stats("cam0", 10, CameraEnd::EndOfStream), stats("cam\"1", 11, CameraEnd::Stopped)];
        board.progress(&Progress {
            frame_sets: 11,
            t_s: 0.7,
            cameras: &cameras,
            latency_s: Some(3.0),
        });
        assert_eq!(board.cameras_down(Instant::now()), vec!["cam0".to_string()]);

        let text = board.metrics(Instant::now(), 3, 1);
        assert!(text.contains("nadir_camera_up{camera=\"cam0\"} 0\n"), "{text}");
        assert!(text.contains("nadir_camera_up{camera=\"cam\\\"1\"} 1\n"), "{text}");
        assert!(text.contains("nadir_camera_frames_total{camera=\"cam0\"} 10\n"), "{text}");
        assert!(text.contains("nadir_latency_seconds_bucket{le=\"0.05\"} 1\n"), "{text}");
        assert!(text.contains("nadir_latency_seconds_bucket{le=\"2\"} 1\n"), "{text}");
        assert!(text.contains("nadir_latency_seconds_bucket{le=\"+Inf\"} 2\n"), "{text}");
        assert!(text.contains("nadir_latency_seconds_count 2\n"), "{text}");
        assert!(text.contains("nadir_web_clients 3\n"), "{text}");

        let status = board.status(Instant::now(), 3, 1);
        assert_eq!(status.latency_p50_ms, Some(40.0));
        assert_eq!(status.latency_p99_ms, Some(3000.0));
        assert!(!status.cameras[0].up && status.cameras[1].up);
        assert_eq!(status.cameras[0].ended.as_deref(), Some("end of stream"));
    }
}
