//! Single-process training (`learner train-local`): env, replay and learner in one
//! process, no IPC, calling the same pieces the distributed runtime calls: the actor's
//! [`Agent`] acting through the pure-Rust policy on exported weights, the FIFO
//! [`ReplayBuffer`], and the method's [`Learner`] for the gradient steps after each
//! episode end. Runtime code only: no loss math here.

use crate::batch::{Batch, Dims};
use crate::checkpoint::{self, Counters};
use crate::methods::{self, ExportedPolicy, Learner};
use crate::metrics::{Csv, Means};
use actor::acting::{run_episode, Agent, EpisodeSummary, PolicyWeights};
use actor::env;
use anyhow::Context;
use common::{seeds, Config, Transition};
use replay::ReplayBuffer;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// How the deployed policy did over evaluation episodes.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct EvalReport {
    pub episodes: u32,
    pub success_rate: f64,
    pub mean_return: f64,
    pub mean_length: f64,
}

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
    pub learner_seconds: f64,
    /// Mean return and success rate of the last 20 training episodes.
    pub recent_return: f64,
    pub recent_success: f64,
    pub final_eval: EvalReport,
}

/// The sizes the learner needs for the env of `cfg`.
pub fn dims(cfg: &Config, spec: &env::EnvSpec) -> Dims {
    Dims {
        state: spec.state_dim,
        z: spec.z_dim,
        action: spec.action_dim,
        skill: if cfg.algo.method.uses_skills() {
            cfg.diayn.skill_dim
        } else {
            0
        },
    }
}

/// The learner's policies as the actors take them.
pub fn weights(policies: Vec<ExportedPolicy>) -> Vec<PolicyWeights> {
    policies
        .into_iter()
        .map(|p| PolicyWeights {
            layout: p.layout,
            weights: p.weights,
        })
        .collect()
}

/// Runs `episodes` deterministic episodes of the deployed policy (the same reset seeds at
/// every evaluation).
pub fn evaluate(
    cfg: &Config,
    policies: Vec<PolicyWeights>,
    episodes: u32,
) -> anyhow::Result<EvalReport> {
    let mut env = env::make(cfg.run.task, &cfg.env);
    let spec = env.spec().clone();
    let mut agent = Agent::new(cfg, &spec, seeds::actor_stream(cfg.run.seed, u32::MAX));
    agent.set_weights(0, policies)?;
    let mut r = EvalReport {
        episodes,
        ..Default::default()
    };
    for e in 0..episodes {
        let seed = seeds::eval_seed(cfg.run.seed, e as u64);
        let s = run_episode(
            env.as_mut(),
            &mut agent,
            seed,
            1.0,
            true,
            (u32::MAX, e),
            |_, _| {},
        );
        r.success_rate += s.success as u32 as f64;
        r.mean_return += s.reward;
        r.mean_length += s.length as f64;
    }
    let n = episodes.max(1) as f64;
    r.success_rate /= n;
    r.mean_return /= n;
    r.mean_length /= n;
    Ok(r)
}

/// A new run directory under `cfg.train.runs_dir`; refuses to reuse a non-empty one.
pub fn create_run_dir(cfg: &Config, run_id: Option<&str>) -> anyhow::Result<PathBuf> {
    let id = match run_id {
        Some(id) => id.to_string(),
        None => {
            let t = std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map(|d| d.as_secs())
                .unwrap_or(0);
            format!(
                "{}-{}-s{}-{t}",
                cfg.run.task.name(),
                cfg.algo.method.name(),
                cfg.run.seed
            )
        }
    };
    let dir = Path::new(&cfg.train.runs_dir).join(id);
    // A launcher may have made the directory for the processes' logs; a run is there once
    // it has a config.
    if dir.join("config.toml").exists() {
        return Err(common::cli::BadInput(format!(
            "run directory {} exists and is not empty: nothing is overwritten (choose another run id)",
            dir.display()
        ))
        .into());
    }
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    std::fs::write(dir.join("config.toml"), cfg.to_toml())?;
    Ok(dir)
}

fn fmt(x: f64) -> String {
    format!("{x:.6}")
}

/// The network a learner statistic belongs to (for error messages).
fn network_of(stat: &str) -> &'static str {
    let z = stat.ends_with("_z");
    match stat.trim_end_matches("_z") {
        "critic_loss" | "mean_q" => {
            if z {
                "the critic Q_z"
            } else {
                "the critic Q_s"
            }
        }
        "actor_loss" | "log_prob" | "mi" => {
            if z {
                "the policy pi_z"
            } else {
                "the policy pi_s"
            }
        }
        "temperature" => {
            if z {
                "the temperature w_z"
            } else {
                "the temperature w_s"
            }
        }
        "disc_loss" | "diayn_reward" => "the DIAYN discriminator",
        _ => "the learner",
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
    term_count: usize,
    counters: Counters,
    episodes_csv: Csv,
    updates_csv: Option<Csv>,
    eval_csv: Csv,
    means: Means,
    recent: std::collections::VecDeque<(f64, bool)>,
    batch: Vec<Transition>,
    start: Instant,
    learner_time: f64,
    last_progress: Instant,
}

/// What `progress.json` in a run directory says (rewritten about once a second), for
/// `learner progress` and anyone watching a run.
#[derive(Clone, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct Progress {
    pub env_steps: u64,
    pub total_env_steps: u64,
    pub episodes: u64,
    pub learner_steps: u64,
    pub weight_version: u64,
    /// Mean return and success rate of the last 20 episodes.
    pub recent_return: f64,
    pub recent_success: f64,
    pub elapsed_s: f64,
    pub done: bool,
}

impl Trainer {
    pub fn new(cfg: &Config, run_dir: &Path) -> anyhow::Result<Self> {
        tch::set_num_threads(cfg.train.threads as i32);
        let env = env::make(cfg.run.task, &cfg.env);
        let spec = env.spec().clone();
        let dims = dims(cfg, &spec);
        let learner = methods::build(cfg, dims, seeds::learner_seed(cfg.run.seed));
        let mut header = vec!["actor", "episode", "env_steps", "return"];
        header.extend(spec.term_names);
        header.extend([
            "success",
            "failure",
            "timeout",
            "length",
            "heuristic_steps",
            "epsilon",
            "weight_version",
            "learner_steps",
        ]);
        Ok(Self {
            episodes_csv: Csv::create(&run_dir.join("episodes.csv"), &header)?,
            eval_csv: Csv::create(
                &run_dir.join("eval.csv"),
                &[
                    "episode",
                    "env_steps",
                    "learner_steps",
                    "success_rate",
                    "mean_return",
                    "mean_length",
                ],
            )?,
            updates_csv: None,
            cfg: cfg.clone(),
            run_dir: run_dir.to_path_buf(),
            learner,
            dims,
            term_count: spec.term_names.len(),
            counters: Counters::default(),
            means: Means::default(),
            recent: Default::default(),
            batch: Vec::with_capacity(cfg.algo.batch_size),
            start: Instant::now(),
            learner_time: 0.0,
            last_progress: Instant::now(),
        })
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
        weights(self.learner.policies())
    }

    /// Accounts one finished episode of actor `actor`: if `train` and replay holds
    /// `replay_len` >= `min_replay` transitions, the gradient steps on batches that `sample`
    /// fills, then the new weights; then the metrics. Returns whether the weights changed.
    pub fn episode_end(
        &mut self,
        actor: u32,
        ep: &EpisodeSummary,
        replay_len: usize,
        train: bool,
        mut sample: impl FnMut(&mut Vec<Transition>) -> anyhow::Result<()>,
    ) -> anyhow::Result<bool> {
        let cfg = &self.cfg;
        let c = &mut self.counters;
        self.learner
            .set_progress(c.env_steps as f64 / cfg.train.total_env_steps as f64);
        c.env_steps += ep.length as u64;
        c.episodes += 1;
        let update = train && replay_len >= cfg.algo.min_replay && cfg.algo.gradient_steps > 0;
        if update {
            let t0 = Instant::now();
            for _ in 0..cfg.algo.gradient_steps {
                sample(&mut self.batch)?;
                let stats = self.learner.update(&Batch::new(&self.batch, &self.dims));
                if let Some((name, v)) = stats.iter().find(|(_, v)| !v.is_finite()) {
                    anyhow::bail!(
                        "non-finite {name} = {v} ({}) at learner step {}: stopping, nothing is broadcast",
                        network_of(name),
                        c.learner_steps
                    );
                }
                self.means.add(&stats);
                c.learner_steps += 1;
            }
            let policies = self.learner.policies();
            if let Some(i) = policies
                .iter()
                .position(|p| p.weights.iter().any(|w| !w.is_finite()))
            {
                let name = if policies.len() > 1 {
                    ["pi_s", "pi_z"][i.min(1)]
                } else {
                    "the policy"
                };
                anyhow::bail!(
                    "non-finite weights of {name} after learner step {}: stopping, nothing is broadcast",
                    c.learner_steps
                );
            }
            c.weight_version += 1;
            self.learner_time += t0.elapsed().as_secs_f64();
            if self.updates_csv.is_none() {
                let mut h = vec!["episode", "learner_steps", "weight_version"];
                h.extend(self.means.names());
                self.updates_csv = Some(Csv::create(&self.run_dir.join("updates.csv"), &h)?);
            }
            let mut row = vec![
                c.episodes.to_string(),
                c.learner_steps.to_string(),
                c.weight_version.to_string(),
            ];
            row.extend(self.means.take().into_iter().map(fmt));
            if let Some(u) = self.updates_csv.as_mut() {
                u.row(&row)?;
            }
        }

        let mut row = vec![
            actor.to_string(),
            c.episodes.to_string(),
            c.env_steps.to_string(),
            fmt(ep.reward),
        ];
        row.extend(ep.terms[..self.term_count].iter().map(|&t| fmt(t)));
        row.extend([
            (ep.success as u8).to_string(),
            (ep.failure as u8).to_string(),
            (ep.timeout as u8).to_string(),
            ep.length.to_string(),
            ep.heuristic_steps.to_string(),
            fmt(ep.epsilon),
            ep.weight_version.to_string(),
            c.learner_steps.to_string(),
        ]);
        self.episodes_csv.row(&row)?;
        self.recent.push_back((ep.reward, ep.success));
        if self.recent.len() > 20 {
            self.recent.pop_front();
        }
        if self.last_progress.elapsed() > Duration::from_secs(1) {
            self.write_progress(false)?;
        }
        let c = self.counters;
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
            tracing::info!(
                episode = c.episodes,
                env_steps = c.env_steps,
                learner_steps = c.learner_steps,
                recent_return = format!("{ret:.1}"),
                recent_success = format!("{success:.2}"),
                "training"
            );
        }
        Ok(update)
    }

    /// Rewrites `progress.json` (atomically: tmp file, then rename).
    fn write_progress(&mut self, done: bool) -> anyhow::Result<()> {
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
            done,
        };
        let tmp = self.run_dir.join("progress.json.tmp");
        std::fs::write(&tmp, serde_json::to_string(&p)?)?;
        std::fs::rename(&tmp, self.run_dir.join("progress.json"))?;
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
        let e = evaluate(&self.cfg, self.policies(), self.cfg.train.eval_episodes)?;
        let c = self.counters;
        self.eval_csv.row(&[
            c.episodes.to_string(),
            c.env_steps.to_string(),
            c.learner_steps.to_string(),
            fmt(e.success_rate),
            fmt(e.mean_return),
            fmt(e.mean_length),
        ])?;
        Ok(e)
    }

    /// The final evaluation, checkpoint and report.
    pub fn finish(mut self) -> anyhow::Result<TrainReport> {
        self.episodes_csv.flush()?;
        if let Some(u) = self.updates_csv.as_mut() {
            u.flush()?;
        }
        let final_eval = if self.cfg.train.eval_episodes > 0 {
            self.evaluate()?
        } else {
            EvalReport::default()
        };
        self.eval_csv.flush()?;
        let c = self.counters;
        self.write_progress(true)?;
        checkpoint::save(
            &self.run_dir.join("checkpoint.safetensors"),
            self.learner.as_ref(),
            c,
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
            learner_seconds: self.learner_time,
            recent_return,
            recent_success,
            final_eval,
        };
        std::fs::write(
            self.run_dir.join("report.json"),
            serde_json::to_string_pretty(&report)?,
        )?;
        Ok(report)
    }
}

/// Trains `cfg` in this process, writing metrics and the final checkpoint to `run_dir`.
pub fn train_local(cfg: &Config, run_dir: &Path) -> anyhow::Result<TrainReport> {
    let master = cfg.run.seed;
    let mut trainer = Trainer::new(cfg, run_dir)?;
    let mut env = env::make(cfg.run.task, &cfg.env);
    let spec = env.spec().clone();
    let mut agent = Agent::new(cfg, &spec, seeds::actor_stream(master, 0));
    agent.set_weights(0, trainer.policies())?;
    let mut replay = ReplayBuffer::<Transition>::new(cfg.replay.capacity);
    let mut replay_rng = seeds::replay_stream(master);
    while !trainer.done() {
        let episode = trainer.counters().episodes;
        let seed = seeds::episode_seed(master, 0, episode);
        let ep = run_episode(
            env.as_mut(),
            &mut agent,
            seed,
            trainer.fraction(),
            false,
            (0, episode as u32),
            |t, _| {
                replay.push(*t);
            },
        );
        let batch_size = cfg.algo.batch_size;
        let updated = trainer.episode_end(0, &ep, replay.len(), true, |batch| {
            replay.sample_into(&mut replay_rng, batch_size, batch);
            Ok(())
        })?;
        if updated {
            agent.set_weights(trainer.counters().weight_version, trainer.policies())?;
        }
    }
    trainer.finish()
}

/// Loads the run of `checkpoint` (its sibling config.toml) and evaluates its deployed
/// policy.
pub fn evaluate_checkpoint(checkpoint_path: &Path, episodes: u32) -> anyhow::Result<EvalReport> {
    let dir = checkpoint_path.parent().unwrap_or(Path::new("."));
    let config_path = dir.join("config.toml");
    let cfg = Config::load(Some(&config_path), &[])?;
    let (learner, _) =
        load_learner(&cfg, checkpoint_path).map_err(|e| common::cli::BadInput(format!("{e:#}")))?;
    evaluate(&cfg, weights(learner.policies()), episodes)
}

/// Reads the learner back from a run's checkpoint (for tests and resumption).
pub fn load_learner(
    cfg: &Config,
    checkpoint_path: &Path,
) -> anyhow::Result<(Box<dyn Learner>, Counters)> {
    let env = env::make(cfg.run.task, &cfg.env);
    let mut learner = methods::build(
        cfg,
        dims(cfg, env.spec()),
        seeds::learner_seed(cfg.run.seed),
    );
    let c = checkpoint::load(checkpoint_path, learner.as_mut())?;
    Ok((learner, c))
}
