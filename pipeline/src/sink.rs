//! Sinks: where pose lines go. Each sink writes one frame set's lines
//! whole and flushes, so a reader never sees half a frame set and a stop
//! (Ctrl-C) loses nothing already handed over.
//!
//! A file sink may append to what the file holds ([`SinkOptions::append`];
//! CSV then writes its header only into an empty file) and may rotate
//! ([`RotateLimit`]): once the file holds the limit's bytes or has been
//! open the limit's time, it is closed before the next frame set (never in
//! the middle of one), renamed to `<stem>.<UTC time>.<ext>` and a new file
//! of the original name begins (CSV with its header again).
//!
//! CSV is RFC 4180 (the `csv` crate): a field holding a comma, a quote or a
//! line break is quoted, its quotes doubled.

use std::fs::{File, OpenOptions};
use std::io::{self, Read, Write};
use std::path::{Path, PathBuf};
use std::str::FromStr;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use nadir_tracking::PoseLine;

use crate::error::Error;

/// Output formats for pose lines.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PoseFormat {
    /// One JSON object per line, exactly markers.md's "Pose output".
    JsonLines,
    /// CSV (RFC 4180) with a header:
    /// `t,frame,track,id,code,x,y,heading,cameras,sigma,coasting`; empty
    /// fields for nulls, cameras joined by `;`, numbers rounded as in the
    /// JSON line, `coasting` `true` or `false`.
    Csv,
}

/// The CSV header's fields, in column order.
pub const CSV_HEADER: [&str; 11] =
    ["t", "frame", "track", "id", "code", "x", "y", "heading", "cameras", "sigma", "coasting"];

/// When a rotating file sink closes its file and starts a new one.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RotateLimit {
    /// Once the file holds at least this many bytes.
    Bytes(u64),
    /// Once the file has been open at least this long.
    Age(Duration),
}

impl FromStr for RotateLimit {
    type Err = Error;

    /// A positive number and a unit, case-insensitive: B, KB, MB, GB, TB
    /// (powers of 1000), KiB, MiB, GiB, TiB (powers of 1024); s, min, h, d.
    /// ```
    /// use nadir_pipeline::sink::RotateLimit;
    /// use std::time::Duration;
    /// assert_eq!("100MB".parse::<RotateLimit>().unwrap(), RotateLimit::Bytes(100_000_000));
    /// assert_eq!("1GiB".parse::<RotateLimit>().unwrap(), RotateLimit::Bytes(1 << 30));
    /// let ten_minutes = RotateLimit::Age(Duration::from_secs(600));
    /// assert_eq!("10min".parse::<RotateLimit>().unwrap(), ten_minutes);
    /// assert!("10".parse::<RotateLimit>().is_err()); // a unit is needed
    /// ```
    fn from_str(text: &str) -> Result<Self, Self::Err> {
        let error = || Error::RotateLimit { given: text.to_string() };
        let trimmed = text.trim();
        let split = trimmed.find(|c: char| !(c.is_ascii_digit() || c == '.')).ok_or_else(error)?;
        let (number, unit) = trimmed.split_at(split);
        let number: f64 = number.parse().map_err(|_| error())?;
        let unit = unit.trim().to_ascii_lowercase();
        let bytes = |scale: f64| {
            let bytes = (number * scale).round();
            (bytes >= 1.0 && bytes < u64::MAX as f64).then_some(RotateLimit::Bytes(bytes as u64))
        };
        let age = |scale_s: f64| {
            Duration::try_from_secs_f64(number * scale_s)
                .ok()
                .filter(|d| !d.is_zero())
                .map(RotateLimit::Age)
        };
        let limit = match unit.as_str() {
            "b" => bytes(1.0),
            "kb" => bytes(1e3),
            "mb" => bytes(1e6),
            "gb" => bytes(1e9),
            "tb" => bytes(1e12),
            "kib" => bytes(1024.0),
            "mib" => bytes(1024.0 * 1024.0),
            "gib" => bytes(1024.0 * 1024.0 * 1024.0),
            "tib" => bytes(1024.0 * 1024.0 * 1024.0 * 1024.0),
            "s" | "sec" => age(1.0),
            "min" => age(60.0),
            "h" => age(3600.0),
            "d" => age(86_400.0),
            _ => None,
        };
        limit.ok_or_else(error)
    }
}

/// How a file sink opens and continues its file.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SinkOptions {
    /// Append to the file instead of truncating it. CSV writes its header
    /// only into an empty file and refuses a file that starts otherwise.
    pub append: bool,
    /// Rotate the file at this limit. An appended file's size counts from
    /// what it held; its age from when it was opened.
    pub rotate: Option<RotateLimit>,
}

/// The file behind a file sink.
#[derive(Debug)]
struct FileState {
    path: PathBuf,
    rotate: Option<RotateLimit>,
    /// Bytes in the current file.
    bytes: u64,
    /// Whether the current file holds a pose line (or appended content):
    /// only then may it rotate.
    holds_lines: bool,
    opened: Instant,
    /// Milliseconds since the epoch of the last rotated file's name, so
    /// that names stay unique and in order within one millisecond.
    last_stamp_ms: u64,
    rotations: u64,
}

/// Where a [`PoseWriter`] hands each frame set's lines once they are
/// written (a network publisher). A tap logs and counts its own failures:
/// the pose file never waits on it or fails for it.
pub trait PoseTap: Send {
    /// Takes one frame set's lines (possibly none).
    fn frame_set(&mut self, lines: &[PoseLine]);
}

/// Writes pose lines to a file or stdout, flushed per frame set.
pub struct PoseWriter {
    taps: Vec<Box<dyn PoseTap>>,
    out: Box<dyn Write + Send>,
    destination: String,
    format: PoseFormat,
    wrote_header: bool,
    lines_written: u64,
    buffer: Vec<u8>,
    file: Option<FileState>,
}

impl std::fmt::Debug for PoseWriter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PoseWriter")
            .field("destination", &self.destination)
            .field("format", &self.format)
            .field("lines_written", &self.lines_written)
            .field("file", &self.file)
            .finish()
    }
}

impl PoseWriter {
    /// A writer to `path` (created or truncated), or stdout for `None` or `-`.
    pub fn create(path: Option<&Path>, format: PoseFormat) -> Result<Self, Error> {
        Self::open(path, format, &SinkOptions::default())
    }

    /// A writer to `path`, or stdout for `None` or `-`, opened as `options`
    /// say; appending or rotating needs a file.
    pub fn open(
        path: Option<&Path>,
        format: PoseFormat,
        options: &SinkOptions,
    ) -> Result<Self, Error> {
        let path = match path {
            Some(p) if p != Path::new("-") => p,
            _ => {
                if options.append || options.rotate.is_some() {
                    return Err(Error::Sink {
                        destination: "stdout".into(),
                        source: io::Error::new(
                            io::ErrorKind::InvalidInput,
                            "appending and rotating need a file, not stdout",
                        ),
                    });
                }
                return Ok(Self::new(Box::new(io::stdout()), "stdout".into(), format));
            }
        };
        let destination = path.display().to_string();
        let error = |source| Error::Sink { destination: destination.clone(), source };
        let file = if options.append {
            OpenOptions::new().append(true).create(true).open(path).map_err(error)?
        } else {
            File::create(path).map_err(error)?
        };
        let bytes = file.metadata().map_err(error)?.len();
        let mut writer = Self::new(Box::new(file), destination.clone(), format);
        if format == PoseFormat::Csv && bytes > 0 {
            check_csv_header(path).map_err(error)?;
            writer.wrote_header = true;
        }
        writer.file = Some(FileState {
            path: path.to_path_buf(),
            rotate: options.rotate,
            bytes,
            holds_lines: bytes > 0,
            opened: Instant::now(),
            last_stamp_ms: 0,
            rotations: 0,
        });
        Ok(writer)
    }

    /// A writer to any `Write`, named `destination` in errors.
    pub fn new(out: Box<dyn Write + Send>, destination: String, format: PoseFormat) -> Self {
        Self {
            taps: Vec::new(),
            out,
            destination,
            format,
            wrote_header: false,
            lines_written: 0,
            buffer: Vec::new(),
            file: None,
        }
    }

    /// The format for a path by its extension: `.csv` is CSV, all else JSON lines.
    pub fn format_for(path: Option<&PathBuf>) -> PoseFormat {
        match path.and_then(|p| p.extension()).and_then(|e| e.to_str()) {
            Some(ext) if ext.eq_ignore_ascii_case("csv") => PoseFormat::Csv,
            _ => PoseFormat::JsonLines,
        }
    }

    /// Hands every frame set's lines, once written, to `tap` too.
    pub fn add_tap(&mut self, tap: Box<dyn PoseTap>) {
        self.taps.push(tap);
    }

    /// Lines written so far.
    pub fn lines_written(&self) -> u64 {
        self.lines_written
    }

    /// Files closed and renamed by rotation so far.
    pub fn rotations(&self) -> u64 {
        self.file.as_ref().map_or(0, |f| f.rotations)
    }

    /// Writes one frame set's lines in one piece and flushes; first
    /// rotates the file if it is due and there are lines to write.
    pub fn write_frame_set(&mut self, lines: &[PoseLine]) -> Result<(), Error> {
        if !lines.is_empty() && self.rotation_due() {
            self.rotate()?;
        }
        let mut buffer = std::mem::take(&mut self.buffer);
        buffer.clear();
        let encoded = self.encode(lines, &mut buffer);
        let result = encoded
            .and_then(|()| self.out.write_all(&buffer))
            .and_then(|()| self.out.flush())
            .map_err(|e| self.error(e));
        if result.is_ok() {
            self.lines_written += lines.len() as u64;
            if let Some(file) = &mut self.file {
                file.bytes += buffer.len() as u64;
                file.holds_lines |= !lines.is_empty();
            }
        }
        self.buffer = buffer;
        if result.is_ok() {
            for tap in &mut self.taps {
                tap.frame_set(lines);
            }
        }
        result
    }

    /// One frame set's lines (and the CSV header, once per file) as bytes.
    fn encode(&mut self, lines: &[PoseLine], buffer: &mut Vec<u8>) -> io::Result<()> {
        match self.format {
            PoseFormat::JsonLines => {
                for line in lines {
                    serde_json::to_writer(&mut *buffer, line).map_err(io::Error::other)?;
                    buffer.push(b'\n');
                }
            }
            PoseFormat::Csv => {
                let mut csv = csv::WriterBuilder::new()
                    .terminator(csv::Terminator::Any(b'\n'))
                    .from_writer(&mut *buffer);
                if !self.wrote_header {
                    csv.write_record(CSV_HEADER).map_err(io::Error::other)?;
                    self.wrote_header = true;
                }
                for line in lines {
                    csv.write_record(csv_fields(line)).map_err(io::Error::other)?;
                }
                csv.flush()?;
            }
        }
        Ok(())
    }

    fn rotation_due(&self) -> bool {
        let Some(file) = self.file.as_ref().filter(|f| f.holds_lines) else { return false };
        match file.rotate {
            None => false,
            Some(RotateLimit::Bytes(limit)) => file.bytes >= limit,
            Some(RotateLimit::Age(limit)) => file.opened.elapsed() >= limit,
        }
    }

    /// Closes the file, renames it to `<stem>.<UTC time>.<ext>` and opens a
    /// new, empty one of the original name.
    fn rotate(&mut self) -> Result<(), Error> {
        self.out.flush().map_err(|e| self.error(e))?;
        // Closed before the rename, as some systems will not rename an open file.
        self.out = Box::new(io::sink());
        let file = self.file.as_mut().expect("only file sinks rotate");
        let now_ms =
            SystemTime::now().duration_since(UNIX_EPOCH).map_or(0, |d| d.as_millis() as u64);
        let mut stamp_ms = now_ms.max(file.last_stamp_ms + 1);
        let mut target = rotated_path(&file.path, stamp_ms);
        while target.exists() {
            stamp_ms += 1;
            target = rotated_path(&file.path, stamp_ms);
        }
        let destination = self.destination.clone();
        let error = |source| Error::Sink { destination: destination.clone(), source };
        std::fs::rename(&file.path, &target).map_err(|e| {
            error(io::Error::new(e.kind(), format!("moving it to {}: {e}", target.display())))
        })?;
        let new_file = File::create(&file.path).map_err(error)?;
        tracing::info!("{}: rotated to {}", file.path.display(), target.display());
        file.last_stamp_ms = stamp_ms;
        file.bytes = 0;
        file.holds_lines = false;
        file.opened = Instant::now();
        file.rotations += 1;
        self.out = Box::new(new_file);
        self.wrote_header = false;
        Ok(())
    }

    fn error(&self, source: io::Error) -> Error {
        Error::Sink { destination: self.destination.clone(), source }
    }
}

/// A non-empty CSV file to append to must start with nadir's header.
fn check_csv_header(path: &Path) -> io::Result<()> {
    let mut start = Vec::new();
    File::open(path)?.take(256).read_to_end(&mut start)?;
    let expected = format!("{}\n", CSV_HEADER.join(","));
    if start.starts_with(expected.as_bytes()) {
        return Ok(());
    }
    let first_line =
        String::from_utf8_lossy(start.split(|&b| b == b'\n').next().unwrap_or(&[])).into_owned();
    Err(io::Error::new(
        io::ErrorKind::InvalidData,
        format!(
            "cannot append CSV: the file starts with {first_line:?}, not the header {:?}",
            CSV_HEADER.join(",")
        ),
    ))
}

/// The CSV fields of a line, numbers rounded as in its JSON line.
fn csv_fields(line: &PoseLine) -> [String; 11] {
    // Same rounding as the JSON line: reuse its serialisation of numbers.
    let value = serde_json::to_value(line).unwrap_or_default();
    let field = |name: &str| match &value[name] {
        serde_json::Value::Null => String::new(),
        serde_json::Value::String(s) => s.clone(),
        other => other.to_string(),
    };
    [
        field("t"),
        field("frame"),
        field("track"),
        field("id"),
        field("code"),
        field("x"),
        field("y"),
        field("heading"),
        line.cameras.join(";"),
        field("sigma"),
        field("coasting"),
    ]
}

/// `<stem>.<UTC time>.<ext>` beside `path`, e.g. `poses.20261214T103000.123Z.jsonl`.
fn rotated_path(path: &Path, stamp_ms: u64) -> PathBuf {
    let stem = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    let name = match path.extension() {
        Some(ext) => format!("{stem}.{}.{}", utc_stamp(stamp_ms), ext.to_string_lossy()),
        None => format!("{stem}.{}", utc_stamp(stamp_ms)),
    };
    path.with_file_name(name)
}

/// Milliseconds since the epoch as `YYYYMMDDTHHMMSS.mmmZ` (UTC): names
/// that sort in time order.
fn utc_stamp(ms: u64) -> String {
    let secs = ms / 1000;
    let (year, month, day) = civil_from_days((secs / 86_400) as i64);
    let in_day = secs % 86_400;
    format!(
        "{year:04}{month:02}{day:02}T{:02}{:02}{:02}.{:03}Z",
        in_day / 3600,
        in_day / 60 % 60,
        in_day % 60,
        ms % 1000
    )
}

/// Year, month, day of a day count since 1970-01-01 (proleptic Gregorian;
/// Howard Hinnant's `civil_from_days`).
fn civil_from_days(days: i64) -> (i64, u32, u32) {
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = (doy - (153 * mp + 2) / 5 + 1) as u32;
    let month = if mp < 10 { mp + 3 } else { mp - 9 } as u32;
    let year = yoe + era * 400 + i64::from(month <= 2);
    (year, month, day)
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
            sigma_m: 0.004_24,
            coasting: false,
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
            r#"{"t":12.366666,"frame":371,"track":4,"id":"amr-07","code":"RGB","x":1.234,"y":0.5671,"heading":1.2345,"cameras":["cam0","cam1"],"sigma":0.0042,"coasting":false}"#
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
            "t,frame,track,id,code,x,y,heading,cameras,sigma,coasting\n\
             12.366666,371,4,amr-07,RGB,1.234,0.5671,1.2345,cam0;cam1,0.0042,false\n\
             12.366666,371,5,,,1.234,0.5671,,cam0;cam1,0.0042,false\n"
        );
    }

    #[test]
    fn csv_quotes_ids_with_commas_and_quotes_and_reads_back() {
        let shared = Shared::default();
        let mut writer = PoseWriter::new(Box::new(shared.clone()), "test".into(), PoseFormat::Csv);
        let mut odd = line(4, Some("amr,01"));
        odd.code = Some("say \"RGB\"".into());
        odd.cameras = vec!["cam,0".into(), "cam 1".into()];
        writer.write_frame_set(&[odd, line(5, Some("amr\n02"))]).unwrap();
        let text = String::from_utf8(shared.0.lock().unwrap().clone()).unwrap();
        assert!(text.contains(r#","amr,01","say ""RGB""","#), "{text}");
        let mut reader = csv::Reader::from_reader(text.as_bytes());
        assert_eq!(reader.headers().unwrap(), CSV_HEADER.as_slice());
        let records: Vec<csv::StringRecord> = reader.records().map(Result::unwrap).collect();
        assert_eq!(records.len(), 2);
        assert!(records.iter().all(|r| r.len() == 11), "{records:?}");
        assert_eq!(&records[0][3], "amr,01");
        assert_eq!(&records[0][4], "say \"RGB\"");
        assert_eq!(&records[0][8], "cam,0;cam 1");
        assert_eq!(&records[1][3], "amr\n02");
    }

    macro_rules! rotate_limit {
        ($text:expr, $expected:expr) => {
            assert_eq!($text.parse::<RotateLimit>().ok(), $expected, "{:?}", $text)
        };
    }

    #[test]
    fn rotate_limits_parse_sizes_and_durations() {
        use RotateLimit::{Age, Bytes};
        rotate_limit!("100MB", Some(Bytes(100_000_000)));
        rotate_limit!("1GiB", Some(Bytes(1 << 30)));
        rotate_limit!("1.5 kb", Some(Bytes(1500)));
        rotate_limit!("512KiB", Some(Bytes(512 * 1024)));
        rotate_limit!("2TB", Some(Bytes(2_000_000_000_000)));
        rotate_limit!("10B", Some(Bytes(10)));
        rotate_limit!("10min", Some(Age(Duration::from_secs(600))));
        rotate_limit!("1h", Some(Age(Duration::from_secs(3600))));
        rotate_limit!("30s", Some(Age(Duration::from_secs(30))));
        rotate_limit!("1d", Some(Age(Duration::from_secs(86_400))));
        rotate_limit!("0.5H", Some(Age(Duration::from_secs(1800))));
        rotate_limit!("10", None);
        rotate_limit!("0MB", None);
        rotate_limit!("0s", None);
        rotate_limit!("-1MB", None);
        rotate_limit!("MB", None);
        rotate_limit!("10m", None);
        rotate_limit!("1.2.3GB", None);
        rotate_limit!("", None);
        let err = "10 parsecs".parse::<RotateLimit>().unwrap_err();
        assert!(err.to_string().contains("\"10 parsecs\""), "{err}");
    }

    #[test]
    fn utc_stamps_are_calendar_dates() {
        assert_eq!(utc_stamp(0), "19700101T000000.000Z");
        assert_eq!(utc_stamp(951_782_400_000), "20000229T000000.000Z");
        assert_eq!(utc_stamp(1_700_000_000_123), "20231114T221320.123Z");
        assert_eq!(utc_stamp(4_102_444_799_999), "20991231T235959.999Z");
        assert_eq!(
            rotated_path(Path::new("/x/poses.csv"), 0),
            Path::new("/x/poses.19700101T000000.000Z.csv")
        );
        assert_eq!(rotated_path(Path::new("poses"), 0), Path::new("poses.19700101T000000.000Z"));
    }

    /// A fresh folder for a test's files.
    fn temp_dir(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("nadir-sink-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    /// The folder's file names, sorted, and their contents.
    fn files(dir: &Path) -> Vec<(String, String)> {
        let mut files: Vec<(String, String)> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| {
                let path = e.unwrap().path();
                let name = path.file_name().unwrap().to_string_lossy().into_owned();
                (name, std::fs::read_to_string(&path).unwrap())
            })
            .collect();
        files.sort();
        files
    }

    /// Frame set `k`: two lines of frame `k`.
    fn frame_set(k: u64) -> Vec<PoseLine> {
        [line(1, Some("amr-01")), line(2, Some("amr-02"))]
            .map(|l| PoseLine { frame: k, ..l })
            .to_vec()
    }

    #[test]
    fn append_continues_a_file_and_csv_writes_its_header_only_into_an_empty_one() {
        let dir = temp_dir("append");
        let append = SinkOptions { append: true, rotate: None };
        for (name, format) in [("p.jsonl", PoseFormat::JsonLines), ("p.csv", PoseFormat::Csv)] {
            let path = dir.join(name);
            for k in 0..2 {
                let mut writer = PoseWriter::open(Some(&path), format, &append).unwrap();
                writer.write_frame_set(&frame_set(k)).unwrap();
            }
            let text = std::fs::read_to_string(&path).unwrap();
            let headers = text.lines().filter(|l| l.starts_with("t,frame")).count();
            assert_eq!(headers, usize::from(format == PoseFormat::Csv), "{text}");
            assert_eq!(text.lines().count(), 4 + headers, "{text}");
            // Without --append the file starts again.
            let mut writer = PoseWriter::create(Some(&path), format).unwrap();
            writer.write_frame_set(&frame_set(7)).unwrap();
            let text = std::fs::read_to_string(&path).unwrap();
            assert_eq!(text.lines().count(), 2 + headers, "{text}");
        }
        // An empty file gets the header; a file of something else is refused, by name.
        let empty = dir.join("empty.csv");
        std::fs::write(&empty, "").unwrap();
        let mut writer = PoseWriter::open(Some(&empty), PoseFormat::Csv, &append).unwrap();
        writer.write_frame_set(&frame_set(0)).unwrap();
        assert!(std::fs::read_to_string(&empty).unwrap().starts_with("t,frame,track,"));
        let other = dir.join("other.csv");
        std::fs::write(&other, "a,b\n1,2\n").unwrap();
        let err = PoseWriter::open(Some(&other), PoseFormat::Csv, &append).unwrap_err();
        assert!(err.to_string().contains("other.csv") && err.to_string().contains("a,b"), "{err}");
        assert_eq!(std::fs::read_to_string(&other).unwrap(), "a,b\n1,2\n");
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn rotation_by_size_closes_files_between_frame_sets() {
        for format in [PoseFormat::JsonLines, PoseFormat::Csv] {
            let dir = temp_dir(&format!("rotate-size-{format:?}"));
            let path = dir.join(if format == PoseFormat::Csv { "p.csv" } else { "p.jsonl" });
            // Whole: the same sets unrotated.
            let whole_path = dir.join("whole");
            let mut whole = PoseWriter::create(Some(&whole_path), format).unwrap();
            let options = SinkOptions { append: false, rotate: Some(RotateLimit::Bytes(300)) };
            let mut writer = PoseWriter::open(Some(&path), format, &options).unwrap();
            for k in 0..10 {
                writer.write_frame_set(&frame_set(k)).unwrap();
                // An empty set neither rotates nor writes.
                writer.write_frame_set(&[]).unwrap();
                whole.write_frame_set(&frame_set(k)).unwrap();
            }
            let whole_text = std::fs::read_to_string(&whole_path).unwrap();
            std::fs::remove_file(&whole_path).unwrap();
            let files = files(&dir);
            assert!(files.len() >= 3, "{files:?}");
            assert_eq!(writer.rotations(), files.len() as u64 - 1);
            // The rotated files sort in time order before the current one.
            let (current, rotated) = files.split_last().unwrap();
            assert_eq!(current.0, path.file_name().unwrap().to_str().unwrap());
            let mut joined = String::new();
            for (name, text) in rotated.iter().chain([current]) {
                let stem_ext = name.starts_with("p.") && name.ends_with(&current.0[1..]);
                assert!(stem_ext, "{name}");
                let mut body = text.as_str();
                if format == PoseFormat::Csv {
                    body = body
                        .strip_prefix("t,frame,track,id,code,x,y,heading,cameras,sigma,coasting\n")
                        .unwrap();
                    if joined.is_empty() {
                        joined
                            .push_str("t,frame,track,id,code,x,y,heading,cameras,sigma,coasting\n");
                    }
                }
                // Whole frame sets: an even number of lines, two per frame.
                let frames: Vec<&str> = body.lines().collect();
                assert!(!frames.is_empty() && frames.len().is_multiple_of(2), "{name}: {text}");
                // Each rotated file passed the limit only with its last set.
                if name != &current.0 {
                    let last_set: usize =
                        frames[frames.len() - 2..].iter().map(|l| l.len() + 1).sum();
                    assert!(
                        text.len() >= 300 && text.len() - last_set < 300,
                        "{name}: {}",
                        text.len()
                    );
                }
                joined.push_str(body);
            }
            assert_eq!(joined, whole_text);
            std::fs::remove_dir_all(&dir).ok();
        }
    }

    #[test]
    fn rotation_by_age_and_appending_to_a_rotating_file() {
        let dir = temp_dir("rotate-age");
        let path = dir.join("p.csv");
        let age = SinkOptions {
            append: false,
            rotate: Some(RotateLimit::Age(Duration::from_millis(20))),
        };
        let mut writer = PoseWriter::open(Some(&path), PoseFormat::Csv, &age).unwrap();
        writer.write_frame_set(&frame_set(0)).unwrap();
        writer.write_frame_set(&frame_set(1)).unwrap();
        assert_eq!(writer.rotations(), 0);
        std::thread::sleep(Duration::from_millis(30));
        writer.write_frame_set(&frame_set(2)).unwrap();
        assert_eq!(writer.rotations(), 1);
        drop(writer);
        let files = files(&dir);
        assert_eq!(files.len(), 2, "{files:?}");
        assert_eq!(files[0].1.lines().count(), 5, "{}", files[0].1);
        assert_eq!(files[1].1.lines().count(), 3, "{}", files[1].1);
        assert!(files.iter().all(|(_, text)| text.starts_with("t,frame,")));
        // Appending: what the file holds counts toward the size limit.
        let size = SinkOptions { append: true, rotate: Some(RotateLimit::Bytes(100)) };
        let mut writer = PoseWriter::open(Some(&path), PoseFormat::Csv, &size).unwrap();
        writer.write_frame_set(&frame_set(3)).unwrap();
        assert_eq!(writer.rotations(), 1);
        assert_eq!(std::fs::read_to_string(&path).unwrap().lines().count(), 3);
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn stdout_neither_appends_nor_rotates() {
        let rotate = SinkOptions { append: false, rotate: Some(RotateLimit::Bytes(10)) };
        let append = SinkOptions { append: true, rotate: None };
        for options in [rotate, append] {
            let err = PoseWriter::open(None, PoseFormat::JsonLines, &options).unwrap_err();
            assert!(err.to_string().contains("stdout"), "{err}");
            let err =
                PoseWriter::open(Some(Path::new("-")), PoseFormat::Csv, &options).unwrap_err();
            assert!(err.to_string().contains("need a file"), "{err}");
        }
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
