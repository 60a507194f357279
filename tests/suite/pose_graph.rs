//! The SE(2) pose graph (src/graph/pose_graph.rs): its gradient against finite differences of
//! its cost, a chain with a loop closure solved to the hand-worked least-squares answer, a
//! square loop recovered from a perturbed start, the marginals against the inverse of the
//! dense information matrix, and Huber's kernel against a wrong closure.

use mjslam::geometry::{Pose2, retract};
use mjslam::graph::pose_graph::{Edge, PoseGraph};
use nalgebra::{Matrix3, Vector3};

fn info(sigma: [f64; 3]) -> Matrix3<f64> {
    Matrix3::from_diagonal(&Vector3::new(
        sigma[0].powi(-2),
        sigma[1].powi(-2),
        sigma[2].powi(-2),
    ))
}

/// Whether `a` is within `tol` of `b` in x, y and the wrapped heading.
fn close(a: &Pose2, b: &Pose2, tol: f64) -> bool {
    (a.x - b.x).abs() < tol
        && (a.y - b.y).abs() < tol
        && mjslam::geometry::wrap_angle(a.theta - b.theta).abs() < tol
}

fn edge(from: usize, to: usize, measured: Pose2, sigma: [f64; 3], robust: bool) -> Edge {
    Edge {
        from,
        to,
        measured,
        information: info(sigma),
        robust,
    }
}

/// Three poses on a line from `start`: odometry says 1 m and 1 m, a closure from the first says
/// 1.9 m, all with σ = 0.1 m (and 0.1 m, 0.1 rad across and in heading, measured 0). The least
/// squares on x: minimize (x₁ − 1)² + (x₂ − x₁ − 1)² + (x₂ − 1.9)², whose normal equations
/// 2x₁ − x₂ = 0 and 2x₂ − x₁ = 2.9 give x₁ = 2.9/3, x₂ = 5.8/3, in the start's frame.
#[test]
fn a_chain_with_a_closure_solves_to_the_hand_worked_least_squares() {
    for start in [
        Pose2::new(0.0, 0.0, 0.0),
        Pose2::new(1.0, 2.0, 0.5),
        Pose2::new(-3.0, 1.0, -3.0),
    ] {
        let mut g = PoseGraph::new(start);
        g.add_pose(start.oplus(&Pose2::new(1.2, 0.3, 0.1)));
        g.add_pose(start.oplus(&Pose2::new(1.7, -0.2, -0.2)));
        let s = [0.1, 0.1, 0.1];
        g.edges
            .push(edge(0, 1, Pose2::new(1.0, 0.0, 0.0), s, false));
        g.edges
            .push(edge(1, 2, Pose2::new(1.0, 0.0, 0.0), s, false));
        g.edges
            .push(edge(0, 2, Pose2::new(1.9, 0.0, 0.0), s, false));
        g.optimize(50).unwrap();
        for (k, x) in [(1, 2.9 / 3.0), (2, 5.8 / 3.0)] {
            let want = start.oplus(&Pose2::new(x, 0.0, 0.0));
            let got = g.poses[k];
            assert!(
                close(&got, &want, 1e-9),
                "start {start:?}: pose {k} {got:?}, expected {want:?}"
            );
        }
    }
}

/// A square of four 1 m legs with 90° turns, the fourth pose closing on the first: from a start
/// perturbed by decimetres and a tenth of a radian, the graph returns to the square (cost ~0).
#[test]
fn a_square_loop_is_recovered_from_a_perturbed_start() {
    let corners = [
        Pose2::new(0.0, 0.0, 0.0),
        Pose2::new(1.0, 0.0, std::f64::consts::FRAC_PI_2),
        Pose2::new(1.0, 1.0, std::f64::consts::PI),
        Pose2::new(0.0, 1.0, -std::f64::consts::FRAC_PI_2),
    ];
    let mut g = PoseGraph::new(corners[0]);
    for (k, c) in corners.iter().enumerate().skip(1) {
        g.add_pose(Pose2::new(c.x + 0.2 * k as f64, c.y - 0.15, c.theta + 0.1));
    }
    let leg = Pose2::new(1.0, 0.0, std::f64::consts::FRAC_PI_2);
    for k in 0..4 {
        g.edges
            .push(edge(k, (k + 1) % 4, leg, [0.05, 0.05, 0.02], false));
    }
    let solved = g.optimize(100).unwrap();
    assert!(solved.final_cost < 1e-16, "{solved:?}");
    for (k, c) in corners.iter().enumerate() {
        let p = g.poses[k];
        assert!(close(&p, c, 1e-8), "corner {k}: {p:?}, expected {c:?}");
    }
}

/// A noisy graph (a loop with inconsistent measurements, one robust edge): the gradient the
/// solver assembles is half the central difference of its cost, at poses near θ = 0 and ±π.
#[test]
fn the_graphs_gradient_is_its_costs_finite_difference() {
    let mut g = PoseGraph::new(Pose2::new(0.1, -0.2, 3.1));
    g.add_pose(Pose2::new(1.1, 0.3, -3.05));
    g.add_pose(Pose2::new(1.9, 1.2, 1.5));
    g.add_pose(Pose2::new(0.4, 1.4, 0.02));
    g.edges.push(edge(
        0,
        1,
        Pose2::new(-1.0, -0.4, 0.2),
        [0.1, 0.1, 0.05],
        false,
    ));
    g.edges.push(edge(
        1,
        2,
        Pose2::new(-1.2, 0.8, 1.3),
        [0.1, 0.2, 0.05],
        false,
    ));
    g.edges.push(edge(
        2,
        3,
        Pose2::new(1.1, 1.0, -1.4),
        [0.1, 0.1, 0.05],
        false,
    ));
    // Far off: Huber's branch.
    g.edges.push(edge(
        3,
        0,
        Pose2::new(0.5, 0.5, 2.0),
        [0.05, 0.05, 0.02],
        true,
    ));
    let analytic = g.gradient();
    let h = 1e-6;
    for k in 1..g.poses.len() {
        for axis in 0..3 {
            let mut d = Vector3::zeros();
            d[axis] = h;
            let at = |delta: &Vector3<f64>| {
                let mut moved = g.clone();
                moved.poses[k] = retract(&g.poses[k], delta);
                moved.cost()
            };
            let numeric = (at(&d) - at(&(-d))) / (2.0 * h);
            let want = 2.0 * analytic[k - 1][axis];
            assert!(
                (numeric - want).abs() <= 1e-5 * want.abs().max(1.0),
                "pose {k}, axis {axis}: finite difference {numeric}, analytic {want}"
            );
        }
    }
}

/// A chain of `n` odometry edges of `step` with σ `sigma` from the origin, its poses at their
/// dead reckoning.
fn chain(n: usize, step: Pose2, sigma: [f64; 3]) -> PoseGraph {
    let mut g = PoseGraph::new(Pose2::new(0.0, 0.0, 0.0));
    let mut p = g.poses[0];
    for k in 0..n {
        p = p.oplus(&step);
        g.add_pose(p);
        g.edges.push(edge(k, k + 1, step, sigma, false));
    }
    g
}

/// At the solution of a loop of odometry edges with one closure, each pose's marginal is the
/// block of the inverse of the dense information matrix.
#[test]
fn the_marginals_are_the_inverse_of_the_dense_information() {
    let mut g = chain(20, Pose2::new(0.5, 0.0, 0.3), [0.02, 0.01, 0.005]);
    let closing = g.poses[2].inverse().0.oplus(&g.poses[19]);
    g.edges.push(edge(2, 19, closing, [0.03, 0.03, 0.01], true));
    g.optimize(50).unwrap();
    let dense = g.dense_information().try_inverse().expect("invertible");
    for k in [1, 7, 19, 20] {
        let m = g.marginal(k).unwrap();
        let want = dense
            .fixed_view::<3, 3>(3 * (k - 1), 3 * (k - 1))
            .into_owned();
        let err = (m - want).norm() / want.norm();
        assert!(
            err < 1e-9,
            "pose {k}: marginal {m}, inverse block {want} ({err:e})"
        );
    }
}

/// A wrong closure (2 m short) on a chain of twenty 0.5 m steps, every edge σ = 1 cm along x:
/// the chain's end has σ_c² = 20 · 10⁻⁴ m² from the start. Plain least squares moves the end by
/// 2 · σ_c² / (σ_c² + σ²) = 1.905 m; with Huber's kernel the closure's pull is bounded at
/// 2k/σ and the chain's restoring force 2Δ/σ_c² meets it at Δ = k σ_c² / σ = 0.600 m (k = 3).
#[test]
fn huber_bounds_a_wrong_closures_pull_as_worked_by_hand() {
    let solve = |robust: bool| {
        let mut g = chain(20, Pose2::new(0.5, 0.0, 0.0), [0.01, 0.01, 0.002]);
        g.edges.push(edge(
            0,
            20,
            Pose2::new(8.0, 0.0, 0.0),
            [0.01, 0.01, 0.002],
            robust,
        ));
        g.optimize(200).unwrap();
        10.0 - g.poses[20].x
    };
    let chain = 20.0 * 1e-4;
    let plain_want = 2.0 * chain / (chain + 1e-4);
    let huber_want = 3.0 * chain / 0.01;
    let (plain, robust) = (solve(false), solve(true));
    assert!(
        (plain - plain_want).abs() < 1e-6,
        "plain: the end moved {plain} m, expected {plain_want}"
    );
    assert!(
        (robust - huber_want).abs() < 1e-4,
        "Huber: the end moved {robust} m, expected {huber_want}"
    );
}
