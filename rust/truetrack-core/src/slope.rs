//! Each wheel's path slope and each side's progress: the slope of the
//! ground under a wheel is its vertical velocity over its speed along x,
//! and that speed comes from the wheels' own surface speeds (measured, or
//! from the drive model), not from the commanded `v_d`: the paper's
//! assumption 3 (the rover moves at `v_d`) is what makes eq. 5 converge
//! only over several steps, since an under-compensated wheel climbs slower
//! and so measures a smaller `vz`.

use crate::geometry::WHEELS;

/// `[f(0), f(1)]`, written so that the compiler keeps the two lanes side by
/// side (one SIMD instruction for both sides' divisions and roots).
#[inline(always)]
fn lanes(f: impl Fn(usize) -> f64) -> [f64; 2] {
    [f(0), f(1)]
}

/// Path slope `vz / g` per lane, clamped to `±tan_max`, and 0 where the
/// wheel barely moves along x (|g| ≤ 1 µm/s). Branch-free, so both lanes
/// go through one division.
#[inline(always)]
fn path_slopes(vz: [f64; 2], g: [f64; 2], tan_max: f64) -> [f64; 2] {
    let moving = [g[0].abs() > 1e-6, g[1].abs() > 1e-6];
    let q = [
        vz[0] / if moving[0] { g[0] } else { 1.0 },
        vz[1] / if moving[1] { g[1] } else { 1.0 },
    ];
    lanes(|k| {
        if moving[k] {
            q[k].clamp(-tan_max, tan_max)
        } else {
            0.0
        }
    })
}

/// `1 / sqrt(1 + s²)` per lane for the path slope `s` that
/// [`path_slopes`] gives, without its division: `|g| / sqrt(g² + vz²)`
/// where the slope is within `±tan_max`, `cos_max` (`1 / sqrt(1 +
/// tan_max²)`) where it is clamped, and 1 where the wheel barely moves.
/// A wheel of surface speed `w` then moves along x at `w` times this.
#[inline(always)]
fn path_cos(vz: [f64; 2], g: [f64; 2], tan_max: f64, cos_max: f64) -> [f64; 2] {
    let mut num = [1.0; 2];
    let mut d2 = [1.0; 2];
    for k in 0..2 {
        let ga = g[k].abs();
        if ga > 1e-6 {
            if vz[k].abs() > tan_max * ga {
                num[k] = cos_max;
            } else {
                num[k] = ga;
                d2[k] = g[k] * g[k] + vz[k] * vz[k];
            }
        }
    }
    let d = [d2[0].sqrt(), d2[1].sqrt()];
    [num[0] / d[0], num[1] / d[1]]
}

/// Each side's progress: the pivots' speeds along x, warm-started from
/// the last step.
#[derive(Debug, Clone)]
pub struct Progress {
    tan_max: f64,
    /// `1 / sqrt(1 + tan_max²)`: the path's cosine at the slope clamp.
    cos_max: f64,
    /// Last pivot speed of each side over the derivative's window, m/s.
    last: [Option<f64>; 2],
}

impl Progress {
    /// Slopes clamped to `±tan_max`.
    pub fn new(tan_max: f64) -> Self {
        Self {
            tan_max,
            cos_max: 1.0 / (1.0 + tan_max * tan_max).sqrt(),
            last: [None; 2],
        }
    }

    /// Forget the warm start.
    pub fn reset(&mut self) {
        self.last = [None; 2];
    }

    /// The last pivot speed of `side` over the derivative's window, m/s.
    pub fn last(&self, side: usize) -> Option<f64> {
        self.last[side]
    }

    /// Each side's pivot speed along x, m/s (signed), and its wheels' path
    /// slopes (dz/dx) into `s`.
    ///
    /// Each wheel rolls along its path at its surface speed `w`, so over
    /// the ground it moves along x at `w / sqrt(1 + s²)`. Both wheels of a
    /// rocker are tied to one pivot; skid steer drags them to the mean of
    /// those speeds. The rocker's swing also moves each wheel fore and aft
    /// relative to the pivot, at `ȧx` (from the kinematic model), so wheel
    /// `i` moves at `p + ȧx_i` and its slope is `vz_i / (p + ȧx_i)`, with
    /// `p = mean(w / sqrt(1 + s²)) - mean(ȧx)`: a fixed point, warm-started
    /// from the last step.
    ///
    /// The vertical velocities are least-squares rates over the derivative's
    /// window, so the slopes divide them by the wheels' speeds over the same
    /// window (their means, `mean`), not by the newest ones. Dividing by the
    /// newest speed closes a loop within one step (a faster wheel measures a
    /// smaller slope and is slowed, and the prediction amplifies the
    /// alternation): on a 45° ramp the commands alternated from step to
    /// step, and on a 55° one by ±0.1 m/s. Returns the pivot's speed now
    /// (from the newest speeds), for the odometry; the window's pivot speed
    /// is kept for the anchor.
    pub fn pivot_speeds(
        &mut self,
        vz: &[f64; WHEELS],
        axr: &[f64; WHEELS],
        mean: &[f64; 12],
        wheel_speed: [f64; WHEELS],
        s: &mut [f64; WHEELS],
    ) -> [f64; 2] {
        // Both sides at once, lane by lane: two independent chains of
        // divisions and square roots overlap (the arithmetic of each side is
        // exactly that of one side alone).
        const F: [usize; 2] = [0, 1];
        const R: [usize; 2] = [2, 3];
        let t = self.tan_max;
        let pick = |a: &[f64; WHEELS], idx: [usize; 2]| [a[idx[0]], a[idx[1]]];
        let (vf, vr) = (pick(vz, F), pick(vz, R));
        let (af, ar) = (pick(axr, F), pick(axr, R));
        // The wheels' speeds over the derivative's window, the same window
        // the vertical velocities come from (see the doc above).
        let wf = [mean[2 * WHEELS], mean[2 * WHEELS + 1]];
        let wr = [mean[2 * WHEELS + 2], mean[2 * WHEELS + 3]];
        let swing = lanes(|k| 0.5 * (af[k] + ar[k]));
        let mut p = [0.0; 2];
        for k in 0..2 {
            p[k] = match self.last[k] {
                Some(p) => p,
                None => 0.5 * (wf[k] + wr[k]) - swing[k],
            };
        }
        let cos_max = self.cos_max;
        let cosines = |p: [f64; 2]| {
            (
                path_cos(vf, lanes(|k| p[k] + af[k]), t, cos_max),
                path_cos(vr, lanes(|k| p[k] + ar[k]), t, cos_max),
            )
        };
        for _ in 0..2 {
            let (cf, cr) = cosines(p);
            p = lanes(|k| 0.5 * (wf[k] * cf[k] + wr[k] * cr[k]) - swing[k]);
        }
        let sf = path_slopes(vf, lanes(|k| p[k] + af[k]), t);
        let sr = path_slopes(vr, lanes(|k| p[k] + ar[k]), t);
        for k in 0..2 {
            s[F[k]] = sf[k];
            s[R[k]] = sr[k];
            self.last[k] = Some(p[k]);
        }
        // The pivot's speed now, for the odometry: the newest speeds.
        let w = wheel_speed;
        let (cf, cr) = cosines(p);
        lanes(|k| 0.5 * (w[F[k]] * cf[k] + w[R[k]] * cr[k]) - swing[k])
    }
}

/// The paper's slopes (its assumption 3: every wheel moves along x at its
/// base speed) into `s`, and each side's speed: the base speeds.
pub fn paper_slopes(vz: &[f64; WHEELS], base: &[f64; WHEELS], s: &mut [f64; WHEELS]) -> [f64; 2] {
    for i in 0..WHEELS {
        s[i] = if base[i].abs() > 1e-9 {
            vz[i] / base[i]
        } else {
            0.0
        };
    }
    [base[0], base[1]]
}
