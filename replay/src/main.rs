use clap::{Parser, Subcommand};
use common::cli::ConfigArgs;

#[derive(Debug, Parser)]
#[command(
    name = "replay",
    about = "The replay buffer and the replay service process"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Run the replay process of a distributed run (until the learner's shutdown).
    Run {
        #[command(flatten)]
        config: ConfigArgs,
        /// Sleep this many microseconds per received slice (tests a slow consumer).
        #[arg(long, default_value_t = 0)]
        slow_us: u64,
    },
    /// Time in-process inserts and 256-batch samples of the FIFO buffer.
    BenchBuffer {
        #[arg(long, default_value_t = 1000)]
        capacity: usize,
        #[arg(long, default_value_t = 256)]
        batch: usize,
        #[arg(long)]
        json: bool,
    },
}

fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Run { config, slow_us } => {
            let cfg = config.load()?;
            let c = replay::service::run(&cfg, std::time::Duration::from_micros(slow_us))?;
            let json = serde_json::to_string(&c)?;
            cfg.write_counters("replay", &json)?;
            tracing::info!(
                received = c.received,
                inserted = c.inserted,
                sampled = c.sampled,
                "replay done"
            );
            println!("{json}");
        }
        Command::BenchBuffer {
            capacity,
            batch,
            json,
        } => {
            if capacity == 0 || batch == 0 {
                return Err(
                    common::cli::BadInput("--capacity and --batch must be >= 1".into()).into(),
                );
            }
            let b = replay::bench::bench_buffer(capacity, batch, 2_000_000, 20_000);
            if json {
                println!("{}", serde_json::to_string(&b)?);
            } else {
                println!(
                    "capacity {}: {:.2e} inserts/s, {:.0} batches of {} per s ({} B per transition)",
                    b.capacity, b.inserts_per_s, b.batches_per_s, b.batch, b.transition_bytes
                );
            }
        }
    }
    Ok(())
}

fn main() -> std::process::ExitCode {
    common::telemetry::init();
    common::cli::exit_code(run(Cli::parse()))
}
