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
    /// Open the window: drive and record, watch the dataset's balance, let the autopilot drive
    /// and take over, review episodes. `--headless` runs it offscreen and takes a screenshot.
    Run {
        /// No window: run the app offscreen for --frames frames (one 50 Hz step each).
        #[arg(long)]
        headless: bool,
        /// The mode to start in.
        #[arg(long, visible_alias = "driver", value_enum, default_value_t = pitlane::ui::Mode::Manual)]
        mode: pitlane::ui::Mode,
        /// Frames of an offscreen run.
        #[arg(long, default_value_t = 300)]
        frames: u32,
        /// Write the offscreen window to this PNG at the end (with --headless).
        #[arg(long)]
        screenshot: Option<PathBuf>,
        /// Key script for the offscreen window (with --headless): lines `FRAME +KEY` / `FRAME -KEY`,
        /// pressed as real key events (keys as in `record --keys`; `c` records, `m` switches mode).
        #[arg(long)]
        keys: Option<PathBuf>,
        /// Where datasets live.
        #[arg(long, default_value = "recordings")]
        recordings: PathBuf,
        /// The dataset to record into (a folder of --recordings).
        #[arg(long, default_value = "window")]
        dataset: String,
        /// The autopilot's checkpoint (default: the bundled assets/models/mynet.safetensors).
        #[arg(long)]
        model: Option<PathBuf>,
        /// The first episode's seed (default: random).
        #[arg(long)]
        seed: Option<u64>,
        /// Start recording right away.
        #[arg(long)]
        record: bool,
        /// The episode to open in review mode (default: the last).
        #[arg(long)]
        episode: Option<i64>,
        /// Settings file (default: ./pitlane.toml if it exists).
        #[arg(long)]
        config: Option<PathBuf>,
        #[arg(long, value_enum, default_value_t = pitlane::render::ObsMode::Fast)]
        render: pitlane::render::ObsMode,
        /// Size of the offscreen window, WxH points.
        #[arg(long, default_value = "1600x950")]
        size: String,
        /// Print the offscreen run's report as JSON.
        #[arg(long)]
        json: bool,
    },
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
    /// Record episodes into a LeRobot v3.0 dataset (journaled: a crash loses at most a second).
    Record {
        #[arg(long, value_enum, default_value_t = cli::record::DriverKind::Expert)]
        driver: cli::record::DriverKind,
        /// Checkpoint for --driver autopilot (default: the bundled one).
        #[arg(long)]
        model: Option<PathBuf>,
        /// With --driver autopilot and --keys: `full` (any key takes over) or `steer-only` (the
        /// model steers, the keys work gas and brake).
        #[arg(long, value_enum, default_value_t = pitlane::drive::autopilot::Split::Full)]
        split: pitlane::drive::autopilot::Split,
        /// Episodes to keep (discarded ones are driven again).
        #[arg(long, default_value_t = 1)]
        episodes: usize,
        /// Seed of the first episode (the next ones count up); random seeds when omitted.
        #[arg(long)]
        seed: Option<u64>,
        /// Dataset directory, e.g. recordings/demo (appended to if it exists).
        #[arg(long)]
        out: PathBuf,
        /// Pace the loop at 50 Hz as interactive driving does (the default for people).
        #[arg(long, overrides_with = "no_realtime")]
        realtime: bool,
        /// Run as fast as possible (the default for the expert).
        #[arg(long)]
        no_realtime: bool,
        /// Drop the last SECONDS of every kept episode (a crash at the end, say).
        #[arg(long, default_value_t = 0.0, value_name = "SECONDS")]
        erase_last: f64,
        /// Key script for --driver keyboard without a window (or the person beside
        /// --driver autopilot): lines `STEP +KEY` / `STEP -KEY`.
        #[arg(long)]
        keys: Option<PathBuf>,
        /// Settings file (default: ./pitlane.toml if it exists).
        #[arg(long)]
        config: Option<PathBuf>,
        #[command(flatten)]
        assists: cli::record::AssistFlags,
        /// Throw away an unfinished episode of an earlier run instead of restoring it.
        #[arg(long)]
        discard_unfinished: bool,
        #[arg(long, value_enum, default_value_t = pitlane::render::ObsMode::Fast)]
        render: pitlane::render::ObsMode,
        /// End episodes after this many steps (the env's limit is 1000).
        #[arg(long)]
        max_steps: Option<u32>,
        /// Stream to Rerun: `spawn`, `connect[=URL]`, `save=FILE.rrd` (may be repeated).
        #[arg(long, value_name = "TARGET")]
        rerun: Vec<pitlane::telemetry::RerunTarget>,
        /// Print the summary as JSON.
        #[arg(long)]
        json: bool,
    },
    /// Show a recorded dataset in Rerun (the world is replayed from the seed and actions).
    View {
        dir: PathBuf,
        /// Only this episode.
        #[arg(long)]
        episode: Option<i64>,
        /// Write an .rrd file instead of spawning a viewer.
        #[arg(long)]
        save: Option<PathBuf>,
        /// Stream to a running viewer (default URL if none given).
        #[arg(long, num_args = 0..=1, default_missing_value = "")]
        connect: Option<String>,
    },
    /// Evaluate the autopilot (or a scripted expert) headless, in parallel (score = summed reward).
    Eval {
        /// Who drives: the autopilot (a trained model, the default), or a scripted expert.
        #[arg(long, value_enum, default_value_t = cli::record::DriverKind::Autopilot)]
        driver: cli::record::DriverKind,
        /// Checkpoint of the autopilot (default: the bundled assets/models/mynet.safetensors).
        #[arg(long)]
        model: Option<PathBuf>,
        /// `gymnasium`: seeds 0..N, 1000 steps; `paper`: the paper's ten seeds, 600 steps.
        #[arg(long, value_enum, default_value_t = cli::record::Protocol::Gymnasium)]
        protocol: cli::record::Protocol,
        /// Episodes (the first N seeds; default 100, or all of --seeds / the paper's ten).
        #[arg(long)]
        episodes: Option<usize>,
        /// Seeds START..END (END exclusive); default 0..N.
        #[arg(long)]
        seeds: Option<String>,
        /// Step limit of an episode (default: the protocol's).
        #[arg(long)]
        steps: Option<u32>,
        /// How the autopilot's observation is drawn (as in `record`; the scripted experts need none).
        #[arg(long, value_enum, default_value_t = pitlane::render::ObsMode::Fast)]
        render: pitlane::render::ObsMode,
        /// Stream every episode to Rerun (then episodes run one after another).
        #[arg(long, value_name = "TARGET")]
        rerun: Vec<pitlane::telemetry::RerunTarget>,
        #[arg(long)]
        config: Option<PathBuf>,
        /// Print {"mean", "std", "episodes": [{"seed", "score", "steps", "tiles", "lap_finished"}]}.
        #[arg(long)]
        json: bool,
    },
    /// Behaviour cloning from the scripted class expert, then DAgger: the learner drives, the
    /// expert labels every visited state, the data is aggregated and the learner retrained.
    Dagger {
        /// Who labels the learner's states.
        #[arg(long, value_enum, default_value_t = cli::dagger::Teacher::Scripted)]
        expert: cli::dagger::Teacher,
        /// DAgger iterations after the behaviour-cloning start.
        #[arg(long, default_value_t = 4)]
        iterations: usize,
        /// Directory for the datasets, one checkpoint per iteration, dagger.md/json and best.safetensors.
        #[arg(long)]
        out: PathBuf,
        /// Expert datasets to start from (default: record --initial-episodes with the class expert).
        #[arg(long)]
        data: Vec<PathBuf>,
        #[arg(long, default_value_t = 40)]
        initial_episodes: usize,
        /// Rollout episodes per iteration.
        #[arg(long, default_value_t = 10)]
        episodes: usize,
        /// The expert drives a step with probability beta^iteration (1: always; 0: the learner alone).
        #[arg(long, default_value_t = 0.5)]
        beta: f64,
        /// Epochs of the behaviour-cloning start.
        #[arg(long, default_value_t = 6)]
        epochs: usize,
        /// Epochs of each retraining (from the previous weights, on all the data).
        #[arg(long, default_value_t = 2)]
        iteration_epochs: usize,
        #[arg(long, default_value_t = 3e-4)]
        lr: f64,
        #[arg(long, default_value_t = 64)]
        batch: usize,
        /// Training copies per sample (flip + shift).
        #[arg(long, default_value_t = 2)]
        augment: usize,
        #[arg(long, value_enum, default_value_t = pitlane::learn::nets::Arch::Mynet)]
        arch: pitlane::learn::nets::Arch,
        #[arg(long, value_enum, default_value_t = pitlane::learn::nets::InputMode::Rgb)]
        input: pitlane::learn::nets::InputMode,
        /// Seeds the learner is scored on after each iteration (Gymnasium protocol).
        #[arg(long, default_value = "2000..2100")]
        eval_seeds: String,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        #[arg(long)]
        config: Option<PathBuf>,
    },
    /// The paper's Table 3: VGG16, AlexNet and MyNet on RGB and grayscale, trained with the same
    /// pipeline and evaluated, beside the paper's scores (writes table3.md and table3.json).
    Table3 {
        /// A dataset directory (repeat for several).
        #[arg(long, required = true)]
        data: Vec<PathBuf>,
        /// Where the six checkpoints and the table go.
        #[arg(long, default_value = "recordings/table3")]
        out: PathBuf,
        /// Epochs per net (the paper: 100).
        #[arg(long, default_value_t = 100)]
        epochs: usize,
        /// Training time per net in minutes (VGG16 takes days at 100 epochs on a CPU).
        #[arg(long)]
        minutes: Option<f64>,
        #[arg(long, default_value_t = 1e-5)]
        lr: f64,
        #[arg(long, default_value_t = 64)]
        batch: usize,
        #[arg(long, value_enum, default_value_t = cli::record::Protocol::Paper)]
        protocol: cli::record::Protocol,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Only these nets (repeat; default all three).
        #[arg(long, value_enum)]
        arch: Vec<pitlane::learn::nets::Arch>,
    },
    /// Train MyNet, AlexNet or VGG16 on recorded datasets (the paper's pipeline on read).
    Train {
        /// A dataset directory (repeat for several).
        #[arg(long, required = true)]
        data: Vec<PathBuf>,
        #[arg(long, value_enum, default_value_t = pitlane::learn::nets::Arch::Mynet)]
        arch: pitlane::learn::nets::Arch,
        #[arg(long, value_enum, default_value_t = pitlane::learn::nets::InputMode::Rgb)]
        input: pitlane::learn::nets::InputMode,
        /// Image only (the ablation): no sensor branch.
        #[arg(long)]
        no_sensors: bool,
        #[arg(long, default_value_t = 100)]
        epochs: usize,
        #[arg(long, default_value_t = 64)]
        batch: usize,
        #[arg(long, default_value_t = 1e-5)]
        lr: f64,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Checkpoint to write (the best epoch is kept).
        #[arg(long)]
        out: PathBuf,
        /// Start from this checkpoint's weights.
        #[arg(long)]
        resume: Option<PathBuf>,
        /// Training copies per sample (1 = no augmentation).
        #[arg(long, default_value_t = 4)]
        augment: usize,
        /// Share of Accelerate samples dropped.
        #[arg(long, default_value_t = 0.5)]
        accelerate_drop: f64,
        /// Frames skipped at the start of each episode (the zoom-in).
        #[arg(long, default_value_t = 50)]
        skip_first: usize,
        /// Share of episodes held out for validation.
        #[arg(long, default_value_t = 0.1)]
        validation: f64,
        /// Training curves to Rerun: `spawn`, `connect[=URL]`, `save=FILE.rrd`.
        #[arg(long, value_name = "TARGET")]
        rerun: Vec<pitlane::telemetry::RerunTarget>,
        /// Print each epoch's report as JSON.
        #[arg(long)]
        json: bool,
    },
    /// Inspect, validate and repair datasets.
    Dataset {
        #[command(subcommand)]
        what: DatasetCommand,
    },
    /// Measure throughput.
    Bench {
        #[command(subcommand)]
        what: BenchCommand,
    },
}

#[derive(Subcommand)]
enum DatasetCommand {
    /// Episodes, frames, action-class histogram and score per episode.
    Info {
        dir: PathBuf,
        /// Keys `episodes`, `frames`, `class_histogram`, `scores`, `episode_list`.
        #[arg(long)]
        json: bool,
    },
    /// Validate a dataset written by anyone; exits 1 if it has errors.
    Check {
        dir: PathBuf,
        #[arg(long)]
        json: bool,
    },
    /// Restore (--keep) or delete (--discard) the unfinished episode of a crashed recording.
    Recover {
        dir: PathBuf,
        #[arg(long, conflicts_with = "discard", required_unless_present = "discard")]
        keep: bool,
        #[arg(long)]
        discard: bool,
    },
}

#[derive(Subcommand)]
enum BenchCommand {
    /// Training samples/s and single-sample inference latency of a net, on random data
    /// (compare with ../shared/tools/torch/bench_torch.py; benches/train_side_by_side.sh runs both).
    Train {
        #[arg(long, value_enum, default_value_t = pitlane::learn::nets::Arch::Mynet)]
        arch: pitlane::learn::nets::Arch,
        #[arg(long, value_enum, default_value_t = pitlane::learn::nets::InputMode::Rgb)]
        input: pitlane::learn::nets::InputMode,
        #[arg(long, default_value_t = 64)]
        batch: usize,
        /// Minimum timed seconds of the training measurement.
        #[arg(long, default_value_t = 4.0)]
        seconds: f64,
        #[arg(long, default_value_t = 500)]
        latency_calls: usize,
        /// Time candle's autograd instead of MyNet's written-out training step (the path it replaces).
        #[arg(long)]
        autograd: bool,
        #[arg(long)]
        json: bool,
    },
    /// Time of saving an episode into a dataset as it grows: the 1st, …, the Nth save (synthetic
    /// episodes of real observations), beside re-reading every data file for the statistics
    /// (what each save did before they were kept per episode).
    Save {
        #[arg(long, default_value_t = 500)]
        episodes: usize,
        #[arg(long, default_value_t = 200)]
        frames: usize,
        /// Where the dataset is built (must not exist; removed afterwards unless --keep).
        #[arg(long, default_value = "target/bench-save")]
        out: PathBuf,
        #[arg(long)]
        keep: bool,
    },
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
        Command::Run { headless, mode, frames, screenshot, keys, recordings, dataset, model, seed, record, episode, config, render, size, json } => {
            let size = parse_size(&size)?;
            cli::window::run(cli::window::RunOptions {
                headless,
                mode,
                frames,
                screenshot,
                keys,
                recordings,
                dataset,
                model,
                seed,
                record,
                episode,
                config,
                render,
                size,
                json,
            })
        }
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
        Command::Record {
            driver,
            model,
            split,
            episodes,
            seed,
            out,
            realtime,
            no_realtime,
            erase_last,
            keys,
            config,
            assists,
            discard_unfinished,
            render,
            max_steps,
            rerun,
            json,
        } => {
            let realtime = if realtime {
                Some(true)
            } else if no_realtime {
                Some(false)
            } else {
                None
            };
            cli::record::record(cli::record::RecordOptions {
                driver,
                model,
                split,
                episodes,
                seed,
                out,
                realtime,
                erase_last,
                keys,
                config,
                assists,
                discard_unfinished,
                render,
                max_steps,
                rerun,
                json,
            })
        }
        Command::View { dir, episode, save, connect } => {
            use pitlane::telemetry::RerunTarget;
            let mut targets: Vec<RerunTarget> = save.into_iter().map(RerunTarget::Save).collect();
            match connect.as_deref() {
                Some("") => targets.push("connect".parse().map_err(anyhow::Error::msg)?),
                Some(url) => targets.push(RerunTarget::Connect(url.to_string())),
                None => {}
            }
            cli::record::view(&dir, episode, &targets)
        }
        Command::Eval { driver, model, protocol, episodes, seeds, steps, render, rerun, config, json } => {
            cli::record::eval_cmd(cli::record::EvalOptions { driver, model, episodes, seeds, steps, protocol, render, config, rerun, json })
        }
        Command::Dagger {
            expert,
            iterations,
            out,
            data,
            initial_episodes,
            episodes,
            beta,
            epochs,
            iteration_epochs,
            lr,
            batch,
            augment,
            arch,
            input,
            eval_seeds,
            seed,
            config,
        } => cli::dagger::dagger(cli::dagger::DaggerOptions {
            expert,
            iterations,
            out,
            data,
            initial_episodes,
            episodes,
            beta,
            epochs,
            iteration_epochs,
            lr,
            batch,
            augment,
            arch,
            input,
            eval_seeds,
            seed,
            config,
        }),
        Command::Table3 { data, out, epochs, minutes, lr, batch, protocol, seed, arch } => {
            cli::table3::table3(cli::table3::Table3Options { data, out, epochs, minutes, lr, batch, protocol, seed, arch })
        }
        Command::Train {
            data,
            arch,
            input,
            no_sensors,
            epochs,
            batch,
            lr,
            seed,
            out,
            resume,
            augment,
            accelerate_drop,
            skip_first,
            validation,
            rerun,
            json,
        } => cli::learn::train(cli::learn::TrainOptions {
            data,
            arch,
            input,
            no_sensors,
            epochs,
            batch,
            lr,
            seed,
            out,
            resume,
            augment,
            accelerate_drop,
            skip_first,
            validation,
            rerun,
            json,
        }),
        Command::Dataset { what } => match what {
            DatasetCommand::Info { dir, json } => cli::dataset::info(&dir, json),
            DatasetCommand::Check { dir, json } => {
                if cli::dataset::check(&dir, json)? {
                    Ok(())
                } else {
                    bail!("{} is not a valid dataset (problems listed above)", dir.display())
                }
            }
            DatasetCommand::Recover { dir, keep, discard: _ } => cli::dataset::recover(&dir, keep),
        },
        Command::Bench { what: BenchCommand::Train { arch, input, batch, seconds, latency_calls, autograd, json } } => {
            if batch == 0 || !(seconds.is_finite() && seconds > 0.0) {
                bail!("--batch must be at least 1 and --seconds positive");
            }
            let spec = pitlane::learn::nets::NetSpec { arch, input, sensors: true };
            let r = pitlane::learn::train::bench(spec, batch, seconds, latency_calls, autograd)?;
            if json {
                println!("{}", serde_json::to_string(&r)?);
            } else {
                println!(
                    "{arch:?} {input:?}: training {:.0} samples/s (batch {batch}, {} backward pass), inference {:.3} ms per sample (batch 1), {:.0} samples/s (batch {batch})",
                    r.train_samples_per_second, r.backprop, r.inference_ms, r.inference_samples_per_second
                );
            }
            Ok(())
        }
        Command::Bench { what: BenchCommand::Save { episodes, frames, out, keep } } => cli::dataset::bench_save(episodes, frames, &out, keep),
        Command::Bench { what: BenchCommand::Env { steps, render, resets, json } } => {
            if steps == 0 {
                bail!("--steps must be at least 1");
            }
            cli::bench_env(steps, resets, render, json)
        }
    }
}

fn parse_size(size: &str) -> anyhow::Result<(usize, usize)> {
    let (w, h) = size.split_once(['x', 'X']).with_context(|| format!("--size {size:?} is not WIDTHxHEIGHT, e.g. 96x96 or 1000x800"))?;
    let parse = |v: &str| v.trim().parse::<usize>().ok().filter(|&n| (1..=8192).contains(&n));
    match (parse(w), parse(h)) {
        (Some(w), Some(h)) => Ok((w, h)),
        _ => bail!("--size {size:?}: width and height must be whole numbers from 1 to 8192"),
    }
}
