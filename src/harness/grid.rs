//! The grid an estimate implies: every raw scan mapped ([`crate::grid::Mapper`]) from the
//! estimator's pose after the scan's step, a rotating lidar's later beams moved along the
//! odometry from it; at the end the grid is scored against the world's true grid.

use crate::geometry::{Pose2, wrap_angle};
use crate::grid::{GridError, GridSettings, Mapper, OccupancyGrid, TrueGrid, score};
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
    /// What a fresh mapper is made from (a smoother's scans are mapped again at the end).
    settings: GridSettings,
    clear: f64,
    truth: Option<TrueGrid>,
    tolerance: f64,
    /// The lidar on the robot, as the robot believes it is mounted.
    mount: Pose2,
    /// Where the robot started (the reachable free space is grown from there).
    start: [f64; 2],
    /// The odometry-only poses of the last [`TRAIL_NS`] (of the whole run, for a smoother).
    trail: Vec<(u64, Pose2)>,
    /// The raw scan until its step.
    pending: Option<LaserScan>,
    /// A smoother's scans with their steps' stamps, mapped again from its final trajectory.
    kept: Option<Vec<(u64, LaserScan)>>,
    /// Whether the estimator sends its own grid (then nothing is mapped here).
    own: bool,
    /// The grid the run ends with, once [`Self::end`] made it.
    last: Option<OccupancyGrid>,
    /// When the grid is next due to the sinks, and the last step's stamp.
    due_ns: u64,
    last_ns: u64,
}

impl GridMapping {
    /// The mapping of a run of `s` from `start`: on the true grid's lattice when there is one,
    /// with the lidar at `mount`; the scans kept for the end when the estimator is a
    /// `smoother`.
    pub(super) fn new(
        s: &Scenario,
        truth: Option<TrueGrid>,
        mount: Pose2,
        start: Pose2,
        smoother: bool,
    ) -> Self {
        let settings = s.grid.clone();
        let clear = settings
            .clear_range
            .unwrap_or_else(|| s.lidar.believed().max_range);
        Self {
            mapper: blank(&settings, truth.as_ref(), clear),
            settings,
            clear,
            truth,
            tolerance: s.grid.tolerance,
            mount,
            start: [start.x, start.y],
            trail: Vec::new(),
            pending: None,
            kept: smoother.then(Vec::new),
            own: false,
            last: None,
            due_ns: GRID_PERIOD_NS,
            last_ns: 0,
        }
    }

    /// An odometry reading's odometry-only pose.
    pub(super) fn odometry(&mut self, stamp_ns: u64, pose: Pose2) {
        self.trail.push((stamp_ns, pose));
        // Trimmed in bulk (a smoother's trail is kept whole).
        let old = self
            .trail
            .partition_point(|&(t, _)| t + TRAIL_NS < stamp_ns);
        if self.kept.is_none() && old > 1024 {
            self.trail.drain(..old);
        }
    }

    /// A raw scan, mapped at its step.
    pub(super) fn scan(&mut self, scan: &LaserScan) {
        if !self.own {
            self.pending = Some(scan.clone());
        }
    }

    /// The step of the scan at `stamp_ns` gave the estimate `pose`, and the estimator's own grid
    /// `own` when it sends one: the scan is mapped from the pose, unless the estimator has a
    /// grid of its own. Returns the grid when it is due to the sinks ([`GRID_PERIOD_NS`]); the
    /// estimator's own grid refused by its check.
    pub(super) fn step(
        &mut self,
        stamp_ns: u64,
        pose: Pose2,
        own: Option<&OccupancyGrid>,
    ) -> Result<Option<OccupancyGrid>, GridError> {
        self.last_ns = stamp_ns;
        if let Some(own) = own {
            self.own = true;
            self.pending = None;
            self.kept = None;
            if stamp_ns < self.due_ns {
                return Ok(None);
            }
            own.check()?;
            self.schedule(stamp_ns, own);
            return Ok(Some(own.clone()));
        }
        let Some(scan) = self.pending.take() else {
            return Ok(None);
        };
        insert(
            &mut self.mapper,
            &self.trail,
            &self.mount,
            &scan,
            stamp_ns,
            pose,
        );
        if let Some(kept) = &mut self.kept {
            kept.push((stamp_ns, scan));
        }
        if stamp_ns < self.due_ns {
            return Ok(None);
        }
        let grid = self.mapper.grid();
        self.schedule(stamp_ns, &grid);
        Ok(Some(grid))
    }

    /// The next grid due after one of `grid`'s size sent at `stamp_ns`.
    fn schedule(&mut self, stamp_ns: u64, grid: &OccupancyGrid) {
        let cells = u64::from(grid.width) * u64::from(grid.height);
        self.due_ns = stamp_ns + GRID_PERIOD_NS * cells.div_ceil(SCHEDULE_CELLS).max(1);
    }

    /// The run is over: the grid it ends with (the estimator's own, `own`, checked; else its
    /// scans mapped again from a smoother's final `trajectory`; else the grid mapped along the
    /// run), with the last step's stamp; none before a scan was mapped.
    pub(super) fn end(
        &mut self,
        own: Option<&OccupancyGrid>,
        trajectory: Option<Vec<(u64, Pose2)>>,
    ) -> Result<Option<(u64, OccupancyGrid)>, GridError> {
        if let Some(own) = own {
            own.check()?;
            self.last = Some(own.clone());
        } else if self.own {
            // It sent grids, and has none at the end: it ends without one.
            self.last = None;
        } else {
            if let (Some(kept), Some(trajectory)) = (self.kept.take(), trajectory) {
                let mut mapper = blank(&self.settings, self.truth.as_ref(), self.clear);
                for (stamp_ns, scan) in &kept {
                    if let Some(pose) = pose_at(&trajectory, *stamp_ns) {
                        insert(&mut mapper, &self.trail, &self.mount, scan, *stamp_ns, pose);
                    }
                }
                self.mapper = mapper;
            }
            self.last = (self.mapper.scans() > 0).then(|| self.mapper.grid());
        }
        Ok(self.last.clone().map(|g| (self.last_ns, g)))
    }

    /// The last step's stamp, ns.
    pub(super) fn last_ns(&self) -> u64 {
        self.last_ns
    }

    /// The grid, the truth and the scores into the record.
    pub(super) fn finish(self, rec: &mut Record) {
        let Some(grid) = self.last else {
            return;
        };
        rec.grid_scores = self
            .truth
            .as_ref()
            .map(|t| score(&grid, &t.grid, self.tolerance, self.start));
        rec.grid = Some(grid);
        rec.true_grid = self.truth;
    }
}

/// An empty mapper of `settings`, on the true grid's lattice when there is one.
fn blank(settings: &GridSettings, truth: Option<&TrueGrid>, clear: f64) -> Mapper {
    match truth {
        Some(t) => Mapper::like(settings, &t.grid, clear),
        None => Mapper::new(settings, [0.0, 0.0], clear),
    }
}

/// `scan` into `mapper` from the robot's `pose` at its step `stamp_ns`: each beam from the
/// pose moved along the odometry `trail` from the step to the beam's time.
fn insert(
    mapper: &mut Mapper,
    trail: &[(u64, Pose2)],
    mount: &Pose2,
    scan: &LaserScan,
    stamp_ns: u64,
    pose: Pose2,
) {
    let back = pose_at(trail, stamp_ns).map(|r| r.inverse().0);
    mapper.insert(scan, mount, |t| match (&back, pose_at(trail, t)) {
        (Some(back), Some(then)) => pose.oplus(&back.oplus(&then)),
        _ => pose,
    });
}

/// The pose at `t` of time-ordered `poses`, interpolated between the two around it (the
/// nearest outside them); none without poses.
fn pose_at(poses: &[(u64, Pose2)], t: u64) -> Option<Pose2> {
    let k = poses.partition_point(|&(s, _)| s <= t);
    let (a, b) = match (k.checked_sub(1).and_then(|i| poses.get(i)), poses.get(k)) {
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
