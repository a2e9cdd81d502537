//! PNG charts (plotters' bitmap backend; text through ab_glyph with the system's DejaVu Sans,
//! which deploy/bootstrap.sh installs if missing).

use anyhow::Context;
use plotters::prelude::*;
use std::collections::BTreeMap;
use std::path::Path;

const FONT_PATHS: &[&str] = &[
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/dejavu/DejaVuSans.ttf",
];

/// Registers DejaVu Sans as "sans-serif" (once per process).
pub fn load_font() -> anyhow::Result<()> {
    static DONE: std::sync::OnceLock<Result<(), String>> = std::sync::OnceLock::new();
    DONE.get_or_init(|| {
        let path = FONT_PATHS
            .iter()
            .find(|p| Path::new(p).exists())
            .ok_or_else(|| {
                format!("no DejaVu Sans font in {FONT_PATHS:?} (Debian: fonts-dejavu-core)")
            })?;
        let bytes: &'static [u8] = Box::leak(
            std::fs::read(path)
                .map_err(|e| e.to_string())?
                .into_boxed_slice(),
        );
        plotters::style::register_font("sans-serif", FontStyle::Normal, bytes)
            .map_err(|_| format!("{path}: not a font"))
    })
    .clone()
    .map_err(|e| anyhow::anyhow!(e))
}

/// Rows of a CSV file as column -> value maps.
pub fn read_csv(path: &Path) -> anyhow::Result<Vec<BTreeMap<String, String>>> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let mut lines = text.lines();
    let header: Vec<&str> = lines
        .next()
        .with_context(|| format!("{}: empty", path.display()))?
        .split(',')
        .collect();
    Ok(lines
        .filter(|l| !l.is_empty())
        .map(|l| {
            header
                .iter()
                .map(|h| h.to_string())
                .zip(l.split(',').map(str::to_string))
                .collect()
        })
        .collect())
}

fn value(row: &BTreeMap<String, String>, key: &str) -> anyhow::Result<f64> {
    row.get(key)
        .with_context(|| format!("no column {key}"))?
        .parse()
        .with_context(|| format!("column {key}: not a number"))
}

/// The scaling study (docs/scaling.csv of deploy/scaling.sh) as three panels against the
/// number of actors: env steps/s, learner steps/s, gradient steps per episode; one line
/// per mode.
pub fn scaling(csv: &Path, out: &Path) -> anyhow::Result<()> {
    load_font()?;
    let rows = read_csv(csv)?;
    let panels = [
        ("env_steps_per_s", "env steps / s"),
        ("learner_steps_per_s", "learner steps / s"),
        ("gradient_steps_per_episode", "gradient steps per episode"),
    ];
    let root = BitMapBackend::new(out, (1500, 480)).into_drawing_area();
    root.fill(&WHITE)?;
    let root = root.titled(
        "Scaling with the number of actors (2 cores)",
        ("sans-serif", 26),
    )?;
    let areas = root.split_evenly((1, panels.len()));
    for ((key, label), area) in panels.iter().zip(areas.iter()) {
        let mut series: BTreeMap<String, Vec<(f64, f64)>> = BTreeMap::new();
        for r in &rows {
            let mode = r.get("mode").cloned().unwrap_or_default();
            series
                .entry(mode)
                .or_default()
                .push((value(r, "actors")?, value(r, key)?));
        }
        let max_x = series.values().flatten().map(|p| p.0).fold(1.0, f64::max);
        let max_y = series.values().flatten().map(|p| p.1).fold(1.0, f64::max) * 1.15;
        let mut chart = ChartBuilder::on(area)
            .caption(*label, ("sans-serif", 20))
            .margin(15)
            .x_label_area_size(45)
            .y_label_area_size(70)
            .build_cartesian_2d(0.5..max_x + 0.5, 0.0..max_y)?;
        chart
            .configure_mesh()
            .x_desc("actors")
            .y_desc(*label)
            .label_style(("sans-serif", 15))
            .draw()?;
        for (i, (mode, points)) in series.iter().enumerate() {
            let color = Palette99::pick(i).to_rgba();
            chart
                .draw_series(LineSeries::new(
                    points.iter().copied(),
                    color.stroke_width(3),
                ))?
                .label(mode.clone())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(3))
                });
            chart.draw_series(points.iter().map(|p| Circle::new(*p, 5, color.filled())))?;
        }
        chart
            .configure_series_labels()
            .label_font(("sans-serif", 16))
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()?;
    }
    root.present()?;
    Ok(())
}
