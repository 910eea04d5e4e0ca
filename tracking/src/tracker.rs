//! The tracker: frame sets of blob tables in, one pose line per track out.
//!
//! Per frame set: every track is predicted to the frame set's time; each
//! ceiling camera's table is decoded (rings, then strips); each carried
//! camera's table locates its robot from the beacons; the observations of
//! one robot are fused; loose blobs are matched to the remaining tag slots
//! of every strip track (fragments.rs); then lines are written.
//!
//! The track lifecycle is documented on [`Tracker`].

use std::collections::BTreeMap;

use nadir_stitching::rig::Marker;
use nadir_stitching::{FloorPoint, PixelPoint};
use serde::{Deserialize, Serialize};

use crate::blob::BlobTable;
use crate::clipped::{self, MarkerPose, Part};
use crate::fleet::FleetIndex;
use crate::fragments::{associate, fragment_fix, FixCameras, Layout, LooseBlob};
use crate::fusion::{fuse, Observation};
use crate::inside_out::BeaconIndex;
use crate::kalman::{CoastDecay, PoseFilter, TurnChange};
use crate::observe::{eigenvalues, floor_blob, FloorBlob, Precision};
use crate::pose::PoseLine;
use crate::rig_view::{CameraMount, CameraView, RigView};
use crate::rings::find_rings;
use crate::scatter::StripScatter;
use crate::strip::{decode_strips, is_tag, DecoderTolerances, Scatter};
use crate::{CeilingCamera, Error};

/// Error of a border-cut part's centroid against a whole tag's, as a factor.
const CUT_PART_SIGMA_FACTOR: f64 = 1.5;
/// Accepted ratio of a cut rings marker's blobs' area to its visible disc's.
const CUT_RINGS_AREA_RATIO: (f64, f64) = (0.6, 1.3);

/// Accepted ratio of a rings sighting's inner radius to the marker's r/3.
const RINGS_SIZE_RATIO: (f64, f64) = (0.6, 1.5);
/// Loose blobs: area on the marker plane relative to s^2 (cut tags are small).
const LOOSE_AREA_RATIO: (f64, f64) = (0.05, 1.7);
/// Loose blobs: largest sqrt(eigenvalue) relative to s (a whole tag has 0.29).
const LOOSE_MAX_EXTENT: f64 = 0.45;

/// One timestamp's blob tables, one per camera that delivered a frame.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameSet {
    /// Stream time, seconds (markers.md: frame k of a 30 fps file has t = k / 30).
    pub t_s: f64,
    /// Index of the frame set, from 0.
    pub frame: u64,
    /// At most one table per camera; a camera without a table saw nothing.
    pub tables: Vec<BlobTable>,
}

/// The farthest a table's capture time may lie from its frame set's,
/// seconds: observations are moved by their track's motion over at most
/// this (a frame set holds frames within half a period of its time).
pub const MAX_CAPTURE_LEAD_S: f64 = 0.5;

/// Tracker settings; every field has a default.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrackerConfig {
    /// How long a track coasts unseen before it is dropped, seconds.
    pub coast_s: f64,
    /// Expected centroid error of a whole blob, pixels.
    pub centroid_sigma_px: f64,
    /// Growth of that error towards the image corners: the factor is
    /// 1 + gain * r^2, r = 1 at the corners.
    pub edge_sigma_gain: f64,
    /// White-noise acceleration of the motion model, m/s^2.
    pub acceleration_sigma_mps2: f64,
    /// White-noise angular acceleration, rad/s^2, of a robot that keeps
    /// its turn (straight, standing or turning steadily).
    pub angular_acceleration_sigma_radps2: f64,
    /// The angular acceleration noise added, rad/s^2, for a frame whose
    /// heading measurement shows a change of turn (a robot starting or
    /// ending a turn).
    pub turn_change_sigma_radps2: f64,
    /// A heading measurement this many sigmas from the prediction shows
    /// such a change.
    pub turn_change_gate_sigmas: f64,
    /// So does one this far from it, radians, and more than half its own
    /// sigma (a noisy camera's sigmas would let a turn's start lag
    /// further; a weak heading, two cut tags at a border, is no sign of
    /// one).
    pub turn_change_gate_rad: f64,
    /// Observations of one robot farther apart than this are not fused, metres.
    pub fusion_gate_m: f64,
    /// Largest distance between a loose blob and a track's tag slot,
    /// metres; widened by twice the track's position error, up to double.
    pub association_gate_m: f64,
    /// A decode farther than this from the prediction restarts the filter, metres.
    pub reacquire_jump_m: f64,
    /// A line whose `sigma` is above this is not written (its track goes
    /// on), metres: a robot's controller must not act on a guess.
    pub max_sigma_m: f64,
    /// The calibration's own error on the floor, metres, added (in
    /// quadrature) to every line's `sigma`: it is the same in every frame,
    /// so the filter cannot average it away as it does the centroids'
    /// noise. Floor points measured to a few millimetres leave about that.
    pub calibration_sigma_m: f64,
    /// A coasting track keeps its speed this long, seconds: long enough
    /// to cross an uncovered strip between cameras at pace (0.4 s for
    /// 0.6 m at 1.5 m/s) or to bridge missed frames.
    pub coast_speed_hold_s: f64,
    /// After that its speed decays with this time constant, seconds
    /// (robots stop: a lost robot is not extrapolated on at its last
    /// speed for ever).
    pub coast_speed_decay_s: f64,
    /// While a track coasts, or is seen only through observations that
    /// give no heading, its turn rate decays with this time constant,
    /// seconds (robots stop and turn in place).
    pub coast_turn_decay_s: f64,
    /// While a track coasts, its heading stays within this angle of its
    /// last measured heading, radians.
    pub coast_max_turn_rad: f64,
    /// How long a track coasts while its estimate lies where no ceiling
    /// camera could see its marker (a robot parked in an uncovered strip
    /// between cameras), seconds; `coast_s` applies where one could.
    pub unseen_coast_s: f64,
    /// The strip decoder's tolerances.
    pub decoder: DecoderTolerances,
}

impl Default for TrackerConfig {
    fn default() -> Self {
        Self {
            coast_s: 2.0,
            centroid_sigma_px: 0.5,
            edge_sigma_gain: 1.0,
            acceleration_sigma_mps2: 0.5,
            angular_acceleration_sigma_radps2: 0.1,
            turn_change_sigma_radps2: 13.0,
            turn_change_gate_sigmas: 2.5,
            turn_change_gate_rad: 0.05,
            fusion_gate_m: 0.25,
            association_gate_m: 0.1,
            reacquire_jump_m: 0.5,
            max_sigma_m: 0.25,
            calibration_sigma_m: 0.003,
            coast_speed_hold_s: 0.5,
            coast_speed_decay_s: 1.0,
            coast_turn_decay_s: 0.5,
            coast_max_turn_rad: 0.5,
            unseen_coast_s: 30.0,
            decoder: DecoderTolerances::default(),
        }
    }
}

impl TrackerConfig {
    /// Checks every setting (finite, positive or non-negative as each
    /// needs); the error names the field.
    pub fn check(&self) -> Result<(), Error> {
        let fields = [
            ("coast_s", self.coast_s, true),
            ("centroid_sigma_px", self.centroid_sigma_px, false),
            ("edge_sigma_gain", self.edge_sigma_gain, true),
            ("acceleration_sigma_mps2", self.acceleration_sigma_mps2, false),
            ("angular_acceleration_sigma_radps2", self.angular_acceleration_sigma_radps2, false),
            ("turn_change_sigma_radps2", self.turn_change_sigma_radps2, true),
            ("turn_change_gate_sigmas", self.turn_change_gate_sigmas, false),
            ("turn_change_gate_rad", self.turn_change_gate_rad, false),
            ("fusion_gate_m", self.fusion_gate_m, false),
            ("association_gate_m", self.association_gate_m, true),
            ("reacquire_jump_m", self.reacquire_jump_m, false),
            ("max_sigma_m", self.max_sigma_m, false),
            ("calibration_sigma_m", self.calibration_sigma_m, true),
            ("coast_speed_hold_s", self.coast_speed_hold_s, true),
            ("coast_speed_decay_s", self.coast_speed_decay_s, false),
            ("coast_turn_decay_s", self.coast_turn_decay_s, false),
            ("coast_max_turn_rad", self.coast_max_turn_rad, true),
            ("unseen_coast_s", self.unseen_coast_s, true),
        ];
        for (field, value, zero_ok) in fields {
            if !value.is_finite() || value < 0.0 || (value == 0.0 && !zero_ok) {
                let need = if zero_ok { ">= 0" } else { "> 0" };
                return Err(Error::Config {
                    field,
                    reason: format!("{value} is not a finite value {need}"),
                });
            }
        }
        self.decoder.check().map_err(|(field, reason)| Error::Config {
            field,
            reason: format!("decoder: {reason}"),
        })
    }
}

#[derive(Debug, Clone)]
struct Track {
    number: u64,
    robot: usize,
    filter: PoseFilter,
    last_seen_t_s: f64,
    marker_decoded: bool,
    has_heading: bool,
    /// The heading right after its last measurement, and that
    /// measurement's frame-set time.
    measured_heading: Option<(f64, f64)>,
    /// Where its last measurement put it.
    last_seen_at: FloorPoint,
    /// Held in the unseen floor: coasting on, it would have come into a
    /// camera's view and not been seen, so it stopped short (negative
    /// information); it stays until it is seen.
    held: bool,
    /// Time, position and sigma of its estimate after the last set that
    /// measured it.
    measured_estimate: Option<(f64, FloorPoint, f64)>,
}

/// How far inside a camera's view (beyond the marker's own reach) a
/// predicted marker must be for its absence to count, metres.
const HOLD_MARGIN_M: f64 = 0.03;
/// A held track's position sigma along the unseen stretch, at least.
const MIN_HELD_SIGMA_M: f64 = 0.02;

/// The first stretch of segment `start`..`end` that `in_view` says no
/// camera sees, as its two ends, found in 1 cm steps; `None` if all of the
/// segment is in view.
fn unseen_stretch(
    start: FloorPoint,
    end: FloorPoint,
    in_view: &dyn Fn(FloorPoint) -> bool,
) -> Option<(FloorPoint, FloorPoint)> {
    let steps = ((start.distance_m(end) / 0.01).ceil() as usize).clamp(1, 10_000);
    let at = |k: usize| {
        let f = k as f64 / steps as f64;
        FloorPoint::new(
            start.0.x + f * (end.0.x - start.0.x),
            start.0.y + f * (end.0.y - start.0.y),
        )
    };
    let first = (0..=steps).find(|&k| !in_view(at(k)))?;
    let last = (first..=steps).take_while(|&k| !in_view(at(k))).last().unwrap_or(first);
    Some((at(first), at(last)))
}

/// Turns frame sets of blob tables into pose lines.
///
/// Track lifecycle (what markers.md leaves open):
/// - A track is created only by a decoded marker or an inside-out fix,
///   never by undecoded blobs: tape, clutter and cut tags cannot start one.
///   So every track has its robot's `id`; `code` is the marker code once
///   the track has decoded the robot's marker, null while it has only been
///   seen by the camera the robot carries.
/// - There is at most one track per robot: a decoded id always updates
///   that robot's track, whichever camera saw it, so moving from one camera
///   to another never starts a new track. A decode far from the prediction
///   (farther than `reacquire_jump_m`) restarts the filter there but keeps
///   the track number.
/// - Loose blobs (undecodable: cut by the border, partly occluded, half a
///   strip in each of two cameras) keep a track alive and measured and add
///   their camera to `cameras`.
/// - A track that nothing sees coasts on its constant-velocity prediction,
///   with `cameras` empty, for up to `coast_s`; seen again within that time
///   it keeps its number; past it the track is dropped and no more lines
///   are written for it. A later decode of that robot starts a new track
///   with a new number (numbers are never reused within a run).
/// - Lines come in ascending track number; one per live track per frame set.
/// - A robot seen both by the ceiling and by the camera it carries gets one
///   track: the marker centre is taken to sit over the robot's reference
///   point, and both measurements are fused.
#[derive(Debug, Clone)]
pub struct Tracker {
    cameras: Vec<CameraView>,
    /// Per camera: the carrying robot's fleet index, for carried cameras.
    carried_by: Vec<Option<usize>>,
    fleet: FleetIndex,
    beacons: BeaconIndex,
    config: TrackerConfig,
    precision: Precision,
    tracks: Vec<Track>,
    next_track: u64,
    last_t_s: Option<f64>,
    /// Lines not written for a `sigma` above `max_sigma_m`.
    withheld_lines: u64,
    /// The last set's lines withheld so.
    withheld: Vec<PoseLine>,
    /// Each camera's measured scatter of strip tags (scatter.rs).
    strip_scatter: StripScatter,
}

impl Tracker {
    /// A tracker for this rig. Errors name the camera, robot, beacon or
    /// setting at fault.
    pub fn new(rig: RigView, config: TrackerConfig) -> Result<Self, Error> {
        config.check()?;
        let mut fleet = FleetIndex::new(&rig.fleet)?;
        let mut carried_by = Vec::with_capacity(rig.cameras.len());
        for (index, camera) in rig.cameras.iter().enumerate() {
            if rig.cameras[..index].iter().any(|c| c.name == camera.name) {
                return Err(Error::DuplicateCamera { camera: camera.name.clone() });
            }
            carried_by.push(match &camera.mount {
                CameraMount::Ceiling(_) => None,
                // A robot not in the fleet wears no marker: its own camera
                // alone localises it.
                CameraMount::Carried { robot_id, .. } => Some(fleet.carrier_index(robot_id)),
            });
        }
        for (second, beacon) in rig.beacons.iter().enumerate() {
            if let Some(first) = rig.beacons[..second].iter().position(|b| b.code == beacon.code) {
                let code = beacon.code.iter().map(|c| c.letter()).collect();
                return Err(Error::BeaconCodeClash { first, second, code });
            }
        }
        let precision = Precision {
            centroid_sigma_px: config.centroid_sigma_px,
            edge_sigma_gain: config.edge_sigma_gain,
        };
        let strip_scatter = StripScatter::new(rig.cameras.len(), fleet.strips.len());
        Ok(Self {
            strip_scatter,
            cameras: rig.cameras,
            carried_by,
            fleet,
            beacons: BeaconIndex::new(&rig.beacons),
            config,
            precision,
            tracks: Vec::new(),
            next_track: 0,
            withheld_lines: 0,
            withheld: Vec::new(),
            last_t_s: None,
        })
    }

    /// The measured scatter of strip tags' centroids about their fitted
    /// strips in camera `camera`, in the precision model's pixels
    /// (`centroid_sigma_px` scaled by the measured factor: Poses,
    /// headings, in the README); `None` before its first strip of two or
    /// more tags, or for an index past the rig's cameras.
    pub fn tag_scatter_px(&self, camera: usize) -> Option<f64> {
        (camera < self.cameras.len())
            .then(|| self.strip_scatter.measured_factor(camera))
            .flatten()
            .map(|factor| factor * self.config.centroid_sigma_px)
    }

    /// Lines not written so far because their `sigma` was above
    /// [`TrackerConfig::max_sigma_m`].
    pub fn withheld_lines(&self) -> u64 {
        self.withheld_lines
    }

    /// The last processed set's lines of tracks kept but not written, their
    /// `sigma` above [`TrackerConfig::max_sigma_m`]: where the tracker
    /// still expects those robots (to look for them there).
    pub fn withheld(&self) -> &[PoseLine] {
        &self.withheld
    }

    /// Processes one frame set: one line per live track whose `sigma` is
    /// at most [`TrackerConfig::max_sigma_m`], ascending track number.
    /// Errors (a table for an unknown camera, twice the same camera, an
    /// inconsistent table, time going backwards) leave the tracker as it was.
    pub fn process(&mut self, frame_set: &FrameSet) -> Result<Vec<PoseLine>, Error> {
        self.check(frame_set)?;
        for table in &frame_set.tables {
            if let CameraMount::Ceiling(CeilingCamera::Homography { image_size, .. }) =
                &mut self.cameras[table.camera].mount
            {
                // No overflow: checked above.
                image_size.get_or_insert((
                    table.width_cells * table.cell_size_px,
                    table.height_cells * table.cell_size_px,
                ));
            }
        }
        let t_s = frame_set.t_s;
        let previous_t_s = self.last_t_s;
        let dt_s = previous_t_s.map_or(0.0, |previous| t_s - previous);
        self.last_t_s = Some(t_s);
        for track in &mut self.tracks {
            // Held in the unseen floor: it stays until it is seen (the
            // unseen region, not the motion model, bounds where it is).
            if track.held {
                continue;
            }
            // Unseen since before the last set: coasting, its turn dies
            // down and its heading stays near the last measured one; after
            // `coast_speed_hold_s` unseen its speed dies down too.
            let coasting = previous_t_s.is_some_and(|previous| track.last_seen_t_s < previous);
            let (acceleration, angular) = (
                self.config.acceleration_sigma_mps2,
                self.config.angular_acceleration_sigma_radps2,
            );
            if coasting {
                let turning = CoastDecay { speed_s: 0.0, turn_s: self.config.coast_turn_decay_s };
                let stopping = CoastDecay { speed_s: self.config.coast_speed_decay_s, ..turning };
                let hold_until_s = track.last_seen_t_s + self.config.coast_speed_hold_s;
                let at_speed_s = (hold_until_s - (t_s - dt_s)).clamp(0.0, dt_s);
                track.filter.predict(at_speed_s, acceleration, angular, turning);
                track.filter.predict(dt_s - at_speed_s, acceleration, angular, stopping);
            } else if previous_t_s.is_some_and(|previous| {
                track.measured_heading.is_none_or(|(_, at_s)| at_s < previous)
            }) {
                // Seen, but through observations that give no heading (a
                // cut or undecoded strip): its turn dies down as a
                // coasting track's does, or a turn rate read from two
                // noisy headings would turn it on unseen.
                let turning = CoastDecay { speed_s: 0.0, turn_s: self.config.coast_turn_decay_s };
                track.filter.predict(dt_s, acceleration, angular, turning);
            } else {
                track.filter.predict(dt_s, acceleration, angular, CoastDecay::NONE);
            }
            if let (true, Some((measured, _))) = (coasting, track.measured_heading) {
                track.filter.hold_heading_within(measured, self.config.coast_max_turn_rad);
            }
        }

        let mut observations = Vec::new();
        let mut loose = Vec::new();
        let mut scatters = Vec::new();
        for table in &frame_set.tables {
            match &self.cameras[table.camera].mount {
                CameraMount::Ceiling(camera) => {
                    self.observe_ceiling(
                        table,
                        camera,
                        &mut observations,
                        &mut loose,
                        &mut scatters,
                    );
                }
                CameraMount::Carried { height_m, intrinsics, .. } => {
                    let robot = self.carried_by[table.camera].expect("checked in new");
                    let fix = self.beacons.locate(
                        table,
                        intrinsics,
                        *height_m,
                        self.config.centroid_sigma_px,
                    );
                    observations.extend(fix.map(|fix| Observation {
                        robot,
                        camera: table.camera,
                        centre: fix.position,
                        sigma_m: fix.sigma_m,
                        heading: fix.heading,
                        from_marker: false,
                        heading_lead_s: 0.0,
                    }));
                }
            }
        }
        // Measured after the set's own strips were weighed: a camera's
        // first strip is weighed by the model.
        for (camera, group, scatter) in scatters {
            self.strip_scatter.add(camera, group, scatter);
        }

        // How long before the set each camera took its frame (cameras not
        // in sync): their observations are moved by the track's motion.
        let mut leads_s = vec![0.0; self.cameras.len()];
        for table in &frame_set.tables {
            if let Some(capture_t_s) = table.capture_t_s {
                leads_s[table.camera] = t_s - capture_t_s;
            }
        }

        // Decoded observations: one fused measurement per robot.
        let mut by_robot: BTreeMap<usize, Vec<&Observation>> = BTreeMap::new();
        for observation in &observations {
            by_robot.entry(observation.robot).or_default().push(observation);
        }
        let mut seen_by: Vec<Vec<usize>> = vec![Vec::new(); self.tracks.len()];
        let mut decoded = vec![false; self.tracks.len()];
        let turn = TurnChange {
            sigma_radps2: self.config.turn_change_sigma_radps2,
            gate_sigmas: self.config.turn_change_gate_sigmas,
            gate_rad: self.config.turn_change_gate_rad,
            dt_s,
        };
        for (robot, robot_observations) in by_robot {
            let index = self.tracks.iter().position(|t| t.robot == robot);
            let moved: Vec<Observation>;
            let robot_observations = match index {
                Some(i) if robot_observations.iter().any(|o| leads_s[o.camera] != 0.0) => {
                    let track = &self.tracks[i];
                    // Its estimate of the last set, if that measured it.
                    let anchor = track
                        .measured_estimate
                        .filter(|e| Some(e.0) == previous_t_s)
                        .map(|(at_t_s, at, sigma_m)| (t_s - at_t_s, at, sigma_m));
                    moved = robot_observations
                        .iter()
                        .map(|o| track.filter.carry_forward(o, leads_s[o.camera], anchor))
                        .collect();
                    moved.iter().collect()
                }
                _ => robot_observations,
            };
            let anchor = index.map(|i| self.tracks[i].filter.position());
            let Some(fused) = fuse(&robot_observations, anchor, self.config.fusion_gate_m) else {
                continue;
            };
            let index = match index {
                Some(i) => {
                    let track = &mut self.tracks[i];
                    if fused.centre.distance_m(track.filter.position())
                        > self.config.reacquire_jump_m
                    {
                        track.filter = PoseFilter::new(fused.centre, fused.sigma_m, fused.heading);
                    } else {
                        track.filter.update_position(fused.centre, fused.sigma_m);
                        if let Some((heading_rad, sigma_rad)) = fused.heading {
                            let lead_s = fused.heading_lead_s;
                            track.filter.update_heading_or_turn(
                                heading_rad,
                                sigma_rad,
                                lead_s,
                                turn,
                            );
                        }
                    }
                    if fused.heading.is_some() {
                        track.measured_heading = Some((track.filter.heading_rad(), t_s));
                    }
                    i
                }
                None => {
                    self.tracks.push(Track {
                        number: self.next_track,
                        robot,
                        filter: PoseFilter::new(fused.centre, fused.sigma_m, fused.heading),
                        last_seen_t_s: t_s,
                        marker_decoded: false,
                        has_heading: false,
                        measured_heading: fused.heading.map(|(heading_rad, _)| (heading_rad, t_s)),
                        last_seen_at: fused.centre,
                        held: false,
                        measured_estimate: None,
                    });
                    self.next_track += 1;
                    seen_by.push(Vec::new());
                    decoded.push(false);
                    self.tracks.len() - 1
                }
            };
            let track = &mut self.tracks[index];
            track.last_seen_t_s = t_s;
            track.last_seen_at = track.filter.position();
            track.held = false;
            track.marker_decoded |= fused.from_marker;
            track.has_heading |= fused.heading.is_some();
            seen_by[index] = fused.cameras;
            decoded[index] = true;
        }

        self.associate_loose(&loose, &leads_s, t_s, turn, &decoded, &mut seen_by);
        for (index, cameras) in seen_by.iter().enumerate() {
            let seen_now = self.tracks[index].last_seen_t_s == t_s;
            if cameras.is_empty() && !seen_now {
                self.hold_if_it_would_be_seen(index);
            }
        }

        let coast_s = self.config.coast_s;
        self.withheld.clear();
        let mut lines = Vec::with_capacity(self.tracks.len());
        let mut kept = Vec::with_capacity(self.tracks.len());
        for (track, mut cameras) in std::mem::take(&mut self.tracks).into_iter().zip(seen_by) {
            let unseen_s = t_s - track.last_seen_t_s;
            let may_be_unseen =
                || track.held || self.in_unseen_floor(track.robot, track.filter.position());
            if unseen_s > coast_s && (unseen_s > self.config.unseen_coast_s || !may_be_unseen()) {
                continue;
            }
            cameras.sort_unstable();
            cameras.dedup();
            let marker = self.fleet.robots.get(track.robot).map(|robot| &robot.marker);
            let position = track.filter.position();
            let sigma_m = track.filter.position_sigma_m().hypot(self.config.calibration_sigma_m);
            let line = PoseLine {
                t_s,
                frame: frame_set.frame,
                track: track.number,
                id: Some(self.fleet.id(track.robot).to_string()),
                code: marker.filter(|_| track.marker_decoded).map(Marker::code_string),
                x_m: position.0.x,
                y_m: position.0.y,
                heading_rad: track.has_heading.then(|| track.filter.heading_rad()),
                coasting: cameras.is_empty(),
                cameras: cameras.iter().map(|&c| self.cameras[c].name.clone()).collect(),
                sigma_m,
            };
            if sigma_m > self.config.max_sigma_m {
                self.withheld_lines += 1;
                self.withheld.push(line);
            } else {
                lines.push(line);
            }
            kept.push(track);
        }
        for track in &mut kept {
            if track.last_seen_t_s == t_s {
                let filter = &track.filter;
                track.measured_estimate = Some((t_s, filter.position(), filter.position_sigma_m()));
            }
        }
        self.tracks = kept;
        lines.sort_by_key(|line| line.track);
        Ok(lines)
    }

    /// How far the marker of fleet robot `robot` reaches from its centre
    /// (`whole`: all of it, else just its nearest tag or its outer ring's
    /// near side: negative, the centre may be that far outside an image),
    /// and its height; `None` for a robot without a marker.
    fn marker_reach(&self, robot: usize, whole: bool) -> Option<(f64, f64)> {
        Some(match &self.fleet.robots.get(robot)?.marker {
            Marker::Strip { code, side_m, pitch_m, height_m } => {
                let length = (code.len() as f64 - 1.0) * pitch_m + side_m;
                if whole {
                    // Half the diagonal of the strip's outline.
                    ((length * length + side_m * side_m).sqrt() / 2.0, *height_m)
                } else {
                    // An end tag wholly inside, the strip across the border.
                    (-(length / 2.0 - side_m), *height_m)
                }
            }
            Marker::Rings { radius_m, height_m, .. } => {
                (if whole { *radius_m } else { -radius_m / 3.0 }, *height_m)
            }
            // Only a whole print decodes, with a cell of its white margin.
            Marker::Tag { code, size_m, height_m } => {
                (size_m * code.readable_scale() / std::f64::consts::SQRT_2, *height_m)
            }
        })
    }

    /// Whether some ceiling camera would see the marker of `robot` (all
    /// of it, or `whole` false: some of it) were it centred at `at`,
    /// `margin_m` clear of the image border.
    fn marker_in_view(&self, robot: usize, at: FloorPoint, margin_m: f64, whole: bool) -> bool {
        let Some((reach_m, height_m)) = self.marker_reach(robot, whole) else { return false };
        self.cameras.iter().any(|camera| {
            let CameraMount::Ceiling(model) = &camera.mount else { return false };
            let (Some((width, height)), Some(pixel)) =
                (model.image_size(), model.plane_to_pixel(at, height_m))
            else {
                return false;
            };
            let Some(metres_per_px) = model.metres_per_pixel_at(pixel, height_m) else {
                return false;
            };
            let inset = (reach_m + margin_m) / metres_per_px;
            let (u, v) = (pixel.0.x, pixel.0.y);
            u >= inset
                && v >= inset
                && u <= f64::from(width) - 1.0 - inset
                && v <= f64::from(height) - 1.0 - inset
        })
    }

    /// Whether `at` is floor the cameras cover around but none sees the
    /// marker of `robot` on: inside the bounding box of the ceiling
    /// cameras' views at the marker's height, in none of them.
    fn in_unseen_floor(&self, robot: usize, at: FloorPoint) -> bool {
        let Some((_, height_m)) = self.marker_reach(robot, false) else { return false };
        if self.marker_in_view(robot, at, 0.0, false) {
            return false;
        }
        let (mut low, mut high) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for camera in &self.cameras {
            let CameraMount::Ceiling(model) = &camera.mount else { continue };
            let Some((width, height)) = model.image_size() else { continue };
            let (w, h) = (f64::from(width) - 1.0, f64::from(height) - 1.0);
            for (u, v) in [(0.0, 0.0), (w, 0.0), (0.0, h), (w, h)] {
                if let Some(corner) = model.pixel_to_plane(PixelPoint::new(u, v), height_m) {
                    for axis in 0..2 {
                        low[axis] = low[axis].min(corner.0[axis]);
                        high[axis] = high[axis].max(corner.0[axis]);
                    }
                }
            }
        }
        (0..2).all(|axis| at.0[axis] >= low[axis] && at.0[axis] <= high[axis])
    }

    /// Negative information for track `index`, unseen this set: if its
    /// prediction has come well into a camera's view through floor no
    /// camera sees, the robot is not there: it stopped in the unseen
    /// floor between where it vanished and where it would have been seen.
    /// It is held at the middle of that stretch, its position's sigma
    /// along it half the stretch's length, until it is seen again.
    fn hold_if_it_would_be_seen(&mut self, index: usize) {
        let track = &self.tracks[index];
        if track.held {
            return;
        }
        let (robot, predicted) = (track.robot, track.filter.position());
        // Some of it would have been in view there (a crossing robot that
        // is really there is seen in part at once: its loose blobs keep
        // the track measured).
        if !self.marker_in_view(robot, predicted, HOLD_MARGIN_M, false) {
            return;
        }
        // The stretch of its way (from where it was last seen to the
        // prediction) where no camera sees any of it: from where it left
        // the last view to where it would enter the next. None: the way
        // is in view all along (a missed detection, not a hidden robot).
        let in_view = |at: FloorPoint| self.marker_in_view(robot, at, 0.0, false);
        let Some((from, until)) = unseen_stretch(track.last_seen_at, predicted, &in_view) else {
            return;
        };
        let middle = FloorPoint::new((from.0.x + until.0.x) / 2.0, (from.0.y + until.0.y) / 2.0);
        let half_stretch_m = from.distance_m(until) / 2.0;
        let direction = until.0 - from.0;
        let along_rad = direction.y.atan2(direction.x);
        let track = &mut self.tracks[index];
        track.filter.hold_at(middle, along_rad, half_stretch_m.max(MIN_HELD_SIGMA_M));
        track.held = true;
    }

    fn check(&self, frame_set: &FrameSet) -> Result<(), Error> {
        let frame = frame_set.frame;
        if !frame_set.t_s.is_finite() {
            return Err(Error::BadTime { frame, t_s: frame_set.t_s });
        }
        if let Some(previous_t_s) = self.last_t_s {
            if frame_set.t_s < previous_t_s {
                return Err(Error::TimeWentBackwards { frame, t_s: frame_set.t_s, previous_t_s });
            }
        }
        let mut seen = vec![false; self.cameras.len()];
        for table in &frame_set.tables {
            let cameras = self.cameras.len();
            let Some(view) = self.cameras.get(table.camera) else {
                return Err(Error::UnknownCamera { frame, camera: table.camera, cameras });
            };
            if std::mem::replace(&mut seen[table.camera], true) {
                return Err(Error::DuplicateTable { frame, camera: view.name.clone() });
            }
            let bad = |reason: String| Error::BadTable { frame, camera: view.name.clone(), reason };
            table.check().map_err(bad)?;
            if let Some(capture_t_s) = table.capture_t_s {
                let lead_s = frame_set.t_s - capture_t_s;
                if !(lead_s.abs() <= MAX_CAPTURE_LEAD_S) {
                    return Err(bad(format!(
                        "capture time {capture_t_s} s is not within {MAX_CAPTURE_LEAD_S} s of the \
                         frame set's {} s",
                        frame_set.t_s
                    )));
                }
            }
            let size = match &view.mount {
                CameraMount::Ceiling(camera) => camera.image_size(),
                CameraMount::Carried { intrinsics, .. } => {
                    Some((intrinsics.width, intrinsics.height))
                }
            };
            // A homography-only camera's first table sets its size, which
            // must then be an image size at all (it overflowed u32 once).
            let Some((width, height)) = size else {
                let width = table.width_cells.checked_mul(table.cell_size_px);
                let height = table.height_cells.checked_mul(table.cell_size_px);
                if width.is_none() || height.is_none() {
                    return Err(bad(format!(
                        "grid {}x{} cells of {} px is larger than any image ({} px a side at most)",
                        table.width_cells,
                        table.height_cells,
                        table.cell_size_px,
                        u32::MAX
                    )));
                }
                continue;
            };
            let expected =
                (width.div_ceil(table.cell_size_px), height.div_ceil(table.cell_size_px));
            if (table.width_cells, table.height_cells) != expected {
                return Err(bad(format!(
                    "grid {}x{} cells of {} px does not cover the {}x{} image (want {}x{})",
                    table.width_cells,
                    table.height_cells,
                    table.cell_size_px,
                    width,
                    height,
                    expected.0,
                    expected.1
                )));
            }
        }
        Ok(())
    }

    /// Decodes one ceiling camera's table: rings, then strips group by
    /// group; what no marker claimed becomes loose blobs.
    fn observe_ceiling(
        &self,
        table: &BlobTable,
        camera: &CeilingCamera,
        observations: &mut Vec<Observation>,
        loose: &mut Vec<LooseBlob>,
        scatters: &mut Vec<(usize, usize, Scatter)>,
    ) {
        for sighting in &table.tags {
            let Some(&robot) = self.fleet.tags.get(&sighting.code) else { continue };
            let Marker::Tag { size_m, height_m, .. } = self.fleet.robots[robot].marker else {
                continue;
            };
            observations.extend(crate::printed::observe(
                sighting,
                robot,
                table.camera,
                camera,
                (size_m, height_m),
                &self.precision,
            ));
        }
        let mut taken = vec![false; table.blobs.len()];
        if !self.fleet.rings.is_empty() {
            for sighting in find_rings(table, &taken) {
                for group in &self.fleet.rings {
                    let Some(&robot) = group.codes.get(&sighting.code[..]) else { continue };
                    let h = group.height_m;
                    let Some(centre) = camera.pixel_to_plane(sighting.centre_px, h) else {
                        continue;
                    };
                    let Some(mpp) = camera.metres_per_pixel_at(sighting.centre_px, h) else {
                        continue;
                    };
                    let ratio = sighting.inner_radius_px * mpp / (group.radius_m / 3.0);
                    if !(RINGS_SIZE_RATIO.0..=RINGS_SIZE_RATIO.1).contains(&ratio) {
                        continue;
                    }
                    observations.push(Observation {
                        robot,
                        camera: table.camera,
                        centre,
                        // Three concentric centroids.
                        sigma_m: self.precision.sigma_m(camera, sighting.centre_px, mpp)
                            / 3f64.sqrt(),
                        heading: None,
                        from_marker: true,
                        heading_lead_s: 0.0,
                    });
                    for blob in sighting.blobs {
                        taken[blob] = true;
                    }
                    break;
                }
            }
        }
        self.observe_cut_rings(table, camera, &mut taken, observations);
        // Blobs on each group's plane; groups of one height share them.
        let mut planes: Vec<(f64, Vec<Option<FloorBlob>>)> = Vec::new();
        let mut plane_of_group = Vec::with_capacity(self.fleet.strips.len());
        for (g, group) in self.fleet.strips.iter().enumerate() {
            let plane = match planes.iter().position(|(h, _)| *h == group.height_m) {
                Some(plane) => plane,
                None => {
                    let floor = table
                        .blobs
                        .iter()
                        .map(|b| {
                            floor_blob(
                                b,
                                table.cell_size_px,
                                camera,
                                group.height_m,
                                &self.precision,
                            )
                        })
                        .collect();
                    planes.push((group.height_m, floor));
                    planes.len() - 1
                }
            };
            plane_of_group.push(plane);
            let tolerances = self.config.decoder;
            let heading_factor = self.strip_scatter.heading_factor(table.camera, g);
            for strip in decode_strips(table, camera, group, &planes[plane].1, &taken, &tolerances)
            {
                for &blob in &strip.blobs {
                    taken[blob] = true;
                }
                observations.push(Observation {
                    robot: strip.robot,
                    camera: table.camera,
                    centre: strip.centre,
                    sigma_m: strip.sigma_m,
                    heading: Some((strip.heading_rad, strip.sigma_heading_rad * heading_factor)),
                    from_marker: true,
                    heading_lead_s: 0.0,
                });
                scatters.push((table.camera, g, strip.scatter));
            }
        }
        for (g, group) in self.fleet.strips.iter().enumerate() {
            let floor = &planes[plane_of_group[g]].1;
            for (index, seen) in floor.iter().enumerate() {
                let Some(seen) = seen else { continue };
                let blob = &table.blobs[index];
                if taken[index] || !group.uses(blob.class) {
                    continue;
                }
                let s2 = group.side_m * group.side_m;
                let area_ratio = seen.area_m2 / s2;
                let extent = eigenvalues(&seen.covariance_m2).1.max(0.0).sqrt() / group.side_m;
                if (LOOSE_AREA_RATIO.0..=LOOSE_AREA_RATIO.1).contains(&area_ratio)
                    && extent <= LOOSE_MAX_EXTENT
                {
                    let centroid_px = blob.centroid_px(table.cell_size_px);
                    let borders = blob.borders_touched(table.width_cells, table.height_cells);
                    let at_border = borders.0 || borders.1;
                    // A cut part's centroid also carries the model's
                    // error (the lens bends its edges, colour bleeds).
                    let model_factor = if at_border { CUT_PART_SIGMA_FACTOR } else { 1.0 };
                    loose.push(LooseBlob {
                        camera: table.camera,
                        group: g,
                        class: blob.class,
                        centre: seen.centre,
                        sigma_m: seen.sigma_m,
                        whole: is_tag(table, index, seen, group, &self.config.decoder),
                        borders,
                        centroid_px,
                        sigma_px: self.precision.sigma_m(camera, centroid_px, 1.0) * model_factor,
                        area_px2: blob.area_px2(table.cell_size_px),
                    });
                }
            }
        }
    }

    /// Rings markers of tracked robots that reach this camera's image
    /// border and so were not read whole: the blobs of their colours
    /// around the prediction, one of them at the border, together are the
    /// visible part of the marker's disc; its centre is fitted to their
    /// joint centroid (clipped.rs). Only a track already decoded is
    /// measured so: cut, the code cannot be read with certainty.
    fn observe_cut_rings(
        &self,
        table: &BlobTable,
        camera: &CeilingCamera,
        taken: &mut [bool],
        observations: &mut Vec<Observation>,
    ) {
        let c = table.cell_size_px;
        for track in &self.tracks {
            let Some(Marker::Rings { code, radius_m, height_m }) =
                self.fleet.robots.get(track.robot).map(|robot| &robot.marker)
            else {
                continue;
            };
            if observations.iter().any(|o| o.robot == track.robot && o.camera == table.camera) {
                continue;
            }
            let predicted = track.filter.position();
            let (Some(pixel), Some((width, height))) =
                (camera.plane_to_pixel(predicted, *height_m), camera.image_size())
            else {
                continue;
            };
            let Some(mpp) = camera.metres_per_pixel_at(pixel, *height_m) else { continue };
            let gate_m = self.config.association_gate_m + track.filter.position_sigma_m();
            let reach_px = (radius_m + gate_m) / mpp;
            let (u, v) = (pixel.0.x, pixel.0.y);
            let near_border = u < reach_px
                || v < reach_px
                || u > f64::from(width) - reach_px
                || v > f64::from(height) - reach_px;
            if !near_border {
                continue;
            }
            let members: Vec<usize> = (0..table.blobs.len())
                .filter(|&index| {
                    let blob = &table.blobs[index];
                    !taken[index]
                        && code.contains(&blob.class)
                        && (blob.centroid_px(c).0 - pixel.0).norm() <= reach_px
                })
                .collect();
            let at_border = members
                .iter()
                .any(|&b| table.blobs[b].touches_border(table.width_cells, table.height_cells));
            if members.is_empty() || !at_border {
                continue;
            }
            // Their joint centroid and area, from each blob's own (at
            // sub-pixel precision where the detection measured it).
            let area_px2: f64 = members.iter().map(|&b| table.blobs[b].area_px2(c)).sum();
            let centroid_px = PixelPoint(
                (members
                    .iter()
                    .map(|&b| table.blobs[b].centroid_px(c).0.coords * table.blobs[b].area_px2(c))
                    .sum::<nalgebra::Vector2<f64>>()
                    / area_px2)
                    .into(),
            );
            let part = Part {
                camera,
                outline: clipped::disc(*radius_m),
                height_m: *height_m,
                centroid_px,
                sigma_px: nalgebra::Vector2::repeat(
                    self.precision.sigma_m(camera, centroid_px, 1.0) * CUT_PART_SIGMA_FACTOR,
                ),
                behind_m: nalgebra::Vector2::zeros(),
            };
            let start = MarkerPose { centre: predicted, heading_rad: 0.0 };
            let Some(fix) = clipped::fit(std::slice::from_ref(&part), start, false) else {
                continue;
            };
            // The blobs must be about as large as the visible disc: not
            // clutter of the marker's colours, not a marker half lost.
            let expected_px2 = clipped::visible_area_px2(
                &part,
                MarkerPose { centre: fix.centre, heading_rad: 0.0 },
            );
            let ratio = area_px2 / expected_px2;
            if !(CUT_RINGS_AREA_RATIO.0..=CUT_RINGS_AREA_RATIO.1).contains(&ratio) {
                continue;
            }
            for &b in &members {
                taken[b] = true;
            }
            observations.push(Observation {
                robot: track.robot,
                camera: table.camera,
                centre: fix.centre,
                sigma_m: fix.sigma_m,
                heading: None,
                from_marker: false,
                heading_lead_s: 0.0,
            });
        }
    }

    /// Matches loose blobs to the tag slots of every strip track with a
    /// heading; measures the tracks that no decode measured.
    fn associate_loose(
        &mut self,
        loose: &[LooseBlob],
        leads_s: &[f64],
        t_s: f64,
        turn: TurnChange,
        decoded: &[bool],
        seen_by: &mut [Vec<usize>],
    ) {
        if loose.is_empty() {
            return;
        }
        let gate_m = self.config.association_gate_m;
        let mut layouts = Vec::new();
        let mut layout_track = Vec::new();
        for (index, track) in self.tracks.iter().enumerate() {
            let Some(Marker::Strip { code, side_m, pitch_m, height_m }) =
                self.fleet.robots.get(track.robot).map(|robot| &robot.marker)
            else {
                continue;
            };
            if !track.has_heading {
                continue;
            }
            let Some(group) = self.fleet.strips.iter().position(|g| {
                g.side_m == *side_m && g.pitch_m == *pitch_m && g.height_m == *height_m
            }) else {
                continue;
            };
            layouts.push(Layout {
                group,
                code: code.clone(),
                centre: track.filter.position(),
                heading_rad: track.filter.heading_rad(),
                heading_sigma_rad: track.filter.heading_sigma_rad(),
                side_m: *side_m,
                pitch_m: *pitch_m,
                height_m: *height_m,
                // Wider while the estimate is uncertain (coasting), at most twice.
                gate_m: gate_m + (2.0 * track.filter.position_sigma_m()).min(gate_m),
            });
            layout_track.push(index);
        }
        let matched = associate(loose, &layouts);
        // Each camera's model, for fits of tags cut by its image border.
        let models: Vec<Option<&CeilingCamera>> = self
            .cameras
            .iter()
            .map(|camera| match &camera.mount {
                CameraMount::Ceiling(model) => Some(model),
                CameraMount::Carried { .. } => None,
            })
            .collect();
        for ((layout, matches), &index) in layouts.iter().zip(&matched).zip(&layout_track) {
            if matches.is_empty() {
                continue;
            }
            seen_by[index].extend(matches.iter().map(|&(b, _)| loose[b].camera));
            if decoded[index] {
                continue;
            }
            // Blobs of a camera that took its frame before the set's time
            // are moved to it by the track's motion, as decoded ones are.
            let moved: Vec<LooseBlob>;
            let blobs = if matches.iter().any(|&(b, _)| leads_s[loose[b].camera] != 0.0) {
                let filter = &self.tracks[index].filter;
                moved = loose
                    .iter()
                    .map(|blob| filter.carry_blob_forward(blob, leads_s[blob.camera]))
                    .collect();
                &moved[..]
            } else {
                loose
            };
            let filter = &self.tracks[index].filter;
            let fix_cameras = FixCameras {
                models: &models,
                moved_m: leads_s.iter().map(|&lead_s| filter.velocity_mps() * lead_s).collect(),
            };
            let Some(fix) = fragment_fix(layout, blobs, matches, &fix_cameras) else { continue };
            // Its blobs were moved, not turned: the heading is of their
            // frames' time, moved on here by the turn rate as a decoded
            // one is (the mean lead of its blobs' cameras).
            let lead_s = matches.iter().map(|&(b, _)| leads_s[loose[b].camera]).sum::<f64>()
                / matches.len() as f64;
            let track = &mut self.tracks[index];
            track.filter.update_position(fix.centre, fix.sigma_m);
            if let Some((heading_rad, sigma_rad)) = fix.heading {
                let heading_rad = track.filter.heading_moved_on(heading_rad, lead_s);
                track.filter.update_heading_or_turn(heading_rad, sigma_rad, lead_s, turn);
                track.measured_heading = Some((track.filter.heading_rad(), t_s));
            }
            track.last_seen_t_s = t_s;
            track.last_seen_at = track.filter.position();
            track.held = false;
        }
    }
}
