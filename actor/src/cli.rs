//! The `actor` command line: flags lower into one [`Config`] and call the library.

use crate::env::ur3::{Ur3Env, Ur3Task};
use crate::env::Env;
use crate::{bench, expert, render};
use anyhow::Context;
use clap::{Parser, Subcommand};
use common::cli::{BadInput, ConfigArgs, LaunchArgs};
use common::{Config, Task};
use std::io::Write;
use std::path::PathBuf;

#[derive(Debug, Parser)]
#[command(
    name = "actor",
    about = "UR3 environments, the scripted expert and the acting process"
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
    /// Use a checkpoint whose checksum list (SHA256SUMS, <checkpoint>.sha256) is missing,
    /// with a warning; without it such a checkpoint is refused.
    #[arg(long, global = true)]
    pub unverified: bool,
}

/// Flags every subcommand shares: the config plus shortcuts for its most used keys.
#[derive(Debug, clap::Args)]
pub struct Common {
    #[command(flatten)]
    pub config: ConfigArgs,
    /// Shortcut for --set run.task=TASK.
    #[arg(long, value_enum)]
    pub task: Option<Task>,
    /// Shortcut for --set run.seed=SEED.
    #[arg(long)]
    pub seed: Option<u64>,
}

impl Common {
    fn load(&self) -> anyhow::Result<Config> {
        let mut args = self.config.clone();
        if let Some(t) = self.task {
            args.set.push(format!("run.task=\"{}\"", t.name()));
        }
        if let Some(s) = self.seed {
            args.set.push(format!("run.seed={s}"));
        }
        Ok(args.load()?)
    }
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Run one actor process of a distributed run (until the learner's shutdown).
    Run {
        #[command(flatten)]
        config: ConfigArgs,
        #[command(flatten)]
        launch: LaunchArgs,
        /// This actor's index (0-based; its seeds derive from it).
        #[arg(long, default_value_t = 0)]
        actor: u32,
        /// How often this actor was restarted (the launcher counts; fresh seed streams).
        #[arg(long, default_value_t = 0)]
        generation: u8,
    },
    /// Run the scripted expert and report its success rate and returns.
    Expert {
        #[command(flatten)]
        common: Common,
        /// Number of episodes.
        #[arg(long, default_value_t = 50)]
        episodes: u32,
        /// Print one JSON object instead of a summary.
        #[arg(long)]
        json: bool,
    },
    /// Time env steps with random actions on one core.
    BenchEnv {
        #[command(flatten)]
        common: Common,
        /// Env steps to time.
        #[arg(long, default_value_t = 20_000)]
        steps: u64,
        /// Print one JSON object instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Draw an episode of the scripted expert, or with --checkpoint of a trained policy
    /// (deterministic, on the task's own rules): an animated GIF with the step number on
    /// each frame, a PNG strip of every K-th step (side and top views) and, for the
    /// expert, the reset state.
    Render {
        #[command(flatten)]
        common: Common,
        /// A learner checkpoint (runs/<id>/checkpoint.safetensors; its config.toml is read
        /// beside it): draw its deployed policy instead of the expert.
        #[arg(long)]
        checkpoint: Option<PathBuf>,
        /// Which evaluation episode (its reset derives from run.seed, or --seed).
        #[arg(long, default_value_t = 0)]
        episode: u64,
        /// Output directory (created if missing).
        #[arg(long, default_value = "renders")]
        out: PathBuf,
        /// Draw every K-th step of the episode in the strip.
        #[arg(long, default_value_t = 6)]
        every: u32,
    },
}

fn ur3_task(cfg: &Config) -> anyhow::Result<Ur3Task> {
    Ur3Task::of(cfg.run.task).ok_or_else(|| {
        BadInput(
            "run.task: the scripted expert and the renderer need pick-and-lift or pick-and-drag, got pendulum".into(),
        )
        .into()
    })
}

/// Draws one episode of the expert or of a checkpoint's policy into `out` (see
/// [`Command::Render`]); returns the files written.
fn render_episode(
    common: &Common,
    checkpoint: Option<&std::path::Path>,
    episode: u64,
    out: &std::path::Path,
    every: u32,
) -> anyhow::Result<Vec<PathBuf>> {
    let (cfg, mut policy) = match checkpoint {
        Some(c) => {
            let (mut cfg, agent) = crate::trained::load(c)?;
            if let Some(s) = common.seed {
                cfg.run.seed = s;
            }
            (cfg, Some(agent))
        }
        None => (common.load()?, None),
    };
    let task = ur3_task(&cfg)?;
    std::fs::create_dir_all(out)
        .map_err(|e| BadInput(format!("--out {}: cannot create it: {e}", out.display())))?;
    let mut env = Ur3Env::new(task, cfg.env.task_rules(task.task()));
    let seed = common::seeds::eval_seed(cfg.run.seed, episode);
    let mut obs = env.reset(seed);
    let mut files = Vec::new();
    let who = if policy.is_some() { "policy" } else { "expert" };
    if policy.is_none() {
        let state_png = out.join(format!("{}-state.png", task.task().name()));
        render::snapshot(env.scene()).save_png(&state_png)?;
        files.push(state_png);
    }
    if let Some(agent) = &mut policy {
        agent.begin_episode(1.0, seed);
    }
    let mut expert = expert::Expert::new(task, cfg.env.action_space);
    let labelled = |env: &Ur3Env, t: u32| {
        let mut frame = render::snapshot(env.scene());
        render::label(&mut frame, &format!("step {t}"), 8.0, 8.0, 3.0);
        frame
    };
    let mut strip = vec![(0.0, render::snapshot(env.scene()))];
    let mut animation = vec![labelled(&env, 0)];
    let max = cfg.env.task_rules(cfg.run.task).max_steps;
    let mut action = vec![0.0f32; env.spec().action_dim];
    for t in 1..=max {
        match &mut policy {
            Some(agent) => agent.act_deterministic(&obs, &mut action),
            None => {
                let n = action.len();
                action.copy_from_slice(&expert.act(&obs)[..n]);
            }
        }
        let step = env.step(&action);
        obs = step.obs;
        animation.push(labelled(&env, t));
        if t % every.max(1) == 0 || step.outcome.is_done() {
            strip.push((t as f32 / max as f32, render::snapshot(env.scene())));
        }
        if step.outcome.is_done() {
            eprintln!("{who} episode ended after {t} steps: {:?}", step.outcome);
            break;
        }
    }
    let name = match policy {
        Some(_) => format!("{}-policy", task.task().name()),
        None => format!("{}-episode", task.task().name()),
    };
    let strip_png = out.join(format!("{name}.png"));
    render::strip(&strip, 3)
        .context("no frames")?
        .save_png(&strip_png)?;
    let gif = out.join(format!("{name}.gif"));
    render::gif(&animation, 100, &gif)?;
    files.extend([strip_png, gif]);
    Ok(files)
}

/// Runs one parsed command line.
pub fn run(cli: Cli) -> anyhow::Result<()> {
    common::checkpoints::accept_unverified(cli.unverified);
    match cli.command {
        Command::Run {
            config,
            launch,
            actor,
            generation,
        } => {
            let cfg = config.load()?;
            if actor >= cfg.runtime.actors {
                return Err(BadInput(format!(
                    "--actor {actor}: expected an index below runtime.actors = {}",
                    cfg.runtime.actors
                ))
                .into());
            }
            let c = crate::process::run(&cfg, &launch.launch, actor, generation)?;
            let json = serde_json::to_string(&c)?;
            cfg.write_counters(&crate::process::counters_name(actor, generation), &json)?;
            tracing::info!(
                actor,
                episodes = c.episodes,
                published = c.published,
                "actor done"
            );
            // Not println!: on a full disk it would panic.
            writeln!(std::io::stdout(), "{json}")?;
        }
        Command::Expert {
            common,
            episodes,
            json,
        } => {
            let cfg = common.load()?;
            let task = ur3_task(&cfg)?;
            let mut env = Ur3Env::new(task, cfg.env.clone());
            let report = expert::evaluate(&mut env, cfg.env.action_space, cfg.run.seed, episodes);
            if json {
                println!("{}", serde_json::to_string(&report)?);
            } else {
                println!(
                    "{}: {} episodes, success {:.1} %, failure {:.1} %, time-out {:.1} %, mean return {:.2}, mean length {:.1}",
                    report.task,
                    report.episodes,
                    100.0 * report.success_rate,
                    100.0 * report.failure_rate,
                    100.0 * report.timeout_rate,
                    report.mean_return,
                    report.mean_length
                );
                for (name, v) in &report.mean_terms {
                    println!("  {name:>20}: {v:9.3}");
                }
            }
        }
        Command::BenchEnv {
            common,
            steps,
            json,
        } => {
            let cfg = common.load()?;
            let b = bench::bench_env(&cfg, steps);
            if json {
                println!("{}", serde_json::to_string(&b)?);
            } else {
                println!(
                    "{}: {:.0} env steps/s ({} substeps of {:.4} s, {} iterations; {:.0} physics steps/s; resets {:.1} % of the time)",
                    b.task, b.steps_per_s, b.substeps, b.physics_dt, b.solver_iterations,
                    b.physics_steps_per_s, 100.0 * b.reset_share
                );
            }
        }
        Command::Render {
            common,
            checkpoint,
            episode,
            out,
            every,
        } => {
            for f in render_episode(&common, checkpoint.as_deref(), episode, &out, every)? {
                println!("{}", f.display());
            }
        }
    }
    Ok(())
}
