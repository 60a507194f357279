//! Waypoint following by pure pursuit (Coulter, "Implementation of the Pure Pursuit Path
//! Tracking Algorithm", CMU-RI-TR-92-01): steer along the arc through a look-ahead point on the
//! route; turn in place when the point is far off the heading.

use crate::geometry::Pose2;
use crate::msg::WheelCommand;
use crate::robot::RobotDescription;
use crate::scenario;

/// Beyond this bearing to the look-ahead point the robot turns in place, rad.
const TURN_IN_PLACE: f64 = std::f64::consts::FRAC_PI_3;

pub struct Follower {
    cfg: scenario::Control,
    /// The route with laps unrolled, preceded by the start position.
    path: Vec<[f64; 2]>,
    /// Index into `path` of the waypoint being driven to.
    target: usize,
    radius: [f64; 2],
    track: f64,
    speed: f64,
}

impl Follower {
    /// A follower for `route`, starting from `start`, commanding wheels of the nominal robot.
    pub fn new(
        route: &scenario::Route,
        cfg: &scenario::Control,
        robot: &RobotDescription,
        start: Pose2,
    ) -> Self {
        let mut path = vec![[start.x, start.y]];
        for _ in 0..route.laps {
            path.extend_from_slice(&route.waypoints);
        }
        Self {
            cfg: cfg.clone(),
            path,
            target: 1,
            radius: [robot.left_wheel.radius, robot.right_wheel.radius],
            track: robot.track(),
            speed: 0.0,
        }
    }

    /// True once the last waypoint has been reached.
    pub fn done(&self) -> bool {
        self.target >= self.path.len()
    }

    /// Waypoints reached so far.
    pub fn reached(&self) -> usize {
        self.target - 1
    }

    /// Wheel commands for the robot believed to be at `pose`, `dt` seconds after the last call.
    pub fn command(&mut self, pose: Pose2, dt: f64) -> WheelCommand {
        let dist = |p: [f64; 2]| (p[0] - pose.x).hypot(p[1] - pose.y);
        while !self.done() && dist(self.path[self.target]) < self.cfg.tolerance {
            self.target += 1;
        }
        if self.done() {
            self.speed = 0.0;
            return WheelCommand::default();
        }
        let goal = self.lookahead_point(pose);
        let local = pose.inverse().0.transform_point(goal);
        let bearing = local[1].atan2(local[0]);
        let (v_wanted, omega) = if bearing.abs() > TURN_IN_PLACE {
            (0.0, self.cfg.max_turn_rate * bearing.signum())
        } else {
            // Slow down for the final waypoint so it is not overshot.
            let to_end = dist(*self.path.last().expect("path has the start"));
            let last_leg = self.target + 1 == self.path.len();
            let v = if last_leg {
                self.cfg.speed.min(0.1 + to_end)
            } else {
                self.cfg.speed
            };
            let l = local[0].hypot(local[1]).max(1e-6);
            let curvature = 2.0 * local[1] / (l * l);
            let omega = v * curvature;
            // Keep the arc when the turn rate saturates: slow down instead.
            let scale = (self.cfg.max_turn_rate / omega.abs()).min(1.0);
            (v * scale, omega * scale)
        };
        let dv = self.cfg.max_acceleration * dt;
        self.speed = v_wanted.clamp(self.speed - dv, self.speed + dv);
        let omega = if v_wanted > 0.0 {
            omega * self.speed / v_wanted
        } else {
            omega
        };
        let half = 0.5 * self.track * omega;
        WheelCommand {
            left: (self.speed - half) / self.radius[0],
            right: (self.speed + half) / self.radius[1],
        }
    }

    /// The point `lookahead` metres ahead of the robot's projection on the current leg, no
    /// further than the leg's end.
    fn lookahead_point(&self, pose: Pose2) -> [f64; 2] {
        let a = self.path[self.target - 1];
        let b = self.path[self.target];
        let (ex, ey) = (b[0] - a[0], b[1] - a[1]);
        let len = ex.hypot(ey);
        if len < 1e-9 {
            return b;
        }
        let along = (((pose.x - a[0]) * ex + (pose.y - a[1]) * ey) / len).clamp(0.0, len);
        let s = (along + self.cfg.lookahead).min(len);
        [a[0] + ex * s / len, a[1] + ey * s / len]
    }
}
