//! Runs read back for comparison: their resolved config, `episodes.csv` and `eval.csv`;
//! grouping by the whole config except the seed (and the keys that only say where a run
//! lives or how often it reports); labels that name the method and the keys that differ;
//! and each run's summary figures (what `lab sweep` tabulates and `lab plot` draws).

use anyhow::Context;
use common::config::{Schedule, TemperatureSetting};
use common::Config;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Config keys that do not change what a run learns: ignored when grouping runs.
const NOT_THE_EXPERIMENT: &[&str] = &[
    "run.seed",
    "train.total_env_steps",
    "train.threads",
    "train.runs_dir",
    "train.eval_every",
    "train.eval_episodes",
    "train.checkpoint_every",
    "train.keep_checkpoints",
    "runtime.run_id",
    "runtime.iceoryx2_config",
    "runtime.peer_timeout",
];

/// One CSV row, column -> value.
pub type Row = BTreeMap<String, String>;

/// A run directory read back.
pub struct RunData {
    pub dir: PathBuf,
    pub cfg: Config,
    pub episodes: Vec<Row>,
    /// Empty if the run has not evaluated yet.
    pub eval: Vec<Row>,
}

impl RunData {
    pub fn load(dir: &Path) -> anyhow::Result<RunData> {
        let cfg = Config::load(Some(&dir.join("config.toml")), &[])?;
        let episodes = read_csv(&dir.join("episodes.csv"))
            .map_err(|e| common::cli::BadInput(format!("{e:#}")))?;
        if episodes.is_empty() {
            return Err(common::cli::BadInput(format!(
                "{}: no episodes yet: nothing to plot",
                dir.join("episodes.csv").display()
            ))
            .into());
        }
        let eval_path = dir.join("eval.csv");
        let eval = if eval_path.exists() || eval_path.with_extension("csv.gz").exists() {
            read_csv(&eval_path)?
        } else {
            Vec::new()
        };
        Ok(RunData {
            dir: dir.to_path_buf(),
            cfg,
            episodes,
            eval,
        })
    }

    /// `(env_steps, value)` of `column` over the policy's own episodes (those the
    /// curriculum's expert did not start; the first of `columns` the run has); empty if it
    /// has none of them.
    pub fn episode_series(&self, columns: &[&str]) -> Vec<(f64, f64)> {
        let own: Vec<Row> = self
            .episodes
            .iter()
            .filter(|r| !expert_start(r))
            .cloned()
            .collect();
        series(&own, columns)
    }

    /// The env steps at the end of every training episode, expert-start ones included.
    pub fn episode_ends(&self) -> Vec<f64> {
        series(&self.episodes, &["env_steps"])
            .into_iter()
            .map(|p| p.0)
            .collect()
    }

    /// `(env_steps, value)` of `column` of `eval.csv`.
    pub fn eval_series(&self, column: &str) -> Vec<(f64, f64)> {
        series(&self.eval, &[column])
    }

    /// Env steps of the run so far.
    pub fn env_steps(&self) -> f64 {
        self.episodes
            .last()
            .and_then(|r| r.get("env_steps")?.parse().ok())
            .unwrap_or(0.0)
    }
}

/// Rows of a CSV file as column -> value maps; `X.csv` may also be stored as `X.csv.gz`
/// (as committed results are). An empty file (a run's `eval.csv` before its first
/// evaluation) has no rows.
pub fn read_csv(path: &Path) -> anyhow::Result<Vec<BTreeMap<String, String>>> {
    let gz = path.with_extension("csv.gz");
    let text = if !path.exists() && gz.exists() {
        let mut text = String::new();
        std::io::Read::read_to_string(
            &mut flate2::read::GzDecoder::new(
                std::fs::File::open(&gz).with_context(|| format!("reading {}", gz.display()))?,
            ),
            &mut text,
        )
        .with_context(|| format!("reading {}", gz.display()))?;
        text
    } else {
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?
    };
    let mut lines = text.lines();
    let Some(header) = lines.next() else {
        return Ok(Vec::new());
    };
    let header: Vec<&str> = header.split(',').collect();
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

/// Whether the curriculum's expert acted the first steps of this episode.
fn expert_start(r: &Row) -> bool {
    r.get("expert_steps")
        .and_then(|v| v.parse::<f64>().ok())
        .is_some_and(|v| v > 0.0)
}

fn series(rows: &[Row], columns: &[&str]) -> Vec<(f64, f64)> {
    let Some(col) = columns
        .iter()
        .find(|c| rows.first().is_some_and(|r| r.contains_key(**c)))
    else {
        return Vec::new();
    };
    rows.iter()
        .filter_map(|r| Some((r.get("env_steps")?.parse().ok()?, r[*col].parse().ok()?)))
        .collect()
}

/// The method's label as the paper writes it: `sac`, `ebe_ac(0.1)`, `ebe_ac(multiple)
/// w_z=0`, ...
pub fn method_label(cfg: &Config) -> String {
    let mut label = cfg.algo.method.name().to_string();
    if cfg.algo.method.spec().has_heuristic() {
        let eps = match &cfg.ebe.epsilon {
            Schedule::Constant(e) => format!("{e}"),
            Schedule::Stages(_) => "multiple".into(),
        };
        label = format!("{label}({eps})");
        if let TemperatureSetting::Fixed(w) = cfg.ebe.w_z {
            label = format!("{label} w_z={w}");
        }
    }
    label
}

/// The resolved config as dotted keys -> values, without [`NOT_THE_EXPERIMENT`].
fn experiment_keys(cfg: &Config) -> BTreeMap<String, String> {
    fn walk(prefix: &str, v: &toml::Value, out: &mut BTreeMap<String, String>) {
        match v {
            toml::Value::Table(t) => {
                for (k, v) in t {
                    let key = if prefix.is_empty() {
                        k.clone()
                    } else {
                        format!("{prefix}.{k}")
                    };
                    walk(&key, v, out);
                }
            }
            other => {
                out.insert(prefix.to_string(), other.to_string());
            }
        }
    }
    let mut out = BTreeMap::new();
    let table = toml::Value::try_from(cfg).expect("a Config always serializes");
    walk("", &table, &mut out);
    for k in NOT_THE_EXPERIMENT {
        out.remove(*k);
    }
    out
}

/// Runs of one config (all but the seed), with a label that tells it from the others.
pub struct Group {
    pub label: String,
    pub runs: Vec<RunData>,
}

/// Groups `runs` by their whole config except the seed (and [`NOT_THE_EXPERIMENT`]);
/// each label is the method's, then every key whose value differs between the groups
/// (method keys aside), e.g. `sac env.action_space="cartesian"`. Groups keep the order
/// in which their first run came.
pub fn group(runs: Vec<RunData>) -> Vec<Group> {
    let mut keyed: Vec<(BTreeMap<String, String>, Vec<RunData>)> = Vec::new();
    for r in runs {
        let k = experiment_keys(&r.cfg);
        match keyed.iter_mut().find(|(key, _)| *key == k) {
            Some((_, v)) => v.push(r),
            None => keyed.push((k, vec![r])),
        }
    }
    let differing: Vec<String> = keyed
        .first()
        .map(|(first, _)| {
            let mut all: std::collections::BTreeSet<&String> = first.keys().collect();
            for (k, _) in &keyed {
                all.extend(k.keys());
            }
            all.into_iter()
                .filter(|key| {
                    !key.starts_with("algo.method")
                        && !key.starts_with("ebe.epsilon")
                        && !key.starts_with("ebe.w_z")
                        && keyed.iter().any(|(k, _)| k.get(*key) != first.get(*key))
                })
                .cloned()
                .collect()
        })
        .unwrap_or_default();
    keyed
        .into_iter()
        .map(|(keys, runs)| {
            let mut label = method_label(&runs[0].cfg);
            for d in &differing {
                let v = keys.get(d).map_or("-", String::as_str);
                label.push_str(&format!(" {d}={v}"));
            }
            Group { label, runs }
        })
        .collect()
}

/// A run's summary figures.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct Summary {
    pub env_steps: f64,
    /// The last evaluation's success rate (training's periodic evaluation).
    pub final_eval_success: f64,
    pub final_eval_return: f64,
    /// Env steps at the first evaluation with success >= 0.5 (`None`: never).
    pub steps_to_half_success: Option<f64>,
    /// The area under the evaluation success curve over env steps, as a fraction of the
    /// run's length (the curve starts at 0 success at 0 steps).
    pub success_auc: f64,
    /// Over the policy's own training episodes (no expert start) that end in the last
    /// 10 % of the run's env steps: the mean paper return per episode, and the grasping
    /// and moving terms per env step (the task's moving terms summed: Drag has two).
    pub last_paper_return: f64,
    pub last_reaching_per_step: f64,
    pub last_grasping_per_step: f64,
    pub last_moving_per_step: f64,
    /// The mean over those episodes of each one's closest approach of the gripper to the
    /// object, m (NaN where the task has none).
    pub last_closest_distance: f64,
    /// Pick-and-Drag: env steps at the first episode end where the mean paper return over
    /// the policy's last [`RANGE_WINDOW`] own episodes is in the paper's range 2 and in
    /// range 3 ([`DRAG_RANGE_BOUNDS`]); `None`: never, or another task.
    pub steps_to_range2: Option<f64>,
    pub steps_to_range3: Option<f64>,
    /// The share of the training episodes in the last 10 % that the expert started (left
    /// out of the figures above), and their success rate (NaN without any).
    pub last_expert_start_share: f64,
    pub last_expert_start_success: f64,
}

/// The paper's Pick-and-Drag reward ranges (Fig. 9), in the paper's reward: range 2 is
/// above the first bound, range 3 above the second.
pub const DRAG_RANGE_BOUNDS: [f64; 2] = [-100.0, 0.0];

/// Episodes in the trailing mean that decides when a run reaches a reward range: enough
/// that a few lucky episodes do not count as reaching it.
pub const RANGE_WINDOW: usize = 100;

/// Env steps at the first episode end where the mean of `returns` over the last
/// `window` episodes (a full window) exceeds `threshold`.
fn first_mean_above(returns: &[(f64, f64)], window: usize, threshold: f64) -> Option<f64> {
    let mut sum = 0.0;
    for (i, &(steps, v)) in returns.iter().enumerate() {
        sum += v;
        if i >= window {
            sum -= returns[i - window].1;
        }
        if i + 1 >= window && sum / window as f64 > threshold {
            return Some(steps);
        }
    }
    None
}

/// The summary figures of `run`.
pub fn summarize(run: &RunData) -> Summary {
    let success = run.eval_series("success_rate");
    let ret = run.eval_series("mean_return");
    let mut auc = 0.0;
    let mut prev = (0.0, 0.0);
    for &p in &success {
        auc += (p.0 - prev.0) * (p.1 + prev.1) / 2.0;
        prev = p;
    }
    let end = run.env_steps();
    let value = |r: &Row, k: &str| r.get(k).and_then(|v| v.parse::<f64>().ok());
    let (expert, last): (Vec<&Row>, Vec<&Row>) = run
        .episodes
        .iter()
        .filter(|r| value(r, "env_steps").is_some_and(|s| s > 0.9 * end))
        .partition(|r| expert_start(r));
    let expert_successes = expert
        .iter()
        .filter(|r| value(r, "success") == Some(1.0))
        .count();
    let total = |f: &dyn Fn(&Row) -> f64| last.iter().map(|r| f(r)).sum::<f64>();
    let steps = total(&|r| value(r, "length").unwrap_or(0.0));
    let moving = |r: &Row| -> f64 {
        r.iter()
            .filter(|(k, _)| k.starts_with("moving"))
            .filter_map(|(_, v)| v.parse::<f64>().ok())
            .sum()
    };
    let drag = run.cfg.run.task == common::Task::PickAndDrag;
    let paper_return = run.episode_series(&["paper_return"]);
    let to_range = |threshold| {
        drag.then(|| first_mean_above(&paper_return, RANGE_WINDOW, threshold))
            .flatten()
    };
    Summary {
        last_paper_return: total(&|r| value(r, "paper_return").unwrap_or(f64::NAN))
            / last.len() as f64,
        last_reaching_per_step: total(&|r| value(r, "reaching").unwrap_or(0.0)) / steps,
        last_closest_distance: total(&|r| value(r, "closest_distance").unwrap_or(f64::NAN))
            / last.len() as f64,
        steps_to_range2: to_range(DRAG_RANGE_BOUNDS[0]),
        steps_to_range3: to_range(DRAG_RANGE_BOUNDS[1]),
        last_grasping_per_step: total(&|r| value(r, "grasping").unwrap_or(0.0)) / steps,
        last_moving_per_step: total(&moving) / steps,
        env_steps: end,
        final_eval_success: success.last().map_or(0.0, |p| p.1),
        final_eval_return: ret.last().map_or(f64::NAN, |p| p.1),
        steps_to_half_success: success.iter().find(|p| p.1 >= 0.5).map(|p| p.0),
        success_auc: if prev.0 > 0.0 { auc / prev.0 } else { 0.0 },
        last_expert_start_share: expert.len() as f64 / (expert.len() + last.len()).max(1) as f64,
        last_expert_start_success: expert_successes as f64 / expert.len() as f64,
    }
}

/// Mean and (population) standard deviation.
pub fn mean_std(v: &[f64]) -> (f64, f64) {
    if v.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let n = v.len() as f64;
    let mean = v.iter().sum::<f64>() / n;
    let var = v.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / n;
    (mean, var.sqrt())
}

/// Reads every run in `dirs`, naming the one that fails.
pub fn load_all(dirs: &[PathBuf]) -> anyhow::Result<Vec<RunData>> {
    dirs.iter()
        .map(|d| RunData::load(d).with_context(|| format!("run {}", d.display())))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(sets: &[&str], eval: &[(f64, f64)]) -> RunData {
        let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
        let row = |s: f64, v: f64| -> Row {
            [("env_steps", s), ("success_rate", v), ("mean_return", 1.0)]
                .into_iter()
                .map(|(k, v)| (k.to_string(), v.to_string()))
                .collect()
        };
        RunData {
            dir: PathBuf::from("x"),
            cfg: Config::load(None, &sets).unwrap(),
            episodes: vec![row(eval.last().map_or(0.0, |p| p.0), 0.0)],
            eval: eval.iter().map(|&(s, v)| row(s, v)).collect(),
        }
    }

    #[test]
    fn runs_group_by_config_except_the_seed_and_labels_name_what_differs() {
        let groups = group(vec![
            run(&["run.seed=1"], &[]),
            run(&["run.seed=2", "train.total_env_steps=5"], &[]),
            run(&["run.seed=1", "replay.capacity=2000"], &[]),
            run(&["algo.method=\"ebe_ac\""], &[]),
        ]);
        let labels: Vec<&str> = groups.iter().map(|g| g.label.as_str()).collect();
        assert_eq!(
            labels,
            [
                "sac replay.capacity=1000",
                "sac replay.capacity=2000",
                "ebe_ac(0.1) replay.capacity=1000"
            ]
        );
        assert_eq!(groups[0].runs.len(), 2, "seeds and lengths are one config");
    }

    #[test]
    fn summary_figures() {
        let r = run(&[], &[(100.0, 0.0), (200.0, 0.6), (400.0, 1.0)]);
        let s = summarize(&r);
        assert_eq!(s.final_eval_success, 1.0);
        assert_eq!(s.steps_to_half_success, Some(200.0));
        // Trapezoids: 0 + 30 + 160 over 400 steps.
        assert!((s.success_auc - 190.0 / 400.0).abs() < 1e-12);
        assert_eq!(
            summarize(&run(&[], &[(100.0, 0.2)])).steps_to_half_success,
            None
        );
        // The last 10 % of 1,000 env steps: the episodes ending after 900.
        let mut r = run(&[], &[]);
        r.episodes = [(500.0, 9.0), (950.0, 1.0), (1000.0, 3.0)]
            .iter()
            .map(|&(steps, grasping)| {
                [
                    ("env_steps", steps),
                    ("length", 50.0),
                    ("paper_return", grasping * 10.0),
                    ("grasping", grasping),
                    ("moving_stick_cube", 1.0),
                    ("moving_cube_target", 2.0),
                ]
                .into_iter()
                .map(|(k, v)| (k.to_string(), v.to_string()))
                .collect()
            })
            .collect();
        let s = summarize(&r);
        assert_eq!(s.last_paper_return, 20.0);
        assert_eq!(s.last_grasping_per_step, 4.0 / 100.0);
        assert_eq!(s.last_moving_per_step, 6.0 / 100.0);
        assert_eq!(s.last_reaching_per_step, 0.0, "no reaching column: none");
        assert!(s.last_closest_distance.is_nan(), "no closest approach: NaN");
        assert_eq!(s.steps_to_range2, None, "ranges are Pick-and-Drag's");
        assert_eq!(s.last_expert_start_share, 0.0);
        // An expert-start episode in the last 10 % is left out of the policy's figures
        // and counted apart.
        let mut expert = r.episodes[2].clone();
        expert.insert("env_steps".into(), "990".into());
        expert.insert("grasping".into(), "50".into());
        expert.insert("expert_steps".into(), "12".into());
        expert.insert("success".into(), "1".into());
        r.episodes.insert(2, expert);
        let s = summarize(&r);
        assert_eq!(
            s.last_grasping_per_step,
            4.0 / 100.0,
            "the expert's grasp is not the policy's"
        );
        assert!((s.last_expert_start_share - 1.0 / 3.0).abs() < 1e-12);
        assert_eq!(s.last_expert_start_success, 1.0);
        assert_eq!(r.episode_series(&["grasping"]).len(), 3);
        assert_eq!(r.episode_ends().len(), 4);
        let returns: Vec<(f64, f64)> = [-150.0, -90.0, -80.0, 10.0, 30.0]
            .iter()
            .enumerate()
            .map(|(i, &v)| (100.0 * (i + 1) as f64, v))
            .collect();
        // Means over two: -120, -85, -35, 20.
        assert_eq!(first_mean_above(&returns, 2, -100.0), Some(300.0));
        assert_eq!(first_mean_above(&returns, 2, 0.0), Some(500.0));
        assert_eq!(first_mean_above(&returns, 2, 50.0), None);
        assert_eq!(
            first_mean_above(&returns[..1], 2, -200.0),
            None,
            "a full window"
        );
        let (m, sd) = mean_std(&[1.0, 3.0]);
        assert_eq!((m, sd), (2.0, 1.0));
    }

    #[test]
    fn csv_rows_by_column_and_an_empty_file_has_none() {
        let dir = std::env::temp_dir().join(format!("read-csv-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let (empty, full) = (dir.join("eval.csv"), dir.join("episodes.csv"));
        std::fs::write(&empty, "").unwrap();
        std::fs::write(&full, "env_steps,success\n100,0\n200,1\n").unwrap();
        assert!(read_csv(&empty).unwrap().is_empty());
        let rows = read_csv(&full).unwrap();
        assert_eq!(rows.len(), 2);
        assert_eq!(rows[1]["env_steps"], "200");
        assert_eq!(rows[1]["success"], "1");
        assert!(read_csv(&dir.join("none.csv")).is_err(), "a missing file");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
