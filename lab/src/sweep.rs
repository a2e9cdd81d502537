//! `lab sweep`: configs x seeds as `learner train-local` jobs, up to `--jobs` at a time;
//! finished runs are skipped and stopped ones resumed from their checkpoints, so running
//! the same command again goes on where a sweep stopped. At the end every run is evaluated
//! on held-out episodes and the results table (Markdown and CSV) and the charts are
//! written beside the runs.

use crate::launch::process::{sibling, Process};
use crate::results::{self, mean_std, RunData};
use anyhow::Context;
use common::cli::{BadInput, Interrupted};
use common::Config;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

/// The evaluation episodes of the results table reset from `HELD_OUT + run.seed`: seeds
/// that training never evaluated on.
pub const HELD_OUT: u64 = 1000;

/// What `lab sweep` was asked (its flags).
#[derive(Debug, clap::Args)]
pub struct SweepArgs {
    /// A config file (repeat for several); each run is <out>/<dir>-<name>-s<seed>.
    #[arg(long = "config", value_name = "FILE", required = true)]
    pub configs: Vec<PathBuf>,
    /// Seeds, comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "1,2,3")]
    pub seeds: Vec<u64>,
    /// Runs at a time (default: the number of cores).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Where the runs, the results table and the charts go.
    #[arg(long, default_value = "runs/sweep")]
    pub out: PathBuf,
    /// Override one value in every config (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Held-out evaluation episodes per run for the results table.
    #[arg(long, default_value_t = 50)]
    pub eval_episodes: u32,
    /// Start no run: the results table and charts of the runs finished so far (the
    /// table names those still to run).
    #[arg(long)]
    pub report_only: bool,
}

impl SweepArgs {
    /// Runs at a time: --jobs, else the number of cores.
    fn jobs(&self) -> usize {
        self.jobs
            .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
    }
}

/// One run of the sweep.
struct Job {
    /// `<config's directory>-<config's name>`, e.g. `pick-and-lift-sac`.
    label: String,
    seed: u64,
    config: PathBuf,
    sets: Vec<String>,
    dir: PathBuf,
    resolved: Config,
    state: State,
}

impl Job {
    /// `<run dir>.log`, the job's output (appended to): the run directory's whole name
    /// and `.log`, whatever dots the name has (`cartesian-expert-0.05-...`).
    fn log(&self) -> PathBuf {
        let mut name = self.dir.clone().into_os_string();
        name.push(".log");
        PathBuf::from(name)
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum State {
    New,
    Resume,
    Done,
}

/// The label of a config file: its directory's name and its own, `pick-and-lift-sac`.
fn label(config: &Path) -> String {
    let stem = config.file_stem().map(|s| s.to_string_lossy().into_owned());
    let parent = config
        .parent()
        .and_then(Path::file_name)
        .map(|s| s.to_string_lossy().into_owned());
    match (parent, stem) {
        (Some(p), Some(s)) => format!("{p}-{s}"),
        (None, Some(s)) => s,
        _ => "config".into(),
    }
}

/// Every job, checked before any starts: configs that load, distinct labels, and run
/// directories that are either new or made from the same config.
fn plan(a: &SweepArgs) -> anyhow::Result<Vec<Job>> {
    if a.jobs() == 0 {
        return Err(BadInput("--jobs: expected an integer >= 1".into()).into());
    }
    if a.seeds.is_empty() || a.configs.is_empty() {
        return Err(BadInput("expected at least one --config and one seed".into()).into());
    }
    if let Some(seed) = a
        .seeds
        .iter()
        .enumerate()
        .find_map(|(i, s)| a.seeds[..i].contains(s).then_some(s))
    {
        return Err(BadInput(format!(
            "--seeds: seed {seed} is named twice (one run per seed)"
        ))
        .into());
    }
    if a.eval_episodes == 0 {
        return Err(BadInput("--eval-episodes: expected an integer >= 1".into()).into());
    }
    let out = a.out.display().to_string();
    let mut jobs: Vec<Job> = Vec::new();
    for config in &a.configs {
        let label = label(config);
        if let Some(other) = jobs
            .iter()
            .find(|j| j.label == label && j.config != *config)
        {
            return Err(BadInput(format!(
                "--config {} and {}: both are labelled `{label}` (directory and file name); rename one",
                other.config.display(),
                config.display()
            ))
            .into());
        }
        for &seed in &a.seeds {
            let mut sets = a.set.clone();
            sets.push(format!("run.seed={seed}"));
            sets.push(format!(
                "train.runs_dir={}",
                toml::Value::String(out.clone())
            ));
            let resolved = Config::load(Some(config), &sets)?;
            let name = format!("{label}-s{seed}");
            common::config::check_run_id(&name).map_err(|want| {
                BadInput(format!(
                    "--config {}: its run name {name:?} must be {want} (rename the file or its directory)",
                    config.display()
                ))
            })?;
            let dir = a.out.join(name);
            // The run's recorded config, read as any config (keys added since it was
            // written take their defaults), against this job's.
            let recorded = dir.join("config.toml");
            let state = match recorded
                .exists()
                .then(|| Config::load(Some(&recorded), &[]))
            {
                None => State::New,
                Some(Err(e)) => return Err(e.into()),
                Some(Ok(was)) if was != resolved => {
                    return Err(BadInput(format!(
                        "{}: this run was made from another config than {} with these --set values: remove it or choose another --out",
                        dir.display(),
                        config.display()
                    ))
                    .into())
                }
                // A stopped run writes its report too: finished means all its env steps.
                Some(Ok(_)) if env_steps_done(&dir) >= resolved.train.total_env_steps => State::Done,
                Some(Ok(_)) if dir.join("checkpoints").join("latest").exists() => State::Resume,
                // Stopped before its first checkpoint: nothing to go on from.
                Some(Ok(_)) => State::New,
            };
            jobs.push(Job {
                label: label.clone(),
                seed,
                config: config.clone(),
                sets,
                dir,
                resolved,
                state,
            });
        }
    }
    Ok(jobs)
}

/// Starts `job` as a child `learner train-local` (a new run or `--resume`), its output
/// appended to `<run dir>.log`.
fn start(job: &Job) -> anyhow::Result<Process> {
    let mut cmd = Command::new(sibling("learner")?);
    cmd.arg("train-local");
    match job.state {
        State::Resume => {
            cmd.arg("--resume").arg(&job.dir);
        }
        _ => {
            if job.dir.exists() {
                std::fs::remove_dir_all(&job.dir)
                    .with_context(|| format!("removing {}", job.dir.display()))?;
            }
            cmd.arg("--config").arg(&job.config);
            for s in &job.sets {
                cmd.arg("--set").arg(s);
            }
            cmd.arg("--run-id")
                .arg(job.dir.file_name().expect("a run directory name"));
        }
    }
    cmd.env("NO_COLOR", "1");
    let log = job.log();
    Process::start(cmd, &log, &log)
}

/// A run's `report.json` (`None` without a readable one).
fn report_json(dir: &Path) -> Option<serde_json::Value> {
    let text = std::fs::read_to_string(dir.join("report.json")).ok()?;
    serde_json::from_str(&text).ok()
}

/// The env steps a run's report says it has (0 without a report).
fn env_steps_done(dir: &Path) -> u64 {
    report_json(dir)
        .and_then(|v| v["env_steps"].as_u64())
        .unwrap_or(0)
}

/// The progress of a running job, from its progress.json.
fn fraction_done(dir: &Path) -> f64 {
    std::fs::read_to_string(dir.join("progress.json"))
        .ok()
        .and_then(|t| serde_json::from_str::<learner::trainer::Progress>(&t).ok())
        .map_or(0.0, |p| {
            p.env_steps as f64 / p.total_env_steps.max(1) as f64
        })
}

/// Runs the sweep; returns the results table's path.
pub fn run(a: &SweepArgs) -> anyhow::Result<PathBuf> {
    let mut jobs = plan(a)?;
    if a.report_only {
        let unfinished: Vec<String> = jobs
            .iter()
            .filter(|j| j.state != State::Done)
            .map(|j| format!("{}-s{}", j.label, j.seed))
            .collect();
        jobs.retain(|j| j.state == State::Done);
        if jobs.is_empty() {
            return Err(BadInput(format!(
                "--report-only: no run in {} has finished yet",
                a.out.display()
            ))
            .into());
        }
        return report(&jobs, &a.out, a.eval_episodes, &unfinished);
    }
    std::fs::create_dir_all(&a.out)
        .map_err(|e| BadInput(format!("--out {}: cannot create it: {e}", a.out.display())))?;
    let stop = common::signals::termination_flag()?;
    let at_a_time = a.jobs();
    let total = jobs.len();
    let done_before = jobs.iter().filter(|j| j.state == State::Done).count();
    eprintln!(
        "[sweep] {total} runs in {}: {done_before} finished, {} to resume, {} to start; {} at a time",
        a.out.display(),
        jobs.iter().filter(|j| j.state == State::Resume).count(),
        jobs.iter().filter(|j| j.state == State::New).count(),
        at_a_time
    );
    let mut queue: std::collections::VecDeque<usize> = (0..total)
        .filter(|&i| jobs[i].state != State::Done)
        .collect();
    let mut running: Vec<(usize, Process)> = Vec::new();
    let mut failed = Vec::new();
    let mut last_status = Instant::now();
    let mut forwarded = false;
    while !(queue.is_empty() && running.is_empty()) {
        while running.len() < at_a_time && !stop.load(Ordering::Relaxed) {
            let Some(i) = queue.pop_front() else { break };
            let child = match start(&jobs[i]) {
                Ok(child) => child,
                Err(e) => {
                    // Stop the running jobs the way a signal would (they save), then fail.
                    for (_, job) in &mut running {
                        job.ask_to_stop();
                        let _ = job.wait();
                    }
                    return Err(e.context(format!("starting {}", jobs[i].dir.display())));
                }
            };
            eprintln!(
                "[sweep] start {} ({})",
                jobs[i].dir.display(),
                if jobs[i].state == State::Resume {
                    "resume"
                } else {
                    "new"
                }
            );
            running.push((i, child));
        }
        if stop.load(Ordering::Relaxed) && !forwarded {
            forwarded = true;
            queue.clear();
            // A signal to the sweep alone (not its process group) reaches the jobs too:
            // each saves its checkpoint and exits.
            for (_, job) in &running {
                job.ask_to_stop();
            }
        }
        std::thread::sleep(Duration::from_millis(500));
        let mut k = 0;
        while k < running.len() {
            if let Some(status) = running[k].1.try_wait()? {
                let (i, job) = running.swap_remove(k);
                let minutes = job.started.elapsed().as_secs_f64() / 60.0;
                if status.success() {
                    jobs[i].state = State::Done;
                    eprintln!("[sweep] done {} ({minutes:.1} min)", jobs[i].dir.display());
                } else if !stop.load(Ordering::Relaxed) {
                    eprintln!(
                        "[sweep] FAILED {} ({status}); see {}",
                        jobs[i].dir.display(),
                        jobs[i].log().display()
                    );
                    failed.push(i);
                }
            } else {
                k += 1;
            }
        }
        if last_status.elapsed() > Duration::from_secs(30) && !running.is_empty() {
            last_status = Instant::now();
            let finished = jobs.iter().filter(|j| j.state == State::Done).count();
            let now: Vec<String> = running
                .iter()
                .map(|(i, _)| {
                    let j = &jobs[*i];
                    format!(
                        "{}-s{} {:.0} %",
                        j.label,
                        j.seed,
                        100.0 * fraction_done(&j.dir)
                    )
                })
                .collect();
            eprintln!(
                "[sweep] {finished}/{total} done; running: {}",
                now.join(", ")
            );
        }
    }
    if stop.load(Ordering::Relaxed) {
        return Err(Interrupted(
            "sweep interrupted: the running jobs saved their checkpoints; run the same command again to go on".into(),
        )
        .into());
    }
    anyhow::ensure!(
        failed.is_empty(),
        "{} of {total} runs failed: {}",
        failed.len(),
        failed
            .iter()
            .map(|&i| jobs[i].dir.display().to_string())
            .collect::<Vec<_>>()
            .join(", ")
    );
    report(&jobs, &a.out, a.eval_episodes, &[])
}

/// The held-out evaluation of a finished run (cached in `final_eval.json`).
fn held_out_eval(job: &Job, episodes: u32) -> anyhow::Result<learner::evaluation::EvalReport> {
    let cache = job.dir.join("final_eval.json");
    if let Some(r) = std::fs::read_to_string(&cache)
        .ok()
        .and_then(|t| serde_json::from_str::<learner::evaluation::EvalReport>(&t).ok())
        .filter(|r| r.episodes == episodes && r.seed == HELD_OUT + job.seed)
    {
        return Ok(r);
    }
    let r = learner::evaluation::evaluate_checkpoint(
        &job.dir.join("checkpoint.safetensors"),
        Some(episodes),
        Some(HELD_OUT + job.seed),
    )?;
    std::fs::write(&cache, serde_json::to_string_pretty(&r)?)?;
    Ok(r)
}

/// The run's whole wall time (across resumes) from its report.
fn wall_seconds(dir: &Path) -> f64 {
    report_json(dir)
        .and_then(|v| {
            v["run_wall_seconds"]
                .as_f64()
                .or(v["wall_seconds"].as_f64())
        })
        .unwrap_or(f64::NAN)
}

/// The CPUs a run ran on, from its report's segments ("" for a report from before they
/// were recorded), e.g. "AMD EPYC 9R45" or "AMD EPYC 9R14 + Intel Xeon 8488C".
fn cpus(dir: &Path) -> String {
    let mut models: Vec<String> = Vec::new();
    for segment in report_json(dir)
        .iter()
        .flat_map(|r| r["segments"].as_array().into_iter().flatten())
    {
        if let Some(model) = segment["kernels"]["cpu_model"].as_str() {
            let model = model.replace(',', " ");
            if !models.contains(&model) {
                models.push(model);
            }
        }
    }
    models.join(" + ")
}

/// One run's figures in the results table.
struct RunRow {
    seed: u64,
    summary: results::Summary,
    eval: learner::evaluation::EvalReport,
    wall: f64,
}

/// Writes `results.csv` (a row per run), `results.md` (a row per config: mean +- std over
/// seeds, then the reward terms) and the charts of each task; returns the Markdown's path.
/// `unfinished` names the sweep's runs left out (not finished yet).
fn report(
    jobs: &[Job],
    out: &Path,
    episodes: u32,
    unfinished: &[String],
) -> anyhow::Result<PathBuf> {
    let mut csv = String::from(
        "config,method,task,seed,env_steps,wall_s,heldout_success,heldout_return,final_eval_success,steps_to_half_success,success_auc,paper_return_last10,reaching_per_step_last10,grasping_per_step_last10,moving_per_step_last10,closest_distance_last10,steps_to_range2,steps_to_range3,expert_start_share_last10,expert_start_success_last10,cpu\n",
    );
    let mut terms = String::from(
        "| config | method | paper return, last 10 % | reaching / step | grasping / step | moving / step | closest approach, m | env steps to range 2 | env steps to range 3 |\n|---|---|---|---|---|---|---|---|---|\n",
    );
    let mut md = format!(
        "| config | method | runs | held-out success ({episodes} episodes) | per seed | env steps to eval success >= 0.5 | success AUC | held-out return | wall min per run |\n|---|---|---|---|---|---|---|---|---|\n"
    );
    let mut labels: Vec<&str> = jobs.iter().map(|j| j.label.as_str()).collect();
    labels.dedup();
    for label in labels {
        let mut rows = Vec::new();
        for j in jobs.iter().filter(|j| j.label == label) {
            let run = RunData::load(&j.dir)?;
            let s = results::summarize(&run);
            let e = held_out_eval(j, episodes)?;
            let wall = wall_seconds(&j.dir);
            let steps_or_never = |v: Option<f64>| v.map_or(String::new(), |v| format!("{v}"));
            csv.push_str(&format!(
                "{label},{},{},{},{},{wall:.0},{:.4},{:.3},{:.4},{},{:.4},{:.3},{:.5},{:.5},{:.5},{:.4},{},{},{:.4},{:.4},{}\n",
                results::method_label(&j.resolved),
                j.resolved.run.task.name(),
                j.seed,
                s.env_steps,
                e.success_rate,
                e.mean_return,
                s.final_eval_success,
                steps_or_never(s.steps_to_half_success),
                s.success_auc,
                s.last_paper_return,
                s.last_reaching_per_step,
                s.last_grasping_per_step,
                s.last_moving_per_step,
                s.last_closest_distance,
                steps_or_never(s.steps_to_range2),
                steps_or_never(s.steps_to_range3),
                s.last_expert_start_share,
                s.last_expert_start_success,
                cpus(&j.dir)
            ));
            rows.push(RunRow {
                seed: j.seed,
                summary: s,
                eval: e,
                wall,
            });
        }
        let col = |f: &dyn Fn(&RunRow) -> f64| mean_std(&rows.iter().map(f).collect::<Vec<_>>());
        let (succ, succ_sd) = col(&|r| r.eval.success_rate);
        let (auc, auc_sd) = col(&|r| r.summary.success_auc);
        let (ret, ret_sd) = col(&|r| r.eval.mean_return);
        let (wall, _) = col(&|r| r.wall / 60.0);
        let steps = steps_to(&rows, &|r| r.summary.steps_to_half_success);
        let per_seed: Vec<String> = rows
            .iter()
            .map(|r| format!("s{}: {:.2}", r.seed, r.eval.success_rate))
            .collect();
        let config = &jobs
            .iter()
            .find(|j| j.label == label)
            .expect("a job")
            .resolved;
        let method = results::method_label(config);
        md.push_str(&format!(
            "| {label} | {method} | {} | {succ:.2} +- {succ_sd:.2} | {} | {steps} | {auc:.2} +- {auc_sd:.2} | {ret:.1} +- {ret_sd:.1} | {wall:.1} |\n",
            rows.len(),
            per_seed.join(", ")
        ));
        let ranges = if config.run.task == common::Task::PickAndDrag {
            [
                steps_to(&rows, &|r| r.summary.steps_to_range2),
                steps_to(&rows, &|r| r.summary.steps_to_range3),
            ]
        } else {
            ["-".to_string(), "-".to_string()]
        };
        terms.push_str(&format!(
            "| {label} | {method} | {} | {} | {} | {} | {} | {} | {} |\n",
            per_seed_figure(&rows, 1, &|r| r.summary.last_paper_return),
            per_seed_figure(&rows, 3, &|r| r.summary.last_reaching_per_step),
            per_seed_figure(&rows, 3, &|r| r.summary.last_grasping_per_step),
            per_seed_figure(&rows, 3, &|r| r.summary.last_moving_per_step),
            per_seed_figure(&rows, 3, &|r| r.summary.last_closest_distance),
            ranges[0],
            ranges[1]
        ));
    }
    md.push_str(&format!(
        "\nHeld-out success: deterministic episodes of the final policy reset from seeds {HELD_OUT} + run seed (never evaluated during training), on the task's own rules; return in the paper's reward. Env steps to eval success >= 0.5 and the AUC come from the periodic evaluations during training. +- is the standard deviation over seeds (population: divided by the number of seeds).\n"
    ));
    md.push_str(&format!(
        "\nReward terms over the policy's own training episodes (those the curriculum's expert did not start; results.csv has the share it started and their success) that end in the last 10 % of each run's env steps (mean +- std over seeds, then per seed; the closest approach is the gripper's to the object it reaches for (the cube; on Pick-and-Drag the stick), the least in each episode, averaged); a reward range (Pick-and-Drag, in the paper's units) is reached at the first episode end where the mean paper return over the policy's last {} own episodes is in it.\n\n{terms}",
        results::RANGE_WINDOW
    ));
    if !unfinished.is_empty() {
        md.push_str(&format!(
            "\nNot finished yet, so not in these tables: {}.\n",
            unfinished.join(", ")
        ));
    }
    std::fs::write(out.join("results.csv"), csv)?;
    let md_path = out.join("results.md");
    std::fs::write(&md_path, md)?;
    let mut tasks: Vec<common::Task> = jobs.iter().map(|j| j.resolved.run.task).collect();
    tasks.sort_by_key(|t| t.name());
    tasks.dedup();
    for task in tasks {
        let dirs: Vec<PathBuf> = jobs
            .iter()
            .filter(|j| j.resolved.run.task == task)
            .map(|j| j.dir.clone())
            .collect();
        let charts = if tasks_len(jobs) > 1 {
            out.join(task.name())
        } else {
            out.to_path_buf()
        };
        crate::plot::runs(&dirs, &charts, 20, crate::plot::XAxis::EnvSteps)?;
        crate::mechanism::chart_of(&dirs, &charts, 20)?;
    }
    Ok(md_path)
}

/// Mean +- std of env steps to a mark over the runs that reach it, and how many never do.
fn steps_to(rows: &[RunRow], steps: &dyn Fn(&RunRow) -> Option<f64>) -> String {
    let reached: Vec<f64> = rows.iter().filter_map(steps).collect();
    if reached.is_empty() {
        return format!("never ({} runs)", rows.len());
    }
    let (m, sd) = mean_std(&reached);
    let never = rows.len() - reached.len();
    let tail = if never > 0 {
        format!("; {never} never")
    } else {
        String::new()
    };
    format!("{m:.0} +- {sd:.0} ({} runs{tail})", reached.len())
}

/// Mean +- std over the runs of a figure, then its value per seed.
fn per_seed_figure(rows: &[RunRow], decimals: usize, figure: &dyn Fn(&RunRow) -> f64) -> String {
    let values: Vec<f64> = rows.iter().map(figure).collect();
    let (m, sd) = mean_std(&values);
    let each: Vec<String> = values.iter().map(|v| format!("{v:.decimals$}")).collect();
    format!("{m:.decimals$} +- {sd:.decimals$} ({})", each.join(", "))
}

fn tasks_len(jobs: &[Job]) -> usize {
    let mut t: Vec<&str> = jobs.iter().map(|j| j.resolved.run.task.name()).collect();
    t.sort();
    t.dedup();
    t.len()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_job_log_keeps_the_dots_of_its_run_name() {
        // Issue: `with_extension` cut `cartesian-expert-0.05-...-s4` at its dot, and every
        // job of that regime appended to one `cartesian-expert-0.log`.
        let job = |name: &str| Job {
            label: name.into(),
            seed: 4,
            config: PathBuf::from("c.toml"),
            sets: Vec::new(),
            dir: PathBuf::from("runs/x").join(name),
            resolved: Config::default(),
            state: State::New,
        };
        let a = job("cartesian-expert-0.05-pick-and-lift-sac-s4").log();
        let b = job("cartesian-expert-0.05-pick-and-lift-sac_z-s4").log();
        assert_eq!(
            a,
            PathBuf::from("runs/x/cartesian-expert-0.05-pick-and-lift-sac-s4.log")
        );
        assert_ne!(a, b);
    }
}
