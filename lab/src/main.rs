use clap::Parser;

fn main() -> std::process::ExitCode {
    common::telemetry::init();
    lab::cli::run(lab::cli::Cli::parse())
}
