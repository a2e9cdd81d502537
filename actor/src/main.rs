use clap::Parser;

fn main() -> std::process::ExitCode {
    common::telemetry::init();
    common::cli::exit_code(actor::cli::run(actor::cli::Cli::parse()))
}
