//! Occupancy grids: the true grid cut from a world's geometry against cells worked by hand, the
//! scores against brute-force counts, runs' grids against the truth, and the files Nav2 loads.

use crate::common;

use mjslam::geometry::Pose2;
use mjslam::grid::map::{Cell, OccupancyGrid};
use mjslam::grid::score;
use mjslam::mission::Mission;
use mjslam::run::NoSink;
use mjslam::scenario::{EstimatorKind, EstimatorSettings, Perturbation};
use mjslam::sim::World;

/// A world of geoms at known places, the robot at the origin, for 0.1 m cells: an axis-aligned
/// box, a box turned 45° on a cell corner, a cylinder on a cell corner, a glass pane, a kerb
/// below the scan plane and a walker (a mocap body).
const HAND_BUILT: &str = r#"
<mujoco model="hand_built">
  <worldbody>
    <geom name="floor" type="plane" size="10 10 0.1"/>
    <geom name="plain" type="box" pos="1.0 0.5 0.5" size="0.2 0.05 0.5"/>
    <geom name="turned" type="box" pos="0 -1 0.5" size="0.1 0.1 0.5" euler="0 0 45"/>
    <geom name="pole" type="cylinder" pos="-1 1 0.5" size="0.12 0.5"/>
    <geom name="pane" type="box" group="4" pos="-2 -1.95 0.5" size="0.3 0.01 0.5"/>
    <geom name="kerb" type="box" pos="2 2 0.02" size="0.3 0.3 0.02"/>
    <body name="walker" mocap="true" pos="2 -2 0.5">
      <geom type="cylinder" size="0.2 0.5" contype="0" conaffinity="0"/>
    </body>
  </worldbody>
</mujoco>
"#;

/// The centres of the cells each geom of [`HAND_BUILT`] overlaps, worked by hand.
fn hand_worked() -> Vec<[f64; 2]> {
    let mut cells = Vec::new();
    // The plain box: x in [0.8, 1.2] (4 columns), y in [0.45, 0.55] (rows [0.4, 0.5] and
    // [0.5, 0.6]).
    for x in [0.85, 0.95, 1.05, 1.15] {
        for y in [0.45, 0.55] {
            cells.push([x, y]);
        }
    }
    // The turned box, |x| + |y + 1| ≤ 0.1414 about the corner (0, −1), and the pole, radius
    // 0.12 about the corner (−1, 1): the four cells at the corner and the eight beside them
    // (their nearest points 0.1 m away in the box's L1 and the disc's L2 alike); the diagonal
    // ones are 0.2 (L1) and 0.141 m (L2) away, out.
    for c in [[0.0, -1.0], [-1.0, 1.0]] {
        for (dx, dy) in [
            (-0.05, -0.05),
            (0.05, -0.05),
            (-0.05, 0.05),
            (0.05, 0.05),
            (-0.15, -0.05),
            (-0.15, 0.05),
            (0.15, -0.05),
            (0.15, 0.05),
            (-0.05, -0.15),
            (0.05, -0.15),
            (-0.05, 0.15),
            (0.05, 0.15),
        ] {
            cells.push([c[0] + dx, c[1] + dy]);
        }
    }
    // The glass pane: x in [−2.3, −1.7] (6 columns), y in [−1.96, −1.94] (the row [−2, −1.9]).
    for k in 0..6 {
        cells.push([-2.25 + 0.1 * k as f64, -1.95]);
    }
    cells
}

#[test]
fn the_true_grid_of_a_hand_built_world_is_the_cells_its_geoms_overlap() {
    let (_dir, path) = common::temp_file("hand_built.xml", HAND_BUILT);
    let world = World::load(
        &path,
        &common::robot(),
        &Perturbation::default(),
        0.002,
        Pose2::default(),
    )
    .unwrap();
    let truth = world.true_grid(0.1, &[]).unwrap();
    assert!(truth.left_out.is_empty(), "{:?}", truth.left_out);
    let g = &truth.grid;
    let expected = hand_worked();
    for c in &expected {
        let (i, j) = g.cell_of(*c).expect("inside the grid");
        assert_eq!(g.cell(i, j), Cell::Occupied, "cell at {c:?}");
    }
    // Nothing else: not the floor, the robot, the kerb below the scan plane or the walker.
    assert_eq!(g.counts()[0], expected.len(), "occupied cells");
    // The bounds: the geoms' cuts (x from −2.3 to 1.2, y from −2 to 1.12) and 1 m around,
    // on the lattice of 0.1 m.
    assert!(
        (g.origin[0] + 3.3).abs() < 1e-9 && (g.origin[1] + 3.0).abs() < 1e-9,
        "{:?}",
        g.origin
    );
    assert_eq!((g.width, g.height), (55, 52));
}

/// Brute-force scores of `map` against `truth` on a shared lattice, from the formulas
/// (`grid::score`'s docs): precision, recall and mean distance.
fn brute_force(map: &OccupancyGrid, truth: &OccupancyGrid, tolerance: f64) -> (f64, f64, f64) {
    let cells = |g: &OccupancyGrid, want: Cell| -> Vec<(usize, usize)> {
        (0..g.height as usize)
            .flat_map(|j| (0..g.width as usize).map(move |i| (i, j)))
            .filter(|&(i, j)| g.cell(i, j) == want)
            .collect()
    };
    let nearest = |p: [f64; 2], set: &[[f64; 2]]| {
        set.iter()
            .map(|q| (p[0] - q[0]).hypot(p[1] - q[1]))
            .fold(f64::INFINITY, f64::min)
    };
    let walls: Vec<[f64; 2]> = cells(truth, Cell::Occupied)
        .iter()
        .map(|&(i, j)| truth.center(i, j))
        .collect();
    let mapped: Vec<[f64; 2]> = cells(map, Cell::Occupied)
        .iter()
        .map(|&(i, j)| map.center(i, j))
        .collect();
    let d: Vec<f64> = mapped.iter().map(|&p| nearest(p, &walls)).collect();
    let precision = d.iter().filter(|&&v| v <= tolerance + 1e-9).count() as f64 / d.len() as f64;
    let mean = d.iter().sum::<f64>() / d.len() as f64;
    let free_at = |p: [f64; 2], g: &OccupancyGrid| g.cell_at(p) == Cell::Free;
    let seen: Vec<[f64; 2]> = walls
        .iter()
        .copied()
        .filter(|t| {
            let r = truth.resolution;
            [[r, 0.0], [-r, 0.0], [0.0, r], [0.0, -r]].iter().any(|o| {
                let n = [t[0] + o[0], t[1] + o[1]];
                free_at(n, truth) && free_at(n, map)
            })
        })
        .collect();
    let found = seen
        .iter()
        .filter(|&&t| nearest(t, &mapped) <= tolerance + 1e-9)
        .count();
    (precision, found as f64 / seen.len() as f64, mean)
}

#[test]
fn a_worlds_true_grid_scores_perfectly_against_itself_and_a_shifted_copy_loses_what_the_formulas_say()
 {
    let s = common::scenario("office.toml");
    let start = Pose2::new(s.scenario.start[0], s.scenario.start[1], 0.0);
    let world = World::load(
        &s.world_path,
        &common::robot(),
        &Perturbation::default(),
        0.002,
        start,
    )
    .unwrap();
    // 0.1 m cells keep the brute force quick.
    let truth = world.true_grid(0.1, &[]).unwrap().grid;
    let at = [start.x, start.y];
    let same = score(&truth, &truth, 0.1, at);
    assert_eq!((same.precision, same.recall, same.f1), (1.0, 1.0, 1.0));
    assert_eq!(
        (same.mean_distance, same.false_free, same.coverage),
        (0.0, 0.0, 1.0)
    );
    // Shifted 0.2 m east: walls across x move two cells off their truth (out of the 0.1 m
    // tolerance), walls along x slide along themselves.
    let mut shifted = truth.clone();
    shifted.origin[0] += 0.2;
    let s = score(&shifted, &truth, 0.1, at);
    let (precision, recall, mean) = brute_force(&shifted, &truth, 0.1);
    assert!(
        (s.precision - precision).abs() < 1e-12,
        "{} vs {precision}",
        s.precision
    );
    assert!(
        (s.recall - recall).abs() < 1e-12,
        "{} vs {recall}",
        s.recall
    );
    assert!(
        (s.mean_distance - mean).abs() < 1e-9,
        "{} vs {mean}",
        s.mean_distance
    );
    assert!(precision < 0.9 && recall < 0.95, "a loss: {s:?}");
    assert!(
        s.false_free > 0.0,
        "the shifted map's free cells in the true walls: {s:?}"
    );
}

/// The grid scores of `scenario` run with `kind` for each seed.
fn grid_scores(kind: EstimatorKind, seeds: std::ops::Range<u64>) -> Vec<mjslam::grid::GridScores> {
    seeds
        .map(|seed| {
            let mut s = common::scenario("office.toml");
            s.scenario.seed = seed;
            s.scenario.estimator = Some(EstimatorSettings {
                kind,
                ..Default::default()
            });
            let summary = Mission::new(s).unwrap().run(&mut NoSink).unwrap();
            summary.slam.unwrap().grid_scores.expect("a scored grid")
        })
        .collect()
}

#[test]
fn office_mapped_from_the_ekf_matches_the_walls_and_dead_reckoning_on_the_same_seeds_does_worse() {
    let ekf = grid_scores(EstimatorKind::Ekf, 1..7);
    let dead = grid_scores(EstimatorKind::Odometry, 1..7);
    for (k, s) in ekf.iter().enumerate() {
        assert!(s.f1 >= 0.9, "seed {}: F1 {}", k + 1, s.f1);
        assert!(
            s.false_free <= 0.01,
            "seed {}: false free {}",
            k + 1,
            s.false_free
        );
    }
    let f1 = |v: &[mjslam::grid::GridScores]| v.iter().map(|s| s.f1).collect::<Vec<_>>();
    let paired = mjslam::eval::paired::compare(&f1(&ekf), &f1(&dead), 49).unwrap();
    assert!(
        paired.interval.0 > 0.05,
        "EKF − dead reckoning F1 over 6 seeds: {paired:?}"
    );
}

#[test]
fn a_runs_grid_files_are_what_nav2s_map_server_loads_and_its_log_carries_the_same_grids() {
    let dir = tempfile::tempdir().unwrap();
    let mcap = dir.path().join("run.mcap");
    let out = common::mjslam()
        .args(["run", "scenarios/loop.toml", "--out"])
        .arg(dir.path())
        .arg("--mcap")
        .arg(&mcap)
        .output()
        .unwrap();
    let text = common::assert_ok(&out);
    assert!(
        text.contains("map.pgm, map.yaml, truth_map.pgm, truth_map.yaml and grid.png"),
        "{text}"
    );
    for stem in ["map", "truth_map"] {
        let yaml = std::fs::read_to_string(dir.path().join(format!("{stem}.yaml"))).unwrap();
        // Every key of map_server's format (nav2_map_server's map_io), each once.
        for key in [
            "image",
            "mode",
            "resolution",
            "origin",
            "negate",
            "occupied_thresh",
            "free_thresh",
        ] {
            let n = yaml
                .lines()
                .filter(|l| l.starts_with(&format!("{key}: ")))
                .count();
            assert_eq!(n, 1, "{stem}.yaml's {key}:\n{yaml}");
        }
        assert!(yaml.contains(&format!("image: {stem}.pgm\n")), "{yaml}");
        // The image: a binary PGM whose size is the grid's, each pixel one of the three values.
        let pgm = std::fs::read(dir.path().join(format!("{stem}.pgm"))).unwrap();
        let header: Vec<&[u8]> = pgm.splitn(5, |&b| b == b'\n').collect();
        assert_eq!(header[0], b"P5");
        let size: Vec<usize> = std::str::from_utf8(header[2])
            .unwrap()
            .split(' ')
            .map(|v| v.parse().unwrap())
            .collect();
        assert_eq!(header[3], b"255");
        let pixels = header[4];
        assert_eq!(pixels.len(), size[0] * size[1]);
        assert!(pixels.iter().all(|p| [0, 205, 254].contains(p)));
        // Read as map_server reads it (trinary: occ = (255 - p)/255 against the YAML's
        // thresholds), each pixel is what was written: grey unknown (not free, as it is at
        // Nav2's default free_thresh 0.25), white free, black occupied.
        let thresh = |key: &str| -> f64 {
            let line = yaml.lines().find(|l| l.starts_with(key)).unwrap();
            line[key.len() + 2..].trim().parse().unwrap()
        };
        let (occupied, free) = (thresh("occupied_thresh"), thresh("free_thresh"));
        let load = |p: u8| {
            let occ = (255.0 - f64::from(p)) / 255.0;
            if occ > occupied {
                100
            } else if occ < free {
                0
            } else {
                -1
            }
        };
        assert_eq!((load(0), load(254), load(205)), (100, 0, -1), "{yaml}");
        // loop's outer wall is mapped: black pixels are there, and most of the map is free.
        let black = pixels.iter().filter(|&&p| p == 0).count();
        let white = pixels.iter().filter(|&&p| p == 254).count();
        assert!(
            black > 500 && white > 10 * black,
            "{stem}: {black} black, {white} white"
        );
    }
}

/// `office` for 120 s steered by the truth (so that every estimator drives the same path and
/// sees the same scans), run with `estimator` (`--estimator X` or `--estimator-cmd X`) into
/// `out`; its metrics.json.
fn office_steered_by_the_truth(out: &std::path::Path, estimator: [&str; 2]) -> serde_json::Value {
    let repo = common::repo();
    let text = std::fs::read_to_string(repo.join("scenarios/office.toml"))
        .unwrap()
        .replace("\"../models", &format!("\"{}/models", repo.display()))
        .replace("steer_by = \"slam\"", "steer_by = \"ground_truth\"");
    let scenario = out.with_extension("toml");
    std::fs::write(&scenario, text).unwrap();
    let o = common::mjslam()
        .arg("run")
        .arg(&scenario)
        .args(["--duration", "120", "--out"])
        .arg(out)
        .arg("--tum")
        .arg(out)
        .args(estimator)
        .current_dir(&repo)
        .output()
        .unwrap();
    common::assert_ok(&o);
    serde_json::from_str(&std::fs::read_to_string(out.join("metrics.json")).unwrap()).unwrap()
}

/// An estimator's own grid is what gets scored, not the grid its poses imply; and a smoother's
/// final trajectory is what its grid is mapped from. A process estimator that dead-reckons
/// (tests/estimators/given_map.py) hands over, as its own grid, the EKF run's map as Nav2's
/// map_server would load it from map.pgm + map.yaml: its scores are the EKF's to the bit and
/// its map.pgm the EKF's byte for byte, while dead reckoning's own map scores far worse. The
/// same estimator as a smoother whose final trajectory is the true path: its grid is as good
/// as the EKF's (the EKF's poses are within millimetres of the truth), its path still dead
/// reckoning's.
#[test]
fn an_estimators_own_grid_and_a_smoothers_final_trajectory_are_what_get_scored() {
    let dir = tempfile::tempdir().unwrap();
    let out = |name: &str| dir.path().join(name);
    let ekf = office_steered_by_the_truth(&out("ekf"), ["--estimator", "ekf"]);
    let dead = office_steered_by_the_truth(&out("dead"), ["--estimator", "odometry"]);
    let given = |mode: &str, file: &str| {
        format!(
            "python3 tests/estimators/given_map.py {mode} {}",
            out("ekf").join(file).display()
        )
    };
    let own =
        office_steered_by_the_truth(&out("own"), ["--estimator-cmd", &given("grid", "map.yaml")]);
    let smoothed = office_steered_by_the_truth(
        &out("smoothed"),
        ["--estimator-cmd", &given("final", "truth.tum")],
    );
    let keys = [
        "grid_f1",
        "grid_precision",
        "grid_recall",
        "grid_mean_distance",
        "grid_false_free",
        "grid_coverage",
    ];
    for k in keys {
        assert_eq!(own[k], ekf[k], "{k}: own grid {} vs EKF {}", own[k], ekf[k]);
    }
    assert_eq!(
        std::fs::read(out("own").join("map.pgm")).unwrap(),
        std::fs::read(out("ekf").join("map.pgm")).unwrap(),
        "the own grid's map.pgm is not the EKF's"
    );
    let f1 = |m: &serde_json::Value| m["grid_f1"].as_f64().unwrap();
    assert!(f1(&ekf) >= 0.99, "EKF F1 {}", f1(&ekf));
    assert!(
        f1(&dead) < f1(&ekf) - 0.3,
        "dead reckoning's grid F1 {} is not far below the EKF's {}",
        f1(&dead),
        f1(&ekf)
    );
    assert!(
        f1(&smoothed) >= f1(&ekf) - 0.005 && smoothed["grid_false_free"].as_f64().unwrap() <= 0.001,
        "the smoother's grid: F1 {} (the EKF's {}), false free {}",
        f1(&smoothed),
        f1(&ekf),
        smoothed["grid_false_free"]
    );
    for m in [&own, &smoothed] {
        assert_eq!(
            m["ate"], dead["ate"],
            "the process estimator's path is dead reckoning's"
        );
    }
}
