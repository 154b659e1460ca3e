//! `pitlane record` and `pitlane eval`: the drive loop, headless.

use crate::data::lerobot::{Dataset, Writer, recover_journal};
use crate::drive::Driver;
use crate::drive::assists::AssistSettings;
use crate::drive::autopilot::{Autopilot, Split};
use crate::drive::config::Config;
use crate::drive::eval::{self, EvalReport};
use crate::drive::expert::{ClassExpert, Expert};
use crate::drive::record::Recorder;
use crate::drive::session::{Pacing, Seeds, Session, SharedSink, Sink, Tick};
use crate::drive::teleop::{Input, KeyScript, Teleop};
use crate::render::{ObsMode, new_env};
use crate::sim::EnvConfig;
use crate::telemetry::sink::Telemetry;
use anyhow::{Context, bail};
use indicatif::{ProgressBar, ProgressStyle};
use std::path::{Path, PathBuf};

/// Who drives a recording or an evaluation.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum DriverKind {
    /// The scripted, track-reading expert.
    Expert,
    /// The scripted expert driving with the 7 action classes only (what a cloned policy can
    /// do; DAgger's labeller).
    ExpertClasses,
    /// A person on the keyboard (headless: replays `--keys`).
    Keyboard,
    /// A person with a gamepad (gilrs).
    Gamepad,
    /// A trained policy (`--model`, default the bundled one); a person may take over with
    /// `--keys` or `--takeover gamepad`.
    Autopilot,
}

impl DriverKind {
    fn name(self) -> &'static str {
        match self {
            DriverKind::Expert => "expert",
            DriverKind::ExpertClasses => "expert-classes",
            DriverKind::Keyboard => "keyboard",
            DriverKind::Gamepad => "gamepad",
            DriverKind::Autopilot => "autopilot",
        }
    }
}

/// Assist flags that override `pitlane.toml`.
#[derive(Clone, Debug, Default, clap::Args)]
pub struct AssistFlags {
    /// Switch every assist off (raw input reaches the car).
    #[arg(long)]
    pub no_assists: bool,
    /// Brake boost gain (brake × gain, clamped to 1).
    #[arg(long)]
    pub brake_gain: Option<f64>,
    /// Cut gas while |steer| is above this.
    #[arg(long)]
    pub gas_cut_threshold: Option<f64>,
    /// Steering speed towards the input, full range per second.
    #[arg(long)]
    pub steer_rate: Option<f64>,
    /// Throttle rise per second.
    #[arg(long)]
    pub throttle_rate: Option<f64>,
}

impl AssistFlags {
    pub fn apply(&self, mut a: AssistSettings) -> anyhow::Result<AssistSettings> {
        let flags = [
            ("--brake-gain", "assists.brake_boost.gain", self.brake_gain),
            ("--gas-cut-threshold", "assists.gas_cut.steer_threshold", self.gas_cut_threshold),
            ("--steer-rate", "assists.steering.rate", self.steer_rate),
            ("--throttle-rate", "assists.throttle.rate", self.throttle_rate),
        ];
        for (flag, key, value) in flags {
            if let Some(v) = value {
                crate::drive::config::check_setting(key, v).map_err(|err| anyhow::anyhow!("{flag} {v}: {err}"))?;
            }
        }
        if self.no_assists {
            a.brake_boost.enabled = false;
            a.gas_cut.enabled = false;
            a.steering.enabled = false;
            a.throttle.enabled = false;
        }
        if let Some(v) = self.brake_gain {
            a.brake_boost = crate::drive::assists::BrakeBoost { enabled: true, gain: v };
        }
        if let Some(v) = self.gas_cut_threshold {
            a.gas_cut = crate::drive::assists::GasCut { enabled: true, steer_threshold: v };
        }
        if let Some(v) = self.steer_rate {
            a.steering.enabled = true;
            a.steering.rate = v;
        }
        if let Some(v) = self.throttle_rate {
            a.throttle = crate::drive::assists::ThrottleRate { enabled: true, rate: v };
        }
        Ok(a)
    }
}

pub struct RecordOptions {
    pub driver: DriverKind,
    pub model: Option<PathBuf>,
    pub split: Split,
    pub episodes: usize,
    pub seed: Option<u64>,
    pub out: PathBuf,
    pub realtime: Option<bool>,
    pub erase_last: f64,
    pub keys: Option<PathBuf>,
    pub config: Option<PathBuf>,
    pub assists: AssistFlags,
    pub discard_unfinished: bool,
    pub render: ObsMode,
    pub max_steps: Option<u32>,
    pub rerun: Vec<crate::telemetry::RerunTarget>,
    pub json: bool,
}

fn key_script_teleop(keys: &Path, config: &Config, assists: AssistSettings) -> anyhow::Result<Teleop> {
    let text = std::fs::read_to_string(keys).with_context(|| format!("cannot read the key script {}", keys.display()))?;
    let script = KeyScript::parse(&text).with_context(|| format!("in {}", keys.display()))?;
    let input = Input::KeyScript { keyboard: crate::drive::teleop::Keyboard::new(config.record.erase_seconds), script, step: 0 };
    Ok(Teleop::new(input, assists))
}

fn make_driver(
    kind: DriverKind,
    config: &Config,
    assists: AssistSettings,
    keys: Option<&Path>,
    model: Option<&Path>,
    split: Split,
) -> anyhow::Result<Box<dyn Driver>> {
    if model.is_some() && kind != DriverKind::Autopilot {
        bail!("--model is for --driver autopilot");
    }
    Ok(match kind {
        DriverKind::Autopilot => {
            let policy = std::sync::Arc::new(load_policy(model)?);
            match keys {
                // The key script is the person beside the autopilot: its keys take over.
                Some(keys) => Box::new(Autopilot::with_person(policy, key_script_teleop(keys, config, assists)?, split)),
                None => Box::new(Autopilot::new(policy)),
            }
        }
        DriverKind::Expert => Box::new(Expert::new(config.expert)),
        DriverKind::ExpertClasses => Box::new(ClassExpert(Expert::new(config.expert))),
        DriverKind::Keyboard => {
            let Some(keys) = keys else {
                bail!(
                    "--driver keyboard needs key-up events, which a terminal cannot give: pass --keys FILE (a key script, see docs/recording.md) or drive in the window app"
                );
            };
            Box::new(key_script_teleop(keys, config, assists)?)
        }
        DriverKind::Gamepad => {
            let input = Input::gamepad(config.gamepad, config.record.erase_seconds)?;
            if let Input::Gamepad { pads, .. } = &input
                && pads.connected() == 0
            {
                eprintln!("no gamepad is connected yet: plug one in (pads are picked up while recording)");
            }
            eprintln!(
                "gamepad: left stick/d-pad steer, RT gas, LT brake; A save, B discard, Y re-record, X erase last seconds, Start pause/resume. Ctrl-C stops: the open episode stays in the journal."
            );
            eprintln!("paused: press Start to drive");
            Box::new(Teleop::new(input, assists))
        }
    })
}

/// Opens `out` for recording (one writer at a time): repairs what an interrupted save left, then
/// recovers (or, with `discard`, deletes) an unfinished episode, and says what it did.
pub fn open_for_recording(out: &Path, discard: bool) -> anyhow::Result<Writer> {
    let (mut writer, repair) = Writer::open(out)?;
    if !repair.is_empty() {
        eprintln!("{}: {repair}", out.display());
    }
    if let Some(recovery) = recover_journal(&mut writer, !discard)? {
        eprintln!("{recovery}");
    }
    Ok(writer)
}

pub fn record(o: RecordOptions) -> anyhow::Result<()> {
    if o.episodes == 0 {
        bail!("--episodes must be at least 1");
    }
    if !o.erase_last.is_finite() || o.erase_last < 0.0 {
        bail!("--erase-last {}: must be a non-negative number of seconds", o.erase_last);
    }
    let (config, _) = Config::load(o.config.as_deref())?;
    let assists = o.assists.apply(config.assists)?;
    let driver = make_driver(o.driver, &config, assists, o.keys.as_deref(), o.model.as_deref(), o.split)?;

    let writer = open_for_recording(&o.out, o.discard_unfinished)?;
    let dataset = writer.dataset();
    let episodes_before = dataset.episodes.len();
    let streams = crate::telemetry::Streams::open(&o.rerun)?;
    let telemetry = (!streams.is_empty()).then(|| -> anyhow::Result<Telemetry> {
        let name = o.out.file_name().map_or_else(|| "recording".to_string(), |n| n.to_string_lossy().into_owned());
        Ok(Telemetry::new(streams, &name, dataset.episodes.len() as u64, dataset.class_histogram()?, crate::drive::session::frames_in(o.erase_last)))
    });
    let telemetry = telemetry.transpose()?;
    let recorder = Recorder::new(writer, Some(o.driver.name()), o.erase_last)?;
    let realtime = o.realtime.unwrap_or(matches!(o.driver, DriverKind::Keyboard | DriverKind::Gamepad));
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

    let bar = ProgressBar::new(o.episodes as u64 * 1000);
    bar.set_style(
        ProgressStyle::with_template("{spinner} episode {msg} [{bar:30}] {pos}/{len} frames, {per_sec}, eta {eta}")
            .map_or_else(|_| ProgressStyle::default_bar(), |s| s.progress_chars("=> ")),
    );
    let mut kept = 0usize;
    let total = o.episodes;
    let ended = session.run(o.episodes, |session, tick| {
        match tick {
            Tick::Stepped | Tick::Ended(_) => bar.inc(1),
            Tick::Paused => {}
        }
        if let Tick::Ended(end) = tick {
            if end.ending.keep() {
                kept += 1;
                // An episode shorter than 1000 frames gives its unused frames back.
                bar.set_length(bar.length().unwrap_or(0).saturating_sub(1000 - u64::from(end.frames.min(1000))));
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

pub fn view(dir: &Path, episode: Option<i64>, rerun: &[crate::telemetry::RerunTarget]) -> anyhow::Result<()> {
    let dataset = Dataset::open(dir)?;
    let targets = if rerun.is_empty() { vec![crate::telemetry::RerunTarget::Spawn] } else { rerun.to_vec() };
    let streams = crate::telemetry::Streams::open(&targets)?;
    let viewed = crate::telemetry::view::view(&dataset, episode, &streams)?;
    let rrd = streams.finish()?;
    for v in &viewed {
        println!("episode {}: {} frames, world replayed for {}", v.episode, v.frames, v.replayed);
    }
    if let Some(rrd) = rrd {
        println!("wrote {} (open it with `rerun {}`)", rrd.display(), rrd.display());
    }
    Ok(())
}

/// Parses `A..B` (B exclusive) or a single seed (any u64, `18446744073709551615` too).
pub fn parse_seeds(text: &str) -> anyhow::Result<std::ops::RangeInclusive<u64>> {
    let bad =
        || anyhow::anyhow!("--seeds {text:?} is not a range START..END (END exclusive), e.g. 0..100, or one seed (a whole number from 0 to {})", u64::MAX);
    match text.split_once("..") {
        Some((a, b)) => {
            let (a, b): (u64, u64) = (a.trim().parse().map_err(|_| bad())?, b.trim().parse().map_err(|_| bad())?);
            if b <= a {
                bail!("--seeds {text:?} is empty: END must be larger than START");
            }
            Ok(a..=b - 1)
        }
        None => {
            let a: u64 = text.trim().parse().map_err(|_| bad())?;
            Ok(a..=a)
        }
    }
}

/// How episodes are chosen and cut for `pitlane eval`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, clap::ValueEnum)]
pub enum Protocol {
    /// Seeds 0..N (or --seeds), 1000-step episodes; solved at a mean ≥ 900 over 100 episodes.
    #[default]
    Gymnasium,
    /// The paper's ten fixed seeds, 600 steps each.
    Paper,
}

/// The ten seeds of the paper's evaluation.
pub const PAPER_SEEDS: [u64; 10] = [22597174, 68545857, 75568192, 91140053, 86018367, 49636746, 66759182, 91294619, 84274995, 31531469];
/// Steps of a paper-protocol episode.
pub const PAPER_STEPS: u32 = 600;

pub use crate::learn::policy::{bundled_model, load_policy};

pub struct EvalOptions {
    pub driver: DriverKind,
    pub model: Option<PathBuf>,
    pub episodes: Option<usize>,
    pub seeds: Option<String>,
    pub steps: Option<u32>,
    pub protocol: Protocol,
    pub render: ObsMode,
    pub config: Option<PathBuf>,
    pub rerun: Vec<crate::telemetry::RerunTarget>,
    pub json: bool,
}

/// The seeds and step limit of an evaluation.
pub fn eval_plan(protocol: Protocol, episodes: Option<usize>, seeds: Option<&str>, steps: Option<u32>) -> anyhow::Result<(Vec<u64>, u32)> {
    let all: Vec<u64> = match (protocol, seeds) {
        (Protocol::Paper, Some(_)) => bail!("--protocol paper has its own ten seeds: drop --seeds (or use --protocol gymnasium)"),
        (Protocol::Paper, None) => PAPER_SEEDS.to_vec(),
        (Protocol::Gymnasium, Some(s)) => {
            let seeds = parse_seeds(s)?;
            // A range can hold more seeds than there is memory for: take only what is used.
            const MAX_LISTED: usize = 1_000_000;
            let wanted = episodes.unwrap_or(MAX_LISTED + 1).min(MAX_LISTED + 1);
            let all: Vec<u64> = seeds.take(wanted).collect();
            if all.len() > MAX_LISTED {
                bail!("--seeds {s:?} holds more than {MAX_LISTED} seeds: pass --episodes N to evaluate the first N");
            }
            all
        }
        (Protocol::Gymnasium, None) => (0..episodes.unwrap_or(100) as u64).collect(),
    };
    let n = episodes.unwrap_or(all.len());
    if n == 0 {
        bail!("--episodes must be at least 1");
    }
    if n > all.len() {
        bail!("--episodes {n} needs {n} seeds but there are {}", all.len());
    }
    let steps = steps.unwrap_or(match protocol {
        Protocol::Gymnasium => 1000,
        Protocol::Paper => PAPER_STEPS,
    });
    if steps == 0 {
        bail!("--steps must be at least 1");
    }
    Ok((all[..n].to_vec(), steps))
}

pub fn eval_cmd(o: EvalOptions) -> anyhow::Result<()> {
    let (seeds, steps) = eval_plan(o.protocol, o.episodes, o.seeds.as_deref(), o.steps)?;
    let (config, _) = Config::load(o.config.as_deref())?;
    let policy = match o.driver {
        DriverKind::Autopilot => Some(std::sync::Arc::new(load_policy(o.model.as_deref())?)),
        DriverKind::Expert | DriverKind::ExpertClasses if o.model.is_some() => bail!("--model is for --driver autopilot (the default); the expert needs none"),
        DriverKind::Expert | DriverKind::ExpertClasses => None,
        DriverKind::Keyboard | DriverKind::Gamepad => {
            bail!("--driver {} cannot be evaluated headless: a person drives it; evaluate the autopilot (the default) or --driver expert", o.driver.name())
        }
    };
    // The scripted experts read the track, not the picture: no need to render for them.
    let obs = if policy.is_some() { o.render } else { ObsMode::Off };
    let make = || -> Box<dyn Driver> {
        match (&policy, o.driver) {
            (Some(p), _) => Box::new(Autopilot::new(p.clone())),
            (None, DriverKind::ExpertClasses) => Box::new(ClassExpert(Expert::new(config.expert))),
            (None, _) => Box::new(Expert::new(config.expert)),
        }
    };
    let what = match &policy {
        Some(p) => format!("autopilot {}", p.path.display()),
        None => format!("--driver {}", o.driver.name()),
    };
    if !o.json {
        eprintln!("evaluating {what}: {} episode(s), {steps} steps each ({:?} protocol)", seeds.len(), o.protocol);
    }
    let report = if o.rerun.is_empty() {
        let bar = progress_bar(seeds.len() as u64, "episodes");
        let report = eval::evaluate(&seeds, steps, obs, make, &|| bar.inc(1))?;
        bar.finish_and_clear();
        report
    } else {
        // With a stream, episodes run one after another so each recording is whole and in order.
        let streams = crate::telemetry::Streams::open(&o.rerun)?;
        let telemetry = std::rc::Rc::new(std::cell::RefCell::new(Telemetry::new(streams, "eval", 0, Default::default(), 0)));
        let mut episodes = Vec::new();
        for &seed in &seeds {
            episodes.push(eval::episode_with(make(), seed, steps, obs, vec![Box::new(SharedSink(telemetry.clone()))])?);
        }
        let rrd = std::rc::Rc::try_unwrap(telemetry).ok().map(|t| t.into_inner().finish()).transpose()?.flatten();
        if let Some(rrd) = rrd {
            eprintln!("wrote {} (open it with `rerun {}`)", rrd.display(), rrd.display());
        }
        EvalReport::new(episodes)
    };
    print_report(&report, o.protocol, o.json)
}

fn progress_bar(len: u64, what: &str) -> ProgressBar {
    let bar = ProgressBar::new(len);
    bar.set_style(
        ProgressStyle::with_template(&format!("{{spinner}} [{{bar:30}}] {{pos}}/{{len}} {what}, {{per_sec}}, eta {{eta}}"))
            .map_or_else(|_| ProgressStyle::default_bar(), |s| s.progress_chars("=> ")),
    );
    bar
}

fn print_report(report: &EvalReport, protocol: Protocol, json: bool) -> anyhow::Result<()> {
    if json {
        println!("{}", serde_json::to_string(report)?);
        return Ok(());
    }
    println!("{:>10} {:>8} {:>6} {:>9} {:>5}", "seed", "score", "steps", "tiles", "lap");
    for e in &report.episodes {
        println!("{:>10} {:>8.1} {:>6} {:>4}/{:<4} {:>5}", e.seed, e.score, e.steps, e.tiles, e.tiles_total, if e.lap_finished { "yes" } else { "no" });
    }
    println!("mean {:.1} ± {:.1} over {} episodes, {} laps finished", report.mean, report.std, report.episodes.len(), report.laps_finished);
    if protocol == Protocol::Gymnasium && report.episodes.len() >= 100 {
        println!("{} (Gymnasium: solved at a mean ≥ 900 over 100 episodes)", if report.mean >= 900.0 { "solved" } else { "not solved" });
    }
    Ok(())
}
