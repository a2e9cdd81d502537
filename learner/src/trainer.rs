//! The learner side of a run, whatever feeds it ([`Trainer`]): the gradient steps of each
//! episode end, the metrics (episodes.csv, updates.csv, eval.csv, progress.json), the
//! periodic evaluations and the full and final checkpoints. `train_local` feeds it from an
//! in-process env and replay buffer, the distributed learner (`runtime`) from the IPC
//! services. Runtime code only: no loss math here.

use crate::checkpoint::{self, Counters};
use crate::demos::Demos;
use crate::dims::dims;
use crate::evaluation::{evaluate, evaluate_policy, load_learner, non_finite_policy, EvalReport};
use crate::metrics::{Csv, CsvPrefix, Means};
use crate::run_dir::record_config;
use crate::tensorboard::EventWriter;
use actor::acting::EpisodeSummary;
use actor::env;
use anyhow::Context;
use common::cli::BadInput;
use common::config::{Method, NonFinite};
use common::cut::Cut;
use common::policy::PolicyWeights;
use common::{checkpoints, seeds, Config, Transition};
use learning::batch::{Batch, Dims};
use learning::kernels::KernelPath;
use learning::methods::{self, Learner};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// The outcome of a training run, as `train-local --json` prints it.
#[derive(Clone, Debug, serde::Serialize)]
pub struct TrainReport {
    pub run_dir: PathBuf,
    pub method: &'static str,
    pub task: &'static str,
    pub episodes: u64,
    pub env_steps: u64,
    pub learner_steps: u64,
    pub wall_seconds: f64,
    /// The whole run's wall time: this process's, plus what its checkpoint had taken to
    /// reach (a resumed run counts as if it had never stopped).
    pub run_wall_seconds: f64,
    pub learner_seconds: f64,
    /// Mean return and success rate of the policy's last 20 training episodes (expert-start
    /// episodes left out).
    pub recent_return: f64,
    pub recent_success: f64,
    /// Update blocks dropped for a non-finite value (`train.on_non_finite = "skip"`).
    pub skipped_blocks: u64,
    pub final_eval: EvalReport,
    /// Where each stretch of the run ran (one per process; a resumed run has several), so
    /// that its wall time can be set beside another's.
    pub segments: Vec<Segment>,
}

/// One stretch of a run in one process: the env steps it went from and to, its wall time
/// and the CPU and kernels it ran on.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct Segment {
    pub from_env_steps: u64,
    pub to_env_steps: u64,
    pub wall_s: f64,
    pub kernels: KernelPath,
}
fn fmt(x: f64) -> String {
    format!("{x:.6}")
}
/// The network a learner statistic of `method` belongs to (for error messages): EBE-AC
/// names its two agents (`_s`, `_z`), the other methods have one.
fn network_of(stat: &str, method: Method) -> String {
    let (q, pi, w) = if !method.spec().has_heuristic() {
        ("", "", "")
    } else if stat.ends_with("_z") {
        (" Q_z", " pi_z", " w_z")
    } else {
        (" Q_s", " pi_s", " w_s")
    };
    match stat.trim_end_matches("_z") {
        "critic_loss" | "mean_q" => format!("the critic{q}"),
        "actor_loss" | "log_prob" | "mi" => format!("the policy{pi}"),
        "temperature" => format!("the temperature{w}"),
        "disc_loss" | "diayn_reward" => "the DIAYN discriminator".into(),
        _ => "the learner".into(),
    }
}
/// The learner side of a run, whatever feeds it: the gradient steps after each episode
/// end, the metrics, the evaluations and the final checkpoint. `train_local` feeds it from
/// an in-process env and replay buffer, the distributed learner from the IPC services.
pub struct Trainer {
    cfg: Config,
    run_dir: PathBuf,
    learner: Box<dyn Learner>,
    dims: Dims,
    term_names: &'static [&'static str],
    /// episodes.csv has the UR3 diagnostics columns.
    diagnostics: bool,
    counters: Counters,
    episodes_csv: Csv,
    updates_csv: Option<Csv>,
    eval_csv: Csv,
    means: Means,
    recent: std::collections::VecDeque<(f64, bool)>,
    batch: Vec<Transition>,
    start: Instant,
    /// Wall time of the run before this process (a resumed run: up to its checkpoint).
    wall_before: f64,
    learner_time: f64,
    last_progress: Instant,
    /// Where this process started (a resumed run: the checkpoint's counters).
    started: Counters,
    /// Episodes at the last full checkpoint.
    last_checkpoint: u64,
    /// Update blocks dropped for a non-finite value (`train.on_non_finite = "skip"`), in
    /// all and in a row.
    skipped_blocks: u64,
    skips_in_a_row: u32,
    /// Expert demonstrations that a share of every batch comes from.
    demos: Option<Demos>,
    /// TensorBoard scalars (`train.tensorboard`).
    tb: Option<EventWriter>,
    /// Where this process runs, and the run's earlier segments (a resumed run).
    kernels: KernelPath,
    segments_before: Vec<Segment>,
}

/// A run's latest full checkpoint, read and checked ([`Trainer::read_checkpoint`]).
pub struct LatestCheckpoint {
    pub dir: PathBuf,
    pub state: ResumeState,
    spec: env::EnvSpec,
    learner: Box<dyn Learner>,
    counters: Counters,
    csvs: (CsvPrefix, Option<CsvPrefix>, CsvPrefix),
}

/// What a full checkpoint holds beyond the learner's tensors (`resume.json`).
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct ResumeState {
    /// The episodes trained on: the checkpoint's replay buffer holds exactly their
    /// transitions, and each actor goes on after them.
    pub cut: Cut,
    /// Data rows of episodes.csv, updates.csv and eval.csv at the checkpoint.
    pub rows: [u64; 3],
    /// (return, success) of the last episodes, for the progress figures.
    pub recent: Vec<(f64, bool)>,
    pub skipped_blocks: u64,
    /// The runtime's own counters (the distributed learner's lag and restart figures).
    pub runtime: serde_json::Value,
    /// The demonstrations' sampling stream, if the run has demonstrations.
    #[serde(default)]
    pub demo_rng: Option<[u64; 6]>,
    /// Wall time of the run up to the checkpoint, s.
    #[serde(default)]
    pub wall_s: f64,
    /// Where the run ran up to the checkpoint.
    #[serde(default)]
    pub segments: Vec<Segment>,
}

/// What `progress.json` in a run directory says (rewritten about once a second), for
/// `lab progress` and anyone watching a run.
#[derive(Clone, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct Progress {
    pub env_steps: u64,
    pub total_env_steps: u64,
    pub episodes: u64,
    pub learner_steps: u64,
    pub weight_version: u64,
    /// Mean return and success rate of the policy's last 20 episodes (expert-start ones
    /// left out).
    pub recent_return: f64,
    pub recent_success: f64,
    pub elapsed_s: f64,
    /// The run has reached its end (all its env steps).
    pub done: bool,
    /// The learner has left the run: at its end, or stopped (Ctrl-C) before it.
    #[serde(default)]
    pub ended: bool,
    /// Episodes and learner steps when this process started (a resumed run), for the rates.
    #[serde(default)]
    pub started_episodes: u64,
    #[serde(default)]
    pub started_learner_steps: u64,
}

/// Whether episodes of `spec`'s task have the UR3 diagnostics (closest approach, best
/// r_fingers).
fn has_diagnostics(spec: &env::EnvSpec) -> bool {
    spec.task != common::Task::Pendulum
}

/// The columns of episodes.csv for an env of `spec`: `return` is what the learner was
/// paid (with any offset or penalty), `paper_return` the sum of the paper's terms.
fn episode_columns(spec: &env::EnvSpec) -> Vec<&'static str> {
    let mut header = vec!["actor", "episode", "env_steps", "return", "paper_return"];
    header.extend(spec.term_names);
    header.extend([
        "success",
        "failure",
        "timeout",
        "length",
        "heuristic_steps",
        "expert_steps",
        "epsilon",
        "weight_version",
        "learner_steps",
    ]);
    if has_diagnostics(spec) {
        header.extend(["closest_distance", "best_fingers"]);
    }
    header
}

/// The columns of eval.csv: pi_s's evaluation and, for EBE-AC, pi_z's on the same
/// episodes.
fn eval_columns(method: Method) -> Vec<&'static str> {
    let mut header = vec![
        "episode",
        "env_steps",
        "learner_steps",
        "success_rate",
        "mean_return",
        "mean_length",
    ];
    if method.spec().has_heuristic() {
        header.extend(["success_rate_z", "mean_return_z", "mean_length_z"]);
    }
    header
}

impl Trainer {
    /// A trainer for a new run in `run_dir`.
    pub fn new(cfg: &Config, run_dir: &Path) -> anyhow::Result<Self> {
        tch::set_num_threads(cfg.train.threads as i32);
        let spec = env::spec(cfg.run.task, &cfg.env);
        let episodes_csv = Csv::create(&run_dir.join("episodes.csv"), &episode_columns(&spec))?;
        let eval_csv = Csv::create(&run_dir.join("eval.csv"), &eval_columns(cfg.algo.method))?;
        let learner = methods::build(cfg, dims(cfg, &spec), seeds::learner_seed(cfg.run.seed));
        Self::with_files(cfg, run_dir, &spec, learner, (episodes_csv, None, eval_csv))
    }

    /// Reads and checks the latest full checkpoint of the run in `run_dir` (nothing is
    /// written): a missing checkpoint, one of another method or layout, or CSVs shorter
    /// than it are bad input.
    pub fn read_checkpoint(cfg: &Config, run_dir: &Path) -> anyhow::Result<LatestCheckpoint> {
        let bad = |e: anyhow::Error| BadInput(format!("{e:#}"));
        let dir = checkpoints::latest(run_dir)?;
        checkpoints::require_sums(&dir.join(checkpoints::SUMS))?;
        let state_path = dir.join("resume.json");
        let text = std::fs::read_to_string(&state_path)
            .map_err(|e| BadInput(format!("{}: {e}", state_path.display())))?;
        let state: ResumeState = serde_json::from_str(&text)
            .map_err(|e| BadInput(format!("{}: {e}", state_path.display())))?;
        let (learner, counters) =
            load_learner(cfg, &dir.join("learner.safetensors")).map_err(bad)?;
        if !dir.join("replay.bin").exists() && dir.join(checkpoints::COMPACTED_REPLAY).exists() {
            return Err(BadInput(format!(
                "{}: compacted by `learner compact`: `learner train-local --resume {}` rebuilds its replay and goes on",
                dir.display(),
                run_dir.display()
            ))
            .into());
        }
        replay::snapshot::check(&dir.join("replay.bin")).map_err(bad)?;
        let spec = env::spec(cfg.run.task, &cfg.env);
        let prefix = |name: &str, header: Option<&[&str]>, rows: u64| {
            Csv::read_prefix(&run_dir.join(name), header, rows).map_err(bad)
        };
        let [episode_rows, update_rows, eval_rows] = state.rows;
        if episode_rows != counters.episodes {
            return Err(BadInput(format!(
                "{}: {episode_rows} episode rows for {} episodes in learner.safetensors: not one checkpoint",
                state_path.display(),
                counters.episodes
            ))
            .into());
        }
        let csvs = (
            prefix("episodes.csv", Some(&episode_columns(&spec)), episode_rows)?,
            match update_rows {
                0 => None,
                n => Some(prefix("updates.csv", None, n)?),
            },
            prefix("eval.csv", Some(&eval_columns(cfg.algo.method)), eval_rows)?,
        );
        Ok(LatestCheckpoint {
            dir,
            state,
            spec,
            learner,
            counters,
            csvs,
        })
    }

    /// The trainer of the run in `run_dir` as `checkpoint` left it: its learner and
    /// counters, the CSVs cut back to its rows, and `config.toml` the config resumed with
    /// (the earlier one kept as `config.<n>.toml` when `--set` changed it).
    pub fn resume(
        cfg: &Config,
        run_dir: &Path,
        checkpoint: LatestCheckpoint,
    ) -> anyhow::Result<Self> {
        // Nothing of a run another process still writes is touched.
        common::run_lock::lock(run_dir)?;
        tch::set_num_threads(cfg.train.threads as i32);
        let (episodes, updates, eval) = checkpoint.csvs;
        let csvs = (
            episodes.reopen()?,
            updates.map(CsvPrefix::reopen).transpose()?,
            eval.reopen()?,
        );
        let mut t = Self::with_files(cfg, run_dir, &checkpoint.spec, checkpoint.learner, csvs)?;
        if let (Some(d), Some(rng)) = (&mut t.demos, checkpoint.state.demo_rng) {
            d.set_rng(common::Rng::from_state(rng));
        }
        t.counters = checkpoint.counters;
        t.started = checkpoint.counters;
        if let Some(tb) = t.tb.as_mut() {
            // What the stopped process logged after the checkpoint's last env step is
            // logged again from here on: TensorBoard is told to drop the first copy.
            tb.restart(t.counters.env_steps + 1)?;
        }
        t.recent = checkpoint.state.recent.iter().copied().collect();
        t.skipped_blocks = checkpoint.state.skipped_blocks;
        t.wall_before = checkpoint.state.wall_s;
        t.segments_before = checkpoint.state.segments;
        t.last_checkpoint = t.counters.episodes;
        record_config(cfg, run_dir)?;
        Ok(t)
    }

    /// The run's segments: the earlier ones and this process's so far.
    fn segments(&self) -> Vec<Segment> {
        let mut all = self.segments_before.clone();
        all.push(Segment {
            from_env_steps: self.started.env_steps,
            to_env_steps: self.counters.env_steps,
            wall_s: self.start.elapsed().as_secs_f64(),
            kernels: self.kernels.clone(),
        });
        all
    }

    /// The trainer with `learner` and the CSVs (episodes, updates once known, eval).
    fn with_files(
        cfg: &Config,
        run_dir: &Path,
        spec: &env::EnvSpec,
        learner: Box<dyn Learner>,
        (episodes_csv, updates_csv, eval_csv): (Csv, Option<Csv>, Csv),
    ) -> anyhow::Result<Self> {
        let kernels = KernelPath::detect();
        tracing::info!("learner on {}", kernels.summary());
        if let Some(warning) = kernels.warning() {
            tracing::warn!("{warning}");
        }
        Ok(Self {
            kernels,
            segments_before: Vec::new(),
            episodes_csv,
            eval_csv,
            updates_csv,
            cfg: cfg.clone(),
            run_dir: run_dir.to_path_buf(),
            learner,
            dims: dims(cfg, spec),
            term_names: spec.term_names,
            diagnostics: has_diagnostics(spec),
            counters: Counters::default(),
            means: Means::default(),
            recent: Default::default(),
            batch: Vec::with_capacity(cfg.algo.batch_size),
            start: Instant::now(),
            wall_before: 0.0,
            learner_time: 0.0,
            last_progress: Instant::now(),
            started: Counters::default(),
            last_checkpoint: 0,
            skipped_blocks: 0,
            skips_in_a_row: 0,
            demos: Demos::new(cfg)?,
            tb: cfg
                .train
                .tensorboard
                .then(|| EventWriter::create(&run_dir.join("tb")))
                .transpose()
                .with_context(|| format!("{}: TensorBoard events", run_dir.join("tb").display()))?,
        })
    }

    /// Transitions to ask replay for per batch: the batch less its demonstrations.
    pub fn replay_batch_size(&self) -> usize {
        self.cfg.algo.batch_size - self.demos.as_ref().map_or(0, Demos::take)
    }

    /// Whether a periodic full checkpoint is due (`train.checkpoint_every`).
    pub fn checkpoint_due(&self) -> bool {
        let every = self.cfg.train.checkpoint_every as u64;
        every > 0 && self.counters.episodes >= self.last_checkpoint + every
    }

    /// Whether episodes were accounted since the last full checkpoint.
    pub fn checkpoint_pending(&self) -> bool {
        self.counters.episodes > self.last_checkpoint
    }

    /// Removes the checkpoint of now if writing it failed before it became `latest`
    /// ([`checkpoints::discard_unfinished`]).
    pub fn discard_unfinished_checkpoint(&self) {
        checkpoints::discard_unfinished(&self.run_dir, self.counters.episodes);
    }

    /// The directory of a full checkpoint taken now; replay's `replay.bin` goes there
    /// before [`Self::save_checkpoint`].
    pub fn checkpoint_dir(&self) -> PathBuf {
        checkpoints::dir(&self.run_dir, self.counters.episodes)
    }

    /// Completes the full checkpoint in [`Self::checkpoint_dir`] (whose `replay.bin`
    /// holds the transitions of `cut`): the learner's state and `resume.json`, then makes it
    /// the latest.
    pub fn save_checkpoint(
        &mut self,
        cut: &Cut,
        runtime: serde_json::Value,
    ) -> anyhow::Result<PathBuf> {
        let dir = self.checkpoint_dir();
        anyhow::ensure!(
            dir.join("replay.bin").exists(),
            "checkpoint {}: replay.bin is missing",
            dir.display()
        );
        self.episodes_csv.flush()?;
        self.eval_csv.flush()?;
        if let Some(u) = self.updates_csv.as_mut() {
            u.flush()?;
        }
        if let Some(tb) = self.tb.as_mut() {
            tb.flush()?;
        }
        checkpoint::save(
            &dir.join("learner.safetensors"),
            self.learner.as_ref(),
            self.counters,
        )?;
        let state = ResumeState {
            cut: *cut,
            rows: [
                self.episodes_csv.rows(),
                self.updates_csv.as_ref().map_or(0, Csv::rows),
                self.eval_csv.rows(),
            ],
            recent: self.recent.iter().copied().collect(),
            skipped_blocks: self.skipped_blocks,
            runtime,
            demo_rng: self.demos.as_ref().map(|d| d.rng().state()),
            wall_s: self.wall_before + self.start.elapsed().as_secs_f64(),
            segments: self.segments(),
        };
        common::files::write_whole(
            &dir.join("resume.json"),
            serde_json::to_string_pretty(&state)?.as_bytes(),
        )?;
        checkpoints::write_sums(
            &dir.join(checkpoints::SUMS),
            &["learner.safetensors", "replay.bin", "resume.json"],
        )?;
        checkpoints::commit(
            &self.run_dir,
            self.counters.episodes,
            self.cfg.train.keep_checkpoints as usize,
        )
        .with_context(|| format!("committing checkpoint {}", dir.display()))?;
        self.last_checkpoint = self.counters.episodes;
        tracing::info!(episodes = self.counters.episodes, dir = %dir.display(), "checkpoint");
        Ok(dir)
    }

    /// A runtime's own scalar (e.g. the distributed learner's policy lag) in TensorBoard,
    /// at the current env step.
    pub fn scalar(&mut self, tag: &str, value: f64) -> anyhow::Result<()> {
        if let Some(tb) = self.tb.as_mut() {
            tb.scalar(tag, self.counters.env_steps, value)?;
        }
        Ok(())
    }

    pub fn counters(&self) -> Counters {
        self.counters
    }

    /// Training progress (env steps so far over the total), for the schedules.
    pub fn fraction(&self) -> f64 {
        self.counters.env_steps as f64 / self.cfg.train.total_env_steps as f64
    }

    /// Whether the run has its env steps.
    pub fn done(&self) -> bool {
        self.counters.env_steps >= self.cfg.train.total_env_steps
    }

    /// The current acting policies (weight version `counters().weight_version`).
    pub fn policies(&self) -> Vec<PolicyWeights> {
        self.learner.policies()
    }

    /// Accounts one finished episode of actor `actor`: its update block
    /// ([`Self::train_block`]), then its rows ([`Self::record_episode`]). Returns whether
    /// the weights changed.
    pub fn episode_end(
        &mut self,
        actor: u32,
        ep: &EpisodeSummary,
        replay_len: usize,
        gradient_steps: u32,
        sample: impl FnMut(&mut Vec<Transition>) -> anyhow::Result<()>,
    ) -> anyhow::Result<bool> {
        let c = &mut self.counters;
        self.learner
            .set_progress(c.env_steps as f64 / self.cfg.train.total_env_steps as f64);
        c.env_steps += ep.length as u64;
        c.episodes += 1;
        let updated = self.train_block(replay_len, gradient_steps, sample)?;
        self.record_episode(actor, ep)?;
        Ok(updated)
    }

    /// One update block: if replay holds `replay_len` >= `min_replay` transitions,
    /// `gradient_steps` steps on batches that `sample` fills, checked finite (a block with
    /// a non-finite value stops the run or, with `train.on_non_finite = "skip"`, is undone),
    /// then a new weight version and its updates.csv row. Returns whether the weights
    /// changed.
    fn train_block(
        &mut self,
        replay_len: usize,
        gradient_steps: u32,
        mut sample: impl FnMut(&mut Vec<Transition>) -> anyhow::Result<()>,
    ) -> anyhow::Result<bool> {
        let cfg = &self.cfg;
        let c = &mut self.counters;
        let update = gradient_steps > 0 && replay_len >= cfg.algo.min_replay;
        let mut updated = false;
        if update {
            let t0 = Instant::now();
            let before_steps = c.learner_steps;
            let skip = cfg.train.on_non_finite == NonFinite::Skip;
            let good = skip.then(|| self.learner.state());
            let mut fault: Option<String> = None;
            for _ in 0..gradient_steps {
                sample(&mut self.batch)?;
                if let Some(d) = &mut self.demos {
                    d.sample_into(&mut self.batch);
                }
                if fault.is_some() {
                    // The rest of a skipped block is drawn (replay's stream goes on as
                    // always) but not trained on.
                    continue;
                }
                let stats =
                    self.learner
                        .update(&Batch::new(&self.batch, &self.dims, cfg.algo.gamma));
                if let Some((name, v)) = stats.iter().find(|(_, v)| !v.is_finite()) {
                    fault = Some(format!(
                        "non-finite {name} = {v} ({}) at learner step {}",
                        network_of(name, cfg.algo.method),
                        c.learner_steps
                    ));
                    continue;
                }
                self.means.add(&stats);
                c.learner_steps += 1;
            }
            if fault.is_none() {
                fault = non_finite_policy(&self.learner.policies(), c.learner_steps);
            }
            self.learner_time += t0.elapsed().as_secs_f64();
            match (fault, good) {
                (None, _) => {
                    updated = true;
                    self.skips_in_a_row = 0;
                    c.weight_version += 1;
                    if self.updates_csv.is_none() {
                        let mut h = vec!["episode", "learner_steps", "weight_version"];
                        h.extend(self.means.names());
                        self.updates_csv =
                            Some(Csv::create(&self.run_dir.join("updates.csv"), &h)?);
                    }
                    let mut row = vec![
                        c.episodes.to_string(),
                        c.learner_steps.to_string(),
                        c.weight_version.to_string(),
                    ];
                    let means = self.means.take();
                    row.extend(means.iter().map(|&v| fmt(v)));
                    if let Some(tb) = self.tb.as_mut() {
                        for (name, &v) in self.means.names().iter().zip(&means) {
                            tb.scalar(&format!("train/{name}"), c.env_steps, v)?;
                        }
                    }
                    if let Some(u) = self.updates_csv.as_mut() {
                        u.row(&row)?;
                    }
                }
                (Some(fault), None) => {
                    anyhow::bail!("{fault}: stopping, nothing is broadcast")
                }
                (Some(fault), Some(good)) => {
                    self.learner.load(&good.into_iter().collect())?;
                    self.means.take();
                    c.learner_steps = before_steps;
                    self.skipped_blocks += 1;
                    self.skips_in_a_row += 1;
                    let max = cfg.train.max_skipped_blocks;
                    anyhow::ensure!(
                        self.skips_in_a_row <= max,
                        "{fault}: more than {max} update blocks in a row skipped (train.max_skipped_blocks): stopping, nothing is broadcast"
                    );
                    tracing::warn!(
                        "{fault}: update block skipped, the learner is back to its state before it ({} in a row)",
                        self.skips_in_a_row
                    );
                }
            }
        }
        Ok(updated)
    }

    /// The episode's row in episodes.csv, the recent means, progress.json, and the
    /// periodic evaluation and log line.
    fn record_episode(&mut self, actor: u32, ep: &EpisodeSummary) -> anyhow::Result<()> {
        let c = self.counters;
        let terms = &ep.terms[..self.term_names.len()];
        let mut row = vec![
            actor.to_string(),
            c.episodes.to_string(),
            c.env_steps.to_string(),
            fmt(ep.reward),
            fmt(terms.iter().sum()),
        ];
        row.extend(terms.iter().map(|&t| fmt(t)));
        row.extend([
            (ep.success as u8).to_string(),
            (ep.failure as u8).to_string(),
            (ep.timeout as u8).to_string(),
            ep.length.to_string(),
            ep.heuristic_steps.to_string(),
            ep.expert_steps.to_string(),
            fmt(ep.epsilon),
            ep.weight_version.to_string(),
            c.learner_steps.to_string(),
        ]);
        if self.diagnostics {
            row.extend([fmt(ep.closest), fmt(ep.best_fingers)]);
        }
        self.episodes_csv.row(&row)?;
        // The policy's own episodes under `episode/`, the curriculum's expert-start ones
        // apart under `expert_start/`: the expert's steps are not the policy's success.
        let expert_start = ep.expert_steps > 0;
        if let Some(tb) = self.tb.as_mut() {
            let step = c.env_steps;
            let group = if expert_start {
                "expert_start"
            } else {
                "episode"
            };
            tb.scalar(&format!("{group}/return"), step, ep.reward)?;
            tb.scalar(&format!("{group}/paper_return"), step, terms.iter().sum())?;
            for (name, &t) in self.term_names.iter().zip(terms) {
                tb.scalar(&format!("{group}/{name}"), step, t)?;
            }
            tb.scalar(&format!("{group}/success"), step, ep.success as u8 as f64)?;
            tb.scalar(&format!("{group}/failure"), step, ep.failure as u8 as f64)?;
            tb.scalar(&format!("{group}/length"), step, ep.length as f64)?;
            if self.diagnostics {
                tb.scalar(&format!("{group}/closest_distance"), step, ep.closest)?;
            }
        }
        if !expert_start {
            self.recent.push_back((ep.reward, ep.success));
            if self.recent.len() > 20 {
                self.recent.pop_front();
            }
        }
        if self.last_progress.elapsed() > Duration::from_secs(1) {
            self.write_progress(false)?;
        }
        if self.cfg.train.eval_every > 0
            && c.episodes.is_multiple_of(self.cfg.train.eval_every as u64)
        {
            let e = self.evaluate()?;
            tracing::info!(
                episode = c.episodes,
                env_steps = c.env_steps,
                eval_return = format!("{:.1}", e.mean_return),
                eval_success = format!("{:.2}", e.success_rate),
                "evaluation"
            );
        }
        if c.episodes.is_multiple_of(50) {
            self.episodes_csv.flush()?;
            let (ret, success) = self.recent_means();
            if let Some(tb) = self.tb.as_mut() {
                let s = self.start.elapsed().as_secs_f64().max(1e-9);
                let done = |now: u64, then: u64| (now - then) as f64 / s;
                let speed = [
                    (
                        "speed/env_steps_per_s",
                        done(c.env_steps, self.started.env_steps),
                    ),
                    (
                        "speed/learner_steps_per_s",
                        done(c.learner_steps, self.started.learner_steps),
                    ),
                ];
                for (tag, v) in speed {
                    tb.scalar(tag, c.env_steps, v)?;
                }
                tb.flush()?;
            }
            tracing::info!(
                episode = c.episodes,
                env_steps = c.env_steps,
                learner_steps = c.learner_steps,
                recent_return = format!("{ret:.1}"),
                recent_success = format!("{success:.2}"),
                "training"
            );
        }
        Ok(())
    }

    /// Rewrites `progress.json` (atomically: tmp file, then rename).
    fn write_progress(&mut self, ended: bool) -> anyhow::Result<()> {
        let c = self.counters;
        let (recent_return, recent_success) = self.recent_means();
        let p = Progress {
            env_steps: c.env_steps,
            total_env_steps: self.cfg.train.total_env_steps,
            episodes: c.episodes,
            learner_steps: c.learner_steps,
            weight_version: c.weight_version,
            recent_return,
            recent_success,
            elapsed_s: self.start.elapsed().as_secs_f64(),
            done: self.done(),
            ended,
            started_episodes: self.started.episodes,
            started_learner_steps: self.started.learner_steps,
        };
        let path = self.run_dir.join("progress.json");
        common::files::write_whole(&path, serde_json::to_string(&p)?.as_bytes())
            .with_context(|| format!("{}: writing the progress", path.display()))?;
        self.last_progress = Instant::now();
        Ok(())
    }

    fn recent_means(&self) -> (f64, f64) {
        let n = self.recent.len().max(1) as f64;
        (
            self.recent.iter().map(|r| r.0).sum::<f64>() / n,
            self.recent.iter().filter(|r| r.1).count() as f64 / n,
        )
    }

    /// Evaluates the deployed policy and logs it to eval.csv.
    fn evaluate(&mut self) -> anyhow::Result<EvalReport> {
        let cfg = &self.cfg;
        let e = evaluate(cfg, self.policies(), cfg.train.eval_episodes, cfg.run.seed)?;
        let c = self.counters;
        if let Some(tb) = self.tb.as_mut() {
            tb.scalar("eval/success_rate", c.env_steps, e.success_rate)?;
            tb.scalar("eval/mean_return", c.env_steps, e.mean_return)?;
            tb.scalar("eval/mean_length", c.env_steps, e.mean_length)?;
        }
        let mut row = vec![
            c.episodes.to_string(),
            c.env_steps.to_string(),
            c.learner_steps.to_string(),
            fmt(e.success_rate),
            fmt(e.mean_return),
            fmt(e.mean_length),
        ];
        if cfg.algo.method.spec().has_heuristic() {
            let z = evaluate_policy(
                cfg,
                self.policies(),
                cfg.train.eval_episodes,
                cfg.run.seed,
                true,
            )?;
            if let Some(tb) = self.tb.as_mut() {
                tb.scalar("eval/success_rate_z", c.env_steps, z.success_rate)?;
                tb.scalar("eval/mean_return_z", c.env_steps, z.mean_return)?;
            }
            row.extend([fmt(z.success_rate), fmt(z.mean_return), fmt(z.mean_length)]);
        }
        self.eval_csv.row(&row)?;
        Ok(e)
    }

    /// The final evaluation, checkpoint and report.
    pub fn finish(mut self) -> anyhow::Result<TrainReport> {
        self.episodes_csv.flush()?;
        if let Some(u) = self.updates_csv.as_mut() {
            u.flush()?;
        }
        let (every, c) = (self.cfg.train.eval_every as u64, self.counters);
        let final_eval = if self.cfg.train.eval_episodes == 0 {
            EvalReport::default()
        } else if every > 0 && c.episodes > 0 && c.episodes.is_multiple_of(every) {
            // The periodic evaluation of this episode is in eval.csv already: the same
            // deterministic episodes again, for the report, without a second row.
            let cfg = &self.cfg;
            evaluate(cfg, self.policies(), cfg.train.eval_episodes, cfg.run.seed)?
        } else {
            self.evaluate()?
        };
        self.eval_csv.flush()?;
        if let Some(tb) = self.tb.as_mut() {
            tb.flush()?;
        }
        self.write_progress(true)?;
        checkpoint::save(
            &self.run_dir.join("checkpoint.safetensors"),
            self.learner.as_ref(),
            c,
        )?;
        checkpoints::write_sums(
            &self.run_dir.join("checkpoint.safetensors.sha256"),
            &["checkpoint.safetensors"],
        )?;
        let (recent_return, recent_success) = self.recent_means();
        let report = TrainReport {
            run_dir: self.run_dir.clone(),
            method: self.cfg.algo.method.name(),
            task: self.cfg.run.task.name(),
            episodes: c.episodes,
            env_steps: c.env_steps,
            learner_steps: c.learner_steps,
            wall_seconds: self.start.elapsed().as_secs_f64(),
            run_wall_seconds: self.wall_before + self.start.elapsed().as_secs_f64(),
            learner_seconds: self.learner_time,
            recent_return,
            recent_success,
            skipped_blocks: self.skipped_blocks,
            final_eval,
            segments: self.segments(),
        };
        std::fs::write(
            self.run_dir.join("report.json"),
            serde_json::to_string_pretty(&report)?,
        )?;
        Ok(report)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use common::Task;

    #[test]
    fn episode_columns_are_unique_for_every_task() {
        for task in [Task::PickAndLift, Task::PickAndDrag, Task::Pendulum] {
            let columns = episode_columns(&env::spec(task, &Default::default()));
            let unique: std::collections::BTreeSet<_> = columns.iter().collect();
            assert_eq!(unique.len(), columns.len(), "{task:?}: {columns:?}");
        }
    }
}
