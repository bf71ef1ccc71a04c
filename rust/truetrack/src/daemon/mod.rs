//! The rover-side daemon (`truetrack run`), its replay, and the sim node.

pub mod arrival;
pub mod config;
pub mod io;
pub mod os;
pub mod replay;
pub mod rt;
pub mod simnode;
pub mod supervisor;
pub mod watch;
