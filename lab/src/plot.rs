//! PNG charts (plotters' bitmap backend; text through ab_glyph with the system's DejaVu Sans,
//! which deploy/bootstrap.sh installs if missing).

use crate::results::{read_csv, Group, RunData};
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

fn value(row: &BTreeMap<String, String>, key: &str) -> anyhow::Result<f64> {
    row.get(key)
        .with_context(|| format!("no column {key}"))?
        .parse()
        .with_context(|| format!("column {key}: not a number"))
}

/// What the x-axis of the run charts counts.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum XAxis {
    EnvSteps,
    Episodes,
}

impl XAxis {
    fn name(self) -> &'static str {
        match self {
            XAxis::EnvSteps => "env steps",
            XAxis::Episodes => "episodes",
        }
    }
}

/// One curve per config: at each grid point the mean over the runs that reach it and the
/// band of +- one standard deviation (lower, upper) around it.
pub(crate) struct Curve {
    x: Vec<f64>,
    mean: Vec<f64>,
    band: Vec<(f64, f64)>,
    /// Each run's own values on the grid (where it reaches), drawn thin beside the mean
    /// when there are few ([`MAX_SEED_LINES`]): a band over one failing seed of three
    /// would hide it.
    seeds: Vec<Vec<(f64, f64)>>,
}

/// Runs per curve up to which each run is drawn as a thin line too.
const MAX_SEED_LINES: usize = 5;

/// The values a series can take, to which its band is clipped: a rate's band stays in
/// [0, 1] (mean +- std of three seeds at 0 and 0.24 would reach below 0).
pub(crate) type Bounds = Option<(f64, f64)>;
pub(crate) const RATE: Bounds = Some((0.0, 1.0));

/// mean +- std, clipped to `bounds`.
fn band(mean: f64, std: f64, bounds: Bounds) -> (f64, f64) {
    let (lo, hi) = bounds.unwrap_or((f64::NEG_INFINITY, f64::INFINITY));
    ((mean - std).max(lo), (mean + std).min(hi))
}

/// Points of the curves.
const GRID: usize = 300;

/// The trailing moving average of `v` over `window` values.
pub(crate) fn smooth(v: &[(f64, f64)], window: usize) -> Vec<(f64, f64)> {
    let mut out = Vec::with_capacity(v.len());
    let mut sum = 0.0;
    for i in 0..v.len() {
        sum += v[i].1;
        if i >= window {
            sum -= v[i - window].1;
        }
        out.push((v[i].0, sum / (i + 1).min(window) as f64));
    }
    out
}

/// What one panel shows of a run: `(x, value)`.
pub(crate) type Extract<'a> = &'a dyn Fn(&RunData) -> Vec<(f64, f64)>;

/// The curve of each group: every run's series (from `extract`, against env steps or
/// episodes), averaged by [`average`].
pub(crate) fn curves(groups: &[Group], x: XAxis, extract: Extract, bounds: Bounds) -> Vec<Curve> {
    let mut out = Vec::new();
    for g in groups {
        let runs: Vec<Vec<(f64, f64)>> = g
            .runs
            .iter()
            .map(|r| {
                let s = extract(r);
                match x {
                    XAxis::EnvSteps => s,
                    XAxis::Episodes => {
                        // The episode count at each point's env steps.
                        let steps = r.episode_ends();
                        s.into_iter()
                            .map(|(at, v)| (steps.partition_point(|&e| e < at) as f64 + 1.0, v))
                            .collect()
                    }
                }
            })
            .filter(|s| !s.is_empty())
            .collect();
        out.push(average(&runs, bounds));
    }
    out
}

/// The mean of `runs` on a grid of [`GRID`] steps up to the last run's end, each series
/// held from each point to the next and averaged over the runs that reach each grid point.
/// A run that ends early drops out where it ends (the legend says so); one that ends within
/// a grid step of the last (runs of 1e6 env steps end a few steps apart, at an episode's
/// end) still counts at the last point. The band is clipped to `bounds`.
fn average(runs: &[Vec<(f64, f64)>], bounds: Bounds) -> Curve {
    let end = runs.iter().map(|s| s[s.len() - 1].0).fold(0.0, f64::max);
    let step = end / GRID as f64;
    let mut c = Curve {
        x: Vec::new(),
        mean: Vec::new(),
        band: Vec::new(),
        seeds: vec![Vec::new(); runs.len()],
    };
    for k in 0..=GRID {
        let at = end * k as f64 / GRID as f64;
        let mut vals = Vec::with_capacity(runs.len());
        for (s, line) in runs.iter().zip(&mut c.seeds) {
            if s[0].0 <= at && at < s[s.len() - 1].0 + step {
                let v = s[s.partition_point(|p| p.0 <= at) - 1].1;
                vals.push(v);
                line.push((at, v));
            }
        }
        if vals.is_empty() {
            continue;
        }
        let (m, sd) = crate::results::mean_std(&vals);
        c.x.push(at);
        c.mean.push(m);
        c.band.push(band(m, sd, bounds));
    }
    c
}

/// The y-range of a panel: that of the bands and the per-seed lines, but with a few
/// outlying values (one seed's -800 among returns near -100) left out: a side is cut at
/// the 1st (99th) percentile of every value drawn when what lies beyond is more than twice
/// the span between the two and the middle half of the values is not one value (a sparse
/// signal, mostly 0 with rare spikes, keeps its spikes). (0, 1) for a panel without data or all zeros.
fn y_range(curves: &[Curve]) -> (f64, f64) {
    let mut v: Vec<f64> = curves
        .iter()
        .flat_map(|c| {
            let band = c.band.iter().flat_map(|b| [b.0, b.1]);
            band.chain(c.seeds.iter().flatten().map(|p| p.1))
        })
        .filter(|v| v.is_finite())
        .collect();
    if v.is_empty() {
        return (0.0, 1.0);
    }
    v.sort_by(f64::total_cmp);
    let at = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize];
    let (p1, p99) = (at(0.01), at(0.99));
    let (min, max) = (v[0], v[v.len() - 1]);
    let span = p99 - p1;
    // A signal whose middle half is one value (mostly 0, rare spikes) keeps its spikes.
    let central = at(0.75) > at(0.25);
    let lo = if central && p1 - min > 2.0 * span {
        p1
    } else {
        min
    };
    let hi = if central && max - p99 > 2.0 * span {
        p99
    } else {
        max
    };
    match (lo, hi) {
        (lo, hi) if hi > lo => (lo, hi),
        (0.0, _) => (0.0, 1.0),
        (lo, hi) => (lo - 0.5 * lo.abs(), hi + 0.5 * hi.abs()),
    }
}

#[cfg(test)]
mod y_range_tests {
    use super::*;

    fn curve(values: &[f64]) -> Curve {
        Curve {
            x: (0..values.len()).map(|i| i as f64).collect(),
            mean: values.to_vec(),
            band: values.iter().map(|&v| (v, v)).collect(),
            seeds: Vec::new(),
        }
    }

    #[test]
    fn an_outlier_does_not_stretch_the_axis_but_sparse_spikes_and_zeros_keep_theirs() {
        let mut returns: Vec<f64> = (0..300).map(|i| -100.0 + (i % 20) as f64).collect();
        returns[7] = -800.0;
        let (lo, hi) = y_range(&[curve(&returns)]);
        assert!(lo > -120.0 && hi >= -81.0, "{lo} {hi}");
        let mut grasps = vec![0.0; 300];
        grasps[50] = 0.4;
        assert_eq!(y_range(&[curve(&grasps)]), (0.0, 0.4));
        assert_eq!(y_range(&[curve(&[0.0; 10])]), (0.0, 1.0));
    }
}

/// 1.2M, 350k, 900.
fn short(v: f64) -> String {
    if v >= 1e6 {
        format!("{:.1}M", v / 1e6)
    } else if v >= 1e3 {
        format!("{:.0}k", v / 1e3)
    } else {
        format!("{v:.0}")
    }
}

/// A horizontal line across a panel, with its label (Fig. 9's reward ranges).
pub(crate) type Mark = (f64, &'static str);

/// One panel of a chart: its title, its y-axis (what is counted, in which unit), a curve
/// per group, its marks.
pub(crate) type Panel<'a> = (&'a str, &'a str, Vec<Curve>, &'a [Mark]);

/// The paper's Pick-and-Drag reward ranges (Fig. 9).
const DRAG_RANGES: &[Mark] = &[
    (crate::results::DRAG_RANGE_BOUNDS[0], "range 2: > -100"),
    (crate::results::DRAG_RANGE_BOUNDS[1], "range 3: > 0"),
];

/// The x-axis end all panels of a chart share: the last point of any curve (1 if none), so
/// the panels line up and one without data still shows the runs' span.
fn shared_x_end<'a>(panels: impl IntoIterator<Item = &'a [Curve]>) -> f64 {
    panels
        .into_iter()
        .flatten()
        .filter_map(|c| c.x.last().copied())
        .fold(1.0, f64::max)
}

/// One panel of `curves` from 0 to `x_max`; without any point it says so (runs written
/// before a column existed, or without evaluations).
#[allow(clippy::too_many_arguments)]
fn panel(
    area: &DrawingArea<BitMapBackend, plotters::coord::Shift>,
    (title, y_desc): (&str, &str),
    x_axis: XAxis,
    x_max: f64,
    curves: &[Curve],
    colours: &[RGBAColor],
    marks: &[Mark],
) -> anyhow::Result<()> {
    let (lo, hi) = y_range(curves);
    let (lo, hi) = marks
        .iter()
        .fold((lo, hi), |(lo, hi), m| (lo.min(m.0), hi.max(m.0)));
    let pad = 0.05 * (hi - lo);
    let mut chart = ChartBuilder::on(area)
        .caption(title, ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(80)
        .build_cartesian_2d(0.0..x_max, (lo - pad)..(hi + pad))?;
    chart
        .configure_mesh()
        .x_desc(x_axis.name())
        .y_desc(y_desc)
        .x_label_formatter(&|v| short(*v))
        .label_style(("sans-serif", 14))
        .draw()?;
    if curves.iter().all(|c| c.x.is_empty()) {
        chart.draw_series(std::iter::once(Text::new(
            "no data in these runs",
            (0.35 * x_max, 0.5 * (lo + hi)),
            ("sans-serif", 16).into_font().color(&BLACK.mix(0.6)),
        )))?;
    }
    for (c, &color) in curves.iter().zip(colours) {
        if (2..=MAX_SEED_LINES).contains(&c.seeds.len()) {
            for line in &c.seeds {
                chart.draw_series(LineSeries::new(
                    line.iter().map(|&(x, y)| (x, y.clamp(lo - pad, hi + pad))),
                    color.mix(0.45).stroke_width(1),
                ))?;
            }
        }
        if c.band.iter().any(|(lo, hi)| hi > lo) {
            let band: Vec<(f64, f64)> = (0..c.x.len())
                .map(|k| (c.x[k], c.band[k].1))
                .chain((0..c.x.len()).rev().map(|k| (c.x[k], c.band[k].0)))
                .collect();
            chart.draw_series(std::iter::once(Polygon::new(band, color.mix(0.2).filled())))?;
        }
        chart.draw_series(LineSeries::new(
            c.x.iter().copied().zip(c.mean.iter().copied()),
            color.stroke_width(2),
        ))?;
    }
    for &(y, label) in marks {
        let grey = BLACK.mix(0.6);
        chart.draw_series(DashedLineSeries::new(
            [(0.0, y), (x_max, y)],
            6,
            4,
            grey.stroke_width(1),
        ))?;
        chart.draw_series(std::iter::once(Text::new(
            label,
            (0.01 * x_max, y + 0.02 * (hi - lo)),
            ("sans-serif", 14).into_font().color(&grey),
        )))?;
    }
    Ok(())
}

/// The paper's name for a group label's method (`ebe_ac_diayn(0.2)` -> `EBE-AC(0.2)+DIAYN`,
/// the keys that tell groups apart kept after it) and the colour that method has in every
/// figure of the project, if it is one of the paper's.
fn paper_name(label: &str) -> (String, Option<RGBColor>) {
    let (method, rest) = label.split_once(' ').unwrap_or((label, ""));
    let (wz0, rest) = match rest.strip_prefix("w_z=0") {
        Some(r) => (true, r.trim_start()),
        None => (false, rest),
    };
    let (name, colour) = match method {
        "sac" => ("SAC".to_string(), RGBColor(31, 119, 180)),
        "sac_z" => ("SAC+z".into(), RGBColor(23, 190, 207)),
        "diayn" => ("DIAYN".into(), RGBColor(44, 160, 44)),
        "diayn_z" => ("DIAYN+z".into(), RGBColor(188, 189, 34)),
        "ebe_ac(0.1)" => ("EBE-AC(0.1)".into(), RGBColor(214, 39, 40)),
        "ebe_ac(0.2)" if wz0 => ("EBE-AC(0.2) w_z = 0".into(), RGBColor(127, 127, 127)),
        "ebe_ac(0.2)" => ("EBE-AC(0.2)".into(), RGBColor(255, 127, 14)),
        "ebe_ac(multiple)" => ("EBE-AC(multiple epsilon)".into(), RGBColor(227, 119, 194)),
        "ebe_ac_diayn(0.2)" => ("EBE-AC(0.2)+DIAYN".into(), RGBColor(148, 103, 189)),
        // A method the paper has no figure colour for: its paper name, a palette colour.
        _ => {
            let name = common::method::Method::from_name(method).map(|m| m.spec().paper_name);
            return (
                name.map_or(label.to_string(), |n| {
                    format!("{n}{}", &label[method.len()..])
                }),
                None,
            );
        }
    };
    let name = if wz0 && !name.contains("w_z") {
        format!("{name} w_z = 0")
    } else {
        name
    };
    match rest {
        "" => (name, Some(colour)),
        keys => (format!("{name} {keys}"), None),
    }
}

/// Each group's colour: its method's (`paper_name`) where that is one of the paper's and
/// no other group has it, else one from the palette.
pub(crate) fn colours(groups: &[Group]) -> Vec<RGBAColor> {
    let fixed: Vec<Option<RGBColor>> = groups.iter().map(|g| paper_name(&g.label).1).collect();
    fixed
        .iter()
        .enumerate()
        .map(|(i, c)| match c {
            Some(c) if fixed.iter().filter(|o| *o == &Some(*c)).count() == 1 => c.to_rgba(),
            _ => Palette99::pick(i).to_rgba(),
        })
        .collect()
}

/// Height of the legend strip under the panels, for `n` curves.
fn legend_height(n: usize) -> u32 {
    16 + 22 * n as u32
}

/// The curves' labels in their colours, one per line (the panels share them).
fn legend(
    area: &DrawingArea<BitMapBackend, plotters::coord::Shift>,
    labels: &[String],
    colours: &[RGBAColor],
) -> anyhow::Result<()> {
    for (i, (label, &color)) in labels.iter().zip(colours).enumerate() {
        let y = 8 + 22 * i as i32;
        area.draw(&PathElement::new(
            vec![(20, y + 8), (50, y + 8)],
            color.stroke_width(4),
        ))?;
        area.draw(&Text::new(label.clone(), (60, y), ("sans-serif", 15)))?;
    }
    Ok(())
}

/// The legend entry of each group: its label, how many runs, and where they end if not
/// all at the same point.
pub(crate) fn labels(groups: &[Group], x: XAxis) -> Vec<String> {
    groups
        .iter()
        .map(|g| {
            let ends: Vec<f64> = g
                .runs
                .iter()
                .map(|r| match x {
                    XAxis::EnvSteps => r.env_steps(),
                    XAxis::Episodes => r.episodes.len() as f64,
                })
                .collect();
            let (lo, hi) = ends.iter().fold((f64::INFINITY, 0.0f64), |(lo, hi), &e| {
                (lo.min(e), hi.max(e))
            });
            // Runs end a few steps apart (an episode's end); a spread shows where it is seen.
            if short(lo) != short(hi) {
                format!(
                    "{} (n={}; runs end at {}..{} {})",
                    paper_name(&g.label).0,
                    ends.len(),
                    short(lo),
                    short(hi),
                    x.name()
                )
            } else {
                format!("{} (n={})", paper_name(&g.label).0, ends.len())
            }
        })
        .collect()
}

/// A chart of `panels` side by side (title, curves) over the `labels` of their curves.
pub(crate) fn chart(
    path: &Path,
    width: u32,
    title: &str,
    x: XAxis,
    (labels, colours): (&[String], &[RGBAColor]),
    panels: &[Panel],
) -> anyhow::Result<()> {
    let height = 500 + legend_height(labels.len());
    let root = BitMapBackend::new(path, (width, height)).into_drawing_area();
    root.fill(&WHITE)?;
    let root = root.titled(title, ("sans-serif", 20))?;
    let (plots, key) = root.split_vertically(height - 30 - legend_height(labels.len()));
    let parts = plots.split_evenly((1, panels.len()));
    let x_max = shared_x_end(panels.iter().map(|p| p.2.as_slice()));
    for ((name, y, curves, marks), area) in panels.iter().zip(parts.iter()) {
        panel(area, (name, y), x, x_max, curves, colours, marks)?;
    }
    legend(&key, labels, colours)?;
    root.present()?;
    Ok(())
}

/// What every run of the chart shares of the regime, for its title: the action space and
/// the share of expert-started training episodes (empty where they differ).
pub(crate) fn setting(groups: &[Group]) -> String {
    let runs: Vec<&RunData> = groups.iter().flat_map(|g| &g.runs).collect();
    let same = |f: &dyn Fn(&RunData) -> String| {
        let first = f(runs[0]);
        runs.iter().all(|r| f(r) == first).then_some(first)
    };
    let space = same(&|r| format!("{:?} actions", r.cfg.env.action_space));
    let share = same(&|r| match &r.cfg.curriculum.expert_start_share {
        common::config::Schedule::Constant(0.0) => "no expert starts".to_string(),
        common::config::Schedule::Constant(s) => format!("{} % expert starts", s * 100.0),
        _ => "scheduled expert starts".to_string(),
    });
    let parts: Vec<String> = [space, share].into_iter().flatten().collect();
    match parts.is_empty() {
        true => String::new(),
        false => format!("{}; ", parts.join(", ")),
    }
}

/// Charts of runs like the paper's Figures 2, 6 and 7, against env steps (or episodes):
/// `curves.png`, the deterministic evaluation's success rate (`eval.csv`), the training
/// episodes' success rate and their return in the paper's reward; `terms.png`, episode
/// length, the reaching / grasping / moving rewards per episode and the closest approach
/// to the object; on Pick-and-Drag the return panel marks the paper's ranges (Fig. 9).
/// Runs of one config (everything but the seed) are one curve: the mean
/// over its runs with a band of +- one standard deviation; the label names the method,
/// the keys that differ between the configs, and n. Training values are moving averages
/// over `window` episodes. Returns the files written.
pub fn runs(
    dirs: &[std::path::PathBuf],
    out: &Path,
    window: usize,
    x: XAxis,
) -> anyhow::Result<Vec<std::path::PathBuf>> {
    load_font()?;
    anyhow::ensure!(!dirs.is_empty(), "no run directories given");
    let groups = crate::results::group(crate::results::load_all(dirs)?);
    std::fs::create_dir_all(out)?;
    let episodes =
        |cols: &'static [&'static str]| move |r: &RunData| smooth(&r.episode_series(cols), window);
    let eval = |r: &RunData| r.eval_series("success_rate");
    let band = format!(
        "{}mean +- std over seeds, thin: each seed; training: the policy's own episodes, moving average of {window}",
        setting(&groups)
    );
    // Every panel has a curve for every group (empty if a run lacks the column), so the
    // colours and the legend agree.
    let names = labels(&groups, x);
    let colours = colours(&groups);
    let drag = groups
        .iter()
        .flat_map(|g| &g.runs)
        .all(|r| r.cfg.run.task == common::config::Task::PickAndDrag);
    let ranges: &[Mark] = if drag { DRAG_RANGES } else { &[] };
    let a = out.join("curves.png");
    chart(
        &a,
        1800,
        &format!("Success and return ({band})"),
        x,
        (&names, &colours),
        &[
            (
                "evaluation success (deterministic)",
                "success rate (of the evaluation episodes)",
                curves(&groups, x, &eval, RATE),
                &[],
            ),
            (
                "training success (the policy's own episodes)",
                "success rate (per episode)",
                curves(&groups, x, &episodes(&["success"]), RATE),
                &[],
            ),
            (
                "episode return (the paper's reward)",
                "return per episode",
                curves(&groups, x, &episodes(&["paper_return", "return"]), None),
                ranges,
            ),
        ],
    )?;
    let b = out.join("terms.png");
    chart(
        &b,
        2200,
        &format!("Episode length and reward terms per episode ({band})"),
        x,
        (&names, &colours),
        &[
            (
                "episode length",
                "env steps per episode",
                curves(&groups, x, &episodes(&["length"]), None),
                &[],
            ),
            (
                "reaching",
                "r_reaching summed per episode",
                curves(&groups, x, &episodes(&["reaching"]), None),
                &[],
            ),
            (
                "grasping",
                "r_grasping summed per episode",
                curves(&groups, x, &episodes(&["grasping"]), None),
                &[],
            ),
            (
                "moving (to the target)",
                "r_moving summed per episode",
                curves(
                    &groups,
                    x,
                    &episodes(&["moving", "moving_cube_target"]),
                    None,
                ),
                &[],
            ),
            (
                "closest approach to the object, m",
                "least distance per episode, m",
                curves(&groups, x, &episodes(&["closest_distance"]), None),
                &[],
            ),
        ],
    )?;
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_rate_band_stays_in_zero_to_one_and_others_are_not_clipped() {
        let close = |(a, b): (f64, f64), (c, d): (f64, f64)| (a - c).abs() + (b - d).abs() < 1e-12;
        assert!(close(band(0.08, 0.11, RATE), (0.0, 0.19)));
        assert!(close(band(0.95, 0.1, RATE), (0.85, 1.0)));
        assert!(close(band(-150.0, 20.0, None), (-170.0, -130.0)));
    }

    #[test]
    fn runs_that_end_a_few_steps_apart_all_count_at_the_end_and_an_early_one_drops_out() {
        let run = |end: f64, v: f64| vec![(0.0, v), (end, v)];
        let c = average(&[run(1_000_008.0, 1.0), run(1_000_065.0, 0.0)], None);
        assert_eq!(c.x.len(), GRID + 1);
        assert!(
            c.mean.iter().all(|&m| m == 0.5),
            "{:?}",
            &c.mean[GRID - 2..]
        );
        let c = average(&[run(500_000.0, 1.0), run(1_000_000.0, 0.0)], None);
        assert_eq!(c.mean[GRID / 2 - 1], 0.5);
        assert_eq!(
            c.mean[GRID / 2 + 2],
            0.0,
            "the run that ended at 500k is out"
        );
    }

    #[test]
    fn panels_share_the_x_end_and_one_without_data_gets_it_too() {
        let curve = |end: f64| average(&[vec![(0.0, 1.0), (end, 1.0)]], None);
        let (eval, episodes, missing) =
            ([curve(40_000.0)], [curve(60_000.0)], [average(&[], None)]);
        assert!(
            missing[0].x.is_empty(),
            "a column no run has gives an empty curve"
        );
        assert_eq!(
            shared_x_end([&eval[..], &episodes[..], &missing[..]]),
            60_000.0
        );
        assert_eq!(shared_x_end([&missing[..]]), 1.0, "no data at all");
    }

    #[test]
    fn methods_have_the_papers_names_and_one_colour_each() {
        assert_eq!(paper_name("ebe_ac_diayn(0.2)").0, "EBE-AC(0.2)+DIAYN");
        assert_eq!(paper_name("ebe_ac(0.2) w_z=0").0, "EBE-AC(0.2) w_z = 0");
        assert_eq!(paper_name("ebe_ac(multiple)").0, "EBE-AC(multiple epsilon)");
        assert_eq!(paper_name("sac_z").0, "SAC+z");
        // The same method keeps its colour from figure to figure; keys that tell groups
        // apart are kept in the name (and take palette colours).
        assert_eq!(paper_name("ebe_ac(0.1)").1, paper_name("ebe_ac(0.1)").1);
        assert_ne!(paper_name("ebe_ac(0.1)").1, paper_name("sac").1);
        let (name, colour) = paper_name("sac env.action_space=\"cartesian\"");
        assert_eq!(
            (name.as_str(), colour),
            ("SAC env.action_space=\"cartesian\"", None)
        );
    }
}
