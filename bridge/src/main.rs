use bridge::{Options, Side};
use clap::{Parser, Subcommand};
use common::cli::{BadInput, ConfigArgs, LaunchArgs};
use std::str::FromStr;

#[derive(Debug, Parser)]
#[command(
    name = "bridge",
    about = "Joins a run's iceoryx2 services on two hosts through Zenoh"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Run the bridge of one host of a distributed run (until the learner's shutdown).
    Run {
        #[command(flatten)]
        config: ConfigArgs,
        #[command(flatten)]
        launch: LaunchArgs,
        /// `actors`: this host runs actors only; `learner`: it runs replay and the learner.
        #[arg(long, value_enum)]
        side: Side,
        /// This host's name (messages, counters/bridge-<host>.json).
        #[arg(long)]
        host: String,
        /// Zenoh endpoint to listen on, e.g. tcp/0.0.0.0:7447 (repeatable).
        #[arg(long, value_name = "ENDPOINT")]
        listen: Vec<String>,
        /// Zenoh endpoint of the other host's bridge, e.g. tcp/10.0.0.1:7447 (repeatable).
        #[arg(long, value_name = "ENDPOINT")]
        connect: Vec<String>,
        /// Seconds without a heartbeat after which the other bridge counts as lost.
        #[arg(long, default_value_t = 3.0)]
        silence: f64,
    },
    /// Transitions/s across two bridges over loopback TCP, against the same publisher
    /// straight into one host's iceoryx2 service (the anchor).
    Bench {
        /// Transitions to send in each phase.
        #[arg(long, default_value_t = 500_000)]
        transitions: u64,
        /// Print one JSON object instead of text.
        #[arg(long)]
        json: bool,
    },
    /// The bench's receiving process: counts transitions from the run's service.
    #[command(hide = true)]
    BenchReceive {
        #[command(flatten)]
        config: ConfigArgs,
        #[arg(long)]
        count: u64,
    },
}

/// The flags of `bridge run` as [`Options`], checked.
fn options(
    side: Side,
    host: String,
    listen: Vec<String>,
    connect: Vec<String>,
    silence: f64,
    launch: String,
) -> anyhow::Result<Options> {
    if common::config::check_run_id(&host).is_err() {
        return Err(BadInput(format!(
            "--host {host:?}: expected letters, digits, '-', '_' or '.'"
        ))
        .into());
    }
    if listen.is_empty() && connect.is_empty() {
        return Err(BadInput("expected at least one --listen or --connect endpoint".into()).into());
    }
    for (flag, e) in listen
        .iter()
        .map(|e| ("--listen", e))
        .chain(connect.iter().map(|e| ("--connect", e)))
    {
        zenoh::config::EndPoint::from_str(e).map_err(|err| {
            BadInput(format!(
                "{flag} {e:?}: expected a Zenoh endpoint such as tcp/127.0.0.1:7447 ({err})"
            ))
        })?;
    }
    if !(silence.is_finite() && silence > 0.0) {
        return Err(BadInput(format!("--silence {silence}: expected seconds > 0")).into());
    }
    Ok(Options {
        side,
        host,
        listen,
        connect,
        silence,
        launch,
    })
}

fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Run {
            config,
            launch,
            side,
            host,
            listen,
            connect,
            silence,
        } => {
            let o = options(side, host, listen, connect, silence, launch.launch)?;
            let cfg = config.load()?;
            let counters = match side {
                Side::Actors => serde_json::to_string(&bridge::actors_side::run(&cfg, &o)?)?,
                Side::Learner => serde_json::to_string(&bridge::learner_side::run(&cfg, &o)?)?,
            };
            println!("{counters}");
        }
        Command::Bench { transitions, json } => {
            if transitions == 0 {
                return Err(BadInput("--transitions: expected an integer >= 1".into()).into());
            }
            let b = bridge::bench::run(transitions)?;
            if json {
                println!("{}", serde_json::to_string(&b)?);
            } else {
                println!("{b}");
            }
        }
        Command::BenchReceive { config, count } => {
            let r = bridge::bench::receive(
                &config.load()?,
                count,
                std::time::Duration::from_secs(120),
            )?;
            println!("{}", serde_json::to_string(&r)?);
        }
    }
    Ok(())
}

fn main() -> std::process::ExitCode {
    common::telemetry::init();
    common::cli::exit_code(run(Cli::parse()))
}
