//! The arm measured while the rover drives: each straight stretch that
//! crosses an obstacle under one side, with level ground under the other,
//! is registered as `truetrack calibrate` registers a log's ([`super::arm`]),
//! from the steps a running daemon (or a replay) makes, in bounded memory.
//!
//! A stretch is cut into windows of [`WINDOW_S`]: each obstacle's segment
//! of it ([`arm::segments`]) that ends inside a window is tried there, and
//! the segment the window's end cuts goes on into the next with at least
//! the window's last [`KEEP_S`], so a crossing that takes less than
//! `WINDOW_S - KEEP_S` is never cut in two however long the rover drives
//! straight, and memory stays within a window. The daemon runs it on a thread of its own, off the real-time
//! path (`daemon::watch`), and says what each crossing gave as it is found
//! and what they give together when it stops.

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
    /// The step, its yaw as the IMU measured it (wrapped; its stretch is
    /// not used: the watch holds one stretch at a time).
    pub step: DriveStep,
}

/// A window's length, s.
pub const WINDOW_S: f64 = 90.0;

/// What a window hands to the next at least, s: the next one is full
/// this much later. A crossing of up to `WINDOW_S - KEEP_S` (60 s: a
/// wheelbase, the obstacle and the margins at 2 cm/s) is never cut.
pub const KEEP_S: f64 = 30.0;

/// The online estimate's state.
#[derive(Debug, Clone)]
pub struct ArmWatch {
    geometry: Geometry,
    /// The last yaw seen, as measured and unwrapped, rad.
    yaw: Option<(f64, f64)>,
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
            steps: Vec::new(),
            utimes: Vec::new(),
            crossings: Vec::new(),
            closest: None,
        }
    }

    /// One step the controller ran. Returns the crossings it completes (a
    /// turn, a stop or reversing ends a stretch; a full window hands over
    /// the crossings it holds whole).
    pub fn step(&mut self, o: &Observation) -> Vec<Crossing> {
        let turned = arm::unwrap_yaw(&mut self.yaw, o.step.yaw);
        if !(o.forward > 0.0 && o.yaw_rate.abs() <= TURNING) {
            return self.end();
        }
        self.steps.push(DriveStep {
            yaw: turned,
            ..o.step
        });
        self.utimes.push(o.utime);
        if ((o.utime - self.utimes[0]) as f64) < WINDOW_S * 1e6 {
            return Vec::new();
        }
        // A full window: the segments that end inside it are crossings
        // (or not); the one its end cuts, and the last KEEP_S, go on.
        let since = |s: f64| {
            self.utimes
                .partition_point(|&u| u < o.utime - (s * 1e6) as i64)
        };
        let (mut keep, at_least) = (since(KEEP_S), since(WINDOW_S - KEEP_S));
        let mut closed = Vec::new();
        for seg in arm::segments(&self.geometry, &self.steps) {
            if seg.open {
                keep = keep.min(seg.steps.start);
            } else {
                closed.push(seg.steps);
            }
        }
        // The next window is full KEEP_S from now: a segment open for
        // longer than the rest (rough ground under both sides, or a
        // crawl) is cut. A closed one is never tried twice.
        keep = keep.max(at_least).max(closed.last().map_or(0, |c| c.end));
        let before = self.crossings.len();
        for part in closed {
            self.try_part(part);
        }
        self.steps.drain(..keep);
        self.utimes.drain(..keep);
        self.crossings[before..].to_vec()
    }

    /// The stretch ended without a step (the controller stopped, reset or
    /// held its command): returns the crossings it completes.
    pub fn end(&mut self) -> Vec<Crossing> {
        let before = self.crossings.len();
        let (g, steps) = (&self.geometry, &self.steps);
        arm::crossings_in(g, steps, &mut self.crossings, &mut self.closest);
        self.clear();
        self.crossings[before..].to_vec()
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

    fn try_part(&mut self, part: std::ops::Range<usize>) {
        if part.len() < MIN_STEPS {
            return;
        }
        match arm::crossing(&self.geometry, &self.steps[part]) {
            Ok(c) => self.crossings.push(c),
            Err(e) => self.closest = Some(arm::closer(self.closest.take(), e)),
        }
    }

    fn clear(&mut self) {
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

/// Whether `est` is worth configuring in place of `configured_m`: within
/// `arm_se` of itself (a share) and more than three standard errors from
/// it.
pub fn worth_configuring(est: &ArmEstimate, configured_m: f64, arm_se: f64) -> bool {
    est.arm_se_m <= arm_se * est.arm_m && (est.arm_m - configured_m).abs() > 3.0 * est.arm_se_m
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
    if worth_configuring(est, configured_m, arm_se) {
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
    use crate::calibrate::arm::tests::{drive, drive_on, ramp, LEVEL};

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

    /// Two obstacles, under each side in turn, in one straight drive that
    /// starts after a window's worth of level driving: the watch finds
    /// both, as the log's estimate does.
    #[test]
    fn each_sides_obstacle_in_one_long_drive() {
        let g = Geometry::ORYX2;
        let (left, right) = (ramp(3.0), ramp(1.0));
        let crossing = drive_on(0.32, [&left, &right], 900, 0);
        let n = 1700;
        let mut steps = vec![crossing[0]; n];
        for (k, s) in steps.iter_mut().enumerate() {
            s.odometry_m = [0.005 * k as f64 - 0.005 * n as f64; 2];
        }
        steps.extend(crossing);
        let offline = arm::estimate(&g, &steps).unwrap();
        let mut w = ArmWatch::new(g);
        for o in observations(&steps, 0, 50_000) {
            w.step(&o);
        }
        let online = w.finish().unwrap();
        assert_eq!(online.crossings.len(), 2, "{online:?}");
        for (a, b) in online.crossings.iter().zip(&offline.crossings) {
            assert_eq!(a.side, b.side);
            assert!((a.arm_m - b.arm_m).abs() < 1e-4, "{online:?} {offline:?}");
        }
    }

    /// Level ground gives no crossing, and no line.
    #[test]
    fn level_ground_gives_none() {
        let g = Geometry::ORYX2;
        let mut w = ArmWatch::new(g);
        let steps = vec![LEVEL; 5000];
        for o in observations(&steps, 0, 50_000) {
            assert!(w.step(&o).is_empty());
        }
        assert!(w.crossings().is_empty());
        assert!(matches!(w.finish(), Err(ArmError::NoObstacle { .. })));
    }
}
