//! The `lab` command line: launching runs, sweeps, charts and the progress bar. Each
//! subcommand's flags lower into one struct of the module that does the work.

use clap::{Parser, Subcommand};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Debug, Parser)]
#[command(
    name = "lab",
    about = "Launch, supervise, sweep and plot runs of the EBE-AC system"
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// A distributed run on this host (what deploy/local.sh runs): replay, the learner
    /// and N actors (and a bridge across hosts), supervised to the run's end: a dead actor
    /// is restarted, a dead replay or learner stops the run, naming it; Ctrl-C saves it.
    /// Exit 0, 1 after a failure, 2 for bad input, 130 after a signal.
    Launch(crate::launch::LaunchArgs),
    /// Two hosts on one machine joined by bridges (what deploy/two-hosts.sh runs); then one
    /// JSON line with what crossed the bridge.
    TwoHosts(crate::two_hosts::TwoHostsArgs),
    /// Train configs x seeds as `train-local` jobs, up to --jobs at a time; skip finished
    /// runs, resume stopped ones; then evaluate each run on held-out episodes and write
    /// results.md, results.csv and the charts into --out. Running it again goes on.
    Sweep(crate::sweep::SweepArgs),
    /// Charts of runs (like the paper's Figures 2, 6, 7): evaluation and training success,
    /// return, episode length, reaching / grasping / moving rewards, closest approach;
    /// one curve per config (all but the seed), mean +- std over its runs.
    Plot {
        /// Run directories (runs/<run-id>).
        #[arg(required = true)]
        runs: Vec<PathBuf>,
        /// Where the PNGs go.
        #[arg(long, default_value = "plots")]
        out: PathBuf,
        /// Moving-average window, episodes.
        #[arg(long, default_value_t = 20)]
        window: usize,
        /// What the x-axis counts.
        #[arg(long, value_enum, default_value = "env-steps")]
        x: crate::plot::XAxis,
    },
    /// A live progress bar of a run (from its progress.json) until it ends.
    Progress {
        /// runs/<run-id>
        run_dir: PathBuf,
        /// Stop when this process (the learner) exits.
        #[arg(long)]
        pid: Option<u32>,
    },
    /// Plot the scaling study (docs/scaling.csv of deploy/scaling.sh) as a PNG.
    PlotScaling {
        #[arg(default_value = "docs/scaling.csv")]
        csv: PathBuf,
        #[arg(long, default_value = "docs/scaling.png")]
        out: PathBuf,
    },
}

/// Runs one parsed command line; its exit code.
pub fn run(cli: Cli) -> ExitCode {
    let mut code = 0;
    let result = (|| -> anyhow::Result<()> {
        match cli.command {
            Command::Launch(args) => code = crate::launch::launch(&args)?,
            Command::TwoHosts(args) => code = crate::two_hosts::run(&args)?,
            Command::Sweep(args) => {
                let table = crate::sweep::run(&args)?;
                print!("{}", std::fs::read_to_string(&table)?);
                eprintln!("[sweep] results in {}", table.display());
            }
            Command::Plot {
                runs,
                out,
                window,
                x,
            } => {
                let mut files = crate::plot::runs(&runs, &out, window.max(1), x)?;
                files.extend(crate::mechanism::chart_of(&runs, &out, window.max(1))?);
                for f in files {
                    println!("{}", f.display());
                }
            }
            Command::Progress { run_dir, pid } => crate::progress::watch(&run_dir, pid)?,
            Command::PlotScaling { csv, out } => {
                crate::plot::scaling(&csv, &out)?;
                println!("{}", out.display());
            }
        }
        Ok(())
    })();
    match result {
        Ok(()) => ExitCode::from(code),
        Err(e) => common::cli::exit_code(Err(e)),
    }
}
