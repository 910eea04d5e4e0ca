//! [`H264Writer`]: YUV 4:2:0 frames to an H.264 MP4 file through FFmpeg's
//! libx264.
//!
//! Contract: frame k gets pts k in time base 1/fps, so its stream time is
//! exactly k / fps (with [`H264Settings::timescale`] and
//! [`H264Settings::first_pts`]: pts `first_pts + k * timescale / fps` in
//! time base 1/timescale, a stream that starts late by a fraction of a
//! frame, as a camera on a shared clock whose first capture is not at 0); the stream is tagged with [`H264Settings::colour`]:
//! by default BT.601 (SMPTE 170M matrix, primaries and transfer) in
//! limited range, yuv420p, the colour of
//! [`Yuv420Image::from_rgb_bt601`](super::Yuv420Image::from_rgb_bt601);
//! BT.709 is tagged BT.709 throughout, and full range is written as
//! yuvj420p (what MJPEG webcams deliver) with the JPEG range flag.

use std::path::{Path, PathBuf};
use std::sync::Once;

use ffmpeg::{codec, color, encoder, format, frame, Dictionary, Packet, Rational};
use ffmpeg_next as ffmpeg;

use super::yuv::{ColourMatrix, ColourRange, ColourStandard};
use super::Yuv420Image;
use crate::error::Error;

/// Encoder settings of an [`H264Writer`].
#[derive(Debug, Clone, PartialEq)]
pub struct H264Settings {
    /// Frames per second; the time base is 1/fps.
    pub fps: u32,
    /// x264 constant rate factor (0 lossless .. 51 worst; 23 is x264's default).
    pub crf: f32,
    /// x264 preset (`ultrafast` .. `veryslow`).
    pub preset: String,
    /// Encoder threads; 0 lets x264 choose. One thread per writer keeps
    /// several writers in parallel from oversubscribing the cores and makes
    /// the output independent of the machine.
    pub threads: u32,
    /// Keyframe interval, frames.
    pub gop: u32,
    /// What the frames' YUV values mean, as the stream is tagged.
    pub colour: ColourStandard,
    /// Ticks per second of the stream's time base; 0 for `fps` itself.
    /// Otherwise a multiple of `fps`, so that every frame period is whole
    /// ticks (90 kHz, the MPEG clock, fits the usual rates).
    pub timescale: u32,
    /// The first frame's pts, in ticks of the time base: the stream time
    /// `first_pts / timescale` it starts at.
    pub first_pts: u64,
}

impl Default for H264Settings {
    /// 30 fps, `veryfast`, crf 26, one thread, a keyframe every 2 s.
    fn default() -> Self {
        Self {
            fps: 30,
            crf: 26.0,
            preset: "veryfast".into(),
            threads: 1,
            gop: 60,
            colour: ColourStandard::BT601_LIMITED,
            timescale: 0,
            first_pts: 0,
        }
    }
}

/// Writes an H.264 MP4 file frame by frame. Call [`H264Writer::finish`] at
/// the end: a writer dropped without it leaves a file without its index.
pub struct H264Writer {
    path: PathBuf,
    output: format::context::Output,
    encoder: encoder::video::Encoder,
    stream_index: usize,
    encoder_time_base: Rational,
    stream_time_base: Rational,
    width: u32,
    height: u32,
    colour: ColourStandard,
    frames_written: u64,
    /// The next frame's presentation index (frames at 1/fps).
    next_pts: u64,
    /// Ticks of the time base per frame, and frame 0's tick.
    ticks_per_frame: u64,
    first_pts: u64,
}

impl std::fmt::Debug for H264Writer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("H264Writer")
            .field("path", &self.path)
            .field("width", &self.width)
            .field("height", &self.height)
            .field("frames_written", &self.frames_written)
            .finish_non_exhaustive()
    }
}

/// Initialises FFmpeg once per process and keeps its log quiet (x264 prints
/// its statistics at info level).
pub(crate) fn init_ffmpeg() {
    static INIT: Once = Once::new();
    INIT.call_once(|| {
        // Only fails on FFmpeg builds without the registration calls it makes.
        let _ = ffmpeg::init();
        ffmpeg::log::set_level(ffmpeg::log::Level::Error);
    });
}

impl H264Writer {
    /// Creates `path` (the container follows the extension, e.g. `.mp4`) for
    /// frames of `width x height` (both even).
    pub fn create(
        path: &Path,
        width: u32,
        height: u32,
        settings: &H264Settings,
    ) -> Result<Self, Error> {
        let path_buf = path.to_path_buf();
        let ffmpeg_err = |what: &'static str| {
            let path = path_buf.clone();
            move |e: ffmpeg_next::Error| Error::Encode {
                path,
                what: what.into(),
                reason: e.to_string(),
            }
        };
        if width == 0 || height == 0 || !width.is_multiple_of(2) || !height.is_multiple_of(2) {
            return Err(Error::VideoSettings {
                path: path_buf,
                reason: format!(
                    "frame size {width}x{height}: both sides must be even and non-zero"
                ),
            });
        }
        if settings.fps == 0 || settings.fps > i32::MAX as u32 {
            return Err(Error::VideoSettings {
                path: path_buf,
                reason: format!("fps {} must be positive", settings.fps),
            });
        }
        let timescale = if settings.timescale == 0 { settings.fps } else { settings.timescale };
        if timescale > i32::MAX as u32 || !timescale.is_multiple_of(settings.fps) {
            return Err(Error::VideoSettings {
                path: path_buf,
                reason: format!(
                    "timescale {timescale} must be a multiple of fps {} (whole ticks per frame)",
                    settings.fps
                ),
            });
        }
        let ticks_per_frame = u64::from(timescale / settings.fps);
        init_ffmpeg();
        let codec = encoder::find_by_name("libx264")
            .ok_or_else(|| Error::NoEncoder { name: "libx264".into() })?;
        let mut output = format::output(&path).map_err(ffmpeg_err("opening the output"))?;
        let global_header = output.format().flags().contains(format::Flags::GLOBAL_HEADER);
        let encoder_time_base = Rational(1, timescale as i32);

        let mut context = codec::context::Context::new_with_codec(codec)
            .encoder()
            .video()
            .map_err(ffmpeg_err("creating the encoder"))?;
        context.set_width(width);
        context.set_height(height);
        let tags = ColourTags::of(settings.colour);
        context.set_format(tags.format);
        context.set_time_base(encoder_time_base);
        context.set_frame_rate(Some(Rational(settings.fps as i32, 1)));
        context.set_gop(settings.gop.max(1));
        context.set_colorspace(tags.space);
        context.set_color_range(tags.range);
        context.set_color_primaries(tags.primaries);
        context.set_color_transfer_characteristic(tags.transfer);
        if global_header {
            context.set_flags(codec::Flags::GLOBAL_HEADER);
        }
        let mut options = Dictionary::new();
        options.set("preset", &settings.preset);
        options.set("crf", &format!("{}", settings.crf));
        options.set("threads", &settings.threads.to_string());
        let encoder = context.open_with(options).map_err(ffmpeg_err("opening libx264"))?;

        let stream_index = {
            let mut stream = output.add_stream(codec).map_err(ffmpeg_err("adding the stream"))?;
            stream.set_parameters(&encoder);
            stream.set_time_base(encoder_time_base);
            stream.set_avg_frame_rate(Rational(settings.fps as i32, 1));
            stream.index()
        };
        if settings.first_pts > 0 {
            // MP4 says where a late stream starts in an edit list counted in
            // the movie's timescale (ms by default): in the stream's own
            // ticks the start is exact. Other containers ignore the option.
            let mut options = Dictionary::new();
            options.set("movie_timescale", &timescale.to_string());
            output.write_header_with(options).map_err(ffmpeg_err("writing the header"))?;
        } else {
            output.write_header().map_err(ffmpeg_err("writing the header"))?;
        }
        // The muxer may pick its own time base (MP4: a multiple of fps).
        let stream_time_base =
            output.stream(stream_index).map(|s| s.time_base()).unwrap_or(encoder_time_base);
        Ok(Self {
            path: path_buf,
            output,
            encoder,
            stream_index,
            encoder_time_base,
            stream_time_base,
            width,
            height,
            colour: settings.colour,
            frames_written: 0,
            next_pts: 0,
            ticks_per_frame,
            first_pts: settings.first_pts,
        })
    }

    /// The file being written.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Frames written so far.
    pub fn frames_written(&self) -> u64 {
        self.frames_written
    }

    /// Encodes the next frame (pts = the number of frames before it).
    pub fn write(&mut self, image: &Yuv420Image) -> Result<(), Error> {
        self.write_at(image, self.next_pts)
    }

    /// The next presentation index [`H264Writer::write`] gives.
    pub fn next_pts(&self) -> u64 {
        self.next_pts
    }

    /// Encodes a frame shown at `pts / fps` (plus the stream's start,
    /// [`H264Settings::first_pts`]) (at or after the next index: a gap
    /// holds the last frame, a variable frame rate that MP4 and every
    /// player take).
    pub fn write_at(&mut self, image: &Yuv420Image, pts: u64) -> Result<(), Error> {
        let pts = pts.max(self.next_pts);
        if image.width != self.width || image.height != self.height {
            return Err(Error::VideoFrameSize {
                path: self.path.clone(),
                expected: (self.width, self.height),
                got: (image.width, image.height),
            });
        }
        // A fresh frame each time: the encoder may still hold a reference to
        // the last one, so its buffers are not ours to overwrite.
        let tags = ColourTags::of(self.colour);
        let mut frame = frame::Video::new(tags.format, self.width, self.height);
        copy_plane(&mut frame, 0, &image.y, self.width as usize, self.height as usize);
        let (cw, ch) = (self.width as usize / 2, self.height as usize / 2);
        copy_plane(&mut frame, 1, &image.u, cw, ch);
        copy_plane(&mut frame, 2, &image.v, cw, ch);
        frame.set_color_space(tags.space);
        frame.set_color_range(tags.range);
        frame.set_color_primaries(tags.primaries);
        frame.set_color_transfer_characteristic(tags.transfer);
        let ticks = pts.saturating_mul(self.ticks_per_frame).saturating_add(self.first_pts);
        frame.set_pts(Some(i64::try_from(ticks).unwrap_or(i64::MAX)));
        let frame_index = self.frames_written;
        self.encoder.send_frame(&frame).map_err(|e| Error::Encode {
            path: self.path.clone(),
            what: format!("encoding frame {frame_index}"),
            reason: e.to_string(),
        })?;
        self.frames_written += 1;
        self.next_pts = pts + 1;
        self.drain()
    }

    /// Flushes the encoder and writes the container's index. Returns the
    /// number of frames written.
    pub fn finish(mut self) -> Result<u64, Error> {
        let frame = self.frames_written;
        self.encoder.send_eof().map_err(|e| Error::Encode {
            path: self.path.clone(),
            what: format!("flushing the encoder after frame {frame}"),
            reason: e.to_string(),
        })?;
        self.drain()?;
        let path = self.path.clone();
        self.output.write_trailer().map_err(|e| Error::Encode {
            path,
            what: "writing the trailer".into(),
            reason: e.to_string(),
        })?;
        Ok(self.frames_written)
    }

    fn drain(&mut self) -> Result<(), Error> {
        let mut packet = Packet::empty();
        while self.encoder.receive_packet(&mut packet).is_ok() {
            packet.set_stream(self.stream_index);
            packet.rescale_ts(self.encoder_time_base, self.stream_time_base);
            packet.write_interleaved(&mut self.output).map_err(|e| Error::Encode {
                path: self.path.clone(),
                what: "writing a packet".into(),
                reason: e.to_string(),
            })?;
        }
        Ok(())
    }
}

/// How a [`ColourStandard`] is tagged in the stream.
struct ColourTags {
    format: format::Pixel,
    space: color::Space,
    range: color::Range,
    primaries: color::Primaries,
    transfer: color::TransferCharacteristic,
}

impl ColourTags {
    fn of(standard: ColourStandard) -> Self {
        let (format, range) = match standard.range {
            ColourRange::Limited => (format::Pixel::YUV420P, color::Range::MPEG),
            ColourRange::Full => (format::Pixel::YUVJ420P, color::Range::JPEG),
        };
        let (space, primaries, transfer) = match standard.matrix {
            ColourMatrix::Bt601 => (
                color::Space::SMPTE170M,
                color::Primaries::SMPTE170M,
                color::TransferCharacteristic::SMPTE170M,
            ),
            ColourMatrix::Bt709 => {
                (color::Space::BT709, color::Primaries::BT709, color::TransferCharacteristic::BT709)
            }
        };
        Self { format, space, range, primaries, transfer }
    }
}

/// Copies a tightly packed plane into a frame plane whose rows may be padded.
fn copy_plane(frame: &mut frame::Video, plane: usize, src: &[u8], width: usize, height: usize) {
    let stride = frame.stride(plane);
    crate::frame::copy_plane_rows(frame.data_mut(plane), stride, src, width, width, height);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::video::RgbImage;

    /// Decodes every frame of `path`: (pts in seconds, Y plane mean, format,
    /// width, height, colour range, colour space).
    fn decode(path: &Path) -> Vec<(f64, f64, format::Pixel, u32, u32, color::Range, color::Space)> {
        let mut input = format::input(&path).unwrap();
        let stream = input.streams().best(ffmpeg::media::Type::Video).unwrap();
        let index = stream.index();
        let time_base = f64::from(stream.time_base());
        let mut decoder = codec::context::Context::from_parameters(stream.parameters())
            .unwrap()
            .decoder()
            .video()
            .unwrap();
        let mut frames = Vec::new();
        let mut decoded = frame::Video::empty();
        let mut take = |decoder: &mut ffmpeg::decoder::Video, frames: &mut Vec<_>| {
            while decoder.receive_frame(&mut decoded).is_ok() {
                let (w, h) = (decoded.width() as usize, decoded.height() as usize);
                let stride = decoded.stride(0);
                let y = decoded.data(0);
                let sum: u64 =
                    (0..h).flat_map(|r| &y[r * stride..r * stride + w]).map(|&v| v as u64).sum();
                frames.push((
                    decoded.pts().unwrap() as f64 * time_base,
                    sum as f64 / (w * h) as f64,
                    decoded.format(),
                    decoded.width(),
                    decoded.height(),
                    decoded.color_range(),
                    decoded.color_space(),
                ));
            }
        };
        for (stream, packet) in input.packets() {
            if stream.index() == index {
                decoder.send_packet(&packet).unwrap();
                take(&mut decoder, &mut frames);
            }
        }
        decoder.send_eof().unwrap();
        take(&mut decoder, &mut frames);
        frames
    }

    #[test]
    fn ten_frames_round_trip_with_pts_size_format_and_flat_luma() {
        let dir = std::env::temp_dir().join(format!("nadir-h264-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("tiny.mp4");
        let settings = H264Settings { fps: 15, ..H264Settings::default() };
        let mut writer = H264Writer::create(&path, 64, 48, &settings).unwrap();
        let grey = Yuv420Image::from_rgb_bt601(&RgbImage::filled(64, 48, [90, 120, 150])).unwrap();
        let expected_luma = grey.y[0] as f64;
        for _ in 0..10 {
            writer.write(&grey).unwrap();
        }
        assert_eq!(writer.finish().unwrap(), 10);

        let frames = decode(&path);
        assert_eq!(frames.len(), 10);
        for (k, (t, luma, pixel, w, h, range, space)) in frames.iter().enumerate() {
            assert!((t - k as f64 / 15.0).abs() < 1e-9, "frame {k} at t = {t}");
            assert!(
                (luma - expected_luma).abs() < 2.0,
                "frame {k}: luma {luma} vs {expected_luma}"
            );
            assert_eq!((*pixel, *w, *h), (format::Pixel::YUV420P, 64, 48));
            assert_eq!(*range, color::Range::MPEG);
            assert_eq!(*space, color::Space::SMPTE170M);
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_fine_time_base_and_a_first_pts_start_the_stream_late_by_a_fraction_of_a_frame() {
        let dir = std::env::temp_dir().join(format!("nadir-h264-late-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("late.mp4");
        // Half a frame of 30 fps late: 1/60 s = 1500 ticks of 90 kHz.
        let settings =
            H264Settings { fps: 30, timescale: 90_000, first_pts: 1500, ..H264Settings::default() };
        let mut writer = H264Writer::create(&path, 64, 48, &settings).unwrap();
        let grey = Yuv420Image::from_rgb_bt601(&RgbImage::filled(64, 48, [90, 120, 150])).unwrap();
        for _ in 0..12 {
            writer.write(&grey).unwrap();
        }
        assert_eq!(writer.finish().unwrap(), 12);
        let frames = decode(&path);
        assert_eq!(frames.len(), 12);
        for (k, frame) in frames.iter().enumerate() {
            let want = 1.0 / 60.0 + k as f64 / 30.0;
            assert!((frame.0 - want).abs() < 1e-6, "frame {k} at {} s, want {want}", frame.0);
        }
        // The stream's start, which readers take as the file's origin.
        let input = format::input(&path).unwrap();
        let stream = input.streams().best(ffmpeg::media::Type::Video).unwrap();
        let start = stream.start_time() as f64 * f64::from(stream.time_base());
        assert!((start - 1.0 / 60.0).abs() < 1e-6, "stream starts at {start} s");

        let settings = H264Settings { fps: 30, timescale: 1000, ..H264Settings::default() };
        let err = H264Writer::create(&path, 64, 48, &settings).unwrap_err();
        assert!(err.to_string().contains("multiple of fps"), "{err}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn wrong_sizes_are_errors_naming_the_file() {
        let dir = std::env::temp_dir().join(format!("nadir-h264-size-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("odd.mp4");
        let err = H264Writer::create(&path, 63, 48, &H264Settings::default()).unwrap_err();
        assert!(err.to_string().contains("odd.mp4"), "{err}");
        let mut writer = H264Writer::create(&path, 64, 48, &H264Settings::default()).unwrap();
        let err = writer.write(&Yuv420Image::new(32, 48)).unwrap_err();
        assert!(err.to_string().contains("32x48"), "{err}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
