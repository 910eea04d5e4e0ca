//! The observation wire format: one camera frame's blob table with what a
//! tracker elsewhere needs to use it (the camera's name and image size, its
//! own capture time, a sequence number, the format version), encoded with
//! postcard (serde, varint integers). The same messages make a record file
//! (`nadir run --record`, `nadir replay`): a header, then each message
//! after its length.
//!
//! A message that does not decode, or says another version, is refused
//! with a reason ([`decode`]); readers count and drop it.
//!
//! ```
//! use nadir_pipeline::wire::{decode, encode, Observation, WIRE_VERSION};
//! use nadir_tracking::BlobTable;
//! let table = BlobTable {
//!     camera: 1, cell_size_px: 2, width_cells: 640, height_cells: 360,
//!     blobs: vec![], capture_t_s: Some(0.5), tags: vec![],
//! };
//! let message = Observation::of_table(&table, "cam1", (1280, 720), 15, 7, 0.5);
//! let bytes = encode(&message);
//! assert_eq!(decode(&bytes).unwrap(), message);
//! assert_eq!(message.version, WIRE_VERSION);
//! ```

use std::io::{Read, Write};
use std::path::{Path, PathBuf};

use nadir_tracking::{Blob, BlobTable, TagSighting};
use serde::{Deserialize, Serialize};

use crate::error::Error;

/// The format's version: the first field of every message.
/// 3: blobs carry sub-cell moments (`Blob::fine`).
/// 4: the frame's printed tags (`tags`).
pub const WIRE_VERSION: u16 = 4;

/// A record file's first bytes, then the version (u16, little-endian).
pub const RECORD_MAGIC: &[u8; 8] = b"NADIROBS";

/// The largest message a reader takes, bytes (a 720p frame's table is a
/// few hundred bytes; this bounds what a corrupt length can ask for).
pub const MAX_MESSAGE_BYTES: usize = 16 << 20;

/// One camera frame's observations.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Observation {
    /// [`WIRE_VERSION`] of the writer; first, so that any version decodes it.
    pub version: u16,
    /// The camera's name in the rig.
    pub camera: String,
    /// Its index in the rig.
    pub camera_index: u32,
    /// Image width and height, pixels.
    pub image_size: (u32, u32),
    /// The camera's declared frame rate, frames per second (0 when its
    /// source declares none): a fuse node's frame sets follow the fastest.
    pub frame_rate_hz: f32,
    /// The camera's frame sequence number (its tables in order, from 0).
    pub sequence: u64,
    /// When the camera took the frame, seconds on the run's clock (its own
    /// timestamp, `time_offset_s` added).
    pub capture_t_s: f64,
    /// The frame set it was tracked in, and that set's time: a record's
    /// replay groups by them.
    pub frame_set: u64,
    /// See `frame_set`.
    pub set_t_s: f64,
    /// Luma pixels per cell side.
    pub cell_size_px: u32,
    /// The cell grid's width and height.
    pub grid_cells: (u32, u32),
    /// The blobs.
    pub blobs: Vec<Blob>,
    /// The printed tags decoded in the frame.
    pub tags: Vec<TagSighting>,
}

impl Observation {
    /// The message of `table`, camera `camera` of `image_size`, its
    /// `sequence`-th table, tracked in frame set `frame_set` at `set_t_s`
    /// (its capture time, the set's if the table has none).
    pub fn of_table(
        table: &BlobTable,
        camera: &str,
        image_size: (u32, u32),
        sequence: u64,
        frame_set: u64,
        set_t_s: f64,
    ) -> Self {
        Self {
            version: WIRE_VERSION,
            camera: camera.to_string(),
            camera_index: table.camera as u32,
            image_size,
            frame_rate_hz: 0.0,
            sequence,
            capture_t_s: table.capture_t_s.unwrap_or(set_t_s),
            frame_set,
            set_t_s,
            cell_size_px: table.cell_size_px,
            grid_cells: (table.width_cells, table.height_cells),
            blobs: table.blobs.clone(),
            tags: table.tags.clone(),
        }
    }

    /// The tracker's table of this message.
    pub fn to_table(&self) -> BlobTable {
        BlobTable {
            camera: self.camera_index as usize,
            cell_size_px: self.cell_size_px,
            width_cells: self.grid_cells.0,
            height_cells: self.grid_cells.1,
            blobs: self.blobs.clone(),
            capture_t_s: Some(self.capture_t_s),
            tags: self.tags.clone(),
        }
    }
}

/// Where a pipeline hands every tracked table's message (an edge node's
/// publisher), besides a record file.
pub trait ObservationSink: Send + std::fmt::Debug {
    /// Takes one message; an error ends the run (a sink that only logs
    /// and counts its failures returns `Ok`).
    fn send(&mut self, message: &Observation) -> Result<(), Error>;
}

/// The bytes of one message.
pub fn encode(message: &Observation) -> Vec<u8> {
    // Serialising into a Vec cannot fail: every field is plain data.
    postcard::to_stdvec(message).unwrap_or_default()
}

/// One message back, or why not: malformed, or of another version.
pub fn decode(bytes: &[u8]) -> Result<Observation, String> {
    let (version, _) = postcard::take_from_bytes::<u16>(bytes)
        .map_err(|e| format!("not an observation message: {e}"))?;
    if version != WIRE_VERSION {
        return Err(format!("observation format {version}, this build reads {WIRE_VERSION}"));
    }
    let message: Observation =
        postcard::from_bytes(bytes).map_err(|e| format!("a malformed observation: {e}"))?;
    message.check()?;
    Ok(message)
}

impl Observation {
    /// Whether the message could come from a camera: finite times, a
    /// plausible frame rate, a grid that covers its image, blobs inside it
    /// (a table the tracker would refuse, and stop for, never gets in).
    pub fn check(&self) -> Result<(), String> {
        if !(self.capture_t_s.is_finite() && self.set_t_s.is_finite()) {
            return Err("an observation with a time that is not finite".into());
        }
        let rate = self.frame_rate_hz;
        if !(rate == 0.0 || (1.0..=1000.0).contains(&rate)) {
            return Err(format!("a frame rate of {rate} Hz (0, or 1 to 1000)"));
        }
        let table = self.to_table();
        table.check()?;
        let (width, height) = self.image_size;
        let cell = self.cell_size_px;
        if (width.div_ceil(cell), height.div_ceil(cell)) != self.grid_cells {
            return Err(format!(
                "a grid of {}x{} cells of {cell} px for a {width}x{height} image",
                self.grid_cells.0, self.grid_cells.1
            ));
        }
        Ok(())
    }
}

/// Writes a record file: the header, then each message after its length
/// (u32, little-endian).
pub struct RecordWriter {
    path: PathBuf,
    out: std::io::BufWriter<std::fs::File>,
    messages: u64,
    bytes: u64,
}

impl std::fmt::Debug for RecordWriter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RecordWriter").field("path", &self.path).finish()
    }
}

impl RecordWriter {
    /// Creates (or truncates) `path` and writes the header.
    pub fn create(path: &Path) -> Result<Self, Error> {
        let io = |source| Error::Io { path: path.to_path_buf(), source };
        let file = std::fs::File::create(path).map_err(io)?;
        let mut out = std::io::BufWriter::new(file);
        out.write_all(RECORD_MAGIC).map_err(io)?;
        out.write_all(&WIRE_VERSION.to_le_bytes()).map_err(io)?;
        Ok(Self { path: path.to_path_buf(), out, messages: 0, bytes: 0 })
    }

    /// Appends one message.
    pub fn write(&mut self, message: &Observation) -> Result<(), Error> {
        let bytes = encode(message);
        let io = |source| Error::Io { path: self.path.clone(), source };
        self.out.write_all(&(bytes.len() as u32).to_le_bytes()).map_err(io)?;
        self.out.write_all(&bytes).map_err(io)?;
        self.messages += 1;
        self.bytes += bytes.len() as u64;
        Ok(())
    }

    /// Messages written, and their bytes (lengths not counted).
    pub fn written(&self) -> (u64, u64) {
        (self.messages, self.bytes)
    }

    /// Flushes the file: call at the end (the summary's numbers are then on
    /// disk).
    pub fn finish(mut self) -> Result<(u64, u64), Error> {
        self.out.flush().map_err(|source| Error::Io { path: self.path.clone(), source })?;
        Ok((self.messages, self.bytes))
    }
}

/// Reads a record file's messages in order; malformed ones and ones of
/// another version are counted ([`RecordReader::dropped`]) and skipped,
/// and a truncated last message ends the file (counted too).
pub struct RecordReader<R: Read> {
    input: R,
    dropped: u64,
    /// The reason of the first dropped message, for the log.
    first_drop: Option<String>,
}

impl RecordReader<std::io::BufReader<std::fs::File>> {
    /// Opens `path` and checks its header.
    pub fn open(path: &Path) -> Result<Self, Error> {
        let file = std::fs::File::open(path)
            .map_err(|source| Error::Io { path: path.to_path_buf(), source })?;
        Self::new(std::io::BufReader::new(file)).map_err(|reason| Error::Io {
            path: path.to_path_buf(),
            source: std::io::Error::new(std::io::ErrorKind::InvalidData, reason),
        })
    }
}

impl<R: Read> RecordReader<R> {
    /// A reader of `input`, its header checked.
    pub fn new(mut input: R) -> Result<Self, String> {
        let mut header = [0u8; 10];
        input.read_exact(&mut header).map_err(|_| "not a nadir record: too short".to_string())?;
        if &header[..8] != RECORD_MAGIC {
            return Err("not a nadir record (no NADIROBS header)".into());
        }
        let version = u16::from_le_bytes([header[8], header[9]]);
        if version != WIRE_VERSION {
            return Err(format!("record format {version}, this build reads {WIRE_VERSION}"));
        }
        Ok(Self { input, dropped: 0, first_drop: None })
    }

    /// Messages dropped so far, and the first one's reason.
    pub fn dropped(&self) -> (u64, Option<&str>) {
        (self.dropped, self.first_drop.as_deref())
    }

    fn drop_one(&mut self, reason: String) {
        self.dropped += 1;
        self.first_drop.get_or_insert(reason);
    }
}

impl<R: Read> Iterator for RecordReader<R> {
    type Item = Observation;

    fn next(&mut self) -> Option<Observation> {
        loop {
            let mut length = [0u8; 4];
            match self.input.read_exact(&mut length) {
                Ok(()) => {}
                Err(e) if e.kind() == std::io::ErrorKind::UnexpectedEof => return None,
                Err(e) => {
                    self.drop_one(format!("reading the record: {e}"));
                    return None;
                }
            }
            let length = u32::from_le_bytes(length) as usize;
            if length > MAX_MESSAGE_BYTES {
                // A corrupt length: nothing after it can be trusted.
                self.drop_one(format!("a message of {length} bytes"));
                return None;
            }
            let mut bytes = vec![0u8; length];
            if self.input.read_exact(&mut bytes).is_err() {
                self.drop_one("a truncated last message".into());
                return None;
            }
            match decode(&bytes) {
                Ok(message) => return Some(message),
                Err(reason) => self.drop_one(reason),
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use nadir_stitching::rig::Colour;
    use nadir_tracking::CellBox;

    use super::*;

    fn message(sequence: u64) -> Observation {
        let blob = Blob {
            class: Colour::Red,
            area_px: 400,
            m00: 100,
            m10: 5050,
            m01: 2020,
            m20: 300_000,
            m11: 100_000,
            m02: 50_000,
            bbox: CellBox { min_i: 40, min_j: 15, max_i: 60, max_j: 25 },
            fine: Default::default(),
        };
        let table = BlobTable {
            camera: 2,
            cell_size_px: 2,
            width_cells: 640,
            height_cells: 360,
            blobs: vec![blob; 3],
            capture_t_s: Some(1.25),
            tags: Vec::new(),
        };
        Observation::of_table(&table, "cam2", (1280, 720), sequence, 37, 1.2667)
    }

    #[test]
    fn a_message_round_trips_compactly_and_its_table_is_the_tracker_s() {
        let m = message(9);
        let bytes = encode(&m);
        assert_eq!(decode(&bytes).unwrap(), m);
        // Varints: three blobs in well under their 116 bytes each of u32/u64.
        assert!(bytes.len() < 140, "{} bytes", bytes.len());
        let table = m.to_table();
        assert_eq!((table.camera, table.capture_t_s, table.blobs.len()), (2, Some(1.25), 3));
    }

    #[test]
    fn malformed_or_other_version_messages_are_refused_not_a_panic() {
        let good = encode(&message(1));
        let mut other = message(1);
        other.version = 9;
        let err = decode(&encode(&other)).unwrap_err();
        assert!(err.contains("format 9"), "{err}");
        assert!(decode(&[]).is_err());
        assert!(decode(&good[..good.len() / 2]).is_err());
        // Every truncation and every flipped byte: an error or a message,
        // never a panic.
        for cut in 0..good.len() {
            let _ = decode(&good[..cut]);
        }
        for i in 0..good.len() {
            let mut bad = good.clone();
            bad[i] ^= 0xa5;
            let _ = decode(&bad);
        }
    }

    #[test]
    fn impossible_tables_and_rates_are_refused_at_decoding() {
        let good = message(3);
        assert_eq!(good.check(), Ok(()));
        let mut outside = good.clone();
        outside.blobs[0].bbox.max_i = 700; // the grid is 640 cells wide
        let mut grid = good.clone();
        grid.grid_cells = (100, 100);
        let mut rate = good.clone();
        rate.frame_rate_hz = f32::INFINITY;
        let mut empty = good.clone();
        empty.blobs[1].m00 = 0;
        for (bad, says) in [
            (outside, "blob 0"),
            (grid, "grid of 100x100"),
            (rate, "frame rate"),
            (empty, "blob 1"),
        ] {
            let err = decode(&encode(&bad)).unwrap_err();
            assert!(err.contains(says), "{err}");
        }
    }

    #[test]
    fn a_record_reads_back_counting_what_it_drops() {
        let mut bytes = Vec::new();
        bytes.extend_from_slice(RECORD_MAGIC);
        bytes.extend_from_slice(&WIRE_VERSION.to_le_bytes());
        let push = |bytes: &mut Vec<u8>, payload: &[u8]| {
            bytes.extend_from_slice(&(payload.len() as u32).to_le_bytes());
            bytes.extend_from_slice(payload);
        };
        push(&mut bytes, &encode(&message(0)));
        push(&mut bytes, b"garbage");
        push(&mut bytes, &encode(&message(1)));
        // A last message cut short.
        let last = encode(&message(2));
        bytes.extend_from_slice(&(last.len() as u32).to_le_bytes());
        bytes.extend_from_slice(&last[..3]);
        let mut reader = RecordReader::new(bytes.as_slice()).unwrap();
        let read: Vec<u64> = reader.by_ref().map(|m| m.sequence).collect();
        assert_eq!(read, [0, 1]);
        assert_eq!(reader.dropped().0, 2);
        assert!(RecordReader::new(&b"NADIRVID\x01\x00"[..]).is_err());
    }
}
