//! PNG figures in the spirit of the paper's Figs. 8-10 (plotters).

use std::path::{Path, PathBuf};

use anyhow::{anyhow, Context, Result};
use plotters::prelude::*;
use truetrack_sim::RunResult;

/// One line on a chart: legend name, colour, points (x, y).
pub struct Series {
    pub name: String,
    pub color: RGBColor,
    pub points: Vec<(f64, f64)>,
}

/// Wheel colours, FL, FR, RL, RR.
pub const WHEEL_COLORS: [RGBColor; 4] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
];
const WHEELS: [&str; 4] = ["FL", "FR", "RL", "RR"];

/// Colour per controller name.
pub fn controller_color(name: &str) -> RGBColor {
    match name {
        "off" => RGBColor(120, 120, 120),
        "paper" => RGBColor(214, 39, 40),
        "truetrack" => RGBColor(31, 119, 180),
        _ => RGBColor(148, 103, 189),
    }
}

/// Draw a line chart into `path`.
pub fn line_chart(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[Series],
    legend: SeriesLabelPosition,
) -> Result<()> {
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for s in series {
        for &(x, y) in &s.points {
            x0 = x0.min(x);
            x1 = x1.max(x);
            y0 = y0.min(y);
            y1 = y1.max(y);
        }
    }
    if x0 > x1 {
        return Err(anyhow!("{title}: nothing to plot"));
    }
    let pad = ((y1 - y0) * 0.08).max(1e-3);
    let (y0, y1) = (y0 - pad, y1 + pad);
    let root = BitMapBackend::new(path, (1100, 620)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| anyhow!("{e}"))?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 26))
        .margin(18)
        .x_label_area_size(50)
        .y_label_area_size(80)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(|e| anyhow!("{e}"))?;
    chart
        .configure_mesh()
        .x_desc(x_label)
        .y_desc(y_label)
        .label_style(("sans-serif", 16))
        .axis_desc_style(("sans-serif", 18))
        .draw()
        .map_err(|e| anyhow!("{e}"))?;
    for s in series {
        let color = s.color;
        chart
            .draw_series(LineSeries::new(
                s.points.iter().copied(),
                color.stroke_width(2),
            ))
            .map_err(|e| anyhow!("{e}"))?
            .label(s.name.clone())
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 24, y)], color.stroke_width(3))
            });
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 16))
        .position(legend)
        .draw()
        .map_err(|e| anyhow!("{e}"))?;
    root.present().map_err(|e| anyhow!("{e}"))?;
    Ok(())
}

fn per_wheel(r: &RunResult, f: impl Fn(&truetrack_sim::TraceRow) -> [f64; 4]) -> Vec<Series> {
    (0..4)
        .map(|i| Series {
            name: WHEELS[i].to_string(),
            color: WHEEL_COLORS[i],
            points: r.trace.iter().map(|row| (row.t_s, f(row)[i])).collect(),
        })
        .collect()
}

/// The three figures for one scenario: pseudo-global heights and commanded
/// velocities of `main`, and yaw for every run in `yaw_runs`. Returns the
/// files written.
pub fn figures(
    dir: &Path,
    scenario: &str,
    main: &RunResult,
    yaw_runs: &[&RunResult],
) -> Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let mut out = Vec::new();
    if main.controller != "off" {
        let p = dir.join(format!("{scenario}-{}-heights.png", main.controller));
        line_chart(
            &p,
            &format!(
                "Pseudo-global wheel heights: {scenario}, {} (cf. Fig. 8)",
                main.controller
            ),
            "time (s)",
            "height above estimated ground (m)",
            &per_wheel(main, |r| r.pseudo),
            SeriesLabelPosition::UpperRight,
        )?;
        out.push(p);
    }
    let p = dir.join(format!("{scenario}-{}-velocities.png", main.controller));
    line_chart(
        &p,
        &format!(
            "Commanded wheel velocities: {scenario}, {} (cf. Fig. 9)",
            main.controller
        ),
        "time (s)",
        "wheel surface speed (m/s)",
        &per_wheel(main, |r| r.command),
        SeriesLabelPosition::UpperRight,
    )?;
    out.push(p);
    let p = dir.join(format!("{scenario}-yaw.png"));
    let series: Vec<Series> = yaw_runs
        .iter()
        .map(|r| Series {
            name: format!("{} (end {:+.2}°)", r.controller, r.metrics.end_yaw_deg),
            color: controller_color(&r.controller),
            points: r
                .trace
                .iter()
                .map(|row| (row.t_s, row.yaw_err_deg))
                .collect(),
        })
        .collect();
    line_chart(
        &p,
        &format!("Yaw with and without the controller: {scenario} (cf. Fig. 10)"),
        "time (s)",
        "yaw error (deg)",
        &series,
        SeriesLabelPosition::LowerLeft,
    )?;
    out.push(p);
    Ok(out)
}
