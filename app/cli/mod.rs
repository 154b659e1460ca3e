//! The commands: one module each, each with its arguments (`#[derive(clap::Args)]`) and what it
//! does. `main.rs` only parses and calls [`run`]. Nothing below `cli` knows clap: the enums of
//! the lower layers get their flag values in `values`.

pub mod bench;
pub mod dagger;
pub mod dataset;
pub mod driver;
pub mod eval;
pub mod record;
mod sim;
pub mod table3;
pub mod train;
mod values;
pub mod view;
pub mod window;

pub use sim::{parity_report, track_report};

#[derive(clap::Subcommand)]
pub enum Command {
    /// Open the window: drive and record, watch the dataset's balance, let the autopilot drive
    /// and take over, review episodes. `--headless` runs it offscreen and takes a screenshot.
    Run(window::RunArgs),
    /// Generate the track of a seed (as Gymnasium's reset(seed) does) and describe it.
    Track(sim::TrackArgs),
    /// Play an open-loop action script from reset(seed) and report every step.
    Rollout(sim::RolloutArgs),
    /// Compare the world with a Gymnasium reference file: tracks, rewards, trajectories, pixels.
    Parity(sim::ParityArgs),
    /// Render the frame after K steps of an action script to a PNG.
    Render(sim::RenderArgs),
    /// Record episodes into a LeRobot v3.0 dataset (journaled: a crash loses at most a second).
    Record(record::RecordArgs),
    /// Show a recorded dataset in Rerun (the world is replayed from the seed and actions).
    View(view::ViewArgs),
    /// Evaluate the autopilot (or a scripted expert) headless, in parallel (score = summed reward).
    Eval(eval::EvalArgs),
    /// Behaviour cloning from the scripted class expert, then DAgger: the learner drives, the
    /// expert labels every visited state, the data is aggregated and the learner retrained.
    Dagger(dagger::DaggerArgs),
    /// The paper's Table 3: VGG16, AlexNet and MyNet on RGB and grayscale, trained with the same
    /// pipeline and evaluated, beside the paper's scores (writes table3.md and table3.json).
    Table3(table3::Table3Args),
    /// Train MyNet, AlexNet or VGG16 on recorded datasets (the paper's pipeline on read).
    Train(train::TrainArgs),
    /// Inspect, validate and repair datasets.
    #[command(subcommand)]
    Dataset(dataset::DatasetCommand),
    /// Measure throughput.
    #[command(subcommand)]
    Bench(bench::BenchCommand),
}

/// Runs one command.
pub fn run(command: Command) -> anyhow::Result<()> {
    match command {
        Command::Run(a) => window::run(a),
        Command::Track(a) => sim::track(a),
        Command::Rollout(a) => sim::rollout(a),
        Command::Parity(a) => sim::parity(a),
        Command::Render(a) => sim::render(a),
        Command::Record(a) => record::record(a),
        Command::View(a) => view::view(a),
        Command::Eval(a) => eval::eval_cmd(a),
        Command::Dagger(a) => dagger::dagger(a),
        Command::Table3(a) => table3::table3(a),
        Command::Train(a) => train::train(a),
        Command::Dataset(c) => dataset::run(c),
        Command::Bench(c) => bench::run(c),
    }
}

/// `WIDTHxHEIGHT`, each from 1 to 8192.
pub fn parse_size(size: &str) -> anyhow::Result<(usize, usize)> {
    use anyhow::Context;
    let (w, h) = size.split_once(['x', 'X']).with_context(|| format!("--size {size:?} is not WIDTHxHEIGHT, e.g. 96x96 or 1000x800"))?;
    let parse = |v: &str| v.trim().parse::<usize>().ok().filter(|&n| (1..=8192).contains(&n));
    match (parse(w), parse(h)) {
        (Some(w), Some(h)) => Ok((w, h)),
        _ => anyhow::bail!("--size {size:?}: width and height must be whole numbers from 1 to 8192"),
    }
}
