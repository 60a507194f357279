//! A rotating lidar (`lidar.skew`): each beam is cast at its own instant over the scan period,
//! from the robot's pose at that physics step. On the office tour, whose turns reach ~1 rad/s,
//! taking such scans as instant ones breaks the line map; de-skewing them with the odometry
//! (`perception.deskew`, which also adds the odometry's error over the scan to each line's
//! covariance) gives back a map as good as the instant lidar's.

use crate::common;

use mjslam::mission::Mission;
use mjslam::run::{Event, NoSink, Sink};

/// The office tour's first `secs` seconds, seed 1, with the lidar rotating or not.
fn office(secs: f64, skew: bool, deskew: bool) -> mjslam::run::Record {
    let mut s = common::scenario("office.toml");
    s.scenario.duration = secs;
    s.scenario.lidar.skew = skew;
    s.scenario.perception.deskew = deskew;
    let summary = Mission::new(s).unwrap().run(&mut NoSink).unwrap();
    summary.slam.unwrap()
}

/// Keeps the scans' timing.
#[derive(Default)]
struct Timing(Vec<(u64, f64, f64, usize)>);

impl Sink for Timing {
    fn event(&mut self, event: &Event) {
        if let Event::Scan(s) = event {
            let scan = &s.scan;
            self.0.push((
                scan.stamp_ns,
                scan.time_increment,
                scan.scan_time,
                scan.ranges.len(),
            ));
        }
    }
}

#[test]
fn a_rotating_lidar_spreads_its_beams_over_the_scan_period() {
    let mut s = common::scenario("office.toml");
    s.scenario.duration = 1.0;
    s.scenario.lidar.skew = true;
    let mut timing = Timing::default();
    Mission::new(s).unwrap().run(&mut timing).unwrap();
    // 10 Hz, 360 beams: a scan opens every 0.1 s and is published once its last beam is cast;
    // beam i at i · 0.1 s / 360.
    assert!(timing.0.len() >= 9, "{} scans in 1 s", timing.0.len());
    for (k, &(stamp, dt, period, n)) in timing.0.iter().enumerate() {
        assert_eq!(stamp, k as u64 * 100_000_000);
        assert!((dt - 0.1 / 360.0).abs() < 1e-15, "{dt}");
        assert!((period - 0.1).abs() < 1e-15);
        assert_eq!(n, 360);
    }
}

#[test]
fn de_skewing_with_the_odometry_gives_back_the_instant_lidars_map() {
    let secs = 200.0;
    let instant = office(secs, false, false);
    let skewed = office(secs, true, false);
    let deskewed = office(secs, true, true);
    let walls = |r: &mjslam::run::Record| r.seen_lines(1.0, 10).len();
    // Taken as instant, skewed scans give lines off their walls: spurious lines and a worse
    // trajectory.
    assert!(
        skewed.spurious_lines() >= 5,
        "skewed: {} spurious lines",
        skewed.spurious_lines()
    );
    assert!(skewed.slam_ate() > 5.0 * instant.slam_ate());
    // De-skewed: no spurious line, no wrong association, every wall the instant lidar maps,
    // and an ATE within 2× of it (both a few mm).
    assert_eq!(deskewed.spurious_lines(), 0);
    assert_eq!(deskewed.wrong_associations(), 0);
    // Every wall it sees ten times is mapped exactly once: 11 of the office's 12 (measured:
    // the instant lidar sees all 12; de-skewed, the slanted wall's far face is seen fewer than
    // ten times).
    let mapped = deskewed.features_per_truth(mjslam::geometry::FeatureKind::Line);
    let seen = deskewed.seen_lines(1.0, 10);
    assert!(
        seen.len() >= 11 && walls(&instant) == 12,
        "{} walls seen",
        seen.len()
    );
    for wall in seen {
        assert_eq!(mapped.get(&wall.name), Some(&1), "{}", wall.name);
    }
    assert!(
        deskewed.slam_ate() <= 2.0 * instant.slam_ate().max(0.002),
        "de-skewed ATE {:.4} m, instant {:.4} m",
        deskewed.slam_ate(),
        instant.slam_ate()
    );
    let (mean_line_error, _) = deskewed.mean_line_error().unwrap();
    assert!(mean_line_error < 0.01, "{mean_line_error}");
}

/// A room 8 m × 8 m around the origin: the east wall's inner face is the plane x = 3.
const ROOM: &str = include_str!("../worlds/room_skew.xml");

#[test]
fn turning_in_place_a_skewed_scan_turns_each_wall_by_the_rotation_during_its_beams() {
    use mjslam::geometry::{Pose2, wrap_angle};
    use mjslam::hw::lidar::Lidar;
    use mjslam::msg::WheelCommand;
    use mjslam::noise::rng as noise_rng;
    use mjslam::perception::lines::LineExtractor;
    use mjslam::scenario::{self, Perturbation};
    use mjslam::sim::World;
    // Turning in place at about 2 rad/s in the room; a 10 Hz, 360-beam rotating lidar without
    // noise. Beam i is measured at t₀ + i·Δt from the lidar pose at tᵢ but taken as if from the
    // pose at t₀, so the east wall's extracted line turns against the instant scan's at t₀. The
    // turn expected is derived from the geometry alone (below; measured 0.066 rad here, where
    // the first-order −ω t̄, with t̄ the mean time of the wall's beams, says 0.051; the exact
    // value also counts the lidar's offset from the axis of rotation and how the rotation
    // grows along the wall). The ω·scan_time is the turn of the last beam against the
    // first, not of a wall seen over part of the scan.
    let robot = common::robot();
    let (_dir, room) = common::temp_file("room.xml", ROOM);
    let mut world = World::load(
        &room,
        &robot,
        &Perturbation::default(),
        0.002,
        Pose2::default(),
    )
    .unwrap();
    world.set_command(WheelCommand {
        left: -6.0,
        right: 6.0,
    });
    for _ in 0..500 {
        world.step(); // 1 s: up to speed
    }
    let cfg = scenario::Lidar {
        skew: true,
        ..scenario::Lidar::default()
    };
    let mut lidar = Lidar::new(&cfg, noise_rng(0, mjslam::noise::Stream::Lidar));
    let (n, interval) = (lidar.bearings().len(), lidar.beam_interval_ns());
    let t0 = world.time_ns();
    let instant_hits = world.cast_rays(lidar.bearings(), lidar.max_range());
    let instant = lidar.read(t0, &instant_hits);
    let mut hits = Vec::new();
    let mut poses = vec![(t0, world.truth().pose)];
    while hits.len() < n {
        let now = world.time_ns();
        let due = (((now - t0) as f64 / interval + 1e-9).floor() as usize + 1).min(n);
        if due > hits.len() {
            let from = hits.len();
            hits.extend(world.cast_rays(&lidar.bearings()[from..due], lidar.max_range()));
        }
        world.step();
        poses.push((world.time_ns(), world.truth().pose));
    }
    let skewed = lidar.read(t0, &hits);
    let (theta0, theta1) = (poses[0].1.theta, poses[poses.len() - 1].1.theta);
    let span = (poses[poses.len() - 1].0 - t0) as f64 * 1e-9;
    let omega = wrap_angle(theta1 - theta0) / span;
    assert!(omega > 1.0, "ω = {omega} rad/s");

    let extractor = LineExtractor::new(&scenario::Lines::default(), &cfg);
    // The east wall: the line with ρ ≈ 3 − (lidar x) seen in each scan, and its beams.
    let east = |scan: &mjslam::msg::LaserScan| {
        extractor
            .extract(scan)
            .into_iter()
            .max_by_key(|s| s.beams.len())
            .filter(|s| s.beams.len() > 20)
            .map(|s| (s.obs.alpha, s.beams))
            .unwrap()
    };
    let (a_instant, _) = east(&instant);
    let (a_skewed, beams) = east(&skewed);
    // The expected turn, from the geometry alone: beam i leaves the lidar pose Lᵢ (the true
    // pose at tᵢ, interpolated between physics steps) at world angle Lᵢ.θ + bᵢ and meets
    // x = 3 at rᵢ = (3 − Lᵢ.x) / cos(Lᵢ.θ + bᵢ); taken as instant, it is the point
    // rᵢ (cos bᵢ, sin bᵢ) in L₀'s frame. The principal axis of those points, against the wall's
    // true direction in L₀'s frame (the instant scan's), is the turn.
    let sensor = Pose2::new(
        robot.lidar_position[0],
        robot.lidar_position[1],
        robot.lidar_yaw,
    );
    let lidar_at = |t: u64| mjslam::perception::pose_at(&poses, t).oplus(&sensor);
    let pts: Vec<[f64; 2]> = beams
        .iter()
        .map(|&i| {
            let l = lidar_at(skewed.beam_time_ns(i));
            let b = skewed.angle(i);
            let r = (3.0 - l.x) / (l.theta + b).cos();
            [r * b.cos(), r * b.sin()]
        })
        .collect();
    let k = pts.len() as f64;
    let (mx, my) = (
        pts.iter().map(|p| p[0]).sum::<f64>() / k,
        pts.iter().map(|p| p[1]).sum::<f64>() / k,
    );
    let (sxx, syy, sxy) = pts.iter().fold((0.0, 0.0, 0.0), |(a, b, c), p| {
        let (dx, dy) = (p[0] - mx, p[1] - my);
        (a + dx * dx, b + dy * dy, c + dx * dy)
    });
    let direction = 0.5 * (2.0 * sxy).atan2(sxx - syy);
    // The wall x = 3 runs along world y: in L₀'s frame at π/2 − L₀.θ.
    let true_direction = std::f64::consts::FRAC_PI_2 - lidar_at(t0).theta;
    let half_turn = |a: f64| wrap_angle(2.0 * a) / 2.0;
    let expected = half_turn(direction - true_direction);
    let got = half_turn(a_skewed - a_instant);
    let mean_t = beams
        .iter()
        .map(|&i| i as f64 * interval * 1e-9)
        .sum::<f64>()
        / beams.len() as f64;
    eprintln!("first order −ω t̄: {:.4} rad", -omega * mean_t);
    eprintln!("ω {omega:.3} rad/s; wall turned {got:.4} rad, expected {expected:.4}");
    assert!(
        (got - expected).abs() < 0.1 * expected.abs(),
        "turned {got} rad, expected {expected} rad"
    );
    // De-skewed to t₀ (through the true poses at the physics steps), the wall is back where the
    // instant scan has it, five times closer at least.
    let fixed = mjslam::perception::deskew(
        &skewed,
        |t| mjslam::perception::pose_at(&poses, t),
        t0,
        &sensor,
    );
    let (a_fixed, _) = east(&fixed);
    let left = half_turn(a_fixed - a_instant);
    eprintln!("de-skewed: {left:.5} rad");
    assert!(
        left.abs() * 5.0 < got.abs(),
        "de-skewed still {left} rad off"
    );
}

#[test]
fn de_skewed_scans_keep_the_filter_honest_over_ten_runs() {
    // The office tour with the rotating lidar de-skewed, seeds 1-10 (run i: seed 1 + i). A
    // scan's observations share the odometry's error over the scan (msg::SharedError) and the
    // update takes it as correlated noise. Measured over 20 runs (README of 18f6fbd "A rotating lidar"):
    // pose ANEES in band at 87% of steps, the lines' landmark ANEES 2.02 in its band; taking
    // each observation's de-skew error as its own gave 40% in band (mean 4.77). Here, 10 runs:
    // 89% (mean 2.90); without the cross-covariances in the update, the same 10 runs: 65%
    // (mean 4.46).
    let mut s = common::scenario("office.toml");
    s.scenario.lidar.skew = true;
    s.scenario.perception.deskew = true;
    s.scenario.expect = None;
    let report = mjslam::eval::monte_carlo::evaluate(
        &s,
        10,
        2,
        |s| Ok(Mission::new(s)?.run(&mut NoSink)?.slam.expect("SLAM")),
        || {},
    )
    .unwrap();
    let landmarks = &report.landmark_anees[&mjslam::geometry::FeatureKind::Line];
    eprintln!(
        "10 runs: pose ANEES in band {:.2} (mean {:.2}, band {:?}); landmark ANEES {:.2} in {:?} over {}",
        report.anees_in_band,
        report.anees_mean,
        report.anees_band,
        landmarks.mean,
        landmarks.band,
        landmarks.count
    );
    assert!(report.anees_in_band > 0.75, "{}", report.anees_in_band);
    assert!(
        report.anees_mean < report.anees_band.1,
        "mean ANEES {} above the band",
        report.anees_mean
    );
    // The map not overconfident either (10 runs measured 1.58, below the band: pessimistic).
    assert!(
        landmarks.mean < landmarks.band.1,
        "landmark ANEES {} above {:?}",
        landmarks.mean,
        landmarks.band
    );
}

/// What a run gives its sinks that the perception front end works from and gives out.
#[derive(Default)]
struct Perception {
    scans: Vec<mjslam::msg::LaserScan>,
    poses: Vec<(u64, mjslam::geometry::Pose2)>,
    increments: Vec<(u64, u64, [[f64; 3]; 3])>,
    marks: Vec<mjslam::msg::PointScan>,
    lines: Vec<mjslam::msg::LineScan>,
}

impl Perception {
    fn scan(&mut self, scan: &mjslam::msg::LaserScan, _: &[mjslam::truth::BeamTruth]) {
        self.scans.push(scan.clone());
    }

    fn odometry(
        &mut self,
        stamp_ns: u64,
        delta: Option<&mjslam::msg::OdometryDelta>,
        pose: &mjslam::geometry::Pose2,
    ) {
        self.poses.push((stamp_ns, *pose));
        if let Some(d) = delta {
            self.increments.push((d.start_ns, d.stamp_ns, d.covariance));
        }
    }

    fn marks(&mut self, marks: &mjslam::msg::PointScan) {
        self.marks.push(marks.clone());
    }

    fn lines(&mut self, lines: &mjslam::msg::LineScan) {
        self.lines.push(lines.clone());
    }
}

impl Sink for Perception {
    fn event(&mut self, event: &Event) {
        match event {
            Event::Odometry(o) => self.odometry(o.stamp_ns, o.delta.as_ref(), &o.pose),
            Event::Scan(s) => self.scan(&s.scan, &s.truth),
            Event::Marks(m) => self.marks(m),
            Event::Lines(l) => self.lines(l),
            _ => {}
        }
    }
}

/// One front end for every route: a mission's observations of its rotating lidar's scans are
/// what the ROS 2 bag replay's route (`replay::bag::observe`) makes of the same raw scans and
/// odometry messages, bit for bit (de-skewed to the same instant: a mission's is the step that
/// cast the last beam, a bag's the scan's stamp). Marks as well as lines: the corridor loop's
/// walls and poles (`mixed`, driven up its west corridor past both poles), its lidar made to
/// rotate.
#[test]
fn a_mission_and_the_bag_replay_make_the_same_observations_of_the_same_scan() {
    let mut s = common::scenario("mixed.toml");
    s.scenario.duration = 8.0;
    s.scenario.start = [-5.0, -3.0, std::f64::consts::FRAC_PI_2];
    s.scenario.route.waypoints = vec![[-5.0, 3.0]];
    s.scenario.lidar.skew = true;
    s.scenario.perception.deskew = true;
    let sensor = {
        let r = common::robot();
        mjslam::geometry::Pose2::new(r.lidar_position[0], r.lidar_position[1], r.lidar_yaw)
    };
    let front = mjslam::perception::front::FrontEnd::new(&s.scenario, sensor);
    let mut seen = Perception::default();
    Mission::new(s).unwrap().run(&mut seen).unwrap();
    assert_eq!(seen.lines.len(), seen.scans.len(), "a line scan per scan");
    let trail = mjslam::perception::front::OdometryTrail {
        poses: &seen.poses,
        increments: &seen.increments,
    };
    let (mut deskewed, mut lines, mut marks) = (0, 0, 0);
    for (k, raw) in seen.scans.iter().enumerate() {
        let recorded_lines = &seen.lines[k];
        let recorded_marks = &seen.marks[k];
        let reference = recorded_lines.stamp_ns;
        let (m, l, was) = mjslam::replay::bag::observe(&front, raw, reference, trail, [true, true]);
        deskewed += usize::from(was);
        let (m, l) = (m.unwrap(), l.unwrap());
        // Bit for bit: the Debug form prints every f64 so that it reads back exactly.
        assert_eq!(
            format!("{:?}", l),
            format!("{:?}", recorded_lines),
            "scan {k}: lines"
        );
        let unlabelled = mjslam::msg::PointScan {
            marks: recorded_marks
                .marks
                .iter()
                .map(|o| mjslam::msg::PointObs {
                    id: None,
                    ..o.clone()
                })
                .collect(),
            ..recorded_marks.clone()
        };
        assert_eq!(
            format!("{:?}", m),
            format!("{:?}", unlabelled),
            "scan {k}: marks"
        );
        lines += l.lines.len();
        marks += m.marks.len();
    }
    // The property is about de-skewed scans with something in them.
    assert_eq!(deskewed, seen.scans.len());
    assert!(seen.scans.len() >= 70, "{} scans", seen.scans.len());
    eprintln!(
        "{} scans, {deskewed} de-skewed: {lines} lines, {marks} marks",
        seen.scans.len()
    );
    assert!(lines >= 200 && marks >= 100, "{lines} lines, {marks} marks");
}
