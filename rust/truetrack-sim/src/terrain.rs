//! Terrain: a ground height profile under each side of the rover, along the
//! track (world x), and the path a rolling wheel's centre follows over it.

use serde::{Deserialize, Serialize};

use crate::rng::Rng;
use crate::SimError;

/// Grid spacing of sampled profiles, m.
pub const DX: f64 = 0.002;

/// Which side of the rover an obstacle lies under.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Side {
    /// Under the left wheels.
    Left,
    /// Under the right wheels.
    #[default]
    Right,
    /// Under both sides.
    Both,
}

impl Side {
    fn covers(self, left: bool) -> bool {
        match self {
            Side::Left => left,
            Side::Right => !left,
            Side::Both => true,
        }
    }
}

/// A smooth (cosine) bump or dip.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Bump {
    /// Centre, m along the track.
    pub at_m: f64,
    /// Height (negative for a dip), m.
    pub height_m: f64,
    /// Base width, m.
    pub width_m: f64,
}

/// A terrain description, as written in scenario TOML (`kind = "..."`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum TerrainSpec {
    /// Flat ground.
    Flat,
    /// A trapezoid: ramp up, flat top, ramp down.
    Trapezoid {
        /// Side it lies under.
        side: Side,
        /// Foot of the first ramp, m ahead of the rover's starting centre.
        start_m: f64,
        /// Height, m.
        height_m: f64,
        /// Ramp angle, degrees.
        ramp_deg: f64,
        /// Flat top length, m.
        top_m: f64,
    },
    /// A vertical step up (negative: down) that stays.
    Step {
        /// Side.
        side: Side,
        /// Where, m.
        start_m: f64,
        /// Height, m.
        height_m: f64,
    },
    /// A pit with sloped walls.
    Pit {
        /// Side.
        side: Side,
        /// Top edge of the first wall, m.
        start_m: f64,
        /// Depth, m (positive).
        depth_m: f64,
        /// Wall angle, degrees.
        wall_deg: f64,
        /// Bottom length, m.
        bottom_m: f64,
    },
    /// Cosine bumps, listed per side.
    Bumps {
        /// Under the left wheels.
        left: Vec<Bump>,
        /// Under the right wheels.
        right: Vec<Bump>,
    },
    /// Random rough terrain from the run's seed: independent random bumps
    /// and dips under each side.
    Rough {
        /// Largest bump height, m.
        amplitude_m: f64,
        /// Where the rough patch starts and ends, m.
        from_m: f64,
        /// End, m.
        to_m: f64,
        /// Bumps per metre per side.
        density_per_m: f64,
    },
    /// A CSV file with the header `x_m,left_m,right_m`.
    Csv {
        /// File path.
        path: String,
    },
}

/// A ground profile sampled on a regular grid, per side.
#[derive(Debug, Clone)]
pub struct Ground {
    /// First sample's x, m.
    pub x0: f64,
    /// Heights under the left and right wheels, m, every [`DX`].
    pub left: Vec<f64>,
    /// Right side.
    pub right: Vec<f64>,
    /// The rear wheels' own profiles (left, right) where their tracks meet
    /// other ground than the front wheels'; `None`: the same ground.
    pub rear: Option<(Vec<f64>, Vec<f64>)>,
}

fn trapezoid(x: f64, start: f64, h: f64, ramp_deg: f64, top: f64) -> f64 {
    let run = h / ramp_deg.to_radians().tan();
    let u = x - start;
    if u <= 0.0 || u >= 2.0 * run + top {
        0.0
    } else if u < run {
        h * u / run
    } else if u <= run + top {
        h
    } else {
        h * (2.0 * run + top - u) / run
    }
}

/// How much of a bump a track `d` m to the side of its crest meets: the
/// bumps are round mounds with a cosine section across as along.
fn across(d: f64, b: &Bump) -> f64 {
    let u = d / (0.5 * b.width_m);
    if u.abs() >= 1.0 {
        0.0
    } else {
        0.5 * (1.0 + (std::f64::consts::PI * u).cos())
    }
}

fn bump(x: f64, b: &Bump) -> f64 {
    let u = (x - b.at_m) / (0.5 * b.width_m);
    if u.abs() >= 1.0 {
        0.0
    } else {
        0.5 * b.height_m * (1.0 + (std::f64::consts::PI * u).cos())
    }
}

impl TerrainSpec {
    /// Sample this terrain from `x0` to `x1`, m, under the front wheels'
    /// tracks. `seed` feeds `rough`.
    pub fn sample(&self, x0: f64, x1: f64, seed: u64) -> Result<Ground, SimError> {
        self.sample_tracks(x0, x1, seed, 0.0)
    }

    /// As [`TerrainSpec::sample`], with the rear wheels' tracks
    /// `rear_offset_m` to the side of the front wheels'. Ramps, steps and
    /// pits span a side, so both tracks meet them alike; bumps (and rough
    /// ground's bumps) are round mounds centred on the front tracks, so an
    /// offset rear wheel meets less of each, or none. A five-column CSV
    /// gives the rear tracks itself.
    pub fn sample_tracks(
        &self,
        x0: f64,
        x1: f64,
        seed: u64,
        rear_offset_m: f64,
    ) -> Result<Ground, SimError> {
        let n = ((x1 - x0) / DX).ceil() as usize + 1;
        let xs = |k: usize| x0 + k as f64 * DX;
        let per_side = |f: &dyn Fn(f64, bool) -> f64| Ground {
            x0,
            left: (0..n).map(|k| f(xs(k), true)).collect(),
            right: (0..n).map(|k| f(xs(k), false)).collect(),
            rear: None,
        };
        let bumps = |left: &[Bump], right: &[Bump]| {
            let mut g = per_side(&|x, l| {
                let list = if l { left } else { right };
                list.iter().map(|b| bump(x, b)).sum()
            });
            if rear_offset_m != 0.0 {
                let rear = per_side(&|x, l| {
                    let list = if l { left } else { right };
                    list.iter()
                        .map(|b| across(rear_offset_m, b) * bump(x, b))
                        .sum()
                });
                g.rear = Some((rear.left, rear.right));
            }
            g
        };
        Ok(match self {
            TerrainSpec::Flat => per_side(&|_, _| 0.0),
            TerrainSpec::Trapezoid {
                side,
                start_m,
                height_m,
                ramp_deg,
                top_m,
            } => {
                check(
                    "terrain.ramp_deg",
                    *ramp_deg > 0.0 && *ramp_deg < 90.0,
                    "must be in (0, 90)",
                )?;
                check("terrain.height_m", height_m.is_finite(), "must be finite")?;
                check("terrain.top_m", *top_m >= 0.0, "must not be negative")?;
                per_side(&|x, l| {
                    if side.covers(l) {
                        trapezoid(x, *start_m, *height_m, *ramp_deg, *top_m)
                    } else {
                        0.0
                    }
                })
            }
            TerrainSpec::Step {
                side,
                start_m,
                height_m,
            } => per_side(&|x, l| {
                if side.covers(l) && x >= *start_m {
                    *height_m
                } else {
                    0.0
                }
            }),
            TerrainSpec::Pit {
                side,
                start_m,
                depth_m,
                wall_deg,
                bottom_m,
            } => {
                check(
                    "terrain.wall_deg",
                    *wall_deg > 0.0 && *wall_deg < 90.0,
                    "must be in (0, 90)",
                )?;
                per_side(&|x, l| {
                    if side.covers(l) {
                        -trapezoid(x, *start_m, *depth_m, *wall_deg, *bottom_m)
                    } else {
                        0.0
                    }
                })
            }
            TerrainSpec::Bumps { left, right } => {
                for b in left.iter().chain(right) {
                    check("terrain.width_m", b.width_m > 0.0, "must be positive")?;
                }
                bumps(left, right)
            }
            TerrainSpec::Rough {
                amplitude_m,
                from_m,
                to_m,
                density_per_m,
            } => {
                check("terrain.to_m", to_m > from_m, "must be after from_m")?;
                let mut rng = Rng::new(seed.wrapping_mul(0x2545_F491_4F6C_DD1D) ^ 0xA5A5);
                let count = ((to_m - from_m) * density_per_m).round().max(1.0) as usize;
                let mut make = || -> Vec<Bump> {
                    (0..count)
                        .map(|_| Bump {
                            at_m: rng.range(*from_m, *to_m),
                            height_m: rng.range(-0.5, 1.0) * amplitude_m,
                            width_m: rng.range(0.15, 0.5),
                        })
                        .collect()
                };
                let (left, right) = (make(), make());
                bumps(&left, &right)
            }
            TerrainSpec::Csv { path } => load_csv(path, x0, x1)?,
        })
    }
}

fn check(key: &'static str, ok: bool, why: &str) -> Result<(), SimError> {
    if ok {
        Ok(())
    } else {
        Err(SimError::Scenario {
            key,
            reason: why.to_string(),
        })
    }
}

/// Load `x_m,left_m,right_m` rows (sorted by x) and resample on the grid,
/// holding the end values outside the file's range. Two more columns,
/// `rear_left_m,rear_right_m`, give the rear wheels' tracks where they
/// differ; every row then has five.
pub fn load_csv(path: &str, x0: f64, x1: f64) -> Result<Ground, SimError> {
    let text = std::fs::read_to_string(path).map_err(|e| SimError::Io {
        path: path.to_string(),
        reason: e.to_string(),
    })?;
    parse_csv(&text, path, x0, x1)
}

/// Parse CSV text (see [`load_csv`]); `origin` names it in errors.
pub fn parse_csv(text: &str, origin: &str, x0: f64, x1: f64) -> Result<Ground, SimError> {
    let mut rows: Vec<[f64; 5]> = Vec::new();
    let mut width = 0;
    for (n, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') || (n == 0 && line.starts_with('x')) {
            continue;
        }
        let bad = |reason: String| SimError::Csv {
            path: origin.to_string(),
            line: n + 1,
            reason,
        };
        let f: Vec<&str> = line.split(',').map(str::trim).collect();
        if !(f.len() == 3 || f.len() == 5) || (width != 0 && f.len() != width) {
            return Err(bad(format!(
                "{} fields; want x_m,left_m,right_m (and rear_left_m,rear_right_m) on every row",
                f.len()
            )));
        }
        width = f.len();
        let mut v = [0.0; 5];
        for (i, s) in f.iter().enumerate() {
            v[i] = s
                .parse::<f64>()
                .ok()
                .filter(|x| x.is_finite())
                .ok_or_else(|| bad(format!("`{s}` is not a number")))?;
        }
        if let Some(last) = rows.last() {
            if v[0] <= last[0] {
                return Err(bad("x must increase".into()));
            }
        }
        rows.push(v);
    }
    if rows.len() < 2 {
        return Err(SimError::Csv {
            path: origin.to_string(),
            line: 0,
            reason: "needs at least two rows".into(),
        });
    }
    let n = ((x1 - x0) / DX).ceil() as usize + 1;
    let mut cols: [Vec<f64>; 4] = std::array::from_fn(|_| Vec::with_capacity(n));
    let mut j = 0;
    for k in 0..n {
        let x = x0 + k as f64 * DX;
        while j + 2 < rows.len() && rows[j + 1][0] < x {
            j += 1;
        }
        let (a, b) = (rows[j], rows[j + 1]);
        let u = ((x - a[0]) / (b[0] - a[0])).clamp(0.0, 1.0);
        for (c, col) in cols.iter_mut().enumerate().take(width - 1) {
            col.push(a[c + 1] + (b[c + 1] - a[c + 1]) * u);
        }
    }
    let [left, right, rear_left, rear_right] = cols;
    Ok(Ground {
        x0,
        left,
        right,
        rear: (width == 5).then_some((rear_left, rear_right)),
    })
}

/// The path of a rolling wheel centre over one side's profile, with its
/// slope: `c(x) = max_{|u| ≤ r} g(x + u) + sqrt(r² - u²)`. Ramps and steps
/// get the rounded edges a real wheel sees.
#[derive(Debug, Clone)]
pub struct CentrePath {
    x0: f64,
    inv_dx: f64,
    height: Vec<f64>,
    slope: Vec<f64>,
}

impl CentrePath {
    /// Build the path over a profile for wheel radius `r`, m.
    ///
    /// A ground sample no higher than `g(x)` can lift the wheel at `x` by at
    /// most `g(x) + r`, which `g(x)` itself gives; so where `g(x)` is the
    /// highest ground within reach (found with a sliding-window maximum in
    /// O(n)), the centre is simply `g(x) + r`, and only the other points
    /// (near obstacles) scan their neighbourhood.
    pub fn new(x0: f64, ground: &[f64], r: f64) -> Self {
        let n = ground.len();
        let reach = (r / DX).floor() as usize;
        let arc: Vec<f64> = (0..=reach)
            .map(|k| {
                let u = k as f64 * DX;
                (r * r - u * u).max(0.0).sqrt()
            })
            .collect();
        let window_max = sliding_max(ground, reach);
        let mut height = vec![0.0; n];
        for (i, h) in height.iter_mut().enumerate() {
            if window_max[i] <= ground[i] {
                *h = ground[i] + r;
                continue;
            }
            let mut best = ground[i] + r;
            let (lo, hi) = (i.saturating_sub(reach), (i + reach).min(n - 1));
            for (j, &gj) in ground.iter().enumerate().take(hi + 1).skip(lo) {
                if gj > ground[i] {
                    best = best.max(gj + arc[i.abs_diff(j)]);
                }
            }
            *h = best;
        }
        let mut slope = vec![0.0; n];
        for i in 0..n {
            let (a, b) = (i.saturating_sub(1), (i + 1).min(n - 1));
            if b > a {
                slope[i] = (height[b] - height[a]) / ((b - a) as f64 * DX);
            }
        }
        Self {
            x0,
            inv_dx: 1.0 / DX,
            height,
            slope,
        }
    }

    /// Centre height and slope (dz/dx) at `x`, m; held flat past the ends.
    #[inline]
    pub fn at(&self, x: f64) -> (f64, f64) {
        let u = (x - self.x0) * self.inv_dx;
        let last = self.height.len() - 1;
        if u <= 0.0 {
            return (self.height[0], 0.0);
        }
        let i = u as usize;
        if i >= last {
            return (self.height[last], 0.0);
        }
        let f = u - i as f64;
        let h = self.height[i] + (self.height[i + 1] - self.height[i]) * f;
        let s = self.slope[i] + (self.slope[i + 1] - self.slope[i]) * f;
        (h, s)
    }
}

/// For each i, the largest of `v[i - k ..= i + k]` (clamped at the ends), in
/// O(n) with a monotone deque.
fn sliding_max(v: &[f64], k: usize) -> Vec<f64> {
    let n = v.len();
    let mut out = vec![0.0; n];
    let mut dq: std::collections::VecDeque<usize> = std::collections::VecDeque::new();
    let mut next = 0;
    for (i, o) in out.iter_mut().enumerate() {
        while next < n && next <= i + k {
            while dq.back().is_some_and(|&b| v[b] <= v[next]) {
                dq.pop_back();
            }
            dq.push_back(next);
            next += 1;
        }
        while dq.front().is_some_and(|&f| f + k < i) {
            dq.pop_front();
        }
        *o = v[*dq.front().expect("window holds i")];
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sliding_max_matches_brute_force() {
        let v: Vec<f64> = (0..200)
            .map(|i| ((i * 37) % 23) as f64 - (i % 7) as f64)
            .collect();
        for k in [0, 1, 5, 30] {
            let m = sliding_max(&v, k);
            for i in 0..v.len() {
                let lo = i.saturating_sub(k);
                let hi = (i + k).min(v.len() - 1);
                let b = v[lo..=hi].iter().copied().fold(f64::MIN, f64::max);
                assert_eq!(m[i], b);
            }
        }
    }

    #[test]
    fn fast_centre_path_equals_brute_force() {
        let g = TerrainSpec::Rough {
            amplitude_m: 0.08,
            from_m: 0.0,
            to_m: 2.0,
            density_per_m: 4.0,
        }
        .sample(-0.5, 2.5, 3)
        .unwrap();
        let r = 0.16;
        let p = CentrePath::new(g.x0, &g.left, r);
        let reach = (r / DX).floor() as isize;
        for i in 0..g.left.len() {
            let mut best = f64::MIN;
            for k in -reach..=reach {
                let j = (i as isize + k).clamp(0, g.left.len() as isize - 1) as usize;
                let u = k as f64 * DX;
                best = best.max(g.left[j] + (r * r - u * u).max(0.0).sqrt());
            }
            assert!((p.height[i] - best).abs() < 1e-12, "at {i}");
        }
    }
}
