//! Waypoint following by pure pursuit (Coulter, "Implementation of the Pure Pursuit Path
//! Tracking Algorithm", CMU-RI-TR-92-01): steer along the arc through a look-ahead point on the
//! route; turn in place when the point is far off the heading.

use crate::geometry::Pose2;
use crate::msg::WheelCommand;
use crate::scenario;

/// Beyond this bearing to the look-ahead point the robot turns in place, rad.
const TURN_IN_PLACE: f64 = std::f64::consts::FRAC_PI_3;

/// The wheels the follower commands, as the robot is believed to be built (nominal URDF).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Drive {
    /// Left and right wheel radius, m.
    pub wheel_radius: [f64; 2],
    /// Distance between the wheels' contact points, m.
    pub track: f64,
}

pub struct Follower {
    cfg: scenario::Control,
    /// The start position.
    start: [f64; 2],
    /// One lap's waypoints.
    waypoints: Vec<[f64; 2]>,
    /// Points on the route: the start, then every lap's waypoints (never unrolled: a route of
    /// 4 294 967 295 laps costs what one lap does).
    len: u64,
    /// Index on the route of the waypoint being driven to.
    target: u64,
    radius: [f64; 2],
    track: f64,
    speed: f64,
}

impl Follower {
    /// A follower for `route`, starting from `start`, commanding the wheels of `drive`.
    pub fn new(
        route: &scenario::Route,
        cfg: &scenario::Control,
        drive: Drive,
        start: Pose2,
    ) -> Self {
        Self {
            cfg: cfg.clone(),
            start: [start.x, start.y],
            waypoints: route.waypoints.clone(),
            len: 1 + u64::from(route.laps) * route.waypoints.len() as u64,
            target: 1,
            radius: drive.wheel_radius,
            track: drive.track,
            speed: 0.0,
        }
    }

    /// True once the last waypoint has been reached.
    pub fn done(&self) -> bool {
        self.target >= self.len
    }

    /// Waypoints reached so far.
    pub fn reached(&self) -> u64 {
        self.target - 1
    }

    /// The point `i` of the route (0: the start).
    fn point(&self, i: u64) -> [f64; 2] {
        match i {
            0 => self.start,
            i => self.waypoints[((i - 1) % self.waypoints.len() as u64) as usize],
        }
    }

    /// Wheel commands for the robot believed to be at `pose`, `dt` seconds after the last call.
    pub fn command(&mut self, pose: Pose2, dt: f64) -> WheelCommand {
        let dist = |p: [f64; 2]| (p[0] - pose.x).hypot(p[1] - pose.y);
        while !self.done() && dist(self.point(self.target)) < self.cfg.tolerance {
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
            let to_end = dist(self.point(self.len - 1));
            let last_leg = self.target + 1 == self.len;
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
        let a = self.point(self.target - 1);
        let b = self.point(self.target);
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

#[cfg(test)]
mod tests {
    use super::*;

    const DRIVE: Drive = Drive {
        wheel_radius: [0.05, 0.05],
        track: 0.3,
    };

    fn route(waypoints: &[[f64; 2]]) -> scenario::Route {
        scenario::Route {
            waypoints: waypoints.to_vec(),
            laps: 1,
        }
    }

    /// The pose after `dt` of the commanded wheel speeds (unicycle kinematics).
    fn drive(p: Pose2, cmd: WheelCommand, dt: f64) -> Pose2 {
        let (vl, vr) = (
            cmd.left * DRIVE.wheel_radius[0],
            cmd.right * DRIVE.wheel_radius[1],
        );
        let (v, w) = (0.5 * (vl + vr), (vr - vl) / DRIVE.track);
        p.oplus(&Pose2::new(v * dt, 0.0, w * dt))
    }

    #[test]
    fn reaches_every_waypoint_of_a_square() {
        let cfg = scenario::Control::default();
        let square = [[2.0, 0.0], [2.0, 2.0], [0.0, 2.0], [0.0, 0.0]];
        let mut f = Follower::new(&route(&square), &cfg, DRIVE, Pose2::default());
        let (mut p, dt) = (Pose2::default(), 1.0 / cfg.rate);
        let mut closest = [f64::INFINITY; 4];
        for _ in 0..2000 {
            if f.done() {
                break;
            }
            p = drive(p, f.command(p, dt), dt);
            for (c, w) in closest.iter_mut().zip(&square) {
                *c = c.min((p.x - w[0]).hypot(p.y - w[1]));
            }
        }
        assert!(f.done(), "route not done after 100 s, at {p:?}");
        assert_eq!(f.reached(), 4);
        for (c, w) in closest.iter().zip(&square) {
            assert!(*c < cfg.tolerance, "passed {w:?} at {c:.3} m");
        }
    }

    #[test]
    fn a_route_of_four_billion_laps_costs_what_one_does() {
        let cfg = scenario::Control::default();
        let laps = scenario::Route {
            waypoints: vec![[1.0, 0.0], [0.0, 0.0]],
            laps: u32::MAX,
        };
        let mut f = Follower::new(&laps, &cfg, DRIVE, Pose2::default());
        assert!(!f.done());
        // At the first waypoint: the next one is the second, then the first of lap two.
        let cmd = f.command(Pose2::new(1.0, 0.0, std::f64::consts::PI), 0.05);
        assert_eq!(f.reached(), 1);
        assert!(cmd.left.is_finite() && cmd.right.is_finite());
        assert_eq!(f.point(3), [1.0, 0.0]);
        assert_eq!(f.point(2 * u64::from(u32::MAX)), [0.0, 0.0]);
    }

    #[test]
    fn turns_in_place_towards_a_waypoint_behind() {
        let cfg = scenario::Control::default();
        let mut f = Follower::new(&route(&[[-2.0, 0.1]]), &cfg, DRIVE, Pose2::default());
        let cmd = f.command(Pose2::default(), 0.05);
        // No forward speed, turning left (the waypoint is a little to the left of behind).
        assert!((cmd.left + cmd.right).abs() < 1e-12, "{cmd:?}");
        assert!(cmd.right > 0.0, "{cmd:?}");
        let omega = (cmd.right - cmd.left) * 0.05 / DRIVE.track;
        assert!((omega - cfg.max_turn_rate).abs() < 1e-9, "ω = {omega}");
    }

    #[test]
    fn speed_rises_no_faster_than_the_acceleration_limit() {
        let cfg = scenario::Control::default();
        let mut f = Follower::new(&route(&[[10.0, 0.0]]), &cfg, DRIVE, Pose2::default());
        let dt = 0.05;
        let mut last = 0.0;
        for k in 0..20 {
            let cmd = f.command(Pose2::new(0.01 * k as f64, 0.0, 0.0), dt);
            let v = 0.5 * (cmd.left + cmd.right) * 0.05;
            assert!(
                v - last <= cfg.max_acceleration * dt + 1e-12,
                "step {k}: {last} → {v}"
            );
            last = v;
        }
        assert!((last - cfg.speed).abs() < 1e-9, "cruise speed {last}");
    }
}
