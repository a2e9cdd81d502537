//! The `learner` command line: flags lower into one [`common::Config`].

use crate::{evaluation, run_dir, train_local};
use anyhow::Context;
use clap::{Parser, Subcommand};
use common::cli::{ConfigArgs, LaunchArgs};
use std::path::PathBuf;

#[derive(Debug, Parser)]
#[command(name = "learner", about = "SAC / DIAYN / EBE-AC learner (tch)")]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
    /// Use a checkpoint whose checksum list (SHA256SUMS, <checkpoint>.sha256) is missing,
    /// with a warning; without it such a checkpoint is refused.
    #[arg(long, global = true)]
    pub unverified: bool,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Train in one process (env + replay + learner, no IPC); writes runs/<run-id>/.
    TrainLocal {
        #[command(flatten)]
        config: ConfigArgs,
        /// Name of the run directory (default: <task>-<method>-s<seed>-<time>).
        #[arg(long)]
        run_id: Option<String>,
        /// Go on with the run in this directory from its latest checkpoint (its
        /// config.toml, plus any --set).
        #[arg(long, value_name = "RUN_DIR", conflicts_with_all = ["run_id", "config"])]
        resume: Option<PathBuf>,
        /// Print one JSON object instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Run the learner process of a distributed run (writes runs/<runtime.run_id>/).
    Run {
        #[command(flatten)]
        config: ConfigArgs,
        #[command(flatten)]
        launch: LaunchArgs,
        /// The run's lock (`<run dir>/.lock`), held by the launcher and inherited as this
        /// open descriptor: the learner owns the run together with its launcher.
        #[arg(long, value_name = "FD")]
        run_lock_fd: Option<i32>,
        /// Go on from the run's latest checkpoint.
        #[arg(long)]
        resume: bool,
        /// Print one JSON object instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Shrink a stopped train-local run to keep or move it: its latest checkpoint's replay
    /// becomes the episodes' actions (~19 bytes per env step instead of 704), from which
    /// `train-local --resume` plays them again, bit for bit; older checkpoints are deleted.
    Compact {
        /// runs/<run-id>
        run_dir: PathBuf,
        /// Print one JSON object instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Check that a run can be resumed (its config, latest checkpoint and CSVs) and print
    /// the process generation each actor goes on with, one per line; exit 2 if not.
    ResumeCheck {
        /// runs/<run-id>
        run_dir: PathBuf,
        /// Overrides for the resumed run, as a launcher passes them.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
    },
    /// Evaluate a checkpoint's deployed policy deterministically (mean action) on the
    /// task as specified (its own reset, time limit, success and failure rules; the
    /// return is the paper's reward), whatever the run's training config changed.
    Eval {
        /// runs/<run-id>/checkpoint.safetensors (its config.toml is read beside it).
        #[arg(long)]
        checkpoint: PathBuf,
        /// Number of evaluation episodes [default: the run's train.eval_episodes, as its
        /// training evaluated]
        #[arg(long, value_parser = clap::value_parser!(u32).range(1..))]
        episodes: Option<u32>,
        /// The episodes' resets derive from this seed (default: the run's run.seed, the
        /// episodes its training evaluated on).
        #[arg(long)]
        seed: Option<u64>,
        /// Print one JSON object instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// Write a checkpoint's acting policies as a safetensors file that PyTorch loads
    /// without this code (one tensor per layer, nn.Sequential names; see
    /// examples/load_policy.py).
    Export {
        /// runs/<run-id>/checkpoint.safetensors (its config.toml is read beside it).
        #[arg(long)]
        checkpoint: PathBuf,
        /// The file to write (replaced whole, or left as it was).
        #[arg(long)]
        out: PathBuf,
        /// Print one JSON object instead of a line.
        #[arg(long)]
        json: bool,
    },
    /// Time gradient steps at batch 256 on one thread (Pick-and-Lift shapes).
    BenchUpdate {
        #[command(flatten)]
        config: ConfigArgs,
        /// The method to time (default: the config's `algo.method`; SAC without a config).
        #[arg(long, value_enum)]
        method: Option<common::config::Method>,
        /// Timed gradient steps.
        #[arg(long, default_value_t = 1000)]
        steps: u32,
        /// Untimed gradient steps first.
        #[arg(long, default_value_t = 50)]
        warmup: u32,
        /// Print one JSON object instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Check a config (with its --set overrides) and print it resolved; exit 2 if bad.
    Check {
        #[command(flatten)]
        config: ConfigArgs,
    },
    /// Check the libtorch this binary runs on (links, loads, computes).
    Info {
        #[arg(long, default_value_t = 1)]
        threads: i32,
        /// Print one JSON object instead of text.
        #[arg(long)]
        json: bool,
    },
}

/// Prints a report on stdout; a stdout that cannot be written (a log on a full disk) is
/// an error naming it, not a panic.
fn print<T: serde::Serialize + std::fmt::Debug>(value: &T, json: bool) -> anyhow::Result<()> {
    use std::io::Write;
    let text = if json {
        serde_json::to_string(value)?
    } else {
        format!("{value:#?}")
    };
    writeln!(std::io::stdout(), "{text}").context("writing the report to stdout")?;
    Ok(())
}

/// Runs one parsed command line.
pub fn run(cli: Cli) -> anyhow::Result<()> {
    common::checkpoints::accept_unverified(cli.unverified);
    match cli.command {
        Command::TrainLocal {
            config,
            run_id,
            resume,
            json,
        } => {
            let resuming = resume.is_some();
            let (cfg, dir) = match resume {
                Some(dir) => (run_dir::resume_config(&dir, &config.set)?, dir),
                None => {
                    let cfg = config.load()?;
                    let dir = run_dir::create_run_dir(&cfg, run_id.as_deref())?;
                    (cfg, dir)
                }
            };
            tracing::info!(run_dir = %dir.display(), method = cfg.algo.method.name(), task = cfg.run.task.name(), "training");
            let report = train_local::train_local(&cfg, &dir, resuming)?;
            print(&report, json)?;
        }
        Command::Compact { run_dir, json } => {
            let r = crate::compact::compact(&run_dir)?;
            if json {
                println!("{}", serde_json::to_string(&r)?);
            } else {
                println!(
                    "{}: {} transitions, {} episodes kept as actions and {} as transitions; replay {:.1} MB -> {:.1} MB",
                    r.checkpoint.display(),
                    r.transitions,
                    r.replayed_episodes,
                    r.raw_episodes,
                    r.bytes_before as f64 / 1e6,
                    r.bytes_after as f64 / 1e6
                );
            }
        }
        Command::ResumeCheck { run_dir, set } => {
            let cfg = run_dir::resume_config(&run_dir, &set)?;
            // A live run is not resumable: its owner (or the launcher that handed this
            // process its lock) is the only one who may go on with it.
            common::run_lock::lock(&run_dir)?;
            let checkpoint = crate::runtime::read_checkpoint(&cfg, &run_dir)?;
            for a in 0..cfg.runtime.actors as usize {
                println!("{}", checkpoint.state.cut.generations[a]);
            }
        }
        Command::Run {
            config,
            launch,
            run_lock_fd,
            resume,
            json,
        } => {
            let cfg = config.load()?;
            if let Some(fd) = run_lock_fd {
                common::run_lock::inherit(fd);
            }
            // The runtime writes the learner's counters however the run ends.
            let (report, counters) = crate::runtime::run(&cfg, &launch.launch, resume)?;
            tracing::info!(
                episodes = counters.episodes,
                learner_steps = counters.learner_steps,
                steps_per_episode = counters.gradient_steps_per_episode,
                mean_policy_lag = counters.mean_policy_lag,
                "learner done"
            );
            print(&report, json)?;
        }
        Command::Export {
            checkpoint,
            out,
            json,
        } => {
            let r = actor::export::export(&checkpoint, &out)?;
            if json {
                println!("{}", serde_json::to_string(&r)?);
            } else {
                println!(
                    "{}: {} ({} tensors)",
                    r.out.display(),
                    r.policies.join(", "),
                    r.tensors
                );
            }
        }
        Command::Eval {
            checkpoint,
            episodes,
            seed,
            json,
        } => {
            let r = evaluation::evaluate_checkpoint(&checkpoint, episodes, seed)?;
            if json {
                println!("{}", serde_json::to_string(&r)?);
            } else {
                println!("{}", checkpoint.display());
                println!(
                    "  episodes      {:>8}  (resets from seed {})",
                    r.episodes, r.seed
                );
                println!("  success_rate  {:>8.3}", r.success_rate);
                println!("  failure_rate  {:>8.3}", r.failure_rate);
                println!(
                    "  mean_return   {:>8.2}  (the paper's reward)",
                    r.mean_return
                );
                println!("  mean_length   {:>8.1}", r.mean_length);
            }
        }
        Command::BenchUpdate {
            config,
            method,
            steps,
            warmup,
            json,
        } => {
            let mut cfg = config.load()?;
            if let Some(method) = method {
                cfg.algo.method = method;
            }
            let report = crate::bench::bench_update(&cfg, steps, warmup);
            print(&report, json)?;
        }
        Command::Check { config } => {
            let cfg = config.load()?;
            // What a distributed launch loads next: its iceoryx2 config, before any run
            // directory is written.
            common::ipc::setup(std::path::Path::new(&cfg.runtime.iceoryx2_config)).map_err(
                |e| {
                    common::cli::BadInput(format!(
                    "runtime.iceoryx2_config {:?} (the iceoryx2 config of distributed runs): {e}",
                    cfg.runtime.iceoryx2_config
                ))
                },
            )?;
            print!("{}", cfg.to_toml());
        }
        Command::Info { threads, json } => {
            let info = crate::torch_check::torch_info(threads);
            anyhow::ensure!(
                info.matmul_error < 1e-4,
                "libtorch computes wrong results: {info:?}"
            );
            if json {
                println!("{}", serde_json::to_string(&info)?);
            } else {
                println!(
                    "libtorch at {}: {} thread(s), mkl {}, cuda {}, matmul error {:.2e}\n{}",
                    info.libtorch_lib,
                    info.threads,
                    info.has_mkl,
                    info.cuda,
                    info.matmul_error,
                    info.kernels.summary()
                );
                if let Some(warning) = info.kernels.warning() {
                    eprintln!("warning: {warning}");
                }
            }
        }
    }
    Ok(())
}
