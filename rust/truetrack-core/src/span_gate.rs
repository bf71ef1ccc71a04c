//! Whether the derivative's span stays, from the attitude noise's
//! variance in one product and two comparisons.
//!
//! The span the noise calls for ([`DerivativeConfig::span_for`]) takes
//! two square roots and a division after the noise's own, and the step
//! only follows it past a hysteresis: the answer is a branch, and
//! everything after a branch waits to retire until it is decided. So the
//! chain from the sample's time to that branch (in a cycle model of the
//! step, some 230 cycles, of which the span's arithmetic is 90) held the
//! whole step's back.
//!
//! Unclamped, the span is `w (c σ² dt)^¼` (`c = (180/π)² / (dt_ref ·
//! σ_ref²)`, the noise `σ` in degrees against the reference's), rising
//! with `σ² dt`. So the spans the hysteresis keeps are those of an
//! interval of `σ² dt`: the gate holds it for the span in use, narrowed by
//! far more than the span's rounding, and answers "stays" only inside it.
//! Anywhere else it cannot tell, and the step computes the span as before
//! (the same bits either way: a test holds the gate to the full
//! computation, boundaries included).

use crate::config::{DerivativeConfig, REFERENCE_NOISE_DEG, REFERENCE_PERIOD_S};

/// How far inside the hysteresis band the gate's spans stay, relative.
const BAND_MARGIN: f64 = 1e-6;

/// Relative margin of the bounds on `σ² dt`: the span's own arithmetic
/// rounds by about 1e-15.
const MARGIN: f64 = 1e-9;

/// The interval of `σ² dt` over which the span in use stays.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct SpanGate {
    /// The span the bounds are for, s (NaN: none).
    span: f64,
    /// Bounds on `σ² dt`, rad² s (an empty interval where the gate never
    /// answers).
    lo: f64,
    hi: f64,
}

impl SpanGate {
    /// A gate that never answers.
    pub(crate) const NONE: Self = Self {
        span: f64::NAN,
        lo: f64::INFINITY,
        hi: f64::NEG_INFINITY,
    };

    /// The gate for the span `now` (s) under `d`, whose changes are
    /// followed past `hysteresis` (relative; `|span - now| >
    /// hysteresis · now`).
    pub(crate) fn new(d: &DerivativeConfig, hysteresis: f64, now: f64) -> Self {
        let empty = Self {
            span: now,
            ..Self::NONE
        };
        let (w, min, max) = (d.window_s, d.min_window_s, d.max_window_s);
        if !d.adaptive_span || w <= 0.0 {
            // The span is `window_s` whatever the noise: the step's own
            // test, once for all.
            #[allow(clippy::neg_cmp_op_on_partial_ord)]
            let stays = !((w - now).abs() > hysteresis * now);
            return if stays {
                Self {
                    span: now,
                    lo: f64::NEG_INFINITY,
                    hi: f64::INFINITY,
                }
            } else {
                empty
            };
        }
        let finite = [w, min, max, now, hysteresis].iter().all(|v| v.is_finite());
        // Below a hysteresis of one half, a kept span is within a factor
        // of two of `now`, so their difference is exact.
        if !finite || now <= 0.0 {
            return empty;
        }
        if !(hysteresis > 0.0 && hysteresis < 0.5) {
            return empty;
        }
        let band = hysteresis * now * (1.0 - BAND_MARGIN);
        let (l, u) = (now - band, now + band);
        // The clamped span is `min(max(span, min), max)`.
        if max < l || min > u {
            return empty;
        }
        let deg = 180.0 / std::f64::consts::PI;
        let c = deg * deg / (REFERENCE_PERIOD_S * REFERENCE_NOISE_DEG * REFERENCE_NOISE_DEG);
        let q = |span: f64| (span / w).powi(4) / c;
        Self {
            span: now,
            // Unbounded where the clamp holds the span inside the band.
            lo: if min >= l {
                f64::NEG_INFINITY
            } else {
                q(l) * (1.0 + MARGIN)
            },
            hi: if max <= u {
                f64::INFINITY
            } else {
                q(u) * (1.0 - MARGIN)
            },
        }
    }

    /// True where the span `now` (s) stays for a noise variance times
    /// sample period `q` (rad² s); false where the gate cannot tell
    /// (then compute the span). NaN never stays.
    #[inline(always)]
    pub(crate) fn keeps(&self, now: f64, q: f64) -> bool {
        // `&`: three comparisons and one branch.
        (now == self.span) & (q >= self.lo) & (q <= self.hi)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_rng::XorShift;

    const H: f64 = 0.1;

    /// The step's own test: does the span `now` stay for the noise
    /// variance `v` (rad²) at period `p` (s)?
    fn stays(d: &DerivativeConfig, v: f64, p: f64, now: f64) -> bool {
        let span = d.span_for(v.sqrt(), p);
        #[allow(clippy::neg_cmp_op_on_partial_ord)]
        let stays = !((span - now).abs() > H * now);
        stays
    }

    fn config(w: f64, min: f64, max: f64) -> DerivativeConfig {
        DerivativeConfig {
            window_s: w,
            adaptive_span: true,
            min_window_s: min,
            max_window_s: max,
            ..DerivativeConfig::default()
        }
    }

    /// The variance at which the span `now` stops staying, found by
    /// bisection on the doubles between `a` (stays) and `b` (does not).
    fn edge(d: &DerivativeConfig, p: f64, now: f64, mut a: f64, mut b: f64) -> f64 {
        for _ in 0..200 {
            let m = 0.5 * (a + b);
            if m == a || m == b {
                break;
            }
            if stays(d, m, p, now) {
                a = m;
            } else {
                b = m;
            }
        }
        a
    }

    /// Wherever the gate says "stays", the full computation agrees: over
    /// random configs, spans and noise, and at the doubles around the
    /// computation's own edges, where a gate without its margins would
    /// answer wrongly. And it answers for most noise inside the band.
    #[test]
    fn the_gate_keeps_only_what_the_computation_keeps() {
        let mut rng = XorShift(0x5eed_5a11);
        let (mut kept, mut inside, mut edges) = (0u32, 0u32, 0u32);
        for case in 0..4000 {
            let w = 0.05 + 0.6 * rng.unit();
            let min = 0.5 * w * rng.unit();
            let max = min + w * rng.unit();
            let d = config(w, min, max);
            let p = [0.05, 0.005, 0.01 + 0.09 * rng.unit()][case % 3];
            // Spans at the clamp's ends, and between.
            let now = match case % 4 {
                0 => min,
                1 => max,
                _ => min + (max - min) * rng.unit(),
            };
            let gate = SpanGate::new(&d, H, now);
            // The variance of the span `now`, unclamped.
            let v_now = {
                let deg = 180.0 / std::f64::consts::PI;
                let c = deg * deg / (REFERENCE_PERIOD_S * REFERENCE_NOISE_DEG.powi(2));
                (now / w).powi(4) / c / p
            };
            let mut check = |v: f64| {
                let gated = gate.keeps(now, v * p);
                if gated {
                    kept += 1;
                    assert!(
                        stays(&d, v, p, now),
                        "kept a span the step moves: w {w} min {min} max {max} \
                         now {now} v {v:e} p {p}"
                    );
                }
                gated
            };
            for _ in 0..20 {
                // From a thousandth to a thousand times the span's noise.
                let v = v_now * 10f64.powf(6.0 * rng.unit() - 3.0);
                check(v);
                // Well inside the band (±5 % of the span: ±20 % of σ² dt).
                let v = v_now * (0.8 + 0.4 * rng.unit());
                if check(v) {
                    inside += 1;
                }
            }
            // The computation's edges, and the doubles either side.
            for (a, b) in [(v_now, v_now * 16.0), (v_now, v_now / 16.0)] {
                if stays(&d, a, p, now) && !stays(&d, b, p, now) {
                    edges += 1;
                    let e = edge(&d, p, now, a, b);
                    let mut x = e;
                    for _ in 0..4 {
                        check(x);
                        x = if b > a { x.next_down() } else { x.next_up() };
                    }
                    let mut x = e;
                    for _ in 0..4 {
                        x = if b > a { x.next_up() } else { x.next_down() };
                        check(x);
                    }
                }
            }
            for v in [
                0.0,
                -0.0,
                f64::INFINITY,
                f64::NAN,
                f64::MIN_POSITIVE,
                f64::MAX,
            ] {
                check(v);
            }
        }
        assert!(edges > 2000, "edges found: {edges}");
        // Inside the band the gate answers nearly always (it does not only
        // when `now` is at a clamp and the noise asks for the other side).
        assert!(
            inside > 4000 * 20 * 8 / 10,
            "answered inside the band: {inside}"
        );
        assert!(kept > inside);
    }

    /// A span the adaptation does not set (off, or no span) is the
    /// config's whatever the noise: the gate gives the step's own answer
    /// for it, for any noise but NaN.
    #[test]
    fn a_fixed_span_is_the_steps_own_answer() {
        let d = config(0.25, 0.2, 0.5);
        let off = DerivativeConfig {
            adaptive_span: false,
            ..d
        };
        let none = config(0.0, 0.2, 0.5);
        for (cfg, now, stays) in [
            (off, 0.25, true),
            (off, 0.27, true),
            (off, 0.3, false),
            (off, 0.0, false),
            (none, 0.0, true),
            (none, 0.25, false),
        ] {
            assert_eq!(stays, self::stays(&cfg, 1e-6, 0.05, now), "{now}");
            let gate = SpanGate::new(&cfg, H, now);
            for q in [0.0, 1e-12, 1e-6, 1.0, f64::INFINITY] {
                assert_eq!(gate.keeps(now, q), stays, "{now} {q}");
            }
            assert!(!gate.keeps(now, f64::NAN));
            assert!(!gate.keeps(now + 0.01, 0.0));
        }
    }

    /// An adaptive span the step cannot follow by the gate's reasoning
    /// gets a gate that never answers.
    #[test]
    fn a_gate_answers_only_for_an_adaptive_span() {
        // 0.1° at 20 Hz: the span `window_s` itself.
        let d = config(0.25, 0.2, 0.5);
        let q = REFERENCE_NOISE_DEG.to_radians().powi(2) * REFERENCE_PERIOD_S;
        assert!(SpanGate::new(&d, H, 0.25).keeps(0.25, q));
        assert!(!SpanGate::new(&d, H, 0.25).keeps(0.3, q));
        for (cfg, h, now) in [
            (d, H, 0.0),
            (d, H, f64::NAN),
            (d, 0.0, 0.25),
            (d, 0.6, 0.25),
            (config(f64::INFINITY, 0.2, 0.5), H, 0.25),
        ] {
            let gate = SpanGate::new(&cfg, h, now);
            for q in [0.0, 1e-9, q, 1e-6, 1e-3, 1.0] {
                assert!(!gate.keeps(now, q));
            }
        }
        assert!(!SpanGate::NONE.keeps(0.25, 1e-6));
    }
}
