use truetrack_core::{Controller, ControllerConfig, Sample};
fn time(cfg: ControllerConfig) -> f64 {
    let mut best = f64::MAX;
    for _ in 0..5 {
        let mut ctl = Controller::new(cfg).unwrap();
        let n = 2_000_000i64;
        let mut acc = 0.0;
        let t = std::time::Instant::now();
        for k in 1..=n {
            let x = (k & 4095) as f64 * 0.003;
            let s = Sample { utime: k * 50_000, roll: 0.1 * x.sin(), pitch: 0.08 * x.cos(), rocker: 0.12 * (1.3 * x).sin(), forward: 0.13, yaw_rate: 0.0 };
            acc += ctl.step(&s).unwrap().wheel_velocity[0];
        }
        std::hint::black_box(acc);
        best = best.min(t.elapsed().as_secs_f64() * 1e9 / n as f64);
    }
    best
}
fn main() {
    let base = ControllerConfig::truetrack();
    let mut v = vec![("truetrack", base)];
    let mut c = base; c.preview.enabled = false; v.push(("no preview", c));
    let mut c = base; c.preview.anchor = false; v.push(("no anchor", c));
    let mut c = base; c.prediction.enabled = false; v.push(("no prediction", c));
    let mut c = base; c.compensation.rocker_swing = false; v.push(("no swing", c));
    let mut c = base; c.derivative.window = 2; c.derivative.window_s = 0.0; v.push(("window 2", c));
    let mut c = base; c.preview.enabled = false; c.prediction.enabled = false; c.derivative.window = 2; c.derivative.window_s = 0.0; v.push(("bare", c));
    v.push(("paper", ControllerConfig::paper()));
    for (n, c) in v { println!("{n:>14}: {:.0} ns (incl. ~{:.0} ns input sin/cos)", time(c), 0.0); }
}
