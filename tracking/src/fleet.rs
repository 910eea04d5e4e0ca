//! The fleet, indexed for decoding: robots grouped by marker geometry, and
//! code lookup reading a strip in either direction.

use std::collections::HashMap;

use nadir_stitching::rig::{Colour, Marker, Robot, TagCode};

use crate::Error;

/// Strip robots that share one geometry (side, pitch, height).
#[derive(Debug, Clone)]
pub(crate) struct StripGroup {
    pub side_m: f64,
    pub pitch_m: f64,
    pub height_m: f64,
    /// Distinct tag counts of the group's codes, ascending.
    pub lengths: Vec<usize>,
    /// Codes front to back -> robot index.
    codes: HashMap<Vec<Colour>, usize>,
}

/// Rings robots that share one geometry (radius, height).
#[derive(Debug, Clone)]
pub(crate) struct RingsGroup {
    pub radius_m: f64,
    pub height_m: f64,
    /// Codes outside in -> robot index.
    pub codes: HashMap<Vec<Colour>, usize>,
}

/// How a strip read in image order matches a fleet code.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct StripMatch {
    pub robot: usize,
    /// True when the first tag read is the back of the robot.
    pub reversed: bool,
}

impl StripGroup {
    /// The robot whose code reads `colours` forwards or backwards.
    pub fn lookup(&self, colours: &[Colour]) -> Option<StripMatch> {
        if let Some(&robot) = self.codes.get(colours) {
            return Some(StripMatch { robot, reversed: false });
        }
        let reversed: Vec<Colour> = colours.iter().rev().copied().collect();
        self.codes.get(&reversed).map(|&robot| StripMatch { robot, reversed: true })
    }

    /// Whether a longer code of this group holds `colours` as a contiguous
    /// run in either direction: then a strip cut short could read as them.
    pub fn longer_code_contains(&self, colours: &[Colour]) -> bool {
        let reversed: Vec<Colour> = colours.iter().rev().copied().collect();
        self.codes.keys().filter(|code| code.len() > colours.len()).any(|code| {
            code.windows(colours.len()).any(|w| w == colours || w == reversed.as_slice())
        })
    }

    /// Whether any code of the group uses this colour.
    pub fn uses(&self, colour: Colour) -> bool {
        self.codes.keys().any(|code| code.contains(&colour))
    }
}

/// The fleet, validated and grouped.
#[derive(Debug, Clone)]
pub(crate) struct FleetIndex {
    pub robots: Vec<Robot>,
    pub strips: Vec<StripGroup>,
    pub rings: Vec<RingsGroup>,
    /// Printed tags -> robot index.
    pub tags: HashMap<TagCode, usize>,
    /// Robots that wear no marker, named only by the cameras they carry
    /// (rig.md `mount`): robot index `robots.len() + i` is `markerless[i]`.
    pub markerless: Vec<String>,
}

impl FleetIndex {
    /// Validates the fleet against markers.md and groups it.
    pub fn new(robots: &[Robot]) -> Result<Self, Error> {
        let mut strips: Vec<StripGroup> = Vec::new();
        let mut rings: Vec<RingsGroup> = Vec::new();
        let mut tags: HashMap<TagCode, usize> = HashMap::new();
        let mut ids: HashMap<&str, usize> = HashMap::new();
        // Every strip code and its reverse, fleet-wide (markers.md: a fleet
        // never registers both).
        let mut strip_codes: HashMap<Vec<Colour>, usize> = HashMap::new();
        for (index, robot) in robots.iter().enumerate() {
            let fail = |reason: String| Error::Fleet { id: robot.id.clone(), reason };
            if ids.insert(&robot.id, index).is_some() {
                return Err(fail("the id is used twice".into()));
            }
            let code = robot.marker.code();
            if code.windows(2).any(|w| w[0] == w[1]) {
                return Err(fail(format!(
                    "code {}: adjacent colours must differ",
                    robot.marker.code_string()
                )));
            }
            match &robot.marker {
                Marker::Strip { code, side_m, pitch_m, height_m } => {
                    if !(2..=4).contains(&code.len()) {
                        return Err(fail(format!(
                            "strip code has {} tags, need 2 to 4",
                            code.len()
                        )));
                    }
                    if !(side_m.is_finite()
                        && *side_m > 0.0
                        && pitch_m.is_finite()
                        && pitch_m >= side_m)
                    {
                        return Err(fail(format!(
                            "strip s = {side_m}, p = {pitch_m}: need 0 < s <= p"
                        )));
                    }
                    if !(height_m.is_finite() && *height_m >= 0.0) {
                        return Err(fail(format!("strip h = {height_m}: need a finite h >= 0")));
                    }
                    let reversed: Vec<Colour> = code.iter().rev().copied().collect();
                    if reversed == *code {
                        return Err(fail(format!(
                            "code {} is a palindrome",
                            robot.marker.code_string()
                        )));
                    }
                    for key in [code.clone(), reversed] {
                        if let Some(&other) = strip_codes.get(&key) {
                            return Err(fail(format!(
                                "code {} clashes with robot {:?} (same code or its reverse)",
                                robot.marker.code_string(),
                                robots[other].id
                            )));
                        }
                    }
                    strip_codes.insert(code.clone(), index);
                    let group = match strips.iter_mut().find(|g| {
                        g.side_m == *side_m && g.pitch_m == *pitch_m && g.height_m == *height_m
                    }) {
                        Some(group) => group,
                        None => {
                            strips.push(StripGroup {
                                side_m: *side_m,
                                pitch_m: *pitch_m,
                                height_m: *height_m,
                                lengths: Vec::new(),
                                codes: HashMap::new(),
                            });
                            strips.last_mut().expect("just pushed")
                        }
                    };
                    group.codes.insert(code.clone(), index);
                    if !group.lengths.contains(&code.len()) {
                        group.lengths.push(code.len());
                        group.lengths.sort_unstable();
                    }
                }
                Marker::Tag { code, size_m, height_m } => {
                    if !(size_m.is_finite() && *size_m > 0.0 && height_m.is_finite()) {
                        return Err(fail(format!(
                            "printed tag size = {size_m}, h = {height_m}: need size > 0"
                        )));
                    }
                    if let Some(&other) = tags.get(code) {
                        return Err(fail(format!(
                            "tag {} is also robot {:?}'s",
                            code.code_string(),
                            robots[other].id
                        )));
                    }
                    tags.insert(code.clone(), index);
                }
                Marker::Rings { code, radius_m, height_m } => {
                    if code.len() != 3 {
                        return Err(fail(format!("rings code has {} colours, need 3", code.len())));
                    }
                    if !(radius_m.is_finite()
                        && *radius_m > 0.0
                        && height_m.is_finite()
                        && *height_m >= 0.0)
                    {
                        return Err(fail(format!(
                            "rings r = {radius_m}, h = {height_m}: need r > 0, h >= 0"
                        )));
                    }
                    if let Some(other) = rings.iter().find_map(|g| g.codes.get(code)) {
                        return Err(fail(format!(
                            "rings code {} is also robot {:?}'s",
                            robot.marker.code_string(),
                            robots[*other].id
                        )));
                    }
                    match rings
                        .iter_mut()
                        .find(|g| g.radius_m == *radius_m && g.height_m == *height_m)
                    {
                        Some(group) => {
                            group.codes.insert(code.clone(), index);
                        }
                        None => rings.push(RingsGroup {
                            radius_m: *radius_m,
                            height_m: *height_m,
                            codes: HashMap::from([(code.clone(), index)]),
                        }),
                    }
                }
            }
        }
        Ok(Self { robots: robots.to_vec(), strips, rings, tags, markerless: Vec::new() })
    }

    /// Index of the robot with this id.
    pub fn robot_index(&self, id: &str) -> Option<usize> {
        self.robots.iter().position(|r| r.id == id)
    }

    /// Index of the robot with this id, taking it in as a robot without
    /// a marker if the fleet does not have it.
    pub fn carrier_index(&mut self, id: &str) -> usize {
        if let Some(index) = self.robot_index(id) {
            return index;
        }
        let at = self.markerless.iter().position(|m| m == id).unwrap_or_else(|| {
            self.markerless.push(id.to_string());
            self.markerless.len() - 1
        });
        self.robots.len() + at
    }

    /// The id of robot `index`.
    pub fn id(&self, index: usize) -> &str {
        match self.robots.get(index) {
            Some(robot) => &robot.id,
            None => &self.markerless[index - self.robots.len()],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn strip(id: &str, code: &str) -> Robot {
        Robot {
            id: id.into(),
            marker: Marker::Strip {
                code: code.chars().map(|c| Colour::from_letter(c).unwrap()).collect(),
                side_m: 0.08,
                pitch_m: 0.08,
                height_m: 0.2,
            },
        }
    }

    fn colours(code: &str) -> Vec<Colour> {
        code.chars().map(|c| Colour::from_letter(c).unwrap()).collect()
    }

    #[test]
    fn lookup_reads_either_direction() {
        let fleet = FleetIndex::new(&[strip("a", "RGB"), strip("b", "CYMB")]).unwrap();
        assert_eq!(fleet.strips.len(), 1);
        let group = &fleet.strips[0];
        assert_eq!(group.lengths, vec![3, 4]);
        assert_eq!(group.lookup(&colours("RGB")), Some(StripMatch { robot: 0, reversed: false }));
        assert_eq!(group.lookup(&colours("BGR")), Some(StripMatch { robot: 0, reversed: true }));
        assert_eq!(group.lookup(&colours("BMYC")), Some(StripMatch { robot: 1, reversed: true }));
        assert_eq!(group.lookup(&colours("RGM")), None);
        assert!(group.longer_code_contains(&colours("YMB")));
        assert!(group.longer_code_contains(&colours("BMY")));
        assert!(!group.longer_code_contains(&colours("RGB")));
    }

    #[test]
    fn rejects_what_markers_md_forbids() {
        let error = |robots: &[Robot]| FleetIndex::new(robots).unwrap_err().to_string();
        assert!(error(&[strip("a", "RGB"), strip("b", "BGR")]).contains("\"a\""));
        assert!(error(&[strip("a", "RGR")]).contains("palindrome"));
        assert!(error(&[strip("a", "RRG")]).contains("adjacent"));
        assert!(error(&[strip("a", "R")]).contains("2 to 4"));
        assert!(error(&[strip("a", "RG"), strip("a", "RB")]).contains("twice"));
    }
}
