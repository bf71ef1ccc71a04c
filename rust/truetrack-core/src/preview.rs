//! Terrain preview: the rear wheel on each side later crosses the ground the
//! front wheel already measured.
//!
//! Each side keeps a memory of the slope its leading wheel measured,
//! indexed by distance travelled along the track (odometry from the wheel
//! speeds). The trailing wheel looks up the slope at its own position, a
//! little ahead to cover the actuator's delay, so it is compensated without
//! the one-step lag of differencing. It works in reverse as well: then the
//! rear wheel leads. The memory is a fixed ring of cells.

/// Cells in one side's memory. With the default 1 cm cell, 2.56 m of track.
pub const CELLS: usize = 256;
const _: () = assert!(CELLS.is_power_of_two());

/// Slope memory for one side, indexed by terrain coordinate.
#[derive(Debug, Clone)]
pub struct TerrainMemory {
    cell_m: f64,
    id: [i64; CELLS],
    slope: [f64; CELLS],
}

impl TerrainMemory {
    /// An empty memory with cells of `cell_m` metres.
    pub fn new(cell_m: f64) -> Self {
        Self {
            cell_m,
            id: [i64::MIN; CELLS],
            slope: [0.0; CELLS],
        }
    }

    /// Forget everything.
    pub fn clear(&mut self) {
        self.id = [i64::MIN; CELLS];
    }

    fn cell(&self, x_m: f64) -> i64 {
        floor_i64(x_m / self.cell_m)
    }

    /// Ring slot of a cell: `CELLS` is a power of two, so masking the two's
    /// complement bits is `rem_euclid`, negative cells included.
    #[inline]
    fn slot(c: i64) -> usize {
        (c as u64 & (CELLS as u64 - 1)) as usize
    }

    /// Record the slope (dz/dx) measured at terrain coordinate `x_m`.
    pub fn write(&mut self, x_m: f64, slope: f64) {
        let c = self.cell(x_m);
        let k = Self::slot(c);
        self.id[k] = c;
        self.slope[k] = slope;
    }

    /// The slope recorded at `x_m`, if that cell was written during the
    /// current pass (interpolated with its neighbour when both are known).
    pub fn read(&self, x_m: f64) -> Option<f64> {
        let u = x_m / self.cell_m - 0.5;
        let c0 = floor_i64(u);
        let f = u - c0 as f64;
        let get = |c: i64| {
            let k = Self::slot(c);
            (self.id[k] == c).then_some(self.slope[k])
        };
        match (get(c0), get(c0 + 1)) {
            (Some(a), Some(b)) => Some(a + (b - a) * f),
            (Some(a), None) => (f < 0.5).then_some(a),
            (None, Some(b)) => (f >= 0.5).then_some(b),
            (None, None) => None,
        }
    }
}

/// `x.floor() as i64` without libm's software `floor` (the baseline x86-64
/// target has no SSE4.1 rounding instruction). Saturates like `as`.
#[inline]
fn floor_i64(x: f64) -> i64 {
    let c = x as i64;
    if (c as f64) > x {
        c - 1
    } else {
        c
    }
}
