//! `truetrack sim`: one scenario, one controller.

use std::io::Write;
use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use clap::Args;
use truetrack_sim::{run as sim_run, ControllerChoice, RunOptions, RunResult, Scenario};

use crate::plot;

#[derive(Args)]
pub struct SimArgs {
    /// A built-in scenario name, or a scenario TOML file.
    #[arg(long)]
    scenario: String,
    /// off, paper or truetrack.
    #[arg(long, default_value = "truetrack")]
    controller: String,
    /// A daemon config file (as `truetrack run --config`): simulate its
    /// controller (its profile and `[controller]` overrides) instead of a
    /// built-in profile.
    #[arg(long, conflicts_with = "controller")]
    config: Option<PathBuf>,
    /// Seed for sensor noise and random terrain.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Print one JSON object instead of text.
    #[arg(long)]
    json: bool,
    /// Write the step-by-step trace as CSV.
    #[arg(long)]
    csv: Option<PathBuf>,
    /// Write the paper-style plots (PNG) into this folder.
    #[arg(long)]
    plot: Option<PathBuf>,
    /// Write the scenario's ground profile (CSV `x_m,left_m,right_m`, every
    /// 2 mm from 1.5 m behind the start to 1.5 m past the end of the run)
    /// and its figures' inputs (`forward_mps`, `duration_s`, `control_hz`)
    /// as a JSON header line, then exit: the terrain as data for another
    /// simulator.
    #[arg(long)]
    export_terrain: Option<PathBuf>,
}

/// Parse a controller name with a clear error.
pub fn controller(name: &str) -> Result<ControllerChoice> {
    match ControllerChoice::from_name(name) {
        Some(c) => Ok(c),
        None => bail!("unknown controller `{name}`: use off, paper or truetrack"),
    }
}

pub fn run(a: SimArgs) -> Result<()> {
    let scenario = Scenario::load(&a.scenario)?;
    if let Some(path) = &a.export_terrain {
        let x0 = -1.5;
        let x1 = scenario.forward_mps.abs() * scenario.duration_s + 1.5;
        let g = scenario.terrain.sample(x0, x1, a.seed)?;
        let mut w = std::io::BufWriter::new(
            std::fs::File::create(path).with_context(|| format!("writing {}", path.display()))?,
        );
        writeln!(
            w,
            "# {}",
            serde_json::json!({
                "scenario": scenario.name,
                "seed": a.seed,
                "forward_mps": scenario.forward_mps,
                "yaw_rate": scenario.yaw_rate,
                "duration_s": scenario.duration_s,
                "control_hz": scenario.control_hz,
            })
        )?;
        writeln!(w, "x_m,left_m,right_m")?;
        for k in 0..g.left.len() {
            let x = g.x0 + k as f64 * truetrack_sim::terrain::DX;
            writeln!(w, "{x:.4},{:.6},{:.6}", g.left[k], g.right[k])?;
        }
        return Ok(());
    }
    let choice = match &a.config {
        Some(p) => {
            let cfg = crate::daemon::config::DaemonConfig::load(p)?;
            ControllerChoice::Custom("config", cfg.controller)
        }
        None => controller(&a.controller)?,
    };
    let record = a.csv.is_some() || a.plot.is_some();
    let opts = RunOptions {
        seed: a.seed,
        record,
        ..RunOptions::default()
    };
    let r = sim_run(&scenario, choice, opts)?;
    if let Some(path) = &a.csv {
        write_csv(path, &r).with_context(|| format!("writing {}", path.display()))?;
    }
    if let Some(dir) = &a.plot {
        let off = sim_run(
            &scenario,
            ControllerChoice::Off,
            RunOptions {
                record: true,
                ..opts
            },
        )?;
        let files = plot::figures(dir, &scenario.name, &r, &[&off, &r])?;
        if !a.json {
            for f in files {
                println!("wrote {}", f.display());
            }
        }
    }
    if a.json {
        println!("{}", serde_json::to_string(&r)?);
    } else {
        let m = &r.metrics;
        println!(
            "{} / {} (seed {}): end yaw {:+.3}°, max |yaw| {:.3}°, lateral offset {:+.4} m, {} steps",
            r.scenario, r.controller, r.seed, m.end_yaw_deg, m.max_abs_yaw_deg, m.lateral_offset_m, r.steps
        );
    }
    Ok(())
}

fn write_csv(path: &PathBuf, r: &RunResult) -> Result<()> {
    let mut w = std::io::BufWriter::new(std::fs::File::create(path)?);
    write!(
        w,
        "t_s,x_m,y_m,yaw_err_deg,roll_rad,pitch_rad,rocker_rad,flags"
    )?;
    for group in ["cmd", "speed", "kin", "pseudo", "true_h"] {
        for wheel in ["fl", "fr", "rl", "rr"] {
            write!(w, ",{group}_{wheel}")?;
        }
    }
    writeln!(w)?;
    for row in &r.trace {
        write!(
            w,
            "{},{},{},{},{},{},{},{}",
            row.t_s, row.x_m, row.y_m, row.yaw_err_deg, row.roll, row.pitch, row.rocker, row.flags
        )?;
        for a in [
            row.command,
            row.wheel_speed,
            row.kinematic,
            row.pseudo,
            row.true_height,
        ] {
            for v in a {
                write!(w, ",{v}")?;
            }
        }
        writeln!(w)?;
    }
    w.flush()?;
    Ok(())
}
