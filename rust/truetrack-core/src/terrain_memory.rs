//! The ground each side's leading wheel measured, by distance travelled:
//! the memory the preview ([`crate::preview`]) and the anchor
//! ([`crate::anchor`]) read.
//!
//! Each side keeps the height profile its leading wheel measured (its
//! pseudo-global height, anchored), indexed by distance travelled along
//! the track (odometry from the wheel speeds), in a fixed ring of cells.
//! Least-squares slopes over a window of it slide with the window
//! ([`TerrainMemory::slope`]). It works in reverse as well: then the rear
//! wheel leads.

use crate::geometry::WHEELS;

/// Cells in one side's memory. With the default 5 mm cell, 2.56 m of track.
pub const CELLS: usize = 512;
const _: () = assert!(CELLS.is_power_of_two());

/// Fits a [`TerrainMemory`] keeps up to date as their windows slide, one per
/// caller ([`TerrainMemory::slope`]'s `which`).
pub const TRACKED_FITS: usize = 2;

/// Slides between full recomputations of a tracked fit: each slide adds
/// and subtracts, so its rounding error walks; a recomputation resets it.
const REFIT_EVERY: u32 = 256;

/// A least-squares fit's running sums over the cells `lo..=hi`: `Σ y'` and
/// `Σ (c - lo) y'`, with `y' = y - base` (a height from the window at the
/// last refit: the slope is the same, and the sums stay the size of the
/// window's relief, which keeps their difference from cancelling).
#[derive(Debug, Clone, Copy)]
struct Fit {
    lo: i64,
    hi: i64,
    base: f64,
    sy: f64,
    sk: f64,
    /// Slides since the sums were last computed from scratch; [`STALE`]
    /// once they are not those of the cells as they are now (a write to a
    /// slot in `lo..=hi`, or a clear). From `REFIT_EVERY` on, the next
    /// call refits.
    slides: u32,
}

/// [`Fit::slides`] of sums that no longer hold.
const STALE: u32 = u32::MAX;

impl Fit {
    const NONE: Fit = Fit {
        lo: 0,
        hi: -1,
        base: 0.0,
        sy: 0.0,
        sk: 0.0,
        slides: STALE,
    };

    #[inline]
    fn push_back(&mut self, y: f64) {
        let y = y - self.base;
        self.hi += 1;
        self.sk += (self.hi - self.lo) as f64 * y;
        self.sy += y;
    }

    #[inline]
    fn pop_back(&mut self, y: f64) {
        let y = y - self.base;
        self.sk -= (self.hi - self.lo) as f64 * y;
        self.sy -= y;
        self.hi -= 1;
    }

    #[inline]
    fn push_front(&mut self, y: f64) {
        let y = y - self.base;
        self.lo -= 1;
        self.sk += self.sy;
        self.sy += y;
    }

    #[inline]
    fn pop_front(&mut self, y: f64) {
        let y = y - self.base;
        self.sy -= y;
        self.lo += 1;
        self.sk -= self.sy;
    }
}

/// Height memory for one side, indexed by terrain coordinate.
#[derive(Debug, Clone)]
pub struct TerrainMemory {
    cell_m: f64,
    /// `1 / cell_m`, per metre (a multiply where a divide would cost more).
    per_m: f64,
    id: [i64; CELLS],
    value: [f64; CELLS],
    /// The last point written, to fill the cells in between.
    last: Option<(f64, f64)>,
    /// `12 / (n (n² - 1) cell_m)` for a fit over `n` cells, 1/m (a table,
    /// so that a fit takes no division).
    fit_scale: [f64; CELLS / 2 + 1],
    fits: [Fit; TRACKED_FITS],
}

impl TerrainMemory {
    /// An empty memory with cells of `cell_m` metres.
    pub fn new(cell_m: f64) -> Self {
        Self {
            cell_m,
            per_m: 1.0 / cell_m,
            id: [i64::MIN; CELLS],
            value: [0.0; CELLS],
            last: None,
            fit_scale: std::array::from_fn(|n| {
                let n = n as f64;
                12.0 / (n * (n * n - 1.0) * cell_m)
            }),
            fits: [Fit::NONE; TRACKED_FITS],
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
        for f in self.fits.iter_mut() {
            f.slides = STALE;
        }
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
    /// the memory restarts it instead).
    #[inline(always)]
    pub fn write(&mut self, x_m: f64, value: f64) {
        if let Some((x0, v0)) = self.last {
            let dx = x_m - x0;
            if dx.abs() < 1e-12 {
                return;
            }
            let (lo, hi) = if dx > 0.0 { (x0, x_m) } else { (x_m, x0) };
            let first = floor_i64(lo * self.per_m - 0.5) + 1;
            let last = floor_i64(hi * self.per_m - 0.5);
            if last - first < (CELLS / 4) as i64 {
                if first <= last {
                    // The sums of a fit whose cells share a slot with
                    // those set here no longer hold.
                    for f in self.fits.iter_mut() {
                        if aliases((first, last), f.lo, f.hi) {
                            f.slides = STALE;
                        }
                    }
                }
                let grad = (value - v0) / dx;
                for c in first..=last {
                    let xc = (c as f64 + 0.5) * self.cell_m;
                    self.set(c, v0 + grad * (xc - x0));
                }
            }
        }
        self.last = Some((x_m, value));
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

    fn set(&mut self, c: i64, value: f64) {
        let k = Self::slot(c);
        self.id[k] = c;
        self.value[k] = value;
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
    /// `half_m` of `x_m`, if every one of them is known. Centred, so across
    /// a kink it errs equally on both sides and the distance rolled still
    /// comes out right; its noise falls as `half_m^-1.5`.
    ///
    /// The fit is kept up to date as its window slides: a caller that asks
    /// for about the same window every step (`which`, below
    /// [`TRACKED_FITS`], names its fit) pays for the cells that entered and
    /// left it, not for the whole window. The sums are recomputed every 256
    /// slides; `tests/terrain_fit.rs` finds the slope within 5e-13 of a
    /// fit from scratch.
    #[inline(always)]
    pub fn slope(&mut self, which: usize, x_m: f64, half_m: f64) -> Option<f64> {
        let lo = floor_i64((x_m - half_m) * self.per_m - 0.5) + 1;
        let hi = floor_i64((x_m + half_m) * self.per_m - 0.5);
        if hi - lo < 1 || hi - lo >= (CELLS / 2) as i64 {
            return None;
        }
        let mut f = self.fits[which];
        let slide = f.slides < REFIT_EVERY
            && lo <= f.hi
            && hi >= f.lo
            // Cells that enter must be known; those that stay are.
            && (lo >= f.lo || self.known_cells(lo, f.lo - 1))
            && (hi <= f.hi || self.known_cells(f.hi + 1, hi));
        if slide {
            while f.lo < lo {
                f.pop_front(self.value[Self::slot(f.lo)]);
            }
            while f.hi > hi {
                f.pop_back(self.value[Self::slot(f.hi)]);
            }
            while f.lo > lo {
                f.push_front(self.value[Self::slot(f.lo - 1)]);
            }
            while f.hi < hi {
                f.push_back(self.value[Self::slot(f.hi + 1)]);
            }
            f.slides += 1;
        } else {
            if !self.known_cells(lo, hi) {
                self.fits[which] = Fit::NONE;
                return None;
            }
            f = Fit {
                lo,
                hi: lo - 1,
                base: self.value[Self::slot(lo)],
                sy: 0.0,
                sk: 0.0,
                slides: 0,
            };
            for c in lo..=hi {
                f.push_back(self.value[Self::slot(c)]);
            }
        }
        self.fits[which] = f;
        let n = (hi - lo + 1) as usize;
        Some((f.sk - 0.5 * (n - 1) as f64 * f.sy) * self.fit_scale[n])
    }

    /// Whether every cell of `lo..=hi` (fewer than `CELLS`) is known.
    #[inline]
    fn known_cells(&self, lo: i64, hi: i64) -> bool {
        // One or two cells (those a sliding window takes in): directly.
        if hi - lo < 2 {
            return self.id[Self::slot(lo)] == lo && self.id[Self::slot(hi)] == hi;
        }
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
    pub fn read(&self, x_m: f64) -> Option<f64> {
        let u = x_m * self.per_m - 0.5;
        let c0 = floor_i64(u);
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

/// Whether cells `set.0..=set.1` (fewer than `CELLS / 4`) share a ring
/// slot with any of `lo..=hi` (fewer than `CELLS / 2`, or none if
/// `hi < lo`): the distance from either range's first cell to the other's,
/// around the ring, falls within the other.
#[inline]
fn aliases(set: (i64, i64), lo: i64, hi: i64) -> bool {
    const MASK: u64 = CELLS as u64 - 1;
    let (a, b) = set;
    hi >= lo
        && ((a.wrapping_sub(lo) as u64 & MASK) <= (hi - lo) as u64
            || (lo.wrapping_sub(a) as u64 & MASK) <= (b - a) as u64)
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
    const SHIFT: f64 = 6_755_399_441_055_744.0;
    const LIMIT: f64 = (1u64 << 50) as f64;
    let x = x.clamp(-LIMIT, LIMIT);
    let t = x + SHIFT;
    let r = (t.to_bits() as i64).wrapping_sub(SHIFT.to_bits() as i64);
    r - i64::from(t - SHIFT > x)
}

#[cfg(test)]
mod tests {
    use super::*;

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
        for x in xs {
            assert_eq!(floor_i64(x), x.floor() as i64, "{x:e}");
        }
        let big = (1u64 << 50) as f64;
        assert_eq!(floor_i64(1e300), big as i64);
        assert_eq!(floor_i64(f64::NEG_INFINITY), -big as i64);
        let _ = floor_i64(f64::NAN);
    }
}
