//! EBE-AC's mechanism, in a chart per run group (`mechanism.png`, beside `curves.png`):
//! how often the heuristic policy pi_z acts (its share of the policy's own steps per 10k
//! env steps), pi_z's own deterministic evaluation beside pi_s's, the information bonus
//! and pi_z's temperature w_z per update, and the closest approach of the episodes each
//! policy led (per-episode selection: an episode is pi_z's if pi_z acted all of its policy
//! steps, pi_s's if it acted none). This is where a reader sees whether pi_z explores where
//! pi_s does not.

use crate::plot::{chart, colours, curves, labels, setting, smooth, Panel, XAxis, RATE};
use crate::results::RunData;
use std::path::{Path, PathBuf};

/// The width of the bins of pi_z's share, env steps.
const BIN: f64 = 10_000.0;

/// A number of column `key` of `row` (0 if missing).
fn number(row: &crate::results::Row, key: &str) -> f64 {
    row.get(key).and_then(|v| v.parse().ok()).unwrap_or(0.0)
}

/// pi_z's share of the policy's own steps per [`BIN`] env steps (steps acted by the expert
/// not counted).
fn heuristic_share(r: &RunData) -> Vec<(f64, f64)> {
    let mut bins: Vec<(f64, f64)> = Vec::new();
    for row in &r.episodes {
        let bin = (number(row, "env_steps") / BIN).floor() as usize;
        if bins.len() <= bin {
            bins.resize(bin + 1, (0.0, 0.0));
        }
        let own = number(row, "length") - number(row, "expert_steps");
        bins[bin].0 += number(row, "heuristic_steps");
        bins[bin].1 += own.max(0.0);
    }
    bins.iter()
        .enumerate()
        .filter(|(_, (_, n))| *n > 0.0)
        .map(|(i, (z, n))| ((i as f64 + 1.0) * BIN, z / n))
        .collect()
}

/// The closest approach of the policy's own episodes led by pi_z (`heuristic`) or by pi_s.
fn closest_led_by(r: &RunData, heuristic: bool, window: usize) -> Vec<(f64, f64)> {
    let led: Vec<(f64, f64)> = r
        .episodes
        .iter()
        .filter(|row| number(row, "expert_steps") == 0.0)
        .filter(|row| {
            let z = number(row, "heuristic_steps");
            if heuristic {
                z > 0.0 && z == number(row, "length")
            } else {
                z == 0.0
            }
        })
        .map(|row| (number(row, "env_steps"), number(row, "closest_distance")))
        .collect();
    smooth(&led, window)
}

/// `(env_steps, value)` of `column` of the run's updates.csv (each row at its episode's
/// end); empty without one.
fn update_series(r: &RunData, column: &str, window: usize) -> Vec<(f64, f64)> {
    let Ok(rows) = crate::results::read_csv(&r.dir.join("updates.csv")) else {
        return Vec::new();
    };
    let ends = r.episode_ends();
    let points: Vec<(f64, f64)> = rows
        .iter()
        .filter_map(|row| {
            let episode = row.get("episode")?.parse::<usize>().ok()?;
            let at = *ends.get(episode.checked_sub(1)?)?;
            Some((at, row.get(column)?.parse().ok()?))
        })
        .collect();
    smooth(&points, window)
}

/// `mechanism.png` in `out` of the runs in `dirs` whose method has pi_z, one curve per
/// config as in `lab plot` (none written if no run has pi_z).
pub fn chart_of(dirs: &[PathBuf], out: &Path, window: usize) -> anyhow::Result<Option<PathBuf>> {
    let runs: Vec<RunData> = crate::results::load_all(dirs)?
        .into_iter()
        .filter(|r| r.cfg.algo.method.spec().has_heuristic())
        .collect();
    if runs.is_empty() {
        return Ok(None);
    }
    let ebe = crate::results::group(runs);
    let x = XAxis::EnvSteps;
    let names = labels(&ebe, x);
    let colours = colours(&ebe);
    let eval = |column: &'static str| move |r: &RunData| r.eval_series(column);
    let panels: Vec<Panel> = vec![
        (
            "pi_z's share of steps, per 10k env steps",
            "share of the policy's steps",
            curves(&ebe, x, &heuristic_share, RATE),
            &[],
        ),
        (
            "evaluation success of pi_s (deployed)",
            "success rate",
            curves(&ebe, x, &eval("success_rate"), RATE),
            &[],
        ),
        (
            "evaluation success of pi_z",
            "success rate",
            curves(&ebe, x, &eval("success_rate_z"), RATE),
            &[],
        ),
        (
            "information bonus i(s, a) per update",
            "mean over the batch, nats",
            curves(&ebe, x, &|r: &RunData| update_series(r, "mi", window), None),
            &[],
        ),
        (
            "pi_z's temperature w_z",
            "w_z",
            curves(
                &ebe,
                x,
                &|r: &RunData| update_series(r, "temperature_z", window),
                None,
            ),
            &[],
        ),
        (
            "closest approach, pi_s-led episodes, m",
            "least distance per episode, m",
            curves(
                &ebe,
                x,
                &|r: &RunData| closest_led_by(r, false, window),
                None,
            ),
            &[],
        ),
        (
            "closest approach, pi_z-led episodes, m",
            "least distance per episode, m",
            curves(
                &ebe,
                x,
                &|r: &RunData| closest_led_by(r, true, window),
                None,
            ),
            &[],
        ),
    ];
    let path = out.join("mechanism.png");
    chart(
        &path,
        3000,
        &format!(
            "EBE-AC's mechanism ({}mean +- std over seeds, thin: each seed; the policy's own episodes; per-update and closest-approach values: moving average over {window})",
            setting(&ebe)
        ),
        x,
        (&names, &colours),
        &panels,
    )?;
    Ok(Some(path))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(rows: &[[f64; 5]]) -> RunData {
        let keys = [
            "env_steps",
            "length",
            "expert_steps",
            "heuristic_steps",
            "closest_distance",
        ];
        RunData {
            dir: PathBuf::from("/nonexistent"),
            cfg: common::Config::default(),
            episodes: rows
                .iter()
                .map(|r| {
                    keys.iter()
                        .map(|k| k.to_string())
                        .zip(r.iter().map(|v| v.to_string()))
                        .collect()
                })
                .collect(),
            eval: Vec::new(),
        }
    }

    #[test]
    fn pi_z_share_counts_the_policy_steps_per_bin_and_episodes_are_led_by_who_acted_them() {
        let r = run(&[
            // env_steps, length, expert_steps, heuristic_steps, closest
            [100.0, 100.0, 0.0, 100.0, 0.05], // pi_z's
            [200.0, 100.0, 0.0, 0.0, 0.20],   // pi_s's
            [300.0, 100.0, 50.0, 0.0, 0.01],  // expert start: in neither, its 50 own steps count
            [10_100.0, 100.0, 0.0, 0.0, 0.30],
        ]);
        assert_eq!(
            heuristic_share(&r),
            vec![(10_000.0, 100.0 / 250.0), (20_000.0, 0.0)]
        );
        assert_eq!(closest_led_by(&r, true, 1), vec![(100.0, 0.05)]);
        assert_eq!(
            closest_led_by(&r, false, 1),
            vec![(200.0, 0.20), (10_100.0, 0.30)]
        );
        assert!(update_series(&r, "mi", 1).is_empty(), "no updates.csv");
    }
}
