//! The `truetrack` binary's pieces, as a library so that tests and
//! benchmarks drive the same code: the daemon (`run`, `replay`,
//! `simnode`), the simulator front end and the demo.

pub mod calibrate;
pub mod daemon;
pub mod demo;
pub mod doctor;
pub mod export;
pub mod logs;
pub mod plot;
pub mod plot_log;
pub mod sim_cmd;
