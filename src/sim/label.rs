//! Labelling detections with the simulator's truth: which mark or wall each detection truly
//! came from, read from the geoms its beams hit. For scoring only; the estimator never sees it.

use super::World;
use crate::geometry::{Pose2, wrap_angle};
use crate::msg::LineObs;
use crate::truth::{BeamTruth, TrueMap, group_faces};

/// The label prefix of what a walker (a moving body) returned: `dynamic:<geom name>`.
pub const DYNAMIC: &str = "dynamic:";

/// The world's true map, and what it takes to label detections against it.
pub struct Labeller {
    map: TrueMap,
    /// Every geom's name, by id.
    geom_names: Vec<String>,
    /// Every wall face: its geom, its true line (index into `map.lines`) and its index there.
    faces: Vec<(usize, usize, usize)>,
}

impl Labeller {
    pub fn new(world: &World) -> Self {
        let walls = world.wall_faces();
        let faces: Vec<_> = walls.iter().map(|(_, f)| f.clone()).collect();
        let (lines, of_face) = group_faces(&faces);
        let mut seen = vec![0; lines.len()];
        let faces = walls
            .iter()
            .zip(&of_face)
            .map(|((g, _), &l)| {
                seen[l] += 1;
                (*g, l, seen[l] - 1)
            })
            .collect();
        // A walker's geoms are labelled `dynamic:<name>`.
        let geom_names = (0..world.model().geom_type().len())
            .map(|g| {
                let name = world.geom_label(g);
                if world.moving_geom(g).is_some() {
                    format!("{DYNAMIC}{name}")
                } else {
                    name
                }
            })
            .collect();
        Self {
            map: TrueMap {
                marks: world.poles().into_iter().collect(),
                lines,
            },
            geom_names,
            faces,
        }
    }

    pub fn true_map(&self) -> &TrueMap {
        &self.map
    }

    /// The geom most of a detection's beams truly hit, by name: the mark it came from.
    pub fn mark(&self, hits: &[BeamTruth], beams: &[usize]) -> Option<String> {
        let (g, _) = majority_geom(hits, beams)?;
        self.geom_names.get(g).cloned()
    }

    /// The true line a segment came from: among the faces of the geom most of its beams hit
    /// that face the sensor, the one nearest to the segment's line put in the world by the true
    /// pose (within 15 cm and 5°). None for a segment mostly (over 20%) off that geom.
    pub fn line(
        &self,
        hits: &[BeamTruth],
        beams: &[usize],
        obs: &LineObs,
        truth: &Pose2,
        sensor: &Pose2,
    ) -> Option<String> {
        let (g, n) = majority_geom(hits, beams)?;
        if n * 10 < beams.len() * 8 {
            return None;
        }
        if self.geom_names[g].starts_with(DYNAMIC) {
            return Some(self.geom_names[g].clone());
        }
        let s = truth.oplus(sensor);
        let (rho, phi) = s.line_to_parent(obs.rho, obs.alpha);
        self.faces
            .iter()
            .filter(|&&(geom, l, k)| geom == g && self.map.lines[l].faces[k].faces([s.x, s.y]))
            .map(|&(_, l, _)| {
                let line = &self.map.lines[l];
                let (dr, dp) = ((line.rho - rho).abs(), wrap_angle(line.phi - phi).abs());
                (line, dr, dp)
            })
            .filter(|&(_, dr, dp)| dr < 0.15 && dp < 5f64.to_radians())
            .min_by(|a, b| (a.1 + a.2).total_cmp(&(b.1 + b.2)))
            .map(|(l, ..)| l.name.clone())
    }
}

/// The geom most of `beams` truly hit, and how many of them hit it.
fn majority_geom(hits: &[BeamTruth], beams: &[usize]) -> Option<(usize, usize)> {
    let mut counts: Vec<(usize, usize)> = Vec::new();
    for g in beams.iter().filter_map(|&b| hits.get(b)?.geom) {
        match counts.iter_mut().find(|(id, _)| *id == g) {
            Some((_, n)) => *n += 1,
            None => counts.push((g, 1)),
        }
    }
    counts.into_iter().max_by_key(|&(_, n)| n)
}
