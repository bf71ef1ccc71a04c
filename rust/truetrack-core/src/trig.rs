//! Sine and cosine of an attitude angle together, for the kinematics'
//! three per step (roll, pitch, rocker).
//!
//! The angles a step accepts are within ±45° (`limits.max_*_deg`), where
//! the Taylor series of both converge fast: to x¹⁷ for the sine and x¹⁶
//! for the cosine, the first term left out is below 7·10⁻¹⁷ of the value,
//! under an ulp. One pair of polynomials in x² gives both, against libm's
//! table-driven `sin_cos` and its argument reduction, at a third of the
//! instructions; each is evaluated in Estrin's scheme, whose chain of
//! dependent operations is three multiply-adds long where Horner's is
//! seven (every later stage of the step waits on these). Each result is
//! within one ulp of libm's (the unit tests sweep the range). Beyond
//! ±π/4, libm's `sin_cos`.

/// `x^(2k+3)` coefficients of the sine after `x`: `(-1)^(k+1) / (2k+3)!`.
pub(crate) const SIN: [f64; 8] = [
    -1.0 / 6.0,
    1.0 / 120.0,
    -1.0 / 5_040.0,
    1.0 / 362_880.0,
    -1.0 / 39_916_800.0,
    1.0 / 6_227_020_800.0,
    -1.0 / 1_307_674_368_000.0,
    1.0 / 355_687_428_096_000.0,
];

/// `x^(2k+4)` coefficients of the cosine after `1 - x²/2`: `(-1)^k / (2k+4)!`.
pub(crate) const COS: [f64; 8] = [
    1.0 / 24.0,
    -1.0 / 720.0,
    1.0 / 40_320.0,
    -1.0 / 3_628_800.0,
    1.0 / 479_001_600.0,
    -1.0 / 87_178_291_200.0,
    1.0 / 20_922_789_888_000.0,
    -1.0 / 6_402_373_705_728_000.0,
];

/// `(sin x, cos x)`, x in rad.
#[inline]
pub fn sin_cos(x: f64) -> (f64, f64) {
    // NaN and ±∞ go to libm too.
    if x.is_nan() || x.abs() > std::f64::consts::FRAC_PI_4 {
        return x.sin_cos();
    }
    let (s, c) = series([x, 0.0, 0.0, 0.0]);
    (s[0], c[0])
}

/// `c[0] + c[1] z + ... + c[7] z⁷` in Estrin's scheme: pairs, then pairs
/// of pairs, so that the chain of dependent operations is three
/// multiply-adds long instead of Horner's seven.
#[inline(always)]
fn estrin(c: &[f64; 8], z: f64) -> f64 {
    let z2 = z * z;
    let z4 = z2 * z2;
    let a = (c[0] + c[1] * z) + (c[2] + c[3] * z) * z2;
    let b = (c[4] + c[5] * z) + (c[6] + c[7] * z) * z2;
    a + b * z4
}

/// [`sin_cos`] of three angles at once (the kinematics' roll, pitch and
/// rocker), the same bits as three calls: the same series, lane by lane,
/// so that a vector unit runs the three as one (four lanes, the fourth
/// idle). An angle beyond ±π/4, or NaN, sends
/// all three to [`sin_cos`].
#[inline(always)]
pub fn sin_cos3(x: [f64; 3]) -> [(f64, f64); 3] {
    // Not within ±π/4, NaN included: one comparison.
    #[allow(clippy::neg_cmp_op_on_partial_ord)]
    let far = |v: f64| !(v.abs() <= std::f64::consts::FRAC_PI_4);
    if far(x[0]) | far(x[1]) | far(x[2]) {
        return x.map(sin_cos);
    }
    let (s, c) = series([x[0], x[1], x[2], 0.0]);
    [(s[0], c[0]), (s[1], c[1]), (s[2], c[2])]
}

/// The series' sines and cosines of four angles within ±π/4, lane by
/// lane in selects (no branch), so that a vector unit runs the four as
/// one; [`sin_cos`] takes one lane of it.
#[inline(always)]
fn series(x: [f64; 4]) -> ([f64; 4], [f64; 4]) {
    let z: [f64; 4] = std::array::from_fn(|i| x[i] * x[i]);
    let p: [f64; 4] = std::array::from_fn(|i| estrin(&SIN, z[i]));
    let q: [f64; 4] = std::array::from_fn(|i| estrin(&COS, z[i]));
    let mut s = [0.0; 4];
    let mut c = [0.0; 4];
    for i in 0..4 {
        s[i] = x[i] + x[i] * z[i] * p[i];
        // 1 - z/2 rounded, with what the rounding took off added back, so
        // that the cosine near 1 keeps its last bits.
        let h = 0.5 * z[i];
        let w = 1.0 - h;
        c[i] = w + (((1.0 - w) - h) + z[i] * z[i] * q[i]);
    }
    // sin x = x and cos x = 1 to the last bit for a tiny angle (and -0
    // stays -0): the series gives the same; this keeps it so by
    // construction.
    for i in 0..4 {
        let tiny = x[i].abs() < 1e-9;
        s[i] = if tiny { x[i] } else { s[i] };
        c[i] = if tiny { 1.0 } else { c[i] };
    }
    (s, c)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ulps(a: f64, b: f64) -> u64 {
        (a.to_bits() as i64 - b.to_bits() as i64).unsigned_abs()
    }

    #[test]
    fn within_an_ulp_of_libm_over_the_attitude_range() {
        let n = 400_000;
        let (mut worst_s, mut worst_c, mut same) = (0, 0, 0);
        for i in 0..=n {
            let x = std::f64::consts::FRAC_PI_4 * (2.0 * i as f64 / n as f64 - 1.0);
            let ((s, c), (s0, c0)) = (sin_cos(x), x.sin_cos());
            worst_s = worst_s.max(ulps(s, s0));
            worst_c = worst_c.max(ulps(c, c0));
            same += usize::from(s == s0 && c == c0);
        }
        assert!(worst_s <= 1 && worst_c <= 1, "{worst_s} {worst_c} ulps");
        // Not a copy of libm under another name: most agree, not all.
        assert!(same > n / 2 && same < n, "{same} of {n} identical");
        // Tiny angles and exact values.
        for x in [0.0, -0.0, 1e-300, -1e-12, 1e-8] {
            let (s, c) = sin_cos(x);
            assert_eq!((s.to_bits(), c), (x.to_bits(), 1.0), "{x}");
        }
    }

    #[test]
    fn three_at_once_are_three_calls_bit_for_bit() {
        let mut rng = crate::test_rng::XorShift(0x9e37_79b9_7f4a_7c15);
        let mut next = move || rng.unit();
        let special = [
            0.0,
            -0.0,
            1e-300,
            -1e-12,
            1e-8,
            0.785,
            -0.786,
            3.0,
            f64::NAN,
        ];
        for k in 0..200_000 {
            let mut x = [0.0; 3];
            for v in x.iter_mut() {
                *v = if k % 7 == 0 {
                    special[(next() * special.len() as f64) as usize]
                } else {
                    (2.0 * next() - 1.0) * std::f64::consts::FRAC_PI_4
                };
            }
            let got = sin_cos3(x);
            for i in 0..3 {
                let want = sin_cos(x[i]);
                assert!(
                    got[i].0.to_bits() == want.0.to_bits()
                        && got[i].1.to_bits() == want.1.to_bits(),
                    "{x:?} lane {i}: {:?} against {want:?}",
                    got[i]
                );
            }
        }
    }

    #[test]
    fn beyond_the_range_it_is_libm() {
        for x in [0.786, -1.0, 3.0, 100.0, f64::INFINITY, f64::NAN] {
            let ((s, c), (s0, c0)) = (sin_cos(x), x.sin_cos());
            assert!(
                s.to_bits() == s0.to_bits() && c.to_bits() == c0.to_bits(),
                "{x}"
            );
        }
    }
}
