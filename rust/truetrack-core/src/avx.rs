//! The step's AVX kernels: the few places where the compiler, left to
//! itself, splits the four wheels (or a terrain fit's sixteen cells) into
//! 128-bit halves although the AVX copy of the step
//! ([`crate::instruction_set`]) has 256-bit registers. Each kernel is the
//! same arithmetic as its portable form, operation for operation, so the
//! two give the same bits (the tests compare them).

use crate::geometry::WHEELS;
use crate::slope::{Rounds, RoundsIn};
use crate::terrain_memory::DIRECT_CELLS;

const _: () = assert!(DIRECT_CELLS == 16, "`fit16` takes four lanes of four");

/// Proof that this CPU runs AVX: a kernel given one runs its AVX form.
/// Only [`Avx::detect`] and the AVX copy of the step make one.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Avx(());

impl Avx {
    /// One, if this CPU has AVX (the tests' way to run the kernels).
    #[cfg(test)]
    pub(crate) fn detect() -> Option<Self> {
        crate::instruction_set::InstructionSet::Avx
            .available()
            .then_some(Self(()))
    }

    /// One, unchecked.
    ///
    /// # Safety
    ///
    /// The CPU must have AVX.
    pub(crate) unsafe fn new_unchecked() -> Self {
        Self(())
    }

    /// `x.floor()`, in one rounding instruction (SSE4.1's, which every
    /// AVX CPU has; the baseline x86-64 target has none).
    #[inline(always)]
    pub(crate) fn floor(self, x: f64) -> f64 {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: an `Avx` exists only where the CPU has AVX.
        return unsafe { floor(x) };
        #[cfg(not(target_arch = "x86_64"))]
        x.floor()
    }

    /// [`crate::terrain_memory::fit16`].
    #[inline(always)]
    pub(crate) fn fit16(self, v: &[f64; DIRECT_CELLS], w: &[f64; DIRECT_CELLS]) -> f64 {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: an `Avx` exists only where the CPU has AVX.
        return unsafe { fit16(v, w) };
        #[cfg(not(target_arch = "x86_64"))]
        crate::terrain_memory::fit16(v, w)
    }

    /// [`crate::slope::Progress::pivot_speeds`]'s two rounds and its
    /// speeds now, where every round takes the wheels' speeds along x in
    /// their usual case (every wheel moving, none clamped, all within the
    /// bounds of `slope::path_speeds`), else None: the sides' speeds
    /// (m/s) after the rounds, the wheels' ground speeds then (m/s), and
    /// the sides' speeds now.
    #[inline(always)]
    pub(crate) fn pivot_rounds(self, input: &RoundsIn) -> Option<Rounds> {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: an `Avx` exists only where the CPU has AVX.
        return unsafe { pivot_rounds(input) };
        #[cfg(not(target_arch = "x86_64"))]
        {
            let _ = input;
            None
        }
    }

    /// [`crate::kinematics::Arm::heights_and_x`]'s exact model, where
    /// roll, pitch and rocker (`angles`, rad) are all within ±π/4 (the
    /// sines' series, [`crate::trig::sin_cos3`]), else None: `l` the arm
    /// (m), `y` the wheels' lateral offset (m), `phi` (sin, cos) of the
    /// arm's angle.
    #[inline(always)]
    pub(crate) fn exact_heights(
        self,
        l: f64,
        y: f64,
        phi: (f64, f64),
        angles: [f64; 3],
    ) -> Option<([f64; WHEELS], [f64; WHEELS])> {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: an `Avx` exists only where the CPU has AVX.
        return unsafe { exact_heights(l, y, phi, angles) };
        #[cfg(not(target_arch = "x86_64"))]
        {
            let _ = (l, y, phi, angles);
            None
        }
    }

    /// `v[i] -= d[i]` for the four wheels, as one write (so that a
    /// read of all four, next, takes it from the write, not from memory).
    #[inline(always)]
    pub(crate) fn sub4(self, v: &mut [f64; WHEELS], d: &[f64; WHEELS]) {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: an `Avx` exists only where the CPU has AVX.
        unsafe {
            sub4(v, d)
        };
        #[cfg(not(target_arch = "x86_64"))]
        for i in 0..WHEELS {
            v[i] -= d[i];
        }
    }

    /// [`crate::estimator::agreeing`].
    #[inline(always)]
    pub(crate) fn agreeing(self, d: &[f64; WHEELS], c: f64, tol: f64) -> u8 {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: an `Avx` exists only where the CPU has AVX.
        return unsafe { agreeing(d, c, tol) };
        #[cfg(not(target_arch = "x86_64"))]
        crate::estimator::agreeing(d, c, tol)
    }

    /// [`crate::rate_limit::RateLimit::apply`]'s usual case, where every
    /// command and last command is finite and neither bound negative:
    /// the four wheels limited (`limit_finite`'s arithmetic), and whether
    /// a limit acted; else None.
    #[inline(always)]
    pub(crate) fn limit_finite(
        self,
        cmd: &[f64; WHEELS],
        prev: &[f64; WHEELS],
        max_speed: f64,
        step: f64,
    ) -> Option<([f64; WHEELS], bool)> {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: an `Avx` exists only where the CPU has AVX.
        return unsafe { limit_finite(cmd, prev, max_speed, step) };
        #[cfg(not(target_arch = "x86_64"))]
        {
            let _ = (cmd, prev, max_speed, step);
            None
        }
    }

    /// [`crate::compensation::eq5_each`].
    #[inline(always)]
    pub(crate) fn eq5_each(
        self,
        vz: &[f64; WHEELS],
        base: &[f64; WHEELS],
        tan_max: f64,
    ) -> ([f64; WHEELS], bool) {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: an `Avx` exists only where the CPU has AVX.
        return unsafe { eq5_each(vz, base, tan_max) };
        #[cfg(not(target_arch = "x86_64"))]
        crate::compensation::eq5_each(vz, base, tan_max)
    }
}

/// [`crate::terrain_memory::fit16`] in four 256-bit lanes of four cells.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
#[inline]
unsafe fn fit16(v: &[f64; DIRECT_CELLS], w: &[f64; DIRECT_CELLS]) -> f64 {
    use std::arch::x86_64::*;
    let (vp, wp) = (v.as_ptr(), w.as_ptr());
    let base = _mm256_set1_pd(v[0]);
    // SAFETY: lanes `4 j..4 j + 4` of both sixteen-lane arrays (j < 4).
    let p = |j: usize| unsafe {
        _mm256_mul_pd(
            _mm256_loadu_pd(wp.add(4 * j)),
            _mm256_sub_pd(_mm256_loadu_pd(vp.add(4 * j)), base),
        )
    };
    let (p0, p1, p2, p3) = (p(0), p(1), p(2), p(3));
    // The portable form's tree: eight apart, four apart, then the last
    // four as (r0 + r2) + (r1 + r3).
    let r = _mm256_add_pd(_mm256_add_pd(p0, p2), _mm256_add_pd(p1, p3));
    let t = _mm_add_pd(_mm256_castpd256_pd128(r), _mm256_extractf128_pd(r, 1));
    _mm_cvtsd_f64(_mm_add_sd(t, _mm_unpackhi_pd(t, t)))
}

/// [`crate::compensation::eq5_each`] in one 256-bit register: each lane is
/// [`crate::compensation::eq5`]'s arithmetic.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
#[inline]
unsafe fn eq5_each(
    vz: &[f64; WHEELS],
    base: &[f64; WHEELS],
    tan_max: f64,
) -> ([f64; WHEELS], bool) {
    use std::arch::x86_64::*;
    // SAFETY: four lanes of four-wheel arrays.
    let (z, b) = unsafe { (_mm256_loadu_pd(vz.as_ptr()), _mm256_loadu_pd(base.as_ptr())) };
    let sign = _mm256_set1_pd(-0.0);
    let lim = _mm256_mul_pd(_mm256_andnot_pd(sign, b), _mm256_set1_pd(tan_max));
    // `clamp_sym`: above `lim` is `lim`, then below `-lim` is `-lim` (NaN
    // stays), one instruction each: `min(p, q)` is `p < q ? p : q` and
    // `max(p, q)` is `p > q ? p : q`, the second operand where the
    // comparison fails (equal, or NaN).
    let x = _mm256_min_pd(lim, z);
    let nlim = _mm256_xor_pd(lim, sign);
    let c = _mm256_max_pd(nlim, x);
    let r = _mm256_sqrt_pd(_mm256_add_pd(_mm256_mul_pd(c, c), _mm256_mul_pd(b, b)));
    let v = _mm256_or_pd(_mm256_andnot_pd(sign, r), _mm256_and_pd(sign, b));
    // `base != 0` (NaN counts as moving), and 0 where not.
    let moving = _mm256_cmp_pd::<_CMP_NEQ_UQ>(b, _mm256_setzero_pd());
    let v = _mm256_and_pd(v, moving);
    let over = _mm256_cmp_pd::<_CMP_GT_OQ>(_mm256_andnot_pd(sign, z), lim);
    let mut out = [0.0; WHEELS];
    // SAFETY: four lanes into a four-wheel array.
    unsafe { _mm256_storeu_pd(out.as_mut_ptr(), v) };
    (out, _mm256_movemask_pd(_mm256_and_pd(moving, over)) != 0)
}

/// [`Avx::sub4`].
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
#[inline]
unsafe fn sub4(v: &mut [f64; WHEELS], d: &[f64; WHEELS]) {
    use std::arch::x86_64::*;
    // SAFETY: four lanes of four-wheel arrays.
    unsafe {
        let r = _mm256_sub_pd(_mm256_loadu_pd(v.as_ptr()), _mm256_loadu_pd(d.as_ptr()));
        _mm256_storeu_pd(v.as_mut_ptr(), r);
    }
}

/// [`Avx::floor`].
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
#[inline]
unsafe fn floor(x: f64) -> f64 {
    x.floor()
}

/// [`Avx::pivot_rounds`]: each side's speed held in both its wheels'
/// lanes (lane i holds side i & 1's), so that a round's sum of a side's
/// two wheels is one exchange of the register's halves; each lane's
/// arithmetic is the portable form's (`path_speeds`' usual case, the
/// ground speeds as `(h + (ȧx - swing)) + h'` of the wheel's half speed
/// `h` and its partner's, the sums in either order), with the half taken
/// from the speeds first: `(w/2) |g| / d · sqrt d` is half of `w |g| / d ·
/// sqrt d` to the bit wherever no intermediate is below 2⁻¹⁰²¹ (where
/// halving loses a bit) or overflows, which bounds on the speeds, ground
/// speeds and vertical velocities ensure, or else the portable rounds run.
/// That takes a multiplication off each round's chain.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
#[inline]
unsafe fn pivot_rounds(input: &RoundsIn) -> Option<Rounds> {
    use crate::slope::{TAME_RATE, TAME_SPEED};
    use std::arch::x86_64::*;
    let RoundsIn {
        vz,
        axr,
        w,
        now,
        p,
        swing,
        tan_max,
    } = *input;
    // SAFETY: four lanes of four-wheel arrays.
    let (z, axr, w, now) = unsafe {
        (
            _mm256_loadu_pd(vz.as_ptr()),
            _mm256_loadu_pd(axr.as_ptr()),
            _mm256_loadu_pd(w.as_ptr()),
            _mm256_loadu_pd(now.as_ptr()),
        )
    };
    let sign = _mm256_set1_pd(-0.0);
    let tiny = _mm256_set1_pd(1e-6);
    let tan = _mm256_set1_pd(tan_max);
    let half = _mm256_set1_pd(0.5);
    let rate_bound = _mm256_set1_pd(TAME_RATE);
    // Every intermediate of `(w/2) |g| / d · sqrt d` is 0 or a normal
    // double: speeds of 0 or 1e-270..1e100 m/s, moving ground speeds of
    // 1e-6..1e10 m/s and |z| of at most 1e10 m/s (so that `d` is
    // 1e-12..2e20), which makes `w |g|` 1e-276..1e110, the quotient
    // 5e-297..1e122 and the product 5e-303..2e132.
    let within = |v: __m256d, lo: f64, hi: f64| -> __m256d {
        let a = _mm256_andnot_pd(sign, v);
        _mm256_and_pd(
            _mm256_cmp_pd::<_CMP_GE_OQ>(a, _mm256_set1_pd(lo)),
            _mm256_cmp_pd::<_CMP_LE_OQ>(a, _mm256_set1_pd(hi)),
        )
    };
    let speed = |v: __m256d| -> __m256d {
        let zero = _mm256_cmp_pd::<_CMP_EQ_OQ>(v, _mm256_setzero_pd());
        _mm256_or_pd(within(v, 1e-270, TAME_SPEED), zero)
    };
    let bounded = _mm256_and_pd(
        _mm256_and_pd(speed(w), speed(now)),
        _mm256_cmp_pd::<_CMP_LE_OQ>(_mm256_andnot_pd(sign, z), rate_bound),
    );
    if _mm256_movemask_pd(bounded) != 0b1111 {
        crate::cold::path();
        return None;
    }
    let (w, now) = (_mm256_mul_pd(half, w), _mm256_mul_pd(half, now));
    let swing = _mm256_setr_pd(swing[0], swing[1], swing[0], swing[1]);
    let shifted = _mm256_sub_pd(axr, swing);
    let zz = _mm256_mul_pd(z, z);
    let za = _mm256_andnot_pd(sign, z);
    // `path_speeds`' usual case at ground speeds `g` for the (half)
    // speeds `w`; or None.
    let speeds = |w: __m256d, g: __m256d| -> Option<__m256d> {
        let ga = _mm256_andnot_pd(sign, g);
        let moving = _mm256_cmp_pd::<_CMP_GT_OQ>(ga, tiny);
        let clamped = _mm256_cmp_pd::<_CMP_GT_OQ>(za, _mm256_mul_pd(tan, ga));
        let tame = _mm256_cmp_pd::<_CMP_LE_OQ>(ga, rate_bound);
        let plain = _mm256_and_pd(_mm256_andnot_pd(clamped, moving), tame);
        if _mm256_movemask_pd(plain) != 0b1111 {
            crate::cold::path();
            return None;
        }
        let d = _mm256_add_pd(_mm256_mul_pd(g, g), zz);
        Some(_mm256_mul_pd(
            _mm256_div_pd(_mm256_mul_pd(w, ga), d),
            _mm256_sqrt_pd(d),
        ))
    };
    // Lane i's partner two lanes away.
    let partner = |a: __m256d| _mm256_permute2f128_pd::<1>(a, a);
    let mut g = _mm256_add_pd(_mm256_setr_pd(p[0], p[1], p[0], p[1]), axr);
    let mut a = _mm256_setzero_pd();
    for _ in 0..2 {
        a = speeds(w, g)?;
        // The shift added while the partner's lane is brought over.
        g = _mm256_add_pd(_mm256_add_pd(a, shifted), partner(a));
    }
    let p4 = _mm256_sub_pd(_mm256_add_pd(a, partner(a)), swing);
    let a_now = speeds(now, g)?;
    let speeds_now = _mm256_sub_pd(_mm256_add_pd(a_now, partner(a_now)), swing);
    let mut out = ([0.0; 4], [0.0; WHEELS], [0.0; 4]);
    // SAFETY: four lanes into four-element arrays.
    unsafe {
        _mm256_storeu_pd(out.0.as_mut_ptr(), p4);
        _mm256_storeu_pd(out.1.as_mut_ptr(), g);
        _mm256_storeu_pd(out.2.as_mut_ptr(), speeds_now);
    }
    Some(([out.0[0], out.0[1]], out.1, [out.2[0], out.2[1]]))
}

/// [`Avx::exact_heights`]: the three angles' series in one register
/// (`crate::trig`'s `series`, lane by lane), then the four wheels' rows in
/// one register each (`crate::kinematics`'s `exact_rows`), each lane the
/// portable form's arithmetic (`(-a) b` is `-(a b)`, `(-t) + u` is `u -
/// t`, `a - (-b)` is `a + b`, exactly).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
#[inline]
unsafe fn exact_heights(
    l: f64,
    y: f64,
    (sf, cf): (f64, f64),
    angles: [f64; 3],
) -> Option<([f64; WHEELS], [f64; WHEELS])> {
    use crate::trig::{COS, SIN};
    use std::arch::x86_64::*;
    let x = _mm256_setr_pd(angles[0], angles[1], angles[2], 0.0);
    let sign = _mm256_set1_pd(-0.0);
    let ax = _mm256_andnot_pd(sign, x);
    // Within ±π/4 (NaN is not).
    let near = _mm256_cmp_pd::<_CMP_LE_OQ>(ax, _mm256_set1_pd(std::f64::consts::FRAC_PI_4));
    if _mm256_movemask_pd(near) != 0b1111 {
        return None;
    }
    let z = _mm256_mul_pd(x, x);
    let estrin = |c: &[f64; 8]| -> __m256d {
        let k = |i: usize| _mm256_set1_pd(c[i]);
        let z2 = _mm256_mul_pd(z, z);
        let z4 = _mm256_mul_pd(z2, z2);
        let pair = |i: usize| _mm256_add_pd(k(i), _mm256_mul_pd(k(i + 1), z));
        let a = _mm256_add_pd(pair(0), _mm256_mul_pd(pair(2), z2));
        let b = _mm256_add_pd(pair(4), _mm256_mul_pd(pair(6), z2));
        _mm256_add_pd(a, _mm256_mul_pd(b, z4))
    };
    let (p, q) = (estrin(&SIN), estrin(&COS));
    let s = _mm256_add_pd(x, _mm256_mul_pd(_mm256_mul_pd(x, z), p));
    let one = _mm256_set1_pd(1.0);
    let h = _mm256_mul_pd(_mm256_set1_pd(0.5), z);
    let w = _mm256_sub_pd(one, h);
    let tail = _mm256_add_pd(
        _mm256_sub_pd(_mm256_sub_pd(one, w), h),
        _mm256_mul_pd(_mm256_mul_pd(z, z), q),
    );
    let c = _mm256_add_pd(w, tail);
    let tiny = _mm256_cmp_pd::<_CMP_LT_OQ>(ax, _mm256_set1_pd(1e-9));
    let s = _mm256_blendv_pd(s, x, tiny);
    let c = _mm256_blendv_pd(c, one, tiny);
    let (mut sv, mut cv) = ([0.0; 4], [0.0; 4]);
    // SAFETY: four lanes into four-element arrays.
    unsafe {
        _mm256_storeu_pd(sv.as_mut_ptr(), s);
        _mm256_storeu_pd(cv.as_mut_ptr(), c);
    }
    let [sg, sb, st, _] = sv;
    let [cg, cb, ct, _] = cv;
    // θ + φ and θ - φ: (st cf ± ct sf, ct cf ∓ st sf).
    let a = _mm_setr_pd(st * cf, ct * cf);
    let b = _mm_setr_pd(ct * sf, st * sf);
    let plus = _mm_addsub_pd(a, _mm_xor_pd(b, _mm_set1_pd(-0.0)));
    let minus = _mm_addsub_pd(a, b);
    let (sp, cp) = (
        _mm_cvtsd_f64(plus),
        _mm_cvtsd_f64(_mm_unpackhi_pd(plus, plus)),
    );
    let (sm, cm) = (
        _mm_cvtsd_f64(minus),
        _mm_cvtsd_f64(_mm_unpackhi_pd(minus, minus)),
    );
    let ys = y * sg;
    // (body x, body y sin γ, body z) per wheel, FL, FR, RL, RR.
    let xb = _mm256_mul_pd(_mm256_setr_pd(l, l, -l, -l), _mm256_setr_pd(cp, cm, cm, cp));
    let yb = _mm256_setr_pd(ys, -ys, ys, -ys);
    let zb = _mm256_mul_pd(_mm256_setr_pd(-l, l, l, -l), _mm256_setr_pd(sp, sm, sm, sp));
    let (sb4, cb4) = (_mm256_set1_pd(sb), _mm256_set1_pd(cb));
    let q = _mm256_add_pd(yb, _mm256_mul_pd(zb, _mm256_set1_pd(cg)));
    let z = _mm256_sub_pd(_mm256_mul_pd(cb4, q), _mm256_mul_pd(xb, sb4));
    let x = _mm256_add_pd(_mm256_mul_pd(cb4, xb), _mm256_mul_pd(sb4, q));
    let mut out = ([0.0; WHEELS], [0.0; WHEELS]);
    // SAFETY: four lanes into four-wheel arrays.
    unsafe {
        _mm256_storeu_pd(out.0.as_mut_ptr(), z);
        _mm256_storeu_pd(out.1.as_mut_ptr(), x);
    }
    Some(out)
}

/// [`crate::estimator::agreeing`]: the four tests in one register, bit i
/// lane i's.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
#[inline]
unsafe fn agreeing(d: &[f64; WHEELS], c: f64, tol: f64) -> u8 {
    use std::arch::x86_64::*;
    // SAFETY: four lanes of a four-wheel array.
    let d = unsafe { _mm256_loadu_pd(d.as_ptr()) };
    let e = _mm256_andnot_pd(_mm256_set1_pd(-0.0), _mm256_sub_pd(d, _mm256_set1_pd(c)));
    _mm256_movemask_pd(_mm256_cmp_pd::<_CMP_LE_OQ>(e, _mm256_set1_pd(tol))) as u8
}

/// [`Avx::limit_finite`]: each comparison of `limit_finite` as a blend.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
#[inline]
unsafe fn limit_finite(
    cmd: &[f64; WHEELS],
    prev: &[f64; WHEELS],
    max_speed: f64,
    step: f64,
) -> Option<([f64; WHEELS], bool)> {
    use std::arch::x86_64::*;
    // SAFETY: four lanes of four-wheel arrays.
    let (v, p) = unsafe {
        (
            _mm256_loadu_pd(cmd.as_ptr()),
            _mm256_loadu_pd(prev.as_ptr()),
        )
    };
    let sign = _mm256_set1_pd(-0.0);
    let inf = _mm256_set1_pd(f64::INFINITY);
    let finite = |x: __m256d| _mm256_cmp_pd::<_CMP_LT_OQ>(_mm256_andnot_pd(sign, x), inf);
    let both = _mm256_and_pd(finite(v), finite(p));
    #[allow(clippy::neg_cmp_op_on_partial_ord)]
    if _mm256_movemask_pd(both) != 0b1111 || !(max_speed >= 0.0) || !(step >= 0.0) {
        return None;
    }
    let step = _mm256_set1_pd(step);
    let (lo, hi) = (_mm256_sub_pd(p, step), _mm256_add_pd(p, step));
    // Each bound as one instruction (as in `eq5_each`): the portable
    // form's tests, in its order, signed zeros included.
    let a = _mm256_min_pd(hi, _mm256_max_pd(lo, v));
    let ms = _mm256_set1_pd(max_speed);
    let nms = _mm256_xor_pd(ms, sign);
    let r = _mm256_min_pd(ms, _mm256_max_pd(nms, a));
    let changed = _mm256_movemask_pd(_mm256_cmp_pd::<_CMP_NEQ_UQ>(r, v)) != 0;
    let mut out = [0.0; WHEELS];
    // SAFETY: four lanes into a four-wheel array.
    unsafe { _mm256_storeu_pd(out.as_mut_ptr(), r) };
    Some((out, changed))
}
