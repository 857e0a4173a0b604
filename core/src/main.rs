//! `spirit`: the command-line front end of spirit-core.
//!
//! Every subcommand is a thin shell: it parses arguments, reads files, calls the library and
//! prints (human text, or one JSON object with `--json`). See `spirit --help`.

mod cli;

use clap::Parser;

fn main() -> std::process::ExitCode {
    let argv = match cli::settings::expand(std::env::args().collect()) {
        Ok(a) => a,
        Err(e) => {
            eprintln!("error: {e:#}");
            return std::process::ExitCode::FAILURE;
        }
    };
    let args = cli::Cli::parse_from(argv);
    tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("warn")),
        )
        .init();
    match cli::run(args) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
