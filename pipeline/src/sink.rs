//! Sinks: where pose lines go. Each sink writes one frame set's lines
//! whole and flushes, so a reader never sees half a frame set and a stop
//! (Ctrl-C) loses nothing already handed over.

use std::io::{self, Write};
use std::path::{Path, PathBuf};

use nadir_tracking::PoseLine;

/// Output formats for pose lines.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PoseFormat {
    /// One JSON object per line, exactly markers.md's "Pose output".
    JsonLines,
    /// CSV with a header: `t,frame,track,id,code,x,y,heading,cameras`;
    /// empty fields for nulls, cameras joined by `;`.
    Csv,
}

/// Errors of writing poses, naming the destination.
#[derive(Debug, thiserror::Error)]
#[error("writing poses to {destination}: {source}")]
pub struct SinkError {
    /// A file path, or "stdout".
    pub destination: String,
    /// The operating system's reason.
    pub source: io::Error,
}

/// Writes pose lines to a file or stdout, flushed per frame set.
pub struct PoseWriter {
    out: Box<dyn Write + Send>,
    destination: String,
    format: PoseFormat,
    wrote_header: bool,
    lines_written: u64,
    buffer: Vec<u8>,
}

impl std::fmt::Debug for PoseWriter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PoseWriter")
            .field("destination", &self.destination)
            .field("format", &self.format)
            .field("lines_written", &self.lines_written)
            .finish()
    }
}

impl PoseWriter {
    /// A writer to `path` (created or truncated), or stdout for `None` or `-`.
    pub fn create(path: Option<&Path>, format: PoseFormat) -> Result<Self, SinkError> {
        match path {
            None => Ok(Self::new(Box::new(io::stdout()), "stdout".into(), format)),
            Some(p) if p == Path::new("-") => {
                Ok(Self::new(Box::new(io::stdout()), "stdout".into(), format))
            }
            Some(p) => {
                let file = std::fs::File::create(p)
                    .map_err(|source| SinkError { destination: p.display().to_string(), source })?;
                Ok(Self::new(Box::new(file), p.display().to_string(), format))
            }
        }
    }

    /// A writer to any `Write`, named `destination` in errors.
    pub fn new(out: Box<dyn Write + Send>, destination: String, format: PoseFormat) -> Self {
        Self { out, destination, format, wrote_header: false, lines_written: 0, buffer: Vec::new() }
    }

    /// The format for a path by its extension: `.csv` is CSV, all else JSON lines.
    pub fn format_for(path: Option<&PathBuf>) -> PoseFormat {
        match path.and_then(|p| p.extension()).and_then(|e| e.to_str()) {
            Some(ext) if ext.eq_ignore_ascii_case("csv") => PoseFormat::Csv,
            _ => PoseFormat::JsonLines,
        }
    }

    /// Lines written so far.
    pub fn lines_written(&self) -> u64 {
        self.lines_written
    }

    /// Writes one frame set's lines in one piece and flushes.
    pub fn write_frame_set(&mut self, lines: &[PoseLine]) -> Result<(), SinkError> {
        self.buffer.clear();
        match self.format {
            PoseFormat::JsonLines => {
                for line in lines {
                    serde_json::to_writer(&mut self.buffer, line)
                        .map_err(|e| self.error(io::Error::other(e)))?;
                    self.buffer.push(b'\n');
                }
            }
            PoseFormat::Csv => {
                if !self.wrote_header {
                    self.buffer.extend_from_slice(b"t,frame,track,id,code,x,y,heading,cameras\n");
                    self.wrote_header = true;
                }
                for line in lines {
                    write_csv_line(&mut self.buffer, line);
                }
            }
        }
        self.out.write_all(&self.buffer).map_err(|e| self.error(e))?;
        self.out.flush().map_err(|e| self.error(e))?;
        self.lines_written += lines.len() as u64;
        Ok(())
    }

    fn error(&self, source: io::Error) -> SinkError {
        SinkError { destination: self.destination.clone(), source }
    }
}

fn write_csv_line(buffer: &mut Vec<u8>, line: &PoseLine) {
    // Same rounding as the JSON line: reuse its serialisation of numbers.
    let value = serde_json::to_value(line).unwrap_or_default();
    let field = |name: &str| match &value[name] {
        serde_json::Value::Null => String::new(),
        serde_json::Value::String(s) => s.clone(),
        other => other.to_string(),
    };
    let _ = writeln!(
        buffer,
        "{},{},{},{},{},{},{},{},{}",
        field("t"),
        field("frame"),
        field("track"),
        field("id"),
        field("code"),
        field("x"),
        field("y"),
        field("heading"),
        line.cameras.join(";")
    );
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::{Arc, Mutex};

    #[derive(Clone, Default)]
    struct Shared(Arc<Mutex<Vec<u8>>>);
    impl Write for Shared {
        fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
            self.0.lock().unwrap().extend_from_slice(buf);
            Ok(buf.len())
        }
        fn flush(&mut self) -> io::Result<()> {
            Ok(())
        }
    }

    fn line(track: u64, id: Option<&str>) -> PoseLine {
        PoseLine {
            t_s: 12.366_666,
            frame: 371,
            track,
            id: id.map(str::to_string),
            code: id.map(|_| "RGB".to_string()),
            x_m: 1.234_04,
            y_m: 0.567_1,
            heading_rad: id.map(|_| 1.2345),
            cameras: vec!["cam0".into(), "cam1".into()],
        }
    }

    #[test]
    fn json_lines_are_markers_md_lines() {
        let shared = Shared::default();
        let mut writer =
            PoseWriter::new(Box::new(shared.clone()), "test".into(), PoseFormat::JsonLines);
        writer.write_frame_set(&[line(4, Some("amr-07")), line(5, None)]).unwrap();
        let text = String::from_utf8(shared.0.lock().unwrap().clone()).unwrap();
        let lines: Vec<_> = text.lines().collect();
        assert_eq!(lines.len(), 2);
        assert_eq!(
            lines[0],
            r#"{"t":12.366666,"frame":371,"track":4,"id":"amr-07","code":"RGB","x":1.234,"y":0.5671,"heading":1.2345,"cameras":["cam0","cam1"]}"#
        );
        assert!(
            lines[1].contains(r#""id":null,"code":null"#) && lines[1].contains(r#""heading":null"#)
        );
        assert_eq!(writer.lines_written(), 2);
    }

    #[test]
    fn csv_has_one_header_and_empty_nulls() {
        let shared = Shared::default();
        let mut writer = PoseWriter::new(Box::new(shared.clone()), "test".into(), PoseFormat::Csv);
        writer.write_frame_set(&[line(4, Some("amr-07"))]).unwrap();
        writer.write_frame_set(&[line(5, None)]).unwrap();
        let text = String::from_utf8(shared.0.lock().unwrap().clone()).unwrap();
        assert_eq!(
            text,
            "t,frame,track,id,code,x,y,heading,cameras\n\
             12.366666,371,4,amr-07,RGB,1.234,0.5671,1.2345,cam0;cam1\n\
             12.366666,371,5,,,1.234,0.5671,,cam0;cam1\n"
        );
    }

    #[test]
    fn an_unwritable_path_names_the_file() {
        let err = PoseWriter::create(
            Some(Path::new("/nonexistent-dir/poses.jsonl")),
            PoseFormat::JsonLines,
        )
        .unwrap_err();
        assert!(err.to_string().contains("/nonexistent-dir/poses.jsonl"), "{err}");
    }
}
