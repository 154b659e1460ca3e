//! `pitlane dagger`: behaviour cloning from the scripted class expert, then DAgger iterations —
//! the learner drives (mixed with the expert by `beta`), the expert labels every visited state,
//! the data is aggregated and the learner retrained — with the learner's score per iteration.

use super::eval::parse_seeds;
use super::record::open_for_recording;
use super::train::{Verbosity, fit, load};
use crate::data::lerobot::Dataset;
use crate::data::pipeline::PipelineSettings;
use crate::drive::Driver;
use crate::drive::autopilot::Autopilot;
use crate::drive::config::Config;
use crate::drive::dagger::DaggerDriver;
use crate::drive::eval::{self, EvalReport};
use crate::drive::expert::{ClassExpert, Expert};
use crate::drive::record::Recorder;
use crate::drive::session::{Pacing, Seeds, Session, Sink};
use crate::drive::takeover::{Scenario, Takeover};
use crate::learn::nets::NetSpec;
use crate::learn::policy::Policy;
use crate::learn::policy::bundled_model;
use crate::learn::train::{self, TrainSettings};
use crate::render::{ObsMode, new_env};
use crate::sim::EnvConfig;
use anyhow::{Context, bail};
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Who labels the learner's states.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Teacher {
    /// The scripted, track-reading expert, choosing among the 7 classes.
    Scripted,
}

// The arguments of `pitlane dagger`.
#[derive(clap::Args)]
pub struct DaggerArgs {
    /// Who labels the learner's states.
    #[arg(long, value_enum, default_value_t = Teacher::Scripted)]
    pub expert: Teacher,
    /// DAgger iterations after the behaviour-cloning start.
    #[arg(long, default_value_t = 4)]
    pub iterations: usize,
    /// Directory for the datasets, one checkpoint per iteration, dagger.md/json and best.safetensors.
    #[arg(long)]
    pub out: PathBuf,
    /// Expert datasets to start from (default: record --initial-episodes with the class expert).
    #[arg(long)]
    pub data: Vec<PathBuf>,
    #[arg(long, default_value_t = 40)]
    pub initial_episodes: usize,
    /// Rollout episodes per iteration.
    #[arg(long, default_value_t = 10)]
    pub episodes: usize,
    /// The expert drives a step with probability beta^iteration (1: always; 0: the learner alone).
    #[arg(long, default_value_t = 0.5)]
    pub beta: f64,
    /// Epochs of the behaviour-cloning start.
    #[arg(long, default_value_t = 6)]
    pub epochs: usize,
    /// Epochs of each retraining (from the previous weights, on all the data).
    #[arg(long, default_value_t = 2)]
    pub iteration_epochs: usize,
    #[arg(long, default_value_t = 3e-4)]
    pub lr: f64,
    #[arg(long, default_value_t = 64)]
    pub batch: usize,
    /// Training copies per sample (flip + shift).
    #[arg(long, default_value_t = 2)]
    pub augment: usize,
    #[arg(long, value_enum, default_value_t = crate::learn::nets::Arch::Mynet)]
    pub arch: crate::learn::nets::Arch,
    #[arg(long, value_enum, default_value_t = crate::learn::nets::InputMode::Rgb)]
    pub input: crate::learn::nets::InputMode,
    /// Seeds the learner is scored on after each iteration (Gymnasium protocol).
    #[arg(long, default_value = "2000..2100")]
    pub eval_seeds: String,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// A scripted person takes over in every rollout, and in --initial-episodes more episodes
    /// of the expert, so that the expert labels the states a person leaves the car in: `all`,
    /// or some of the scenarios of `pitlane eval --takeover` (comma-separated).
    #[arg(long, value_name = "SCENARIOS")]
    pub takeover: Option<String>,
    /// Seeds each learner's recovery is scored on, per scenario (with --takeover).
    #[arg(long, default_value = "2000..2020")]
    pub takeover_eval_seeds: String,
    /// Start from this learner (the bundled model, say) instead of behaviour cloning: iteration
    /// 0 only scores it, and iteration 1 retrains it on the data.
    #[arg(long, value_name = "CHECKPOINT")]
    pub start: Option<PathBuf>,
}

#[derive(Clone, Debug, Serialize)]
pub struct IterationReport {
    pub iteration: usize,
    /// Share of steps the expert drove in this iteration's rollouts (0 for the behaviour-cloning
    /// start, where the expert drove everything and nothing was mixed).
    pub beta: f64,
    pub rollout_episodes: usize,
    pub frames_total: usize,
    pub validation_accuracy: Option<f64>,
    pub model: String,
    pub eval: EvalSummary,
    /// With --takeover: the recovery rate per scenario on the take-over seeds.
    pub recovery: Vec<(Scenario, f64)>,
}

impl IterationReport {
    /// The mean recovery rate over the scenarios (0 without take-overs).
    fn mean_recovery(&self) -> f64 {
        self.recovery.iter().map(|r| r.1).sum::<f64>() / self.recovery.len().max(1) as f64
    }
}

/// The learner to keep: the best recovery among those within 10 points of the best clean score
/// (so recovery is never bought with the clean lap), then the best clean score.
fn best_learner(reports: &[IterationReport]) -> Option<&IterationReport> {
    let top = reports.iter().map(|r| r.eval.mean).fold(f64::NEG_INFINITY, f64::max);
    reports
        .iter()
        .filter(|r| r.eval.mean >= top - 10.0)
        .max_by(|a, b| a.mean_recovery().total_cmp(&b.mean_recovery()).then(a.eval.mean.total_cmp(&b.eval.mean)))
}

#[derive(Clone, Debug, Serialize)]
pub struct EvalSummary {
    pub mean: f64,
    pub std: f64,
    pub laps_finished: usize,
    pub episodes: usize,
}

impl From<&EvalReport> for EvalSummary {
    fn from(r: &EvalReport) -> Self {
        EvalSummary { mean: r.mean, std: r.std, laps_finished: r.laps_finished, episodes: r.episodes.len() }
    }
}

/// Seeds of the rollouts of iteration `i` (away from the evaluation ranges 0..100 and the
/// paper's eight-digit seeds).
fn rollout_seed(i: usize) -> u64 {
    3000 + 1000 * i as u64
}

/// The pipeline the bundled autopilot is trained with: every frame (the zoom-in too: the
/// autopilot drives it), no Accelerate dropped (the balancing is for the paper's charts; a
/// driver needs the true prior), flip + shift augmentation.
pub fn autopilot_pipeline(augment: usize, seed: u64) -> PipelineSettings {
    PipelineSettings { skip_first: 0, accelerate_drop: 0.0, augment_copies: augment, validation_fraction: 0.1, seed, ..PipelineSettings::default() }
}

/// Drives `episodes` episodes from `first_seed` into `dataset`; with `takeover`, the person of
/// one of those scenarios (by seed) takes over in each, and episodes last [`eval::TAKEOVER_STEPS`].
fn record_rollouts(driver: Box<dyn Driver>, name: &str, dataset: &Path, episodes: usize, first_seed: u64, takeover: Option<&[Scenario]>) -> anyhow::Result<()> {
    let writer = open_for_recording(dataset, crate::data::lerobot::Unfinished::Keep)?;
    let recorder = Recorder::new(writer, Some(name), 0.0)?;
    let (driver, config): (Box<dyn Driver>, _) = match takeover {
        Some(scenarios) => {
            (Box::new(Takeover::new(driver, scenarios.to_vec())), EnvConfig { max_episode_steps: Some(eval::TAKEOVER_STEPS), ..EnvConfig::default() })
        }
        None => (driver, EnvConfig::default()),
    };
    let env = new_env(config, ObsMode::Fast);
    let sinks: Vec<Box<dyn Sink>> = vec![Box::new(recorder)];
    let mut session = Session::new(env, driver, sinks, Pacing::AsFastAsPossible, Seeds::From(first_seed));
    session.run(episodes, |_, _| {})?;
    drop(session.finish()?);
    Ok(())
}

pub fn dagger(o: DaggerArgs) -> anyhow::Result<()> {
    let Teacher::Scripted = o.expert;
    if o.episodes == 0 || o.epochs == 0 || o.iteration_epochs == 0 {
        bail!("--episodes, --epochs and --iteration-epochs must be at least 1");
    }
    if !(0.0..=1.0).contains(&o.beta) {
        bail!("--beta {} must be within 0..=1 (the expert's share of the driving, decaying as beta^iteration)", o.beta);
    }
    // Checked before the first rollout is driven.
    autopilot_pipeline(o.augment, o.seed).validate()?;
    let eval_seeds: Vec<u64> = parse_seeds(&o.eval_seeds)?.take(1_000_001).collect();
    if eval_seeds.len() > 1_000_000 {
        bail!("--eval-seeds {:?} holds more than a million seeds: evaluate on fewer", o.eval_seeds);
    }
    let takeover = o.takeover.as_deref().map(Scenario::parse_list).transpose()?;
    let takeover_seeds: Vec<u64> = parse_seeds(&o.takeover_eval_seeds)?.take(100_001).collect();
    if takeover_seeds.len() > 100_000 {
        bail!("--takeover-eval-seeds {:?} holds more than 100,000 seeds: score recovery on fewer", o.takeover_eval_seeds);
    }
    let (config, _) = Config::load(o.config.as_deref())?;
    std::fs::create_dir_all(&o.out).with_context(|| format!("cannot create {}", o.out.display()))?;
    let rollouts = o.out.join("data");

    let mut data = o.data.clone();
    if data.is_empty() {
        let initial = o.out.join("expert");
        if !initial.join("meta/info.json").exists() {
            eprintln!("recording {} episodes of the class expert into {}", o.initial_episodes, initial.display());
            record_rollouts(Box::new(ClassExpert(Expert::new(config.expert))), "expert-classes", &initial, o.initial_episodes, 1000, None)?;
        }
        data.push(initial);
        if let Some(scenarios) = &takeover {
            // The expert's own recoveries: a person takes over, the expert drives on, and every
            // frame (the person's too) is labelled with the expert's class.
            let recoveries = o.out.join("expert-takeover");
            if !recoveries.join("meta/info.json").exists() {
                eprintln!("recording {} episodes of the class expert with take-overs into {}", o.initial_episodes, recoveries.display());
                let expert = Box::new(ClassExpert(Expert::new(config.expert)));
                record_rollouts(expert, "expert-takeover", &recoveries, o.initial_episodes, 1500, Some(scenarios))?;
            }
            data.push(recoveries);
        }
    }

    let spec = NetSpec { arch: o.arch, input: o.input, sensors: true };
    let pipeline = autopilot_pipeline(o.augment, o.seed);
    let mut reports: Vec<IterationReport> = Vec::new();
    let mut previous: Option<PathBuf> = None;
    for i in 0..=o.iterations {
        let beta = if i == 0 { 0.0 } else { o.beta.powi(i as i32) };
        if i > 0 {
            let Some(learner) = &previous else { bail!("no learner to roll out") };
            let policy = Arc::new(Policy::load(learner)?);
            eprintln!("iteration {i}: {} rollouts, the expert drives {:.0}% of the steps", o.episodes, 100.0 * beta);
            let driver = DaggerDriver::new(policy, Expert::new(config.expert), beta, o.seed.wrapping_add(i as u64));
            record_rollouts(Box::new(driver), &format!("dagger-{i}"), &rollouts, o.episodes, rollout_seed(i), takeover.as_deref())?;
            if !data.contains(&rollouts) {
                data.push(rollouts.clone());
            }
        }
        let out = o.out.join(format!("iter-{i}.safetensors"));
        if let (0, Some(start)) = (i, &o.start) {
            // Iteration 0 is the learner we start from, scored as it is.
            std::fs::copy(start, &out).with_context(|| format!("cannot copy --start {} to {}", start.display(), out.display()))?;
        }
        let t = TrainSettings {
            spec,
            epochs: if i == 0 { o.epochs } else { o.iteration_epochs },
            batch: o.batch,
            lr: o.lr,
            seed: o.seed.wrapping_add(i as u64),
            pipeline,
            resume: previous.clone(),
            out: out.clone(),
            dataset_fingerprint: train::fingerprint(&data)?,
            datasets: data.iter().map(|d| d.display().to_string()).collect(),
            time_budget: None,
        };
        let epochs = if i == 0 && o.start.is_some() { Vec::new() } else { fit(&load(&data)?, &t, &[], Verbosity::Quiet)? };
        let best = epochs.iter().rfind(|r| r.saved);
        let frames_total = data.iter().map(|d| Dataset::open(d).map(|ds| ds.total_frames() as usize)).sum::<Result<usize, _>>()?;
        let policy = Arc::new(Policy::load(&out)?);
        let report = eval::evaluate(&eval_seeds, crate::sim::consts::MAX_EPISODE_STEPS, ObsMode::Fast, || Box::new(Autopilot::new(policy.clone())), &|| {})?;
        let mut recovery = Vec::new();
        for &scenario in takeover.as_deref().unwrap_or_default() {
            let make = || -> Box<dyn Driver> { Box::new(Autopilot::new(policy.clone())) };
            let r = eval::evaluate_takeover(scenario, &takeover_seeds, eval::TAKEOVER_STEPS, ObsMode::Fast, make, &|| {})?;
            recovery.push((scenario, r.recovery_rate));
        }
        let it = IterationReport {
            iteration: i,
            beta,
            rollout_episodes: if i == 0 { 0 } else { o.episodes },
            frames_total,
            validation_accuracy: best.and_then(|b| b.validation_accuracy),
            model: out.display().to_string(),
            eval: EvalSummary::from(&report),
            recovery,
        };
        println!(
            "iteration {i}: {} frames, validation accuracy {}, score {:.1} ± {:.1} over {} seeds ({} laps)",
            it.frames_total,
            it.validation_accuracy.map_or("n/a".into(), |a| format!("{:.1}%", 100.0 * a)),
            it.eval.mean,
            it.eval.std,
            it.eval.episodes,
            it.eval.laps_finished
        );
        if !it.recovery.is_empty() {
            let rates: Vec<String> = it.recovery.iter().map(|(s, r)| format!("{} {:.0}%", s.name(), 100.0 * r)).collect();
            println!("iteration {i}: recovery on seeds {}: {}", o.takeover_eval_seeds, rates.join(", "));
        }
        reports.push(it);
        write_report(&o.out, &reports, &o.eval_seeds, &o.takeover_eval_seeds)?;
        previous = Some(out);
    }
    let best = best_learner(&reports).map(|r| PathBuf::from(&r.model));
    if let Some(best) = best {
        let to = o.out.join("best.safetensors");
        std::fs::copy(&best, &to).with_context(|| format!("cannot copy {} to {}", best.display(), to.display()))?;
        println!("best learner: {} (copied to {}); ship it with `cp {} {}`", best.display(), to.display(), to.display(), bundled_model().display());
    }
    Ok(())
}

fn write_report(out: &Path, reports: &[IterationReport], eval_seeds: &str, takeover_seeds: &str) -> anyhow::Result<()> {
    let json = out.join("dagger.json");
    crate::data::files::write_atomic(&json, serde_json::to_string_pretty(reports)?.as_bytes())?;
    let mut md = format!(
        "# DAgger\n\nScore of the learner after each iteration, Gymnasium protocol ({} steps) on seeds {eval_seeds}.\n\n",
        crate::sim::consts::MAX_EPISODE_STEPS
    );
    let scenarios: Vec<Scenario> = reports.first().map(|r| r.recovery.iter().map(|(s, _)| *s).collect()).unwrap_or_default();
    if !scenarios.is_empty() {
        md.push_str(&format!(
            "The scenario columns: the share of take-over episodes ({} steps, seeds {takeover_seeds}) the learner recovered from (`pitlane eval --takeover`).\n\n",
            eval::TAKEOVER_STEPS
        ));
    }
    md.push_str("| iteration | expert share β | frames | validation accuracy | score | laps |");
    for s in &scenarios {
        md.push_str(&format!(" {} |", s.name()));
    }
    md.push_str("\n|---:|---:|---:|---:|---:|---:|");
    md.push_str(&"---:|".repeat(scenarios.len()));
    md.push('\n');
    for r in reports {
        let rates: String = r.recovery.iter().map(|(_, rate)| format!(" {:.0}% |", 100.0 * rate)).collect();
        md.push_str(&format!(
            "| {} | {:.2} | {} | {} | {:.1} ± {:.1} | {}/{} |{rates}\n",
            r.iteration,
            r.beta,
            r.frames_total,
            r.validation_accuracy.map_or("n/a".into(), |a| format!("{:.1}%", 100.0 * a)),
            r.eval.mean,
            r.eval.std,
            r.eval.laps_finished,
            r.eval.episodes
        ));
    }
    crate::data::files::write_atomic(&out.join("dagger.md"), md.as_bytes())?;
    Ok(())
}
