use clap::Parser;

fn main() -> std::process::ExitCode {
    common::telemetry::init();
    common::cli::exit_code(learner::cli::run(learner::cli::Cli::parse()))
}
