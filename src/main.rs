//! The `mjslam` command line.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use mjslam::mission::{Mission, NoSink};
use mjslam::scenario::LoadedScenario;

#[derive(Parser)]
#[command(name = "mjslam", version, about = "A MuJoCo testbed for EKF SLAM")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run a mission and print its summary.
    Run(RunArgs),
}

#[derive(clap::Args)]
struct RunArgs {
    /// The scenario file (TOML).
    scenario: PathBuf,
    /// Folder for the run's outputs: the resolved scenario, the summary and, with SLAM, the
    /// per-step uncertainties (sigma.csv) and the figure (slam.png).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Override the scenario's seed.
    #[arg(long)]
    seed: Option<u64>,
    /// Override the scenario's duration, s.
    #[arg(long)]
    duration: Option<f64>,
}

fn run(args: RunArgs) -> Result<()> {
    let mut scenario = LoadedScenario::load(&args.scenario)?;
    if let Some(seed) = args.seed {
        scenario.scenario.seed = seed;
    }
    if let Some(duration) = args.duration {
        scenario.scenario.duration = duration;
        scenario.validate().context("--duration")?;
    }
    let resolved = toml::to_string(&scenario.scenario).context("serializing the scenario")?;
    let mut mission = Mission::new(scenario)?;
    let stop = mission.stop_flag();
    ctrlc_stop(stop);
    let summary = mission.run(&mut NoSink)?;
    println!("{summary}");
    if let Some(out) = &args.out {
        std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
        let write = |name: &str, text: &str| {
            let path = out.join(name);
            std::fs::write(&path, text).with_context(|| format!("writing {}", path.display()))
        };
        write("scenario.resolved.toml", &resolved)?;
        write("summary.txt", &format!("{summary}\n"))?;
        if let Some(slam) = &summary.slam {
            write("sigma.csv", &slam.sigma_csv())?;
            let title = format!(
                "{} (seed {})",
                args.scenario.display(),
                mission.scenario.scenario.seed
            );
            mjslam::plot::slam_figure(slam, &title, &out.join("slam.png"))?;
            println!("wrote {}", out.join("slam.png").display());
        }
    }
    if summary.interrupted {
        anyhow::bail!("interrupted at t = {:.3} s", summary.sim_time);
    }
    Ok(())
}

/// Ctrl-C ends the mission at the next step instead of killing the process.
fn ctrlc_stop(stop: std::sync::Arc<std::sync::atomic::AtomicBool>) {
    let _ = ctrlc::set_handler(move || stop.store(true, std::sync::atomic::Ordering::Relaxed));
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Run(args) => run(args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
