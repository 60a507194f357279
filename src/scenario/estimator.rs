//! `[estimator]`: which estimator runs and its own settings, and the `--estimator` spec.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::geometry::FeatureKind;

use super::*;

/// `[estimator]`: the estimator behind the seam ([`crate::seam`]).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, Default, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct EstimatorSettings {
    /// Which estimator (default `"ekf"`).
    #[serde(default)]
    pub kind: EstimatorKind,
    /// `fastslam`: number of particles (default 100).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub particles: Option<usize>,
    /// `fastslam`: resample when the effective sample size falls below this fraction of the
    /// particles (default 0.5; 0: never).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub resample_below: Option<f64>,
    /// `fastslam`: the seed of its random draws (default: the scenario's `seed`; the stream is
    /// its own, independent of the sensors' noise).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seed: Option<u64>,
    /// `process`: the estimator's command line, program first (relative paths from the
    /// scenario's folder are not resolved: they are the working directory's).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub command: Option<Vec<String>>,
    /// `process`: how long the estimator may take to answer a scan, s (default 5).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub timeout: Option<f64>,
    /// `graph`: a keyframe after this distance from the last, m (default 0.3).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub keyframe_distance: Option<f64>,
    /// `graph`: a keyframe after this turn from the last, degrees (default 15).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub keyframe_angle_deg: Option<f64>,
    /// `graph`: the keyframes the local map each scan is matched against is made of (default
    /// 10).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub local_keyframes: Option<usize>,
    /// `graph`: loop closures are sought among old keyframes within this distance of a new one,
    /// m (default 2; 0: none).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub closure_distance: Option<f64>,
}

impl EstimatorSettings {
    /// The settings of `kind` with every default.
    pub fn of(kind: EstimatorKind) -> Self {
        Self {
            kind,
            ..Self::default()
        }
    }

    /// FastSLAM's number of particles (`particles`, default 100).
    pub fn particles(&self) -> usize {
        self.particles.unwrap_or(100)
    }

    /// FastSLAM's resampling threshold (`resample_below`, default 0.5).
    pub fn resample_below(&self) -> f64 {
        self.resample_below.unwrap_or(0.5)
    }

    /// What names the estimator in summaries and reports: its kind, with FastSLAM's
    /// particles (`fastslam M=100`).
    pub fn label(&self) -> String {
        match self.kind {
            EstimatorKind::Fastslam => format!("fastslam M={}", self.particles()),
            EstimatorKind::Process => {
                // The script an interpreter runs, else the program: `python3 x/ekf.py` → ekf.py.
                let argv = self.command.clone().unwrap_or_default();
                let script = argv.iter().skip(1).find(|a| {
                    [".py", ".js", ".rb", ".jl", ".R", ".sh", ".lua", ".m"]
                        .iter()
                        .any(|e| a.ends_with(e))
                });
                let name = script.or(argv.first()).map_or("process", String::as_str);
                std::path::Path::new(name)
                    .file_name()
                    .map_or_else(|| name.to_owned(), |n| n.to_string_lossy().into_owned())
            }
            other => other.name().to_owned(),
        }
    }

    /// A process estimator's command as a user can read it and check it: each argument in
    /// backquotes as a shell would take it (`shlex`'s quoting, so `sh -c 'touch x'` reads
    /// back as typed), control characters escaped, at most 400 characters; `(none)` without
    /// one.
    pub fn shown_command(&self) -> String {
        let argv = self.command.clone().unwrap_or_default();
        if argv.is_empty() {
            return "(none)".to_owned();
        }
        let quoted: Vec<String> = argv
            .iter()
            .map(|a| shlex::try_quote(a).map_or_else(|_| format!("{a:?}"), |q| q.into_owned()))
            .collect();
        format!("`{}`", one_line(&quoted.join(" "), 400))
    }

    /// The graph SLAM's settings (`graph::slam::GraphSettings`): the keys set here over its
    /// defaults.
    pub fn graph(&self) -> crate::graph::slam::GraphSettings {
        let mut g = crate::graph::slam::GraphSettings::default();
        if let Some(d) = self.keyframe_distance {
            g.keyframe_distance = d;
        }
        if let Some(a) = self.keyframe_angle_deg {
            g.keyframe_angle = a.to_radians();
        }
        if let Some(n) = self.local_keyframes {
            g.local_keyframes = n;
        }
        if let Some(d) = self.closure_distance {
            g.closure_distance = d;
        }
        g
    }

    /// A process estimator's answer timeout (`timeout`, default 5 s).
    pub fn timeout(&self) -> std::time::Duration {
        std::time::Duration::from_secs_f64(self.timeout.unwrap_or(5.0))
    }

    pub(super) fn validate(
        &self,
        c: &Check,
        slam: Option<&SlamSettings>,
    ) -> Result<(), ScenarioError> {
        // Each kind's own keys, refused with another kind.
        for (key, set, owner) in [
            (
                "estimator.command",
                self.command.is_some(),
                EstimatorKind::Process,
            ),
            (
                "estimator.timeout",
                self.timeout.is_some(),
                EstimatorKind::Process,
            ),
            (
                "estimator.particles",
                self.particles.is_some(),
                EstimatorKind::Fastslam,
            ),
            (
                "estimator.resample_below",
                self.resample_below.is_some(),
                EstimatorKind::Fastslam,
            ),
            (
                "estimator.seed",
                self.seed.is_some(),
                EstimatorKind::Fastslam,
            ),
            (
                "estimator.keyframe_distance",
                self.keyframe_distance.is_some(),
                EstimatorKind::Graph,
            ),
            (
                "estimator.keyframe_angle_deg",
                self.keyframe_angle_deg.is_some(),
                EstimatorKind::Graph,
            ),
            (
                "estimator.local_keyframes",
                self.local_keyframes.is_some(),
                EstimatorKind::Graph,
            ),
            (
                "estimator.closure_distance",
                self.closure_distance.is_some(),
                EstimatorKind::Graph,
            ),
        ] {
            if set && self.kind != owner {
                return Err(c.invalid(
                    key,
                    &format!("unset unless estimator.kind = {:?}", owner.name()),
                    format!("set with kind = {:?}", self.kind.name()),
                ));
            }
        }
        if self.kind == EstimatorKind::Process
            && self
                .command
                .as_ref()
                .is_none_or(|c| c.is_empty() || c[0].is_empty())
        {
            return Err(c.invalid(
                "estimator.command",
                "the estimator's command line, e.g. [\"python3\", \"my_estimator.py\"]",
                format!("{:?}", self.command),
            ));
        }
        if let Some(t) = self.timeout {
            c.positive("estimator.timeout", t, 3600.0, " s")?;
        }
        if let Some(m) = self.particles
            && !(1..=100_000).contains(&m)
        {
            return Err(c.invalid(
                "estimator.particles",
                "a number of particles in [1, 100000]",
                m.to_string(),
            ));
        }
        if let Some(r) = self.resample_below {
            c.non_negative("estimator.resample_below", r, 1.0, " (a fraction)")?;
        }
        if let Some(d) = self.keyframe_distance {
            c.positive("estimator.keyframe_distance", d, 10.0, " m")?;
        }
        if let Some(a) = self.keyframe_angle_deg {
            c.positive("estimator.keyframe_angle_deg", a, 180.0, " degrees")?;
        }
        if let Some(n) = self.local_keyframes
            && !(1..=100).contains(&n)
        {
            return Err(c.invalid(
                "estimator.local_keyframes",
                "a number of keyframes in [1, 100]",
                n.to_string(),
            ));
        }
        if let Some(d) = self.closure_distance {
            c.non_negative("estimator.closure_distance", d, 100.0, " m")?;
        }
        if self.kind == EstimatorKind::Fastslam
            && let Some(slam) = slam
            && slam.features != [FeatureKind::Point]
        {
            return Err(c.invalid(
                "slam.features",
                "[\"points\"] with estimator.kind = \"fastslam\" (it maps point marks only)",
                format!(
                    "{:?}",
                    slam.features
                        .iter()
                        .map(|f| format!("{}s", f.name()))
                        .collect::<Vec<_>>()
                ),
            ));
        }
        Ok(())
    }
}

/// The built-in estimators.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq, Default, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum EstimatorKind {
    /// The EKF SLAM with the `[slam]` settings.
    #[default]
    Ekf,
    /// Dead reckoning: the odometry's increments compounded, with their covariance propagated;
    /// no map. The baseline every estimator should beat.
    Odometry,
    /// FastSLAM 2.0 over point marks (`crate::slam::fastslam`), with `[slam]`'s gates for
    /// unknown correspondence.
    Fastslam,
    /// An estimator in a child process (`command`), speaking the process protocol
    /// (`crate::protocol`).
    Process,
    /// Graph SLAM over the raw scans: a correlative scan matcher, keyframes in a pose graph,
    /// loop closures (`crate::graph`; `keyframe_distance`, `keyframe_angle_deg`,
    /// `local_keyframes`, `closure_distance`). In progress (issue 50).
    Graph,
}

impl EstimatorKind {
    /// The name the scenario and the summaries use.
    pub fn name(self) -> &'static str {
        match self {
            EstimatorKind::Ekf => "ekf",
            EstimatorKind::Odometry => "odometry",
            EstimatorKind::Fastslam => "fastslam",
            EstimatorKind::Process => "process",
            EstimatorKind::Graph => "graph",
        }
    }
}

/// An estimator as the command line names it (`--estimator`): `ekf`, `ekf:standard`,
/// `ekf:fej`, `ekf:oc` (the EKF with that `[slam] linearization`), `ekf:encoders`,
/// `ekf:gyro` (with that `[slam] motion`: the wheels alone, or the wheels and the gyro), both
/// (`ekf:fej:gyro`), `odometry`, `fastslam` or `fastslam:M` (M particles), `graph`.
#[derive(Debug, Clone, PartialEq)]
pub struct EstimatorSpec {
    /// The spec as written: what names the estimator in an evaluation's report.
    pub name: String,
    /// The `[estimator]` table it stands for.
    pub settings: EstimatorSettings,
    /// The `[slam] linearization` it replaces, for `ekf:…`.
    pub linearization: Option<Linearization>,
    /// The `[slam] motion` it replaces, for `ekf:encoders` and `ekf:gyro`.
    pub motion: Option<MotionMode>,
}

impl std::str::FromStr for EstimatorSpec {
    type Err = String;

    fn from_str(text: &str) -> Result<Self, String> {
        let (kind, option) = match text.split_once(':') {
            Some((k, o)) => (k, Some(o)),
            None => (text, None),
        };
        let expected = "expected ekf, ekf:standard|fej|oc, ekf:encoders|gyro (or both, \
                        ekf:fej:gyro), odometry, fastslam or fastslam:M (M particles, 1 to \
                        100000), graph";
        let bad = || format!("`{text}`: {expected}");
        let mut spec = EstimatorSpec {
            name: text.to_owned(),
            settings: EstimatorSettings::default(),
            linearization: None,
            motion: None,
        };
        match (kind, option) {
            ("ekf", None) => {}
            ("ekf", Some(options)) => {
                for o in options.split(':') {
                    match o {
                        o if spec.linearization.is_none()
                            && <Linearization as clap::ValueEnum>::from_str(o, false).is_ok() =>
                        {
                            spec.linearization =
                                <Linearization as clap::ValueEnum>::from_str(o, false).ok();
                        }
                        "encoders" | "gyro" if spec.motion.is_none() => {
                            spec.motion = Some(if o == "gyro" {
                                MotionMode::EncodersGyro
                            } else {
                                MotionMode::Encoders
                            })
                        }
                        _ => return Err(bad()),
                    }
                }
            }
            ("odometry", None) => spec.settings.kind = EstimatorKind::Odometry,
            ("graph", None) => spec.settings.kind = EstimatorKind::Graph,
            ("fastslam", m) => {
                spec.settings.kind = EstimatorKind::Fastslam;
                if let Some(m) = m {
                    match m.parse::<usize>() {
                        Ok(m) if (1..=100_000).contains(&m) => spec.settings.particles = Some(m),
                        _ => return Err(bad()),
                    }
                }
            }
            _ => return Err(bad()),
        }
        Ok(spec)
    }
}

impl EstimatorSpec {
    /// A process estimator from its command line as a shell would split it
    /// (`--estimator-cmd "python3 my_estimator.py --fast"`), named by its program's file.
    pub fn process(command: &str) -> Result<Self, String> {
        let argv = shlex::split(command)
            .filter(|a| !a.is_empty())
            .ok_or_else(|| {
                format!("`{command}`: expected a command line, e.g. \"python3 my_estimator.py\"")
            })?;
        let settings = EstimatorSettings {
            command: Some(argv),
            ..EstimatorSettings::of(EstimatorKind::Process)
        };
        Ok(Self {
            name: settings.label(),
            settings,
            linearization: None,
            motion: None,
        })
    }

    /// The scenario with this estimator: its `[estimator]` table replaced (FastSLAM's seed and
    /// resampling threshold kept when the scenario set them), and for `ekf:…` its
    /// `[slam] linearization` and `motion`.
    pub fn apply(&self, s: &mut Scenario) {
        let mut settings = self.settings.clone();
        if let Some(old) = &s.estimator
            && old.kind == settings.kind
        {
            settings.seed = old.seed;
            settings.resample_below = old.resample_below;
            settings.particles = settings.particles.or(old.particles);
        }
        s.estimator = Some(settings);
        if let (Some(l), Some(slam)) = (self.linearization, s.slam.as_mut()) {
            slam.linearization = l;
        }
        if let (Some(m), Some(slam)) = (self.motion, s.slam.as_mut()) {
            slam.motion = m;
        }
    }
}
