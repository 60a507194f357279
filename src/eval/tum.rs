//! Trajectories in the TUM format (Sturm et al., "A Benchmark for the Evaluation of RGB-D SLAM
//! Systems", IROS 2012), one pose a line: `t x y z qx qy qz qw`, t in seconds, the orientation a
//! unit quaternion. evo, and most SLAM tools, read and write it; mjslam writes its paths so and
//! scores any estimator's trajectory given so against a run's ground truth.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::{Context, Result, bail};

use crate::geometry::{Pose2, wrap_angle};

/// The trajectory as TUM text: planar poses at z = 0, rotations about z.
pub fn to_tum(stamps_ns: &[u64], poses: &[Pose2]) -> String {
    let mut out = String::from("# timestamp tx ty tz qx qy qz qw\n");
    for (t, p) in stamps_ns.iter().zip(poses) {
        let (s, c) = (0.5 * p.theta).sin_cos();
        let _ = writeln!(
            out,
            "{}.{:09} {} {} 0 0 0 {} {}",
            t / 1_000_000_000,
            t % 1_000_000_000,
            p.x,
            p.y,
            s,
            c
        );
    }
    out
}

/// Reads a TUM trajectory: (time in s, planar pose) per line, in file order. Comment (`#`) and
/// blank lines are skipped; a line that is not eight finite numbers with a unit quaternion, or a
/// time that goes back, is an error naming the line.
pub fn read_tum(path: &Path) -> Result<Vec<(f64, Pose2)>> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    parse_tum(&text, path)
}

/// [`read_tum`] of text; `path` names it in errors.
pub fn parse_tum(text: &str, path: &Path) -> Result<Vec<(f64, Pose2)>> {
    let mut out: Vec<(f64, Pose2)> = Vec::new();
    for (k, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let at = || format!("{}:{}", path.display(), k + 1);
        let v: Vec<f64> = line
            .split_whitespace()
            .map(|w| w.parse::<f64>())
            .collect::<Result<_, _>>()
            .ok()
            .filter(|v: &Vec<f64>| v.len() == 8 && v.iter().all(|x| x.is_finite()))
            .ok_or_else(|| {
                anyhow::anyhow!(
                    "{}: expected `t x y z qx qy qz qw` (eight numbers), found `{}`",
                    at(),
                    crate::scenario::clip(line)
                )
            })?;
        // A place and a time a trajectory can have (the bounds of every pose read from a
        // file, `msg::limits`): beyond them the errors overflow to infinity.
        let max = crate::msg::limits::MAX_COORDINATE;
        if v[1..4].iter().any(|c| c.abs() > max) || v[0].abs() > 1e12 {
            bail!(
                "{}: expected a time within ±1e12 s and x, y, z within ±{max:?} m, found `{}`",
                at(),
                crate::scenario::clip(line)
            );
        }
        let (qx, qy, qz, qw) = (v[4], v[5], v[6], v[7]);
        let norm = (qx * qx + qy * qy + qz * qz + qw * qw).sqrt();
        if (norm - 1.0).abs() > 1e-3 {
            bail!(
                "{}: expected a unit quaternion, found one of norm {norm:?}",
                at()
            );
        }
        if let Some((last, _)) = out.last()
            && v[0] < *last
        {
            bail!(
                "{}: the time {:?} s goes back (the previous line has {last:?} s)",
                at(),
                v[0]
            );
        }
        // Yaw of the rotation (the planar part; a tilted estimate keeps its heading).
        let yaw = (2.0 * (qw * qz + qx * qy)).atan2(1.0 - 2.0 * (qy * qy + qz * qz));
        out.push((v[0], Pose2::new(v[1], v[2], wrap_angle(yaw))));
    }
    if out.is_empty() {
        bail!("{}: no poses", path.display());
    }
    Ok(out)
}

/// Pairs each estimated pose with the true pose nearest in time, within `max_dt` seconds (evo's
/// association, `--t_max_diff`, 0.01 s by default). `truth` is in time order.
pub fn associate(
    truth: &[(u64, Pose2)],
    estimate: &[(f64, Pose2)],
    max_dt: f64,
) -> Vec<(Pose2, Pose2)> {
    let mut out = Vec::new();
    let mut j = 0;
    for &(t, e) in estimate {
        let t_ns = (t * 1e9).round() as i128;
        while j + 1 < truth.len()
            && (truth[j + 1].0 as i128 - t_ns).abs() <= (truth[j].0 as i128 - t_ns).abs()
        {
            j += 1;
        }
        if let Some(&(tt, p)) = truth.get(j)
            && ((tt as i128 - t_ns).abs() as f64) * 1e-9 <= max_dt
        {
            out.push((e, p));
        }
    }
    out
}

/// Scores an `estimate` (TUM poses, s) against the `truth` (ns; `truth_name` names it): the ATE over the poses paired
/// within `max_dt` s (no alignment: the map frame is the start frame) and the RPE over each
/// path length of `deltas`, as `mjslam score` prints them. An error when no pose pairs.
pub fn score(
    estimate: &[(f64, Pose2)],
    truth: &[(u64, Pose2)],
    truth_name: &str,
    max_dt: f64,
    deltas: &[f64],
) -> std::result::Result<String, String> {
    let pairs = associate(truth, estimate, max_dt);
    if pairs.is_empty() {
        return Err(format!(
            "none of its {} poses is within {max_dt} s of a true pose of {truth_name} ({} of them, t = {:.3}–{:.3} s)",
            estimate.len(),
            truth.len(),
            truth.first().map_or(0.0, |t| t.0 as f64 * 1e-9),
            truth.last().map_or(0.0, |t| t.0 as f64 * 1e-9)
        ));
    }
    let (est, tru): (Vec<_>, Vec<_>) = pairs.into_iter().unzip();
    let mut lines = vec![format!(
        "ATE RMSE             {:.6} m over {} poses ({} of {} estimated poses paired within {max_dt} s; no alignment: the map frame is the start frame)",
        super::ate_rmse(&est, &tru),
        est.len(),
        est.len(),
        estimate.len(),
    )];
    for &delta in deltas {
        lines.push(match super::rpe(&est, &tru, delta) {
            Some(e) => format!(
                "RPE over {delta} m       translation {:.6} m, rotation {:.6} rad over {} pairs (evo_rpe --delta {delta} --delta_unit m --pairs_from_reference)",
                e.translation, e.rotation, e.pairs
            ),
            None => format!("RPE over {delta} m       none: the true path is shorter than {delta} m"),
        });
    }
    Ok(lines.join("\n"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tum_text_reads_back_exactly() {
        let stamps = [0, 10_000_000, 1_234_567_891];
        let poses = [
            Pose2::new(0.0, 0.0, 0.0),
            Pose2::new(1.25, -0.5, 3.0),
            Pose2::new(-7.0, 2.0, -2.5),
        ];
        let text = to_tum(&stamps, &poses);
        let back = parse_tum(&text, Path::new("t.tum")).unwrap();
        assert_eq!(back.len(), 3);
        for ((t, p), (&ns, q)) in back.iter().zip(stamps.iter().zip(&poses)) {
            assert_eq!((*t * 1e9).round() as u64, ns);
            assert_eq!((p.x, p.y), (q.x, q.y));
            assert!(
                (p.theta - q.theta).abs() < 1e-12,
                "{} vs {}",
                p.theta,
                q.theta
            );
        }
    }

    #[test]
    fn bad_lines_are_named() {
        let p = Path::new("est.tum");
        let e = parse_tum("0 1 2 0 0 0 0 1\n0.1 1 2 0 0 0 0\n", p).unwrap_err();
        assert!(format!("{e}").starts_with("est.tum:2: expected"), "{e}");
        let e = parse_tum("0 1 2 0 0 0 0 2\n", p).unwrap_err();
        assert!(format!("{e}").contains("unit quaternion"), "{e}");
        let e = parse_tum("1 1 2 0 0 0 0 1\n0.5 1 2 0 0 0 0 1\n", p).unwrap_err();
        assert!(format!("{e}").contains("goes back"), "{e}");
    }

    #[test]
    fn association_takes_the_nearest_true_pose_within_the_limit() {
        let truth: Vec<(u64, Pose2)> = (0..5)
            .map(|k| (k * 10_000_000, Pose2::new(k as f64, 0.0, 0.0)))
            .collect();
        let est = [
            (0.004, Pose2::default()),
            (0.026, Pose2::default()),
            (0.3, Pose2::default()),
        ];
        let pairs = associate(&truth, &est, 0.01);
        assert_eq!(pairs.len(), 2, "the last one is 260 ms from any true pose");
        assert_eq!(pairs[0].1.x, 0.0);
        assert_eq!(pairs[1].1.x, 3.0);
    }
}
