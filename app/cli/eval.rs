//! `pitlane eval`: headless evaluation of the autopilot or a scripted expert, by protocol.

use crate::drive::Driver;
use crate::drive::autopilot::Autopilot;
use crate::drive::config::Config;
use crate::drive::eval::{self, EvalReport};
use crate::drive::expert::{ClassExpert, Expert};
use crate::drive::session::{SharedSink, Sink};
use crate::drive::takeover::Scenario;
use crate::render::ObsMode;
use crate::telemetry::RerunTarget;
use crate::telemetry::sink::Telemetry;
use anyhow::bail;
use indicatif::{ProgressBar, ProgressStyle};
use std::cell::RefCell;
use std::path::PathBuf;
use std::rc::Rc;

use super::driver::DriverKind;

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

use crate::learn::policy::{load_policy, load_recovery_policy};

// The arguments of `pitlane eval`.
#[derive(clap::Args)]
pub struct EvalArgs {
    /// Who drives: the autopilot (a trained model, the default), or a scripted expert.
    #[arg(long, value_enum, default_value_t = super::driver::DriverKind::Autopilot)]
    pub driver: super::driver::DriverKind,
    /// Checkpoint of the autopilot (default: the bundled assets/models/mynet-fast.safetensors).
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// The model that drives after a person hands the car back, until the car is back on the
    /// road (default: the bundled assets/models/mynet-recovery.safetensors; `none`: --model
    /// drives on).
    #[arg(long, value_name = "MODEL|none")]
    pub recovery_model: Option<PathBuf>,
    /// `gymnasium`: seeds 0..N, 1000 steps; `paper`: the paper's ten seeds, 600 steps.
    #[arg(long, value_enum, default_value_t = super::eval::Protocol::Gymnasium)]
    pub protocol: super::eval::Protocol,
    /// Episodes (the first N seeds; default 100, or all of --seeds / the paper's ten).
    #[arg(long)]
    pub episodes: Option<usize>,
    /// Seeds START..END (END exclusive); default 0..N.
    #[arg(long)]
    pub seeds: Option<String>,
    /// Step limit of an episode (default: the protocol's).
    #[arg(long)]
    pub steps: Option<u32>,
    /// How the autopilot's observation is drawn (as in `record`; the scripted experts need none).
    #[arg(long, value_parser = crate::cli::values::obs_mode(), default_value = "fast")]
    pub render: crate::render::ObsMode,
    /// Stream every episode to Rerun (then episodes run one after another).
    #[arg(long, value_name = "TARGET")]
    pub rerun: Vec<crate::telemetry::RerunTarget>,
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Print {"mean", "std", "episodes": [{"seed", "score", "steps", "tiles", "lap_finished"}]}.
    #[arg(long)]
    pub json: bool,
    /// A scripted person takes over in every episode and hands back: `all`, or some of
    /// brake-to-stop, swerve, park-offroad, spin, late-brake (comma-separated). Reports the
    /// recovery per scenario; episodes last 1500 steps unless --steps.
    #[arg(long, value_name = "SCENARIOS")]
    pub takeover: Option<String>,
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
        Protocol::Gymnasium => crate::sim::consts::MAX_EPISODE_STEPS,
        Protocol::Paper => PAPER_STEPS,
    });
    if steps == 0 {
        bail!("--steps must be at least 1");
    }
    Ok((all[..n].to_vec(), steps))
}

pub fn eval_cmd(o: EvalArgs) -> anyhow::Result<()> {
    let scenarios = o.takeover.as_deref().map(Scenario::parse_list).transpose()?;
    if scenarios.is_some() && o.protocol == Protocol::Paper {
        bail!("--takeover runs the Gymnasium protocol's seeds with longer episodes: drop --protocol paper");
    }
    let steps = match (&scenarios, o.steps) {
        (Some(_), None) => Some(eval::TAKEOVER_STEPS),
        (_, steps) => steps,
    };
    let (seeds, steps) = eval_plan(o.protocol, o.episodes, o.seeds.as_deref(), steps)?;
    let (config, _) = Config::load(o.config.as_deref())?;
    let policy = match o.driver {
        DriverKind::Autopilot => Some(std::sync::Arc::new(load_policy(o.model.as_deref())?)),
        _ if o.recovery_model.is_some() => bail!("--recovery-model is for --driver autopilot (the default)"),
        DriverKind::Expert | DriverKind::ExpertClasses if o.model.is_some() => bail!("--model is for --driver autopilot (the default); the expert needs none"),
        DriverKind::Expert | DriverKind::ExpertClasses => None,
        DriverKind::Keyboard | DriverKind::Gamepad => {
            bail!("--driver {} cannot be evaluated headless: a person drives it; evaluate the autopilot (the default) or --driver expert", o.driver.name())
        }
    };
    // Only the scripted person of --takeover hands back.
    let recovery = match &policy {
        Some(_) => load_recovery_policy(o.recovery_model.as_deref(), scenarios.is_some())?,
        None => None,
    };
    // The scripted experts read the track, not the picture: no need to render for them.
    let obs = if policy.is_some() { o.render } else { ObsMode::Off };
    let make = || -> Box<dyn Driver> {
        match (&policy, o.driver) {
            (Some(p), _) => Box::new(Autopilot::new(p.clone()).with_recovery(recovery.clone())),
            (None, DriverKind::ExpertClasses) => Box::new(ClassExpert(Expert::new(config.expert))),
            (None, _) => Box::new(Expert::new(config.expert)),
        }
    };
    let what = match &policy {
        Some(p) => match &recovery {
            Some(r) => format!("autopilot {} (after a hand-back {})", p.path.display(), r.path.display()),
            None => format!("autopilot {}", p.path.display()),
        },
        None => format!("--driver {}", o.driver.name()),
    };
    if let Some(scenarios) = scenarios {
        return takeover_cmd(&o, &what, &scenarios, &seeds, steps, obs, make);
    }
    if !o.json {
        eprintln!("evaluating {what}: {} episode(s), {steps} steps each ({:?} protocol)", seeds.len(), o.protocol);
    }
    let report = if o.rerun.is_empty() {
        with_progress(seeds.len(), "episodes", |done| eval::evaluate(&seeds, steps, obs, make, done))?
    } else {
        EvalReport::new(streamed(&o.rerun, "eval", &seeds, |seed, sink| eval::episode_with(make(), seed, steps, obs, vec![sink]))?)
    };
    print_report(&report, o.protocol, o.json)
}

/// `pitlane eval --takeover`: every scenario over every seed, then the table.
fn takeover_cmd(
    o: &EvalArgs,
    what: &str,
    scenarios: &[Scenario],
    seeds: &[u64],
    steps: u32,
    obs: ObsMode,
    make: impl Fn() -> Box<dyn Driver> + Sync,
) -> anyhow::Result<()> {
    if !o.json {
        eprintln!("take-overs of {what}: {} scenario(s) × {} episode(s), {steps} steps each", scenarios.len(), seeds.len());
    }
    let mut reports = Vec::new();
    for &scenario in scenarios {
        let report = if o.rerun.is_empty() {
            with_progress(seeds.len(), &format!("{} episodes", scenario.name()), |done| eval::evaluate_takeover(scenario, seeds, steps, obs, &make, done))?
        } else {
            let name = format!("takeover-{}", scenario.name());
            let episodes = streamed(&o.rerun, &name, seeds, |seed, sink| eval::takeover_episode_with(make(), scenario, seed, steps, obs, vec![sink]))?;
            eval::TakeoverReport::new(scenario, episodes)
        };
        reports.push(report);
    }
    if o.json {
        println!("{}", serde_json::to_string(&serde_json::json!({ "driver": what, "steps": steps, "scenarios": reports }))?);
        return Ok(());
    }
    print!("{}", takeover_table(&reports));
    Ok(())
}

/// The per-scenario table of `pitlane eval --takeover`, with the seeds that did not recover.
pub fn takeover_table(reports: &[eval::TakeoverReport]) -> String {
    let mut out = format!(
        "{:<14} {:>8} {:>11} {:>15} {:>9} {:>21} {:>15} {:>5}\n",
        "scenario", "episodes", "handed back", "recovered", "wrong way", "back on road med/p90", "score", "laps"
    );
    let seconds = |s: Option<f64>| s.map_or("–".to_string(), |s| format!("{s:.1}"));
    for r in reports {
        out.push_str(&format!(
            "{:<14} {:>8} {:>11} {:>15} {:>9} {:>21} {:>15} {:>5}\n",
            r.scenario.name(),
            r.episodes.len(),
            r.handed_back,
            format!("{} ({:.0}%)", r.recovered, 100.0 * r.recovery_rate),
            r.wrong_way,
            format!("{} / {} s", seconds(r.recover_seconds_median), seconds(r.recover_seconds_p90)),
            format!("{:.1} ± {:.1}", r.mean, r.std),
            r.laps_finished
        ));
    }
    for r in reports {
        let failed: Vec<String> = r.episodes.iter().filter(|e| !e.outcome.recovered).map(|e| e.score.seed.to_string()).collect();
        if !failed.is_empty() {
            let shown = failed.iter().take(20).cloned().collect::<Vec<_>>().join(" ");
            let more = if failed.len() > 20 { format!(" and {} more", failed.len() - 20) } else { String::new() };
            out.push_str(&format!("not recovered in {}: seeds {shown}{more}\n", r.scenario.name()));
        }
    }
    out
}

/// `run` (the episodes in parallel) behind a progress bar that `done` advances by one episode.
fn with_progress<T>(episodes: usize, what: &str, run: impl FnOnce(&(dyn Fn() + Sync)) -> anyhow::Result<T>) -> anyhow::Result<T> {
    let bar = progress_bar(episodes as u64, what);
    let result = run(&|| bar.inc(1));
    bar.finish_and_clear();
    result
}

/// One episode per seed, one after another, each streamed into the one Rerun recording `name`
/// (a stream needs every episode whole and in order); says where an .rrd file went.
fn streamed<T>(targets: &[RerunTarget], name: &str, seeds: &[u64], mut episode: impl FnMut(u64, Box<dyn Sink>) -> anyhow::Result<T>) -> anyhow::Result<Vec<T>> {
    let streams = crate::telemetry::Streams::open(targets)?;
    let telemetry = Rc::new(RefCell::new(Telemetry::new(streams, name, 0, Default::default(), 0)));
    let episodes = seeds.iter().map(|&seed| episode(seed, Box::new(SharedSink(telemetry.clone())))).collect::<anyhow::Result<Vec<_>>>()?;
    let rrd = Rc::try_unwrap(telemetry).ok().map(|t| t.into_inner().finish()).transpose()?.flatten();
    if let Some(rrd) = rrd {
        eprintln!("wrote {} (open it with `rerun {}`)", rrd.display(), rrd.display());
    }
    Ok(episodes)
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
