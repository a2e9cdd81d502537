use clap::{Parser, Subcommand};
use common::cli::{ConfigArgs, LaunchArgs};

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
        #[command(flatten)]
        launch: LaunchArgs,
        /// Sleep this many microseconds per received slice (tests a slow consumer).
        #[arg(long, default_value_t = 0)]
        slow_us: u64,
        /// Start from the buffer of the run's latest checkpoint (a resumed run).
        #[arg(long)]
        resume: bool,
    },
    /// Transitions/s from 1 and 2 publisher processes into replay (no loss), and the
    /// latency of a 256-batch sample request.
    BenchIpc {
        #[command(flatten)]
        config: ConfigArgs,
        /// Transitions per publisher.
        #[arg(long, default_value_t = 1_000_000)]
        count: u64,
        /// Print one JSON object instead of text.
        #[arg(long)]
        json: bool,
    },
    /// A helper process of bench-ipc.
    #[command(hide = true)]
    BenchIpcPeer {
        #[command(flatten)]
        config: ConfigArgs,
        #[arg(long)]
        role: String,
        #[arg(long)]
        count: u64,
        #[arg(long)]
        index: u32,
    },
    /// Time in-process inserts and 256-batch samples of the FIFO buffer.
    BenchBuffer {
        #[arg(long, default_value_t = 1000)]
        capacity: usize,
        #[arg(long, default_value_t = 256)]
        batch: usize,
        /// Print one JSON object instead of text.
        #[arg(long)]
        json: bool,
    },
}

use std::io::Write;

fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Run {
            config,
            launch,
            slow_us,
            resume,
        } => {
            let cfg = config.load()?;
            let slow = std::time::Duration::from_micros(slow_us);
            let c = replay::service::run(&cfg, &launch.launch, slow, resume)?;
            let json = serde_json::to_string(&c)?;
            cfg.write_counters("replay", &json)?;
            tracing::info!(
                received = c.received,
                inserted = c.inserted,
                discarded = c.discarded,
                sampled = c.sampled,
                "replay done"
            );
            // Not println!: on a full disk it would panic.
            writeln!(std::io::stdout(), "{json}")?;
        }
        Command::BenchIpc {
            mut config,
            count,
            json,
        } => {
            config.set.push(format!(
                "runtime.run_id=\"bench-ipc-{}\"",
                std::process::id()
            ));
            let cfg = config.load()?;
            let mut args = Vec::new();
            if let Some(f) = &config.config {
                args.extend(["--config".to_string(), f.display().to_string()]);
            }
            for s in &config.set {
                args.extend(["--set".to_string(), s.clone()]);
            }
            let b = replay::bench_ipc::bench_ipc(&cfg, &args, count)?;
            if json {
                println!("{}", serde_json::to_string(&b)?);
            } else {
                println!(
                    "1 publisher: {:.2e} transitions/s ({} lost); 2 publishers: {:.2e}/s ({} lost); sample of 256: p50 {:.1} us, p99 {:.1} us",
                    b.one_publisher_per_s, b.one_publisher_lost, b.two_publishers_per_s, b.two_publishers_lost,
                    b.sample_p50_us, b.sample_p99_us
                );
            }
        }
        Command::BenchIpcPeer {
            config,
            role,
            count,
            index,
        } => {
            replay::bench_ipc::bench_peer(&config.load()?, &role, count, index)?;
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
            let b = replay::bench::bench_buffer(capacity, batch, 2_000_000, 20_000)?;
            if json {
                println!("{}", serde_json::to_string(&b)?);
            } else {
                println!(
                    "capacity {}: {:.2e} inserts/s, {:.0} batches of {} per s ({} B per transition); snapshot {:.1} MB: write {:.3} s, read {:.3} s",
                    b.capacity,
                    b.inserts_per_s,
                    b.batches_per_s,
                    b.batch,
                    b.transition_bytes,
                    b.snapshot_bytes as f64 / 1e6,
                    b.snapshot_write_s,
                    b.snapshot_read_s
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
