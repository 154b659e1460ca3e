//! `pitlane run`: the window, or the same window offscreen (`--headless`).

use crate::drive::config::Config;
use crate::render::ObsMode;
use crate::ui::{self, Mode, Options};
use std::path::PathBuf;

pub struct RunOptions {
    pub headless: bool,
    pub mode: Mode,
    pub frames: u32,
    pub screenshot: Option<PathBuf>,
    pub keys: Option<PathBuf>,
    pub recordings: PathBuf,
    pub dataset: String,
    pub model: Option<PathBuf>,
    pub seed: Option<u64>,
    pub record: bool,
    pub episode: Option<i64>,
    pub config: Option<PathBuf>,
    pub render: ObsMode,
    pub size: (usize, usize),
    pub json: bool,
}

pub fn run(o: RunOptions) -> anyhow::Result<()> {
    let (config, _) = Config::load(o.config.as_deref())?;
    let options = Options {
        recordings: o.recordings,
        dataset: o.dataset,
        model: o.model,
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
    let keys = match &o.keys {
        Some(path) => {
            let text = std::fs::read_to_string(path).map_err(|err| anyhow::anyhow!("cannot read the key script {}: {err}", path.display()))?;
            Some(crate::drive::teleop::KeyScript::parse(&text)?)
        }
        None => None,
    };
    let size = [o.size.0 as f32, o.size.1 as f32];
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
