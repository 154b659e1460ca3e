//! `pitlane run`: the window, or the same window offscreen (`--headless`).

use crate::drive::config::Config;
use crate::ui::{self, Options};
use std::path::PathBuf;

// The arguments of `pitlane run`.
#[derive(clap::Args)]
pub struct RunArgs {
    /// No window: run the app offscreen for --frames frames (one 50 Hz step each).
    #[arg(long)]
    pub headless: bool,
    /// The mode to start in.
    #[arg(long, visible_alias = "driver", value_enum, default_value_t = crate::ui::Mode::Manual)]
    pub mode: crate::ui::Mode,
    /// Frames of an offscreen run.
    #[arg(long, default_value_t = 300)]
    pub frames: u32,
    /// Write the offscreen window to this PNG at the end (with --headless).
    #[arg(long)]
    pub screenshot: Option<PathBuf>,
    /// Key script for the offscreen window (with --headless): lines `FRAME +KEY` / `FRAME -KEY`,
    /// pressed as real key events (keys as in `record --keys`; `c` records, `m` switches mode).
    #[arg(long)]
    pub keys: Option<PathBuf>,
    /// Where datasets live.
    #[arg(long, default_value = "recordings")]
    pub recordings: PathBuf,
    /// The dataset to record into (a folder of --recordings). Default: `window`, and `headless`
    /// for --headless runs, so that scripted runs never record into the person's dataset.
    #[arg(long)]
    pub dataset: Option<String>,
    /// The autopilot's checkpoint (default: the bundled assets/models/mynet-fast.safetensors).
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// The model that drives after you hand the car back, until it is back on the road
    /// (default: the bundled assets/models/mynet-recovery.safetensors; `none`: --model drives on).
    #[arg(long, value_name = "MODEL|none")]
    pub recovery_model: Option<PathBuf>,
    /// The first episode's seed (default: random).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Start recording right away.
    #[arg(long)]
    pub record: bool,
    /// The episode to open in review mode (default: the last).
    #[arg(long)]
    pub episode: Option<i64>,
    /// Settings file (default: ./pitlane.toml if it exists).
    #[arg(long)]
    pub config: Option<PathBuf>,
    #[arg(long, value_parser = crate::cli::values::obs_mode(), default_value = "fast")]
    pub render: crate::render::ObsMode,
    /// Size of the offscreen window, WxH points.
    #[arg(long, default_value = "1600x950")]
    pub size: String,
    /// Print the offscreen run's report as JSON.
    #[arg(long)]
    pub json: bool,
}

pub fn run(o: RunArgs) -> anyhow::Result<()> {
    let (config, _) = Config::load(o.config.as_deref())?;
    let options = Options {
        recordings: o.recordings,
        dataset: o.dataset.unwrap_or_else(|| if o.headless { "headless" } else { "window" }.to_string()),
        model: o.model,
        recovery_model: o.recovery_model,
        config,
        seed: o.seed,
        mode: o.mode,
        obs: o.render,
        record: o.record,
        review: o.episode,
        ..Options::default()
    };
    if !o.headless {
        if o.screenshot.is_some() || o.keys.is_some() {
            anyhow::bail!("--screenshot and --keys are for the offscreen window: add --headless");
        }
        return ui::run_window(options);
    }
    let keys = o.keys.as_deref().map(crate::drive::teleop::KeyScript::load).transpose()?;
    let (w, h) = super::parse_size(&o.size)?;
    let size = [w as f32, h as f32];
    let report = ui::run_headless(options, o.frames, keys.as_ref(), o.screenshot.as_deref(), size)?;
    if o.json {
        println!("{}", serde_json::to_string(&report)?);
        return Ok(());
    }
    for notice in &report.notices {
        eprintln!("{notice}");
    }
    println!("ran the window offscreen for {} frames in {} mode; {} episode(s) saved", report.frames, report.mode, report.episodes_saved);
    if let Some(path) = &report.screenshot {
        println!("wrote {}", path.display());
    }
    Ok(())
}
