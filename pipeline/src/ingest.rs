//! Video in: one camera's source through FFmpeg, frames handed on as the
//! decoder's own yuv420p planes.
//!
//! Files, `rtsp://` URLs (TCP transport, socket timeout), V4L2 devices
//! (`/dev/videoN`, FFmpeg's video4linux2 input) and anything else FFmpeg
//! opens by name. Timestamps come from each frame's PTS in seconds
//! of stream time. yuv420p and yuvj420p (MJPEG webcams' full range) frames
//! pass through untouched; streams in another pixel format (a webcam's
//! YUYV) are converted once per frame with swscale. Each frame says the
//! colour matrix and range its stream reports ([`DecodedFrame::colour`]),
//! which select the colour table (markers.md, Palette).

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

use ffmpeg::{codec, decoder, format, frame, media, software::scaling, Dictionary, Rational};
use ffmpeg_next as ffmpeg;

use nadir_stitching::rig::redact_credentials;

use crate::error::Error;
use crate::frame::YuvFrame;
use crate::video::encode::init_ffmpeg;
use crate::video::yuv::{ColourMatrix, ColourRange, ColourStandard};

/// How to open and decode a source.
#[derive(Debug, Clone)]
pub struct SourceOptions {
    /// Decoder threads (0 = FFmpeg's choice). One per camera keeps many
    /// cameras from oversubscribing the cores.
    pub decoder_threads: usize,
    /// Skip H.264's deblocking filter (the default): the decoder runs about
    /// 1.7 times faster, and detection loses nothing measurable (the default
    /// scene: recall 99.97 % either way, mean error 0.34 cm against 0.33 cm).
    pub skip_loop_filter: bool,
    /// Socket timeout of network sources, for connecting and for each
    /// read: a camera that goes silent for longer fails (and a live camera
    /// of the runner reconnects).
    pub network_timeout: Duration,
    /// When set to true, FFmpeg gives up a blocking open or read at once
    /// (a stop request must not wait out a silent camera's timeout).
    pub interrupt: Option<Arc<AtomicBool>>,
}

impl Default for SourceOptions {
    fn default() -> Self {
        Self {
            decoder_threads: 1,
            skip_loop_filter: true,
            network_timeout: Duration::from_secs(5),
            interrupt: None,
        }
    }
}

/// A decoded frame, owned (FFmpeg's buffer), in yuv420p layout (or
/// yuvj420p, the same planes in full range).
pub struct DecodedFrame {
    /// Stream time, seconds from the stream's start.
    pub t_s: f64,
    /// Index of the frame in its stream, from 0.
    pub index: u64,
    /// What its stream says its YUV means (BT.601 limited range where it
    /// says nothing); a rig's per-camera override is applied by the caller.
    pub colour: ColourStandard,
    frame: frame::Video,
}

impl std::fmt::Debug for DecodedFrame {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("DecodedFrame")
            .field("t_s", &self.t_s)
            .field("index", &self.index)
            .field("width", &self.frame.width())
            .field("height", &self.frame.height())
            .finish()
    }
}

impl DecodedFrame {
    /// The decoder's width and height, in pixels (the planes handed on
    /// by [`DecodedFrame::as_yuv`] drop an odd last column or row).
    pub fn size(&self) -> (u32, u32) {
        (self.frame.width(), self.frame.height())
    }

    /// The planes as a borrowed [`YuvFrame`], without copying.
    pub fn as_yuv(&self) -> YuvFrame<'_> {
        YuvFrame {
            width: self.frame.width() & !1,
            height: self.frame.height() & !1,
            y: self.frame.data(0),
            y_stride: self.frame.stride(0),
            u: self.frame.data(1),
            v: self.frame.data(2),
            uv_stride: self.frame.stride(1),
        }
    }
}

/// One camera's open source.
pub struct VideoSource {
    camera: String,
    source_name: String,
    input: format::context::Input,
    decoder: decoder::Video,
    stream_index: usize,
    time_base: Rational,
    start_pts: Option<i64>,
    /// A regular file's time origin, seconds of its PTS: its stream's
    /// start, or a rig-wide one ([`VideoSource::set_origin_s`]).
    file_origin_s: Option<f64>,
    scaler: Option<(scaling::Context, format::Pixel, u32, u32)>,
    /// Whether an unsupported colour matrix was logged.
    warned_matrix: bool,
    decoded: frame::Video,
    delivered: u64,
    draining: bool,
    finished: bool,
    /// Frames the container declares (files), to tell a truncated file's
    /// end from a whole one's.
    declared_frames: Option<u64>,
    /// A regular file (not a URL, device or FIFO): its end may come early.
    regular_file: bool,
    /// Why reading broke off before the end, if it did.
    broke_off: Option<String>,
    /// For a stream without timestamps (a raw H.264 elementary stream):
    /// the frame rate its frames are stamped from.
    stamp_fps: Option<f64>,
}

impl std::fmt::Debug for VideoSource {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("VideoSource")
            .field("camera", &self.camera)
            .field("source", &self.source_name)
            .field("delivered", &self.delivered)
            .finish()
    }
}

// SAFETY: the FFmpeg contexts are owned exclusively by this value and used
// from one thread at a time; FFmpeg allows a context to move between threads.
unsafe impl Send for VideoSource {}

impl VideoSource {
    /// Opens `source_name` (file, URL, device) for camera `camera`.
    pub fn open(camera: &str, source_name: &str, options: &SourceOptions) -> Result<Self, Error> {
        init_ffmpeg();
        // Messages name the source without a URL's password.
        let shown_name = redact_credentials(source_name).into_owned();
        let open_error = |reason: String| Error::Open {
            camera: camera.to_string(),
            source_name: shown_name.clone(),
            reason,
        };
        let stream_error = |reason: String| Error::Stream {
            camera: camera.to_string(),
            source_name: shown_name.clone(),
            reason,
        };
        let mut dictionary = Dictionary::new();
        if source_name.starts_with("rtsp://") {
            dictionary.set("rtsp_transport", "tcp");
            dictionary.set("timeout", &options.network_timeout.as_micros().to_string());
            // Probe 0.5 s of stream, not FFmpeg's 5 s: a (re)connection
            // starts delivering sooner (measured on the test server: 0.8 s
            // instead of 1.7 s to the first frame); the frame rate still
            // comes from the SDP or those 0.5 s.
            dictionary.set("analyzeduration", "500000");
        } else if source_name.contains("://") {
            dictionary.set("rw_timeout", &options.network_timeout.as_micros().to_string());
        }
        let is_path = !source_name.contains("://");
        if is_path && !std::path::Path::new(source_name).exists() {
            return Err(open_error("no such file".into()));
        }
        // A path that exists is a file, even if its name has a colon
        // ("cam0:a.mp4" would be taken for protocol "cam0").
        let ffmpeg_name =
            if is_path { format!("file:{source_name}") } else { source_name.to_string() };
        let input = if source_name.starts_with("/dev/") {
            open_device(source_name, dictionary).map_err(open_error)?
        } else if let Some(interrupt) = options.interrupt.clone() {
            let interrupted = move || interrupt.load(Ordering::Relaxed);
            format::input_with_interrupt_and_dictionary(&ffmpeg_name, interrupted, dictionary)
                .map_err(|e| open_error(e.to_string()))?
        } else {
            format::input_with_dictionary(&ffmpeg_name, dictionary)
                .map_err(|e| open_error(e.to_string()))?
        };
        let stream = input
            .streams()
            .best(media::Type::Video)
            .ok_or_else(|| stream_error("no video stream".into()))?;
        let stream_index = stream.index();
        let time_base = stream.time_base();
        let declared_frames = u64::try_from(stream.frames()).ok().filter(|&n| n > 0);
        // Only a regular file has an end that can come too soon.
        let regular_file = is_path && std::fs::metadata(source_name).is_ok_and(|m| m.is_file());
        // AV_NOPTS_VALUE (i64::MIN) when the container does not say.
        let start = stream.start_time();
        let file_origin_s = regular_file.then(|| {
            if start == i64::MIN {
                0.0
            } else {
                start as f64 * f64::from(time_base)
            }
        });
        let mut context = codec::context::Context::from_parameters(stream.parameters())
            .map_err(|e| stream_error(format!("unsupported codec parameters: {e}")))?;
        context.set_threading(codec::threading::Config {
            kind: codec::threading::Type::Frame,
            count: options.decoder_threads,
            safe: false,
        });
        let mut decoder = context.decoder();
        if options.skip_loop_filter {
            decoder.skip_loop_filter(codec::discard::Discard::All);
        }
        let decoder = decoder.video().map_err(|e| stream_error(format!("no decoder: {e}")))?;
        if let Some(reason) = colourless(decoder.format()) {
            return Err(stream_error(reason));
        }
        Ok(Self {
            camera: camera.to_string(),
            source_name: shown_name,
            input,
            decoder,
            stream_index,
            time_base,
            start_pts: None,
            file_origin_s,
            scaler: None,
            warned_matrix: false,
            decoded: frame::Video::empty(),
            delivered: 0,
            draining: false,
            finished: false,
            declared_frames: declared_frames.filter(|_| regular_file),
            regular_file,
            broke_off: None,
            stamp_fps: None,
        })
    }

    /// The camera's name.
    pub fn camera(&self) -> &str {
        &self.camera
    }

    /// A regular file's time origin: its stream's start, seconds of its
    /// PTS (`None` for live sources, which count from their first frame).
    pub fn origin_s(&self) -> Option<f64> {
        self.file_origin_s
    }

    /// Puts a regular file's frames on another origin (seconds of its
    /// PTS): files of one rig recorded on a common clock keep their offsets
    /// on the earliest file's origin. No effect on live sources.
    pub fn set_origin_s(&mut self, origin_s: f64) {
        if self.file_origin_s.is_some() {
            self.file_origin_s = Some(origin_s);
        }
    }

    /// Frames per second the container declares, if it does.
    pub fn declared_fps(&self) -> Option<f64> {
        let stream = self.input.stream(self.stream_index)?;
        let rate = stream.avg_frame_rate();
        (rate.numerator() > 0 && rate.denominator() > 0).then(|| f64::from(rate))
    }

    /// Frames delivered so far.
    pub fn frames_delivered(&self) -> u64 {
        self.delivered
    }

    /// The next frame, `Ok(None)` at the end of the stream. A file that
    /// breaks off mid-way (truncated, or corrupt past repair) delivers its
    /// last whole frame, then [`Error::Truncated`] once, then
    /// `Ok(None)`.
    pub fn next_frame(&mut self) -> Result<Option<DecodedFrame>, Error> {
        loop {
            if self.finished {
                return Ok(None);
            }
            match self.decoder.receive_frame(&mut self.decoded) {
                Ok(()) => return self.deliver().map(Some),
                Err(ffmpeg::Error::Eof) => {
                    self.finished = true;
                    return match self.truncation() {
                        Some(why) => Err(Error::Truncated {
                            camera: self.camera.clone(),
                            source_name: self.source_name.clone(),
                            frames: self.delivered,
                            why,
                        }),
                        None => Ok(None),
                    };
                }
                Err(ffmpeg::Error::Other { errno }) if errno == ffmpeg::error::EAGAIN => {}
                Err(e) => return Err(self.decode_error(e.to_string())),
            }
            if self.draining {
                // The decoder wants nothing more but has not said EOF yet.
                continue;
            }
            self.feed()?;
        }
    }

    fn feed(&mut self) -> Result<(), Error> {
        loop {
            let mut packet = ffmpeg::Packet::empty();
            match packet.read(&mut self.input) {
                Ok(()) => {
                    if packet.stream() != self.stream_index {
                        continue;
                    }
                    // Corrupt packets are skipped: the decoder conceals what
                    // it can and the next keyframe recovers.
                    if let Err(e) = self.decoder.send_packet(&packet) {
                        tracing::warn!(camera = %self.camera, "skipping a corrupt packet: {e}");
                    }
                    return Ok(());
                }
                Err(ffmpeg::Error::Eof) => break,
                // A stop request broke off the read (the interrupt flag).
                Err(ffmpeg::Error::Exit) => break,
                Err(e) => {
                    // Mid-file (truncation), the frames in the decoder are
                    // still delivered, then the end is an error; a live
                    // stream just ends (and the runner reconnects it).
                    if self.regular_file {
                        self.broke_off = Some(format!("read error: {e}"));
                    } else {
                        tracing::warn!(camera = %self.camera, source = %self.source_name,
                            "stream broke off after {} frames: {e}", self.delivered);
                    }
                    break;
                }
            }
        }
        self.draining = true;
        self.decoder.send_eof().map_err(|e| self.decode_error(e.to_string()))
    }

    /// Why the stream's end is not a whole file's end, if it is not.
    fn truncation(&self) -> Option<String> {
        if let Some(why) = &self.broke_off {
            return Some(why.clone());
        }
        // One frame of slack: an edit list may hide a frame the index counts.
        let declared = self.declared_frames?;
        (self.delivered + 1 < declared).then(|| format!("the container declares {declared}"))
    }

    fn deliver(&mut self) -> Result<DecodedFrame, Error> {
        let index = self.delivered;
        let t_s = match (self.decoded.pts().or(self.decoded.timestamp()), self.file_origin_s) {
            // A file: its PTS, from its origin (files on a common clock line up).
            (Some(pts), Some(origin_s)) => pts as f64 * f64::from(self.time_base) - origin_s,
            // Live: from the first frame (the runner stamps them on its clock).
            (Some(pts), None) => {
                let start = *self.start_pts.get_or_insert(pts);
                (pts - start) as f64 * f64::from(self.time_base)
            }
            (None, _) => index as f64 / self.stamp_fps(),
        };
        self.delivered += 1;
        let (frame, colour) = self.take_as_yuv420p()?;
        Ok(DecodedFrame { t_s, index, colour, frame })
    }

    /// The frame rate that frames without a timestamp are stamped from,
    /// warned about once: the stream's declared rate, else 30 fps.
    fn stamp_fps(&mut self) -> f64 {
        if let Some(fps) = self.stamp_fps {
            return fps;
        }
        // The average rate, else the stream's base rate (a raw stream's
        // SPS timing, when it has one).
        let base_rate = self
            .input
            .stream(self.stream_index)
            .map(|s| s.rate())
            .filter(|r| r.numerator() > 0 && r.denominator() > 0)
            .map(f64::from);
        let declared = self.declared_fps().or(base_rate);
        let fps = declared.unwrap_or(30.0);
        tracing::warn!(
            "camera {:?}: {} has no timestamps (a raw elementary stream?): frames are stamped from {}",
            self.camera,
            self.source_name,
            match declared {
                Some(fps) => format!("its frame rate, {fps:.3} fps"),
                None => "30 fps (it declares no frame rate)".to_string(),
            }
        );
        *self.stamp_fps.insert(fps)
    }

    /// The decoded frame in yuv420p layout and its colour standard.
    /// yuv420p and yuvj420p (full range, MJPEG webcams) are handed on as
    /// they are; other layouts go through swscale, which keeps the matrix
    /// and puts full range into limited.
    fn take_as_yuv420p(&mut self) -> Result<(frame::Video, ColourStandard), Error> {
        let (format, width, height) =
            (self.decoded.format(), self.decoded.width(), self.decoded.height());
        if let Some(reason) = colourless(format) {
            return Err(self.decode_error(reason));
        }
        let matrix = self.matrix_of_stream();
        if matches!(format, format::Pixel::YUV420P | format::Pixel::YUVJ420P) {
            let full = format == format::Pixel::YUVJ420P
                || self.decoded.color_range() == ffmpeg::color::Range::JPEG;
            let range = if full { ColourRange::Full } else { ColourRange::Limited };
            let mut out = frame::Video::empty();
            // Moves FFmpeg's reference: no pixel is copied.
            std::mem::swap(&mut out, &mut self.decoded);
            return Ok((out, ColourStandard { matrix, range }));
        }
        let stale = !matches!(&self.scaler, Some((_, f, w, h)) if *f == format && *w == width && *h == height);
        if stale {
            let context = scaling::Context::get(
                format,
                width,
                height,
                format::Pixel::YUV420P,
                width & !1,
                height & !1,
                scaling::Flags::FAST_BILINEAR,
            )
            .map_err(|e| self.decode_error(format!("no conversion from {format:?}: {e}")))?;
            self.scaler = Some((context, format, width, height));
        }
        let mut out = frame::Video::empty();
        let (scaler, ..) = self.scaler.as_mut().expect("scaler set above");
        scaler.run(&self.decoded, &mut out).map_err(|e| Error::Decode {
            camera: self.camera.clone(),
            source_name: self.source_name.clone(),
            frame: self.delivered,
            reason: format!("pixel format conversion: {e}"),
        })?;
        Ok((out, ColourStandard { matrix, range: ColourRange::Limited }))
    }

    /// The matrix the decoded frame's stream says it has: BT.709 (or SMPTE
    /// 240M, within a few thousandths of it) or BT.601. A matrix nadir has
    /// no table for (BT.2020, YCgCo) is read as BT.601 and said once.
    fn matrix_of_stream(&mut self) -> ColourMatrix {
        use ffmpeg::color::Space;
        match self.decoded.color_space() {
            Space::BT709 | Space::SMPTE240M => ColourMatrix::Bt709,
            Space::Unspecified
            | Space::BT470BG
            | Space::SMPTE170M
            | Space::FCC
            | Space::RGB
            | Space::Reserved => ColourMatrix::Bt601,
            other => {
                if !self.warned_matrix {
                    self.warned_matrix = true;
                    tracing::warn!(
                        "camera {:?}: {} says colour matrix {other:?}, which nadir has no colour table for: read as BT.601 (set the camera's colour_matrix in the rig to choose)",
                        self.camera,
                        self.source_name
                    );
                }
                ColourMatrix::Bt601
            }
        }
    }

    fn decode_error(&self, reason: String) -> Error {
        Error::Decode {
            camera: self.camera.clone(),
            source_name: self.source_name.clone(),
            frame: self.delivered,
            reason,
        }
    }
}

/// Why a pixel format cannot carry colour markers, if it cannot (grey,
/// grey with alpha).
fn colourless(format: format::Pixel) -> Option<String> {
    let components = format.descriptor()?.nb_components();
    (components < 3).then(|| {
        format!(
            "no colour in this stream (pixel format {}): colour markers cannot be read",
            format.descriptor().map_or("?", |d| d.name())
        )
    })
}

/// Decodes every source to its end, each on its own thread (as `nadir run`
/// has them) and drops the frames at once: the decoder's own ceiling, for
/// benchmarks. Returns the frames decoded per source, in order.
pub fn decode_to_end(
    sources: &[(String, String)],
    options: &SourceOptions,
) -> Result<Vec<u64>, Error> {
    std::thread::scope(|scope| {
        let decoders: Vec<_> = sources
            .iter()
            .map(|(camera, source_name)| {
                scope.spawn(move || {
                    let mut source = VideoSource::open(camera, source_name, options)?;
                    while source.next_frame()?.is_some() {}
                    Ok(source.frames_delivered())
                })
            })
            .collect();
        decoders.into_iter().map(|d| d.join().expect("a decoder thread panicked")).collect()
    })
}

/// Opens a V4L2 device (`/dev/videoN`) through FFmpeg's video4linux2 input.
fn open_device(device: &str, options: Dictionary) -> Result<format::context::Input, String> {
    ffmpeg::device::register_all();
    let v4l2 = ffmpeg::device::input::video()
        .find(|f| f.name().split(',').any(|name| name == "video4linux2" || name == "v4l2"))
        .ok_or("this FFmpeg has no video4linux2 input device")?;
    format::open_with(device, &v4l2, options)
        .map(format::context::Context::input)
        .map_err(|e| e.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn example(name: &str) -> String {
        format!("{}/../tests/data/example/{name}", env!("CARGO_MANIFEST_DIR"))
    }

    #[test]
    fn decodes_the_example_camera_with_timestamps() {
        let mut source =
            VideoSource::open("cam0", &example("cam0.mp4"), &SourceOptions::default()).unwrap();
        let mut count = 0;
        while let Some(frame) = source.next_frame().unwrap() {
            let yuv = frame.as_yuv();
            yuv.validate().unwrap();
            assert_eq!((yuv.width, yuv.height), (320, 240));
            assert!((frame.t_s - frame.index as f64 / 15.0).abs() < 1e-6, "{frame:?}");
            count += 1;
        }
        assert_eq!(count, 30);
        assert_eq!(source.next_frame().unwrap().map(|f| f.index), None);
    }

    #[test]
    fn a_missing_or_unusable_device_names_the_camera_and_device() {
        let err = VideoSource::open("usb0", "/dev/video97", &SourceOptions::default()).unwrap_err();
        let message = err.to_string();
        assert!(message.contains("usb0") && message.contains("/dev/video97"), "{message}");
        // Not a video device at all: FFmpeg's v4l2 input refuses it, named.
        let err = VideoSource::open("usb1", "/dev/null", &SourceOptions::default()).unwrap_err();
        let message = err.to_string();
        assert!(message.contains("usb1") && message.contains("/dev/null"), "{message}");
    }

    #[test]
    fn decode_to_end_counts_every_frame_of_every_source_and_names_a_missing_one() {
        let sources = [("cam0", "cam0.mp4"), ("cam1", "cam1.mp4")]
            .map(|(camera, file)| (camera.to_string(), example(file)));
        for skip_loop_filter in [false, true] {
            let options = SourceOptions { skip_loop_filter, ..SourceOptions::default() };
            assert_eq!(decode_to_end(&sources, &options).unwrap(), [30, 30]);
        }
        let missing = [("cam7".to_string(), "/nonexistent/cam7.mp4".to_string())];
        let err = decode_to_end(&missing, &SourceOptions::default()).unwrap_err();
        assert!(err.to_string().contains("cam7"), "{err}");
    }

    #[test]
    fn a_missing_file_names_the_camera_and_file() {
        let err = VideoSource::open("cam9", "/nonexistent/cam9.mp4", &SourceOptions::default())
            .unwrap_err();
        let message = err.to_string();
        assert!(message.contains("cam9") && message.contains("/nonexistent/cam9.mp4"), "{message}");
    }

    #[test]
    fn a_truncated_file_is_named_after_its_last_frame_and_a_corrupt_one_is_an_error() {
        let bytes = std::fs::read(example("cam1.mp4")).unwrap();
        let dir = std::env::temp_dir().join(format!("nadir-ingest-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        // Truncated: the first 60 % of the file.
        let truncated = dir.join("truncated.mp4");
        std::fs::write(&truncated, &bytes[..bytes.len() * 6 / 10]).unwrap();
        match VideoSource::open("camT", truncated.to_str().unwrap(), &SourceOptions::default()) {
            Ok(mut source) => {
                let mut frames = 0;
                let error = loop {
                    match source.next_frame() {
                        Ok(Some(_)) => frames += 1,
                        Ok(None) => panic!("a truncated file ended as if whole, after {frames}"),
                        Err(e) => break e.to_string(),
                    }
                };
                assert!(frames < 30);
                let named = format!(
                    "camT\": {}: truncated or corrupt after {frames} frames",
                    truncated.display()
                );
                assert!(error.contains(&named), "{error}");
                // Said once; the end after it is quiet.
                assert_eq!(source.next_frame().unwrap().map(|f| f.index), None);
            }
            // A truncated MP4 may lose its index (moov) entirely: then open fails, naming it.
            Err(e) => {
                assert!(e.to_string().contains("camT") && e.to_string().contains("truncated.mp4"))
            }
        }
        // Garbage: not a video at all.
        let garbage = dir.join("garbage.mp4");
        std::fs::write(&garbage, vec![0x5au8; 4096]).unwrap();
        let err = VideoSource::open("camG", garbage.to_str().unwrap(), &SourceOptions::default())
            .unwrap_err();
        assert!(
            err.to_string().contains("camG") && err.to_string().contains("garbage.mp4"),
            "{err}"
        );
        std::fs::remove_dir_all(&dir).ok();
    }
}
#[cfg(test)]
mod colour_standards {
    use super::{SourceOptions, VideoSource};
    use crate::video::yuv::{ColourMatrix, ColourRange, ColourStandard};
    use crate::video::{H264Settings, H264Writer, Yuv420Image};

    /// A short video of one flat colour, tagged `colour`.
    fn write_flat(path: &std::path::Path, yuv: [u8; 3], colour: ColourStandard) {
        let settings = H264Settings { crf: 0.0, colour, ..H264Settings::default() };
        let mut writer = H264Writer::create(path, 64, 48, &settings).unwrap();
        let mut image = Yuv420Image::new(64, 48);
        image.y.fill(yuv[0]);
        image.u.fill(yuv[1]);
        image.v.fill(yuv[2]);
        for _ in 0..3 {
            writer.write(&image).unwrap();
        }
        writer.finish().unwrap();
    }

    #[test]
    fn each_frame_says_its_streams_standard_and_full_range_is_handed_on_unconverted() {
        let dir = std::env::temp_dir().join(format!("nadir-colour-ingest-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        for colour in ColourStandard::ALL {
            let path = dir.join(format!("{}.mp4", colour.index()));
            // Levels outside limited range: a range conversion would move them.
            write_flat(&path, [6, 250, 8], colour);
            let mut source =
                VideoSource::open("cam", path.to_str().unwrap(), &SourceOptions::default())
                    .unwrap();
            let mut frames = 0;
            while let Some(frame) = source.next_frame().unwrap() {
                assert_eq!(frame.colour, colour, "frame {}", frame.index);
                let planes = frame.as_yuv();
                let (y, u, v) = (planes.y[0], planes.u[0], planes.v[0]);
                if colour.range == ColourRange::Full {
                    assert!(
                        y.abs_diff(6) <= 1 && u.abs_diff(250) <= 1 && v.abs_diff(8) <= 1,
                        "{colour}: {y} {u} {v}"
                    );
                }
                frames += 1;
            }
            assert_eq!(frames, 3, "{colour}");
            // yuv420p and yuvj420p take no conversion: no scaler was made.
            assert!(source.scaler.is_none(), "{colour}");
        }
        // A stream tagged with nothing is BT.601 limited range.
        assert_eq!(
            ColourStandard::default(),
            ColourStandard { matrix: ColourMatrix::Bt601, range: ColourRange::Limited }
        );
        std::fs::remove_dir_all(&dir).ok();
    }
}

#[cfg(test)]
mod other_pixel_formats {
    use ffmpeg::{codec, encoder, format, frame, Packet, Rational};
    use ffmpeg_next as ffmpeg;

    use super::{SourceOptions, VideoSource};
    use crate::detect::{ColourTable, CpuLabeller};

    /// The example's cam0 rewritten as raw YUYV 4:2:2, as a USB webcam
    /// delivers it (FFmpeg's rawvideo in NUT).
    fn write_yuyv_copy(path: &std::path::Path) -> usize {
        let source = format!("{}/../tests/data/example/cam0.mp4", env!("CARGO_MANIFEST_DIR"));
        let mut input = VideoSource::open("cam0", &source, &SourceOptions::default()).unwrap();
        let (width, height) = (320, 240);
        let mut output = format::output(&path).unwrap();
        let codec = encoder::find(codec::Id::RAWVIDEO).unwrap();
        let mut context = codec::context::Context::new_with_codec(codec).encoder().video().unwrap();
        context.set_width(width);
        context.set_height(height);
        context.set_format(format::Pixel::YUYV422);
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
        let write_packets = |encoder: &mut encoder::Video,
                             output: &mut format::context::Output,
                             packet: &mut Packet| {
            while encoder.receive_packet(packet).is_ok() {
                packet.set_stream(index);
                packet.rescale_ts(Rational(1, 15), time_base);
                packet.write_interleaved(output).unwrap();
            }
        };
        let mut frames = 0;
        let mut packet = Packet::empty();
        while let Some(decoded) = input.next_frame().unwrap() {
            // Packed Y0 U Y1 V; each 4:2:0 chroma row serves both its luma
            // rows (so the 4:2:2 -> 4:2:0 conversion can restore it).
            let planes = decoded.as_yuv();
            let mut yuyv = frame::Video::new(format::Pixel::YUYV422, width, height);
            let stride = yuyv.stride(0);
            let data = yuyv.data_mut(0);
            for row in 0..height as usize {
                for pair in 0..width as usize / 2 {
                    let chroma = (row / 2) * planes.uv_stride + pair;
                    let at = row * stride + 4 * pair;
                    data[at] = planes.y[row * planes.y_stride + 2 * pair];
                    data[at + 1] = planes.u[chroma];
                    data[at + 2] = planes.y[row * planes.y_stride + 2 * pair + 1];
                    data[at + 3] = planes.v[chroma];
                }
            }
            yuyv.set_pts(Some(decoded.index as i64));
            encoder.send_frame(&yuyv).unwrap();
            write_packets(&mut encoder, &mut output, &mut packet);
            frames += 1;
        }
        encoder.send_eof().unwrap();
        write_packets(&mut encoder, &mut output, &mut packet);
        output.write_trailer().unwrap();
        frames
    }

    #[test]
    fn a_yuyv_stream_is_converted_to_yuv420p_and_yields_the_same_tags() {
        let dir = std::env::temp_dir().join(format!("nadir-yuyv-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("cam0-yuyv.nut");
        assert_eq!(write_yuyv_copy(&path), 30);
        let original = format!("{}/../tests/data/example/cam0.mp4", env!("CARGO_MANIFEST_DIR"));
        let mut yuyv =
            VideoSource::open("cam0", path.to_str().unwrap(), &Default::default()).unwrap();
        let mut plain = VideoSource::open("cam0", &original, &Default::default()).unwrap();
        let table = ColourTable::default();
        let mut labeller = CpuLabeller::new();
        let mut tags = |frame: &super::DecodedFrame| {
            let mut blobs = Vec::new();
            labeller.label(&table, &frame.as_yuv(), &mut blobs);
            let mut tags: Vec<_> = blobs
                .iter()
                .filter(|b| (20..80).contains(&b.m00))
                .map(|b| (b.class, b.m10 as f64 / b.m00 as f64, b.m01 as f64 / b.m00 as f64))
                .collect();
            tags.sort_by_key(|t| t.0);
            tags
        };
        let mut frames = 0;
        while let Some(converted) = yuyv.next_frame().unwrap() {
            let reference = plain.next_frame().unwrap().unwrap();
            assert_eq!(converted.frame.format(), format::Pixel::YUV420P);
            assert!((converted.t_s - reference.t_s).abs() < 1e-6);
            let (got, want) = (tags(&converted), tags(&reference));
            assert_eq!(got.len(), want.len(), "frame {frames}: {got:?} vs {want:?}");
            for (g, w) in got.iter().zip(&want) {
                assert_eq!(g.0, w.0, "frame {frames}");
                // Centroids, in cells, agree to a tenth of a cell.
                assert!((g.1 - w.1).abs() < 0.1 && (g.2 - w.2).abs() < 0.1, "{g:?} vs {w:?}");
            }
            frames += 1;
        }
        assert_eq!(frames, 30);
        std::fs::remove_dir_all(&dir).ok();
    }
}

#[cfg(test)]
mod detection_on_decoded_frames {
    use crate::detect::{lut::colour_of, ColourTable, CpuLabeller};
    use nadir_stitching::rig::Colour;

    /// The example's first frame of cam0 shows amr-01's RGM strip and a
    /// yellow tape lane: the decoded planes must yield exactly those blobs.
    #[test]
    fn the_example_frame_yields_its_tags_and_the_tape() {
        let path = format!("{}/../tests/data/example/cam0.mp4", env!("CARGO_MANIFEST_DIR"));
        let mut source = super::VideoSource::open("cam0", &path, &Default::default()).unwrap();
        let frame = source.next_frame().unwrap().unwrap();
        let mut blobs = Vec::new();
        CpuLabeller::new().label(&ColourTable::default(), &frame.as_yuv(), &mut blobs);
        blobs.retain(|b| b.m00 >= 4);
        let tags: Vec<_> = blobs.iter().filter(|b| (20..80).contains(&b.m00)).collect();
        let colours: Vec<_> = tags.iter().map(|b| colour_of(b.class).unwrap()).collect();
        assert_eq!(colours.len(), 3, "{blobs:?}");
        for colour in [Colour::Red, Colour::Green, Colour::Magenta] {
            assert!(colours.contains(&colour), "{colours:?}");
        }
        let lane = blobs.iter().find(|b| b.m00 > 200).expect("the tape lane");
        assert_eq!(colour_of(lane.class), Some(Colour::Yellow));
        assert!(lane.bbox.x_max - lane.bbox.x_min > 100, "a lane is long: {lane:?}");
    }
}
