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

/// One curve per label: the mean over the runs of that label at each episode, and the
/// spread (min..max of the runs' smoothed values).
struct Curve {
    label: String,
    mean: Vec<f64>,
    low: Vec<f64>,
    high: Vec<f64>,
}

/// The trailing moving average of `v` over `window` episodes.
fn smooth(v: &[f64], window: usize) -> Vec<f64> {
    let mut out = Vec::with_capacity(v.len());
    let mut sum = 0.0;
    for i in 0..v.len() {
        sum += v[i];
        if i >= window {
            sum -= v[i - window];
        }
        out.push(sum / (i + 1).min(window) as f64);
    }
    out
}

/// A run: its label (method, plus epsilon and w_z for EBE-AC) and its episode rows.
struct Run {
    label: String,
    rows: Vec<BTreeMap<String, String>>,
}

fn load_run(dir: &Path) -> anyhow::Result<Run> {
    let cfg = common::Config::load(Some(&dir.join("config.toml")), &[])?;
    let mut label = cfg.algo.method.name().to_string();
    if cfg.algo.method.is_ebe() {
        let eps = match &cfg.ebe.epsilon {
            common::config::Epsilon::Constant(e) => format!("{e}"),
            common::config::Epsilon::Schedule(_) => "multiple".into(),
        };
        label = format!("{label}({eps})");
        if let common::config::TemperatureSetting::Fixed(w) = cfg.ebe.w_z {
            label = format!("{label} w_z={w}");
        }
    }
    Ok(Run {
        label,
        rows: read_csv(&dir.join("episodes.csv"))?,
    })
}

/// Curves of `column` (or the first of `columns` a run has), smoothed over `window`.
fn curves(runs: &[Run], columns: &[&str], window: usize) -> Vec<Curve> {
    let mut by_label: BTreeMap<&str, Vec<Vec<f64>>> = BTreeMap::new();
    for r in runs {
        let Some(col) = columns
            .iter()
            .find(|c| r.rows.first().is_some_and(|row| row.contains_key(**c)))
        else {
            continue;
        };
        let v: Vec<f64> = r
            .rows
            .iter()
            .filter_map(|row| row[*col].parse().ok())
            .collect();
        by_label
            .entry(&r.label)
            .or_default()
            .push(smooth(&v, window));
    }
    by_label
        .into_iter()
        .map(|(label, series)| {
            let n = series.iter().map(Vec::len).min().unwrap_or(0);
            let at = |i: usize| series.iter().map(move |s| s[i]);
            Curve {
                label: format!("{label} (n={})", series.len()),
                mean: (0..n)
                    .map(|i| at(i).sum::<f64>() / series.len() as f64)
                    .collect(),
                low: (0..n)
                    .map(|i| at(i).fold(f64::INFINITY, f64::min))
                    .collect(),
                high: (0..n)
                    .map(|i| at(i).fold(f64::NEG_INFINITY, f64::max))
                    .collect(),
            }
        })
        .collect()
}

fn panel(
    area: &DrawingArea<BitMapBackend, plotters::coord::Shift>,
    title: &str,
    curves: &[Curve],
) -> anyhow::Result<()> {
    let n = curves
        .iter()
        .map(|c| c.mean.len())
        .max()
        .unwrap_or(1)
        .max(2);
    let lo = curves
        .iter()
        .flat_map(|c| c.low.iter())
        .cloned()
        .fold(f64::INFINITY, f64::min);
    let hi = curves
        .iter()
        .flat_map(|c| c.high.iter())
        .cloned()
        .fold(f64::NEG_INFINITY, f64::max);
    let (lo, hi) = if lo.is_finite() && hi > lo {
        (lo, hi)
    } else {
        (0.0, 1.0)
    };
    let pad = 0.05 * (hi - lo);
    let mut chart = ChartBuilder::on(area)
        .caption(title, ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(65)
        .build_cartesian_2d(0.0..n as f64, (lo - pad)..(hi + pad))?;
    chart
        .configure_mesh()
        .x_desc("episodes")
        .label_style(("sans-serif", 14))
        .draw()?;
    for (i, c) in curves.iter().enumerate() {
        let color = Palette99::pick(i).to_rgba();
        if c.low.iter().zip(&c.high).any(|(l, h)| h > l) {
            let band: Vec<(f64, f64)> = (0..c.low.len())
                .map(|k| (k as f64, c.high[k]))
                .chain((0..c.low.len()).rev().map(|k| (k as f64, c.low[k])))
                .collect();
            chart.draw_series(std::iter::once(Polygon::new(band, color.mix(0.2).filled())))?;
        }
        chart
            .draw_series(LineSeries::new(
                c.mean.iter().enumerate().map(|(k, v)| (k as f64, *v)),
                color.stroke_width(2),
            ))?
            .label(c.label.clone())
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(3))
            });
    }
    chart
        .configure_series_labels()
        .label_font(("sans-serif", 14))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .position(SeriesLabelPosition::LowerRight)
        .draw()?;
    Ok(())
}

/// Charts of runs like the paper's Figures 2, 6 and 7: success rate and episode return
/// (`curves.png`), episode length and the reaching / grasping / moving rewards
/// (`terms.png`) against episodes; runs of the same method (and epsilon, w_z) are one
/// curve, their mean with the spread across seeds as a band. Values are moving averages
/// over `window` episodes. Returns the files written.
pub fn runs(
    dirs: &[std::path::PathBuf],
    out: &Path,
    window: usize,
) -> anyhow::Result<Vec<std::path::PathBuf>> {
    load_font()?;
    anyhow::ensure!(!dirs.is_empty(), "no run directories given");
    let runs: Vec<Run> = dirs
        .iter()
        .map(|d| load_run(d).with_context(|| format!("run {}", d.display())))
        .collect::<anyhow::Result<_>>()?;
    std::fs::create_dir_all(out)?;
    let title = format!("moving average over {window} episodes");
    let a = out.join("curves.png");
    {
        let root = BitMapBackend::new(&a, (1400, 520)).into_drawing_area();
        root.fill(&WHITE)?;
        let root = root.titled(
            &format!("Success rate and episode return ({title})"),
            ("sans-serif", 24),
        )?;
        let parts = root.split_evenly((1, 2));
        panel(
            &parts[0],
            "success rate",
            &curves(&runs, &["success"], window),
        )?;
        panel(
            &parts[1],
            "episode return",
            &curves(&runs, &["return"], window),
        )?;
        root.present()?;
    }
    let b = out.join("terms.png");
    {
        let root = BitMapBackend::new(&b, (1800, 480)).into_drawing_area();
        root.fill(&WHITE)?;
        let root = root.titled(
            &format!("Episode length and reward terms per episode ({title})"),
            ("sans-serif", 24),
        )?;
        let parts = root.split_evenly((1, 4));
        panel(
            &parts[0],
            "episode length",
            &curves(&runs, &["length"], window),
        )?;
        panel(&parts[1], "reaching", &curves(&runs, &["reaching"], window))?;
        panel(&parts[2], "grasping", &curves(&runs, &["grasping"], window))?;
        panel(
            &parts[3],
            "moving (to the target)",
            &curves(&runs, &["moving", "moving_cube_target"], window),
        )?;
        root.present()?;
    }
    Ok(vec![a, b])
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
