//! Scoring pose lines against a rendered scene's `truth.csv`
//! (docs/spec/example/README.md, tests/data/example/README.md): a line
//! matches a truth row by `frame` and `id`, and counts as a hit within
//! 10 cm of the truth. In an uncovered gap (no camera sees the marker
//! whole) the robot's line, coasted or seen in part, is scored apart: how
//! many gap frames have one and how far it is from the truth.
//!
//! Both readers refuse what they cannot score, naming the file and line:
//! a truth frame that is not a whole number from 0, a non-finite number
//! (NaN, inf) in either file.

use std::collections::HashMap;
use std::path::Path;

use nadir_tracking::PoseLine;
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
pub use crate::sim::truth::TruthRow;
use crate::sim::truth::TRUTH_HEADER;

/// Distance under which a matched line is a hit, metres.
pub const HIT_RADIUS_M: f64 = 0.10;

/// Reads truth.csv (the simulator's [`TruthRow`]s, CSV as RFC 4180); a
/// rings robot's heading is empty there, as it has none.
pub fn read_truth(path: &Path) -> Result<Vec<TruthRow>> {
    let text = read(path)?;
    let mut lines = text.lines().enumerate().filter(|(_, line)| !line.trim().is_empty());
    let header = lines.next().map_or("", |(_, line)| line);
    if header.trim() != TRUTH_HEADER {
        let reason = format!("unexpected header {header:?}, need {TRUTH_HEADER:?}");
        return Err(Error::Unscorable { path: path.into(), line: None, reason });
    }
    let mut rows = Vec::new();
    // Line by line, so that errors name the line whatever its ending
    // (the example's is CRLF); a row never spans lines.
    for (index, line) in lines {
        let bad =
            |reason: String| Error::Unscorable { path: path.into(), line: Some(index + 1), reason };
        let record = csv::ReaderBuilder::new()
            .has_headers(false)
            .from_reader(line.as_bytes())
            .records()
            .next()
            .transpose()
            .map_err(|e| bad(e.to_string()))?
            .unwrap_or_default();
        if record.len() != 8 {
            return Err(bad(format!("{} fields, need 8 ({TRUTH_HEADER})", record.len())));
        }
        let number = |i: usize, name: &str| -> Result<f64> {
            let field = &record[i];
            match field.trim().parse::<f64>() {
                Ok(value) if value.is_finite() => Ok(value),
                Ok(_) => Err(bad(format!("{name} is {field:?}, not a finite number"))),
                Err(_) => Err(bad(format!("{name} is {field:?}, not a number"))),
            }
        };
        let frame = match record[0].trim().parse::<u64>() {
            Ok(frame) => frame,
            Err(_) => {
                return Err(bad(format!(
                    "frame is {:?}, not a frame number (a whole number from 0)",
                    &record[0]
                )))
            }
        };
        rows.push(TruthRow {
            frame,
            t_s: number(1, "t")?,
            id: record[2].to_string(),
            code: record[3].to_string(),
            x_m: number(4, "x")?,
            y_m: number(5, "y")?,
            heading_rad: if record[6].is_empty() { None } else { Some(number(6, "heading")?) },
            visible_cams: record[7]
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
    t: f64,
    frame: u64,
    track: u64,
    id: Option<String>,
    #[serde(default)]
    code: Option<String>,
    x: f64,
    y: f64,
    heading: Option<f64>,
    cameras: Vec<String>,
    /// Absent in lines of nadir before `sigma` (read as 0: unknown).
    #[serde(default)]
    sigma: f64,
    /// Absent in older lines: then a line without cameras coasts.
    coasting: Option<bool>,
}

/// A file's text, or an error naming it.
fn read(path: &Path) -> Result<String> {
    std::fs::read_to_string(path).map_err(|io_error| Error::Io { path: path.into(), io_error })
}

/// Reads pose lines (JSON lines) back from a file.
pub fn read_poses(path: &Path) -> Result<Vec<PoseLine>> {
    let text = read(path)?;
    text.lines()
        .enumerate()
        .filter(|(_, line)| !line.trim().is_empty())
        .map(|(number, line)| {
            let bad = |reason: String| Error::Unscorable {
                path: path.into(),
                line: Some(number + 1),
                reason,
            };
            let r: PoseRecord = match serde_json::from_str(line) {
                Ok(record) => record,
                Err(e) => match non_finite_literal(line) {
                    // JSON has no NaN or Infinity; some writers print them.
                    Some((field, literal)) => {
                        return Err(bad(format!("{field} is {literal}, not a finite number")))
                    }
                    None => return Err(bad(e.to_string())),
                },
            };
            let values =
                [("t", Some(r.t)), ("x", Some(r.x)), ("y", Some(r.y)), ("heading", r.heading)];
            for (field, value) in values {
                if let Some(value) = value.filter(|v| !v.is_finite()) {
                    return Err(bad(format!("{field} is {value}, not a finite number")));
                }
            }
            Ok(PoseLine {
                t_s: r.t,
                frame: r.frame,
                track: r.track,
                code: r.code,
                id: r.id,
                x_m: r.x,
                y_m: r.y,
                heading_rad: r.heading,
                coasting: r.coasting.unwrap_or(r.cameras.is_empty()),
                cameras: r.cameras,
                sigma_m: r.sigma,
            })
        })
        .collect()
}

/// The first `"key": NaN` (or `Infinity`, `-Infinity`) outside a string in
/// a JSON-like line: (key, literal).
fn non_finite_literal(line: &str) -> Option<(String, &'static str)> {
    let mut last_string = String::new();
    let mut current = String::new();
    let mut in_string = false;
    let mut escaped = false;
    let mut after_colon = false;
    for (i, c) in line.char_indices() {
        if in_string {
            if escaped {
                escaped = false;
            } else if c == '\\' {
                escaped = true;
            } else if c == '"' {
                in_string = false;
                last_string = std::mem::take(&mut current);
                continue;
            }
            current.push(c);
            continue;
        }
        match c {
            '"' => in_string = true,
            ':' => after_colon = true,
            c if c.is_whitespace() => {}
            _ => {
                if after_colon {
                    for literal in ["NaN", "Infinity", "-Infinity", "+Infinity", "-NaN"] {
                        if line[i..].starts_with(literal) {
                            return Some((last_string, literal));
                        }
                    }
                }
                after_colon = false;
            }
        }
    }
    None
}

/// How well pose lines match the truth.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Score {
    /// Truth rows where some camera sees the whole marker.
    pub visible_robot_frames: u64,
    /// Of those, rows with a line of the same frame and id within 10 cm.
    pub hits: u64,
    /// Visible rows with a line of the same frame and id, hit or not.
    pub matched: u64,
    /// Mean position error of the matched lines, metres: unlike the hits'
    /// mean, not capped by the hit radius.
    pub matched_mean_error_m: f64,
    /// Largest position error of a matched line, metres.
    pub matched_max_error_m: f64,
    /// Mean position error of the hits, metres.
    pub mean_error_m: f64,
    /// 95th percentile of the hits' position error, metres.
    pub p95_error_m: f64,
    /// Mean absolute heading error of the hits with a heading, radians.
    pub mean_heading_error_rad: f64,
    /// 95th percentile of the hits' absolute heading error, radians.
    pub p95_heading_error_rad: f64,
    /// Lines naming a robot that is not within 10 cm of where the truth has it.
    pub wrong_ids: u64,
    /// Times a robot's lines changed track number.
    pub id_switches: u64,
    /// Truth rows no camera sees whole, after the robot was first seen.
    pub gap_robot_frames: u64,
    /// Of those, rows where the robot has a line (coasted or seen in
    /// part), wherever it is.
    pub gap_frames_with_line: u64,
    /// Of those, lines within 10 cm of the truth.
    pub gap_hits: u64,
    /// Mean position error of the gap frames' lines (all of them, not
    /// only hits), metres: how well coasting follows the robot.
    pub gap_mean_error_m: f64,
    /// Largest position error of a gap frame's line, metres.
    pub gap_max_error_m: f64,
    /// Lines scored against their `sigma` (matched and gap lines with a
    /// sigma above 0; lines of older nadir versions have none).
    pub sigma_lines: u64,
    /// Of those, lines whose position error is at most their sigma.
    pub within_sigma: u64,
    /// Of those, lines whose position error is at most twice their sigma.
    pub within_2_sigma: u64,
}

impl Score {
    /// Counts a line's `error` against its `sigma_m`.
    fn against_sigma(&mut self, error: f64, sigma_m: f64) {
        if sigma_m > 0.0 {
            self.sigma_lines += 1;
            self.within_sigma += (error <= sigma_m) as u64;
            self.within_2_sigma += (error <= 2.0 * sigma_m) as u64;
        }
    }

    /// Hits over visible robot-frames.
    pub fn recall(&self) -> f64 {
        if self.visible_robot_frames == 0 {
            return 0.0;
        }
        self.hits as f64 / self.visible_robot_frames as f64
    }

    /// The score as one JSON object, the recall included.
    pub fn to_json(&self) -> serde_json::Value {
        let mut value = serde_json::to_value(self).unwrap_or_default();
        value["recall"] = self.recall().into();
        value["hit_radius_m"] = HIT_RADIUS_M.into();
        value
    }
}

impl std::fmt::Display for Score {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "recall {:.2} % ({} of {} visible robot-frames), mean error {:.2} cm (p95 {:.2} cm), \
             mean heading error {:.2} deg (p95 {:.2} deg), wrong ids {}, id switches {}, \
             gap frames with a line {} of {}",
            100.0 * self.recall(),
            self.hits,
            self.visible_robot_frames,
            100.0 * self.mean_error_m,
            100.0 * self.p95_error_m,
            self.mean_heading_error_rad.to_degrees(),
            self.p95_heading_error_rad.to_degrees(),
            self.wrong_ids,
            self.id_switches,
            self.gap_frames_with_line,
            self.gap_robot_frames,
        )?;
        if self.matched > self.hits {
            write!(
                f,
                "; {} matched lines off by more than 10 cm (all {} matched: mean error {:.2} cm, max {:.2} cm)",
                self.matched - self.hits,
                self.matched,
                100.0 * self.matched_mean_error_m,
                100.0 * self.matched_max_error_m,
            )?;
        }
        if self.gap_frames_with_line > 0 {
            write!(
                f,
                " ({} within 10 cm; coasting error mean {:.2} cm, max {:.2} cm)",
                self.gap_hits,
                100.0 * self.gap_mean_error_m,
                100.0 * self.gap_max_error_m,
            )?;
        }
        if self.sigma_lines > 0 {
            let share = |n: u64| 100.0 * n as f64 / self.sigma_lines as f64;
            write!(
                f,
                "; error within sigma in {:.1} % of {} lines, within 2 sigma in {:.1} %",
                share(self.within_sigma),
                self.sigma_lines,
                share(self.within_2_sigma),
            )?;
        }
        Ok(())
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
    let mut gap_errors = Vec::new();
    let mut matched_errors = Vec::new();
    let mut first_seen: HashMap<&str, u64> = HashMap::new();
    for row in truth {
        if !row.visible_cams.is_empty() {
            first_seen.entry(row.id.as_str()).or_insert(row.frame);
        }
    }
    for row in truth {
        let line = by_frame_id.get(&(row.frame, row.id.as_str()));
        let error_of = |line: &PoseLine| (line.x_m - row.x_m).hypot(line.y_m - row.y_m);
        if row.visible_cams.is_empty() {
            if first_seen.get(row.id.as_str()).is_some_and(|&first| row.frame > first) {
                score.gap_robot_frames += 1;
                if let Some(line) = line {
                    let error = error_of(line);
                    score.against_sigma(error, line.sigma_m);
                    score.gap_frames_with_line += 1;
                    score.gap_hits += (error <= HIT_RADIUS_M) as u64;
                    score.gap_max_error_m = score.gap_max_error_m.max(error);
                    gap_errors.push(error);
                }
            }
            continue;
        }
        score.visible_robot_frames += 1;
        let Some(line) = line else { continue };
        let error = error_of(line);
        score.against_sigma(error, line.sigma_m);
        score.matched += 1;
        score.matched_max_error_m = score.matched_max_error_m.max(error);
        matched_errors.push(error);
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
        score.p95_error_m = p95(&mut errors);
    }
    if !matched_errors.is_empty() {
        score.matched_mean_error_m =
            matched_errors.iter().sum::<f64>() / matched_errors.len() as f64;
    }
    if !gap_errors.is_empty() {
        score.gap_mean_error_m = gap_errors.iter().sum::<f64>() / gap_errors.len() as f64;
    }
    if !heading_errors.is_empty() {
        score.mean_heading_error_rad =
            heading_errors.iter().sum::<f64>() / heading_errors.len() as f64;
        score.p95_heading_error_rad = p95(&mut heading_errors);
    }
    score
}

/// The 95th percentile (nearest rank) of a non-empty list, which it sorts.
fn p95(values: &mut [f64]) -> f64 {
    values.sort_by(f64::total_cmp);
    values[((values.len() - 1) as f64 * 0.95).round() as usize]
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
            sigma_m: 0.01,
            coasting: true,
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
        assert_eq!(score.matched, 3);
        assert!((score.matched_mean_error_m - (0.01 + 0.2 + 0.0) / 3.0).abs() < 1e-9);
        assert!((score.matched_max_error_m - 0.2).abs() < 1e-9);
        assert!(score.to_string().contains("; 1 matched lines off by more than 10 cm"), "{score}");
        assert_eq!(score.wrong_ids, 2);
        assert_eq!(score.id_switches, 1);
        assert_eq!((score.gap_robot_frames, score.gap_frames_with_line, score.gap_hits), (1, 1, 1));
        assert_eq!((score.gap_mean_error_m, score.gap_max_error_m), (0.0, 0.0));
        assert!((score.mean_error_m - 0.005).abs() < 1e-9);
        assert!((score.mean_heading_error_rad - 0.1).abs() < 1e-9);
        assert!((score.recall() - 0.5).abs() < 1e-12);
    }

    #[test]
    fn a_gap_line_counts_where_it_is() {
        // a: seen at 0, then two frames of gap where its line coasts 3 cm
        // and then 25 cm off; b is never seen, so its rows are no gap.
        let truth = [
            row(0, "a", 1.0, true),
            row(1, "a", 1.1, false),
            row(2, "a", 1.2, false),
            row(3, "a", 1.3, false),
            row(1, "b", 5.0, false),
        ];
        let lines = [line(0, 1, "a", 1.0), line(1, 1, "a", 1.13), line(2, 1, "a", 1.45)];
        let score = score(&truth, &lines);
        assert_eq!(score.gap_robot_frames, 3, "{score}");
        assert_eq!((score.gap_frames_with_line, score.gap_hits), (2, 1), "{score}");
        assert!((score.gap_mean_error_m - 0.14).abs() < 1e-9, "{score}");
        assert!((score.gap_max_error_m - 0.25).abs() < 1e-9, "{score}");
        assert!(
            score.to_string().contains("coasting error mean 14.00 cm, max 25.00 cm"),
            "{score}"
        );
        let json = score.to_json();
        assert_eq!(json["gap_hits"], 1);
        assert_eq!(json["recall"], 1.0);
    }

    /// A file of `text` in the temp folder, unique per name.
    fn temp_file(name: &str, text: &str) -> std::path::PathBuf {
        let path = std::env::temp_dir().join(format!("nadir-score-{}-{name}", std::process::id()));
        std::fs::write(&path, text).unwrap();
        path
    }

    macro_rules! refused_truth {
        ($name:expr, $row:expr, $says:expr) => {{
            let text =
                format!("{TRUTH_HEADER}\n0,0.000000,amr-01,RGB,1.0,2.0,0.5,cam0\n{}\n", $row);
            let path = temp_file($name, &text);
            let err = format!("{:#}", read_truth(&path).unwrap_err());
            std::fs::remove_file(&path).ok();
            assert!(err.contains(&format!("{}: line 3: ", path.display())), "{err}");
            assert!(err.contains($says), "{err}");
        }};
    }

    #[test]
    fn truth_with_a_bad_frame_or_a_non_finite_number_is_refused_by_file_and_line() {
        refused_truth!(
            "neg.csv",
            "-1,0.0,amr-01,RGB,1.0,2.0,0.5,cam0",
            r#"frame is "-1", not a frame number"#
        );
        refused_truth!("frac.csv", "1.5,0.0,amr-01,RGB,1.0,2.0,0.5,cam0", r#"frame is "1.5""#);
        refused_truth!("empty.csv", ",0.0,amr-01,RGB,1.0,2.0,0.5,cam0", r#"frame is """#);
        refused_truth!(
            "nan.csv",
            "1,0.0,amr-01,RGB,NaN,2.0,0.5,cam0",
            r#"x is "NaN", not a finite number"#
        );
        refused_truth!(
            "inf.csv",
            "1,0.0,amr-01,RGB,1.0,-inf,0.5,cam0",
            r#"y is "-inf", not a finite"#
        );
        refused_truth!("t.csv", "1,infinity,amr-01,RGB,1.0,2.0,0.5,cam0", r#"t is "infinity""#);
        refused_truth!("h.csv", "1,0.0,amr-01,RGB,1.0,2.0,nan,cam0", r#"heading is "nan""#);
        refused_truth!(
            "word.csv",
            "1,0.0,amr-01,RGB,one,2.0,0.5,cam0",
            r#"x is "one", not a number"#
        );
        refused_truth!("short.csv", "1,0.0,amr-01,RGB,1.0,2.0", "6 fields, need 8");
    }

    #[test]
    fn truth_errors_name_the_line_with_crlf_endings_and_blank_lines() {
        let text = format!(
            "{TRUTH_HEADER}\r\n0,0.0,a,RGB,1.0,2.0,0.5,cam0\r\n\r\n0,0.0,b,RGB,x,2.0,0.5,\r\n"
        );
        let path = temp_file("crlf.csv", &text);
        let err = format!("{:#}", read_truth(&path).unwrap_err());
        std::fs::remove_file(&path).ok();
        assert!(err.contains("crlf.csv: line 4: x is \"x\""), "{err}");
    }

    #[test]
    fn truth_ids_with_commas_read_back_when_quoted() {
        let text = format!("{TRUTH_HEADER}\n0,0.000000,\"amr,01\",RGB,1.0,2.0,,cam0;cam1\n");
        let path = temp_file("quoted.csv", &text);
        let rows = read_truth(&path).unwrap();
        std::fs::remove_file(&path).ok();
        assert_eq!(rows.len(), 1);
        assert_eq!((rows[0].id.as_str(), rows[0].heading_rad), ("amr,01", None));
        assert_eq!(rows[0].visible_cams, ["cam0", "cam1"]);
    }

    macro_rules! refused_pose {
        ($name:expr, $line:expr, $says:expr) => {{
            let good = r#"{"t":0.0,"frame":0,"track":1,"id":"a","code":"RGB","x":1.0,"y":2.0,"heading":0.5,"cameras":[]}"#;
            let path = temp_file($name, &format!("{good}\n\n{}\n", $line));
            let err = format!("{:#}", read_poses(&path).unwrap_err());
            std::fs::remove_file(&path).ok();
            assert!(err.contains(&format!("{}: line 3", path.display())), "{err}");
            assert!(err.contains($says), "{err}");
        }};
    }

    #[test]
    fn pose_lines_with_non_finite_numbers_are_refused_by_file_and_line() {
        let line = |x: &str, heading: &str| {
            format!(
                r#"{{"t":0.1,"frame":1,"track":1,"id":"a","code":"RGB","x":{x},"y":2.0,"heading":{heading},"cameras":["cam0"]}}"#
            )
        };
        refused_pose!("nan.jsonl", line("NaN", "0.5"), "x is NaN, not a finite number");
        refused_pose!("inf.jsonl", line("1.0", "-Infinity"), "heading is -Infinity");
        refused_pose!("t.jsonl", line("1.0", "0.5").replace("0.1", "Infinity"), "t is Infinity");
        refused_pose!("huge.jsonl", line("1e999", "0.5"), "number out of range");
        refused_pose!("null.jsonl", line("null", "0.5"), "invalid type: null");
        // A string "NaN" is no number either, and is named as JSON does.
        refused_pose!("str.jsonl", line("\"NaN\"", "0.5"), "invalid type: string");
        // A null heading is a rings robot's: fine.
        let path = temp_file("ok.jsonl", &line("1.0", "null"));
        let lines = read_poses(&path).unwrap();
        std::fs::remove_file(&path).ok();
        assert_eq!((lines[0].heading_rad, lines[0].t_s), (None, 0.1));
    }

    #[test]
    fn reads_the_example_truth() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/example/truth.csv");
        let rows = read_truth(&path).unwrap();
        assert_eq!(rows.len(), 60);
        assert_eq!(rows[0].id, "amr-01");
        assert_eq!(rows[0].visible_cams, ["cam0"]);
    }
}
