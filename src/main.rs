//! The `mjslam` command line.

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use anyhow::{Context, Result};
use clap::Parser;
use mjslam::eval::sweep;
use mjslam::geometry::FeatureKind;
use mjslam::mission::Mission;
use mjslam::run::{NoSink, Sink};
use mjslam::scenario::{EstimatorSpec, Gate, LoadedScenario, SlamMode};

/// mimalloc: the log writers free on their threads what the simulation allocated on its own,
/// and glibc's allocator then makes the simulation wait on its arena's lock (50-140 waits a
/// two_rows minute); mimalloc frees across threads without a lock.
mod cli;

use cli::*;

#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

/// `--estimator`: the scenario's `[estimator]` replaced (it needs a [slam] table).
fn set_estimator(scenario: &mut LoadedScenario, spec: Option<&EstimatorSpec>) -> Result<()> {
    if let Some(spec) = spec {
        spec.apply(&mut scenario.scenario);
        scenario.validate().context("--estimator")?;
    }
    Ok(())
}

/// Says which program a process estimator runs before it is started: the exact command, and
/// whether it came from the command line or the scenario the user named.
fn announce_process(command: &str, scenario: &LoadedScenario, from_flag: bool) {
    use mjslam::scenario::EstimatorKind;
    if let Some(e) = &scenario.scenario.estimator
        && e.kind == EstimatorKind::Process
    {
        let from = if from_flag {
            "--estimator-cmd".to_owned()
        } else {
            format!("[estimator] command in {}", scenario.path.display())
        };
        eprintln!(
            "{command}: the estimator is the process {} (from {from})",
            e.shown_command()
        );
    }
}

/// Loads a scenario and applies the overrides every command shares.
fn load(
    path: &std::path::Path,
    seed: Option<u64>,
    duration: Option<f64>,
) -> Result<LoadedScenario> {
    let mut scenario = LoadedScenario::load(path)?;
    if let Some(seed) = seed {
        scenario.scenario.seed = seed;
    }
    if let Some(duration) = duration {
        scenario.scenario.duration = duration;
        scenario.validate().context("--duration")?;
    }
    Ok(scenario)
}

fn run(args: RunArgs) -> Result<()> {
    let mut scenario = load(&args.scenario, args.seed, args.duration)?;
    set_estimator(
        &mut scenario,
        args.estimator.as_ref().or(args.estimator_cmd.as_ref()),
    )?;
    if let Some(t) = args.estimator_timeout {
        use mjslam::scenario::EstimatorKind;
        match &mut scenario.scenario.estimator {
            Some(e) if e.kind == EstimatorKind::Process => e.timeout = Some(t),
            _ => anyhow::bail!(
                "--estimator-timeout: for a process estimator only (--estimator-cmd, or \
                 [estimator] kind = \"process\")"
            ),
        }
        scenario.validate().context("--estimator-timeout")?;
    }
    if let Some(mode) = args.mode {
        let Some(slam) = scenario.scenario.slam.as_mut() else {
            anyhow::bail!(
                "--mode: {} has no [slam] table to set the mode of",
                args.scenario.display()
            );
        };
        slam.mode = mode;
        scenario.validate().context("--mode")?;
    }
    let resolved = scenario.resolved_toml()?;
    if scenario.scenario.slam.is_some() {
        announce_process("run", &scenario, args.estimator_cmd.is_some());
    }
    if args.tum.is_some() && scenario.scenario.slam.is_none() {
        anyhow::bail!(
            "--tum: {} has no [slam] table, so the run has no estimate to write",
            args.scenario.display()
        );
    }
    // Signals are caught from here on: no log file exists yet.
    let stop = stop_on_signals();
    for dir in args.out.iter().chain(&args.tum) {
        writable_folder(dir)?;
    }
    // The history (every sample of the paths and every step) only for the TUM files: without
    // it, a run's memory does not grow with its length.
    let mut mission = Mission::new(scenario)?
        .with_stop(stop)
        .with_history(args.tum.is_some());
    // Log files only once the run can start: a bad scenario leaves no empty log behind.
    let mut sinks = args.logs.sinks("run")?;
    // The logs are finished whatever happens, so nothing the run knew is lost.
    let result = mission.run(&mut sinks);
    let finished = sinks.finish(result.as_ref().ok().map(|s| &s.end));
    let summary = result?;
    finished?;
    if let Some(what) = summary.non_finite() {
        anyhow::bail!(
            "{}: the run's {what} is not a finite number (NaN or infinite): a value of the \
             scenario is outside what the models can take",
            args.scenario.display()
        );
    }
    let summary_text = with_peak_memory(&summary);
    println!("{summary_text}");
    if let Some(report) = sinks.report() {
        println!("{report}");
    }
    if let Some(out) = &args.out {
        // The estimator named when it is not the EKF (as the summary names it).
        let estimator = summary
            .slam
            .as_ref()
            .map(|r| r.estimator.clone())
            .filter(|e| !e.is_empty())
            .map_or_else(String::new, |e| format!(", {e}"));
        let title = format!(
            "{} (seed {}{estimator})",
            args.scenario.display(),
            mission.scenario.scenario.seed
        );
        let seed = mission.scenario.scenario.seed;
        let wrote =
            mjslam::outputs::write_run(out, &resolved, &summary_text, &summary, seed, &title)?;
        if !wrote.is_empty() {
            println!(
                "wrote {} in {}",
                mjslam::outputs::listed(&wrote),
                out.display()
            );
        }
    }
    if let (Some(dir), Some(rec)) = (&args.tum, &summary.slam) {
        let wrote = mjslam::outputs::write_trajectories(dir, rec, None)?;
        println!(
            "wrote {} in {}",
            mjslam::outputs::listed(&wrote),
            dir.display()
        );
    }
    if summary.end.interrupted {
        anyhow::bail!("interrupted at t = {:.3} s", summary.end.sim_time);
    }
    Ok(())
}

fn eval(args: EvalArgs) -> Result<()> {
    use mjslam::eval::monte_carlo::{self, Partial};
    if let Some(EvalCommand::Merge(m)) = &args.command {
        let parts = monte_carlo::read_partials(&m.parts)?;
        writable_folder(&m.out)?;
        let reports = monte_carlo::merge(&parts)?;
        return write_reports(&reports, &m.out, m.junit.as_deref());
    }
    if args.runs < 2 {
        anyhow::bail!(
            "--runs: expected at least 2 (a consistency band needs several runs), found {}",
            args.runs
        );
    }
    let shard = args.shard.as_deref().map(parse_shard).transpose()?;
    // Every scenario, with every estimator asked for, is checked before any runs.
    let specs: Vec<Option<&EstimatorSpec>> =
        if args.estimator.is_empty() && args.estimator_cmd.is_empty() {
            vec![None]
        } else {
            args.estimator
                .iter()
                .chain(&args.estimator_cmd)
                .map(Some)
                .collect()
        };
    let several = specs.len() > 1;
    let mut scenarios = Vec::new();
    for p in &args.scenarios {
        for spec in &specs {
            let mut s = load(p, None, args.duration)?;
            if s.scenario.slam.is_none() {
                anyhow::bail!(
                    "{}: has no [slam] table, so there is no estimate to evaluate",
                    p.display()
                );
            }
            set_estimator(&mut s, *spec)?;
            let label = monte_carlo::estimator_label(
                &s.scenario,
                spec.filter(|_| several).map(|e| e.name.as_str()),
            );
            scenarios.push((s, label));
        }
    }
    writable_folder(&args.out)?;
    let jobs = args.jobs.unwrap_or_else(rayon::current_num_threads).max(1);
    let (i, n) = shard.unwrap_or((0, 1));
    let mut parts = Vec::new();
    for (k, (s, label)) in scenarios.iter().enumerate() {
        let started = std::time::Instant::now();
        let indices = monte_carlo::shard_indices(args.runs, i, n);
        let name = if label.is_empty() {
            s.path.display().to_string()
        } else {
            format!("{} ({label})", s.path.display())
        };
        // A bar on a terminal (indicatif hides it otherwise); a line per scenario either way.
        let bar = indicatif::ProgressBar::new(indices.len() as u64).with_style(
            indicatif::ProgressStyle::with_template(
                "{prefix} [{bar:30}] {pos}/{len} runs, {eta} left",
            )
            .expect("a valid template")
            .progress_chars("=> "),
        );
        bar.set_prefix(name.clone());
        announce_process(
            "eval",
            s,
            s.scenario.estimator.as_ref().is_some_and(|e| {
                args.estimator_cmd
                    .iter()
                    .any(|c| c.settings.command == e.command)
            }),
        );
        let results = monte_carlo::run_many(
            s,
            &indices,
            jobs,
            |s| {
                let summary = Mission::new(s)?.run(&mut NoSink)?;
                Ok(summary.slam.expect("checked: a [slam] table"))
            },
            || bar.inc(1),
        )?;
        bar.finish_and_clear();
        eprintln!(
            "eval: {name}: {} runs in {:.1} s on {jobs} threads",
            indices.len(),
            started.elapsed().as_secs_f64()
        );
        parts.push(Partial {
            estimator: label.clone(),
            scenario: s.path.display().to_string(),
            // With several estimators the scenario's [expect] limits judge the first only
            // (the one under test); the others are there to be compared with.
            expect: s.scenario.expect.clone().filter(|_| k % specs.len() == 0),
            runs: args.runs,
            shard: (i, n),
            results,
        });
    }
    if shard.is_some() {
        let path = args.out.join(format!("partial-{i}-of-{n}.json"));
        std::fs::write(&path, serde_json::to_string(&parts)?)
            .with_context(|| format!("writing {}", path.display()))?;
        println!(
            "wrote {} (merge the shards with `mjslam eval merge`)",
            path.display()
        );
        return Ok(());
    }
    write_reports(
        &monte_carlo::merge(&parts)?,
        &args.out,
        args.junit.as_deref(),
    )
}

/// `--shard i/N` as (i, N), i from 0.
fn parse_shard(text: &str) -> Result<(usize, usize)> {
    let parsed = text
        .split_once('/')
        .and_then(|(i, n)| Some((i.parse::<usize>().ok()?, n.parse::<usize>().ok()?)));
    match parsed {
        Some((i, n)) if n > 0 && i < n => Ok((i, n)),
        _ => anyhow::bail!("--shard: expected i/N with 0 ≤ i < N (e.g. 0/3), found `{text}`"),
    }
}

/// Writes the reports (`outputs::write_reports`), prints what it wrote; fails naming every
/// limit not met.
fn write_reports(
    reports: &[mjslam::eval::monte_carlo::ScenarioReport],
    out: &std::path::Path,
    junit: Option<&std::path::Path>,
) -> Result<()> {
    let written = mjslam::outputs::write_reports(reports, out, junit)?;
    println!("{}", written.lines.join("\n"));
    if !written.failed.is_empty() {
        anyhow::bail!(
            "{} limit(s) not met: {}",
            written.failed.len(),
            written.failed.join("; ")
        );
    }
    Ok(())
}

fn score(args: ScoreArgs) -> Result<()> {
    if let Some(bad) = args.delta.iter().find(|d| !(d.is_finite() && **d > 0.0)) {
        anyhow::bail!("--delta: expected path lengths above 0 m, found {bad:?}");
    }
    let estimate = mjslam::eval::tum::read_tum(&args.trajectory)?;
    let truth = mjslam::source::mcap::true_path(&args.log)?;
    let log = args.log.display().to_string();
    let scored = mjslam::eval::tum::score(&estimate, &truth, &log, args.max_dt, &args.delta)
        .map_err(|e| anyhow::anyhow!("{}: {e}", args.trajectory.display()))?;
    println!("{scored}");
    Ok(())
}

/// The folder a replay of `path` writes its files into: --out, or out/<its name>.
fn replay_out(args: &ReplayArgs, path: &std::path::Path) -> Result<PathBuf> {
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("out").join(mjslam::replay::stem(path)));
    writable_folder(&out)?;
    Ok(out)
}

/// `replay BAG.mcap` of a ROS 2 bag: perception and the estimator on its scans and odometry,
/// with the scenario's settings; no ground truth.
fn replay_ros2(args: &ReplayArgs, path: &std::path::Path, file: std::fs::File) -> Result<()> {
    let Some(scenario_path) = &args.scenario else {
        anyhow::bail!(
            "{}: a ROS 2 bag; give --scenario FILE for the robot, the perception and the [slam] \
             settings to replay it with (e.g. scenarios/office.toml)",
            path.display()
        );
    };
    let scenario = LoadedScenario::load(scenario_path)?;
    let out = replay_out(args, path)?;
    let mut sinks = args.logs.sinks("replay")?;
    let topics = mjslam::replay::bag::Topics {
        scan: args.scan_topic.clone(),
        odometry: args.odom_topic.clone(),
        imu: args.imu_topic.clone(),
    };
    let run = mjslam::replay::bag::replay(file, path, &scenario, &topics, &mut sinks)?;
    let wrote = mjslam::outputs::write(
        &out,
        &run.record,
        &mjslam::outputs::Outputs {
            figure: Some(format!(
                "{}: EKF SLAM on {} (no ground truth)",
                mjslam::replay::stem(path),
                args.scan_topic
            )),
            ..Default::default()
        },
    )?;
    println!("{}", run.summary(path, &topics));
    if let Some(report) = sinks.report() {
        println!("{report}");
    }
    println!(
        "wrote {} in {}",
        mjslam::outputs::listed(&wrote),
        out.display()
    );
    Ok(())
}

/// `replay --dataset`: the estimator on a recorded dataset.
fn replay_dataset(
    args: &ReplayArgs,
    path: &std::path::Path,
    slam: Option<mjslam::scenario::SlamSettings>,
) -> Result<()> {
    let options = mjslam::replay::dataset::Options {
        linearization: args.linearization,
        iterations: args.iterations,
        outlier_gate: args.outlier_gate,
        batch: args.batch,
        huber: args.huber,
    };
    let cfg = options.settings(slam)?;
    let out = replay_out(args, path)?;
    let stem = mjslam::replay::stem(path);
    let run = mjslam::replay::dataset::replay(path, &cfg, &options, &out, &stem)?;
    for w in &run.warnings {
        eprintln!("warning: {w}");
    }
    println!("{}", run.lines.join("\n"));
    println!(
        "wrote {} in {}",
        mjslam::outputs::listed(&run.wrote),
        out.display()
    );
    Ok(())
}

fn replay(args: ReplayArgs) -> Result<()> {
    let slam = match &args.scenario {
        Some(path) => {
            let s = LoadedScenario::load(path)?;
            Some(s.scenario.slam.ok_or_else(|| {
                anyhow::anyhow!(
                    "--scenario {}: has no [slam] table to replay with",
                    path.display()
                )
            })?)
        }
        None => None,
    };
    let log = match (&args.log, &args.dataset) {
        (_, Some(_)) if args.estimator.is_some() || args.estimator_cmd.is_some() => anyhow::bail!(
            "--estimator: a dataset is replayed by the EKF only (for now); --estimator is for \
             mjslam logs"
        ),
        (_, Some(dataset)) => return replay_dataset(&args, dataset, slam),
        (Some(log), None) => log.clone(),
        (None, None) => anyhow::bail!("replay: expected an MCAP log or --dataset FILE"),
    };
    // The log is opened once: its header's profile tells a ROS 2 bag from an mjslam log, and
    // the same file is then read from its start.
    let mut file =
        std::fs::File::open(&log).with_context(|| format!("reading {}", log.display()))?;
    let bag = mjslam::replay::is_ros2_bag(&mut file);
    if bag && let Some(spec) = args.estimator.as_ref().or(args.estimator_cmd.as_ref()) {
        anyhow::bail!(
            "--estimator {}: a ROS 2 bag is replayed by the EKF only (for now); --estimator is \
             for mjslam logs",
            spec.name
        );
    }
    if bag {
        return replay_ros2(&args, &log, file);
    }
    if args.out.is_some() {
        anyhow::bail!(
            "--out: a replay of an mjslam log prints its summary and writes only the logs asked \
             for; --out is for --dataset and ROS 2 bags"
        );
    }
    if let Some(spec) = &args.estimator_cmd {
        eprintln!(
            "replay: the estimator is the process {} (from --estimator-cmd)",
            spec.settings.shown_command()
        );
    }
    let stop = stop_on_signals();
    let mut sinks = args.logs.sinks("replay")?;
    let r = mjslam::replay::mcap::replay_file(
        file,
        &log,
        mjslam::replay::mcap::With {
            slam: slam.as_ref(),
            estimator: args.estimator.as_ref().or(args.estimator_cmd.as_ref()),
        },
        &mut sinks,
        &stop,
        false,
    )?;
    for w in r.warning.iter().chain(&r.notes) {
        eprintln!("warning: {w}");
    }
    println!("{}", with_peak_memory(&r.summary));
    if let Some(report) = sinks.report() {
        println!("{report}");
    }
    println!(
        "replayed {} SLAM steps: {}",
        r.comparison.replayed,
        if r.comparison.same() {
            "the estimate is the recorded one, bit for bit"
        } else {
            "the estimate differs from the recorded one"
        }
    );
    if r.summary.end.interrupted && r.warning.is_none() && stop.load(Ordering::Relaxed) {
        anyhow::bail!("interrupted at t = {:.3} s", r.summary.end.sim_time);
    }
    Ok(())
}

fn sweep(args: SweepArgs) -> Result<()> {
    let base = load(&args.scenario, args.seed, args.duration)?;
    let uses_lines = base
        .scenario
        .slam
        .as_ref()
        .is_some_and(|s| s.features.contains(&FeatureKind::Line) && s.mode == SlamMode::Slam);
    if !uses_lines {
        anyhow::bail!(
            "{}: the sweep needs a [slam] table in `slam` mode with \"lines\" in slam.features",
            args.scenario.display()
        );
    }
    let gates: Vec<Gate> = if !args.gate_probability.is_empty() {
        args.gate_probability
            .iter()
            .map(|&p| Gate::Probability(p))
            .collect()
    } else if !args.chi2.is_empty() {
        args.chi2.iter().map(|&v| Gate::D2(v)).collect()
    } else {
        anyhow::bail!(
            "give the thresholds: --chi2 0.3,0.7,2,5.99 (D²) or --gate-probability 0.5,0.99"
        );
    };
    announce_process("sweep", &base, false);
    let plan = sweep::plan(&base, &gates, &args.min_obs).context("--chi2/--gate-probability")?;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    eprintln!(
        "sweep: {} runs on {} threads",
        plan.len(),
        rayon::current_num_threads()
    );
    let cells = sweep::run(plan, |s| {
        let summary = Mission::new(s)?.run(&mut NoSink)?;
        Ok(summary.slam.expect("a SLAM scenario"))
    })?;
    print!("{}", sweep::table(&cells));
    let stem = mjslam::replay::stem(&args.scenario);
    let csv = mjslam::outputs::write_sweep(&cells, &args.out, &stem)?;
    println!(
        "wrote {} and one map per cell in {}",
        csv.display(),
        args.out.display()
    );
    Ok(())
}

fn export_mjcf(args: ExportMjcfArgs) -> Result<()> {
    let loaded = LoadedScenario::load(&args.scenario)?;
    let exported = mjslam::mission::export_mjcf(&loaded, &args.out)?;
    println!("{}", exported.lines.join("\n"));
    for note in &exported.notes {
        eprintln!("note: {note}");
    }
    Ok(())
}

/// Ctrl-C (SIGINT), SIGTERM (what `timeout`, `kill`, systemd and docker send) and SIGHUP end
/// the run at the next step instead of killing the process, so the logs are finished.
fn stop_on_signals() -> Arc<AtomicBool> {
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    // Fails only when a handler is already installed (never: once per process).
    let _ = ctrlc::set_handler(move || flag.store(true, Ordering::Relaxed));
    // A process estimator waiting for its child gives up on the signal too.
    mjslam::process::interrupt_with(stop.clone());
    stop
}

/// Creates `dir` and checks that a file can be written in it, before a long run.
fn writable_folder(dir: &std::path::Path) -> Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("--out: creating {}", dir.display()))?;
    let probe = dir.join(".mjslam-write-test");
    std::fs::write(&probe, b"")
        .with_context(|| format!("--out: {} is not writable", dir.display()))?;
    let _ = std::fs::remove_file(probe);
    Ok(())
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    mjslam::mission::route_mujoco_messages();
    let result = match cli.command {
        Command::Run(args) => run(args),
        Command::Sweep(args) => sweep(args),
        Command::Replay(args) => replay(args),
        Command::Score(args) => score(args),
        Command::Eval(args) => eval(args),
        Command::ExportMjcf(args) => export_mjcf(args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", one_line_error(&e));
            ExitCode::FAILURE
        }
    }
}

/// An error and its causes as one line: the lines of a multi-line message (a TOML parser's,
/// a library's) joined, control characters escaped, at most 2000 characters.
fn one_line_error(e: &anyhow::Error) -> String {
    let text = format!("{e:#}");
    let joined: Vec<&str> = text
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty())
        .collect();
    mjslam::scenario::one_line(&joined.join(" "), 2000)
}

/// The summary, and the peak memory the process has used so far (where the system says).
fn with_peak_memory(summary: &mjslam::run::Summary) -> String {
    match peak_memory() {
        Some(bytes) => format!(
            "{summary}\npeak memory (RSS)    {:.1} MB",
            bytes as f64 / 1e6
        ),
        None => summary.to_string(),
    }
}

/// The process's peak resident memory so far (Linux: `VmHWM` in /proc/self/status), bytes.
fn peak_memory() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}
