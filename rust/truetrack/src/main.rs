//! `truetrack`: one binary for the simulator, the demo and (with the daemon
//! issue) the rover-side controller.

mod demo;
mod plot;
mod sim_cmd;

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
}

fn main() -> Result<()> {
    match Cli::parse().cmd {
        Cmd::Sim(a) => sim_cmd::run(a),
        Cmd::Demo(a) => demo::run(a),
    }
}
