//! Frame sets from per-camera arrivals: the one rule that the embeddable
//! [`Pipeline`](crate::Pipeline) and the runner of `nadir run` both use.
//!
//! A frame set holds at most one frame per camera, all within half a frame
//! period of the set's time: the time of the fastest camera's frame among
//! those within half a period of the earliest (the earliest's when the
//! cameras run at one rate), so that sets follow the fastest camera and a
//! slower one's frames join them. A set is decided once
//! every camera has a frame queued, is not waited for (it ended, or it
//! stalled), or another camera has queued a frame past the set's window
//! (so the missing camera's frame for it is not coming in order). Sets go
//! out in time order: a frame at or before the last set's time (a camera
//! that reconnected late) is dropped and counted, never tracked back in
//! time.
//!
//! ```
//! use nadir_pipeline::assemble::FrameSetAssembler;
//!
//! let mut sets = FrameSetAssembler::new(2, 1.0 / 30.0);
//! sets.offer(1, 0.101, "b0");
//! sets.offer(0, 0.100, "a0");
//! let set = sets.next_set(|_| true).unwrap();
//! assert_eq!((set.t_s, set.members), (0.100, vec![Some("a0"), Some("b0")]));
//! // Camera 1 moved on without camera 0: the set goes out without it.
//! sets.offer(1, 0.134, "b1");
//! sets.offer(1, 0.167, "b2");
//! assert_eq!(sets.next_set(|_| true).unwrap().members, vec![None, Some("b1")]);
//! ```

use std::collections::VecDeque;

/// Per-camera queues of arrivals, and the time of the last set given out.
#[derive(Debug)]
pub struct FrameSetAssembler<T> {
    period_s: f64,
    /// Each camera's own frame period, where known.
    camera_periods_s: Vec<Option<f64>>,
    queues: Vec<VecDeque<(f64, T)>>,
    last_t_s: Option<f64>,
    late: u64,
}

/// One assembled frame set.
#[derive(Debug, Clone, PartialEq)]
pub struct AssembledSet<T> {
    /// The set's time: its fastest camera's frame's (see the module doc).
    pub t_s: f64,
    /// Per camera (rig order), its frame in the set or `None`.
    pub members: Vec<Option<T>>,
}

impl<T> FrameSetAssembler<T> {
    /// An assembler for `cameras` cameras of nominal frame period
    /// `period_s` (frames within half of it belong together).
    pub fn new(cameras: usize, period_s: f64) -> Self {
        let mut assembler = Self {
            period_s: 1.0 / 30.0,
            camera_periods_s: vec![None; cameras],
            queues: Vec::new(),
            last_t_s: None,
            late: 0,
        };
        assembler.queues.resize_with(cameras, VecDeque::new);
        assembler.set_period(period_s);
        assembler
    }

    /// Sets the nominal frame period; a value that is not a positive
    /// number is ignored.
    pub fn set_period(&mut self, period_s: f64) {
        if period_s.is_finite() && period_s > 0.0 {
            self.period_s = period_s;
        }
    }

    /// Sets camera `camera`'s own frame period (its declared rate), which
    /// decides the fastest camera of a set; others count at the nominal
    /// period. A value that is not a positive number, or a camera out of
    /// range, is ignored.
    pub fn set_camera_period(&mut self, camera: usize, period_s: f64) {
        if let Some(slot) = self.camera_periods_s.get_mut(camera) {
            if period_s.is_finite() && period_s > 0.0 {
                *slot = Some(period_s);
            }
        }
    }

    /// The nominal frame period, seconds.
    pub fn period_s(&self) -> f64 {
        self.period_s
    }

    /// Queues camera `camera`'s frame of time `t_s`; a frame at or before
    /// the last set's time is dropped (counted in [`Self::late`]).
    ///
    /// # Panics
    /// If `camera` is not below the camera count given to [`Self::new`].
    pub fn offer(&mut self, camera: usize, t_s: f64, item: T) {
        if self.is_late(t_s) {
            self.late += 1;
        } else {
            self.queues[camera].push_back((t_s, item));
        }
    }

    fn is_late(&self, t_s: f64) -> bool {
        self.last_t_s.is_some_and(|last| t_s <= last) || !t_s.is_finite()
    }

    /// Whether camera `camera` has a frame queued.
    pub fn has_frame(&self, camera: usize) -> bool {
        self.queues.get(camera).is_some_and(|q| !q.is_empty())
    }

    /// Frames dropped for coming at or before a set already given out.
    pub fn late(&self) -> u64 {
        self.late
    }

    /// The next frame set, if it can be decided: `waits_for(camera)` says
    /// whether a camera with nothing queued may still deliver for it.
    pub fn next_set(&mut self, waits_for: impl Fn(usize) -> bool) -> Option<AssembledSet<T>> {
        let earliest =
            self.queues.iter().filter_map(|q| q.front()).map(|(t, _)| *t).reduce(f64::min)?;
        // The set's time: the fastest camera's head within half a period of
        // the earliest (ties: the earliest head).
        let period_of = |camera: usize| self.camera_periods_s[camera].unwrap_or(self.period_s);
        let t_s = (0..self.queues.len())
            .filter_map(|c| self.queues[c].front().map(|(t, _)| (period_of(c), *t)))
            .filter(|&(_, t)| t < earliest + 0.5 * self.period_s + TIE_SLACK_S)
            .min_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)))
            .map_or(earliest, |(_, t)| t);
        // A frame exactly half a period after the set's time (a camera
        // offset by half a period, as rig.md allows) joins this set, not
        // the next: the slack keeps rounding of its time from choosing
        // frame by frame.
        let window_end = t_s + 0.5 * self.period_s + TIE_SLACK_S;
        let moved_on = self.queues.iter().any(|q| q.iter().any(|(t, _)| *t >= window_end));
        let waiting = (0..self.queues.len()).any(|c| self.queues[c].is_empty() && waits_for(c));
        if waiting && !moved_on {
            return None;
        }
        let members = self
            .queues
            .iter_mut()
            .map(|q| match q.front() {
                Some((t, _)) if *t < window_end => q.pop_front().map(|(_, item)| item),
                _ => None,
            })
            .collect();
        self.last_t_s = Some(t_s);
        // Frames queued behind a set's window but at or before its time
        // (a camera's PTS going back) would track back in time.
        for queue in &mut self.queues {
            let before = queue.len();
            queue.retain(|(t, _)| *t > t_s);
            self.late += (before - queue.len()) as u64;
        }
        Some(AssembledSet { t_s, members })
    }

    /// The next set of what is queued, waiting for no one (end of input).
    pub fn drain(&mut self) -> Option<AssembledSet<T>> {
        self.next_set(|_| false)
    }
}

/// Times within this of half a period count as half a period, seconds.
const TIE_SLACK_S: f64 = 1e-6;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_set_takes_its_earliest_frames_time_and_waits_for_every_camera() {
        let mut sets = FrameSetAssembler::new(3, 0.1);
        sets.offer(2, 1.02, 'c');
        sets.offer(0, 1.00, 'a');
        assert!(sets.next_set(|_| true).is_none(), "camera 1 may still come");
        // Not waited for (stalled): the set goes without it.
        let set = sets.next_set(|camera| camera != 1).unwrap();
        assert_eq!((set.t_s, set.members), (1.00, vec![Some('a'), None, Some('c')]));
    }

    #[test]
    fn frames_more_than_half_a_period_apart_are_different_sets() {
        let mut sets = FrameSetAssembler::new(2, 0.1);
        sets.offer(0, 0.0, 'a');
        sets.offer(1, 0.051, 'b');
        let first = sets.next_set(|_| true).unwrap();
        assert_eq!(first.members, vec![Some('a'), None]);
        let second = sets.drain().unwrap();
        assert_eq!((second.t_s, second.members), (0.051, vec![None, Some('b')]));
        assert!(sets.drain().is_none());
    }

    #[test]
    fn a_camera_exactly_half_a_period_late_joins_the_earlier_set_whatever_the_rounding() {
        // 15 fps, the second camera 1/30 s late: its times land a hair
        // either side of half a period; every frame still joins its set.
        let period = 1.0 / 15.0;
        let mut sets = FrameSetAssembler::new(2, period);
        for k in 0..90 {
            sets.offer(0, k as f64 / 15.0, (0, k));
            sets.offer(1, k as f64 / 15.0 + 1.0 / 30.0, (1, k));
        }
        let mut count = 0;
        while let Some(set) = sets.drain() {
            assert_eq!(set.members, vec![Some((0, count)), Some((1, count))], "set {count}");
            count += 1;
        }
        assert_eq!(count, 90);
    }

    #[test]
    fn cameras_at_30_and_25_fps_use_every_frame_once_in_as_many_sets_as_the_faster_has() {
        let mut sets = FrameSetAssembler::new(2, 1.0 / 30.0);
        sets.set_camera_period(0, 1.0 / 30.0);
        sets.set_camera_period(1, 1.0 / 25.0);
        for k in 0..=30 {
            sets.offer(0, k as f64 / 30.0, (0, k));
        }
        for k in 0..=25 {
            sets.offer(1, k as f64 / 25.0, (1, k));
        }
        let mut used = [Vec::new(), Vec::new()];
        let mut count = 0;
        while let Some(set) = sets.drain() {
            count += 1;
            // Every set is at a frame of the 30 fps camera, and has it.
            assert!(set.members[0].is_some(), "set at {}: {:?}", set.t_s, set.members);
            let on_grid = (set.t_s * 30.0 - (set.t_s * 30.0).round()).abs() < 1e-9;
            assert!(on_grid, "set at {} s, off the 30 fps camera's frames", set.t_s);
            for (camera, k) in set.members.into_iter().flatten() {
                let fps = [30.0, 25.0][camera];
                assert!((k as f64 / fps - set.t_s).abs() < 0.5 / 30.0 + 1e-9);
                used[camera].push(k);
            }
        }
        assert_eq!(count, 31);
        assert_eq!(used[0], (0..=30).collect::<Vec<_>>(), "each frame once, in order");
        assert_eq!(used[1], (0..=25).collect::<Vec<_>>());
        assert_eq!(sets.late(), 0);
    }

    #[test]
    fn late_frames_are_dropped_and_counted_never_tracked_back_in_time() {
        let mut sets = FrameSetAssembler::new(2, 0.1);
        sets.offer(0, 1.0, 'a');
        sets.offer(1, 1.0, 'b');
        assert_eq!(sets.next_set(|_| true).unwrap().t_s, 1.0);
        sets.offer(0, 0.5, 'x');
        sets.offer(1, 1.0, 'y');
        sets.offer(0, f64::NAN, 'z');
        assert_eq!(sets.late(), 3);
        assert!(sets.drain().is_none());
        // A camera whose queue goes back behind a later set loses those.
        sets.offer(0, 2.0, 'a');
        sets.offer(0, 1.5, 'p');
        sets.offer(1, 2.0, 'b');
        assert_eq!(sets.next_set(|_| true).unwrap().members, vec![Some('a'), Some('b')]);
        assert_eq!(sets.late(), 4);
        assert!(sets.drain().is_none());
    }
}
