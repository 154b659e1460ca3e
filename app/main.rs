//! The `pitlane` command line: subcommands only; the work lives in the library.

use anyhow::{Context, bail};
use clap::{Parser, Subcommand};
use pitlane::cli;
use std::path::PathBuf;

#[derive(Parser)]
#[command(name = "pitlane", version, about = "Imitation learning on CarRacing-v3: a faithful simulator, recording, training and autopilot")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Generate the track of a seed (as Gymnasium's reset(seed) does) and describe it.
    Track {
        #[arg(long)]
        seed: u64,
        /// Print one JSON object with the keys of a per-seed object of reference-dev.json.
        #[arg(long)]
        json: bool,
        /// Draw the colours as CarRacing(domain_randomize=True) does.
        #[arg(long)]
        domain_randomize: bool,
    },
    /// Play an open-loop action script from reset(seed) and report every step.
    Rollout {
        #[arg(long)]
        seed: u64,
        /// JSON list of [repeat, [steer, gas, brake]], e.g. '[[100,[0,1,0]],[50,[-0.5,1,0]]]'.
        #[arg(long)]
        actions: String,
        #[arg(long, value_enum, default_value_t = pitlane::render::ObsMode::Exact)]
        render: pitlane::render::ObsMode,
        /// Print the result as JSON (keys of `scripts.NAME` in the reference files).
        #[arg(long)]
        json: bool,
    },
    /// Compare the world with a Gymnasium reference file: tracks, rewards, trajectories, pixels.
    Parity {
        /// A file written by shared/tools/gymnasium/dump_reference.py.
        #[arg(long)]
        reference: PathBuf,
        #[arg(long, value_enum, default_value_t = pitlane::render::ObsMode::Exact)]
        render: pitlane::render::ObsMode,
        /// Print the report as JSON instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// Render the frame after K steps of an action script to a PNG.
    Render {
        #[arg(long)]
        seed: u64,
        /// JSON list of [repeat, [steer, gas, brake]]; the last action repeats if K is larger.
        #[arg(long, default_value = "[[1,[0,0,0]]]")]
        actions: String,
        /// Steps to play before taking the picture (0 = the observation returned by reset).
        #[arg(long, default_value_t = 0)]
        steps: u32,
        #[arg(long)]
        out: PathBuf,
        /// Picture size WxH. 96x96 is the observation; `exact` also renders 1000x800 (the
        /// reference's drawing surface); `fast` renders any size.
        #[arg(long, default_value = "96x96")]
        size: String,
        #[arg(long, value_enum, default_value_t = pitlane::render::ObsMode::Exact)]
        render: pitlane::render::ObsMode,
    },
    /// Measure throughput.
    Bench {
        #[command(subcommand)]
        what: BenchCommand,
    },
}

#[derive(Subcommand)]
enum BenchCommand {
    /// Env steps per second (observation rendered every step) and reset time, one thread.
    Env {
        #[arg(long, default_value_t = 20_000)]
        steps: u32,
        #[arg(long, value_enum, default_value_t = pitlane::render::ObsMode::Fast)]
        render: pitlane::render::ObsMode,
        #[arg(long, default_value_t = 50)]
        resets: u32,
        #[arg(long)]
        json: bool,
    },
}

fn main() -> std::process::ExitCode {
    match run(Cli::parse()) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("error: {err:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Track { seed, json, domain_randomize } => cli::track(seed, json, domain_randomize),
        Command::Rollout { seed, actions, render, json } => {
            let script = cli::parse_script(&actions)?;
            cli::rollout(seed, &script, render, json)
        }
        Command::Parity { reference, render, json } => cli::parity(&reference, render, json),
        Command::Render { seed, actions, steps, out, size, render } => {
            let script = cli::parse_script(&actions)?;
            let (w, h) = parse_size(&size)?;
            cli::render(seed, &script, steps, &out, (w, h), render)
        }
        Command::Bench { what: BenchCommand::Env { steps, render, resets, json } } => {
            if steps == 0 {
                bail!("--steps must be at least 1");
            }
            cli::bench_env(steps, resets, render, json)
        }
    }
}

fn parse_size(size: &str) -> anyhow::Result<(usize, usize)> {
    let (w, h) = size
        .split_once(['x', 'X'])
        .with_context(|| format!("--size {size:?} is not WIDTHxHEIGHT, e.g. 96x96 or 1000x800"))?;
    let parse = |v: &str| v.trim().parse::<usize>().ok().filter(|&n| (1..=8192).contains(&n));
    match (parse(w), parse(h)) {
        (Some(w), Some(h)) => Ok((w, h)),
        _ => bail!("--size {size:?}: width and height must be whole numbers from 1 to 8192"),
    }
}
