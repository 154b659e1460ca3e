//! `pitlane bench train | env | save`: throughput figures, printed (never asserted).

use crate::data::lerobot;
use std::path::{Path, PathBuf};

/// `pitlane bench …`.
#[derive(clap::Subcommand)]
pub enum BenchCommand {
    /// Training samples/s and single-sample inference latency of a net, on random data
    /// (compare with ../shared/tools/torch/bench_torch.py; benches/train_side_by_side.sh runs both).
    Train(BenchTrainArgs),
    /// Env steps per second (observation rendered every step) and reset time, one thread.
    Env(super::sim::BenchEnvArgs),
    /// Time of saving an episode into a dataset as it grows: the 1st, …, the Nth save (synthetic
    /// episodes of real observations), beside re-reading every data file for the statistics
    /// (what each save did before they were kept per episode).
    Save(BenchSaveArgs),
    /// Frame times of the real window rendered offscreen (egui_kittest + wgpu, lavapipe where
    /// there is no GPU): the UI pass and the render, median and p95, per size and mode.
    Window(BenchWindowArgs),
}

#[derive(clap::Args)]
pub struct BenchWindowArgs {
    /// Window sizes, WxH points, comma-separated.
    #[arg(long, default_value = "1600x950,1280x800,900x600")]
    pub sizes: String,
    /// Modes to drive in, comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "manual,autopilot")]
    pub modes: Vec<crate::ui::Mode>,
    /// Timed frames per size and mode (after 20 to warm up).
    #[arg(long, default_value_t = 200)]
    pub frames: usize,
    #[arg(long)]
    pub json: bool,
}

#[derive(clap::Args)]
pub struct BenchTrainArgs {
    #[arg(long, value_enum, default_value_t = crate::learn::nets::Arch::Mynet)]
    pub arch: crate::learn::nets::Arch,
    #[arg(long, value_enum, default_value_t = crate::learn::nets::InputMode::Rgb)]
    pub input: crate::learn::nets::InputMode,
    #[arg(long, default_value_t = 64)]
    pub batch: usize,
    /// Minimum timed seconds of the training measurement.
    #[arg(long, default_value_t = 4.0)]
    pub seconds: f64,
    #[arg(long, default_value_t = 500)]
    pub latency_calls: usize,
    /// Time candle's autograd instead of MyNet's written-out training step (the path it replaces).
    #[arg(long)]
    pub autograd: bool,
    #[arg(long)]
    pub json: bool,
}

#[derive(clap::Args)]
pub struct BenchSaveArgs {
    #[arg(long, default_value_t = 500)]
    pub episodes: usize,
    #[arg(long, default_value_t = 200)]
    pub frames: usize,
    /// Where the dataset is built (must not exist; removed afterwards unless --keep).
    #[arg(long, default_value = "target/bench-save")]
    pub out: PathBuf,
    #[arg(long)]
    pub keep: bool,
}

pub fn run(command: BenchCommand) -> anyhow::Result<()> {
    match command {
        BenchCommand::Train(a) => bench_train(a),
        BenchCommand::Env(a) => super::sim::bench_env(a),
        BenchCommand::Save(a) => bench_save(a.episodes, a.frames, &a.out, a.keep),
        BenchCommand::Window(a) => bench_window(a),
    }
}

fn bench_train(BenchTrainArgs { arch, input, batch, seconds, latency_calls, autograd, json }: BenchTrainArgs) -> anyhow::Result<()> {
    if batch == 0 || !(seconds.is_finite() && seconds > 0.0) {
        anyhow::bail!("--batch must be at least 1 and --seconds positive");
    }
    let spec = crate::learn::nets::NetSpec { arch, input, sensors: true };
    let r = crate::learn::train::bench(spec, batch, seconds, latency_calls, autograd)?;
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

/// `pitlane bench save`: how long a save takes as the dataset grows.
fn bench_save(episodes: usize, frames: usize, out: &Path, keep: bool) -> anyhow::Result<()> {
    use crate::data::lerobot::{EpisodeMeta, FrameRecord};
    use std::time::Instant;
    if episodes == 0 || frames == 0 || frames > 100_000 {
        anyhow::bail!("--episodes must be at least 1 and --frames within 1..=100000");
    }
    if out.exists() {
        anyhow::bail!("{} exists: the benchmark builds its dataset in a new folder", out.display());
    }
    // One episode of real observations (random driving), saved again and again.
    let mut env = crate::render::new_env(crate::sim::EnvConfig::default(), crate::render::ObsMode::Fast);
    let mut rng = crate::sim::rng::Pcg64::from_seed(7);
    env.reset(Some(7));
    let mut records = Vec::with_capacity(frames);
    for _ in 0..frames {
        let action = [rng.uniform(-1.0, 1.0), rng.uniform(0.0, 1.0), 0.0];
        let step = env.step(crate::sim::env::Action::Continuous(action))?;
        let class = crate::data::codec::ActionClass::of(action);
        records.push(FrameRecord {
            image_png: lerobot::encode_png(&step.obs)?,
            state: step.sensors.to_array().map(|v| v as f32),
            action: action.map(|v| v as f32),
            class: class.index() as i64,
            reward: step.reward as f32,
            done: false,
            source: 1,
            intervention: false,
        });
    }
    let (mut writer, _) = lerobot::Writer::open(out)?;
    let bar = indicatif::ProgressBar::new(episodes as u64);
    let mut times = Vec::with_capacity(episodes);
    for i in 0..episodes {
        let started = Instant::now();
        writer.append(EpisodeMeta { seed: i as u64, driver: "bench".into(), ..EpisodeMeta::default() }, &records)?;
        times.push(started.elapsed().as_secs_f64() * 1e3);
        bar.inc(1);
    }
    bar.finish_and_clear();
    let started = Instant::now();
    writer.dataset().compute_stats_from_frames()?;
    let reread = started.elapsed().as_secs_f64() * 1e3;
    let bytes: u64 = walk_size(out);
    println!("saving {episodes} episodes of {frames} frames ({:.0} MB in all):", bytes as f64 / 1e6);
    for k in [1, 2, 10, 100, 250, 500, 1000, episodes].into_iter().filter(|&k| k <= episodes).collect::<std::collections::BTreeSet<_>>() {
        let around = &times[k.saturating_sub(3).max(1) - 1..(k + 2).min(episodes)];
        let mut sorted = around.to_vec();
        sorted.sort_by(f64::total_cmp);
        println!("  save #{k:<5} {:7.1} ms (median of saves {}..={})", sorted[sorted.len() / 2], k.saturating_sub(3).max(1), (k + 2).min(episodes));
    }
    println!("re-reading every data file for stats.json at episode {episodes} (each save before statistics were kept per episode): {reread:.1} ms");
    if !keep {
        drop(writer);
        std::fs::remove_dir_all(out)?;
    }
    Ok(())
}

fn walk_size(dir: &Path) -> u64 {
    std::fs::read_dir(dir)
        .into_iter()
        .flatten()
        .flatten()
        .map(|e| if e.path().is_dir() { walk_size(&e.path()) } else { e.metadata().map_or(0, |m| m.len()) })
        .sum()
}

/// `pitlane bench window`: the window's frame time, offscreen.
fn bench_window(BenchWindowArgs { sizes, modes, frames, json }: BenchWindowArgs) -> anyhow::Result<()> {
    if frames == 0 {
        anyhow::bail!("--frames must be at least 1");
    }
    let sizes = sizes.split(',').map(super::parse_size).collect::<anyhow::Result<Vec<_>>>()?;
    let scratch = std::env::temp_dir().join(format!("pitlane-bench-window-{}", std::process::id()));
    let mut results = Vec::new();
    let mut floors = Vec::new();
    for &(w, h) in &sizes {
        let [empty, full] = crate::ui::bench::renderer_floor([w as f32, h as f32], frames.min(60))?;
        if !json {
            println!(
                "{w:>4}x{h:<4} renderer floor: an empty frame {:.2} / {:.2} ms, one rectangle over the whole window {:.2} / {:.2} ms (median / p95)",
                empty.median, empty.p95, full.median, full.p95
            );
        }
        floors.push(serde_json::json!({"size": [w, h], "empty_ms": empty, "one_fill_ms": full}));
        for &mode in &modes {
            let options = crate::ui::Options {
                recordings: scratch.clone(),
                dataset: "bench".into(),
                seed: Some(3),
                mode,
                wait_for_input: false,
                ..crate::ui::Options::default()
            };
            let r = crate::ui::bench::frame_times(options, [w as f32, h as f32], frames)?;
            if !json {
                println!("{}", r.line());
            }
            results.push(r);
        }
    }
    let _ = std::fs::remove_dir_all(&scratch);
    if json {
        println!("{}", serde_json::json!({"floor": floors, "window": results}));
    }
    Ok(())
}
