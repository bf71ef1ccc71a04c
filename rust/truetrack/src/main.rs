//! `truetrack`: one binary for the rover-side controller (the daemon), its
//! replay and analysis tools, the simulator and the demo.

use std::io::Write as _;
use truetrack::{calibrate, daemon, demo, doctor, export, plot_log, sim_cmd};

use std::path::PathBuf;

use anyhow::Result;
use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(
    name = "truetrack",
    version = env!("TRUETRACK_VERSION"),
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
    /// Plot a truetrack log: attitude, heights, wheel velocities, yaw, flags.
    Plot(PlotArgs),
    /// Export a log, one CSV, JSON or Parquet file per channel.
    Export(ExportArgs),
    /// The sensors' zeros (IMU mounting, rocker encoder) and the skid-steer
    /// factor from a drive on level ground, and the arm from a straight
    /// drive over an obstacle under one side, as config lines.
    Calibrate(calibrate::CalibrateArgs),
    /// Print the effective configuration (a file, a profile, the defaults)
    /// as TOML, or every key with its value.
    Config(ConfigArgs),
    /// Check what stands between this machine and a running stack (the
    /// LCM URL's route, round trip and buffer, RT limits, a CAN interface,
    /// the LCM tools), each problem with its fix. Exit status 0 only if the
    /// configured stack can run.
    Doctor(DoctorArgs),
    /// Write the shell completions (bash, zsh, fish) and the man pages
    /// into a folder, as the Debian package installs them.
    #[command(hide = true)]
    Assets(AssetsArgs),
}

#[derive(clap::Args)]
struct AssetsArgs {
    /// The folder: completions/ and man/ are made in it.
    #[arg(long)]
    out: PathBuf,
}

/// Completions for bash, zsh and fish, and a man page for `truetrack` and
/// each subcommand, from the clap definitions.
fn write_assets(out: &std::path::Path) -> Result<()> {
    use clap::CommandFactory;
    use clap_complete::Shell;
    let comp = out.join("completions");
    let man = out.join("man");
    std::fs::create_dir_all(&comp)?;
    std::fs::create_dir_all(&man)?;
    let mut cmd = Cli::command();
    for shell in [Shell::Bash, Shell::Zsh, Shell::Fish] {
        clap_complete::generate_to(shell, &mut cmd, "truetrack", &comp)?;
    }
    // One page for `truetrack` and one per subcommand (truetrack-run.1, ...).
    clap_mangen::generate_to(Cli::command(), &man)?;
    Ok(())
}

#[derive(clap::Args)]
struct DoctorArgs {
    /// Config file (TOML), as `truetrack run --config`.
    #[arg(long)]
    config: Option<PathBuf>,
    /// A CAN interface to check against the bridge's config.
    #[arg(long)]
    can: Option<String>,
    /// The bridge's config (default: /etc/truetrack/can-bridge.toml, else
    /// cpp-bridge/config/oryx2.toml).
    #[arg(long)]
    bridge_config: Option<PathBuf>,
}

#[derive(clap::Args)]
struct ConfigArgs {
    /// Config file (TOML).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Controller profile, overriding the config file's.
    #[arg(long)]
    profile: Option<String>,
    /// One `key = value` line per key, dotted (`controller.derivative.window_s`).
    #[arg(long)]
    keys: bool,
}

#[derive(clap::Args)]
struct PlotArgs {
    /// The log.
    log: PathBuf,
    /// Where the PNGs go.
    #[arg(long, default_value = "out/plot")]
    out: PathBuf,
    /// Another log (a replay, say) whose commands to plot against this one's.
    #[arg(long)]
    compare: Option<PathBuf>,
}

#[derive(clap::Args)]
struct ExportArgs {
    /// The log.
    log: PathBuf,
    #[command(flatten)]
    to: ExportTo,
}

/// Exactly one output format.
#[derive(clap::Args)]
#[group(required = true, multiple = false)]
struct ExportTo {
    /// Write CSV files into this folder.
    #[arg(long)]
    csv: Option<PathBuf>,
    /// Write JSON files into this folder.
    #[arg(long)]
    json: Option<PathBuf>,
    /// Write Parquet files (typed columns, the log's timestamps) into this
    /// folder.
    #[arg(long)]
    parquet: Option<PathBuf>,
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
    /// Where to write the inputs with the new commands, statuses and arm estimates.
    #[arg(long)]
    out: PathBuf,
    /// Config file (TOML).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Controller profile, overriding the config file's.
    #[arg(long)]
    profile: Option<String>,
    /// Fail unless the new commands equal the log's recorded ones, bit for
    /// bit (turns a field log into a regression test).
    #[arg(long)]
    check: bool,
    /// With --check: accept commands within this many m/s of the recorded
    /// ones (a log recorded by another release, whose float order may
    /// differ). 0 compares bit for bit.
    #[arg(long, value_name = "M/S", default_value_t = 0.0, requires = "check")]
    tolerance: f64,
}

fn load_config(
    path: Option<&PathBuf>,
    profile: Option<&str>,
) -> Result<daemon::config::DaemonConfig> {
    let profile = profile
        .map(|name| {
            truetrack_core::Profile::from_name(name)
                .ok_or_else(|| anyhow::anyhow!("unknown profile `{name}`: use paper or truetrack"))
        })
        .transpose()?;
    // --profile replaces the file's profile; the file's [controller]
    // overrides then apply to it.
    Ok(match (path, profile) {
        (Some(p), profile) => daemon::config::DaemonConfig::load_with_profile(p, profile)?,
        (None, Some(p)) => daemon::config::DaemonConfig::for_profile(p),
        (None, None) => daemon::config::DaemonConfig::default(),
    })
}

/// Output to a reader that stopped reading (`| head`, `| grep -q`) ends
/// there, quietly and successfully, as any filter's does.
fn until_closed(written: std::io::Result<()>) -> Result<()> {
    match written {
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(()),
        r => Ok(r?),
    }
}

fn main() -> Result<()> {
    match Cli::parse().cmd {
        Cmd::Sim(a) => sim_cmd::run(a),
        Cmd::Demo(a) => demo::run(a),
        Cmd::Run(a) => {
            let mut cfg = load_config(a.config.as_ref(), a.profile.as_deref())?;
            if a.lcm_url.is_some() {
                cfg.lcm_url = a.lcm_url.clone();
            }
            let reload = a.config.clone().map(|path| daemon::io::Reload {
                path,
                profile: a
                    .profile
                    .as_deref()
                    .and_then(truetrack_core::Profile::from_name),
                lcm_url: a.lcm_url.clone(),
            });
            daemon::io::run(cfg, reload)
        }
        Cmd::Replay(a) => {
            anyhow::ensure!(
                a.tolerance.is_finite() && a.tolerance >= 0.0,
                "--tolerance {} must be a non-negative number of m/s",
                a.tolerance
            );
            let cfg = load_config(a.config.as_ref(), a.profile.as_deref())?;
            let t = std::time::Instant::now();
            // The watchdog's steps (the IMU quiet for `stale_s`) are made
            // on the live daemon's own clock: compared are the others.
            let watchdog = |flags: i32| flags as u32 & truetrack_core::flags::WATCHDOG != 0;
            let mut new = Vec::new();
            // The arm's watch, as the live daemon runs it (in line here).
            let mut arm = cfg
                .watch
                .arm
                .then(|| daemon::watch::InlineWatch::new(cfg.controller.geometry));
            let s = daemon::replay::replay_watched(&cfg, &a.log, &a.out, |step| {
                if let Some(step) = step.filter(|s| !watchdog(s.status.flags)) {
                    new.push(step.cmd.velocity.map(f64::to_bits))
                }
                // The log's last stretch ends with it (`None`).
                arm.as_mut()
                    .map_or_else(Vec::new, |w| w.see(step, "replay"))
            })?;
            if let Some(line) = arm.and_then(|w| w.finish()) {
                eprintln!("replay: {line}");
            }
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
            if a.check {
                use lcm::Message as _;
                use truetrack_msgs::truetrack::{FfStatusT, WheelCmdT};
                let mut recorded: Vec<[u64; 4]> = Vec::new();
                let mut pending: Option<(i64, [u64; 4])> = None;
                for e in truetrack::logs::events(&a.log)? {
                    if e.channel == cfg.channels.wheel_cmd {
                        if let Ok(c) = WheelCmdT::decode(&e.data) {
                            recorded.extend(pending.take().map(|p| p.1));
                            pending = Some((c.utime, c.velocity.map(f64::to_bits)));
                        }
                    } else if e.channel == cfg.channels.ff_status {
                        if let (Ok(st), Some(p)) = (FfStatusT::decode(&e.data), pending) {
                            pending = None;
                            if st.utime != p.0 || !watchdog(st.flags) {
                                recorded.push(p.1);
                            }
                        }
                    }
                }
                recorded.extend(pending.map(|p| p.1));
                let agree = |r: &[u64; 4], n: &[u64; 4]| {
                    if a.tolerance == 0.0 {
                        r == n
                    } else {
                        r.iter().zip(n).all(|(r, n)| {
                            (f64::from_bits(*r) - f64::from_bits(*n)).abs() <= a.tolerance
                        })
                    }
                };
                let first = recorded.iter().zip(&new).position(|(r, n)| !agree(r, n));
                // The recording may end with the daemon's shutdown zero.
                let same = recorded.len() >= new.len() && first.is_none();
                anyhow::ensure!(
                    same && !new.is_empty(),
                    "check failed: {} recorded commands, {} replayed, first difference at step {}",
                    recorded.len(),
                    new.len(),
                    first.unwrap_or(recorded.len().min(new.len()))
                );
                if a.tolerance == 0.0 {
                    eprintln!(
                        "check: all {} commands equal the recorded ones, bit for bit",
                        new.len()
                    );
                } else {
                    let worst = recorded
                        .iter()
                        .zip(&new)
                        .flat_map(|(r, n)| r.iter().zip(n))
                        .map(|(r, n)| (f64::from_bits(*r) - f64::from_bits(*n)).abs())
                        .fold(0.0, f64::max);
                    eprintln!(
                        "check: all {} commands within {:e} m/s of the recorded ones (largest difference {worst:e} m/s)",
                        new.len(),
                        a.tolerance
                    );
                }
            }
            Ok(())
        }
        Cmd::Simnode(a) => daemon::simnode::run(a),
        Cmd::Plot(a) => {
            let (files, skipped) = plot_log::plot(&a.log, &a.out, a.compare.as_deref())?;
            for f in files {
                println!("wrote {}", f.display());
            }
            for s in skipped {
                println!("skipped {s}: no data in the log");
            }
            Ok(())
        }
        Cmd::Assets(a) => write_assets(&a.out),
        Cmd::Calibrate(a) => calibrate::run(a),
        Cmd::Doctor(a) => {
            let cfg = load_config(a.config.as_ref(), None)?;
            let (url, from) = cfg.url_in_use();
            println!(
                "truetrack doctor: {} ({} profile), LCM {url} ({from})",
                a.config
                    .as_ref()
                    .map_or("the defaults".into(), |p| p.display().to_string()),
                cfg.profile.name()
            );
            let bridge = a.bridge_config.or_else(doctor::default_bridge_config);
            let findings = doctor::diagnose(&cfg, a.can.as_deref(), bridge.as_deref());
            if doctor::report(&findings) > 0 {
                std::process::exit(1);
            }
            Ok(())
        }
        Cmd::Config(a) => {
            let cfg = load_config(a.config.as_ref(), a.profile.as_deref())?;
            let mut out = std::io::stdout().lock();
            let written = if a.keys {
                cfg.keys().into_iter().try_for_each(|(k, v)| match v {
                    Some(v) => writeln!(out, "{k} = {v}"),
                    None => writeln!(out, "{k}  # unset"),
                })
            } else {
                write!(out, "{}", toml::to_string(&cfg.to_table())?)
            };
            until_closed(written.and_then(|()| out.flush()))
        }
        Cmd::Export(a) => {
            let (dir, format) = match (a.to.csv, a.to.json, a.to.parquet) {
                (Some(d), None, None) => (d, export::Format::Csv),
                (None, Some(d), None) => (d, export::Format::Json),
                (None, None, Some(d)) => (d, export::Format::Parquet),
                _ => anyhow::bail!("give exactly one of --csv DIR, --json DIR or --parquet DIR"),
            };
            let s = export::export(&a.log, &dir, format)?;
            for (ch, n) in &s.per_channel {
                println!("{ch}: {n} messages");
            }
            for f in &s.files {
                println!("wrote {}", f.display());
            }
            if s.skipped > 0 {
                println!("skipped {} messages of unknown types", s.skipped);
            }
            Ok(())
        }
    }
}
