//! The embedding API: a synchronous [`Pipeline`] from YUV frames to pose
//! lines, on the CPU or the GPU backend. No async runtime, and no thread
//! outlives a call (`Auto`'s adapter probe ends before the backend is
//! used): the host pushes frames when it has them and pulls poses when it
//! wants them. The threaded runner of `nadir run` drives the same
//! `Pipeline` ([`Pipeline::submit_set`]).

use std::collections::VecDeque;
use std::path::Path;
use std::time::Instant;

use nadir_stitching::{load_or_fit, FitOptions, Rig, RigCalibration};
use nadir_tracking::{
    BlobTable, CeilingCamera, FrameSet, PoseLine, RigView, Tracker, TrackerConfig,
};

use crate::assemble::FrameSetAssembler;
use crate::detect::backend::{
    BackendChoice, BackendOpening, CameraFrame, DetectionBackend, HostDevice,
};
use crate::detect::ColourTable;
use crate::error::Error;
use crate::frame::{OwnedYuvFrame, YuvFrame};
use crate::video::yuv::{ColourMatrix, ColourRange, ColourStandard};

/// Settings of a [`Pipeline`].
#[derive(Debug, Clone)]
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
    /// The detection backend. `Auto` probes the adapters in the background
    /// while the rig loads.
    pub backend: BackendChoice,
    /// A host application's own wgpu device, for the GPU backend (`Gpu` or
    /// `Auto`): nadir then opens no device of its own.
    pub gpu_device: Option<HostDevice>,
    /// Frame sets the GPU backend may hold in flight before the oldest is
    /// waited for (1: each set's poses are ready when its last frame is
    /// pushed; more: poses come later, the device kept busier).
    pub sets_in_flight: usize,
    /// How printed tags are looked for (a fleet that wears some).
    #[cfg(feature = "tags")]
    pub tags: crate::detect::tags::TagSettings,
}

impl Default for PipelineOptions {
    fn default() -> Self {
        Self {
            tracker: TrackerConfig::default(),
            fit: FitOptions::default(),
            colours: None,
            accept_flagged_calibration: false,
            backend: BackendChoice::Cpu,
            gpu_device: None,
            sets_in_flight: 1,
            #[cfg(feature = "tags")]
            tags: Default::default(),
        }
    }
}

/// The whole pipeline for one rig, synchronous.
///
/// Push each camera's frame of a timestamp with [`Pipeline::push`]; frame
/// sets are assembled by [`FrameSetAssembler`]'s rule (the rule of `nadir
/// run`: a set's time is its earliest frame's, frames within half a frame
/// period belong together, a set goes on without a camera once another
/// has moved past it). Completed sets are detected, tracked, and their
/// pose lines queue up for [`Pipeline::pull`]. [`Pipeline::finish`]
/// completes the last set. [`Pipeline::process`] does all of it for a
/// whole frame set.
///
/// On the CPU backend a pushed frame is detected at once on the borrowed
/// planes; on the GPU backend it is copied (into pooled buffers) until its
/// set is complete, while [`Pipeline::process`] uploads borrowed planes
/// directly.
#[derive(Debug)]
pub struct Pipeline {
    camera_names: Vec<String>,
    /// Per camera, rig.md's `time_offset_s` (0 when absent).
    time_offsets_s: Vec<f64>,
    /// Each camera's `video` from the rig.
    camera_videos: Vec<String>,
    /// The ceiling cameras' calibrations (rig index), for the mosaic view.
    ceiling_calibrations: Vec<(usize, nadir_stitching::CameraCalibration)>,
    /// Each camera's image size from its camera_info: frames of another
    /// size would be mapped through the wrong model.
    image_sizes: Vec<Option<(u32, u32)>>,
    colours: ColourTable,
    /// Per camera, the colour standard its frames are read in.
    colour_standards: Vec<ColourStandard>,
    /// Per camera, the rig's `colour_matrix` and `colour_range`.
    colour_overrides: Vec<(Option<ColourMatrix>, Option<ColourRange>)>,
    backend: Backend,
    assembler: FrameSetAssembler<Pushed>,
    in_flight: VecDeque<SetInFlight>,
    sets_in_flight: usize,
    /// Buffers of pushed frames already uploaded, for the next copies.
    frame_pool: Vec<OwnedYuvFrame>,
    tracker: Tracker,
    next_frame: u64,
    tracked: VecDeque<TrackedSet>,
    /// Where every tracked table is recorded.
    record: Option<crate::wire::RecordWriter>,
    /// Where every tracked table's message goes besides (an edge node's
    /// publisher).
    observers: Vec<Box<dyn crate::wire::ObservationSink>>,
    /// Per camera: tables sent to the record and observers so far.
    sequences: Vec<u64>,
    /// Per camera: its declared frame rate, 0 when unknown (in its messages).
    frame_rates_hz: Vec<f32>,
    /// Whether tables are tracked; an edge node only detects and sends them.
    tracking: bool,
    /// The fleet's printed tags, if it wears any.
    #[cfg(feature = "tags")]
    tag_config: Option<crate::detect::tags::TagConfig>,
    /// Where the tracks of printed tags are expected next, for the scanners.
    #[cfg(feature = "tags")]
    tag_hints: std::sync::Arc<crate::detect::backend::TagHints>,
    /// Per robot id wearing a printed tag: its code, size and height, metres.
    #[cfg(feature = "tags")]
    tag_robots: std::collections::HashMap<String, (nadir_stitching::rig::TagCode, f64, f64)>,
    /// Per camera, its model where it is a calibrated ceiling camera.
    #[cfg(feature = "tags")]
    tag_models: Vec<Option<CeilingCamera>>,
    /// Per tag robot, its last line's frame set, time and position, for its
    /// motion.
    #[cfg(feature = "tags")]
    tag_last: std::collections::HashMap<String, (u64, f64, f64, f64)>,
}

/// The detection backend, or its opening still under way.
#[derive(Debug)]
enum Backend {
    Opening(Option<BackendOpening>),
    Open(Box<dyn DetectionBackend>),
}

/// A pushed frame waiting for its set: detected already, or a copy.
#[derive(Debug)]
enum Pushed {
    Table(BlobTable),
    /// A copy for the GPU backend, with its capture time.
    Frame(OwnedYuvFrame, f64),
}

/// A frame set between assembly and tracking.
#[derive(Debug)]
struct SetInFlight {
    t_s: f64,
    tables: Vec<BlobTable>,
    /// Whether the backend is detecting frames of it.
    detecting: bool,
    detect_s: f64,
}

/// One tracked frame set.
#[derive(Debug, Clone, PartialEq)]
pub struct TrackedSet {
    /// The set's number, from 0.
    pub frame: u64,
    /// The set's time, seconds.
    pub t_s: f64,
    /// Its pose lines.
    pub lines: Vec<PoseLine>,
    /// Seconds the caller's thread spent on its detection (the whole
    /// detection on the CPU backend; upload and waiting on the GPU).
    pub detect_s: f64,
    /// Seconds spent tracking it.
    pub track_s: f64,
}

impl Pipeline {
    /// Loads the rig at `rig_path`, its calibration cache beside it (fitting
    /// and caching cameras whose entry is missing or stale), and builds the
    /// pipeline; the backend is opened meanwhile.
    pub fn open(rig_path: &Path, options: PipelineOptions) -> Result<Self, Error> {
        let colours = options.colours.clone().unwrap_or_default();
        let opening = BackendOpening::start(options.backend, options.gpu_device.clone(), &colours);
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
                return Err(Error::FlaggedCalibration { cameras: flagged });
            }
            for camera in &flagged {
                tracing::warn!("{camera}: running with it as asked; its poses may be off");
            }
        }
        Self::with_backend(&rig, &calibration, options, opening)
    }

    /// A pipeline for a validated rig and its calibration.
    pub fn new(
        rig: &Rig,
        calibration: &RigCalibration,
        options: PipelineOptions,
    ) -> Result<Self, Error> {
        let colours = options.colours.clone().unwrap_or_default();
        let opening = BackendOpening::start(options.backend, options.gpu_device.clone(), &colours);
        Self::with_backend(rig, calibration, options, opening)
    }

    fn with_backend(
        rig: &Rig,
        calibration: &RigCalibration,
        options: PipelineOptions,
        opening: BackendOpening,
    ) -> Result<Self, Error> {
        // Built once: each model's making logs what the camera lacks.
        let models = ceiling_cameras(rig, calibration);
        let view = RigView::from_rig(rig, &models)?;
        let tracker = Tracker::new(view, options.tracker)?;
        #[cfg(feature = "tags")]
        let tag_models = {
            let mut by_index = vec![None; rig.cameras.len()];
            for (name, model) in models {
                if let Some(index) = rig.cameras.iter().position(|c| c.name == name) {
                    by_index[index] = Some(model);
                }
            }
            by_index
        };
        #[cfg(feature = "tags")]
        let tag_config = crate::detect::tags::TagConfig::for_fleet(&rig.fleet, options.tags)
            .map(|config| with_camera_decimation(config, rig, &tag_models));
        #[cfg(not(feature = "tags"))]
        if let Some(robot) = rig.fleet.iter().find(|r| r.marker.tag().is_some()) {
            return Err(Error::NoTagsFeature {
                robot: robot.id.clone(),
                family: robot.marker.family().name(),
            });
        }
        let camera_names: Vec<String> = rig.cameras.iter().map(|c| c.name.clone()).collect();
        let cameras = camera_names.len();
        let image_sizes = rig
            .cameras
            .iter()
            .map(|c| c.intrinsics.as_ref().map(|i| (i.width, i.height)))
            .collect();
        let ceiling_calibrations = rig
            .cameras
            .iter()
            .enumerate()
            .filter_map(|(index, c)| Some((index, calibration.calibration(&c.name)?.clone())))
            .collect();
        Ok(Self {
            ceiling_calibrations,
            camera_videos: rig.cameras.iter().map(|c| c.video.clone()).collect(),
            image_sizes,
            assembler: FrameSetAssembler::new(camera_names.len(), 1.0 / 30.0),
            time_offsets_s: rig.cameras.iter().map(|c| c.time_offset_s).collect(),
            camera_names,
            colours: options.colours.unwrap_or_default(),
            colour_standards: rig
                .cameras
                .iter()
                .map(|c| ColourStandard::BT601_LIMITED.overridden(c.colour_matrix, c.colour_range))
                .collect(),
            colour_overrides: rig
                .cameras
                .iter()
                .map(|c| (c.colour_matrix, c.colour_range))
                .collect(),
            backend: Backend::Opening(Some(opening)),
            in_flight: VecDeque::new(),
            sets_in_flight: options.sets_in_flight.max(1),
            frame_pool: Vec::new(),
            tracker,
            record: None,
            observers: Vec::new(),
            sequences: vec![0; cameras],
            frame_rates_hz: vec![0.0; cameras],
            tracking: true,
            next_frame: 0,
            tracked: VecDeque::new(),
            #[cfg(feature = "tags")]
            tag_config,
            #[cfg(feature = "tags")]
            tag_hints: Default::default(),
            #[cfg(feature = "tags")]
            tag_robots: rig
                .fleet
                .iter()
                .filter_map(|r| match &r.marker {
                    nadir_stitching::rig::Marker::Tag { code, size_m, height_m } => {
                        Some((r.id.clone(), (code.clone(), *size_m, *height_m)))
                    }
                    _ => None,
                })
                .collect(),
            #[cfg(feature = "tags")]
            tag_last: Default::default(),
            #[cfg(feature = "tags")]
            tag_models,
        })
    }

    /// The cameras, in rig order: `push`'s camera index points into this.
    pub fn camera_names(&self) -> &[String] {
        &self.camera_names
    }

    /// Each camera's name and `video` source, in rig order.
    pub fn sources(&self) -> Vec<(String, String)> {
        self.camera_names.iter().cloned().zip(self.camera_videos.iter().cloned()).collect()
    }

    /// The floor models of the cameras a mosaic can show (rig index, model):
    /// the ceiling cameras with camera_info (its image size); a camera
    /// without one is left out, with a warning.
    pub fn mosaic_cameras(&self) -> Result<Vec<(usize, nadir_stitching::MosaicCamera)>, Error> {
        let mut cameras = Vec::new();
        for (index, calibration) in &self.ceiling_calibrations {
            let Some((width, height)) = self.image_size(*index) else {
                tracing::warn!(
                    "camera {:?} has no camera_info: the mosaic view leaves it out (it needs the image size)",
                    self.camera_names[*index]
                );
                continue;
            };
            let model =
                nadir_stitching::MosaicCamera::from_calibration(calibration, width, height)?;
            cameras.push((*index, model));
        }
        if cameras.is_empty() {
            return Err(Error::Mosaic {
                reason: "no ceiling camera with camera_info to draw".into(),
            });
        }
        Ok(cameras)
    }

    /// Camera `camera`'s image size per its camera_info, if it has one.
    pub fn image_size(&self, camera: usize) -> Option<(u32, u32)> {
        self.image_sizes.get(camera).copied().flatten()
    }

    /// The measured scatter of strip tags about their strips in camera
    /// `camera`, pixels ([`Tracker::tag_scatter_px`]).
    pub fn tag_scatter_px(&self, camera: usize) -> Option<f64> {
        self.tracker.tag_scatter_px(camera)
    }

    /// Lines the tracker did not write so far because their `sigma` was
    /// above [`TrackerConfig::max_sigma_m`].
    pub fn withheld_lines(&self) -> u64 {
        self.tracker.withheld_lines()
    }

    /// The colour table every backend classifies with.
    pub fn colours(&self) -> &ColourTable {
        &self.colours
    }

    /// Camera `camera`'s frames are read in `standard` from now on (what its
    /// stream says, with the rig's override applied: see
    /// [`Pipeline::colour_of_stream`]). Until set, a camera's standard is
    /// BT.601 limited range with the rig's override applied.
    pub fn set_camera_colour(&mut self, camera: usize, standard: ColourStandard) {
        if let Some(slot) = self.colour_standards.get_mut(camera) {
            *slot = standard;
        }
    }

    /// The colour standard camera `camera`'s frames are read in.
    pub fn camera_colour(&self, camera: usize) -> ColourStandard {
        self.colour_standards.get(camera).copied().unwrap_or_default()
    }

    /// What camera `camera`'s frames are to be read in when its stream
    /// says `stream`: the rig's `colour_matrix` and `colour_range` win.
    pub fn colour_of_stream(&self, camera: usize, stream: ColourStandard) -> ColourStandard {
        let (matrix, range) = self.colour_override(camera);
        stream.overridden(matrix, range)
    }

    /// The rig's `colour_matrix` and `colour_range` of camera `camera`.
    pub fn colour_override(&self, camera: usize) -> (Option<ColourMatrix>, Option<ColourRange>) {
        self.colour_overrides.get(camera).copied().unwrap_or_default()
    }

    /// Sets the nominal frame period, used to tell timestamps of one frame
    /// set (within half a period) from the next. Default 1/30 s.
    pub fn set_frame_period(&mut self, period_s: f64) {
        self.assembler.set_period(period_s);
    }

    /// Sets camera `camera`'s own frame period (cameras at several rates):
    /// frame sets follow the fastest camera, and set the nominal period to
    /// the fastest's with [`Pipeline::set_frame_period`].
    pub fn set_camera_frame_period(&mut self, camera: usize, period_s: f64) {
        self.assembler.set_camera_period(camera, period_s);
        if let Some(rate) = self.frame_rates_hz.get_mut(camera) {
            *rate = (1.0 / period_s) as f32;
        }
    }

    /// The nominal frame period, seconds.
    pub fn frame_period_s(&self) -> f64 {
        self.assembler.period_s()
    }

    /// Sets how many frame sets the GPU backend may hold in flight (at
    /// least 1, at most the backend's own limit).
    pub fn set_sets_in_flight(&mut self, sets: usize) {
        self.sets_in_flight = sets.max(1);
    }

    /// The detection backend, opening it if its probe is still running.
    pub fn backend(&mut self) -> Result<&mut dyn DetectionBackend, Error> {
        if let Backend::Opening(opening) = &mut self.backend {
            let opened = opening.take().map(BackendOpening::finish);
            let (backend, reason) = match opened {
                Some(opened) => opened?,
                None => unreachable!("an opening is finished once"),
            };
            tracing::info!("detection backend: {reason}");
            let mut backend = backend;
            *backend.tags() = self.tag_stage();
            self.backend = Backend::Open(backend);
        }
        match &mut self.backend {
            Backend::Open(backend) => Ok(backend.as_mut()),
            Backend::Opening(_) => unreachable!("opened above"),
        }
    }

    /// A printed-tag stage for this rig's fleet (one per detecting thread:
    /// the runner's cameras); it finds nothing if the fleet wears no tag.
    pub fn tag_stage(&self) -> crate::detect::backend::TagStage {
        #[cfg(feature = "tags")]
        return crate::detect::backend::TagStage::new(
            self.tag_config.clone(),
            Some(self.tag_hints.clone()),
        );
        #[cfg(not(feature = "tags"))]
        crate::detect::backend::TagStage::default()
    }

    /// Files at full speed, scanned in the cameras' threads (sets
    /// `period_s` apart): each frame takes the printed-tag hints of the set
    /// its camera's frame before joined, waiting for the tracker to get
    /// there (until `stop`), so that the pose lines do not depend on the
    /// threads' schedule ([`crate::detect::backend::TagHints`]).
    /// A pipeline that only detects (an edge node) hints nothing: no wait.
    pub fn lockstep_tag_hints(
        &self,
        period_s: f64,
        stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
    ) {
        #[cfg(feature = "tags")]
        if self.tracking {
            self.tag_hints.lockstep(period_s, stop);
        }
        #[cfg(not(feature = "tags"))]
        let _ = (period_s, stop);
    }

    /// Whether frames are detected one by one as they come (the CPU
    /// backend), rather than a set at a time.
    pub fn detects_singly(&mut self) -> Result<bool, Error> {
        Ok(self.backend()?.detects_singly())
    }

    /// Frames dropped for coming at or before a frame set already tracked.
    pub fn late_frames(&self) -> u64 {
        self.assembler.late()
    }

    /// Camera `camera`'s rig.md `time_offset_s` (0 when absent), seconds.
    pub fn time_offset_s(&self, camera: usize) -> f64 {
        self.time_offsets_s.get(camera).copied().unwrap_or(0.0)
    }

    /// Pushes camera `camera`'s frame taken at its own stream time `t_s`
    /// (the camera's `time_offset_s` is added): it joins the frame set
    /// nearest in time, and its observations are moved to the set's time
    /// by the tracks' motion.
    pub fn push(&mut self, camera: usize, t_s: f64, frame: &YuvFrame<'_>) -> Result<(), Error> {
        self.check_frame(camera, frame)?;
        let t_s = t_s + self.time_offset_s(camera);
        let pushed = if self.backend()?.detects_singly() {
            let colour = self.camera_colour(camera);
            let backend = self.backend()?;
            backend.submit(&[CameraFrame {
                camera,
                frame: *frame,
                capture_t_s: Some(t_s),
                colour,
            }])?;
            let table = backend.collect(true)?.and_then(|mut t| t.pop());
            Pushed::Table(table.expect("a CPU set is done when submitted"))
        } else {
            let mut copy =
                self.frame_pool.pop().unwrap_or_else(|| OwnedYuvFrame::filled(0, 0, [0; 3]));
            copy.copy_from(frame);
            Pushed::Frame(copy, t_s)
        };
        self.assembler.offer(camera, t_s, pushed);
        self.submit_assembled(|_| true)
    }

    /// Pushes a blob table made elsewhere (an edge node, a GPU batch),
    /// taken at the camera's own stream time `t_s` (its `time_offset_s`
    /// is added; the table's capture time is set to the result).
    pub fn push_table(&mut self, mut table: BlobTable, t_s: f64) -> Result<(), Error> {
        self.check_camera(table.camera)?;
        let t_s = t_s + self.time_offset_s(table.camera);
        table.capture_t_s = Some(t_s);
        self.assembler.offer(table.camera, t_s, Pushed::Table(table));
        self.submit_assembled(|_| true)
    }

    /// Submits every set the assembler can decide.
    fn submit_assembled(&mut self, waits_for: impl Fn(usize) -> bool) -> Result<(), Error> {
        while let Some(set) = self.assembler.next_set(&waits_for) {
            let mut tables = Vec::new();
            let mut copies = Vec::new();
            for (camera, member) in set.members.into_iter().enumerate() {
                match member {
                    Some(Pushed::Table(table)) => tables.push(table),
                    Some(Pushed::Frame(frame, t_s)) => copies.push((camera, frame, t_s)),
                    None => {}
                }
            }
            let frames: Vec<_> = copies
                .iter()
                .map(|(camera, f, t_s)| CameraFrame {
                    camera: *camera,
                    frame: f.as_frame(),
                    capture_t_s: Some(*t_s),
                    colour: self.camera_colour(*camera),
                })
                .collect();
            self.submit_set(set.t_s, tables, &frames)?;
            self.frame_pool.extend(copies.into_iter().map(|(_, frame, _)| frame));
        }
        Ok(())
    }

    /// Processes a whole frame set at once: `frames[i]` is camera i's frame
    /// or `None`; returns its pose lines (and any queued before).
    pub fn process(
        &mut self,
        t_s: f64,
        frames: &[Option<YuvFrame<'_>>],
    ) -> Result<Vec<PoseLine>, Error> {
        self.submit_assembled(|_| false)?;
        let mut present = Vec::new();
        for (camera, frame) in frames.iter().enumerate() {
            if let Some(frame) = frame {
                self.check_frame(camera, frame)?;
                // A whole set at once: every frame at the set's time.
                let colour = self.camera_colour(camera);
                present.push(CameraFrame { camera, frame: *frame, capture_t_s: None, colour });
            }
        }
        self.submit_set(t_s, Vec::new(), &present)?;
        self.finish()
    }

    /// Tracks a frame set whose blob tables were made elsewhere (an edge
    /// node): `tables[i]` is camera i's table or `None`. Returns its pose
    /// lines (and any queued).
    pub fn process_tables(
        &mut self,
        t_s: f64,
        tables: Vec<Option<BlobTable>>,
    ) -> Result<Vec<PoseLine>, Error> {
        self.submit_assembled(|_| false)?;
        let tables: Vec<BlobTable> = tables.into_iter().flatten().collect();
        for table in &tables {
            self.check_camera(table.camera)?;
        }
        self.submit_set(t_s, tables, &[])?;
        self.finish()
    }

    /// Queues one assembled frame set: `tables` detected already, `frames`
    /// for the backend. Tracks every set whose detection is done, waiting
    /// for the oldest while the sets in flight are at their limit. The
    /// runner of `nadir run` calls this; take results with
    /// [`Pipeline::next_tracked`] (or [`Pipeline::pull`]).
    pub fn submit_set(
        &mut self,
        t_s: f64,
        tables: Vec<BlobTable>,
        frames: &[CameraFrame<'_>],
    ) -> Result<(), Error> {
        let detecting = !frames.is_empty();
        let mut detect_s = 0.0;
        if detecting {
            let limit = self.sets_in_flight.min(self.backend()?.max_in_flight()).max(1);
            while self.backend()?.in_flight() >= limit {
                self.track_done(true)?;
            }
            let started = Instant::now();
            let _span = tracing::info_span!("detect_submit", cameras = frames.len()).entered();
            self.backend()?.submit(frames)?;
            detect_s = started.elapsed().as_secs_f64();
        }
        self.in_flight.push_back(SetInFlight { t_s, tables, detecting, detect_s });
        self.track_done(false)
    }

    /// Tracks the sets in flight in order as far as their detection is
    /// done; with `wait`, waits for the oldest one's.
    fn track_done(&mut self, mut wait: bool) -> Result<(), Error> {
        while let Some(front) = self.in_flight.front() {
            if front.detecting {
                let started = Instant::now();
                let Some(detected) = self.backend()?.collect(wait)? else { break };
                let front = self.in_flight.front_mut().expect("checked above");
                front.tables.extend(detected);
                front.detect_s += started.elapsed().as_secs_f64();
            }
            let set = self.in_flight.pop_front().expect("checked above");
            self.track(set)?;
            wait = false;
        }
        Ok(())
    }

    /// Records every table tracked from now on to `writer` (the wire
    /// format: [`crate::wire`]); [`Pipeline::finish_record`] flushes it.
    pub fn record_to(&mut self, writer: crate::wire::RecordWriter) {
        self.record = Some(writer);
    }

    /// Flushes and closes the record, if there is one: (messages, bytes).
    pub fn finish_record(&mut self) -> Result<Option<(u64, u64)>, Error> {
        self.record.take().map(|writer| writer.finish()).transpose()
    }

    /// Hands every table from now on, as its wire message, to `sink` too
    /// (an edge node's publisher).
    pub fn observe_to(&mut self, sink: Box<dyn crate::wire::ObservationSink>) {
        self.observers.push(sink);
    }

    /// Detects and hands tables to the record and observers, but tracks
    /// nothing (an edge node: fusion and tracking run elsewhere). Frame sets
    /// are still counted and come out of [`Pipeline::next_tracked`], empty.
    pub fn detect_only(&mut self) {
        self.tracking = false;
    }

    /// Sends `tables` (tracked in the next frame set, at `t_s`) to the
    /// record and the observers.
    fn send_observations(&mut self, t_s: f64, tables: &[BlobTable]) -> Result<(), Error> {
        if self.record.is_none() && self.observers.is_empty() {
            return Ok(());
        }
        for table in tables {
            let camera = table.camera;
            let size = self.image_sizes.get(camera).copied().flatten().unwrap_or((
                table.width_cells.saturating_mul(table.cell_size_px),
                table.height_cells.saturating_mul(table.cell_size_px),
            ));
            let mut message = crate::wire::Observation::of_table(
                table,
                &self.camera_names[camera],
                size,
                self.sequences[camera],
                self.next_frame,
                t_s,
            );
            message.frame_rate_hz = self.frame_rates_hz[camera];
            self.sequences[camera] += 1;
            if let Some(writer) = &mut self.record {
                writer.write(&message)?;
            }
            for observer in &mut self.observers {
                observer.send(&message)?;
            }
        }
        Ok(())
    }

    fn track(&mut self, mut set: SetInFlight) -> Result<(), Error> {
        let started = Instant::now();
        let _span = tracing::info_span!("track", frame_set = self.next_frame).entered();
        set.tables.sort_by_key(|table| table.camera);
        self.send_observations(set.t_s, &set.tables)?;
        let lines = if self.tracking {
            let frame_set = FrameSet { t_s: set.t_s, frame: self.next_frame, tables: set.tables };
            self.tracker.process(&frame_set)?
        } else {
            Vec::new()
        };
        #[cfg(feature = "tags")]
        {
            let withheld = self.tracker.withheld().to_vec();
            self.hint_tags(set.t_s, lines.iter().chain(&withheld));
        }
        self.tracked.push_back(TrackedSet {
            frame: self.next_frame,
            t_s: set.t_s,
            lines,
            detect_s: set.detect_s,
            track_s: started.elapsed().as_secs_f64(),
        });
        self.next_frame += 1;
        Ok(())
    }

    /// Where each camera's scanner should look for printed tags next: a
    /// box around every tag track's position (a coasting track's is its
    /// prediction) at its print's height, grown by the print's half
    /// diagonal, 5 cm of motion and twice the line's sigma (at most
    /// 0.15 m); the print's
    /// corners there, turned to the line's heading; and its motion since
    /// the robot's line before.
    #[cfg(feature = "tags")]
    fn hint_tags<'a>(&mut self, set_t_s: f64, lines: impl Iterator<Item = &'a PoseLine>) {
        use crate::detect::backend::TagHint;
        if self.tag_robots.is_empty() {
            return;
        }
        let mut hints: Vec<Vec<TagHint>> = vec![Vec::new(); self.tag_models.len()];
        for line in lines {
            let Some((code, size_m, height_m)) =
                line.id.as_ref().and_then(|id| self.tag_robots.get(id))
            else {
                continue;
            };
            let (size_m, height_m) = (*size_m, *height_m);
            let at = nadir_stitching::FloorPoint::new(line.x_m, line.y_m);
            let id = line.id.clone().unwrap_or_default();
            // Metres per set since the robot's line before, and the sets'
            // period there.
            let (velocity, period_s) =
                match self.tag_last.insert(id, (line.frame, line.t_s, line.x_m, line.y_m)) {
                    Some((frame, t_s, x, y)) if frame < line.frame && t_s < line.t_s => {
                        let sets = (line.frame - frame) as f64;
                        ([(line.x_m - x) / sets, (line.y_m - y) / sets], (line.t_s - t_s) / sets)
                    }
                    _ => ([0.0; 2], f64::INFINITY),
                };
            let next =
                nadir_stitching::FloorPoint::new(line.x_m + velocity[0], line.y_m + velocity[1]);
            // Twice the sigma, at most 0.15 m: a withheld or long-coasting
            // track's box would otherwise grow to whole frames.
            let reach_m =
                size_m * std::f64::consts::FRAC_1_SQRT_2 + 0.05 + (2.0 * line.sigma_m).min(0.15);
            for (camera, model) in self.tag_models.iter().enumerate() {
                let Some(model) = model else { continue };
                let Some(pixel) = model.plane_to_pixel(at, height_m) else { continue };
                let Some(metres_per_px) = model.metres_per_pixel_at(pixel, height_m) else {
                    continue;
                };
                let reach = reach_m / metres_per_px;
                let (u, v) = (pixel.0.x, pixel.0.y);
                let motion_px = model
                    .plane_to_pixel(next, height_m)
                    .map_or([0.0; 2], |p| [p.0.x - u, p.0.y - v]);
                let velocity_px_per_s = motion_px.map(|m| m / period_s);
                let corners_px = line.heading_rad.and_then(|heading| {
                    let mut corners = [[0.0; 2]; 4];
                    for (corner, floor) in
                        corners.iter_mut().zip(nadir_tracking::print_corners(at, heading, size_m))
                    {
                        let p = model.plane_to_pixel(floor, height_m)?;
                        *corner = [p.0.x, p.0.y];
                    }
                    Some(corners)
                });
                hints[camera].push(TagHint {
                    code: code.clone(),
                    window_px: [u - reach, v - reach, u + reach, v + reach],
                    corners_px,
                    motion_px,
                    velocity_px_per_s,
                    t_s: Some(line.t_s),
                });
            }
        }
        self.tag_hints.set(set_t_s, hints);
    }

    /// The oldest tracked set not yet taken; with `wait`, waits for the
    /// sets in flight. `None` when nothing is left (or, without `wait`,
    /// nothing is done yet).
    pub fn next_tracked(&mut self, wait: bool) -> Result<Option<TrackedSet>, Error> {
        if self.tracked.is_empty() && !self.in_flight.is_empty() {
            self.track_done(wait)?;
        }
        Ok(self.tracked.pop_front())
    }

    /// The next queued pose line.
    pub fn pull(&mut self) -> Option<PoseLine> {
        loop {
            let front = self.tracked.front_mut()?;
            if !front.lines.is_empty() {
                return Some(front.lines.remove(0));
            }
            self.tracked.pop_front();
        }
    }

    /// Completes the frame set in progress (end of input), waits for every
    /// set in flight and returns every queued line.
    pub fn finish(&mut self) -> Result<Vec<PoseLine>, Error> {
        self.submit_assembled(|_| false)?;
        while !self.in_flight.is_empty() {
            self.track_done(true)?;
        }
        Ok(self.tracked.drain(..).flat_map(|set| set.lines).collect())
    }

    /// Frame sets tracked so far.
    pub fn frame_sets(&self) -> u64 {
        self.next_frame
    }

    fn check_camera(&self, camera: usize) -> Result<(), Error> {
        let cameras = self.camera_names.len();
        if camera >= cameras {
            return Err(Error::UnknownCamera { index: camera, cameras });
        }
        Ok(())
    }

    /// A frame's camera, size and planes, before any backend sees it.
    fn check_frame(&self, camera: usize, frame: &YuvFrame<'_>) -> Result<(), Error> {
        self.check_camera(camera)?;
        let name = || self.camera_names[camera].clone();
        if let Some(expected) = self.image_size(camera) {
            if (frame.width, frame.height) != expected {
                return Err(Error::ImageSize {
                    camera: name(),
                    got: (frame.width, frame.height),
                    expected,
                });
            }
        }
        frame
            .validate()
            .map_err(|source| Error::Frame { camera: format!("{:?}", name()), fault: source })
    }
}

/// `config` with each camera's decimation, where its settings leave it to
/// the cameras: [`crate::detect::tags::decimation_for`] the fleet's
/// smallest AprilTag or ArUco tag in pixels anywhere in the camera's view
/// (its corners, edges' middles and centre, at the print's height). A
/// camera whose model or image size is not known finds quads at full
/// resolution. The choice is logged per camera.
#[cfg(feature = "tags")]
fn with_camera_decimation(
    config: crate::detect::tags::TagConfig,
    rig: &Rig,
    models: &[Option<CeilingCamera>],
) -> crate::detect::tags::TagConfig {
    use nadir_stitching::rig::{Marker, TagCode};
    if config.settings().decimate.is_some() || !config.has_quad_tags() {
        return config;
    }
    let quads: Vec<(f64, f64)> = rig
        .fleet
        .iter()
        .filter_map(|robot| match &robot.marker {
            Marker::Tag { code, size_m, height_m } if !matches!(code, TagCode::Qr { .. }) => {
                Some((*size_m, *height_m))
            }
            _ => None,
        })
        .collect();
    let mut decimation = vec![1.0; rig.cameras.len()];
    for (index, camera) in rig.cameras.iter().enumerate() {
        let Some(Some(model)) = models.get(index) else { continue };
        let Some((width, height)) = model.image_size() else { continue };
        let (w, h) = (f64::from(width) - 1.0, f64::from(height) - 1.0);
        let mut smallest_px = f64::INFINITY;
        for (u, v) in [0.0, 0.5, 1.0].into_iter().flat_map(|a| [0.0, 0.5, 1.0].map(|b| (a, b))) {
            let pixel = nadir_stitching::PixelPoint::new(u * w, v * h);
            for &(size_m, height_m) in &quads {
                match model.metres_per_pixel_at(pixel, height_m) {
                    Some(metres_per_px) if metres_per_px > 0.0 => {
                        smallest_px = smallest_px.min(size_m / metres_per_px);
                    }
                    // A view that does not reach the plane there: no guess.
                    _ => smallest_px = 0.0,
                }
            }
        }
        if smallest_px.is_finite() {
            decimation[index] = crate::detect::tags::decimation_for(smallest_px);
            tracing::info!(
                "camera \"{}\": printed tags at least {smallest_px:.0} px a side, quads found \
                 at 1/{} resolution (--tag-decimate auto)",
                camera.name,
                decimation[index]
            );
        }
    }
    config.with_camera_decimation(decimation)
}

/// Each calibrated camera's model for the tracker.
pub(crate) fn ceiling_cameras(
    rig: &Rig,
    calibration: &RigCalibration,
) -> Vec<(String, CeilingCamera)> {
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
                CeilingCamera::Homography { homography: fit.homography.clone(), image_size: None }
            }
        };
        calibrated.push((camera.name.clone(), model));
    }
    calibrated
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

    /// Every pose line of the example scene, pushed frame by frame.
    fn pushed_lines(rig_path: &Path, options: PipelineOptions) -> Vec<PoseLine> {
        let mut pipeline = Pipeline::open(rig_path, options).unwrap();
        pipeline.set_frame_period(1.0 / 15.0);
        let mut sources = sources(rig_path);
        let mut lines = Vec::new();
        loop {
            let frames: Vec<_> = sources.iter_mut().map(|s| s.next_frame().unwrap()).collect();
            if frames.iter().all(Option::is_none) {
                break;
            }
            for (camera, frame) in
                frames.iter().enumerate().filter_map(|(c, f)| Some((c, f.as_ref()?)))
            {
                pipeline.push(camera, frame.t_s, &frame.as_yuv()).unwrap();
            }
            lines.extend(std::iter::from_fn(|| pipeline.pull()));
        }
        lines.extend(pipeline.finish().unwrap());
        lines
    }

    #[cfg(feature = "gpu")]
    #[test]
    fn a_hosts_own_device_runs_the_gpu_backend_with_the_cpus_poses() {
        use crate::gpu::GpuContext;
        let rig_path = example_rig("host-gpu");
        let cpu = pushed_lines(&rig_path, PipelineOptions::default());
        assert_eq!(cpu.len(), 60);
        // The host opens a device for its own work and lends it to nadir.
        let host = GpuContext::new().expect("GPU tests need lavapipe (make test installs it)");
        let lent = GpuContext::from_host(
            host.adapter_info().clone(),
            host.device().clone(),
            host.queue().clone(),
        );
        for sets_in_flight in [1, 4] {
            let options = PipelineOptions {
                backend: BackendChoice::Gpu,
                gpu_device: Some(lent.clone()),
                sets_in_flight,
                ..PipelineOptions::default()
            };
            assert_eq!(pushed_lines(&rig_path, options), cpu, "{sets_in_flight} sets in flight");
        }
        // Whole sets through `process` on the GPU: the same again.
        let options = PipelineOptions {
            backend: BackendChoice::Gpu,
            gpu_device: Some(lent),
            ..PipelineOptions::default()
        };
        let mut pipeline = Pipeline::open(&rig_path, options).unwrap();
        pipeline.set_frame_period(1.0 / 15.0);
        let mut sources = sources(&rig_path);
        let mut whole = Vec::new();
        loop {
            let frames: Vec<_> = sources.iter_mut().map(|s| s.next_frame().unwrap()).collect();
            let Some(t_s) = frames.iter().flatten().map(|f| f.t_s).reduce(f64::min) else { break };
            let views: Vec<_> = frames.iter().map(|f| f.as_ref().map(|f| f.as_yuv())).collect();
            whole.extend(pipeline.process(t_s, &views).unwrap());
        }
        assert_eq!(whole, cpu);
    }

    #[test]
    fn a_late_frame_is_dropped_and_counted_not_tracked_back_in_time() {
        let rig_path = example_rig("late");
        let mut pipeline = Pipeline::open(&rig_path, PipelineOptions::default()).unwrap();
        let grey = crate::frame::OwnedYuvFrame::filled(320, 240, [126, 128, 128]);
        for (camera, t_s) in [(0, 0.0), (1, 0.0), (0, 1.0), (1, 1.0), (0, 0.5)] {
            pipeline.push(camera, t_s, &grey.as_frame()).unwrap();
        }
        assert_eq!((pipeline.frame_sets(), pipeline.late_frames()), (2, 1));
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
