//! `lab progress RUN_DIR`: a live progress bar of a run (env steps of the total,
//! episodes/s, learner steps/s, recent success rate and return, ETA), read from the
//! run's `progress.json`; ends when the run ends, when the learner process is gone, or when
//! a run nobody is writing has been still for a while.

use common::cli::BadInput;
use indicatif::{ProgressBar, ProgressStyle};
use learner::trainer::Progress;
use std::path::Path;
use std::time::{Duration, SystemTime};

/// The run's progress and when it was written.
fn read(dir: &Path) -> Option<(Progress, SystemTime)> {
    let path = dir.join("progress.json");
    let written = std::fs::metadata(&path).ok()?.modified().ok()?;
    Some((
        serde_json::from_str(&std::fs::read_to_string(path).ok()?).ok()?,
        written,
    ))
}

fn alive(pid: u32) -> bool {
    Path::new(&format!("/proc/{pid}")).exists()
}

/// A live learner rewrites progress.json about once a second: without `--pid`, a run whose
/// file has not changed for this long is not running.
const STALE: Duration = Duration::from_secs(10);

/// Shows the progress of the run in `dir` until it ends (or `pid` exits, or, without
/// `pid`, nothing has been written for [`STALE`]). A progress.json written before the
/// watch began (by an earlier attempt of a resumed run) is not taken for the live one.
pub fn watch(dir: &Path, pid: Option<u32>) -> anyhow::Result<()> {
    if !dir.join("config.toml").is_file() {
        return Err(BadInput(format!(
            "{}: expected a run directory (runs/<id>/ with config.toml)",
            dir.display()
        ))
        .into());
    }
    let began = SystemTime::now();
    let bar = ProgressBar::new(1);
    bar.set_style(
        ProgressStyle::with_template(
            "{elapsed_precise} [{wide_bar:.cyan/blue}] {pos}/{len} env steps  ETA {eta}\n{msg}",
        )?
        .progress_chars("=> "),
    );
    let mut last: Option<Progress> = None;
    let mut written = SystemTime::UNIX_EPOCH;
    loop {
        if let Some((p, at)) = read(dir) {
            written = at;
            // Written by this attempt of the run (a second of slack for a live one).
            let live = at + Duration::from_secs(2) >= began;
            if live || pid.is_none() {
                show(&bar, &p, last.is_none());
                // An old file that says the run ended (or, from before `ended`, is done).
                let ended = p.ended || (p.done && !live);
                last = Some(p);
                if ended && (live || pid.is_none()) {
                    break;
                }
            }
        }
        if let Some(p) = pid {
            if !alive(p) {
                break;
            }
        } else if SystemTime::now()
            .duration_since(written.max(began))
            .unwrap_or_default()
            > STALE
        {
            break;
        }
        std::thread::sleep(Duration::from_millis(250));
    }
    let end = match &last {
        Some(p) if p.done => format!("finished: {} env steps, {} episodes", p.env_steps, p.episodes),
        Some(p) if pid.is_none() && !p.ended => format!(
            "not running: progress.json unchanged for {:.0} s (stopped at episode {}; a stopped run goes on with deploy/local.sh --resume {})",
            SystemTime::now()
                .duration_since(written)
                .unwrap_or_default()
                .as_secs_f64(),
            p.episodes,
            dir.display()
        ),
        Some(p) => format!(
            "stopped before the end of the run, at episode {} (deploy/local.sh --resume {} goes on)",
            p.episodes,
            dir.display()
        ),
        None => "the run wrote no progress".into(),
    };
    if last.as_ref().is_some_and(|p| p.done) {
        bar.finish_with_message(end.clone());
    } else {
        bar.abandon_with_message(end.clone());
    }
    // Off a terminal the bar draws nothing: say how it ended all the same.
    if bar.is_hidden() {
        eprintln!("{end}");
    }
    Ok(())
}

/// Puts the progress `p` on the bar (`first`: the ETA counts from here).
fn show(bar: &ProgressBar, p: &Progress, first: bool) {
    bar.set_length(p.total_env_steps.max(1));
    bar.set_position(p.env_steps.min(p.total_env_steps));
    if first {
        // A resumed run starts part-way.
        bar.reset_eta();
    }
    let t = p.elapsed_s.max(1e-9);
    bar.set_message(format!(
        "episode {} | {:.1} episodes/s | {:.0} learner steps/s | weights v{} | policy's last 20: success {:.0} %, return {:.1}",
        p.episodes,
        p.episodes.saturating_sub(p.started_episodes) as f64 / t,
        p.learner_steps.saturating_sub(p.started_learner_steps) as f64 / t,
        p.weight_version,
        100.0 * p.recent_success,
        p.recent_return
    ));
}
