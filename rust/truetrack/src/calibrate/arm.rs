//! The arm's length from a straight drive over an obstacle under one side.
//!
//! Every height the kinematics give scales with the arm ℓ, and so does the
//! along-track distance between a side's front and rear wheel (the
//! wheelbase, `2 ℓ cos φ`); the distance the rover travels comes from the
//! wheels' speeds instead. An arm that is 3 % off puts every slope the
//! controller measures 3 % off, and on 45° ramps that alone turns the rover
//! by about 0.6° (docs/paper.md, *Model mismatch*). What shows the error is
//! the rear wheel: it crosses the ground its front wheel crossed, one
//! wheelbase of travel later. With the other side's wheels on level ground
//! as the height reference, the obstacle side's front and rear wheel each
//! trace the obstacle's profile against the side's travel (the sides'
//! mean odometry and the IMU's heading, [`estimate`]); the shift
//! that lays the rear wheel's trace on the front wheel's is the wheelbase's
//! error in the odometry's own metres, and the arm that makes the two agree
//! (`ℓ (W + δ) / W`) puts the slopes right as well, since a slope is a
//! height over a distance travelled (an error in the wheel radius, which
//! scales the odometry, is taken up the same way).
//!
//! Both wheels' heights come from the same sensors through the same delay,
//! so a lag shifts both traces alike and the registration does not see it.

use truetrack_core::heading::wrap;
use truetrack_core::kinematics::along_track;
use truetrack_core::Geometry;

/// One controller step of the drive: what the registration needs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DriveStep {
    /// Each side's odometry (left, right), m.
    pub odometry_m: [f64; 2],
    /// The wheels' kinematic heights (FL, FR, RL, RR), m, in a level frame.
    pub height_m: [f64; 4],
    /// The pitch the step used, rad (the IMU's offset taken off).
    pub pitch: f64,
    /// The rocker angle the step used, rad (the encoder's zero taken off).
    pub rocker: f64,
    /// The IMU's yaw, rad (counter-clockwise), unwrapped.
    pub yaw: f64,
    /// The straight stretch of driving the step belongs to: a turn, a
    /// stop, reversing or a gap in the log starts another.
    pub stretch: u32,
}

/// What one crossing of an obstacle gives.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Crossing {
    /// The side the obstacle was under (0 left, 1 right).
    pub side: usize,
    /// The obstacle's relief on that side, m.
    pub relief_m: f64,
    /// The rear wheel's samples matched against the front wheel's trace.
    pub matched: usize,
    /// The wheelbase the geometry gives over the drive, m.
    pub wheelbase_m: f64,
    /// How much further the rear wheel went than that wheelbase before it
    /// met the front wheel's ground, m.
    pub shift_m: f64,
    /// Its standard error, m (from the fit's residual and the trace's
    /// slopes; the residual's correlation makes it a lower bound).
    pub shift_se_m: f64,
    /// The RMS of the traces' difference at the best shift, m.
    pub residual_m: f64,
    /// The arm that makes the wheelbase agree, m.
    pub arm_m: f64,
}

impl Crossing {
    /// The arm's standard error, m: the shift's, scaled as the arm is.
    pub fn arm_se_m(&self) -> f64 {
        self.arm_m * self.shift_se_m / (self.wheelbase_m + self.shift_m)
    }
}

/// The arm's estimate: every crossing's, and their combination.
#[derive(Debug, Clone, PartialEq)]
pub struct ArmEstimate {
    /// The crossings, in the log's order.
    pub crossings: Vec<Crossing>,
    /// The arm, m: the crossings' mean weighted by their inverse
    /// variances.
    pub arm_m: f64,
    /// Its standard error, m.
    pub arm_se_m: f64,
}

/// Why a drive gives no arm.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ArmError {
    /// Neither side had an obstacle with level ground beside it.
    #[error(
        "no obstacle under one side with level ground under the other (relief {left_m:.3} m on \
         the left, {right_m:.3} m on the right; at least {MIN_RELIEF_M} m under one side, and \
         the other side's front and rear wheel within {MAX_LEVEL_SPREAD_M} m of each other)"
    )]
    NoObstacle {
        /// Relief on the left, m.
        left_m: f64,
        /// Relief on the right, m.
        right_m: f64,
    },
    /// The rear wheel did not cross (all of) what the front wheel did.
    #[error(
        "the rear wheel did not finish crossing the obstacle (relief {rear_m:.3} m under it, \
         {front_m:.3} m under the front wheel)"
    )]
    Unfinished {
        /// The front wheel's relief, m.
        front_m: f64,
        /// The rear wheel's, m.
        rear_m: f64,
    },
    /// The obstacle nowhere climbs or falls by a 10 % grade: its crossing
    /// gives too little to register.
    #[error(
        "the obstacle ({relief_m:.3} m of relief) rises too gently to register: a board or a \
         ramp with flanks of 10 % or steeper"
    )]
    Gentle {
        /// Its relief, m.
        relief_m: f64,
    },
    /// The traces overlap too little, or the best shift is at the edge
    /// of the search.
    #[error("the rear wheel's trace does not match the front wheel's within ±{max_shift_m:.3} m")]
    NoMatch {
        /// The search's half width, m.
        max_shift_m: f64,
    },
}

/// Relief under the obstacle side the drive needs, m.
pub const MIN_RELIEF_M: f64 = 0.03;

/// The level side's front and rear wheel must stay within this of each
/// other (5th to 95th percentile), m.
pub const MAX_LEVEL_SPREAD_M: f64 = 0.015;

/// A trace climbs or falls where its slope over ±[`SLOPE_HALF_M`] is at
/// least this (a 10 % grade: an obstacle's flanks, not the IMU's noise).
const SLOPED: f64 = 0.1;

/// The half span of that slope, m.
const SLOPE_HALF_M: f64 = 0.05;

/// The rear wheel's relief must be at least this share of the front's.
const CROSSED: f64 = 0.7;

/// The search's half width, as a share of the wheelbase.
const MAX_SHIFT: f64 = 0.1;

/// The search's grid, m.
const GRID_M: f64 = 2.5e-4;

/// The 5th-to-95th percentile range.
fn spread(v: impl Iterator<Item = f64>) -> f64 {
    let mut v: Vec<f64> = v.collect();
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(f64::total_cmp);
    let at = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize];
    at(0.95) - at(0.05)
}

/// A trace: heights (m) by along-track position (m), sorted.
struct Trace {
    x: Vec<f64>,
    h: Vec<f64>,
}

impl Trace {
    fn new(mut pts: Vec<(f64, f64)>) -> Self {
        pts.sort_by(|a, b| a.0.total_cmp(&b.0));
        Self {
            x: pts.iter().map(|p| p.0).collect(),
            h: pts.iter().map(|p| p.1).collect(),
        }
    }

    /// The height at `x`, linearly interpolated, inside the trace.
    fn at(&self, x: f64) -> Option<f64> {
        let n = self.x.len();
        if n < 2 || x < self.x[0] || x > self.x[n - 1] {
            return None;
        }
        let k = self.x.partition_point(|&v| v <= x).clamp(1, n - 1);
        let (x0, x1) = (self.x[k - 1], self.x[k]);
        let f = if x1 > x0 { (x - x0) / (x1 - x0) } else { 0.0 };
        Some(self.h[k - 1] + f * (self.h[k] - self.h[k - 1]))
    }

    /// The trace's slope at `x`, over `±half` m.
    fn slope(&self, x: f64, half: f64) -> Option<f64> {
        Some((self.at(x + half)? - self.at(x - half)?) / (2.0 * half))
    }

    /// Whether the trace climbs or falls at `x` ([`SLOPED`]).
    fn climbs(&self, x: f64) -> bool {
        self.slope(x, SLOPE_HALF_M)
            .is_some_and(|d| d.abs() >= SLOPED)
    }
}

/// The mean-removed mean square of `rear − front(x − shift)` and the count.
fn misfit(front: &Trace, rear: &[(f64, f64)], shift: f64) -> (f64, usize) {
    let (mut s, mut s2, mut n) = (0.0, 0.0, 0usize);
    for &(x, h) in rear {
        if let Some(f) = front.at(x - shift) {
            let e = h - f;
            s += e;
            s2 += e * e;
            n += 1;
        }
    }
    if n == 0 {
        return (f64::INFINITY, 0);
    }
    let m = s / n as f64;
    (s2 / n as f64 - m * m, n)
}

/// The IMU's yaw `yaw` (rad, wrapped) unwrapped against the last one seen
/// (`state`: that yaw as measured and unwrapped), so that a turn through
/// ±π keeps counting.
pub fn unwrap_yaw(state: &mut Option<(f64, f64)>, yaw: f64) -> f64 {
    let (last, turned) = state.unwrap_or((yaw, yaw));
    let turned = turned + wrap(yaw - last);
    *state = Some((yaw, turned));
    turned
}

/// Steps a straight stretch needs before it is tried.
pub const MIN_STEPS: usize = 40;

/// A commanded yaw rate above this is a turn, rad/s: it ends a straight
/// stretch.
pub const TURNING: f64 = 0.02;

/// The arm from a log's forward drives: each obstacle a straight stretch
/// crossed under one side with level ground under the other (its
/// [`Segment`]) is a crossing, and the crossings are combined. Without
/// one, the error of the segment that came closest (a failed match before
/// no obstacle).
pub fn estimate(g: &Geometry, steps: &[DriveStep]) -> Result<ArmEstimate, ArmError> {
    let mut crossings = Vec::new();
    let mut closest: Option<ArmError> = None;
    for stretch in steps.chunk_by(|a, b| a.stretch == b.stretch) {
        crossings_in(g, stretch, &mut crossings, &mut closest);
    }
    combine(crossings, closest)
}

/// The crossings of one straight stretch, one per [`Segment`] (into
/// `crossings`; each failure into `closest`). A stretch without a
/// segment is tried whole, for the reliefs its error reports.
pub fn crossings_in(
    g: &Geometry,
    stretch: &[DriveStep],
    crossings: &mut Vec<Crossing>,
    closest: &mut Option<ArmError>,
) {
    if stretch.len() < MIN_STEPS {
        return;
    }
    let segs = segments(g, stretch);
    let whole = [Segment {
        steps: 0..stretch.len(),
        open: false,
    }];
    for seg in if segs.is_empty() { &whole[..] } else { &segs } {
        let part = &stretch[seg.steps.clone()];
        if part.len() < MIN_STEPS {
            continue;
        }
        match crossing(g, part) {
            Ok(c) => crossings.push(c),
            Err(e) => *closest = Some(closer(closest.take(), e)),
        }
    }
}

/// A stretch's steps around one obstacle, or around several whose
/// crossings overlap: from [`MARGIN_M`] before a front wheel starts to
/// climb or fall (by a 10 % grade) to [`MARGIN_M`] after its rear wheel
/// has followed it, against the stretch's mean travel. Apart,
/// an obstacle under one side and one under the other later on are two
/// crossings, each with level ground beside it; overlapping, they are one
/// segment, which gives none.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Segment {
    /// The segment's steps, indices into the stretch.
    pub steps: std::ops::Range<usize>,
    /// The stretch ends before the segment would: its rear wheel has not
    /// yet followed (a window of a longer drive).
    pub open: bool,
}

/// Travel before a segment's first climb and after its rear wheel's
/// last, m: the registration's search twice over, and some level ground.
pub const MARGIN_M: f64 = 0.2;

/// A stretch's segments, in order (see [`Segment`]).
pub fn segments(g: &Geometry, steps: &[DriveStep]) -> Vec<Segment> {
    let n = steps.len();
    if n < 2 {
        return Vec::new();
    }
    let travel: Vec<f64> = steps
        .iter()
        .map(|s| 0.5 * (s.odometry_m[0] + s.odometry_m[1]))
        .collect();
    // Where either front wheel climbs or falls: the slope of the two front
    // wheels' height difference (the body's own height and pitch cancel,
    // and the rear wheels do not enter, so a rear wheel's climb is not a
    // climb of its own).
    let mut base = 0.0;
    let mut pts = Vec::with_capacity(n);
    for (s, &t) in steps.iter().zip(&travel) {
        let ax = along_track(g, s.pitch, s.rocker);
        base += 0.5 * (ax[0] + ax[1] - ax[2] - ax[3]);
        pts.push((t + 0.5 * (ax[0] + ax[1]), s.height_m[0] - s.height_m[1]));
    }
    let fronts = Trace::new(pts.clone());
    let sloped: Vec<bool> = pts.iter().map(|&(x, _)| fronts.climbs(x)).collect();
    let wheelbase = base / n as f64;
    // Travel spans from each climb to its rear wheel's, merged where they
    // overlap.
    let mut spans: Vec<(f64, f64)> = Vec::new();
    for k in (0..n).filter(|&k| sloped[k]) {
        let (lo, hi) = (travel[k] - MARGIN_M, travel[k] + wheelbase + MARGIN_M);
        match spans.last_mut() {
            Some(last) if lo <= last.1 => last.1 = last.1.max(hi),
            _ => spans.push((lo, hi)),
        }
    }
    let end = travel[n - 1];
    spans
        .into_iter()
        .filter_map(|(lo, hi)| {
            let first = travel.iter().position(|&t| t >= lo)?;
            let last = travel.iter().rposition(|&t| t <= hi)?;
            (last >= first).then(|| Segment {
                steps: first..last + 1,
                open: hi > end,
            })
        })
        .collect()
}

/// The crossings' arm, their mean weighted by their inverse variances;
/// without one, `closest` (or no obstacle).
pub fn combine(
    crossings: Vec<Crossing>,
    closest: Option<ArmError>,
) -> Result<ArmEstimate, ArmError> {
    if crossings.is_empty() {
        return Err(closest.unwrap_or(ArmError::NoObstacle {
            left_m: 0.0,
            right_m: 0.0,
        }));
    }
    let w: Vec<f64> = crossings
        .iter()
        .map(|c| 1.0 / (c.arm_se_m() * c.arm_se_m()).max(f64::MIN_POSITIVE))
        .collect();
    let sw: f64 = w.iter().sum();
    let arm_m = crossings
        .iter()
        .zip(&w)
        .map(|(c, w)| c.arm_m * w)
        .sum::<f64>()
        / sw;
    Ok(ArmEstimate {
        crossings,
        arm_m,
        arm_se_m: sw.sqrt().recip(),
    })
}

/// Of two segments' errors, the one that came closer to a crossing: a
/// failed match, else the larger reliefs seen.
pub fn closer(a: Option<ArmError>, b: ArmError) -> ArmError {
    match (a, b) {
        (Some(m @ ArmError::NoMatch { .. }), _) => m,
        (
            Some(ArmError::NoObstacle { left_m, right_m }),
            ArmError::NoObstacle {
                left_m: l,
                right_m: r,
            },
        ) => ArmError::NoObstacle {
            left_m: left_m.max(l),
            right_m: right_m.max(r),
        },
        (_, b) => b,
    }
}

/// The crossing of one segment of a straight stretch (or of a whole
/// stretch; at least [`MIN_STEPS`] steps).
pub fn crossing(g: &Geometry, steps: &[DriveStep]) -> Result<Crossing, ArmError> {
    // Each side's front and rear wheel heights above the other side's
    // mean (the level side: the body's own height cancels).
    let sides = [(0usize, 2usize), (1, 3)];
    let level = |side: usize| {
        let (f, r) = sides[side];
        spread(steps.iter().map(|s| s.height_m[f] - s.height_m[r]))
    };
    let above = |s: &DriveStep, side: usize, wheel: usize| {
        let (f, r) = sides[1 - side];
        s.height_m[wheel] - 0.5 * (s.height_m[f] + s.height_m[r])
    };
    let relief: [f64; 2] =
        std::array::from_fn(|side| spread(steps.iter().map(|s| above(s, side, sides[side].0))));
    let side = (0..2)
        .filter(|&s| relief[s] >= MIN_RELIEF_M && level(1 - s) <= MAX_LEVEL_SPREAD_M)
        .max_by(|&a, &b| relief[a].total_cmp(&relief[b]))
        .ok_or(ArmError::NoObstacle {
            left_m: relief[0],
            right_m: relief[1],
        })?;
    let (f, r) = sides[side];
    // The rear wheel must have crossed what the front wheel did (a drive,
    // or a window of one, that ends between the two gives no crossing).
    let rear_relief = spread(steps.iter().map(|s| above(s, side, r)));
    if rear_relief < CROSSED * relief[side] {
        return Err(ArmError::Unfinished {
            front_m: relief[side],
            rear_m: rear_relief,
        });
    }
    let mut front = Vec::with_capacity(steps.len());
    let mut rear = Vec::with_capacity(steps.len());
    let mut base = 0.0;
    for s in steps {
        let ax = along_track(g, s.pitch, s.rocker);
        // The side's pivot's travel: the chassis centre's (the mean of
        // the sides' odometry) plus half the pivots' spacing times the
        // heading's change (two points of a rigid body ρ apart across
        // differ in forward speed by ω ρ, skidding or not). Wheels that
        // slip on the obstacle drag one side's odometry and push the
        // other's the other way; the mean takes most of that out.
        let o = 0.5 * (s.odometry_m[0] + s.odometry_m[1])
            + [-0.5, 0.5][side] * g.rho_m * (s.yaw - steps[0].yaw);
        front.push((o + ax[f], above(s, side, f)));
        rear.push((o + ax[r], above(s, side, r)));
        base += ax[f] - ax[r];
    }
    let wheelbase = base / steps.len() as f64;
    let front = Trace::new(front);
    let max_shift = MAX_SHIFT * wheelbase;
    // Only the obstacle and its surroundings are registered: the front
    // trace's span where it climbs or falls, widened by the search and
    // as much again. Level driving before and after it then counts for
    // nothing, however long (through the traces' mean offset it would
    // otherwise weigh in).
    let sloped = front.x.iter().filter(|&&x| front.climbs(x));
    let (lo, hi) = sloped.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &x| {
        (lo.min(x), hi.max(x))
    });
    if lo > hi {
        return Err(ArmError::Gentle {
            relief_m: relief[side],
        });
    }
    let margin = 2.0 * max_shift;
    rear.retain(|&(x, _)| x >= lo - margin && x <= hi + margin);
    let cells = (max_shift / GRID_M).round() as i64;
    let at = |k: i64| k as f64 * GRID_M;
    let need = rear.len() / 2;
    let mut best: Option<(i64, f64)> = None;
    for k in -cells..=cells {
        let (m, n) = misfit(&front, &rear, at(k));
        if n >= need && best.is_none_or(|(_, b)| m < b) {
            best = Some((k, m));
        }
    }
    let no_match = ArmError::NoMatch {
        max_shift_m: max_shift,
    };
    let (k, m0) = best.ok_or(no_match.clone())?;
    if k.abs() == cells {
        return Err(no_match);
    }
    // A parabola through the best grid point and its neighbours.
    let (m_lo, _) = misfit(&front, &rear, at(k - 1));
    let (m_hi, _) = misfit(&front, &rear, at(k + 1));
    let curv = m_lo - 2.0 * m0 + m_hi;
    let frac = if curv > 0.0 {
        (0.5 * (m_lo - m_hi) / curv).clamp(-0.5, 0.5)
    } else {
        0.0
    };
    let shift = at(k) + frac * GRID_M;
    let (m, matched) = misfit(&front, &rear, shift);
    // Standard error: residual over the root of the summed squared slopes
    // (the shift's sensitivity), slopes over 1 cm.
    let ss: f64 = rear
        .iter()
        .filter_map(|&(x, _)| front.slope(x - shift, 0.005))
        .map(|d| d * d)
        .sum();
    let residual = m.max(0.0).sqrt();
    let shift_se = if ss > 0.0 {
        residual / ss.sqrt()
    } else {
        f64::INFINITY
    };
    Ok(Crossing {
        side,
        relief_m: relief[side],
        matched,
        wheelbase_m: wheelbase,
        shift_m: shift,
        shift_se_m: shift_se,
        residual_m: residual,
        arm_m: g.arm_m * (wheelbase + shift) / wheelbase,
    })
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use truetrack_core::kinematics::heights_exact;

    /// A step of a level rover standing on level ground.
    pub(crate) const LEVEL: DriveStep = DriveStep {
        odometry_m: [0.0; 2],
        height_m: [0.0; 4],
        pitch: 0.0,
        rocker: 0.0,
        yaw: 0.0,
        stretch: 0,
    };

    /// A 6 cm ramp from `at` to `at + 0.1` m, staying up.
    pub(crate) fn ramp(at: f64) -> impl Fn(f64) -> f64 {
        move |x| 0.06 * ((x - at) / 0.1).clamp(0.0, 1.0)
    }

    /// A straight drive of 2 m, stretch `stretch`, of a rover whose arm is
    /// `true_arm` over a 6 cm ramp (from 1.0 m to 1.1 m) under `side` and
    /// level ground under the other ([`drive_on`]).
    pub(crate) fn drive(true_arm: f64, side: usize, stretch: u32) -> Vec<DriveStep> {
        let (up, level) = (ramp(1.0), |_: f64| 0.0);
        let ground: [&dyn Fn(f64) -> f64; 2] = if side == 0 {
            [&up, &level]
        } else {
            [&level, &up]
        };
        drive_on(true_arm, ground, 400, stretch)
    }

    /// A straight drive of `n` steps of 5 mm, stretch `stretch`, of a
    /// rover whose arm is `true_arm` (its wheels where that arm puts them)
    /// over the ground under each side (left, right: height, m, by
    /// distance, m), seen through the geometry's arm (ORYX 2.0's): the
    /// attitude that puts the true rover's wheels on the ground, by
    /// Newton's method on three height differences, and the heights the
    /// geometry's kinematics give from it. The truth here uses the core's
    /// kinematics, so these tests check the registration's algebra only;
    /// the home simulator's own body (`tests/calibrate.rs`) and MuJoCo
    /// (`tests/mujoco`) check it against rovers that share none of that
    /// model.
    pub(crate) fn drive_on(
        true_arm: f64,
        ground: [&dyn Fn(f64) -> f64; 2],
        n: usize,
        stretch: u32,
    ) -> Vec<DriveStep> {
        let g = Geometry::ORYX2;
        let truth = Geometry {
            arm_m: true_arm,
            ..g
        };
        let pose = |odo: f64, start: [f64; 3]| {
            let miss = |a: [f64; 3]| {
                let z = heights_exact(&truth, a[0], a[1], a[2]);
                let x = along_track(&truth, a[1], a[2]);
                let h: [f64; 4] = std::array::from_fn(|i| ground[i & 1](odo + x[i]));
                [
                    (z[0] - z[2]) - (h[0] - h[2]),
                    (z[1] - z[3]) - (h[1] - h[3]),
                    0.5 * (z[1] + z[3] - z[0] - z[2]) - 0.5 * (h[1] + h[3] - h[0] - h[2]),
                ]
            };
            let det = |j: &[[f64; 3]; 3]| {
                j[0][0] * (j[1][1] * j[2][2] - j[1][2] * j[2][1])
                    - j[0][1] * (j[1][0] * j[2][2] - j[1][2] * j[2][0])
                    + j[0][2] * (j[1][0] * j[2][1] - j[1][1] * j[2][0])
            };
            let mut a = start;
            for _ in 0..30 {
                let m = miss(a);
                let mut j = [[0.0; 3]; 3];
                for c in 0..3 {
                    let mut b = a;
                    b[c] += 1e-7;
                    let mb = miss(b);
                    for row in 0..3 {
                        j[row][c] = (mb[row] - m[row]) / 1e-7;
                    }
                }
                let d = det(&j);
                for c in 0..3 {
                    let mut jc = j;
                    for row in 0..3 {
                        jc[row][c] = m[row];
                    }
                    a[c] -= det(&jc) / d;
                }
            }
            a
        };
        let mut steps = Vec::new();
        let mut a = [0.0; 3];
        for k in 0..n {
            let odo = 0.005 * k as f64;
            a = pose(odo, a);
            let [roll, pitch, rocker] = a;
            steps.push(DriveStep {
                odometry_m: [odo; 2],
                height_m: heights_exact(&g, roll, pitch, rocker),
                pitch,
                rocker,
                yaw: 0.0,
                stretch,
            });
        }
        steps
    }

    /// A known wheelbase error comes back as the arm, from an obstacle
    /// under either side; level ground gives no arm.
    #[test]
    fn a_known_wheelbase_error_comes_back() {
        let g = Geometry::ORYX2;
        for (true_arm, side) in [(0.32, 1), (0.34, 1), (0.33, 0)] {
            let est = estimate(&g, &drive(true_arm, side, 0)).unwrap();
            assert_eq!(est.crossings.len(), 1, "{est:?}");
            assert_eq!(est.crossings[0].side, side);
            assert!((est.arm_m - true_arm).abs() < 2.5e-4, "{true_arm}: {est:?}");
        }
        let flat = vec![LEVEL; 100];
        assert!(matches!(
            estimate(&g, &flat),
            Err(ArmError::NoObstacle { .. })
        ));
    }

    /// A drive that ends after the front wheel crossed and before the rear
    /// wheel did gives no arm, however its noise falls: the rear wheel's
    /// level trace matches any shift that keeps the obstacle off it.
    #[test]
    fn a_drive_that_ends_between_the_wheels_gives_none() {
        let g = Geometry::ORYX2;
        let mut steps = drive(0.32, 1, 0);
        steps.truncate(220);
        for (k, s) in steps.iter_mut().enumerate() {
            for (i, h) in s.height_m.iter_mut().enumerate() {
                *h += 5e-4 * (1.7 * k as f64 + 2.1 * i as f64).sin();
            }
        }
        assert!(
            matches!(estimate(&g, &steps), Err(ArmError::Unfinished { .. })),
            "{:?}",
            estimate(&g, &steps)
        );
    }

    /// One straight drive over an obstacle under the right side and,
    /// later, one under the left: two crossings, each with level ground
    /// beside it. Under both sides at once: none.
    #[test]
    fn obstacles_under_each_side_in_turn_are_two_crossings() {
        let g = Geometry::ORYX2;
        let (left, right) = (ramp(3.0), ramp(1.0));
        let steps = drive_on(0.32, [&left, &right], 900, 0);
        let segs = segments(&g, &steps);
        assert_eq!(segs.len(), 2, "{segs:?}");
        let est = estimate(&g, &steps).unwrap();
        let sides: Vec<usize> = est.crossings.iter().map(|c| c.side).collect();
        assert_eq!(sides, [1, 0], "{est:?}");
        for c in &est.crossings {
            assert!((c.arm_m - 0.32).abs() < 2.5e-4, "{est:?}");
        }
        let (left, right) = (ramp(1.05), ramp(1.0));
        let both = drive_on(0.32, [&left, &right], 400, 0);
        assert_eq!(segments(&g, &both).len(), 1);
        assert!(
            matches!(estimate(&g, &both), Err(ArmError::NoObstacle { .. })),
            "{:?}",
            estimate(&g, &both)
        );
    }

    /// A log that crosses the obstacle under the right side, turns (a
    /// stretch too short to try) and crosses it back under the left gives
    /// two crossings and their combination.
    #[test]
    fn crossings_under_either_side_combine() {
        let g = Geometry::ORYX2;
        let mut log = drive(0.32, 1, 0);
        log.extend(drive(0.32, 1, 1).into_iter().take(10));
        log.extend(drive(0.32, 0, 2));
        let est = estimate(&g, &log).unwrap();
        let sides: Vec<usize> = est.crossings.iter().map(|c| c.side).collect();
        assert_eq!(sides, [1, 0], "{est:?}");
        assert!((est.arm_m - 0.32).abs() < 2.5e-4, "{est:?}");
        assert!(est.arm_se_m < est.crossings[0].arm_se_m(), "{est:?}");
    }
}
