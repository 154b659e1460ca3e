//! The `pitlane` command line: parses the arguments and runs the command (`cli`).

use clap::Parser;

#[derive(Parser)]
#[command(name = "pitlane", version, about = "Imitation learning on CarRacing-v3: a faithful simulator, recording, training and autopilot")]
struct Cli {
    #[command(subcommand)]
    command: pitlane::cli::Command,
}

fn main() -> std::process::ExitCode {
    // Like any Unix tool, end quietly when the reader of our output goes (`pitlane dataset
    // info … | head`), instead of panicking on the broken pipe.
    // SAFETY: called first, before any thread exists; SIG_DFL is a valid disposition.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    pitlane::learn::keep_freed_memory();
    if let Err(err) = pitlane::data::files::inject_from_env() {
        eprintln!("error: {err}");
        return std::process::ExitCode::FAILURE;
    }
    match pitlane::cli::run(Cli::parse().command) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("error: {err:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
