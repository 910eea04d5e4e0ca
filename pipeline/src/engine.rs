//! The embedding API: a synchronous [`Pipeline`] from YUV frames to pose
//! lines. No thread, no async runtime: the host pushes frames when it has
//! them and pulls poses when it wants them. The `nadir run` binary's
//! threaded runner is built on the same pieces.

use std::collections::VecDeque;
use std::path::Path;

use nadir_stitching::{load_or_fit, FitOptions, Rig, RigCalibration};
use nadir_tracking::{
    BlobTable, CeilingCamera, FrameSet, PoseLine, RigView, Tracker, TrackerConfig,
};

use crate::detect::{self, ColourTable, CpuLabeller};
use crate::frame::{FrameError, YuvFrame};

/// Errors of building or driving a pipeline; each names what is at fault.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum PipelineError {
    /// The rig or its calibration could not be had.
    #[error(transparent)]
    Rig(#[from] nadir_stitching::Error),
    /// The tracker refused its configuration or input.
    #[error(transparent)]
    Tracking(#[from] nadir_tracking::Error),
    /// A frame pushed for a camera index the rig does not have.
    #[error("camera index {index} is not in the rig (it has {cameras} cameras)")]
    UnknownCamera {
        /// The index given.
        index: usize,
        /// How many cameras the rig has.
        cameras: usize,
    },
    /// A frame of another size than the camera's camera_info: its
    /// calibration does not apply (a resolution change mid-stream).
    #[error("camera {camera:?}: frame is {}x{}, its camera_info says {}x{}: the calibration does not apply", .got.0, .got.1, .expected.0, .expected.1)]
    ImageSize {
        /// The camera.
        camera: String,
        /// The frame's width and height.
        got: (u32, u32),
        /// The camera_info's width and height.
        expected: (u32, u32),
    },
    /// Cameras whose calibration `nadir calibrate` flags: their poses
    /// would be off, so the pipeline refuses them unless
    /// [`PipelineOptions::accept_flagged_calibration`] is set.
    #[error("{}: poses through a flagged calibration would be wrong; `nadir calibrate` shows the residuals. Fix the camera_info or the floor points, or accept the calibration as it is (nadir run --accept-flagged)", .cameras.join("; "))]
    FlaggedCalibration {
        /// Each flagged camera with its verdict, "camera \"cam0\": SUSPICIOUS: ...".
        cameras: Vec<String>,
    },
    /// A frame's planes do not match its size.
    #[error("camera {camera:?}: {source}")]
    Frame {
        /// The camera.
        camera: String,
        /// What is wrong with the frame.
        source: FrameError,
    },
}

/// Settings of a [`Pipeline`].
#[derive(Debug, Clone, Default)]
pub struct PipelineOptions {
    /// The tracker's settings.
    pub tracker: TrackerConfig,
    /// How the cameras were (or are to be) fitted to their floor points.
    pub fit: FitOptions,
    /// The colour classification table (markers.md's defaults unless set).
    pub colours: Option<ColourTable>,
    /// Run with cameras whose calibration is flagged (each is warned
    /// about) instead of refusing them.
    pub accept_flagged_calibration: bool,
}

/// Turns one camera's frames into its blob tables: the per-camera half of
/// the pipeline, which the threaded runner runs next to each decoder (and
/// an edge node will run next to its cameras).
#[derive(Debug)]
pub struct CameraDetector {
    camera: usize,
    labeller: CpuLabeller,
    blobs: Vec<detect::Blob>,
}

impl CameraDetector {
    /// A detector for camera `camera` (its index in the rig).
    pub fn new(camera: usize) -> Self {
        Self { camera, labeller: CpuLabeller::new(), blobs: Vec::new() }
    }

    /// The blob table of one frame.
    pub fn detect(
        &mut self,
        table: &ColourTable,
        frame: &YuvFrame<'_>,
    ) -> Result<BlobTable, FrameError> {
        frame.validate()?;
        self.labeller.label(table, frame, &mut self.blobs);
        Ok(to_blob_table(self.camera, frame.cell_grid(), &self.blobs))
    }
}

/// Converts the detection stage's raw blobs of a frame with a cell grid of
/// `(width, height)` cells ([`YuvFrame::cell_grid`]) into the tracker's table.
pub fn to_blob_table(
    camera: usize,
    (width_cells, height_cells): (u32, u32),
    blobs: &[detect::Blob],
) -> BlobTable {
    BlobTable {
        camera,
        cell_size_px: detect::CELL_SIZE_PX,
        width_cells,
        height_cells,
        blobs: blobs.iter().filter_map(|b| b.to_tracking()).collect(),
    }
}

/// The whole pipeline for one rig, synchronous.
///
/// Push each camera's frame of a timestamp with [`Pipeline::push`]
/// (detection runs at once on the borrowed planes, nothing is copied);
/// a frame set is complete when every camera has pushed for it, or when a
/// camera pushes a later timestamp (then the set goes on without the
/// missing cameras). Completed sets are tracked and their pose lines
/// queue up for [`Pipeline::pull`]. [`Pipeline::finish`] completes the
/// last set. [`Pipeline::process`] does all of it for a whole frame set.
#[derive(Debug)]
pub struct Pipeline {
    camera_names: Vec<String>,
    /// Each camera's image size from its camera_info: frames of another
    /// size would be mapped through the wrong model.
    image_sizes: Vec<Option<(u32, u32)>>,
    colours: ColourTable,
    detectors: Vec<CameraDetector>,
    tracker: Tracker,
    pending: Option<PendingSet>,
    next_frame: u64,
    poses: VecDeque<PoseLine>,
    frame_period_s: f64,
}

#[derive(Debug)]
struct PendingSet {
    t_s: f64,
    tables: Vec<Option<BlobTable>>,
}

impl Pipeline {
    /// Loads the rig at `rig_path`, its calibration cache beside it (fitting
    /// and caching cameras whose entry is missing or stale), and builds the
    /// pipeline.
    pub fn open(rig_path: &Path, options: PipelineOptions) -> Result<Self, PipelineError> {
        let rig = Rig::load(rig_path)?;
        let calibration = load_or_fit(&rig, &options.fit)?;
        if let Some(e) = &calibration.cache_write_error {
            tracing::warn!("calibration cache not written, the next run fits again: {e}");
        }
        let flagged: Vec<String> = calibration
            .flagged()
            .into_iter()
            .map(|(camera, verdict)| format!("camera {camera:?}: calibration {verdict}"))
            .collect();
        if !flagged.is_empty() {
            if !options.accept_flagged_calibration {
                return Err(PipelineError::FlaggedCalibration { cameras: flagged });
            }
            for camera in &flagged {
                tracing::warn!("{camera}: running with it as asked; its poses may be off");
            }
        }
        Self::new(&rig, &calibration, options)
    }

    /// A pipeline for a validated rig and its calibration.
    pub fn new(
        rig: &Rig,
        calibration: &RigCalibration,
        options: PipelineOptions,
    ) -> Result<Self, PipelineError> {
        let mut calibrated = Vec::new();
        for camera in &rig.cameras {
            let Some(fit) = calibration.calibration(&camera.name) else { continue };
            let model = match fit.camera() {
                Some(posed) => CeilingCamera::Posed(posed.clone()),
                None => {
                    tracing::warn!(
                        "camera {:?} has no camera_info: its floor mapping is the plain homography of its floor points, so markers riding above the floor are placed without a height (parallax) correction",
                        camera.name
                    );
                    CeilingCamera::Homography {
                        homography: fit.homography.clone(),
                        image_size: None,
                    }
                }
            };
            calibrated.push((camera.name.clone(), model));
        }
        let view = RigView::from_rig(rig, &calibrated)?;
        let tracker = Tracker::new(view, options.tracker)?;
        let camera_names: Vec<String> = rig.cameras.iter().map(|c| c.name.clone()).collect();
        let image_sizes = rig
            .cameras
            .iter()
            .map(|c| c.intrinsics.as_ref().map(|i| (i.width, i.height)))
            .collect();
        Ok(Self {
            image_sizes,
            detectors: (0..camera_names.len()).map(CameraDetector::new).collect(),
            camera_names,
            colours: options.colours.unwrap_or_default(),
            tracker,
            pending: None,
            next_frame: 0,
            poses: VecDeque::new(),
            frame_period_s: 1.0 / 30.0,
        })
    }

    /// The cameras, in rig order: `push`'s camera index points into this.
    pub fn camera_names(&self) -> &[String] {
        &self.camera_names
    }

    /// Camera `camera`'s image size per its camera_info, if it has one.
    pub fn image_size(&self, camera: usize) -> Option<(u32, u32)> {
        self.image_sizes.get(camera).copied().flatten()
    }

    /// The colour table every backend classifies with.
    pub fn colours(&self) -> &ColourTable {
        &self.colours
    }

    /// Sets the nominal frame period, used to tell timestamps of one frame
    /// set (within half a period) from the next. Default 1/30 s.
    pub fn set_frame_period(&mut self, period_s: f64) {
        if period_s.is_finite() && period_s > 0.0 {
            self.frame_period_s = period_s;
        }
    }

    /// Pushes camera `camera`'s frame taken at stream time `t_s`.
    pub fn push(
        &mut self,
        camera: usize,
        t_s: f64,
        frame: &YuvFrame<'_>,
    ) -> Result<(), PipelineError> {
        let table = self.detect(camera, frame)?;
        self.push_table(table, t_s)
    }

    /// Camera `camera`'s blob table of `frame`.
    fn detect(&mut self, camera: usize, frame: &YuvFrame<'_>) -> Result<BlobTable, PipelineError> {
        let cameras = self.camera_names.len();
        if let Some(expected) = self.image_size(camera) {
            if (frame.width, frame.height) != expected {
                return Err(PipelineError::ImageSize {
                    camera: self.camera_names[camera].clone(),
                    got: (frame.width, frame.height),
                    expected,
                });
            }
        }
        let detector = self
            .detectors
            .get_mut(camera)
            .ok_or(PipelineError::UnknownCamera { index: camera, cameras })?;
        detector.detect(&self.colours, frame).map_err(|source| PipelineError::Frame {
            camera: self.camera_names[camera].clone(),
            source,
        })
    }

    /// Pushes a blob table made elsewhere (an edge node, a GPU batch).
    pub fn push_table(&mut self, table: BlobTable, t_s: f64) -> Result<(), PipelineError> {
        let cameras = self.camera_names.len();
        if table.camera >= cameras {
            return Err(PipelineError::UnknownCamera { index: table.camera, cameras });
        }
        let same_set = |pending: &PendingSet| {
            (pending.t_s - t_s).abs() < 0.5 * self.frame_period_s
                && pending.tables[table.camera].is_none()
        };
        if self.pending.as_ref().is_some_and(|p| !same_set(p)) {
            self.complete_pending()?;
        }
        let pending =
            self.pending.get_or_insert_with(|| PendingSet { t_s, tables: vec![None; cameras] });
        let camera = table.camera;
        pending.tables[camera] = Some(table);
        if pending.tables.iter().all(Option::is_some) {
            self.complete_pending()?;
        }
        Ok(())
    }

    /// Processes a whole frame set at once: `frames[i]` is camera i's frame
    /// or `None`; returns its pose lines (and any queued before).
    pub fn process(
        &mut self,
        t_s: f64,
        frames: &[Option<YuvFrame<'_>>],
    ) -> Result<Vec<PoseLine>, PipelineError> {
        self.complete_pending()?;
        let mut tables = vec![None; self.camera_names.len()];
        for (camera, frame) in frames.iter().enumerate() {
            if let Some(frame) = frame {
                tables[camera] = Some(self.detect(camera, frame)?);
            }
        }
        self.pending = Some(PendingSet { t_s, tables });
        self.finish()
    }

    /// Tracks a frame set whose blob tables were made elsewhere (the
    /// threaded runner's camera threads, an edge node): `tables[i]` is
    /// camera i's table or `None`. Returns its pose lines (and any queued).
    pub fn process_tables(
        &mut self,
        t_s: f64,
        tables: Vec<Option<BlobTable>>,
    ) -> Result<Vec<PoseLine>, PipelineError> {
        self.complete_pending()?;
        if let Some(index) =
            tables.iter().flatten().map(|t| t.camera).find(|&c| c >= self.camera_names.len())
        {
            return Err(PipelineError::UnknownCamera { index, cameras: self.camera_names.len() });
        }
        self.pending = Some(PendingSet { t_s, tables });
        self.finish()
    }

    /// The next queued pose line.
    pub fn pull(&mut self) -> Option<PoseLine> {
        self.poses.pop_front()
    }

    /// Completes the frame set in progress (end of input) and returns every
    /// queued line.
    pub fn finish(&mut self) -> Result<Vec<PoseLine>, PipelineError> {
        self.complete_pending()?;
        Ok(self.poses.drain(..).collect())
    }

    /// Frame sets completed so far.
    pub fn frame_sets(&self) -> u64 {
        self.next_frame
    }

    fn complete_pending(&mut self) -> Result<(), PipelineError> {
        let Some(pending) = self.pending.take() else { return Ok(()) };
        let frame_set = FrameSet {
            t_s: pending.t_s,
            frame: self.next_frame,
            tables: pending.tables.into_iter().flatten().collect(),
        };
        self.next_frame += 1;
        let lines = self.tracker.process(&frame_set)?;
        self.poses.extend(lines);
        Ok(())
    }
}

impl detect::Blob {
    /// The tracker's view of this blob; `None` for a class outside the
    /// palette or an area beyond `u32` pixels.
    pub fn to_tracking(&self) -> Option<nadir_tracking::Blob> {
        Some(nadir_tracking::Blob {
            class: detect::lut::colour_of(self.class)?,
            area_px: u32::try_from(self.m00 * u64::from(detect::CELL_SIZE_PX.pow(2))).ok()?,
            m00: self.m00,
            m10: self.m10,
            m01: self.m01,
            m20: self.m20,
            m11: self.m11,
            m02: self.m02,
            bbox: nadir_tracking::CellBox {
                min_i: self.bbox.x_min,
                min_j: self.bbox.y_min,
                max_i: self.bbox.x_max,
                max_j: self.bbox.y_max,
            },
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ingest::{SourceOptions, VideoSource};

    /// A writable copy of the example scene (its calibration cache is
    /// written beside the rig).
    fn example_rig(name: &str) -> std::path::PathBuf {
        let from = Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/data/example");
        let dir = std::env::temp_dir().join(format!("nadir-engine-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        for file in ["rig.json", "cam0.yaml", "cam1.yaml", "cam0.mp4", "cam1.mp4"] {
            std::fs::write(dir.join(file), std::fs::read(from.join(file)).unwrap()).unwrap();
        }
        dir.join("rig.json")
    }

    fn sources(rig_path: &Path) -> Vec<VideoSource> {
        let rig = Rig::load(rig_path).unwrap();
        rig.cameras
            .iter()
            .map(|c| VideoSource::open(&c.name, &c.video, &SourceOptions::default()).unwrap())
            .collect()
    }

    #[test]
    fn push_pull_and_process_give_the_same_lines() {
        let rig_path = example_rig("push");
        // The first open fits and caches; both below load the same cache.
        Pipeline::open(&rig_path, PipelineOptions::default()).unwrap();
        let mut pushed = Pipeline::open(&rig_path, PipelineOptions::default()).unwrap();
        let mut whole = Pipeline::open(&rig_path, PipelineOptions::default()).unwrap();
        pushed.set_frame_period(1.0 / 15.0);
        whole.set_frame_period(1.0 / 15.0);
        let (mut a, mut b) = (sources(&rig_path), sources(&rig_path));
        let (mut from_push, mut from_process) = (Vec::new(), Vec::new());
        loop {
            let frames: Vec<_> = a.iter_mut().map(|s| s.next_frame().unwrap()).collect();
            let copies: Vec<_> = b.iter_mut().map(|s| s.next_frame().unwrap()).collect();
            if frames.iter().all(Option::is_none) {
                break;
            }
            for (camera, frame) in frames.iter().enumerate() {
                let frame = frame.as_ref().unwrap();
                pushed.push(camera, frame.t_s, &frame.as_yuv()).unwrap();
            }
            from_push.extend(std::iter::from_fn(|| pushed.pull()));
            let t_s = copies[0].as_ref().unwrap().t_s;
            let views: Vec<_> = copies.iter().map(|f| f.as_ref().map(|f| f.as_yuv())).collect();
            from_process.extend(whole.process(t_s, &views).unwrap());
        }
        from_push.extend(pushed.finish().unwrap());
        assert_eq!(from_push.len(), 60);
        assert_eq!(from_push, from_process);
        assert_eq!(pushed.frame_sets(), 30);
        // Both robots, every frame set, in the spec's t = k / 15.
        assert!(from_push.iter().all(|l| (l.t_s - l.frame as f64 / 15.0).abs() < 1e-6));
    }

    #[test]
    fn bad_input_is_an_error_naming_the_camera() {
        let rig_path = example_rig("bad");
        let mut pipeline = Pipeline::open(&rig_path, PipelineOptions::default()).unwrap();
        let frame = crate::frame::OwnedYuvFrame::filled(320, 240, [16, 128, 128]);
        let err = pipeline.push(7, 0.0, &frame.as_frame()).unwrap_err();
        assert!(err.to_string().contains("camera index 7"), "{err}");
        let mut short = frame.as_frame();
        short.y = &frame.y[..100];
        let err = pipeline.push(1, 0.0, &short).unwrap_err();
        assert!(err.to_string().contains("cam1") && err.to_string().contains("Y plane"), "{err}");
        let err = Pipeline::open(Path::new("/nonexistent/rig.json"), PipelineOptions::default())
            .unwrap_err();
        assert!(err.to_string().contains("/nonexistent/rig.json"), "{err}");
    }
}
