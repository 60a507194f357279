//! Recorded datasets as the estimator's messages: odometry increments and range–bearing
//! sightings of identified point landmarks, read from one of two plain text formats.
//!
//! **GTSAM's planar format** (`gtsam/slam/dataset.cpp`, `load2D`; e.g. the Victoria Park file
//! GTSAM ships), one record a line:
//!
//! ```text
//! ODOMETRY i j dx dy dθ  v0 v1 v2 v3 v4 v5     pose j = pose i ⊕ (dx, dy, dθ)
//! LANDMARK i l x y  v1 v2 v3                  landmark l seen from pose i at (x, y) in its frame
//! BR i l bearing range  σ_bearing σ_range      the same as bearing and range
//! ```
//!
//! The odometry's six numbers are read as GTSAM's automatic guess does: `v0 0 0 v3 0 v5` (what
//! Victoria Park has) is a covariance `[v0 v1 v2; v1 v3 v4; v2 v4 v5]` ("COV"), `v0 0 v2 v3 0 0`
//! is TORO's order `[v0 v1 v4; v1 v2 v5; v4 v5 v3]` as a covariance ("GRAPH"); anything else is
//! refused, as GTSAM refuses it. A `LANDMARK` is turned into bearing and range as GTSAM does:
//! its `x y` covariance is taken to describe the uncertainty at 10 m, so with `v1 ≈ v3` the
//! bearing σ is `√(v1 / 10)` and the range σ `√v1` (GTSAM's choice; other covariances get GTSAM's
//! fallback of 1 and 1). Poses form a chain (ids increase; landmarks share the id space); a
//! pose's sightings form one scan, at `t = k` s for the k-th pose (the file has no times).
//!
//! **mjslam's format**, for bringing one's own data (`# mjslam dataset 1` on the first line):
//!
//! ```text
//! ODOM t dx dy dθ  cxx cxy cxθ cyy cyθ cθθ     an increment ending at t (s), its covariance
//! RB t range bearing  crr crb cbb [id]         a sighting at t: range (m), bearing (rad), its
//!                                              covariance, and the landmark's id if known
//! ```
//!
//! Times never decrease; sightings with the same `t` form one scan, taken after the odometry up
//! to `t`. `#` starts a comment.

use std::path::Path;

use super::{Error, Place, Problem, clip};
use crate::geometry::Pose2;
use crate::msg::{OdometryDelta, PointObs, PointScan, limits};
use crate::run::{Event, OdometryReading};
use crate::truth::ObservationTruth;

/// A dataset read from a file.
#[derive(Debug, Clone, PartialEq)]
pub struct Dataset {
    /// Odometry readings ([`Event::Odometry`]: the first at t = 0 without an increment, as an
    /// encoder's first reading, then one per increment, its pose the increments composed from
    /// the origin) and scans of sightings ([`Event::Marks`], each followed by its
    /// [`Event::ObservationTruth`]: no truth), in file order: what the harness is fed.
    pub events: Vec<Event>,
    /// The distinct landmark ids sighted.
    pub landmarks: std::collections::BTreeSet<String>,
}

/// Reads a dataset, telling the format by its first record (see the module's doc).
pub fn read(path: &Path) -> std::result::Result<Dataset, Error> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::file(path, e))?;
    parse(&text, path)
}

/// Parses a dataset's text (`path` names it in errors).
pub fn parse(text: &str, path: &Path) -> std::result::Result<Dataset, Error> {
    let mjslam = text
        .lines()
        .next()
        .is_some_and(|l| l.trim_start().starts_with("# mjslam dataset"));
    let mut b = Builder::default();
    for (n, line) in text.lines().enumerate() {
        let line = line.split('#').next().unwrap_or_default().trim();
        if line.is_empty() {
            continue;
        }
        let r = if mjslam {
            b.mjslam_line(line)
        } else {
            b.gtsam_line(line)
        };
        r.map_err(|problem| {
            let place = Place::Line {
                number: n + 1,
                text: clip(line),
            };
            Error::new(path, place, problem)
        })?;
    }
    b.flush_scan();
    if b.events.is_empty() {
        return Err(Error::file(
            path,
            "no ODOMETRY/LANDMARK/BR (GTSAM) or ODOM/RB (mjslam) records",
        ));
    }
    // The first reading: the origin, no increment yet.
    let first = Event::Odometry(OdometryReading {
        stamp_ns: 0,
        delta: None,
        pose: Pose2::default(),
    });
    b.events.insert(0, first);
    Ok(Dataset {
        events: b.events,
        landmarks: b.landmarks,
    })
}

/// A line's result.
type Result<T> = std::result::Result<T, Problem>;

/// Returns a [`Problem::Format`] from the function.
macro_rules! bail {
    ($($t:tt)*) => {
        return Err(Problem::Format(format!($($t)*)))
    };
}

#[derive(Default)]
struct Builder {
    events: Vec<Event>,
    /// The odometry-only pose so far (the increments composed from the origin).
    odometry: Pose2,
    landmarks: std::collections::BTreeSet<String>,
    /// GTSAM: the latest pose's id, and how many odometry records led to it.
    pose: usize,
    steps: u64,
    /// The scan being collected: its time (ns) and sightings.
    scan: Option<(u64, Vec<PointObs>)>,
    last_ns: u64,
}

/// `count` finite numbers from `fields`, or an error naming what was expected.
fn numbers(fields: &[&str], count: usize, what: &str) -> Result<Vec<f64>> {
    if fields.len() < count {
        bail!("expected {what} ({count} numbers), found {}", fields.len());
    }
    fields[..count]
        .iter()
        .map(|f| match f.parse::<f64>() {
            Ok(v) if v.is_finite() => Ok(v),
            _ => bail!("expected {what}: `{f}` is not a finite number"),
        })
        .collect()
}

fn index(field: Option<&&str>, what: &str) -> Result<usize> {
    field
        .and_then(|f| f.parse::<usize>().ok())
        .ok_or_else(|| Problem::Format(format!("expected {what} (a non-negative integer)")))
}

fn seconds_to_ns(t: f64) -> Result<u64> {
    if !(0.0..1e9).contains(&t) {
        bail!("expected a time in [0, 1e9) s, found {t:?}");
    }
    Ok((t * 1e9).round() as u64)
}

impl Builder {
    fn flush_scan(&mut self) {
        if let Some((stamp_ns, marks)) = self.scan.take() {
            // The sightings' identities are the dataset's to give (their ids), not a truth.
            let truth = ObservationTruth {
                stamp_ns,
                marks: vec![None; marks.len()],
                lines: Vec::new(),
            };
            self.events.push(Event::Marks(Box::new(PointScan {
                stamp_ns,
                sensor: Pose2::default(),
                marks,
            })));
            self.events.push(Event::ObservationTruth(Box::new(truth)));
        }
    }

    /// An increment, checked against the estimator's bounds ([`OdometryDelta::check`]).
    fn increment(
        &mut self,
        start_ns: u64,
        stamp_ns: u64,
        u: [f64; 3],
        c: [[f64; 3]; 3],
    ) -> Result<()> {
        let delta = OdometryDelta {
            start_ns,
            stamp_ns,
            dx: u[0],
            dy: u[1],
            dtheta: u[2],
            covariance: c,
        };
        delta.check()?;
        self.flush_scan();
        self.odometry = self
            .odometry
            .oplus(&Pose2::new(delta.dx, delta.dy, delta.dtheta));
        self.events.push(Event::Odometry(OdometryReading {
            stamp_ns,
            delta: Some(delta),
            pose: self.odometry,
        }));
        self.last_ns = stamp_ns;
        Ok(())
    }

    /// A sighting, checked against the estimator's bounds ([`PointObs::check`]; at most
    /// [`limits::MAX_OBSERVATIONS`] a scan).
    fn sighting(&mut self, stamp_ns: u64, obs: PointObs) -> Result<()> {
        obs.check()?;
        if let Some(id) = &obs.id {
            self.landmarks.insert(id.clone());
        }
        if self.scan.as_ref().is_some_and(|(t, _)| *t != stamp_ns) {
            self.flush_scan();
        }
        let scan = &mut self.scan.get_or_insert_with(|| (stamp_ns, Vec::new())).1;
        if scan.len() == limits::MAX_OBSERVATIONS {
            bail!(
                "expected at most {} sightings at one time, found more at t = {} s",
                limits::MAX_OBSERVATIONS,
                stamp_ns as f64 * 1e-9
            );
        }
        scan.push(obs);
        Ok(())
    }

    fn gtsam_line(&mut self, line: &str) -> Result<()> {
        let f: Vec<&str> = line.split_whitespace().collect();
        match f[0] {
            "ODOMETRY" | "EDGE2" | "EDGE_SE2" | "EDGE" => {
                let (i, j) = (
                    index(f.get(1), "a pose index")?,
                    index(f.get(2), "a pose index")?,
                );
                // Poses and landmarks share one id space (Victoria Park's pose 4 is followed by
                // pose 6, landmark 5 between): a chain of poses, each new id after the last.
                if i != self.pose || j <= i {
                    bail!(
                        "expected the odometry from the latest pose {} to a later one, found {i} → {j}",
                        self.pose
                    );
                }
                let v = numbers(&f[3..], 9, "dx dy dθ and six covariance entries")?;
                // GTSAM's automatic guess of the layout (NoiseFormatAUTO).
                let w = &v[3..9];
                let c = if w[0] != 0.0
                    && w[1] == 0.0
                    && w[2] != 0.0
                    && w[3] != 0.0
                    && w[4] == 0.0
                    && w[5] == 0.0
                {
                    // GRAPH (TORO's order): xx xy yy θθ xθ yθ, a covariance.
                    [[w[0], w[1], w[4]], [w[1], w[2], w[5]], [w[4], w[5], w[3]]]
                } else if w[0] != 0.0
                    && w[1] == 0.0
                    && w[2] == 0.0
                    && w[3] != 0.0
                    && w[4] == 0.0
                    && w[5] != 0.0
                {
                    // COV: the upper triangle row by row.
                    [[w[0], w[1], w[2]], [w[1], w[3], w[4]], [w[2], w[4], w[5]]]
                } else {
                    bail!(
                        "unrecognized covariance layout (GTSAM reads `v0 0 0 v3 0 v5` as a covariance, `v0 0 v2 v3 0 0` in TORO's order)"
                    );
                };
                let k = self.steps;
                self.increment(
                    k * 1_000_000_000,
                    (k + 1) * 1_000_000_000,
                    [v[0], v[1], v[2]],
                    c,
                )?;
                self.pose = j;
                self.steps += 1;
            }
            tag @ ("LANDMARK" | "BR") => {
                let i = index(f.get(1), "a pose index")?;
                let l = index(f.get(2), "a landmark id")?;
                if i != self.pose {
                    bail!(
                        "expected a sighting from the latest pose {}, found pose {i}",
                        self.pose
                    );
                }
                let (range, bearing, sr, sb) = if tag == "LANDMARK" {
                    let v = numbers(&f[3..], 5, "x y and three covariance entries")?;
                    let (sb, sr) = if (v[2] - v[4]).abs() < 1e-4 {
                        ((v[2] / 10.0).sqrt(), v[2].sqrt())
                    } else {
                        (1.0, 1.0)
                    };
                    (v[0].hypot(v[1]), v[1].atan2(v[0]), sr, sb)
                } else {
                    let v = numbers(&f[3..], 4, "bearing range σ_bearing σ_range")?;
                    (v[1], v[0], v[3], v[2])
                };
                if !(range > 0.0 && sr > 0.0 && sb > 0.0) {
                    bail!("expected a positive range and σs");
                }
                self.sighting(
                    self.steps * 1_000_000_000,
                    PointObs {
                        range,
                        bearing,
                        covariance: [[sr * sr, 0.0], [0.0, sb * sb]],
                        id: Some(l.to_string()),
                        shared: None,
                        radius_gain: None,
                    },
                )?;
            }
            // Initial values are not measurements.
            "VERTEX2" | "VERTEX_SE2" | "VERTEX" | "VERTEX_XY" => {}
            other => bail!("expected ODOMETRY, LANDMARK or BR, found `{other}`"),
        }
        Ok(())
    }

    /// A record's time `t` (s) in ns, which must not go back.
    fn time(&self, t: f64) -> Result<u64> {
        let ns = seconds_to_ns(t)?;
        if ns < self.last_ns {
            bail!(
                "expected times that do not decrease, found {t:?} s after {} s",
                self.last_ns as f64 * 1e-9
            );
        }
        Ok(ns)
    }

    fn mjslam_line(&mut self, line: &str) -> Result<()> {
        let f: Vec<&str> = line.split_whitespace().collect();
        match f[0] {
            "ODOM" => {
                let v = numbers(&f[1..], 10, "t dx dy dθ and six covariance entries")?;
                let t = self.time(v[0])?;
                let c = [[v[4], v[5], v[6]], [v[5], v[7], v[8]], [v[6], v[8], v[9]]];
                let start = self.last_ns;
                self.increment(start, t, [v[1], v[2], v[3]], c)?;
            }
            "RB" => {
                let v = numbers(&f[1..], 6, "t range bearing and three covariance entries")?;
                let t = self.time(v[0])?;
                if v[1] <= 0.0 {
                    bail!("expected a positive range, found {:?}", v[1]);
                }
                let c = [[v[3], v[4]], [v[4], v[5]]];
                self.last_ns = t;
                self.sighting(
                    t,
                    PointObs {
                        range: v[1],
                        bearing: v[2],
                        covariance: c,
                        id: f.get(7).map(|s| (*s).to_owned()),
                        shared: None,
                        radius_gain: None,
                    },
                )?;
            }
            other => bail!("expected ODOM or RB, found `{other}`"),
        }
        Ok(())
    }
}
