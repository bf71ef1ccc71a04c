//! Records the controller's inputs and outputs on the demo's scenarios, for
//! `truetrack-core`'s `recorded_outputs` test: a faster or restructured
//! step must give the same commands (to 1e-12 m/s) as the implementation
//! that made these files.
//!
//! `cargo run --release -p truetrack-sim --example record_outputs [DIR]`
//! (default `tests/golden/controller`). Re-record only when the
//! controller's output is meant to change, and say why in the commit.
//!
//! Each file is one closed-loop run (first evaluation seed) of one
//! controller: a text header line, then one 136-byte record per control
//! step, little-endian: utime (i64, µs), roll, pitch, rocker (rad),
//! forward (m/s), yaw rate (rad/s), the four measured wheel speeds given
//! for the step (NaN when none), the gyro's three body rates (rad/s, NaN
//! when none), then the four commanded wheel speeds (m/s), all f64.

use std::io::Write as _;
use std::path::PathBuf;

use truetrack_core::{ControllerConfig, EstimatorKind, Profile};
use truetrack_sim::scenario::BUILTIN;
use truetrack_sim::seeds::evaluation;
use truetrack_sim::{run, ControllerChoice, RunOptions, Scenario};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let dir = PathBuf::from(
        std::env::args()
            .nth(1)
            .unwrap_or_else(|| "tests/golden/controller".into()),
    );
    std::fs::create_dir_all(&dir)?;
    let seed = evaluation(1).start;
    let mut runs: Vec<(Scenario, String, ControllerChoice)> = Vec::new();
    // The demo's scenarios: every built-in but flat ground.
    for name in BUILTIN.into_iter().filter(|&n| n != "flat") {
        let sc = Scenario::builtin(name).expect("built-in");
        for p in [Profile::Paper, Profile::Truetrack] {
            runs.push((sc.clone(), p.name().into(), ControllerChoice::Profile(p)));
        }
    }
    // Every estimator, where they differ most.
    let realistic = Scenario::builtin("paper-trapezoid-realistic").expect("built-in");
    for kind in EstimatorKind::ALL {
        let mut cfg = ControllerConfig::truetrack();
        cfg.estimator.kind = kind;
        let name = format!("truetrack-{}", kind.name());
        runs.push((
            realistic.clone(),
            name,
            ControllerChoice::Custom("custom", cfg),
        ));
    }
    // A 200 Hz run: the derivative's window then holds 40 samples.
    let mut fast = realistic.clone();
    fast.control_hz = 200;
    fast.name = "paper-trapezoid-realistic-200hz".into();
    runs.push((
        fast,
        "truetrack".into(),
        ControllerChoice::Profile(Profile::Truetrack),
    ));
    for (sc, label, choice) in runs {
        let r = run(
            &sc,
            choice,
            RunOptions {
                seed,
                record: true,
                ..Default::default()
            },
        )?;
        let path = dir.join(format!("{}.{label}.bin", sc.name));
        let mut f = std::io::BufWriter::new(std::fs::File::create(&path)?);
        writeln!(
            f,
            "truetrack controller outputs v2 scenario={} controller={label} seed={seed} rows={}",
            sc.name,
            r.trace.len()
        )?;
        for row in &r.trace {
            f.write_all(&row.sample_utime.to_le_bytes())?;
            let m = row.measured.unwrap_or([f64::NAN; 4]);
            let rates = row.rates.unwrap_or([f64::NAN; 3]);
            let values = [row.roll, row.pitch, row.rocker, sc.forward_mps, sc.yaw_rate]
                .into_iter()
                .chain(m)
                .chain(rates)
                .chain(row.command);
            for v in values {
                f.write_all(&v.to_le_bytes())?;
            }
        }
        f.flush()?;
        println!("{}: {} steps", path.display(), r.trace.len());
    }
    Ok(())
}
