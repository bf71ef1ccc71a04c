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

use crate::avx::Avx;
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

/// Which wheel leads on each side ([`lead_trail`]), known before the
/// preview and the anchor run, so that the usual case, both sides
/// driving the same way, is compiled with its wheels as constants.
pub(crate) trait Sides {
    /// [`lead_trail`] for the base speeds `base`.
    fn lead_trail(side: usize, base: &[f64; WHEELS]) -> Option<(usize, usize)>;
}

/// Both sides forward: the front wheels lead.
pub(crate) struct Forward;

/// Both sides in reverse: the rear wheels lead.
pub(crate) struct Reverse;

/// Any other case (turning on the spot, a side standing): each side's
/// from its base speed.
pub(crate) struct EachSide;

impl Sides for Forward {
    #[inline(always)]
    fn lead_trail(side: usize, _: &[f64; WHEELS]) -> Option<(usize, usize)> {
        Some(SIDES[side])
    }
}

impl Sides for Reverse {
    #[inline(always)]
    fn lead_trail(side: usize, _: &[f64; WHEELS]) -> Option<(usize, usize)> {
        let (f, r) = SIDES[side];
        Some((r, f))
    }
}

impl Sides for EachSide {
    #[inline(always)]
    fn lead_trail(side: usize, base: &[f64; WHEELS]) -> Option<(usize, usize)> {
        lead_trail(side, base)
    }
}

/// How the sides drive, for [`Sides`]: 1 both forward, -1 both in
/// reverse, 0 otherwise.
#[inline(always)]
pub(crate) fn travel(base: &[f64; WHEELS]) -> i8 {
    let (l, r) = (base[SIDES[0].0], base[SIDES[1].0]);
    if (l > 0.0) & (r > 0.0) {
        1
    } else if (l < 0.0) & (r < 0.0) {
        -1
    } else {
        0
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

    /// Advance each side's odometry by its pivot speed (m/s) over `dt`;
    /// returns it (m), for [`Self::apply`] (which then takes it from a
    /// register, not from memory just written).
    #[inline(always)]
    pub fn advance(&mut self, pivot: [f64; 2], dt: f64) -> [f64; 2] {
        for side in 0..2 {
            self.odometry_m[side] += pivot[side] * dt;
        }
        self.odometry_m
    }

    /// Record the leading wheels' heights and take the trailing wheels'
    /// slopes into `used` (marked in `previewed`): `base` the wheels' base
    /// speeds, `pivot` the sides' speeds (m/s), `odo` the odometry
    /// [`Self::advance`] returned (m), `ax` and `axr` the wheels'
    /// along-track offsets (m) and their rates (m/s), `track` the tracked
    /// heights (m), `dt` the step (s). Returns whether any wheel was
    /// previewed.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    pub(crate) fn apply<S: Sides>(
        &mut self,
        cfg: &ControllerConfig,
        tan_max: f64,
        base: &[f64; WHEELS],
        pivot: [f64; 2],
        odo: [f64; 2],
        ax: &[f64; WHEELS],
        axr: &[f64; WHEELS],
        track: &[f64; WHEELS],
        dt: f64,
        avx: Option<Avx>,
        used: &mut [f64; WHEELS],
        previewed: &mut [bool; WHEELS],
    ) -> bool {
        let preview: PreviewConfig = cfg.preview;
        // The two sides' memories are independent: each phase runs for
        // both before the next, so that their chains of reads, writes
        // and fits overlap (the arithmetic is that of one side alone).
        // Each side's call is written out, so that it is compiled with
        // its side (and, for [`Forward`] and [`Reverse`], its wheels) as
        // constants.
        let sides = [S::lead_trail(0, base), S::lead_trail(1, base)];
        let z = [
            self.lead_height(cfg, 0, sides[0], odo[0], ax, track, avx),
            self.lead_height(cfg, 1, sides[1], odo[1], ax, track, avx),
        ];
        for side in 0..2 {
            if let Some((lead, _)) = sides[side] {
                self.memory[side].write_with(odo[side] + ax[lead], z[side], avx);
            }
        }
        let fits = [
            self.trail_slope(&preview, 0, sides[0], pivot, odo[0], ax, axr, dt, avx),
            self.trail_slope(&preview, 1, sides[1], pivot, odo[1], ax, axr, dt, avx),
        ];
        let mut any = false;
        for side in 0..2 {
            if let (Some((_, trail)), Some(sx)) = (sides[side], fits[side]) {
                used[trail] = clamp_sym(sx, tan_max);
                previewed[trail] = true;
                any = true;
            }
        }
        any
    }

    /// The leading wheel's height on `side` (leading and trailing wheel
    /// `wheels`), where it is now: anchored to the recorded ground under
    /// the trailing wheel (plus the exact height difference of the two
    /// wheels) when known.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn lead_height(
        &mut self,
        cfg: &ControllerConfig,
        side: usize,
        wheels: Option<(usize, usize)>,
        odo: f64,
        ax: &[f64; WHEELS],
        track: &[f64; WHEELS],
        avx: Option<Avx>,
    ) -> f64 {
        let Some((lead, trail)) = wheels else {
            return 0.0;
        };
        if !cfg.preview.anchor {
            return track[lead];
        }
        if self.memory[side].is_empty() {
            self.seed(cfg, side, lead, trail, ax, track);
        }
        match self.memory[side].read_with(odo + ax[trail], avx) {
            Some(m) => m + track[lead] - track[trail],
            None => track[lead],
        }
    }

    /// The slope under the trailing wheel on `side` over the next step,
    /// after the drives' lead time: a centred fit over the baseline (or
    /// the step, if longer).
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn trail_slope(
        &self,
        preview: &PreviewConfig,
        side: usize,
        wheels: Option<(usize, usize)>,
        pivot: [f64; 2],
        odo: f64,
        ax: &[f64; WHEELS],
        axr: &[f64; WHEELS],
        dt: f64,
        avx: Option<Avx>,
    ) -> Option<f64> {
        let (_, trail) = wheels?;
        let v = pivot[side] + axr[trail];
        let x_mid = odo + ax[trail] + v * (preview.lead_s + 0.5 * dt);
        let half = (0.5 * preview.baseline_m).max((0.5 * v * dt).abs());
        self.memory[side].slope_with(x_mid, half, avx)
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
    #[cold]
    #[inline(never)]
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

#[cfg(test)]
mod tests {
    use super::*;

    /// The copy of the preview and the anchor that `travel` picks has each
    /// side's wheels exactly as `lead_trail` gives them, over base speeds
    /// of every sign, zeros, signed zeros and NaN included.
    #[test]
    fn the_copy_for_the_travel_has_the_same_wheels() {
        let speeds = [
            0.3,
            -0.3,
            1e-300,
            -1e-300,
            0.0,
            -0.0,
            f64::NAN,
            f64::INFINITY,
        ];
        let mut seen = [0; 3];
        for &l in &speeds {
            for &r in &speeds {
                for &rear in &[0.2, -0.2, 0.0] {
                    let base = [l, r, rear, rear];
                    let picked: [Option<(usize, usize)>; 2] = match travel(&base) {
                        1 => [Forward::lead_trail(0, &base), Forward::lead_trail(1, &base)],
                        -1 => [Reverse::lead_trail(0, &base), Reverse::lead_trail(1, &base)],
                        _ => [
                            EachSide::lead_trail(0, &base),
                            EachSide::lead_trail(1, &base),
                        ],
                    };
                    seen[(travel(&base) + 1) as usize] += 1;
                    assert_eq!(
                        picked,
                        [lead_trail(0, &base), lead_trail(1, &base)],
                        "{base:?}"
                    );
                }
            }
        }
        assert!(seen.iter().all(|&n| n > 0), "{seen:?}");
    }
}
