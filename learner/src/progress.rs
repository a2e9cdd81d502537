//! `learner progress RUN_DIR`: a live progress bar of a run (env steps of the total,
//! episodes/s, learner steps/s, recent success rate and return, ETA), read from the
//! run's `progress.json`; ends when the run is done or the learner process is gone.

use crate::train_local::Progress;
use indicatif::{ProgressBar, ProgressStyle};
use std::path::Path;
use std::time::Duration;

fn read(dir: &Path) -> Option<Progress> {
    serde_json::from_str(&std::fs::read_to_string(dir.join("progress.json")).ok()?).ok()
}

fn alive(pid: u32) -> bool {
    Path::new(&format!("/proc/{pid}")).exists()
}

/// Shows the progress of the run in `dir` until it is done (or `pid` exits).
pub fn watch(dir: &Path, pid: Option<u32>) -> anyhow::Result<()> {
    let bar = ProgressBar::new(1);
    bar.set_style(
        ProgressStyle::with_template(
            "{elapsed_precise} [{wide_bar:.cyan/blue}] {pos}/{len} env steps  ETA {eta}\n{msg}",
        )?
        .progress_chars("=> "),
    );
    let mut last: Option<Progress> = None;
    loop {
        if let Some(p) = read(dir) {
            bar.set_length(p.total_env_steps.max(1));
            bar.set_position(p.env_steps.min(p.total_env_steps));
            if last.is_none() {
                // A resumed run starts part-way: the ETA counts from here.
                bar.reset_eta();
            }
            let t = p.elapsed_s.max(1e-9);
            bar.set_message(format!(
                "episode {} | {:.1} episodes/s | {:.0} learner steps/s | weights v{} | last 20: success {:.0} %, return {:.1}",
                p.episodes,
                p.episodes.saturating_sub(p.started_episodes) as f64 / t,
                p.learner_steps.saturating_sub(p.started_learner_steps) as f64 / t,
                p.weight_version,
                100.0 * p.recent_success,
                p.recent_return
            ));
            let done = p.done;
            last = Some(p);
            if done {
                break;
            }
        }
        if pid.is_some_and(|p| !alive(p)) {
            break;
        }
        std::thread::sleep(Duration::from_millis(250));
    }
    match last {
        Some(p) if p.done => bar.finish(),
        _ => bar.abandon_with_message("the learner stopped before the end of the run"),
    }
    Ok(())
}
