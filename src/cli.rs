//! The command line's arguments (clap), apart from what the commands do (`main.rs`), so that
//! tests/suite/docs.rs can parse every `mjslam …` line of the documentation with the same parser.

use std::path::PathBuf;

use anyhow::Result;
use clap::{Parser, Subcommand};
use mjslam::run::Tee;
use mjslam::scenario::EstimatorSpec;

#[derive(Parser)]
#[command(name = "mjslam", version, about = "A MuJoCo testbed for EKF SLAM")]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand)]
pub enum Command {
    /// Run a mission and print its summary.
    Run(RunArgs),
    /// Re-run SLAM from a run's MCAP log alone (no physics) and print the same summary; with
    /// other SLAM settings, the alternative run.
    Replay(ReplayArgs),
    /// The lab's χ² study: run a scenario's line SLAM over a grid of association thresholds and
    /// min_observations, print a table and write one map per cell.
    Sweep(SweepArgs),
    /// Monte Carlo evaluation: run each scenario N times (run i with the scenario's seed plus
    /// i), score every run against the truth and the runs together (pose ANEES per step against
    /// its 95% χ² band); writes report.json, report.md and one ANEES plot per scenario.
    Eval(EvalArgs),
    /// Score a trajectory (TUM: `t x y z qx qy qz qw`), written by any estimator, against the
    /// ground truth of a run's MCAP log: ATE RMSE, each pose paired with the true pose nearest in
    /// time.
    Score(ScoreArgs),
    /// Write a scenario's world with the robot in it as one standalone MJCF whose lidar is a
    /// ring of MuJoCo `rangefinder` sensors, one per beam, so the model opens in MuJoCo's own
    /// viewer (`python -m mujoco.viewer --mjcf OUT.xml`) or any MuJoCo tool with its sensors.
    ExportMjcf(ExportMjcfArgs),
}

#[derive(clap::Args)]
pub struct ExportMjcfArgs {
    /// The scenario file (TOML): its world, robot (URDF), perturbation, physics step, start
    /// pose and lidar beams.
    pub scenario: PathBuf,
    /// The MJCF file to write.
    pub out: PathBuf,
}

#[derive(clap::Args)]
pub struct SweepArgs {
    /// The scenario file (TOML); its [slam] must use lines.
    pub scenario: PathBuf,
    /// Line association thresholds on the squared Mahalanobis distance D² = νᵀS⁻¹ν (the lab's
    /// "χ² = 0.7" is D² < 0.7), comma-separated.
    #[arg(long, value_delimiter = ',', conflicts_with = "gate_probability")]
    pub chi2: Vec<f64>,
    /// Line association gates as probabilities instead (0.99 → D² < 9.21), comma-separated.
    #[arg(long, value_delimiter = ',')]
    pub gate_probability: Vec<f64>,
    /// min_observations values, comma-separated (0 or 1: every line used at once).
    #[arg(long, value_delimiter = ',', default_value = "0,5")]
    pub min_obs: Vec<u32>,
    /// Folder for the maps (one PNG per cell) and the table (sweep.csv).
    #[arg(long, default_value = "out/sweep")]
    pub out: PathBuf,
    /// Override the scenario's seed.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Override the scenario's duration, s.
    #[arg(long)]
    pub duration: Option<f64>,
}

#[derive(clap::Args)]
pub struct RunArgs {
    /// The scenario file (TOML).
    pub scenario: PathBuf,
    /// Folder for the run's outputs: the resolved scenario, the summary and, with SLAM, the
    /// per-step uncertainties (sigma.csv) and the figure (slam.png).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Override the scenario's seed.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Override the scenario's duration, s.
    #[arg(long)]
    pub duration: Option<f64>,
    /// Override the scenario's slam.mode: `slam`, or `localization` on the true wall lines.
    #[arg(long, value_enum)]
    pub mode: Option<mjslam::scenario::SlamMode>,
    /// Override the scenario's estimator (`[estimator]`): `ekf` (the EKF of [slam]),
    /// `ekf:standard|fej|oc` (with that linearization), `ekf:encoders|gyro` (predicting from
    /// the wheels alone, or the wheels and the IMU's gyro; combined as `ekf:fej:gyro`),
    /// `odometry` (dead reckoning, the baseline), `fastslam` or `fastslam:M` (FastSLAM 2.0
    /// with M particles, default 100), `graph` (scan matching and a pose graph over the raw
    /// scans; in progress).
    #[arg(long, value_name = "ESTIMATOR", conflicts_with = "estimator_cmd")]
    pub estimator: Option<EstimatorSpec>,
    /// Run this estimator in a child process instead (the process protocol, src/protocol.rs),
    /// e.g. "python3 examples/estimators/odometry.py".
    #[arg(long, value_name = "COMMAND", value_parser = EstimatorSpec::process)]
    pub estimator_cmd: Option<EstimatorSpec>,
    /// How long a process estimator may take to answer a scan, s (default 5; `[estimator]
    /// timeout`).
    #[arg(long, value_name = "SECONDS")]
    pub estimator_timeout: Option<f64>,
    /// Write the true, odometry and SLAM paths to truth.tum, odometry.tum and slam.tum in this
    /// folder (TUM format, one pose per encoder reading; needs a [slam] table).
    #[arg(long)]
    pub tum: Option<PathBuf>,
    #[command(flatten)]
    pub logs: LogArgs,
}

#[derive(clap::Args)]
#[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
pub struct EvalArgs {
    #[command(subcommand)]
    pub command: Option<EvalCommand>,
    /// The scenario files (TOML), each with a [slam] table.
    #[arg(required = true)]
    pub scenarios: Vec<PathBuf>,
    /// Make only shard i of N (from 0): the runs whose index is i modulo N, written as
    /// partial-i-of-N.json in --out for `mjslam eval merge`.
    #[arg(long)]
    pub shard: Option<String>,
    /// Runs per scenario.
    #[arg(long, default_value_t = 20)]
    pub runs: usize,
    /// Runs at a time (default: one per core). The report does not depend on it.
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Folder for report.json, report.md and the plots.
    #[arg(long, default_value = "out/eval")]
    pub out: PathBuf,
    /// Override each scenario's duration, s.
    #[arg(long)]
    pub duration: Option<f64>,
    /// The estimators to evaluate, comma-separated (default: each scenario's own): `ekf`,
    /// `ekf:standard|fej|oc`, `ekf:encoders|gyro` (`ekf:fej:gyro`), `odometry`, `fastslam`,
    /// `fastslam:M`, `graph`. Several run on the same seeds and the report puts them side by side, with
    /// paired comparisons.
    #[arg(long, value_name = "ESTIMATORS", value_delimiter = ',')]
    pub estimator: Vec<EstimatorSpec>,
    /// Also evaluate this estimator in a child process (the process protocol), after those of
    /// --estimator, e.g. "python3 examples/estimators/odometry.py" (repeat for several).
    #[arg(long, value_name = "COMMAND", value_parser = EstimatorSpec::process)]
    pub estimator_cmd: Vec<EstimatorSpec>,
    /// Also write the scenarios' [expect] limits as JUnit XML (a test case per scenario × limit).
    #[arg(long)]
    pub junit: Option<PathBuf>,
}

#[derive(Subcommand)]
pub enum EvalCommand {
    /// Merge the partial results of `eval --shard` into the report one process would write.
    Merge(MergeArgs),
}

#[derive(clap::Args)]
pub struct MergeArgs {
    /// The partial-i-of-N.json files of every shard.
    #[arg(required = true)]
    pub parts: Vec<PathBuf>,
    /// Folder for report.json, report.md and the plots.
    #[arg(long, default_value = "out/eval")]
    pub out: PathBuf,
    /// Also write the limits as JUnit XML.
    #[arg(long)]
    pub junit: Option<PathBuf>,
}

#[derive(clap::Args)]
pub struct ScoreArgs {
    /// The MCAP log of a run (`mjslam run … --mcap`): its `/truth/pose` is the reference.
    pub log: PathBuf,
    /// The trajectory to score, in TUM format.
    #[arg(long)]
    pub trajectory: PathBuf,
    /// Largest time difference between an estimated and a true pose that pairs them, s.
    #[arg(long, default_value_t = 0.01)]
    pub max_dt: f64,
    /// Path lengths of the RPE, m (comma-separated).
    #[arg(long, value_delimiter = ',', default_values_t = [1.0, 5.0])]
    pub delta: Vec<f64>,
}

#[derive(clap::Args)]
pub struct LogArgs {
    /// Write the run to this MCAP file (for Foxglove, and for `mjslam replay`).
    #[arg(long)]
    pub mcap: Option<PathBuf>,
    /// What the MCAP holds: `foxglove` (Foxglove's protobuf schemas and our JSON records; what
    /// `mjslam replay` reads) or `ros2` (a ROS 2 bag: CDR messages of the ROS 2 types, for
    /// `ros2 bag play`, rosbags and evo; see src/log/ros2/mod.rs).
    #[arg(long, value_enum, default_value = "foxglove", requires = "mcap")]
    pub mcap_profile: McapProfile,
    /// Write the run to this rerun recording (.rrd, rerun 0.36).
    #[arg(long)]
    pub rrd: Option<PathBuf>,
    /// Leave rerun's footer (its index of the file's chunks) out of the .rrd, so that the
    /// writer's memory stays flat over a run of many hours (the footer's rows take ~4 MB a
    /// simulated hour until the end). Rerun reads the file all the same, seeking less quickly;
    /// `rerun rrd optimize FILE -o OUT` writes a copy with a footer.
    #[arg(long, requires = "rrd")]
    pub rrd_no_footer: bool,
    /// Stream the run to a running rerun viewer (gRPC; default rerun+http://127.0.0.1:9876/proxy,
    /// where `rerun` listens).
    #[arg(long, value_name = "URL", num_args = 0..=1, default_missing_value = mjslam::log::rrd::DEFAULT_URL)]
    pub connect: Option<String>,
    /// Start the rerun viewer found on PATH and stream the run to it.
    #[arg(long)]
    pub spawn: bool,
}

/// The MCAP's profile (`--mcap-profile`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum McapProfile {
    Foxglove,
    Ros2,
}

impl LogArgs {
    /// The sinks asked for (`log::Logs::sinks`).
    pub fn sinks(&self, role: &'static str) -> Result<Tee> {
        mjslam::log::Logs {
            mcap: self.mcap.clone(),
            ros2: self.mcap_profile == McapProfile::Ros2,
            rrd: self.rrd.clone(),
            rrd_no_footer: self.rrd_no_footer,
            connect: self.connect.clone(),
            spawn: self.spawn,
        }
        .sinks(role)
    }
}

#[derive(clap::Args)]
pub struct ReplayArgs {
    /// The MCAP log of a run (`mjslam run … --mcap`).
    #[arg(required_unless_present = "dataset", conflicts_with = "dataset")]
    pub log: Option<PathBuf>,
    /// Run the estimator on a recorded dataset instead: GTSAM's planar text format (e.g.
    /// Victoria Park: ODOMETRY / LANDMARK / BR lines) or mjslam's (ODOM / RB lines); see
    /// `src/source/dataset.rs`. Writes the map, the trajectories (TUM) and a PNG to --out.
    #[arg(long, value_name = "FILE")]
    pub dataset: Option<PathBuf>,
    /// Where a dataset's or a ROS 2 bag's results go (default out/<its name>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// For a ROS 2 bag (an MCAP of profile ros2, from any robot): the sensor_msgs/msg/LaserScan
    /// topic to map from.
    #[arg(long, default_value = "/scan")]
    pub scan_topic: String,
    /// For a ROS 2 bag: the nav_msgs/msg/Odometry topic to predict with.
    #[arg(long, default_value = "/odom")]
    pub odom_topic: String,
    /// For a ROS 2 bag: the sensor_msgs/msg/Imu topic whose gyro the EKF fuses (the
    /// scenario's `[slam] motion = "encoders+gyro"`, its `[imu]` the IMU's figures).
    #[arg(long, value_name = "TOPIC")]
    pub imu_topic: Option<String>,
    /// The EKF's linearization for a dataset: standard, fej or oc (the default without
    /// --scenario, or standard when --iterations asks for more than 1).
    #[arg(long, requires = "dataset", value_enum)]
    pub linearization: Option<mjslam::scenario::Linearization>,
    /// Iterations of each update for a dataset (default 1: the EKF; more: the iterated EKF,
    /// `[slam] iterations`; with the standard linearization only).
    #[arg(long, requires = "dataset", value_name = "N")]
    pub iterations: Option<u32>,
    /// Also solve the dataset by batch least squares (Levenberg–Marquardt over every pose and
    /// landmark, from the filter's estimate and from dead reckoning; needs landmark ids) and
    /// compare the filter's final map with the lower-cost solution; writes batch_map.csv and
    /// batch.tum.
    #[arg(long, requires = "dataset")]
    pub batch: bool,
    /// With --batch: a Huber cost instead of least squares, linear beyond this many standard
    /// deviations (Mahalanobis length of a residual; e.g. 3), so gross outliers weigh less.
    #[arg(long, requires = "batch", value_name = "K")]
    pub huber: Option<f64>,
    /// For a dataset: drop an identified sighting whose D² is above the χ²₂ quantile at this
    /// probability as an outlier (e.g. 0.9999) instead of updating with it (default: use all).
    #[arg(long, requires = "dataset", value_name = "PROBABILITY")]
    pub outlier_gate: Option<f64>,
    /// For an mjslam log: run this estimator on the recorded run instead of the recorded one
    /// (open loop: the robot drove by the recorded estimate): `ekf`, `ekf:standard|fej|oc`,
    /// `ekf:encoders|gyro`, `odometry`, `fastslam`, `fastslam:M`, `graph`.
    #[arg(long, value_name = "ESTIMATOR", conflicts_with = "estimator_cmd")]
    pub estimator: Option<EstimatorSpec>,
    /// For an mjslam log: run this estimator in a child process on the recorded run (the
    /// process protocol; it is told what the run's estimator was, from the log). A run whose
    /// estimator was a process replays only with this flag: a replay never starts a command
    /// named inside the log.
    #[arg(long, value_name = "COMMAND", value_parser = EstimatorSpec::process)]
    pub estimator_cmd: Option<EstimatorSpec>,
    /// Re-run with this scenario's [slam] settings instead of the recorded ones (the sensor
    /// data stay the recorded ones). For a ROS 2 bag, required: its robot (the laser's mount
    /// when the bag's /tf_static lacks it, the odometry model), [lidar] range noise, [marks],
    /// [lines], [encoders] and [slam].
    #[arg(long)]
    pub scenario: Option<PathBuf>,
    #[command(flatten)]
    pub logs: LogArgs,
}
