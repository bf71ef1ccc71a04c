//! Wheel-speed compensation (paper eq. 5) and its safe generalisation.
//!
//! Eq. 5, `v = sqrt((dh/dt)² + v_d²)`, is the speed along a slope whose
//! horizontal component is `v_d`: a wheel climbing at `vz` while moving
//! forward at `v_d` must roll its surface that fast. truetrack keeps that
//! form for every wheel but:
//! - signs it, `v = sign(b) sqrt(vz² + b²)`, for reverse;
//! - takes `b` per side from the drive command's yaw rate (skid steer);
//! - clamps `|vz| ≤ |b| tan(max_slope)`, which also makes `b = 0` give
//!   exactly 0: vertical motion alone never moves a wheel.

use crate::geometry::{Geometry, WHEELS};

/// Per-wheel base (uncompensated) surface speed for a skid-steer command,
/// m/s, FL, FR, RL, RR. `forward` in m/s, `yaw_rate` in rad/s (positive
/// counter-clockwise, so the right side runs faster).
#[inline]
pub fn base_speeds(g: &Geometry, forward: f64, yaw_rate: f64) -> [f64; WHEELS] {
    let half = 0.5 * yaw_rate * g.effective_track_m();
    let (l, r) = (forward - half, forward + half);
    [l, r, l, r]
}

/// Eq. 5, signed and slope-clamped. `vz` and `base` in m/s; `tan_max` is
/// `tan(max_slope)` (infinite for no clamp). Returns the speed and whether
/// the clamp acted.
#[inline(always)]
pub fn eq5(vz: f64, base: f64, tan_max: f64) -> (f64, bool) {
    // In selects, without a branch for `base = 0` (its root is computed
    // and not used), so that `eq5_each` runs four in a vector unit.
    let lim = base.abs() * tan_max;
    // Exactly `lim.copysign(vz)` where the clamp acts.
    let c = clamp_sym(vz, lim);
    let v = (c * c + base * base).sqrt().copysign(base);
    let moving = base != 0.0;
    (if moving { v } else { 0.0 }, moving & (vz.abs() > lim))
}

/// [`eq5`] for each wheel, `vz` and `base` in m/s: the speeds, and
/// whether the clamp acted on any; the four side by side in a vector unit.
#[inline(always)]
pub fn eq5_each(vz: &[f64; WHEELS], base: &[f64; WHEELS], tan_max: f64) -> ([f64; WHEELS], bool) {
    let mut v = [0.0; WHEELS];
    let mut clamped = [false; WHEELS];
    for i in 0..WHEELS {
        (v[i], clamped[i]) = eq5(vz[i], base[i], tan_max);
    }
    (v, clamped[0] | clamped[1] | clamped[2] | clamped[3])
}

/// `x.clamp(-lim, lim)` for `lim ≥ 0` (infinite: no clamp), in plain
/// comparisons: a min and a max instruction, without `clamp`'s check of
/// its bounds. NaN stays NaN, as with `clamp`.
#[inline(always)]
pub(crate) fn clamp_sym(x: f64, lim: f64) -> f64 {
    let x = if x > lim { lim } else { x };
    if x < -lim {
        -lim
    } else {
        x
    }
}

/// `a.signum() == b.signum()`, for a `b` that is not NaN: the same sign
/// bit, and `a` not NaN. Two bit operations, where `signum` takes a
/// branch or a select for each operand.
#[inline(always)]
pub(crate) fn same_sign(a: f64, b: f64) -> bool {
    (a.to_bits() ^ b.to_bits()) >> 63 == 0 && !a.is_nan()
}

/// Remove noise bias from a vertical velocity.
///
/// If the measured `vz = vz_true + n` with zero-mean noise of variance
/// `var`, then `E[vz²] = vz_true² + var`, so eq. 5 overestimates every speed
/// even on flat ground. `sign(vz) sqrt(max(vz² - var, 0))` is the
/// corresponding unbiased estimate of the magnitude, shrunk to zero inside
/// the noise floor.
#[inline]
pub fn debias(vz: f64, var: f64) -> f64 {
    // In selects, without a branch (the root of a negative `m` is
    // computed and not used), so that a loop over the wheels runs in a
    // vector unit.
    let m = vz * vz - var;
    let d = if m <= 0.0 { 0.0 } else { m.sqrt().copysign(vz) };
    if var == 0.0 {
        vz
    } else {
        d
    }
}

/// Noise variance of a pseudo-global height (m²) for an attitude noise of
/// `angle_noise_rad` RMS on roll and pitch. A wheel's height moves by its
/// lateral distance (`ρ/2` unless `wheel_lateral_m` is set) per radian of
/// roll and `ℓ cos φ` per radian of pitch (eqs. 1-4 at zero angles); a pseudo-global height is the difference of two wheels,
/// which doubles the variance.
pub fn height_noise_var(g: &Geometry, angle_noise_rad: f64) -> f64 {
    let s2 = angle_noise_rad * angle_noise_rad;
    let roll = g.wheel_y_m();
    let pitch = g.arm_m * g.phi_rad().cos();
    2.0 * s2 * (roll * roll + pitch * pitch)
}

/// Limit a command to `±max_speed` and to a change of at most `max_step`
/// from `prev` (`max_step` of infinity disables the rate limit). Returns the
/// limited value and whether either limit acted. Never panics: a NaN
/// command or bound gives `prev` held within `±max_speed` (or 0), and the
/// limit is reported as acting.
#[inline]
pub fn limit(v: f64, prev: f64, max_speed: f64, max_step: f64) -> (f64, bool) {
    if !(v.is_finite() && prev.is_finite() && max_speed >= 0.0 && max_step >= 0.0) {
        let held = if prev.is_finite() && max_speed >= 0.0 {
            prev.max(-max_speed).min(max_speed)
        } else {
            0.0
        };
        return (held, true);
    }
    let b = limit_finite(v, prev, max_speed, max_step);
    (b, b != v)
}

/// [`limit`] for finite `v` and `prev` and bounds `≥ 0` (the step may be
/// infinite): plain comparisons, one at a time, which compile to single
/// min and max instructions (`lo ≤ hi`, so the order of the two does not
/// matter).
#[inline(always)]
pub(crate) fn limit_finite(v: f64, prev: f64, max_speed: f64, max_step: f64) -> f64 {
    let (lo, hi) = (prev - max_step, prev + max_step);
    let a = if v < lo { lo } else { v };
    let a = if a > hi { hi } else { a };
    let b = if a < -max_speed { -max_speed } else { a };
    if b > max_speed {
        max_speed
    } else {
        b
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Values at the edges: zeros of both signs, infinities, NaN, the
    /// smallest and largest finite magnitudes, and ordinary ones.
    fn edges() -> Vec<f64> {
        let mut v = vec![
            0.0,
            -0.0,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NAN,
            -f64::NAN,
            f64::MIN_POSITIVE,
            -f64::MIN_POSITIVE,
            f64::MAX,
            f64::MIN,
            5e-324,
            -5e-324,
        ];
        for k in -40..=40 {
            let x = k as f64 * 0.137;
            v.extend([x, x.next_up(), x.next_down()]);
        }
        v
    }

    #[test]
    fn clamp_sym_is_std_clamp_to_the_bit() {
        let xs = edges();
        for &lim in xs.iter().filter(|l| **l >= 0.0) {
            for &x in &xs {
                let (got, want) = (clamp_sym(x, lim), x.clamp(-lim, lim));
                assert!(
                    got.to_bits() == want.to_bits() || (got.is_nan() && want.is_nan()),
                    "clamp_sym({x:e}, {lim:e}) = {got:e}, clamp gives {want:e}"
                );
            }
        }
    }

    #[test]
    fn same_sign_is_signum_equality() {
        let xs = edges();
        for &b in xs.iter().filter(|b| !b.is_nan()) {
            for &a in &xs {
                assert_eq!(
                    same_sign(a, b),
                    a.signum() == b.signum(),
                    "same_sign({a:e}, {b:e})"
                );
            }
        }
    }

    /// The limit's comparisons, one at a time, are the two clamps (the
    /// rate's window, then the speed's) to the bit, zeros' signs included.
    #[test]
    fn limit_is_the_rate_clamp_then_the_speed_clamp() {
        let xs: Vec<f64> = edges().into_iter().filter(|x| x.is_finite()).collect();
        let bounds: Vec<f64> = edges().into_iter().filter(|b| *b >= 0.0).collect();
        for &v in &xs {
            for &prev in xs.iter().step_by(7) {
                for &max_speed in bounds.iter().step_by(5) {
                    for &max_step in bounds.iter().step_by(5) {
                        let (lo, hi) = (prev - max_step, prev + max_step);
                        if lo.is_nan() || hi.is_nan() || lo > hi {
                            continue;
                        }
                        let want = v.clamp(lo, hi).clamp(-max_speed, max_speed);
                        let (got, hit) = limit(v, prev, max_speed, max_step);
                        assert_eq!(
                            (got.to_bits(), hit),
                            (want.to_bits(), want != v),
                            "limit({v:e}, {prev:e}, {max_speed:e}, {max_step:e})"
                        );
                    }
                }
            }
        }
    }

    /// `eq5_each` is four `eq5` calls to the bit, clamp flags included,
    /// and `eq5` in selects is the form with an early return for `base =
    /// 0`, over every pair of edge values and slope limits of 0, 1 and
    /// none; where this CPU has AVX, its kernel gives `eq5_each`'s bits
    /// too, NaN included.
    #[test]
    fn eq5_each_is_four_calls_to_the_bit() {
        let avx = crate::avx::Avx::detect();
        let mut kernel_checks = 0;
        let branching = |vz: f64, base: f64, tan_max: f64| {
            if base == 0.0 {
                return (0.0, false);
            }
            let lim = base.abs() * tan_max;
            let clamped = vz.abs() > lim;
            let vz = clamp_sym(vz, lim);
            ((vz * vz + base * base).sqrt().copysign(base), clamped)
        };
        let xs = edges();
        for tan_max in [0.0, 1.0, f64::INFINITY] {
            for quad in xs.chunks(WHEELS).filter(|c| c.len() == WHEELS) {
                for &b in &xs {
                    let vz: [f64; WHEELS] = quad.try_into().unwrap();
                    let base = [b, -b, 0.5 * b, 0.13];
                    let (v, any) = eq5_each(&vz, &base, tan_max);
                    let mut want_any = false;
                    for i in 0..WHEELS {
                        let (w, c) = eq5(vz[i], base[i], tan_max);
                        let (r, rc) = branching(vz[i], base[i], tan_max);
                        assert!(
                            (w.to_bits() == r.to_bits() || (w.is_nan() && r.is_nan())) && c == rc,
                            "eq5({:e}, {:e}, {tan_max}): {w:e} against {r:e} branching",
                            vz[i],
                            base[i]
                        );
                        assert!(
                            v[i].to_bits() == w.to_bits() || (v[i].is_nan() && w.is_nan()),
                            "eq5({:e}, {:e}, {tan_max}): {:e} against {w:e}",
                            vz[i],
                            base[i],
                            v[i]
                        );
                        want_any |= c;
                    }
                    assert_eq!(any, want_any, "{vz:?} {base:?} {tan_max}");
                    if let Some(avx) = avx {
                        let (k, k_any) = avx.eq5_each(&vz, &base, tan_max);
                        assert_eq!(k.map(f64::to_bits), v.map(f64::to_bits), "{vz:?} {base:?}");
                        assert_eq!(k_any, any, "{vz:?} {base:?} {tan_max}");
                        kernel_checks += 1;
                    }
                }
            }
        }
        assert!(avx.is_none() || kernel_checks > 10_000, "{kernel_checks}");
    }

    /// The bias correction in selects is the one with early returns to
    /// the bit, over every pair of edge values.
    #[test]
    fn debias_in_selects_is_the_branching_form() {
        let reference = |vz: f64, var: f64| {
            if var == 0.0 {
                return vz;
            }
            let m = vz * vz - var;
            if m <= 0.0 {
                0.0
            } else {
                m.sqrt().copysign(vz)
            }
        };
        let xs = edges();
        for &vz in &xs {
            for &var in &xs {
                let (got, want) = (debias(vz, var), reference(vz, var));
                assert!(
                    got.to_bits() == want.to_bits() || (got.is_nan() && want.is_nan()),
                    "debias({vz:e}, {var:e}) = {got:e}, {want:e} before"
                );
            }
        }
    }

    #[test]
    fn eq5_clamps_to_the_slope_limit_with_the_sign_of_vz() {
        let tan_max = 1.0;
        for (vz, base, want, clamped) in [
            (0.3, 0.2, (0.2f64 * 0.2 + 0.2 * 0.2).sqrt(), true),
            (-0.3, 0.2, (0.2f64 * 0.2 + 0.2 * 0.2).sqrt(), true),
            (0.1, -0.2, -(0.1f64 * 0.1 + 0.2 * 0.2).sqrt(), false),
            (0.5, 0.0, 0.0, false),
        ] {
            let (v, c) = eq5(vz, base, tan_max);
            assert_eq!((v, c), (want, clamped), "eq5({vz}, {base})");
        }
        let (v, c) = eq5(f64::NAN, 0.2, tan_max);
        assert!(v.is_nan() && !c, "NaN passes unclamped, as before");
    }
}
