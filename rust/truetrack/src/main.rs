//! `truetrack`: one binary for the simulator, the demo and (with the daemon
//! issue) the rover-side controller.

use truetrack::{daemon, demo, sim_cmd};

use std::path::PathBuf;

use anyhow::Result;
use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(
    name = "truetrack",
    version,
    about = "Kinematic feedforward control for averaging-suspension rovers"
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Run one simulated scenario and print its figures.
    Sim(sim_cmd::SimArgs),
    /// Run the paper's scenarios and the suite with every controller, print
    /// the table and write the plots. Needs no hardware and no network.
    Demo(demo::DemoArgs),
    /// The rover-side controller: LCM in, feedforward wheel commands out.
    Run(RunArgs),
    /// Re-run the controller over an event log, deterministically.
    Replay(ReplayArgs),
    /// The simulated rover as an LCM node, for running the stack without a robot.
    Simnode(daemon::simnode::SimNodeArgs),
}

#[derive(clap::Args)]
struct RunArgs {
    /// Config file (TOML); see config/oryx2.toml.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Controller profile, overriding the config file's.
    #[arg(long)]
    profile: Option<String>,
    /// LCM URL, overriding the config file's.
    #[arg(long)]
    lcm_url: Option<String>,
}

#[derive(clap::Args)]
struct ReplayArgs {
    /// The log to replay.
    #[arg(long)]
    log: PathBuf,
    /// Where to write the inputs with the new commands and statuses.
    #[arg(long)]
    out: PathBuf,
    /// Config file (TOML).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Controller profile, overriding the config file's.
    #[arg(long)]
    profile: Option<String>,
}

fn load_config(
    path: Option<&PathBuf>,
    profile: Option<&str>,
) -> Result<daemon::config::DaemonConfig> {
    let mut cfg = match path {
        Some(p) => daemon::config::DaemonConfig::load(p)?,
        None => daemon::config::DaemonConfig::default(),
    };
    if let Some(name) = profile {
        let p = truetrack_core::Profile::from_name(name)
            .ok_or_else(|| anyhow::anyhow!("unknown profile `{name}`: use paper or truetrack"))?;
        cfg.profile = p;
        cfg.controller = p.config();
    }
    Ok(cfg)
}

fn main() -> Result<()> {
    match Cli::parse().cmd {
        Cmd::Sim(a) => sim_cmd::run(a),
        Cmd::Demo(a) => demo::run(a),
        Cmd::Run(a) => {
            let mut cfg = load_config(a.config.as_ref(), a.profile.as_deref())?;
            if a.lcm_url.is_some() {
                cfg.lcm_url = a.lcm_url;
            }
            daemon::io::run(cfg)
        }
        Cmd::Replay(a) => {
            let cfg = load_config(a.config.as_ref(), a.profile.as_deref())?;
            let t = std::time::Instant::now();
            let s = daemon::replay::replay(&cfg, &a.log, &a.out, |_| {})?;
            let secs = t.elapsed().as_secs_f64();
            eprintln!(
                "replayed {} events, {} steps in {:.3} s ({:.0} steps/s), {} inputs rejected -> {}",
                s.events,
                s.steps,
                secs,
                s.steps as f64 / secs,
                s.rejected,
                a.out.display()
            );
            Ok(())
        }
        Cmd::Simnode(a) => daemon::simnode::run(a),
    }
}
