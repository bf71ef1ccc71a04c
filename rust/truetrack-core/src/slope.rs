//! Each wheel's path slope and each side's progress: the slope of the
//! ground under a wheel is its vertical velocity over its speed along x,
//! and that speed comes from the wheels' own surface speeds (measured, or
//! from the drive model), not from the commanded `v_d`: the paper's
//! assumption 3 (the rover moves at `v_d`) is what makes eq. 5 converge
//! only over several steps, since an under-compensated wheel climbs slower
//! and so measures a smaller `vz`.

use crate::avx::Avx;
use crate::compensation::clamp_sym;
use crate::geometry::WHEELS;

/// Path slope `vz / g` per wheel, clamped to `±tan_max`, and 0 where the
/// wheel barely moves along x (|g| ≤ 1 µm/s). When every wheel moves, the
/// usual case, the same arithmetic as [`path_slopes_each`] without its
/// selects.
#[inline(always)]
fn path_slopes(vz: &[f64; WHEELS], g: &[f64; WHEELS], tan_max: f64) -> [f64; WHEELS] {
    // `&`, not `&&`: one test of all four, no branch per wheel.
    if (g[0].abs() > 1e-6) & (g[1].abs() > 1e-6) & (g[2].abs() > 1e-6) & (g[3].abs() > 1e-6) {
        return std::array::from_fn(|i| clamp_sym(vz[i] / g[i], tan_max));
    }
    path_slopes_each(vz, g, tan_max)
}

/// [`path_slopes`] for any wheels, moving or not. Branch-free, so the four
/// wheels go through the divisions side by side.
#[inline(always)]
fn path_slopes_each(vz: &[f64; WHEELS], g: &[f64; WHEELS], tan_max: f64) -> [f64; WHEELS] {
    let mut q = [0.0; WHEELS];
    for i in 0..WHEELS {
        let moving = g[i].abs() > 1e-6;
        let s = clamp_sym(vz[i] / select(moving, g[i], 1.0), tan_max);
        q[i] = select(moving, s, 0.0);
    }
    q
}

/// `if c { a } else { b }` without a branch, so that the wheels' lanes
/// stay side by side in vector registers.
#[inline(always)]
fn select(c: bool, a: f64, b: f64) -> f64 {
    let m = (c as u64).wrapping_neg();
    f64::from_bits((a.to_bits() & m) | (b.to_bits() & !m))
}

/// `1 / sqrt(1 + s²)` per wheel for the path slope `s` that
/// [`path_slopes`] gives, without its division: `|g| / sqrt(g² + vz²)`
/// where the slope is within `±tan_max`, `cos_max` (`1 / sqrt(1 +
/// tan_max²)`) where it is clamped, and 1 where the wheel barely moves.
/// A wheel of surface speed `w` then moves along x at `w` times this.
/// When every wheel moves within the clamp, the usual case, the same
/// arithmetic as [`path_cos_each`] without its selects.
#[inline(always)]
fn path_cos(vz: &[f64; WHEELS], g: &[f64; WHEELS], tan_max: f64, cos_max: f64) -> [f64; WHEELS] {
    path_cos_plain(vz, g, tan_max).unwrap_or_else(|| path_cos_each(vz, g, tan_max, cos_max))
}

/// [`path_cos`] where every wheel moves within the clamp, the usual case,
/// else None.
#[inline(always)]
fn path_cos_plain(vz: &[f64; WHEELS], g: &[f64; WHEELS], tan_max: f64) -> Option<[f64; WHEELS]> {
    let mut plain = true;
    for i in 0..WHEELS {
        let ga = g[i].abs();
        // As in `path_cos_each`: NaN counts as not clamped.
        let clamped = vz[i].abs() > tan_max * ga;
        // `&`, not `&&`: one test of all four, no branch per wheel.
        plain &= (ga > 1e-6) & !clamped;
    }
    plain.then(|| std::array::from_fn(|i| g[i].abs() / (g[i] * g[i] + vz[i] * vz[i]).sqrt()))
}

/// [`path_cos`] for any wheels, moving or not, clamped or not.
/// Branch-free: the four wheels' roots and divisions side by side.
#[inline(always)]
fn path_cos_each(
    vz: &[f64; WHEELS],
    g: &[f64; WHEELS],
    tan_max: f64,
    cos_max: f64,
) -> [f64; WHEELS] {
    let mut c = [0.0; WHEELS];
    for i in 0..WHEELS {
        let ga = g[i].abs();
        let moving = ga > 1e-6;
        let clamped = vz[i].abs() > tan_max * ga;
        let num = select(moving, select(clamped, cos_max, ga), 1.0);
        let d2 = select(moving & !clamped, g[i] * g[i] + vz[i] * vz[i], 1.0);
        c[i] = num / d2.sqrt();
    }
    c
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
    #[inline(always)]
    pub(crate) fn pivot_speeds(
        &mut self,
        vz: &[f64; WHEELS],
        axr: &[f64; WHEELS],
        mean: &[f64; 12],
        wheel_speed: [f64; WHEELS],
        avx: Option<Avx>,
        s: &mut [f64; WHEELS],
    ) -> [f64; 2] {
        // All four wheels at once (FL, FR, RL, RR; side = index & 1): the
        // arithmetic of each wheel is exactly that of one wheel alone.
        let t = self.tan_max;
        // The wheels' speeds over the derivative's window, the same window
        // the vertical velocities come from (see the doc above).
        let w: [f64; WHEELS] = std::array::from_fn(|i| mean[2 * WHEELS + i]);
        let swing = [0.5 * (axr[0] + axr[2]), 0.5 * (axr[1] + axr[3])];
        let mut p = [0.0; 2];
        for k in 0..2 {
            p[k] = match self.last[k] {
                Some(p) => p,
                None => 0.5 * (w[k] + w[k + 2]) - swing[k],
            };
        }
        // The rounds: the AVX copy's kernel where they take their usual
        // case, else the portable ones; then the pivot's speed now, for the
        // odometry, from the newest speeds.
        let kernel = avx.and_then(|a| a.pivot_rounds(vz, axr, &w, &wheel_speed, p, swing, t));
        let (p, g, now) = kernel.unwrap_or_else(|| {
            let cos_max = self.cos_max;
            let ground =
                |p: [f64; 2]| -> [f64; WHEELS] { std::array::from_fn(|i| p[i & 1] + axr[i]) };
            let side_speed = |w: &[f64; WHEELS], c: &[f64; WHEELS]| -> [f64; 2] {
                std::array::from_fn(|k| 0.5 * (w[k] * c[k] + w[k + 2] * c[k + 2]) - swing[k])
            };
            for _ in 0..2 {
                let c = path_cos(vz, &ground(p), t, cos_max);
                p = side_speed(&w, &c);
            }
            let g = ground(p);
            (
                p,
                g,
                side_speed(&wheel_speed, &path_cos(vz, &g, t, cos_max)),
            )
        });
        *s = path_slopes(vz, &g, t);
        self.last = [Some(p[0]), Some(p[1])];
        now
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

#[cfg(test)]
mod tests {
    use super::*;

    /// The usual case's shortcuts give what the general paths give, to the
    /// bit, over wheels that move, stand, climb within the clamp and past
    /// it, in both directions.
    #[test]
    fn the_shortcuts_are_the_general_paths() {
        let tan_max: f64 = 1.0;
        let cos_max = 1.0 / (1.0 + tan_max * tan_max).sqrt();
        let mut u = 0x853c_49e6_748f_ea9bu64;
        let mut next = || {
            u ^= u << 13;
            u ^= u >> 7;
            u ^= u << 17;
            (u >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        let (mut plain, mut mixed) = (0, 0);
        for k in 0..20_000 {
            let g: [f64; WHEELS] = std::array::from_fn(|_| match k % 5 {
                0 => 1e-7 * next(),
                _ => 0.4 * next(),
            });
            let vz: [f64; WHEELS] = std::array::from_fn(|_| 0.3 * next());
            let all_within =
                (0..WHEELS).all(|i| g[i].abs() > 1e-6 && vz[i].abs() <= tan_max * g[i].abs());
            if all_within {
                plain += 1;
            } else {
                mixed += 1;
            }
            let bits = |a: [f64; WHEELS]| a.map(f64::to_bits);
            assert_eq!(
                bits(path_slopes(&vz, &g, tan_max)),
                bits(path_slopes_each(&vz, &g, tan_max)),
                "slopes at {vz:?} / {g:?}"
            );
            assert_eq!(
                bits(path_cos(&vz, &g, tan_max, cos_max)),
                bits(path_cos_each(&vz, &g, tan_max, cos_max)),
                "cosines at {vz:?} / {g:?}"
            );
        }
        // Both paths were taken, many times.
        assert!(plain > 1000 && mixed > 1000, "{plain} plain, {mixed} mixed");
    }

    /// Where this CPU has AVX, the pivot speeds' kernel gives the portable
    /// rounds' bits (the speeds now, the slopes and the warm start), from
    /// a cold start and a warm one, on slopes within the clamp and past
    /// it and wheels that barely move (where the kernel leaves the step to
    /// the portable rounds).
    #[test]
    fn the_pivots_avx_kernel_is_the_portable_rounds() {
        let Some(avx) = crate::avx::Avx::detect() else {
            return;
        };
        let mut rng = crate::test_rng::XorShift(0x9e37_79b9_7f4a_7c15);
        let mut next = move || rng.unit() - 0.5;
        let (mut plain, mut other) = (0, 0);
        for k in 0..50_000 {
            let tan_max = [1.0, 0.4, f64::INFINITY][k % 3];
            let mut a = Progress::new(tan_max);
            if k % 4 != 0 {
                a.last = [Some(0.3 * next()), Some(0.3 * next())];
            }
            let mut b = a.clone();
            let speed = if k % 11 == 0 { 1e-7 } else { 0.4 };
            let vz: [f64; WHEELS] = std::array::from_fn(|_| 0.2 * next());
            let axr: [f64; WHEELS] = std::array::from_fn(|_| 0.05 * next());
            let mut mean = [0.0; 12];
            for m in mean.iter_mut() {
                *m = speed * next();
            }
            let now: [f64; WHEELS] = std::array::from_fn(|_| speed * next());
            // Whether the kernel takes this case, from the rounds' start.
            let w: [f64; WHEELS] = std::array::from_fn(|i| mean[2 * WHEELS + i]);
            let swing = [0.5 * (axr[0] + axr[2]), 0.5 * (axr[1] + axr[3])];
            let p0 = [0, 1].map(|s| a.last[s].unwrap_or(0.5 * (w[s] + w[s + 2]) - swing[s]));
            if avx
                .pivot_rounds(&vz, &axr, &w, &now, p0, swing, tan_max)
                .is_some()
            {
                plain += 1;
            } else {
                other += 1;
            }
            let (mut sa, mut sb) = ([0.0; WHEELS], [0.0; WHEELS]);
            let pa = a.pivot_speeds(&vz, &axr, &mean, now, Some(avx), &mut sa);
            let pb = b.pivot_speeds(&vz, &axr, &mean, now, None, &mut sb);
            let bits = |x: &[f64]| x.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&pa), bits(&pb), "speeds now, case {k}");
            assert_eq!(bits(&sa), bits(&sb), "slopes, case {k}");
            let last = |p: &Progress| p.last.map(|l| l.map(f64::to_bits));
            assert_eq!(last(&a), last(&b), "warm start, case {k}");
        }
        // Both the kernel's case and the others, many times.
        assert!(plain > 5_000 && other > 5_000, "{plain} {other}");
    }
}
