//! The anchor: the leading wheels' vertical velocities corrected with the
//! ground the trailing wheels are on ([`crate::config::PreviewConfig::anchor`]).
//!
//! On ground that is not a plane, every ground-plane estimator has an
//! error in the common vertical motion of the four wheels. But the height
//! differences between the wheels are exact kinematics, and the rear wheel
//! on each side rolls over the ground its front wheel recorded: so the
//! trailing wheel's true vertical velocity (the recorded slope times its
//! speed) measures the estimator's common error, which is then taken off
//! the leading wheels.

use crate::avx::Avx;
use crate::config::PreviewConfig;
use crate::geometry::WHEELS;
use crate::preview::{Preview, Sides};
use crate::slope::Progress;

/// The anchor's state: the estimator's common error, smoothed.
#[derive(Debug, Clone)]
pub struct Anchor {
    /// The estimator's common error in vertical velocity, m/s, as the
    /// trailing wheels on recorded ground show it (smoothed).
    err: f64,
    /// Last (dt, 1 - exp(-dt/τ)) of the smoothing, to skip `exp` when the
    /// rate is steady.
    cache: (f64, f64),
}

impl Default for Anchor {
    fn default() -> Self {
        Self {
            err: 0.0,
            cache: (f64::NAN, 0.0),
        }
    }
}

impl Anchor {
    /// Forget the error.
    pub fn reset(&mut self) {
        self.err = 0.0;
    }

    /// Correct the leading wheels' vertical velocities with the trailing
    /// wheels' recorded ground. A trailing wheel's true vertical velocity
    /// is M'(x_trail) ẋ_trail (M: the profile its leading wheel recorded);
    /// the estimator's differs from it by the estimator's common error,
    /// which is then taken off the leading wheels too. Equivalently, the
    /// leading wheel's height is M(x_trail) plus the exact kinematic height
    /// difference of the two wheels.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    pub(crate) fn apply<S: Sides>(
        &mut self,
        cfg: &PreviewConfig,
        preview: &mut Preview,
        progress: &Progress,
        dt: f64,
        ax: &[f64; WHEELS],
        axr: &[f64; WHEELS],
        base: &[f64; WHEELS],
        avx: Option<Avx>,
        vz: &mut [f64; WHEELS],
    ) {
        // Each side's call is written out, so that it is compiled with its
        // side (and, for `Forward` and `Reverse`, its wheels) as constants.
        let sides = [
            side_error::<S>(cfg, preview, progress, 0, ax, axr, base, avx, vz),
            side_error::<S>(cfg, preview, progress, 1, ax, axr, base, avx, vz),
        ];
        let mut err = [0.0; 2];
        let mut n = 0.0;
        let mut leads = [None; 2];
        for side in 0..2 {
            if let Some((e, lead)) = sides[side] {
                err[side] = e;
                leads[side] = Some(lead);
                n += 1.0;
            }
        }
        if n == 0.0 {
            return;
        }
        // The estimator's error is one vertical velocity shared by all
        // wheels (its ground-plane offset rate): average the sides, then
        // smooth it, since each side's reading carries the IMU's noise twice.
        let tau = cfg.anchor_tau_s;
        let alpha = if tau <= 0.0 {
            1.0
        } else if dt == self.cache.0 {
            self.cache.1
        } else {
            let alpha = 1.0 - (-dt / tau).exp();
            self.cache = (dt, alpha);
            alpha
        };
        // n is 1 or 2: a multiply, exactly the division.
        let common = (err[0] + err[1]) * if n == 2.0 { 0.5 } else { 1.0 };
        self.err += alpha * (common - self.err);
        // Taken off the leading wheels, and 0 off the others (`v - 0` is
        // `v`, signed zeros and NaN included): the four rates are written
        // as one, for the pivot speeds to read as one (a narrower write
        // under a wider read would wait for memory).
        let err = self.err;
        let off: [f64; WHEELS] = std::array::from_fn(|i| {
            if (leads[0] == Some(i)) | (leads[1] == Some(i)) {
                err
            } else {
                0.0
            }
        });
        match avx {
            Some(avx) => avx.sub4(vz, &off),
            None => {
                for i in 0..WHEELS {
                    vz[i] -= off[i];
                }
            }
        }
    }
}

/// One side's reading of the estimator's error (m/s) and its leading
/// wheel, if its trailing wheel is on recorded ground: the trailing
/// wheel's vertical velocity against its true one, the recorded slope
/// times its speed.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn side_error<S: Sides>(
    cfg: &PreviewConfig,
    preview: &Preview,
    progress: &Progress,
    side: usize,
    ax: &[f64; WHEELS],
    axr: &[f64; WHEELS],
    base: &[f64; WHEELS],
    avx: Option<Avx>,
    vz: &[f64; WHEELS],
) -> Option<(f64, usize)> {
    let (lead, trail) = S::lead_trail(side, base)?;
    let x_trail = preview.odometry_m[side] + ax[trail];
    let m = preview.memory[side].slope_with(x_trail, 0.5 * cfg.baseline_m, avx)?;
    let v_trail = progress.last(side).unwrap_or(base[trail]) + axr[trail];
    Some((vz[trail] - m * v_trail, lead))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::preview::{EachSide, Forward, Reverse};

    /// The AVX copy writes the four corrected rates as one; they are the
    /// portable loop's, bit for bit (signed zeros, infinities and NaN
    /// included), however the sides drive, and only the leading wheels'
    /// change.
    #[test]
    fn both_copies_correct_the_rates_alike() {
        let Some(avx) = Avx::detect() else {
            return;
        };
        let cfg = PreviewConfig::default();
        let mut preview = Preview::new(cfg.cell_m);
        for m in preview.memory.iter_mut() {
            m.write_line((-0.5, 0.0), (0.5, 0.03));
        }
        let progress = Progress::new(1.0);
        let ax = [0.2, 0.2, -0.2, -0.2];
        let axr = [0.01, -0.02, 0.03, 0.0];
        let edges = [0.0, -0.0, 1e-300, -0.7, f64::INFINITY, f64::NAN];
        let mut rng = crate::test_rng::XorShift(0x0bad_5eed_1234_5678);
        let mut changed = 0;
        for case in 0..3000 {
            let base: [f64; WHEELS] = match case % 3 {
                0 => [0.1, 0.12, 0.1, 0.12],
                1 => [-0.1, -0.12, -0.1, -0.12],
                _ => [0.1, -0.1, 0.1, -0.1],
            };
            let vz: [f64; WHEELS] = std::array::from_fn(|i| {
                if case % 7 == i {
                    edges[case % edges.len()]
                } else {
                    0.2 * rng.unit() - 0.1
                }
            });
            let (mut a, mut b) = (Anchor::default(), Anchor::default());
            let (mut va, mut vb) = (vz, vz);
            for (anchor, v, avx) in [(&mut a, &mut va, Some(avx)), (&mut b, &mut vb, None)] {
                let (p, g) = (&mut preview, &progress);
                match case % 3 {
                    0 => anchor.apply::<Forward>(&cfg, p, g, 0.05, &ax, &axr, &base, avx, v),
                    1 => anchor.apply::<Reverse>(&cfg, p, g, 0.05, &ax, &axr, &base, avx, v),
                    _ => anchor.apply::<EachSide>(&cfg, p, g, 0.05, &ax, &axr, &base, avx, v),
                }
            }
            assert_eq!(va.map(f64::to_bits), vb.map(f64::to_bits), "case {case}");
            // Forward, the rear wheels trail; in reverse, the front ones;
            // turning (the left side forward), the left rear and right
            // front.
            let trailing = [[2, 3], [0, 1], [2, 1]][case % 3];
            for i in trailing {
                assert_eq!(va[i].to_bits(), vz[i].to_bits(), "case {case}");
            }
            changed += usize::from(va.map(f64::to_bits) != vz.map(f64::to_bits));
        }
        assert!(changed > 1000, "{changed}");
    }
}
