//! `truetrack demo`: the README's main command. Every paper scenario and the
//! suite with the three controllers, a table, an estimator comparison and
//! the plots. No hardware, no network.

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;
use serde::Serialize;
use truetrack_core::{ControllerConfig, EstimatorKind, Profile};
use truetrack_sim::seeds::evaluation;
use truetrack_sim::{run as sim_run, ControllerChoice, RunOptions, RunResult, Scenario};

use crate::plot;

#[derive(Args)]
pub struct DemoArgs {
    /// Where the plots and summary.json go.
    #[arg(long, default_value = "out/demo")]
    out: PathBuf,
    /// How many evaluation seeds (from 1,000,000; no default was tuned on
    /// them) the noisy and random scenarios run over, at most 200.
    #[arg(long, default_value_t = 200)]
    seeds: u64,
}

/// Scenarios in the demo, and whether they run over all seeds.
const ROWS: [(&str, bool); 9] = [
    ("paper-trapezoid", false),
    ("paper-trapezoid-realistic", true),
    ("paper-trapezoid-field", true),
    ("paper-trapezoid-gyro", true),
    ("pit", false),
    ("bumps", false),
    ("step", false),
    ("rough", true),
    ("turning-trapezoid", false),
];

/// Mean figures of one scenario and controller over its seeds.
#[derive(Debug, Clone, Serialize)]
pub struct Row {
    pub scenario: String,
    pub controller: String,
    pub runs: u64,
    /// Mean |end yaw|, degrees.
    pub end_yaw_deg: f64,
    /// Mean signed end yaw, degrees.
    pub mean_end_yaw_deg: f64,
    /// Mean max |yaw|, degrees.
    pub max_abs_yaw_deg: f64,
    /// Mean |lateral offset|, m.
    pub lateral_offset_m: f64,
}

/// Run a scenario over the first `seeds` evaluation seeds and average.
pub fn averaged(sc: &Scenario, choice: ControllerChoice, seeds: u64) -> Result<Row> {
    let mut row = Row {
        scenario: sc.name.clone(),
        controller: choice.name().to_string(),
        runs: seeds,
        end_yaw_deg: 0.0,
        mean_end_yaw_deg: 0.0,
        max_abs_yaw_deg: 0.0,
        lateral_offset_m: 0.0,
    };
    let seeds = evaluation(seeds);
    row.runs = seeds.end - seeds.start;
    for seed in seeds {
        let r = sim_run(
            sc,
            choice,
            RunOptions {
                seed,
                ..RunOptions::default()
            },
        )?;
        row.end_yaw_deg += r.metrics.end_yaw_deg.abs();
        row.mean_end_yaw_deg += r.metrics.end_yaw_deg;
        row.max_abs_yaw_deg += r.metrics.max_abs_yaw_deg;
        row.lateral_offset_m += r.metrics.lateral_offset_m.abs();
    }
    let n = row.runs as f64;
    row.end_yaw_deg /= n;
    row.mean_end_yaw_deg /= n;
    row.max_abs_yaw_deg /= n;
    row.lateral_offset_m /= n;
    Ok(row)
}

const CONTROLLERS: [ControllerChoice; 3] = [
    ControllerChoice::Off,
    ControllerChoice::Profile(Profile::Paper),
    ControllerChoice::Profile(Profile::Truetrack),
];

#[derive(Serialize)]
struct Summary {
    results: Vec<Row>,
    estimators: Vec<Row>,
    plots: Vec<PathBuf>,
}

pub fn run(a: DemoArgs) -> Result<()> {
    let seeds = a.seeds.max(1);
    let start = std::time::Instant::now();
    println!("truetrack demo: simulated ORYX 2.0, v_d = 0.13 m/s, 20 Hz; where runs > 1, the figures are means over that many evaluation seeds (from {}), which no default was tuned on\n", evaluation(1).start);
    println!(
        "{:<27} {:>4}  {:<10} {:>12} {:>12} {:>13} {:>8}",
        "scenario", "runs", "controller", "|end yaw| °", "max |yaw| °", "|lateral| m", "vs off"
    );
    let mut results = Vec::new();
    for (name, multi) in ROWS {
        let sc = Scenario::builtin(name).expect("built-in");
        let n = if multi { seeds } else { 1 };
        let mut off = None;
        for c in CONTROLLERS {
            let row = averaged(&sc, c, n)?;
            let base = *off.get_or_insert(row.end_yaw_deg);
            println!(
                "{:<27} {:>4}  {:<10} {:>12.3} {:>12.3} {:>13.4} {:>7.1}%",
                row.scenario,
                row.runs,
                row.controller,
                row.end_yaw_deg,
                row.max_abs_yaw_deg,
                row.lateral_offset_m,
                100.0 * row.end_yaw_deg / base.max(1e-12)
            );
            results.push(row);
        }
    }

    println!("\nGround-plane estimators (truetrack profile, |end yaw| °):");
    print!("{:<12}", "estimator");
    for (name, _) in ROWS {
        print!(" {:>10}", short(name));
    }
    println!();
    let mut estimators = Vec::new();
    for kind in EstimatorKind::ALL {
        let mut cfg = ControllerConfig::truetrack();
        cfg.estimator.kind = kind;
        let choice = ControllerChoice::Custom(kind.name(), cfg);
        print!("{:<12}", kind.name());
        for (name, multi) in ROWS {
            let sc = Scenario::builtin(name).expect("built-in");
            let row = averaged(&sc, choice, if multi { seeds } else { 1 })?;
            print!(" {:>10.3}", row.end_yaw_deg);
            estimators.push(row);
        }
        println!();
    }

    let mut plots = Vec::new();
    for name in ["paper-trapezoid", "paper-trapezoid-realistic"] {
        let sc = Scenario::builtin(name).expect("built-in");
        // The plots show one run: the first evaluation seed.
        let opts = RunOptions {
            record: true,
            seed: evaluation(1).start,
            ..RunOptions::default()
        };
        let runs: Vec<RunResult> = CONTROLLERS
            .iter()
            .map(|&c| sim_run(&sc, c, opts))
            .collect::<Result<_, _>>()?;
        let refs: Vec<&RunResult> = runs.iter().collect();
        for main in &runs[1..] {
            plots.extend(plot::figures(&a.out, name, main, &refs)?);
        }
    }
    plots.sort();
    plots.dedup();
    let summary = Summary {
        results,
        estimators,
        plots: plots.clone(),
    };
    std::fs::write(
        a.out.join("summary.json"),
        serde_json::to_string_pretty(&summary)?,
    )?;
    println!("\nPlots and summary.json written to {}:", a.out.display());
    for p in &plots {
        println!("  {}", p.display());
    }
    println!("\n{} s.", start.elapsed().as_secs_f64().round());
    Ok(())
}

fn short(name: &str) -> &str {
    match name {
        "paper-trapezoid" => "trapezoid",
        "paper-trapezoid-realistic" => "realistic",
        "paper-trapezoid-field" => "field",
        "paper-trapezoid-gyro" => "gyro",
        "turning-trapezoid" => "turning",
        n => n,
    }
}
