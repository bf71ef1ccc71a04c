//! Sine and cosine of an attitude angle together, for the kinematics'
//! three per step (roll, pitch, rocker).
//!
//! The angles a step accepts are within ±45° (`limits.max_*_deg`), where
//! the Taylor series of both converge fast: to x¹⁷ for the sine and x¹⁶
//! for the cosine, the first term left out is below 7·10⁻¹⁷ of the value,
//! under an ulp. One pair of Horner chains in x² gives both, against
//! libm's table-driven `sin_cos` and its argument reduction, at a third of
//! the instructions. Each result is within one ulp of libm's (the unit
//! tests sweep the range). Beyond ±π/4, libm's `sin_cos`.

/// `x^(2k+3)` coefficients of the sine after `x`: `(-1)^(k+1) / (2k+3)!`.
const SIN: [f64; 8] = [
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
const COS: [f64; 8] = [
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
    if x.abs() < 1e-9 {
        // sin x = x and cos x = 1 to the last bit (and -0 stays -0).
        return (x, 1.0);
    }
    let z = x * x;
    let mut p = SIN[7];
    let mut q = COS[7];
    for k in (0..7).rev() {
        p = p * z + SIN[k];
        q = q * z + COS[k];
    }
    let s = x + x * z * p;
    // 1 - z/2 rounded, with what the rounding took off added back, so
    // that the cosine near 1 keeps its last bits.
    let h = 0.5 * z;
    let w = 1.0 - h;
    let c = w + (((1.0 - w) - h) + z * z * q);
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
