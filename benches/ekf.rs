//! EKF update cost per observation against the number of point features n, next to the time
//! to stream the covariance once (read and write every entry) at the same n.
//!
//! `cargo bench --bench ekf`. The update is O(n²) (one pass over P, plus O(n) for S and K), so
//! its ratio to one streaming pass of P should stay roughly constant as n grows. A scan of k
//! observations costs one pass batched (`scan_update_batched`, the default) and k passes
//! sequential (`scan_update_sequential`). The `layout_*` benches run the sequential update,
//! its mirror pass and the batched update with P's buffer laid out as the filter lays it out
//! (capacities padded off multiples of 64) and as it did before (powers of two), side by side:
//! `cargo bench --bench ekf -- layout` (results: `docs/src/ekf-layout.md`).

use mjslam::geometry::{Pose2, wrap_angle};
use mjslam::slam::{Ekf, FeatureKind, Initialization, Innovation, NewFeature, point};
use nalgebra::{Matrix2, Matrix3, Vector2};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const SIZES: [usize; 4] = [25, 100, 400, 1000];

fn main() {
    divan::main();
}

/// A filter with `n` point marks scattered round the robot.
fn filter(n: usize) -> Ekf {
    let mut rng = ChaCha8Rng::seed_from_u64(n as u64);
    let mut ekf = Ekf::new(Pose2::default(), Matrix3::identity() * 1e-4);
    let r = Matrix2::new(1e-4, 0.0, 0.0, 1e-5);
    for _ in 0..n {
        let z = Vector2::new(rng.random_range(0.5..8.0), rng.random_range(-3.1..3.1));
        let (m, gx, gz) = point::invert(&ekf.pose(), &Pose2::default(), &z);
        ekf.augment(
            NewFeature {
                kind: FeatureKind::Point,
                label: None,
                value: m,
                gx,
                gz,
                r,
                radius: None,
            },
            Initialization::Jacobian,
        );
        ekf.predict_with(&Pose2::new(0.01, 0.0, 0.001), &(Matrix3::identity() * 1e-6));
    }
    ekf
}

#[divan::bench(args = SIZES, sample_count = 20)]
fn update_one_observation(bencher: divan::Bencher, n: usize) {
    let base = filter(n);
    let r = Matrix2::new(1e-4, 0.0, 0.0, 1e-5);
    bencher
        .with_inputs(|| base.clone())
        .bench_local_refs(|ekf| {
            let i = n / 2;
            let (h, hx, hm) = point::observe(&ekf.pose(), &Pose2::default(), &ekf.feature(i));
            let z = h + Vector2::new(0.01, 0.002);
            let inn = Innovation {
                nu: Vector2::new(z.x - h.x, wrap_angle(z.y - h.y)),
                hx,
                hm,
                hd: nalgebra::Vector2::zeros(),
                r,
                shared: None,
            };
            ekf.update(i, &inn)
        });
}

#[divan::bench(args = SIZES, sample_count = 20)]
fn stream_covariance_once(bencher: divan::Bencher, n: usize) {
    let base = filter(n);
    bencher
        .with_inputs(|| base.covariance().clone_owned())
        .bench_local_refs(|p| {
            for v in p.iter_mut() {
                *v *= 1.000_000_1;
            }
        });
}

/// `k` innovations of distinct marks of `ekf` (the first k after n/2).
fn innovations(ekf: &Ekf, k: usize) -> Vec<(usize, Innovation)> {
    let n = ekf.features().len();
    let r = Matrix2::new(1e-4, 0.0, 0.0, 1e-5);
    (0..k)
        .map(|a| {
            let i = (n / 2 + a) % n;
            let (_, hx, hm) = point::observe(&ekf.pose(), &Pose2::default(), &ekf.feature(i));
            let nu = Vector2::new(0.01, 0.002) * (1.0 + a as f64 * 0.1);
            (
                i,
                Innovation {
                    nu,
                    hx,
                    hm,
                    hd: nalgebra::Vector2::zeros(),
                    r,
                    shared: None,
                },
            )
        })
        .collect()
}

const SCAN_SIZES: [(usize, usize); 12] = [
    (25, 1),
    (25, 5),
    (25, 10),
    (100, 1),
    (100, 5),
    (100, 10),
    (400, 1),
    (400, 5),
    (400, 10),
    (1000, 1),
    (1000, 5),
    (1000, 10),
];

/// A scan of k observations as the default batched update: one pass over P.
#[divan::bench(args = SCAN_SIZES, sample_count = 20)]
fn scan_update_batched(bencher: divan::Bencher, (n, k): (usize, usize)) {
    let base = filter(n);
    let obs = innovations(&base, k);
    bencher
        .with_inputs(|| base.clone())
        .bench_local_refs(|ekf| ekf.update_batch(&obs));
}

/// The same scan as k sequential updates (`[slam] update = "sequential"`): k passes.
#[divan::bench(args = SCAN_SIZES, sample_count = 20)]
fn scan_update_sequential(bencher: divan::Bencher, (n, k): (usize, usize)) {
    let base = filter(n);
    let obs = innovations(&base, k);
    bencher
        .with_inputs(|| base.clone())
        .bench_local_refs(|ekf| {
            for (i, inn) in &obs {
                let _ = ekf.update(*i, inn);
            }
        });
}

/// P's buffer as the filter lays it out (`grown_capacity`: doubled, padded off multiples of 64
/// components), or as it did before: the next power of two from 16.
#[derive(Debug, Clone, Copy)]
enum Layout {
    Padded,
    PowerOfTwo,
}

/// A filter of `n` marks with its P in `layout`.
fn laid_out(n: usize, layout: Layout) -> Ekf {
    let mut ekf = filter(n);
    let dim = ekf.state().len();
    ekf.set_capacity(match layout {
        Layout::Padded => {
            let mut c = 3;
            while c < dim {
                c = mjslam::slam::ekf::grown_capacity(c, dim.min(c + 1));
            }
            c
        }
        Layout::PowerOfTwo => dim.next_power_of_two().max(16),
    });
    ekf
}

/// Maps of 48, 198, 382, 498 and 1000 marks: states of 99, 399, 767 (Victoria Park's map
/// reaches it), 999 and 2003 components, each in both layouts.
const LAYOUTS: [(usize, Layout); 10] = [
    (48, Layout::PowerOfTwo),
    (48, Layout::Padded),
    (198, Layout::PowerOfTwo),
    (198, Layout::Padded),
    (382, Layout::PowerOfTwo),
    (382, Layout::Padded),
    (498, Layout::PowerOfTwo),
    (498, Layout::Padded),
    (1000, Layout::PowerOfTwo),
    (1000, Layout::Padded),
];

/// Ten sequential updates (the iterated EKF's, localization's, `update = "sequential"`): ten
/// passes over P, each with its mirror pass.
#[divan::bench(args = LAYOUTS, sample_count = 20)]
fn layout_sequential_update(bencher: divan::Bencher, (n, layout): (usize, Layout)) {
    let base = laid_out(n, layout);
    let obs = innovations(&base, 10);
    bencher
        .with_inputs(|| base.clone())
        .bench_local_refs(|ekf| {
            for (i, inn) in &obs {
                let _ = ekf.update(*i, inn);
            }
        });
}

/// The mirror pass alone: P's lower triangle from its upper one (a row-wise walk of the
/// buffer's columns).
#[divan::bench(args = LAYOUTS, sample_count = 20)]
fn layout_mirror_pass(bencher: divan::Bencher, (n, layout): (usize, Layout)) {
    let base = laid_out(n, layout);
    bencher
        .with_inputs(|| base.clone())
        .bench_local_refs(|ekf| ekf.mirror_upper_triangle());
}

/// A scan of ten observations in one batched update (the default).
#[divan::bench(args = LAYOUTS, sample_count = 20)]
fn layout_batched_update(bencher: divan::Bencher, (n, layout): (usize, Layout)) {
    let base = laid_out(n, layout);
    let obs = innovations(&base, 10);
    bencher
        .with_inputs(|| base.clone())
        .bench_local_refs(|ekf| ekf.update_batch(&obs));
}
