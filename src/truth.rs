//! What leaves the simulator for scoring and logs, and nothing else does: the robot's true
//! state, the truth of every lidar beam, the world's true map (marks and lines) and the true
//! identity of every observation. The estimator never sees any of it.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::geometry::{Pose2, line_coordinate, normalize_line, wrap_angle};

/// The simulator's truth about the robot at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GroundTruth {
    /// Time, ns.
    pub stamp_ns: u64,
    /// Planar pose of the base (axle midpoint) in the world.
    pub pose: Pose2,
    /// Height of the base above the world origin, m.
    pub z: f64,
    /// Angle between the chassis's up axis and the world's, rad.
    pub tilt: f64,
    /// True wheel angles (left, right), rad, unwrapped.
    pub wheel_angles: [f64; 2],
}

/// Where a walker (a scenario's `[[walkers]]`: a person or box moving through the world) is at
/// one instant, and its size: the truth of a moving obstacle, for the logs to draw.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct WalkerTruth {
    /// The walker's mocap body.
    pub name: String,
    /// Its (x, y) in the world, m.
    pub position: [f64; 2],
    /// The radius of its footprint (its geoms' largest extent from the body's axis), m.
    pub radius: f64,
    /// How tall it stands (its geoms' highest point above the body's origin), m.
    pub height: f64,
}

/// One lidar beam's truth: what it hit and how far away.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BeamTruth {
    /// Distance to the hit, m; +inf when nothing was hit within the cut-off.
    pub distance: f64,
    /// The simulator's geom hit, if any.
    pub geom: Option<usize>,
}

/// One side face of a box of the world (a wall, a pillar), seen only from the side its
/// outward normal points to.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrueFace {
    /// `geom.+x`, `geom.-y`, …: the geom's name and the face's outward axis.
    pub name: String,
    /// The face's first corner in the world, m.
    pub start: [f64; 2],
    /// Its other corner, m.
    pub end: [f64; 2],
    /// The outward unit normal.
    pub normal: [f64; 2],
}

impl TrueFace {
    /// The face's length, m.
    pub fn length(&self) -> f64 {
        (self.end[0] - self.start[0]).hypot(self.end[1] - self.start[1])
    }

    /// The face's line `(ρ, φ)` in canonical form (ρ ≥ 0).
    pub fn line(&self) -> (f64, f64) {
        let n = self.normal;
        let rho = n[0] * self.start[0] + n[1] * self.start[1];
        let (rho, phi, _) = normalize_line(rho, n[1].atan2(n[0]));
        (rho, phi)
    }

    /// True if the face can be seen from `p` (p is on its outward side).
    pub fn faces(&self, p: [f64; 2]) -> bool {
        self.normal[0] * (p[0] - self.start[0]) + self.normal[1] * (p[1] - self.start[1]) > 0.0
    }
}

/// A line of the true map: collinear faces with the same outward normal, grouped (one infinite
/// line `{p : p · (cos φ, sin φ) = ρ}`, ρ ≥ 0, as the estimator sees it).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrueLine {
    /// The first face's name, e.g. `wall_north.-y`.
    pub name: String,
    /// Distance of the line from the world's origin, m (≥ 0).
    pub rho: f64,
    /// Direction of its normal in the world, rad.
    pub phi: f64,
    /// The faces on it.
    pub faces: Vec<TrueFace>,
}

impl TrueLine {
    /// Length of the longest face on the line, m.
    pub fn longest_face(&self) -> f64 {
        self.faces.iter().map(TrueFace::length).fold(0.0, f64::max)
    }

    /// The span of its faces along the line (coordinates along `(−sin φ, cos φ)`).
    pub fn extent(&self) -> [f64; 2] {
        let ts = self
            .faces
            .iter()
            .flat_map(|f| [f.start, f.end])
            .map(|p| line_coordinate(self.phi, p));
        ts.fold([f64::INFINITY, f64::NEG_INFINITY], |[lo, hi], t| {
            [lo.min(t), hi.max(t)]
        })
    }
}

/// Groups faces into true lines: same ρ within 5 mm and φ within 0.1°. Returns the lines and,
/// per face, the index of its line.
pub fn group_faces(faces: &[TrueFace]) -> (Vec<TrueLine>, Vec<usize>) {
    let mut lines: Vec<TrueLine> = Vec::new();
    let mut of_face = Vec::with_capacity(faces.len());
    for f in faces {
        let (rho, phi) = f.line();
        let (rho, phi) = (&rho, &phi);
        let same = |l: &TrueLine| {
            (l.rho - rho).abs() < 0.005 && wrap_angle(l.phi - phi).abs() < 0.1f64.to_radians()
        };
        match lines.iter().position(same) {
            Some(i) => {
                lines[i].faces.push(f.clone());
                of_face.push(i);
            }
            None => {
                of_face.push(lines.len());
                lines.push(TrueLine {
                    name: f.name.clone(),
                    rho: *rho,
                    phi: *phi,
                    faces: vec![f.clone()],
                });
            }
        }
    }
    (lines, of_face)
}

/// The ground truth a run is scored against: the world's marks and lines.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct TrueMap {
    /// Pole name → (x, y), m.
    pub marks: BTreeMap<String, [f64; 2]>,
    /// The world's lines (walls and box faces merged where collinear).
    pub lines: Vec<TrueLine>,
}

/// The true identity of every observation of one scan, in order (ground truth, logged beside
/// the observations, never shown to the estimator): the simulator's geom name for a mark, the
/// true line's name for a line; none when a detection has no single true origin.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize, schemars::JsonSchema)]
pub struct ObservationTruth {
    /// Time of the scan, ns.
    pub stamp_ns: u64,
    /// Each mark's true pole, in the observations' order.
    pub marks: Vec<Option<String>>,
    /// Each line's true line, in the observations' order.
    pub lines: Vec<Option<String>>,
}
