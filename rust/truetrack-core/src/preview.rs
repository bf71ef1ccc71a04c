//! Terrain preview: the rear wheel on each side later crosses the ground the
//! front wheel already measured ([`crate::config::PreviewConfig`]).
//!
//! Each side's leading wheel writes its height, where it is, into the
//! side's memory ([`TerrainMemory`], by distance travelled); anchored, that
//! height is the recorded ground under the trailing wheel plus the exact
//! kinematic height difference of the two. The trailing wheel takes the
//! slope of the ground it is about to cross, after the drives' lead time:
//! a centred least-squares fit over the baseline (or the step, if longer),
//! with neither the lag nor the smoothing of differencing its own height.
//! It works in reverse as well: then the rear wheel leads.

pub use crate::terrain_memory::{seed_plane, TerrainMemory, CELLS, DIRECT_CELLS, SEED_OBSTACLE_M};

use crate::compensation::clamp_sym;
use crate::config::{ControllerConfig, PreviewConfig};
use crate::geometry::WHEELS;

/// Front and rear wheel index of each side: left, right.
pub(crate) const SIDES: [(usize, usize); 2] = [(0, 2), (1, 3)];

/// A side's leading and trailing wheel for the direction of travel (the
/// rear wheel leads in reverse); None at standstill.
pub(crate) fn lead_trail(side: usize, base: &[f64; WHEELS]) -> Option<(usize, usize)> {
    let (f, r) = SIDES[side];
    match base[f] {
        v if v > 0.0 => Some((f, r)),
        v if v < 0.0 => Some((r, f)),
        _ => None,
    }
}

/// The preview's state: each side's memory and odometry.
#[derive(Debug, Clone)]
pub struct Preview {
    /// Each side's recorded ground.
    pub(crate) memory: [TerrainMemory; 2],
    /// Each side's distance travelled, m.
    pub(crate) odometry_m: [f64; 2],
}

impl Preview {
    /// Memories of `cell_m` cells, at zero distance.
    pub fn new(cell_m: f64) -> Self {
        Self {
            memory: [TerrainMemory::new(cell_m), TerrainMemory::new(cell_m)],
            odometry_m: [0.0; 2],
        }
    }

    /// Forget the recorded ground (the odometry goes on).
    pub fn clear(&mut self) {
        for m in self.memory.iter_mut() {
            m.clear();
        }
    }

    /// Each side's distance travelled, m.
    pub fn odometry_m(&self) -> [f64; 2] {
        self.odometry_m
    }

    /// Advance each side's odometry by its pivot speed (m/s) over `dt`.
    pub fn advance(&mut self, pivot: [f64; 2], dt: f64) {
        for side in 0..2 {
            self.odometry_m[side] += pivot[side] * dt;
        }
    }

    /// Record the leading wheels' heights and take the trailing wheels'
    /// slopes into `used` (marked in `previewed`): `base` the wheels' base
    /// speeds, `pivot` the sides' speeds (m/s), `ax` and `axr` the wheels'
    /// along-track offsets (m) and their rates (m/s), `track` the tracked
    /// heights (m), `dt` the step (s). Returns whether any wheel was
    /// previewed.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    pub fn apply(
        &mut self,
        cfg: &ControllerConfig,
        tan_max: f64,
        base: &[f64; WHEELS],
        pivot: [f64; 2],
        ax: &[f64; WHEELS],
        axr: &[f64; WHEELS],
        track: &[f64; WHEELS],
        dt: f64,
        used: &mut [f64; WHEELS],
        previewed: &mut [bool; WHEELS],
    ) -> bool {
        let preview: PreviewConfig = cfg.preview;
        let mut any = false;
        // The two sides' memories are independent: each phase runs for
        // both before the next, so that their chains of reads, writes
        // and fits overlap (the arithmetic is that of one side alone).
        let sides = [lead_trail(0, base), lead_trail(1, base)];
        let mut z = [0.0; 2];
        for side in 0..2 {
            let Some((lead, trail)) = sides[side] else {
                continue;
            };
            // The leading wheel's height, where it is now: anchored to
            // the recorded ground under the trailing wheel (plus the
            // exact height difference of the two wheels) when known.
            if preview.anchor && self.memory[side].is_empty() {
                self.seed(cfg, side, lead, trail, ax, track);
            }
            z[side] = if preview.anchor {
                self.memory[side]
                    .read(self.odometry_m[side] + ax[trail])
                    .map_or(track[lead], |m| m + track[lead] - track[trail])
            } else {
                track[lead]
            };
        }
        for side in 0..2 {
            if let Some((lead, _)) = sides[side] {
                self.memory[side].write(self.odometry_m[side] + ax[lead], z[side]);
            }
        }
        for side in 0..2 {
            let Some((_, trail)) = sides[side] else {
                continue;
            };
            // The slope under the trailing wheel over the next step,
            // after the drives' lead time: a centred fit over the
            // baseline (or the step, if longer).
            let v = pivot[side] + axr[trail];
            let x_mid = self.odometry_m[side] + ax[trail] + v * (preview.lead_s + 0.5 * dt);
            let half = (0.5 * preview.baseline_m).max((0.5 * v * dt).abs());
            if let Some(sx) = self.memory[side].slope(x_mid, half) {
                used[trail] = clamp_sym(sx, tan_max);
                previewed[trail] = true;
                any = true;
            }
        }
        any
    }

    /// Start a side's memory, so that anchoring holds from the first step
    /// (also for a rover that starts on a ramp or on an obstacle): the
    /// ground is the plane [`seed_plane`] finds, from a little behind the
    /// trailing wheel (so that its first reads and slope fits find ground)
    /// to the leading wheel. A wheel off that plane stands on an obstacle
    /// whose shape is unknown; it is written as a ramp to the wheel's
    /// height over the distance a wheel of radius r rolls to climb a step
    /// of that height, `sqrt(2 r p)` (on both sides of a trailing wheel,
    /// which may be on either flank).
    pub fn seed(
        &mut self,
        cfg: &ControllerConfig,
        side: usize,
        lead: usize,
        trail: usize,
        ax: &[f64; WHEELS],
        track: &[f64; WHEELS],
    ) {
        let odo = self.odometry_m[side];
        let (xt, xl) = (odo + ax[trail], odo + ax[lead]);
        let span = xl - xt;
        if span.abs() < 1e-6 {
            return;
        }
        let plane = seed_plane(ax, track, cfg.geometry.track_m);
        let dir = span.signum();
        let grad = (plane[lead] - plane[trail]) / span;
        let at = |x: f64| (x, plane[trail] + grad * (x - xt));
        let ramp = |i: usize| {
            let p = (track[i] - plane[i]).abs();
            // max then min, not clamp: clamp panics if the bounds cross (a
            // wheelbase under 6.7 cells), this takes the upper one.
            dir * (2.0 * cfg.geometry.wheel_radius_m * p)
                .sqrt()
                .max(2.0 * cfg.preview.cell_m)
                .min(0.3 * span.abs())
        };
        let x0 = xt - dir * (cfg.preview.baseline_m + 3.0 * cfg.preview.cell_m);
        let mut pts = [(0.0, 0.0); 6];
        let mut n = 0;
        let mut push = |p: (f64, f64)| {
            pts[n] = p;
            n += 1;
        };
        if track[trail] == plane[trail] {
            push(at(x0));
            push((xt, track[trail]));
        } else {
            let r = ramp(trail);
            push(at(x0 - r));
            push(at(xt - r));
            push((xt, track[trail]));
            push(at(xt + r));
        }
        if track[lead] != plane[lead] {
            push(at(xl - ramp(lead)));
        }
        push((xl, track[lead]));
        for w in pts[..n].windows(2) {
            self.memory[side].write_line(w[0], w[1]);
        }
    }
}
