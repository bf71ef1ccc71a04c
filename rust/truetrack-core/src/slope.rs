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

/// Bounds within which a wheel's speed along x is taken as
/// `(w |g| / d) sqrt d` with `d = g² + vz²` (see [`path_speeds`]): every
/// intermediate then stays a normal double, far from overflow, m/s.
pub(crate) const TAME_SPEED: f64 = 1e100;
/// The same for ground speeds and vertical velocities, m/s.
pub(crate) const TAME_RATE: f64 = 1e10;

/// Each wheel's speed along x, `w / sqrt(1 + s²)` for the path slope `s`
/// that [`path_slopes`] gives and a surface speed `w`, without the slope's
/// division: `w |g| / sqrt(g² + vz²)` where the slope is within
/// `±tan_max`, `w cos_max` (`cos_max = 1 / sqrt(1 + tan_max²)`) where it is
/// clamped, and `w` where the wheel barely moves.
///
/// Within the clamp it is computed as `(w |g| / d) · sqrt d`, `d = g² +
/// vz²`: the root and the division both start from `d` and run side by
/// side, where `w (|g| / sqrt d)` waits for the root before it divides
/// (about 13 cycles a round of the pivot speeds). The two differ by a
/// few ulps (at most 4, a unit test holds). Outside [`TAME_SPEED`] and [`TAME_RATE`] (where `w |g|` or
/// `d` could leave the normal range) it is `w (|g| / sqrt d)`.
/// When every wheel moves within the clamp and the bounds, the usual
/// case, the same arithmetic as [`path_speeds_each`] without its selects.
#[inline(always)]
fn path_speeds(
    w: &[f64; WHEELS],
    vz: &[f64; WHEELS],
    g: &[f64; WHEELS],
    tan_max: f64,
    cos_max: f64,
) -> [f64; WHEELS] {
    path_speeds_plain(w, vz, g, tan_max)
        .unwrap_or_else(|| path_speeds_each(w, vz, g, tan_max, cos_max))
}

/// Whether wheel `i` moves within the clamp and the bounds of
/// [`path_speeds`]' usual case (NaN counts as neither moving nor tame).
#[inline(always)]
fn plain_wheel(w: f64, vz: f64, g: f64, tan_max: f64) -> bool {
    let ga = g.abs();
    // NaN counts as not clamped, as in `path_speeds_each`.
    let clamped = vz.abs() > tan_max * ga;
    let tame = (ga <= TAME_RATE) & (vz.abs() <= TAME_RATE) & (w.abs() <= TAME_SPEED);
    (ga > 1e-6) & !clamped & tame
}

/// [`path_speeds`] where every wheel moves within the clamp and the
/// bounds, the usual case, else None.
#[inline(always)]
fn path_speeds_plain(
    w: &[f64; WHEELS],
    vz: &[f64; WHEELS],
    g: &[f64; WHEELS],
    tan_max: f64,
) -> Option<[f64; WHEELS]> {
    let mut plain = true;
    for i in 0..WHEELS {
        // `&`, not `&&`: one test of all four, no branch per wheel.
        plain &= plain_wheel(w[i], vz[i], g[i], tan_max);
    }
    plain.then(|| {
        std::array::from_fn(|i| {
            let d = g[i] * g[i] + vz[i] * vz[i];
            (w[i] * g[i].abs() / d) * d.sqrt()
        })
    })
}

/// [`path_speeds`] for any wheels, moving or not, clamped or not, tame or
/// not. Branch-free: the four wheels' roots and divisions side by side.
#[inline(always)]
fn path_speeds_each(
    w: &[f64; WHEELS],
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
        let d = g[i] * g[i] + vz[i] * vz[i];
        let root = d.sqrt();
        let plain = (w[i] * ga / d) * root;
        let wide = w[i] * (ga / root);
        let other = w[i] * select(moving, cos_max, 1.0);
        let within = select(plain_wheel(w[i], vz[i], g[i], tan_max), plain, wide);
        c[i] = select(moving & !clamped, within, other);
    }
    c
}

/// The pivot speeds' rounds' inputs ([`Progress::pivot_speeds`]).
#[derive(Debug, Clone, Copy)]
pub(crate) struct RoundsIn<'a> {
    /// The wheels' vertical velocities, m/s.
    pub vz: &'a [f64; WHEELS],
    /// The rates of the wheels' along-track offsets `ȧx`, m/s.
    pub axr: &'a [f64; WHEELS],
    /// The wheels' surface speeds over the derivative's window, m/s.
    pub w: &'a [f64; WHEELS],
    /// The wheels' newest surface speeds, m/s.
    pub now: &'a [f64; WHEELS],
    /// The sides' speeds the rounds start from, m/s.
    pub p: [f64; 2],
    /// Each side's mean `ȧx`, m/s.
    pub swing: [f64; 2],
    /// The slope clamp.
    pub tan_max: f64,
}

/// What the rounds give: the sides' speeds after two rounds (m/s), the
/// wheels' ground speeds then (m/s), and the sides' speeds now.
pub(crate) type Rounds = ([f64; 2], [f64; WHEELS], [f64; 2]);

/// The pivot speeds' rounds for any inputs, `cos_max` the path's cosine
/// at the clamp: two rounds from the warm start `p`, then the sides'
/// speeds from the newest wheel speeds `now`. Each side's round is `0.5 (w
/// c + w' c')` of its wheels' [`path_speeds`], less the swing, and the
/// ground speeds after a round are each wheel's half speed plus `ȧx -
/// swing`, plus its partner's half speed: the side's speed plus `ȧx` to
/// an ulp, with the swing off the rounds' chain.
#[inline(always)]
fn portable_rounds(input: &RoundsIn, cos_max: f64) -> Rounds {
    let RoundsIn {
        vz,
        axr,
        w,
        now,
        mut p,
        swing,
        tan_max,
    } = *input;
    let shifted: [f64; WHEELS] = std::array::from_fn(|i| axr[i] - swing[i & 1]);
    // Each side's speed `0.5 (w c + w' c') - swing`, from the wheels'.
    let side = |a: &[f64; WHEELS]| -> [f64; 2] {
        std::array::from_fn(|k| 0.5 * (a[k] + a[k + 2]) - swing[k])
    };
    let mut g: [f64; WHEELS] = std::array::from_fn(|i| p[i & 1] + axr[i]);
    for _ in 0..2 {
        let a = path_speeds(w, vz, &g, tan_max, cos_max);
        // Each wheel's ground speed `p + ȧx`, as `(h + (ȧx - swing)) + h'`
        // of its half speed and its partner's: the shift is added while
        // the partner's speed is still on its way.
        g = std::array::from_fn(|i| (0.5 * a[i] + shifted[i]) + 0.5 * a[i ^ 2]);
        p = side(&a);
    }
    let a_now = path_speeds(now, vz, &g, tan_max, cos_max);
    (p, g, side(&a_now))
}

/// [`portable_rounds`], out of line (and cold: the branch to it is
/// weighted rare).
#[cold]
#[inline(never)]
fn portable_rounds_out_of_line(input: &RoundsIn, cos_max: f64) -> Rounds {
    portable_rounds(input, cos_max)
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
        let input = RoundsIn {
            vz,
            axr,
            w: &w,
            now: &wheel_speed,
            p,
            swing,
            tan_max: t,
        };
        let kernel = avx.and_then(|a| a.pivot_rounds(&input));
        let (p, g, now) = match kernel {
            Some(k) => k,
            // Out of line beside the kernel, which takes nearly every
            // step: the copy with AVX stays small (a larger one left two of
            // its helpers out of line, 117 instructions a step).
            None if avx.is_some() => portable_rounds_out_of_line(&input, self.cos_max),
            None => portable_rounds(&input, self.cos_max),
        };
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
    /// it, in both directions, at tame speeds and past the bounds.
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
                1 if k % 3 == 0 => 1e12 * next(),
                _ => 0.4 * next(),
            });
            let vz: [f64; WHEELS] = std::array::from_fn(|_| 0.3 * next());
            let w: [f64; WHEELS] = std::array::from_fn(|_| match k % 7 {
                0 => 1e120 * next(),
                _ => 0.4 * next(),
            });
            let all_within = (0..WHEELS).all(|i| plain_wheel(w[i], vz[i], g[i], tan_max));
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
                bits(path_speeds(&w, &vz, &g, tan_max, cos_max)),
                bits(path_speeds_each(&w, &vz, &g, tan_max, cos_max)),
                "speeds at {w:?}, {vz:?} / {g:?}"
            );
        }
        // Both paths were taken, many times.
        assert!(plain > 1000 && mixed > 1000, "{plain} plain, {mixed} mixed");
    }

    /// Each wheel's speed along x is `w |g| / sqrt(g² + vz²)` within the
    /// clamp to a few ulps (the root and the division side by side), and
    /// exactly that product past the bounds, where infinite and huge
    /// values give what the plain formula gives, not NaN; `w cos_max` where
    /// clamped and `w` where the wheel barely moves, to the bit.
    #[test]
    fn path_speeds_are_the_speeds_along_x() {
        let tan_max: f64 = 0.8;
        let cos_max = 1.0 / (1.0 + tan_max * tan_max).sqrt();
        let mut rng = crate::test_rng::XorShift(0x2545_f491_4f6c_dd1d);
        let mut next = move || rng.unit() - 0.5;
        let formula = |w: f64, vz: f64, g: f64| w * (g.abs() / (g * g + vz * vz).sqrt());
        let mut worst: f64 = 0.0;
        for k in 0..100_000 {
            let scale = [1.0, 1e-3, 1e3, 1e9][k % 4];
            let g: [f64; WHEELS] = std::array::from_fn(|_| scale * next());
            let vz: [f64; WHEELS] = std::array::from_fn(|_| scale * next());
            let w: [f64; WHEELS] = std::array::from_fn(|_| next());
            let got = path_speeds(&w, &vz, &g, tan_max, cos_max);
            for i in 0..WHEELS {
                let ga = g[i].abs();
                if ga <= 1e-6 {
                    assert_eq!(got[i].to_bits(), w[i].to_bits(), "standing, case {k}");
                } else if vz[i].abs() > tan_max * ga {
                    assert_eq!(
                        got[i].to_bits(),
                        (w[i] * cos_max).to_bits(),
                        "clamped, case {k}"
                    );
                } else {
                    let want = formula(w[i], vz[i], g[i]);
                    let ulps = (got[i] - want).abs() / (want.abs() * f64::EPSILON);
                    worst = worst.max(ulps);
                }
            }
        }
        assert!(worst <= 4.0, "{worst} ulps");
        // Past the bounds: the plain formula's values, to the bit.
        let inf = f64::INFINITY;
        for (w, vz, g) in [
            (1e200, 0.1, 0.3),
            (inf, 0.1, 0.3),
            (0.3, 1e200, 1e300),
            (0.3, 0.0, 1e200),
            (0.3, 0.1, inf),
            (0.3, 1e11, 1e12),
        ] {
            let tan = f64::INFINITY;
            let got = path_speeds(&[w; WHEELS], &[vz; WHEELS], &[g; WHEELS], tan, 0.0);
            let want = formula(w, vz, g);
            assert!(
                got[0].to_bits() == want.to_bits() || (got[0].is_nan() && want.is_nan()),
                "{w:e} {vz:e} {g:e}: {:e}, the formula {want:e}",
                got[0]
            );
            assert!(!got[0].is_nan() || want.is_nan());
        }
    }

    /// Where this CPU has AVX, the pivot speeds' kernel gives the portable
    /// rounds' bits (the speeds now, the slopes and the warm start), from
    /// a cold start and a warm one, on slopes within the clamp and past
    /// it, wheels that barely move and speeds and vertical velocities past
    /// the usual case's bounds (where the kernel leaves the step to the
    /// portable rounds).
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
            // Wheels that barely move, and speeds past the bounds of
            // `path_speeds`' usual case (where the portable rounds take
            // the plain product, and so must the kernel's caller).
            let speed = match (k % 11, k % 7) {
                (0, _) => 1e-7,
                (5, _) => 1e120,
                // As fast as the ground speeds below, so that their
                // products show in the sums.
                (_, 3) => 3e10,
                _ => 0.4,
            };
            let rate = match (k % 13, k % 7) {
                (0, _) => 1e11,
                // Within the bound, beside ground speeds past it.
                (_, 3) => 1.5e10,
                _ => 0.2,
            };
            let vz: [f64; WHEELS] = std::array::from_fn(|_| rate * next());
            // Now and then swings fast enough to put the ground speeds past
            // the usual case's bounds.
            let swing_scale = if k % 7 == 3 { 6e10 } else { 0.05 };
            let axr: [f64; WHEELS] = std::array::from_fn(|_| swing_scale * next());
            let mut mean = [0.0; 12];
            for m in mean.iter_mut() {
                *m = speed * next();
            }
            let now: [f64; WHEELS] = std::array::from_fn(|_| speed * next());
            // Whether the kernel takes this case, from the rounds' start.
            let w: [f64; WHEELS] = std::array::from_fn(|i| mean[2 * WHEELS + i]);
            let swing = [0.5 * (axr[0] + axr[2]), 0.5 * (axr[1] + axr[3])];
            let p0 = [0, 1].map(|s| a.last[s].unwrap_or(0.5 * (w[s] + w[s + 2]) - swing[s]));
            let input = RoundsIn {
                vz: &vz,
                axr: &axr,
                w: &w,
                now: &now,
                p: p0,
                swing,
                tan_max,
            };
            if avx.pivot_rounds(&input).is_some() {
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
