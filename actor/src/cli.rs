//! The `actor` command line: flags lower into one [`Config`] and call the library.

use crate::env::{ur3::Ur3Env, Env};
use crate::{bench, expert, render};
use anyhow::Context;
use clap::{Parser, Subcommand};
use common::cli::{BadInput, ConfigArgs};
use common::{Config, Task};
use std::path::PathBuf;

#[derive(Debug, Parser)]
#[command(
    name = "actor",
    about = "UR3 environments, the scripted expert and the acting process"
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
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
        #[arg(long, default_value_t = 20_000)]
        steps: u64,
        #[arg(long)]
        json: bool,
    },
    /// Write PNGs of a reset state and of an expert episode (side and top views).
    Render {
        #[command(flatten)]
        common: Common,
        /// Output directory (created if missing).
        #[arg(long, default_value = "docs/render")]
        out: PathBuf,
        /// Draw every K-th step of the episode.
        #[arg(long, default_value_t = 6)]
        every: u32,
    },
}

fn ur3_task(cfg: &Config) -> anyhow::Result<Task> {
    match cfg.run.task {
        Task::Pendulum => Err(BadInput(
            "run.task: the scripted expert and the renderer need pick-and-lift or pick-and-drag, got pendulum".into(),
        )
        .into()),
        t => Ok(t),
    }
}

/// Runs one parsed command line.
pub fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Run {
            config,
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
            let c = crate::process::run(&cfg, actor, generation)?;
            let json = serde_json::to_string(&c)?;
            let name = match generation {
                0 => format!("actor-{actor}"),
                g => format!("actor-{actor}-g{g}"),
            };
            cfg.write_counters(&name, &json)?;
            tracing::info!(
                actor,
                episodes = c.episodes,
                published = c.published,
                "actor done"
            );
            println!("{json}");
        }
        Command::Expert {
            common,
            episodes,
            json,
        } => {
            let cfg = common.load()?;
            let task = ur3_task(&cfg)?;
            let mut env = Ur3Env::new(task, cfg.env.clone());
            let report = expert::evaluate(&mut env, cfg.run.seed, episodes);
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
        Command::Render { common, out, every } => {
            let cfg = common.load()?;
            let task = ur3_task(&cfg)?;
            std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
            let mut env = Ur3Env::new(task, cfg.env.clone());
            let mut obs = env.reset(common::seeds::episode_seed(cfg.run.seed, 0, 0));
            let state_png = out.join(format!("{}-state.png", task.name()));
            render::snapshot(env.scene()).save_png(&state_png)?;
            let mut agent = expert::Expert::new(task);
            let mut frames = vec![(0.0, render::snapshot(env.scene()))];
            let max = cfg.env.max_steps as f32;
            for t in 1..=cfg.env.max_steps {
                let step = env.step(&agent.act(&obs));
                obs = step.obs;
                if t % every.max(1) == 0 || step.outcome.is_done() {
                    frames.push((t as f32 / max, render::snapshot(env.scene())));
                }
                if step.outcome.is_done() {
                    eprintln!("expert episode ended after {t} steps: {:?}", step.outcome);
                    break;
                }
            }
            let strip_png = out.join(format!("{}-episode.png", task.name()));
            render::strip(&frames, 3)
                .context("no frames")?
                .save_png(&strip_png)?;
            println!("{}\n{}", state_png.display(), strip_png.display());
        }
    }
    Ok(())
}
