//! The grid an estimate implies: every raw scan mapped ([`crate::grid::Mapper`]) from the
//! estimator's pose after the scan's step, a rotating lidar's later beams moved along the
//! odometry from it; at the end the grid is scored against the world's true grid.

use std::collections::VecDeque;

use crate::geometry::{Pose2, wrap_angle};
use crate::grid::{Mapper, TrueGrid, score};
use crate::msg::LaserScan;
use crate::run::Record;
use crate::scenario::Scenario;

/// How long the odometry trail is kept, ns: longer than any scan's sweep.
const TRAIL_NS: u64 = 2_000_000_000;

/// How often the grid goes to the sinks (the logs' `/map`), ns of simulated time, for a grid
/// of up to [`SCHEDULE_CELLS`] cells; a larger one's period grows with its size (a 250 m
/// square at 5 cm: every 8 min), so that the log carries about as many cells either way.
pub const GRID_PERIOD_NS: u64 = 5_000_000_000;
/// The cells of a grid sent every [`GRID_PERIOD_NS`].
pub const SCHEDULE_CELLS: u64 = 250_000;

/// The harness's grid mapping: the mapper, the truth, and what a scan waits for.
#[derive(Debug)]
pub(super) struct GridMapping {
    mapper: Mapper,
    truth: Option<TrueGrid>,
    tolerance: f64,
    /// The lidar on the robot, as the robot believes it is mounted.
    mount: Pose2,
    /// Where the robot started (the reachable free space is grown from there).
    start: [f64; 2],
    /// The odometry-only poses of the last [`TRAIL_NS`].
    trail: VecDeque<(u64, Pose2)>,
    /// The raw scan until its step.
    pending: Option<LaserScan>,
    /// When the grid is next due to the sinks, and the last step's stamp.
    due_ns: u64,
    last_ns: u64,
}

impl GridMapping {
    /// The mapping of a run of `s` from `start`: on the true grid's lattice when there is one,
    /// with the lidar at `mount`.
    pub(super) fn new(s: &Scenario, truth: Option<TrueGrid>, mount: Pose2, start: Pose2) -> Self {
        let settings = &s.grid;
        let clear = settings
            .clear_range
            .unwrap_or_else(|| s.lidar.believed().max_range);
        let mapper = match &truth {
            Some(t) => Mapper::like(settings, &t.grid, clear),
            None => Mapper::new(settings, [0.0, 0.0], clear),
        };
        Self {
            mapper,
            truth,
            tolerance: settings.tolerance,
            mount,
            start: [start.x, start.y],
            trail: VecDeque::new(),
            pending: None,
            due_ns: GRID_PERIOD_NS,
            last_ns: 0,
        }
    }

    /// An odometry reading's odometry-only pose.
    pub(super) fn odometry(&mut self, stamp_ns: u64, pose: Pose2) {
        self.trail.push_back((stamp_ns, pose));
        while self
            .trail
            .front()
            .is_some_and(|&(t, _)| t + TRAIL_NS < stamp_ns)
        {
            self.trail.pop_front();
        }
    }

    /// A raw scan, mapped at its step.
    pub(super) fn scan(&mut self, scan: &LaserScan) {
        self.pending = Some(scan.clone());
    }

    /// The step of the scan at `stamp_ns` gave the estimate `pose`: the scan is mapped from it.
    /// Returns the grid when it is due to the sinks ([`GRID_PERIOD_NS`]).
    pub(super) fn step(
        &mut self,
        stamp_ns: u64,
        pose: Pose2,
    ) -> Option<crate::grid::OccupancyGrid> {
        let scan = self.pending.take()?;
        self.last_ns = stamp_ns;
        let reference = odometry_at(&self.trail, stamp_ns);
        let back = reference.map(|r| r.inverse().0);
        let trail = &self.trail;
        self.mapper.insert(&scan, &self.mount, |t| {
            match (&back, odometry_at(trail, t)) {
                (Some(back), Some(then)) => pose.oplus(&back.oplus(&then)),
                _ => pose,
            }
        });
        (stamp_ns >= self.due_ns).then(|| {
            let grid = self.mapper.grid();
            let cells = u64::from(grid.width) * u64::from(grid.height);
            self.due_ns = stamp_ns + GRID_PERIOD_NS * cells.div_ceil(SCHEDULE_CELLS).max(1);
            grid
        })
    }

    /// The grid now, with the last step's stamp (none before the first scan is mapped).
    pub(super) fn last(&self) -> Option<(u64, crate::grid::OccupancyGrid)> {
        (self.mapper.scans() > 0).then(|| (self.last_ns, self.mapper.grid()))
    }

    /// The grid, the truth and the scores into the record.
    pub(super) fn finish(self, rec: &mut Record) {
        if self.mapper.scans() == 0 {
            return;
        }
        let grid = self.mapper.grid();
        rec.grid_scores = self
            .truth
            .as_ref()
            .map(|t| score(&grid, &t.grid, self.tolerance, self.start));
        rec.grid = Some(grid);
        rec.true_grid = self.truth;
    }
}

/// The odometry-only pose at `t`, interpolated between the trail's readings (the nearest
/// reading outside them); none without readings.
fn odometry_at(trail: &VecDeque<(u64, Pose2)>, t: u64) -> Option<Pose2> {
    let k = trail.partition_point(|&(s, _)| s <= t);
    let (a, b) = match (k.checked_sub(1).and_then(|i| trail.get(i)), trail.get(k)) {
        (Some(a), Some(b)) => (a, b),
        (Some(a), None) => return Some(a.1),
        (None, Some(b)) => return Some(b.1),
        (None, None) => return None,
    };
    let f = (t - a.0) as f64 / (b.0 - a.0).max(1) as f64;
    Some(Pose2::new(
        a.1.x + f * (b.1.x - a.1.x),
        a.1.y + f * (b.1.y - a.1.y),
        wrap_angle(a.1.theta + f * wrap_angle(b.1.theta - a.1.theta)),
    ))
}
