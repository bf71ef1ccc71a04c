use truetrack_core::preview::TerrainMemory;
fn main() {
    let mut m = TerrainMemory::new(0.005);
    let n = 2_000_000u64;
    for _ in 0..3 {
        m.clear();
        let t = std::time::Instant::now();
        let mut acc = 0.0;
        for k in 0..n {
            let x = k as f64 * 0.0065;
            m.write(x + 0.65, 0.1 * (x * 3.0).sin());
            if let Some(s) = m.slope_tracked(0, std::hint::black_box(x), 0.0225) { acc += s; }
            if let Some(s) = m.slope_tracked(1, std::hint::black_box(x + 0.013), 0.0225) { acc += s; }
        }
        println!("write+2 tracked: {:.1} ns ({acc:.3})", t.elapsed().as_secs_f64() * 1e9 / n as f64);
        m.clear();
        let t = std::time::Instant::now();
        let mut acc = 0.0;
        for k in 0..n {
            let x = k as f64 * 0.0065;
            m.write(x + 0.65, 0.1 * (x * 3.0).sin());
            if let Some(s) = m.slope(std::hint::black_box(x), 0.0225) { acc += s; }
            if let Some(s) = m.slope(std::hint::black_box(x + 0.013), 0.0225) { acc += s; }
        }
        println!("write+2 plain: {:.1} ns ({acc:.3})", t.elapsed().as_secs_f64() * 1e9 / n as f64);
    }
}
