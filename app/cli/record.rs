//! `pitlane record`: the drive loop, headless, into a dataset.

use crate::data::lerobot::{Dataset, Unfinished, Writer, recover_journal};
use crate::drive::config::Config;
use crate::drive::record::Recorder;
use crate::drive::session::{Pacing, Seeds, Session, SharedSink, Sink, Tick};
use crate::render::new_env;
use crate::sim::EnvConfig;
use crate::telemetry::sink::Telemetry;
use anyhow::bail;
use indicatif::{ProgressBar, ProgressStyle};
use std::path::{Path, PathBuf};

use super::driver::{DriverKind, make_driver};

// The arguments of `pitlane record`.
#[derive(clap::Args)]
pub struct RecordArgs {
    #[arg(long, value_enum, default_value_t = super::driver::DriverKind::Expert)]
    pub driver: super::driver::DriverKind,
    /// Checkpoint for --driver autopilot (default: the bundled one).
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// With --driver autopilot: the model that drives after --keys hand the car back, until it is
    /// back on the road (default: the bundled one; `none`: --model drives on).
    #[arg(long, value_name = "MODEL|none")]
    pub recovery_model: Option<PathBuf>,
    /// With --driver autopilot and --keys: `full` (any key takes over) or `steer-only` (the
    /// model steers, the keys work gas and brake).
    #[arg(long, value_enum, default_value_t = crate::drive::autopilot::Split::Full)]
    pub split: crate::drive::autopilot::Split,
    /// Episodes to keep (discarded ones are driven again).
    #[arg(long, default_value_t = 1)]
    pub episodes: usize,
    /// Seed of the first episode (the next ones count up); random seeds when omitted.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Dataset directory, e.g. recordings/demo (appended to if it exists).
    #[arg(long)]
    pub out: PathBuf,
    /// Pace the loop at 50 Hz as interactive driving does (the default for people).
    #[arg(long, overrides_with = "no_realtime")]
    pub realtime: bool,
    /// Run as fast as possible (the default for the expert).
    #[arg(long)]
    pub no_realtime: bool,
    /// Drop the last SECONDS of every kept episode (a crash at the end, say).
    #[arg(long, default_value_t = 0.0, value_name = "SECONDS")]
    pub erase_last: f64,
    /// Key script for --driver keyboard without a window (or the person beside
    /// --driver autopilot): lines `STEP +KEY` / `STEP -KEY`.
    #[arg(long)]
    pub keys: Option<PathBuf>,
    /// Settings file (default: ./pitlane.toml if it exists).
    #[arg(long)]
    pub config: Option<PathBuf>,
    #[command(flatten)]
    pub assists: super::driver::AssistFlags,
    /// Throw away an unfinished episode of an earlier run instead of restoring it.
    #[arg(long)]
    pub discard_unfinished: bool,
    #[arg(long, value_parser = crate::cli::values::obs_mode(), default_value = "fast")]
    pub render: crate::render::ObsMode,
    /// End episodes after this many steps (the env's limit is 1000).
    #[arg(long)]
    pub max_steps: Option<u32>,
    /// Stream to Rerun: `spawn`, `connect[=URL]`, `save=FILE.rrd` (may be repeated).
    #[arg(long, value_name = "TARGET")]
    pub rerun: Vec<crate::telemetry::RerunTarget>,
    /// Print the summary as JSON.
    #[arg(long)]
    pub json: bool,
}

/// Opens `out` for recording (one writer at a time): repairs what an interrupted save left, then
/// saves or deletes an unfinished episode, and says what it did.
pub fn open_for_recording(out: &Path, unfinished: Unfinished) -> anyhow::Result<Writer> {
    let (mut writer, repair) = Writer::open(out)?;
    if !repair.is_empty() {
        eprintln!("{}: {repair}", out.display());
    }
    if let Some(recovery) = recover_journal(&mut writer, unfinished)? {
        eprintln!("{recovery}");
    }
    Ok(writer)
}

pub fn record(o: RecordArgs) -> anyhow::Result<()> {
    if o.episodes == 0 {
        bail!("--episodes must be at least 1");
    }
    if !o.erase_last.is_finite() || o.erase_last < 0.0 {
        bail!("--erase-last {}: must be a non-negative number of seconds", o.erase_last);
    }
    let (config, _) = Config::load(o.config.as_deref())?;
    let assists = o.assists.apply(config.assists)?;
    let driver = make_driver(o.driver, &config, assists, o.keys.as_deref(), o.model.as_deref(), o.recovery_model.as_deref(), o.split)?;

    let writer = open_for_recording(&o.out, if o.discard_unfinished { Unfinished::Discard } else { Unfinished::Keep })?;
    let dataset = writer.dataset();
    let episodes_before = dataset.episodes.len();
    let streams = crate::telemetry::Streams::open(&o.rerun)?;
    let telemetry = (!streams.is_empty()).then(|| -> anyhow::Result<Telemetry> {
        let name = o.out.file_name().map_or_else(|| "recording".to_string(), |n| n.to_string_lossy().into_owned());
        Ok(Telemetry::new(streams, &name, dataset.episodes.len() as u64, dataset.class_histogram()?, crate::drive::session::frames_in(o.erase_last)))
    });
    let telemetry = telemetry.transpose()?;
    let recorder = Recorder::new(writer, Some(o.driver.name()), o.erase_last)?;
    let realtime = match (o.realtime, o.no_realtime) {
        (true, _) => true,
        (_, true) => false,
        _ => matches!(o.driver, DriverKind::Keyboard | DriverKind::Gamepad),
    };
    let pacing = if realtime { Pacing::RealTime } else { Pacing::AsFastAsPossible };
    let seeds = o.seed.map_or(Seeds::Random, Seeds::From);
    let env = new_env(EnvConfig::default(), o.render);
    // The telemetry is shared with the session so it can be finished (flushed) afterwards.
    let telemetry = telemetry.map(|t| std::rc::Rc::new(std::cell::RefCell::new(t)));
    let mut sinks: Vec<Box<dyn Sink>> = vec![Box::new(recorder)];
    if let Some(t) = &telemetry {
        sinks.push(Box::new(SharedSink(t.clone())));
    }
    let mut session = Session::new(env, driver, sinks, pacing, seeds);
    if let Some(max) = o.max_steps {
        session.max_steps = max;
    }
    // A person with a pad starts when ready, not 1000 idle frames later.
    session.paused = o.driver == DriverKind::Gamepad;

    let limit = u64::from(o.max_steps.unwrap_or(crate::sim::consts::MAX_EPISODE_STEPS).min(crate::sim::consts::MAX_EPISODE_STEPS));
    let bar = ProgressBar::new(o.episodes as u64 * limit);
    bar.set_style(
        ProgressStyle::with_template("{spinner} episode {msg} [{bar:30}] {pos}/{len} frames, {per_sec}, eta {eta}")
            .map_or_else(|_| ProgressStyle::default_bar(), |s| s.progress_chars("=> ")),
    );
    let mut kept = 0usize;
    let total = o.episodes;
    let ended = session.run(o.episodes, |session, tick| {
        match tick {
            Tick::Stepped | Tick::Ended(_) => bar.inc(1),
            Tick::Paused | Tick::Crashed => {}
        }
        if let Tick::Ended(end) = tick {
            if end.ending.keep() {
                kept += 1;
                // An episode shorter than the step limit gives its unused frames back.
                bar.set_length(bar.length().unwrap_or(0).saturating_sub(limit - u64::from(end.frames).min(limit)));
            }
            let line = format!("seed {}: {:?}, {} frames, score {:.1}", end.seed, end.ending, end.frames, end.score);
            if bar.is_hidden() { eprintln!("{line}") } else { bar.println(line) }
        }
        let seed = session.open_episode().map_or(String::from("-"), |(s, _)| s.to_string());
        bar.set_message(format!("{}/{total} (seed {seed})", (kept + 1).min(total)));
    });
    bar.finish_and_clear();
    let ended = ended?;
    drop(session.finish()?);
    let rrd = match telemetry.and_then(|t| std::rc::Rc::try_unwrap(t).ok()) {
        Some(t) => t.into_inner().finish()?,
        None => None,
    };
    let dataset = Dataset::open(&o.out)?;
    let saved = dataset.episodes.len() - episodes_before;
    if saved < ended.len() {
        eprintln!("{} episode(s) were shorter than --erase-last {} s and left nothing to save", ended.len() - saved, o.erase_last);
    }
    let summary = serde_json::json!({
        "out": o.out,
        "episodes_recorded": saved,
        "dataset_episodes": dataset.episodes.len(),
        "dataset_frames": dataset.total_frames(),
        "scores": ended.iter().map(|e| e.score).collect::<Vec<_>>(),
    });
    if let Some(rrd) = &rrd {
        eprintln!("wrote {} (open it with `rerun {}`)", rrd.display(), rrd.display());
    }
    if o.json {
        println!("{summary}");
    } else {
        println!(
            "recorded {} episode(s) into {} ({} episodes, {} frames in all); inspect with `pitlane dataset info {}`",
            saved,
            o.out.display(),
            dataset.episodes.len(),
            dataset.total_frames(),
            o.out.display()
        );
    }
    Ok(())
}
