//! The ground each side's leading wheel measured, by distance travelled:
//! the memory the preview ([`crate::preview`]) and the anchor
//! ([`crate::anchor`]) read.
//!
//! Each side keeps the height profile its leading wheel measured (its
//! pseudo-global height, anchored), indexed by distance travelled along
//! the track (odometry from the wheel speeds), in a fixed ring of cells.
//! Least-squares slopes over a window of it ([`TerrainMemory::slope`]) are
//! fitted directly: a window of up to 16 cells (the default's is 9) is a
//! fixed sequence of vector operations over the cells' contiguous slots,
//! with no state kept from step to step and no loop. It works in reverse
//! as well: then the rear wheel leads.

use crate::avx::Avx;
use crate::geometry::WHEELS;

/// Cells in one side's memory. With the default 5 mm cell, 2.56 m of track.
pub const CELLS: usize = 512;
const _: () = assert!(CELLS.is_power_of_two());

/// Windows of up to this many cells are fitted in a fixed sequence of
/// vector operations ([`TerrainMemory::slope`]); longer ones cell by cell.
pub const DIRECT_CELLS: usize = 16;
const _: () = assert!(DIRECT_CELLS.is_multiple_of(4) && DIRECT_CELLS <= CELLS / 2);

/// Slots past the ring's end that mirror its first ones, so that the
/// slots of any window of up to [`DIRECT_CELLS`] cells are contiguous.
const PAD: usize = DIRECT_CELLS;

/// Height memory for one side, indexed by terrain coordinate.
#[derive(Debug, Clone)]
pub struct TerrainMemory {
    cell_m: f64,
    /// `1 / cell_m`, per metre (a multiply where a divide would cost more).
    per_m: f64,
    /// The cell each slot was last written for (`i64::MIN`: none).
    id: [i64; CELLS],
    /// Each slot's value, m; slots `CELLS..` repeat slots `..PAD`.
    value: [f64; CELLS + PAD],
    /// The last point written, to fill the cells in between: x (m), its
    /// value, and the cell whose centre is at or below it (`floor(x /
    /// cell_m - 1/2)`, kept so that a write takes one floor, not two).
    last: Option<(f64, f64, i64)>,
    /// Cells `run.0..=run.1` (none if `run.1 < run.0`) are all known:
    /// the run the writes of this pass extended. A window within it needs
    /// no check of its cells; others (after a jump or a reversal onto old
    /// ground) are checked cell by cell.
    run: (i64, i64),
    /// The least-squares slope's weight of each cell of a window of `n ≤
    /// DIRECT_CELLS` cells, `12 (k - (n-1)/2) / (n (n² - 1) cell_m)` for
    /// `k < n`, 0 beyond: 1/m.
    weights: [[f64; DIRECT_CELLS]; DIRECT_CELLS + 1],
    /// `12 / (n (n² - 1) cell_m)` for a fit over `n` cells, 1/m (a table,
    /// so that a fit takes no division).
    fit_scale: [f64; CELLS / 2 + 1],
}

impl TerrainMemory {
    /// An empty memory with cells of `cell_m` metres.
    pub fn new(cell_m: f64) -> Self {
        let fit_scale: [f64; CELLS / 2 + 1] = std::array::from_fn(|n| {
            let n = n as f64;
            12.0 / (n * (n * n - 1.0) * cell_m)
        });
        Self {
            cell_m,
            per_m: 1.0 / cell_m,
            id: [i64::MIN; CELLS],
            value: [0.0; CELLS + PAD],
            last: None,
            run: (0, -1),
            weights: std::array::from_fn(|n| {
                std::array::from_fn(|k| {
                    if k < n && n >= 2 {
                        (k as f64 - 0.5 * (n - 1) as f64) * fit_scale[n]
                    } else {
                        0.0
                    }
                })
            }),
            fit_scale,
        }
    }

    /// Nothing written since the start or the last `clear`.
    pub fn is_empty(&self) -> bool {
        self.last.is_none()
    }

    /// Forget everything.
    pub fn clear(&mut self) {
        self.id = [i64::MIN; CELLS];
        self.last = None;
        self.run = (0, -1);
    }

    /// Ring slot of a cell: `CELLS` is a power of two, so masking the two's
    /// complement bits is `rem_euclid`, negative cells included.
    #[inline]
    fn slot(c: i64) -> usize {
        (c as u64 & (CELLS as u64 - 1)) as usize
    }

    /// Record the value (a height, m) measured at terrain coordinate `x_m`.
    /// Each cell holds the value at its centre, interpolated along the
    /// segment from the previous point written, so a wheel moving more than
    /// a cell per step leaves no holes (a segment longer than a quarter of
    /// the memory restarts it instead). A point that is not finite is not
    /// recorded: every value held is finite.
    #[inline(always)]
    pub fn write(&mut self, x_m: f64, value: f64) {
        self.write_with(x_m, value, None);
    }

    /// [`Self::write`], with the rounding instruction where `avx` says the
    /// CPU has it (the same cells).
    #[inline(always)]
    pub(crate) fn write_with(&mut self, x_m: f64, value: f64, avx: Option<Avx>) {
        // Both finite: `0·x` is ±0 for a finite x and NaN for ±∞ or NaN,
        // so the sum is 0 exactly when both are (four instructions where
        // two `is_finite` tests are eleven).
        #[allow(clippy::float_cmp)]
        if x_m * 0.0 + value * 0.0 != 0.0 {
            return;
        }
        let c = floor_i64_with(x_m * self.per_m - 0.5, avx);
        if let Some((x0, v0, c0)) = self.last {
            let dx = x_m - x0;
            if dx.abs() < 1e-12 {
                return;
            }
            // The cells whose centres lie between the two points: after
            // the last one's cell up to this one's (or the reverse).
            let (first, last) = if dx > 0.0 { (c0 + 1, c) } else { (c + 1, c0) };
            if last - first < (CELLS / 4) as i64 {
                let grad = (value - v0) / dx;
                for k in first..=last {
                    let xc = (k as f64 + 0.5) * self.cell_m;
                    self.set(k, v0 + grad * (xc - x0));
                }
                if first <= last {
                    self.run = extend_run(self.run, first, last);
                }
            }
        }
        self.last = Some((x_m, value, c));
    }

    /// Record a straight profile from `a` to `b` ((x m, height m)), of any
    /// length the memory holds, ending with `b` as the last point written.
    pub fn write_line(&mut self, a: (f64, f64), b: (f64, f64)) {
        let span = (b.0 - a.0).abs();
        if span > 0.45 * CELLS as f64 * self.cell_m {
            return;
        }
        // Pieces shorter than `write`'s limit of a quarter of the memory.
        let pieces = (span / (0.2 * CELLS as f64 * self.cell_m)).ceil().max(1.0) as usize;
        self.last = None;
        for k in 0..=pieces {
            let f = k as f64 / pieces as f64;
            self.write(a.0 + f * (b.0 - a.0), a.1 + f * (b.1 - a.1));
        }
    }

    #[inline]
    fn set(&mut self, c: i64, value: f64) {
        let k = Self::slot(c);
        self.id[k] = c;
        self.value[k] = value;
        if k < PAD {
            self.value[k + CELLS] = value;
        }
    }

    /// The secant slope of the recorded profile from `x0` to `x1` (m), if
    /// both ends are known and apart by at least a tenth of a cell.
    pub fn secant(&self, x0: f64, x1: f64) -> Option<f64> {
        if (x1 - x0).abs() < 0.1 * self.cell_m {
            return None;
        }
        Some((self.read(x1)? - self.read(x0)?) / (x1 - x0))
    }

    /// The least-squares slope of the recorded profile over the cells within
    /// `half_m` of `x_m`, if every one of them is known (2 to `CELLS / 2`
    /// of them). Centred, so across a kink it errs equally on both sides
    /// and the distance rolled still comes out right; its noise falls as
    /// `half_m^-1.5`.
    ///
    /// A window of up to [`DIRECT_CELLS`] cells is the weighted sum of
    /// its cells' heights (from the first cell's, so that the sum keeps
    /// the digits of the window's relief): four lanes at a time over its
    /// contiguous slots, the lanes past the window weighted 0. That costs
    /// less than keeping sums up to date as the window slides, and has no
    /// loop whose count changes from step to step. `tests/terrain_fit.rs`
    /// holds it to a textbook fit within 1e-12.
    #[inline(always)]
    pub fn slope(&self, x_m: f64, half_m: f64) -> Option<f64> {
        self.slope_with(x_m, half_m, None)
    }

    /// [`Self::slope`], with the AVX form of its sums where `avx` says the
    /// CPU has it (the same bits).
    #[inline(always)]
    pub(crate) fn slope_with(&self, x_m: f64, half_m: f64, avx: Option<Avx>) -> Option<f64> {
        let lo = floor_i64_with((x_m - half_m) * self.per_m - 0.5, avx) + 1;
        let hi = floor_i64_with((x_m + half_m) * self.per_m - 0.5, avx);
        // The unusual cases marked so (`cold::path`): the compiler then
        // keeps the fit's kernel in the step, not out of line.
        if hi - lo < 1 || hi - lo >= (CELLS / 2) as i64 {
            crate::cold::path();
            return None;
        }
        let within = (self.run.0 <= lo) & (hi <= self.run.1);
        if !within && !self.known_cells(lo, hi) {
            crate::cold::path();
            return None;
        }
        let n = (hi - lo + 1) as usize;
        let s = Self::slot(lo);
        // (`fit_each` is cold itself.)
        if n > DIRECT_CELLS {
            return Some(self.fit_each(s, n));
        }
        // Slots `s..s + DIRECT_CELLS` are in the array (`s < CELLS`), and
        // the window's `n` are contiguous there (the mirror past the end).
        let v: &[f64; DIRECT_CELLS] = self.value[s..s + DIRECT_CELLS]
            .try_into()
            .expect("a window's slots are in the array");
        let w = &self.weights[n];
        Some(match avx {
            Some(avx) => avx.fit16(v, w),
            None => fit16(v, w),
        })
    }

    /// The slope over the `n` cells from slot `s`, one by one (a window
    /// longer than [`DIRECT_CELLS`]): `Σ (k - (n-1)/2) y_k` with the
    /// heights from the first cell's.
    #[cold]
    fn fit_each(&self, s: usize, n: usize) -> f64 {
        let base = self.value[s];
        let (mut sy, mut sk) = (0.0, 0.0);
        for k in 0..n {
            let y = self.value[(s + k) & (CELLS - 1)] - base;
            sy += y;
            sk += k as f64 * y;
        }
        (sk - 0.5 * (n - 1) as f64 * sy) * self.fit_scale[n]
    }

    /// Whether every cell of `lo..=hi` (fewer than `CELLS`) is known.
    #[inline]
    fn known_cells(&self, lo: i64, hi: i64) -> bool {
        let n = (hi - lo + 1) as usize;
        let start = Self::slot(lo);
        if start + n <= CELLS {
            known(&self.id[start..start + n], lo)
        } else {
            let first = CELLS - start;
            known(&self.id[start..], lo) && known(&self.id[..n - first], lo + first as i64)
        }
    }

    /// The value recorded at `x_m`, if that cell was written during the
    /// current pass (interpolated with its neighbour when both are known).
    #[inline(always)]
    pub fn read(&self, x_m: f64) -> Option<f64> {
        self.read_with(x_m, None)
    }

    /// [`Self::read`], with the rounding instruction where `avx` says the
    /// CPU has it (the same value).
    #[inline(always)]
    pub(crate) fn read_with(&self, x_m: f64, avx: Option<Avx>) -> Option<f64> {
        let u = x_m * self.per_m - 0.5;
        let c0 = floor_i64_with(u, avx);
        let f = u - c0 as f64;
        let get = |c: i64| {
            let k = Self::slot(c);
            (self.id[k] == c).then_some(self.value[k])
        };
        match (get(c0), get(c0 + 1)) {
            (Some(a), Some(b)) => Some(a + (b - a) * f),
            (Some(a), None) => (f < 0.5).then_some(a),
            (None, Some(b)) => (f >= 0.5).then_some(b),
            (None, None) => None,
        }
    }
}

/// A window's fit from the values `v` (m) of its slots and their weights
/// `w` (1/m, 0 past the window): `Σ w_k (v_k - v_0)`, from the first
/// cell's height so that the sum keeps the digits of the window's relief.
/// Every value is finite, so a lane past the window adds 0·y = 0. Summed
/// as a tree (eight apart, then four, then the last four): four additions
/// deep, where a running sum is fifteen.
#[inline(always)]
pub(crate) fn fit16(v: &[f64; DIRECT_CELLS], w: &[f64; DIRECT_CELLS]) -> f64 {
    let base = v[0];
    let p: [f64; DIRECT_CELLS] = std::array::from_fn(|k| w[k] * (v[k] - base));
    let q: [f64; 8] = std::array::from_fn(|k| p[k] + p[k + 8]);
    let r: [f64; 4] = std::array::from_fn(|k| q[k] + q[k + 4]);
    (r[0] + r[2]) + (r[1] + r[3])
}

/// The known run `run` after cells `first..=last` (fewer than `CELLS /
/// 4`) were written: extended by them where they touch or overlap it
/// (and cut to the `CELLS` the ring holds: those written displaced the
/// cells a ring away), else replaced by them. The usual cases first,
/// cells that continue the run forward or backward, in the general
/// rule's arithmetic ([`extend_run_any`]; a test holds the two equal).
#[inline(always)]
fn extend_run(run: (i64, i64), first: i64, last: i64) -> (i64, i64) {
    let (a, b) = run;
    let ring = CELLS as i64;
    if a <= b {
        if first == b + 1 {
            return (a.max(last - ring + 1), last);
        }
        if last + 1 == a {
            return (first, b.min(first + ring - 1));
        }
    }
    extend_run_any(run, first, last)
}

/// [`extend_run`] for any cells.
#[inline]
fn extend_run_any(run: (i64, i64), first: i64, last: i64) -> (i64, i64) {
    let (a, b) = run;
    if b < a || first > b + 1 || last + 1 < a {
        return (first, last);
    }
    let (lo, hi) = (a.min(first), b.max(last));
    let ring = CELLS as i64;
    if last > b {
        (lo.max(last - ring + 1), hi)
    } else {
        (lo, hi.min(first + ring - 1))
    }
}

/// Off-plane height above which a wheel counts as on an obstacle at the
/// start, m.
pub const SEED_OBSTACLE_M: f64 = 0.003;

/// The ground plane at the start, its height (m) at each wheel, from the
/// wheels' heights `h` (m) and body-x positions `ax` (m). Four wheels on a
/// plane (level or an incline) give their own heights. If they are not
/// coplanar, the rocker has turned against the pitch and roll: one wheel is
/// on an obstacle (or in a hole), but which one the heights cannot say, as
/// the paper's Algorithm 1 also finds. The most level of the four planes
/// through three wheels is taken: rough ground is mostly level, with
/// obstacles on it. On a uniform incline all four planes are the incline.
pub fn seed_plane(ax: &[f64; WHEELS], h: &[f64; WHEELS], track_m: f64) -> [f64; WHEELS] {
    let y = [0.5 * track_m, -0.5 * track_m, 0.5 * track_m, -0.5 * track_m];
    let mut best: Option<(f64, usize, f64)> = None;
    for k in 0..WHEELS {
        let idx: [usize; 3] = match k {
            0 => [1, 2, 3],
            1 => [0, 2, 3],
            2 => [0, 1, 3],
            _ => [0, 1, 2],
        };
        // z = a + b x + c y through the three.
        let [i, j, l] = idx;
        let (x1, y1, z1) = (ax[j] - ax[i], y[j] - y[i], h[j] - h[i]);
        let (x2, y2, z2) = (ax[l] - ax[i], y[l] - y[i], h[l] - h[i]);
        let det = x1 * y2 - x2 * y1;
        if det.abs() < 1e-9 {
            continue;
        }
        let b = (z1 * y2 - z2 * y1) / det;
        let c = (x1 * z2 - x2 * z1) / det;
        let zk = h[i] + b * (ax[k] - ax[i]) + c * (y[k] - y[i]);
        let tilt = b * b + c * c;
        if best.is_none_or(|(t, _, _)| tilt < t) {
            best = Some((tilt, k, zk));
        }
    }
    let mut plane = *h;
    if let Some((_, k, zk)) = best {
        if (h[k] - zk).abs() > SEED_OBSTACLE_M {
            plane[k] = zk;
        }
    }
    plane
}

/// Whether `ids` are the cells `c0, c0 + 1, ...` (each slot holds the cell
/// it was last written for).
#[inline]
fn known(ids: &[i64], c0: i64) -> bool {
    let mut bad = 0i64;
    for (k, &id) in ids.iter().enumerate() {
        bad |= id ^ (c0 + k as i64);
    }
    bad == 0
}

/// `x.floor() as i64` without libm's software `floor` (the baseline x86-64
/// target has no SSE4.1 rounding instruction) and without `as`'s checks:
/// adding 1.5 · 2⁵² rounds `x` to the nearest integer, which then sits in
/// the sum's low mantissa bits; one less where that rounded up. Exact for
/// |x| < 2⁵⁰ (a cell index: 5.6 · 10¹² m of 5 mm cells); anything larger is
/// taken as ±2⁵⁰, and NaN gives some index (whose cells are then unknown).
#[inline]
fn floor_i64(x: f64) -> i64 {
    let x = x.clamp(-FLOOR_LIMIT, FLOOR_LIMIT);
    let t = x + FLOOR_SHIFT;
    let r = (t.to_bits() as i64).wrapping_sub(FLOOR_SHIFT.to_bits() as i64);
    r - i64::from(t - FLOOR_SHIFT > x)
}

/// [`floor_i64`]'s shift, 1.5 · 2⁵².
const FLOOR_SHIFT: f64 = 6_755_399_441_055_744.0;

/// [`floor_i64`]'s clamp, 2⁵⁰.
const FLOOR_LIMIT: f64 = (1u64 << 50) as f64;

/// [`floor_i64`], the same index, with the rounding instruction where
/// `avx` says the CPU has it: `x` rounded down first, the shifted sum is
/// exact and needs no correction (three operations fewer on the chain
/// from a position to its cells). A NaN gives the same NaN's bits, so the
/// same index, as [`floor_i64`].
#[inline(always)]
fn floor_i64_with(x: f64, avx: Option<Avx>) -> i64 {
    match avx {
        Some(avx) => {
            let t = avx.floor(x.clamp(-FLOOR_LIMIT, FLOOR_LIMIT)) + FLOOR_SHIFT;
            (t.to_bits() as i64).wrapping_sub(FLOOR_SHIFT.to_bits() as i64)
        }
        None => floor_i64(x),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every cell of the known run holds its own value, and the mirror
    /// past the ring's end repeats its first slots, through writes forward
    /// and back, jumps that alias the ring, straight lines and clears.
    #[test]
    fn the_known_run_is_known_and_the_mirror_holds() {
        let mut rng = crate::test_rng::XorShift(0x2545_f491_4f6c_dd1d);
        let mut next = move || rng.unit();
        let cell = 0.005;
        let mut m = TerrainMemory::new(cell);
        let (mut x, mut dir) = (0.3, 1.0);
        let mut longest = 0;
        for step in 0..100_000 {
            let r = next();
            if r < 0.0005 {
                m.clear();
            } else if r < 0.002 {
                x += dir * CELLS as f64 * cell * (0.2 + next());
                m.write_line((x - 0.2, 0.1 * next()), (x, 0.1 * next()));
            } else if r < 0.004 {
                dir = -dir;
            }
            x += dir * cell * (3.0 * next() - 0.3);
            m.write(x, (7.0 * x).sin() * 0.05);
            let (a, b) = m.run;
            assert!(b < a || b - a < CELLS as i64, "step {step}: run {a}..={b}");
            for c in a..=b {
                assert_eq!(
                    m.id[TerrainMemory::slot(c)],
                    c,
                    "step {step}: cell {c} of {a}..={b}"
                );
            }
            for k in 0..PAD {
                assert_eq!(
                    m.value[k].to_bits(),
                    m.value[k + CELLS].to_bits(),
                    "step {step}"
                );
            }
            longest = longest.max(b - a + 1);
        }
        // The run reached the ring's length (and was cut to it).
        assert_eq!(longest, CELLS as i64);
    }

    /// The usual cases of `extend_run` (cells continuing the run forward
    /// or backward) give what the general rule gives, over runs of every
    /// length up to the ring's and writes of up to a quarter of it, on
    /// either side of zero; the other cases are the general rule itself.
    #[test]
    fn extending_a_run_takes_the_general_rule() {
        let mut rng = crate::test_rng::XorShift(0x853c_49e6_748f_ea9b);
        let mut int = move |n: i64| (rng.unit() * n as f64) as i64;
        let (mut forward, mut backward) = (0, 0);
        for _ in 0..200_000 {
            let a = int(4 * CELLS as i64) - 2 * CELLS as i64;
            let b = a + int(CELLS as i64 + 2) - 1;
            let n = int(CELLS as i64 / 4);
            let (first, last) = match int(3) {
                0 => (b + 1, b + 1 + n),
                1 => (a - 1 - n, a - 1),
                _ => {
                    let f = a + int(CELLS as i64) - CELLS as i64 / 2;
                    (f, f + n)
                }
            };
            if a <= b && first == b + 1 {
                forward += 1;
            }
            if a <= b && last + 1 == a {
                backward += 1;
            }
            assert_eq!(
                extend_run((a, b), first, last),
                extend_run_any((a, b), first, last),
                "run {a}..={b}, cells {first}..={last}"
            );
        }
        assert!(
            forward > 50_000 && backward > 50_000,
            "{forward} {backward}"
        );
    }

    /// A write keeps the cell below its point (`floor(x / cell - 1/2)`)
    /// with the point, and the next write's cells start after it: every
    /// cell a write fills has its centre between the two points.
    #[test]
    fn a_write_keeps_its_points_cell() {
        let mut rng = crate::test_rng::XorShift(0x2545_f491_4f6c_dd1d);
        let cell = 0.005;
        let mut m = TerrainMemory::new(cell);
        let mut x = -0.4;
        for step in 0..50_000 {
            let before = m.last;
            let dx = cell * (4.0 * rng.unit() - 1.5);
            x += dx;
            m.write(x, 0.01 * (x * 9.0).sin());
            let Some((x1, _, c1)) = m.last else {
                panic!("step {step}: nothing written");
            };
            assert_eq!(c1, (x1 * m.per_m - 0.5).floor() as i64, "step {step}");
            if let Some((x0, _, _)) = before {
                let (lo, hi) = (x0.min(x1), x0.max(x1));
                // Cells whose centres lie in (lo, hi] hold this write's
                // values: each known, centre within the segment.
                let first = (lo * m.per_m - 0.5).floor() as i64 + 1;
                let last = (hi * m.per_m - 0.5).floor() as i64;
                for c in first..=last {
                    assert_eq!(m.id[TerrainMemory::slot(c)], c, "step {step}");
                    let xc = (c as f64 + 0.5) * cell;
                    assert!(lo < xc + 1e-12 && xc <= hi + 1e-12, "step {step}: {xc}");
                }
            }
        }
    }

    /// A point not finite (either coordinate NaN or infinite) is refused
    /// and changes nothing: every value held stays finite.
    #[test]
    fn a_write_of_a_point_not_finite_changes_nothing() {
        let mut m = TerrainMemory::new(0.005);
        for k in 0..40 {
            m.write(0.3 + 0.004 * k as f64, 0.01 * k as f64);
        }
        let odd = [f64::NAN, f64::INFINITY, f64::NEG_INFINITY];
        for &bad in &odd {
            for (x, v) in [(bad, 0.1), (0.5, bad), (bad, bad)] {
                let before = m.clone();
                m.write(x, v);
                assert_eq!(m.id, before.id, "({x}, {v})");
                assert_eq!(m.value.map(f64::to_bits), before.value.map(f64::to_bits));
                assert_eq!(
                    (m.run, m.last.map(|l| l.2)),
                    (before.run, before.last.map(|l| l.2))
                );
            }
        }
        // Finite points still go in, and every value held is finite.
        m.write(0.5, 0.2);
        assert!(m.value.iter().all(|v| v.is_finite()));
        assert_eq!(m.last.map(|l| l.0), Some(0.5));
    }

    /// Where this CPU has AVX, the fit's kernel gives the portable sums'
    /// bits, over windows of every length with heights of every size
    /// and sign (zeros, signed zeros and huge ones included).
    #[test]
    fn the_fits_avx_kernel_is_the_portable_sum() {
        let Some(avx) = crate::avx::Avx::detect() else {
            return;
        };
        let m = TerrainMemory::new(0.005);
        let mut rng = crate::test_rng::XorShift(0x9e37_79b9_7f4a_7c15);
        let odd = [0.0, -0.0, 1e300, -1e300, 5e-324, 1e-12];
        for k in 0..100_000 {
            let n = 2 + k % (DIRECT_CELLS - 1);
            let scale = [1e-3, 1.0, 1e3, 1e12][k % 4];
            let v: [f64; DIRECT_CELLS] = std::array::from_fn(|i| {
                if k % 7 == 0 && i % 5 == 0 {
                    odd[(k + i) % odd.len()]
                } else {
                    scale * (rng.unit() - 0.5)
                }
            });
            let w = &m.weights[n];
            assert_eq!(
                avx.fit16(&v, w).to_bits(),
                fit16(&v, w).to_bits(),
                "{n} cells: {v:?}"
            );
        }
    }

    /// The shifted floor against libm's, over integers, halves, values an
    /// ulp either side of them, and a deterministic sweep, both signs.
    #[test]
    fn floor_matches_libm() {
        let mut xs = vec![0.0, -0.0, 0.5, -0.5, 1.0, -1.0, 2.5, -2.5, 1e15, -1e15];
        for k in -2000i64..2000 {
            let c = k as f64 * 0.5;
            xs.extend([c, c.next_up(), c.next_down()]);
        }
        let mut u = 0x9e37_79b9_7f4a_7c15u64;
        for _ in 0..200_000 {
            u ^= u << 13;
            u ^= u >> 7;
            u ^= u << 17;
            let m = (u >> 11) as f64 / (1u64 << 53) as f64;
            let e = ((u >> 3) % 48) as i32;
            xs.push((m - 0.5) * 2f64.powi(e));
        }
        for &x in &xs {
            assert_eq!(floor_i64(x), x.floor() as i64, "{x:e}");
        }
        let big = (1u64 << 50) as f64;
        assert_eq!(floor_i64(1e300), big as i64);
        assert_eq!(floor_i64(f64::NEG_INFINITY), -big as i64);
        let _ = floor_i64(f64::NAN);
        // The rounding instruction's form gives the same index, beyond
        // the clamp and for NaN (of any sign and payload) too.
        if let Some(avx) = Avx::detect() {
            let big = big.next_up();
            xs.extend([1e300, -1e300, big, -big, f64::INFINITY, f64::NEG_INFINITY]);
            xs.extend([f64::NAN, -f64::NAN, f64::from_bits(0x7ff0_0000_0000_0001)]);
            xs.push(f64::from_bits(0xfff8_dead_beef_0001));
            for x in xs {
                assert_eq!(floor_i64_with(x, Some(avx)), floor_i64(x), "{x:e}");
            }
        }
    }
}
