//! Scoring pose lines against a rendered scene's `truth.csv`
//! (shared/spec/example/README.md): a line matches a truth row by `frame`
//! and `id`, and counts as a hit within 10 cm of the truth.

use std::collections::HashMap;
use std::path::Path;

use anyhow::{bail, Context};
use nadir_tracking::PoseLine;
use serde::Deserialize;

pub use crate::sim::truth::TruthRow;
use crate::sim::truth::TRUTH_HEADER;

/// Distance under which a matched line is a hit, metres.
pub const HIT_RADIUS_M: f64 = 0.10;

/// Reads truth.csv (the simulator's [`TruthRow`]s); a rings robot's
/// heading is empty there, as it has none.
pub fn read_truth(path: &Path) -> anyhow::Result<Vec<TruthRow>> {
    let text = std::fs::read_to_string(path).with_context(|| format!("{}", path.display()))?;
    let mut lines = text.lines();
    let header = lines.next().unwrap_or_default();
    if header.trim() != TRUTH_HEADER {
        bail!("{}: unexpected header {header:?}", path.display());
    }
    let mut rows = Vec::new();
    for (number, line) in lines.enumerate() {
        let fields: Vec<&str> = line.split(',').collect();
        let parse = |i: usize| -> anyhow::Result<f64> {
            fields.get(i).and_then(|f| f.parse().ok()).with_context(|| {
                format!("{}: line {}: field {} is not a number", path.display(), number + 2, i + 1)
            })
        };
        if fields.len() != 8 {
            bail!("{}: line {}: {} fields, need 8", path.display(), number + 2, fields.len());
        }
        rows.push(TruthRow {
            frame: parse(0)? as u64,
            t_s: parse(1)?,
            id: fields[2].to_string(),
            code: fields[3].to_string(),
            x_m: parse(4)?,
            y_m: parse(5)?,
            heading_rad: if fields[6].is_empty() { None } else { Some(parse(6)?) },
            visible_cams: fields[7]
                .split(';')
                .filter(|s| !s.is_empty())
                .map(str::to_string)
                .collect(),
        });
    }
    Ok(rows)
}

/// The fields of a pose line the score needs, as read back from JSON.
#[derive(Debug, Clone, Deserialize)]
struct PoseRecord {
    frame: u64,
    track: u64,
    id: Option<String>,
    x: f64,
    y: f64,
    heading: Option<f64>,
    cameras: Vec<String>,
}

/// Reads pose lines (JSON lines) back from a file.
pub fn read_poses(path: &Path) -> anyhow::Result<Vec<PoseLine>> {
    let text = std::fs::read_to_string(path).with_context(|| format!("{}", path.display()))?;
    text.lines()
        .enumerate()
        .filter(|(_, line)| !line.trim().is_empty())
        .map(|(number, line)| {
            let r: PoseRecord = serde_json::from_str(line)
                .with_context(|| format!("{}: line {}", path.display(), number + 1))?;
            Ok(PoseLine {
                t_s: 0.0,
                frame: r.frame,
                track: r.track,
                code: None,
                id: r.id,
                x_m: r.x,
                y_m: r.y,
                heading_rad: r.heading,
                cameras: r.cameras,
            })
        })
        .collect()
}

/// How well pose lines match the truth.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Score {
    /// Truth rows where some camera sees the whole marker.
    pub visible_robot_frames: u64,
    /// Of those, rows with a line of the same frame and id within 10 cm.
    pub hits: u64,
    /// Mean position error of the hits, metres.
    pub mean_error_m: f64,
    /// 95th percentile of the hits' position error, metres.
    pub p95_error_m: f64,
    /// Mean absolute heading error of the hits with a heading, radians.
    pub mean_heading_error_rad: f64,
    /// Lines naming a robot that is not within 10 cm of where the truth has it.
    pub wrong_ids: u64,
    /// Times a robot's lines changed track number.
    pub id_switches: u64,
    /// Truth rows no camera sees whole, after the robot was first seen.
    pub gap_robot_frames: u64,
    /// Of those, rows where the robot's track still has a line (coasted or
    /// seen in part).
    pub gap_frames_with_line: u64,
}

impl Score {
    /// Hits over visible robot-frames.
    pub fn recall(&self) -> f64 {
        if self.visible_robot_frames == 0 {
            return 0.0;
        }
        self.hits as f64 / self.visible_robot_frames as f64
    }
}

impl std::fmt::Display for Score {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "recall {:.2} % ({} of {} visible robot-frames), mean error {:.2} cm (p95 {:.2} cm), \
             mean heading error {:.2} deg, wrong ids {}, id switches {}, gap frames with a line {} of {}",
            100.0 * self.recall(),
            self.hits,
            self.visible_robot_frames,
            100.0 * self.mean_error_m,
            100.0 * self.p95_error_m,
            self.mean_heading_error_rad.to_degrees(),
            self.wrong_ids,
            self.id_switches,
            self.gap_frames_with_line,
            self.gap_robot_frames,
        )
    }
}

/// Scores `lines` against `truth`.
pub fn score(truth: &[TruthRow], lines: &[PoseLine]) -> Score {
    let mut by_frame_id: HashMap<(u64, &str), &PoseLine> = HashMap::new();
    for line in lines {
        if let Some(id) = &line.id {
            by_frame_id.insert((line.frame, id.as_str()), line);
        }
    }
    let truth_at: HashMap<(u64, &str), &TruthRow> =
        truth.iter().map(|row| ((row.frame, row.id.as_str()), row)).collect();
    let mut score = Score::default();
    let mut errors = Vec::new();
    let mut heading_errors = Vec::new();
    let mut first_seen: HashMap<&str, u64> = HashMap::new();
    for row in truth {
        if !row.visible_cams.is_empty() {
            first_seen.entry(row.id.as_str()).or_insert(row.frame);
        }
    }
    for row in truth {
        let line = by_frame_id.get(&(row.frame, row.id.as_str()));
        if row.visible_cams.is_empty() {
            if first_seen.get(row.id.as_str()).is_some_and(|&first| row.frame > first) {
                score.gap_robot_frames += 1;
                score.gap_frames_with_line += line.is_some() as u64;
            }
            continue;
        }
        score.visible_robot_frames += 1;
        let Some(line) = line else { continue };
        let error = ((line.x_m - row.x_m).powi(2) + (line.y_m - row.y_m).powi(2)).sqrt();
        if error <= HIT_RADIUS_M {
            score.hits += 1;
            errors.push(error);
            if let (Some(heading), Some(truth)) = (line.heading_rad, row.heading_rad) {
                let d = (heading - truth).rem_euclid(std::f64::consts::TAU);
                heading_errors.push(d.min(std::f64::consts::TAU - d));
            }
        }
    }
    for line in lines {
        let Some(id) = &line.id else { continue };
        let wrong = match truth_at.get(&(line.frame, id.as_str())) {
            Some(row) => {
                ((line.x_m - row.x_m).powi(2) + (line.y_m - row.y_m).powi(2)).sqrt() > HIT_RADIUS_M
            }
            None => true,
        };
        score.wrong_ids += wrong as u64;
    }
    let mut last_track: HashMap<&str, u64> = HashMap::new();
    let mut ordered: Vec<&PoseLine> = lines.iter().filter(|l| l.id.is_some()).collect();
    ordered.sort_by_key(|l| l.frame);
    for line in ordered {
        let id = line.id.as_deref().expect("filtered");
        if let Some(previous) = last_track.insert(id, line.track) {
            score.id_switches += (previous != line.track) as u64;
        }
    }
    if !errors.is_empty() {
        score.mean_error_m = errors.iter().sum::<f64>() / errors.len() as f64;
        errors.sort_by(f64::total_cmp);
        score.p95_error_m = errors[((errors.len() - 1) as f64 * 0.95).round() as usize];
    }
    if !heading_errors.is_empty() {
        score.mean_heading_error_rad =
            heading_errors.iter().sum::<f64>() / heading_errors.len() as f64;
    }
    score
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(frame: u64, id: &str, x: f64, visible: bool) -> TruthRow {
        TruthRow {
            frame,
            t_s: 0.0,
            id: id.into(),
            code: String::new(),
            x_m: x,
            y_m: 0.0,
            heading_rad: Some(0.0),
            visible_cams: if visible { vec!["cam0".into()] } else { vec![] },
        }
    }

    fn line(frame: u64, track: u64, id: &str, x: f64) -> PoseLine {
        PoseLine {
            t_s: 0.0,
            frame,
            track,
            id: Some(id.into()),
            code: None,
            x_m: x,
            y_m: 0.0,
            heading_rad: Some(0.1),
            cameras: vec![],
        }
    }

    #[test]
    fn truth_written_by_the_simulator_reads_back_rings_robots_included() {
        let rows = vec![
            TruthRow {
                frame: 0,
                t_s: 0.0,
                id: "amr-01".into(),
                code: "RGB".into(),
                x_m: 1.5,
                y_m: 0.25,
                heading_rad: Some(-1.25),
                visible_cams: vec!["cam0".into(), "cam1".into()],
            },
            // A rings robot has no heading: its field is empty.
            TruthRow {
                frame: 0,
                t_s: 0.0,
                id: "ring-01".into(),
                code: "RG".into(),
                x_m: 2.0,
                y_m: 1.0,
                heading_rad: None,
                visible_cams: vec![],
            },
        ];
        let path = std::env::temp_dir().join(format!("nadir-truth-{}.csv", std::process::id()));
        std::fs::write(&path, crate::sim::truth::truth_csv(&rows)).unwrap();
        let read = read_truth(&path).unwrap();
        std::fs::remove_file(&path).ok();
        assert_eq!(read, rows);
        // A rings robot's line scores by position; its heading is not judged.
        let ring =
            PoseLine { id: Some("ring-01".into()), x_m: 2.0, y_m: 1.0, ..line(0, 1, "x", 0.0) };
        let result = score(&read[1..], &[ring]);
        assert_eq!(result.wrong_ids, 0, "{result}");
    }

    #[test]
    fn counts_hits_misses_wrong_ids_switches_and_gaps() {
        let truth = [
            row(0, "a", 1.0, true),
            row(1, "a", 1.1, true),
            row(2, "a", 1.2, false),
            row(3, "a", 1.3, true),
            row(0, "b", 5.0, true),
        ];
        let lines = [
            line(0, 1, "a", 1.01),
            line(1, 1, "a", 1.3), // 20 cm off: a miss and a wrong id
            line(2, 1, "a", 1.2), // coasted through the gap
            line(3, 2, "a", 1.3), // new track: a switch
            line(0, 3, "c", 0.0), // no such robot in the truth: wrong id
        ];
        let score = score(&truth, &lines);
        assert_eq!(score.visible_robot_frames, 4);
        assert_eq!(score.hits, 2);
        assert_eq!(score.wrong_ids, 2);
        assert_eq!(score.id_switches, 1);
        assert_eq!((score.gap_robot_frames, score.gap_frames_with_line), (1, 1));
        assert!((score.mean_error_m - 0.005).abs() < 1e-9);
        assert!((score.mean_heading_error_rad - 0.1).abs() < 1e-9);
        assert!((score.recall() - 0.5).abs() < 1e-12);
    }

    #[test]
    fn reads_the_example_truth() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/spec/example/truth.csv");
        let rows = read_truth(&path).unwrap();
        assert_eq!(rows.len(), 60);
        assert_eq!(rows[0].id, "amr-01");
        assert_eq!(rows[0].visible_cams, ["cam0"]);
    }
}
