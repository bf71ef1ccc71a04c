//! The terrain memory's fits against a least-squares fit made here by the
//! textbook formula, over what `read` gives at each cell's centre: the
//! same answer (to 1e-12) or the same refusal, through forward and reverse
//! motion, rewrites under a window, clears, jumps that alias the ring, and
//! windows of changing width (9 and 18 cells: the direct path and the one
//! cell by cell beyond `DIRECT_CELLS`).

use truetrack_core::preview::{TerrainMemory, CELLS, DIRECT_CELLS};

const CELL: f64 = 0.005;

/// A small deterministic generator (no shared code with the library).
struct Lcg(u64);
impl Lcg {
    fn unit(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// The cells whose centres lie within `half` of `x`.
fn window(x: f64, half: f64) -> (i64, i64) {
    let first = ((x - half) / CELL - 0.5).ceil() as i64;
    let last = ((x + half) / CELL - 0.5).floor() as i64;
    (first, last)
}

/// The slope over the cells whose centres lie within `half` of `x`, by the
/// textbook formula, if every one is known and there are 2 to CELLS/2.
fn reference(m: &TerrainMemory, x: f64, half: f64) -> Option<f64> {
    let (first, last) = window(x, half);
    let n = last - first + 1;
    if n < 2 || n > (CELLS / 2) as i64 {
        return None;
    }
    let pts: Vec<(f64, f64)> = (first..=last)
        .map(|c| {
            let xc = (c as f64 + 0.5) * CELL;
            // Positions from the first cell, so that a long way from the
            // origin costs the fit no digits.
            m.read(xc).map(|y| ((c - first) as f64 * CELL, y))
        })
        .collect::<Option<_>>()?;
    let k = pts.len() as f64;
    let (mx, my) = pts
        .iter()
        .fold((0.0, 0.0), |(a, b), p| (a + p.0 / k, b + p.1 / k));
    let sxy: f64 = pts.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    let sxx: f64 = pts.iter().map(|p| (p.0 - mx) * (p.0 - mx)).sum();
    Some(sxy / sxx)
}

#[test]
fn fits_equal_textbook_fits() {
    let mut rng = Lcg(7);
    let mut m = TerrainMemory::new(CELL);
    let (mut lead, mut dir) = (0.7, 1.0);
    let ground = |x: f64| 0.08 * (3.1 * x).sin() + 0.02 * (17.0 * x).cos();
    let (mut compared, mut refused, mut worst) = (0u32, 0u32, 0.0f64);
    // Fits compared whose window is longer than the direct path takes.
    let mut long = 0u32;
    for step in 0..200_000 {
        let r = rng.unit();
        if r < 0.0005 {
            m.clear();
        } else if r < 0.001 {
            // A jump of about a whole ring: the new writes alias old cells.
            lead += dir * (CELLS as f64 * CELL) * (0.9 + 0.2 * rng.unit());
            m.write_line(
                (lead - 0.3 * dir, ground(lead - 0.3 * dir)),
                (lead, ground(lead)),
            );
        } else if r < 0.002 {
            dir = -dir;
        }
        // The lead moves a cell or two a step, with a little jitter back.
        lead += dir * (0.004 + 0.006 * rng.unit()) - 0.002 * rng.unit() * dir;
        m.write(lead, ground(lead) + 1e-4 * rng.unit());
        // Two fits trailing the lead, now and a little ahead; sometimes a
        // rewrite under one of them (a fit that trails by only 5 cm).
        let trail = lead - dir * if step % 97 == 0 { 0.05 } else { 0.65 };
        let half = 0.0225 * if rng.unit() < 0.05 { 2.0 } else { 1.0 };
        for (which, x) in [(0, trail), (1, trail + dir * 0.013)] {
            let got = m.slope(x, half);
            let want = reference(&m, x, half);
            match (got, want) {
                (Some(g), Some(w)) => {
                    let d = (g - w).abs();
                    // Measured: at most 2.8e-13 over this run.
                    assert!(d < 1e-12, "step {step} fit {which}: {g} against {w}");
                    worst = worst.max(d);
                    compared += 1;
                    let (first, last) = window(x, half);
                    long += u32::from(last - first + 1 > DIRECT_CELLS as i64);
                }
                (None, None) => refused += 1,
                _ => panic!("step {step} fit {which}: {got:?} against {want:?}"),
            }
        }
    }
    println!(
        "{compared} fits compared ({long} longer than {DIRECT_CELLS} cells; largest difference \
         {worst:e}), {refused} refused by both"
    );
    // The run must exercise both answers, and both paths.
    assert!(
        compared > 300_000 && refused > 1_000 && long > 1_000,
        "{compared} / {refused} / {long}"
    );
}
