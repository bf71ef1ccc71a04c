//! The arm measured while the rover drives: each straight stretch that
//! crosses an obstacle under one side, with level ground under the other,
//! is registered as `truetrack calibrate` registers a log's ([`super::arm`]),
//! from the steps a running daemon (or a replay) makes, in bounded memory.
//!
//! A stretch is cut into windows of [`WINDOW_S`]: a window that gives no
//! crossing keeps its last [`KEEP_S`] for the next, so an obstacle crossed
//! within that time is never cut in two however long the rover drives
//! straight. The daemon runs it on a thread of its own, off the real-time
//! path (`daemon::watch`), and says what each crossing gave as it is found
//! and what they give together when it stops.

use truetrack_core::heading::wrap;
use truetrack_core::Geometry;

use super::arm::{self, ArmError, ArmEstimate, Crossing, DriveStep, MIN_STEPS, TURNING};

/// What one controller step shows of the drive.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Observation {
    /// The sample's time, µs.
    pub utime: i64,
    /// The commanded forward speed, m/s.
    pub forward: f64,
    /// The commanded yaw rate, rad/s.
    pub yaw_rate: f64,
    /// The step, its yaw as the IMU measured it (wrapped) and its stretch
    /// not yet known (the watch numbers them).
    pub step: DriveStep,
}

/// A window's length, s: longer than any crossing (a wheelbase and the
/// obstacle at a crawl) by [`KEEP_S`].
pub const WINDOW_S: f64 = 90.0;

/// What a window that gave no crossing hands to the next, s: the longest
/// crossing that is never cut in two (at 0.05 m/s, 1.5 m of travel).
pub const KEEP_S: f64 = 30.0;

/// The online estimate's state.
#[derive(Debug, Clone)]
pub struct ArmWatch {
    geometry: Geometry,
    /// The last yaw seen, as measured and unwrapped, rad.
    yaw: Option<(f64, f64)>,
    stretch: u32,
    /// The current window's steps and their times (µs).
    steps: Vec<DriveStep>,
    utimes: Vec<i64>,
    crossings: Vec<Crossing>,
    closest: Option<ArmError>,
}

impl ArmWatch {
    /// A watch over a rover of the config's geometry `g`.
    pub fn new(g: Geometry) -> Self {
        Self {
            geometry: g,
            yaw: None,
            stretch: 0,
            steps: Vec::new(),
            utimes: Vec::new(),
            crossings: Vec::new(),
            closest: None,
        }
    }

    /// One step the controller ran. Returns the crossing it completes, if
    /// any (a turn, a stop or reversing ends a stretch; so does a full
    /// window).
    pub fn step(&mut self, o: &Observation) -> Option<Crossing> {
        // The yaw, unwrapped (a turn through ±π keeps counting).
        let yaw = o.step.yaw;
        let (last, turned) = self.yaw.unwrap_or((yaw, yaw));
        let turned = turned + wrap(yaw - last);
        self.yaw = Some((yaw, turned));
        if !(o.forward > 0.0 && o.yaw_rate.abs() <= TURNING) {
            return self.end();
        }
        self.steps.push(DriveStep {
            yaw: turned,
            stretch: self.stretch,
            ..o.step
        });
        self.utimes.push(o.utime);
        if ((o.utime - self.utimes[0]) as f64) < WINDOW_S * 1e6 {
            return None;
        }
        match self.try_window() {
            Some(c) => {
                self.clear();
                Some(c)
            }
            None => {
                let from = o.utime - (KEEP_S * 1e6) as i64;
                let k = self.utimes.partition_point(|&u| u < from);
                self.steps.drain(..k);
                self.utimes.drain(..k);
                None
            }
        }
    }

    /// The stretch ended without a step (the controller stopped, reset or
    /// held its command): returns the crossing it completes, if any.
    pub fn end(&mut self) -> Option<Crossing> {
        let c = self.try_window();
        self.clear();
        c
    }

    /// The crossings found so far.
    pub fn crossings(&self) -> &[Crossing] {
        &self.crossings
    }

    /// The arm from every crossing, the open stretch's included.
    pub fn finish(mut self) -> Result<ArmEstimate, ArmError> {
        self.end();
        arm::combine(self.crossings, self.closest)
    }

    fn try_window(&mut self) -> Option<Crossing> {
        if self.steps.len() < MIN_STEPS {
            return None;
        }
        match arm::crossing(&self.geometry, &self.steps) {
            Ok(c) => {
                self.crossings.push(c);
                Some(c)
            }
            Err(e) => {
                self.closest = Some(arm::closer(self.closest.take(), e));
                None
            }
        }
    }

    fn clear(&mut self) {
        if !self.steps.is_empty() {
            self.stretch += 1;
        }
        self.steps.clear();
        self.utimes.clear();
    }
}

/// The side's name.
fn side_name(side: usize) -> &'static str {
    ["left", "right"][side]
}

/// A crossing as it is found, for the daemon's log.
pub fn crossing_line(c: &Crossing, configured_m: f64) -> String {
    format!(
        "the arm over an obstacle under the {} side ({:.3} m of relief): {:.4} m ± {:.4} \
         (configured {configured_m:.4} m)",
        side_name(c.side),
        c.relief_m,
        c.arm_m,
        c.arm_se_m()
    )
}

/// What the crossings give together, for the daemon's log at its stop.
/// The config line is offered when the estimate is
/// within `arm_se` of itself (a share) and more than three standard
/// errors from the config's.
pub fn summary_line(est: &ArmEstimate, configured_m: f64, arm_se: f64) -> String {
    let n = est.crossings.len();
    let mut line = format!(
        "the arm measured over {n} crossing{}: {:.4} m ± {:.4} (configured {configured_m:.4} m, \
         {:+.1} %)",
        if n == 1 { "" } else { "s" },
        est.arm_m,
        est.arm_se_m,
        100.0 * (est.arm_m / configured_m - 1.0)
    );
    if est.arm_se_m <= arm_se * est.arm_m && (est.arm_m - configured_m).abs() > 3.0 * est.arm_se_m {
        line += &format!(
            "; `arm_m = {:.4}` in [controller.geometry] takes it (a tape measure decides if the \
             two disagree: wheels that slip over the obstacle read it short)",
            est.arm_m
        );
    }
    line
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::calibrate::arm::tests::{drive, LEVEL};

    /// The observations of a drive's steps, `dt` apart from `t0` (µs).
    fn observations(steps: &[DriveStep], t0: i64, dt: i64) -> Vec<Observation> {
        steps
            .iter()
            .enumerate()
            .map(|(k, s)| Observation {
                utime: t0 + k as i64 * dt,
                forward: 0.1,
                yaw_rate: 0.0,
                step: *s,
            })
            .collect()
    }

    /// Online, a stretch gives what the log's estimate gives, bit for bit;
    /// a turn ends it, and a second crossing combines with the first.
    #[test]
    fn online_is_the_logs_estimate() {
        let g = Geometry::ORYX2;
        let steps = drive(0.32, 1, 0);
        let offline = arm::estimate(&g, &steps).unwrap();
        let mut w = ArmWatch::new(g);
        let mut found = Vec::new();
        for o in observations(&steps, 0, 50_000) {
            found.extend(w.step(&o));
        }
        assert!(found.is_empty(), "a crossing before the stretch ended");
        let mut turn = observations(&steps[..1], 21_000_000, 50_000)[0];
        turn.yaw_rate = 0.3;
        found.extend(w.step(&turn));
        assert_eq!(found, offline.crossings);
        let second = drive(0.32, 0, 1);
        for o in observations(&second, 22_000_000, 50_000) {
            found.extend(w.step(&o));
        }
        let both = w.finish().unwrap();
        let mut log = steps;
        log.extend(second);
        assert_eq!(both, arm::estimate(&g, &log).unwrap());
        assert_eq!(both.crossings.len(), 2);
    }

    /// However long the straight drive before it, a crossing is found
    /// once, with the arm the stretch alone gives; memory stays within a
    /// window.
    #[test]
    fn a_long_straight_drive_keeps_its_crossing_whole() {
        let g = Geometry::ORYX2;
        let alone = arm::estimate(&g, &drive(0.34, 1, 0)).unwrap().arm_m;
        // 20 Hz: the crossing (steps 150-340 of the drive carry the
        // relief) starts after 0 s to 200 s of level driving, which puts
        // it across a window's end for some of them.
        for lead_s in [0.0, 60.0, 82.0, 85.0, 88.0, 150.0, 200.0] {
            let n = (lead_s * 20.0) as usize;
            let crossing = drive(0.34, 1, 0);
            let mut steps = vec![crossing[0]; n];
            for (k, s) in steps.iter_mut().enumerate() {
                s.odometry_m = [0.005 * k as f64 - 0.005 * n as f64; 2];
            }
            steps.extend(crossing);
            let mut w = ArmWatch::new(g);
            let mut most = 0;
            for o in observations(&steps, 0, 50_000) {
                w.step(&o);
                most = most.max(w.steps.len());
            }
            let est = w.finish().unwrap();
            assert_eq!(est.crossings.len(), 1, "{lead_s} s: {est:?}");
            assert!((est.arm_m - 0.34).abs() < 2.5e-4, "{lead_s} s: {est:?}");
            assert!((est.arm_m - alone).abs() < 1e-4, "{lead_s} s: {est:?}");
            assert!(
                most as f64 <= WINDOW_S * 20.0 + 1.0,
                "{lead_s} s: {most} steps held"
            );
        }
    }

    /// Level ground gives no crossing, and no line.
    #[test]
    fn level_ground_gives_none() {
        let g = Geometry::ORYX2;
        let mut w = ArmWatch::new(g);
        let steps = vec![LEVEL; 5000];
        for o in observations(&steps, 0, 50_000) {
            assert!(w.step(&o).is_none());
        }
        assert!(w.crossings().is_empty());
        assert!(matches!(w.finish(), Err(ArmError::NoObstacle { .. })));
    }
}
