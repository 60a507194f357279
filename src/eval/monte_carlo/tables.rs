//! The reports as tables: a Markdown table per scenario, and estimators side by side with their
//! paired comparisons.

use std::fmt::Write as _;

use super::*;

/// The reports as Markdown: a table per scenario.
pub fn markdown(reports: &[ScenarioReport]) -> String {
    let mut out = String::from("# mjslam eval\n");
    for r in reports {
        let _ = write!(
            out,
            "\n## {}\n\n{} runs{}. Pose ANEES (3 dof) inside its 95% band [{:.2}, {:.2}] at {:.0}% of \
             the steps, mean {:.2}.\n\n| metric | mean | σ | max |\n|---|---|---|---|\n",
            r.scenario,
            r.runs,
            if r.estimator.is_empty() {
                String::new()
            } else {
                format!(" of the estimator {}", r.estimator)
            },
            r.anees_band.0,
            r.anees_band.1,
            100.0 * r.anees_in_band,
            r.anees_mean
        );
        for (name, s) in &r.metrics {
            let _ = writeln!(
                out,
                "| {name} | {:.4} | {:.4} | {:.4} |",
                s.mean, s.std, s.max
            );
        }
        let chi2 = [("landmark ANEES", &r.landmark_anees), ("mean NIS", &r.nis)];
        if chi2.iter().any(|(_, m)| !m.is_empty()) {
            out.push_str(
                "\n| χ² statistic (2 dof) | kind | values | mean | expected | 95% band | inside |\n\
                 |---|---|---|---|---|---|---|\n",
            );
            for (what, m) in chi2 {
                for (kind, c) in m {
                    let _ = writeln!(
                        out,
                        "| {what} | {} | {} | {:.3} | {:.3}{} | [{:.3}, {:.3}] | {} |",
                        kind.name(),
                        c.count,
                        c.mean,
                        c.expected,
                        c.gate.map_or(String::new(), |g| format!(" (D² < {g:.2})")),
                        c.band.0,
                        c.band.1,
                        if c.inside { "yes" } else { "no" }
                    );
                }
            }
        }
        if !r.limits.is_empty() {
            out.push_str("\n| limit | measured | limit | result |\n|---|---|---|---|\n");
            for l in &r.limits {
                let _ = writeln!(
                    out,
                    "| {} | {:.4} | {} | {} |",
                    l.name,
                    l.measured,
                    l.limit,
                    if l.passed { "pass" } else { "**FAIL**" }
                );
            }
        }
    }
    out.push_str(&side_by_side(reports));
    out
}

/// A number with two decimals, or in powers of ten from 10⁵ on (an inconsistent estimator's
/// ANEES runs to 10¹⁵).
pub fn compact(x: f64) -> String {
    if x.abs() >= 1e5 {
        format!("{x:.2e}")
    } else {
        format!("{x:.2}")
    }
}

/// What a paired comparison compares, with the scale and unit its verdict shows it in.
pub const COMPARED: [(&str, &str, f64, &str); 8] = [
    ("ate", "ATE", 1e3, "mm"),
    ("final_error", "final error", 1e3, "mm"),
    ("map_error", "map error", 1e3, "mm"),
    ("mean_nees", "mean pose NEES", 1.0, ""),
    ("wrong_associations", "wrong associations", 1.0, ""),
    ("grid_f1", "grid F1", 1e2, "points"),
    ("grid_false_free", "grid false free", 1e2, "points"),
    ("grid_mean_distance", "grid mean distance", 1e3, "mm"),
];

/// One metric of two estimators on one scenario, compared seed by seed
/// ([`crate::eval::paired::compare`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Comparison {
    /// The scenario's file name.
    pub scenario: String,
    /// The two estimators (`a − b`).
    pub a: String,
    /// The second estimator.
    pub b: String,
    /// The metric (a [`RunMetrics`] field, see [`COMPARED`]).
    pub metric: String,
    /// Seeds both have the metric for.
    pub runs: usize,
    /// Mean of the per-seed differences `a − b`, in the metric's unit.
    pub mean: f64,
    /// Its bootstrap 95% interval.
    pub interval: (f64, f64),
    /// The verdict in words.
    pub verdict: String,
}

/// A metric of a run by its [`COMPARED`] name.
pub(super) fn metric_of(m: &RunMetrics, name: &str) -> f64 {
    match name {
        "ate" => m.ate,
        "final_error" => m.final_error,
        "map_error" => m.map_error,
        "mean_nees" => m.mean_nees.unwrap_or(f64::NAN),
        "wrong_associations" => m.wrong_associations as f64,
        "grid_f1" => m.grid_f1.unwrap_or(f64::NAN),
        "grid_false_free" => m.grid_false_free.unwrap_or(f64::NAN),
        "grid_mean_distance" => m.grid_mean_distance.unwrap_or(f64::NAN),
        _ => f64::NAN,
    }
}

/// Every pair of estimators evaluated on the same scenario, compared metric by metric on the
/// seeds they share ([`COMPARED`]; a metric no run of either has, such as the map error of
/// dead reckoning, is left out). The bootstrap's seed is fixed: the same reports give the same
/// comparisons.
pub fn comparisons(reports: &[ScenarioReport]) -> Vec<Comparison> {
    let mut out = Vec::new();
    for (i, a) in reports.iter().enumerate() {
        for b in reports[i + 1..].iter().filter(|b| b.scenario == a.scenario) {
            let (na, nb) = (a.estimator_name(), b.estimator_name());
            for (k, (metric, words, scale, unit)) in COMPARED.iter().enumerate() {
                // Pair run by run on the seed.
                let (xa, xb): (Vec<f64>, Vec<f64>) = a
                    .per_run
                    .iter()
                    .filter_map(|ra| {
                        let rb = b.per_run.iter().find(|rb| rb.seed == ra.seed)?;
                        Some((metric_of(ra, metric), metric_of(rb, metric)))
                    })
                    .unzip();
                // A metric an estimator does not have (dead reckoning's map error and
                // associations) is not compared.
                let absent = |x: &[f64]| x.iter().all(|v| !v.is_finite() || *v == 0.0);
                let missing = match *metric {
                    "map_error" => absent(&xa) || absent(&xb),
                    "wrong_associations" => !a.associates() || !b.associates(),
                    _ => false,
                };
                if missing {
                    continue;
                }
                let Some(p) = crate::eval::paired::compare(&xa, &xb, 0x5eed + k as u64) else {
                    continue;
                };
                let same = xa.iter().zip(&xb).all(|(x, y)| x == y);
                out.push(Comparison {
                    scenario: a.scenario.clone(),
                    verdict: if same {
                        format!("{words}: the same for {na} and {nb} on every seed")
                    } else {
                        p.verdict(words, &na, &nb, (*scale, unit))
                    },
                    a: na.clone(),
                    b: nb.clone(),
                    metric: (*metric).to_owned(),
                    runs: p.runs,
                    mean: p.mean,
                    interval: p.interval,
                });
            }
        }
    }
    out
}

/// The estimators of one scenario side by side, and their paired comparisons, as Markdown
/// (empty when every scenario has one estimator).
pub fn side_by_side(reports: &[ScenarioReport]) -> String {
    let comparisons = comparisons(reports);
    let mut out = String::new();
    let mut scenarios: Vec<&str> = Vec::new();
    for r in reports {
        if !scenarios.contains(&r.scenario.as_str()) {
            scenarios.push(&r.scenario);
        }
    }
    for scenario in scenarios {
        let mine: Vec<&ScenarioReport> =
            reports.iter().filter(|r| r.scenario == scenario).collect();
        if mine.len() < 2 {
            continue;
        }
        let _ = write!(
            out,
            "\n## {scenario}: the estimators side by side\n\n{} runs each, on the same seeds. \
             Means over the runs; the pose ANEES's 95% band is [{:.2}, {:.2}].\n\n| metric |",
            mine[0].runs, mine[0].anees_band.0, mine[0].anees_band.1
        );
        for r in &mine {
            let _ = write!(out, " {} |", r.estimator_name());
        }
        out.push_str("\n|---|");
        out.push_str(&"---|".repeat(mine.len()));
        out.push('\n');
        let mut row = |label: &str, f: &dyn Fn(&ScenarioReport) -> String| {
            let _ = write!(out, "| {label} |");
            for r in &mine {
                let _ = write!(out, " {} |", f(r));
            }
            out.push('\n');
        };
        let mean = |m: &'static str| {
            move |r: &ScenarioReport| {
                r.metrics
                    .get(m)
                    .map_or("–".to_owned(), |s| format!("{:.4}", s.mean))
            }
        };
        row("ATE (m)", &mean("ate"));
        row("final error (m)", &mean("final_error"));
        // What an estimator does not do (dead reckoning maps and associates nothing) shows as
        // "–", not as a perfect score.
        let if_associates = |m: &'static str| {
            move |r: &ScenarioReport| {
                if r.associates() {
                    mean(m)(r)
                } else {
                    "–".to_owned()
                }
            }
        };
        // The map error of an estimator that maps, with or without decisions.
        row("map error (m)", &|r| {
            if r.associates() || r.per_run.iter().any(|m| m.map_error > 0.0) {
                mean("map_error")(r)
            } else {
                "–".to_owned()
            }
        });
        // An estimator without a covariance has no NEES: "–", not 0%.
        row("pose ANEES, steps in band", &|r| {
            if r.anees.is_empty() {
                "–".to_owned()
            } else {
                format!("{:.0}%", 100.0 * r.anees_in_band)
            }
        });
        row("pose ANEES, mean", &|r| {
            if r.anees.is_empty() {
                "–".to_owned()
            } else {
                compact(r.anees_mean)
            }
        });
        row("wrong associations", &if_associates("wrong_associations"));
        row("precision", &if_associates("precision"));
        row("recall", &if_associates("recall"));
        row("grid F1", &mean("grid_f1"));
        row("grid false free", &mean("grid_false_free"));
        row("grid coverage", &mean("grid_coverage"));
        let mine: Vec<&Comparison> = comparisons
            .iter()
            .filter(|c| c.scenario == scenario)
            .collect();
        if !mine.is_empty() {
            out.push_str(
                "\nPaired comparisons (per-seed differences a − b, their mean and bootstrap 95% \
                 interval):\n\n",
            );
            for c in mine {
                let _ = writeln!(out, "- {}", c.verdict);
            }
        }
    }
    out
}
