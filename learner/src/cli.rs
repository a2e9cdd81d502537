//! The `learner` command line.

use clap::{Parser, Subcommand};

#[derive(Debug, Parser)]
#[command(name = "learner", about = "SAC / DIAYN / EBE-AC learner (tch)")]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Check the libtorch this binary runs on (links, loads, computes).
    Info {
        #[arg(long, default_value_t = 1)]
        threads: i32,
        #[arg(long)]
        json: bool,
    },
}

/// Runs one parsed command line.
pub fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Info { threads, json } => {
            let info = crate::torch_check::torch_info(threads);
            if json {
                println!("{}", serde_json::to_string(&info)?);
            } else {
                println!(
                    "libtorch at {}: {} thread(s), mkl {}, cuda {}, matmul error {:.2e}",
                    info.libtorch_lib, info.threads, info.has_mkl, info.cuda, info.matmul_error
                );
            }
            anyhow::ensure!(info.matmul_error < 1e-4, "libtorch computes wrong results");
        }
    }
    Ok(())
}
