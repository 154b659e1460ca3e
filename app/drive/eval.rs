//! Headless evaluation under the Gymnasium protocol: reset(seed), drive until terminated or
//! truncated (1000 steps, or fewer when asked), score = the summed reward.

use super::Driver;
use super::session::{Ending, Pacing, Seeds, Session, SharedSink, Sink};
use super::takeover::{Judge, Outcome, Scenario, Takeover};
use crate::render::{ObsMode, new_env};
use crate::sim::env::EnvConfig;
use rayon::prelude::*;
use serde::Serialize;

#[derive(Clone, Debug, Serialize)]
pub struct EpisodeScore {
    pub seed: u64,
    pub score: f64,
    pub steps: u32,
    pub tiles: usize,
    /// Of all tiles of the track.
    pub tiles_total: usize,
    pub lap_finished: bool,
}

#[derive(Clone, Debug, Serialize)]
pub struct EvalReport {
    pub mean: f64,
    pub std: f64,
    pub laps_finished: usize,
    pub episodes: Vec<EpisodeScore>,
}

impl EvalReport {
    pub fn new(episodes: Vec<EpisodeScore>) -> EvalReport {
        let n = episodes.len().max(1) as f64;
        let mean = episodes.iter().map(|e| e.score).sum::<f64>() / n;
        // Population std, as numpy's default `np.std`.
        let std = (episodes.iter().map(|e| (e.score - mean).powi(2)).sum::<f64>() / n).sqrt();
        let laps_finished = episodes.iter().filter(|e| e.lap_finished).count();
        EvalReport { mean, std, laps_finished, episodes }
    }
}

/// One episode of `driver` from `reset(seed)`, at most `max_steps` steps, through the drive loop.
pub fn episode(driver: Box<dyn Driver>, seed: u64, max_steps: u32, obs: ObsMode) -> anyhow::Result<EpisodeScore> {
    episode_with(driver, seed, max_steps, obs, Vec::new())
}

/// [`episode`] with sinks watching it (a Rerun stream, a recorder).
pub fn episode_with(driver: Box<dyn Driver>, seed: u64, max_steps: u32, obs: ObsMode, sinks: Vec<Box<dyn Sink>>) -> anyhow::Result<EpisodeScore> {
    episode_in(EnvConfig::default(), driver, seed, max_steps, obs, sinks)
}

fn episode_in(config: EnvConfig, driver: Box<dyn Driver>, seed: u64, max_steps: u32, obs: ObsMode, sinks: Vec<Box<dyn Sink>>) -> anyhow::Result<EpisodeScore> {
    let env = new_env(config, obs);
    let mut session = Session::new(env, driver, sinks, Pacing::AsFastAsPossible, Seeds::From(seed));
    session.max_steps = max_steps;
    let ended = session.run(1, |_, _| {})?;
    let Some(end) = ended.into_iter().next() else {
        anyhow::bail!("the episode of seed {seed} did not end");
    };
    Ok(EpisodeScore {
        seed,
        score: end.score,
        steps: end.frames,
        tiles: end.tiles,
        tiles_total: end.tiles_total,
        lap_finished: end.ending == Ending::LapFinished,
    })
}

/// Every seed in parallel on all cores, each with its own driver from `make_driver`; `done` is
/// called as each episode ends. The report lists the episodes in `seeds` order.
pub fn evaluate(
    seeds: &[u64],
    max_steps: u32,
    obs: ObsMode,
    make_driver: impl Fn() -> Box<dyn Driver> + Sync,
    done: &(dyn Fn() + Sync),
) -> anyhow::Result<EvalReport> {
    let episodes = each_seed(seeds, done, |seed| episode(make_driver(), seed, max_steps, obs))?;
    Ok(EvalReport::new(episodes))
}

/// Steps of a take-over episode: the person's stop and the recovery take time that a clean
/// lap (about 800 steps) does not need, so the env's time limit is raised to this.
pub const TAKEOVER_STEPS: u32 = 1500;

/// One take-over episode: the score and the verdict on the hand-back.
#[derive(Clone, Debug, Serialize)]
pub struct TakeoverEpisode {
    #[serde(flatten)]
    pub score: EpisodeScore,
    #[serde(flatten)]
    pub outcome: Outcome,
}

/// A scenario over many seeds.
#[derive(Clone, Debug, Serialize)]
pub struct TakeoverReport {
    pub scenario: Scenario,
    /// Recovered episodes over all episodes (an episode the person never got to hand back counts
    /// as not recovered).
    pub recovery_rate: f64,
    pub handed_back: usize,
    pub recovered: usize,
    pub wrong_way: usize,
    /// Median and 90th percentile of the seconds from hand-back to back on the road, over the
    /// episodes that got there.
    pub recover_seconds_median: Option<f64>,
    pub recover_seconds_p90: Option<f64>,
    pub mean: f64,
    pub std: f64,
    pub laps_finished: usize,
    pub episodes: Vec<TakeoverEpisode>,
}

impl TakeoverReport {
    pub fn new(scenario: Scenario, episodes: Vec<TakeoverEpisode>) -> TakeoverReport {
        let scores = EvalReport::new(episodes.iter().map(|e| e.score.clone()).collect());
        let count = |f: &dyn Fn(&TakeoverEpisode) -> bool| episodes.iter().filter(|e| f(e)).count();
        let recovered = count(&|e| e.outcome.recovered);
        let mut times: Vec<f64> = episodes.iter().filter_map(|e| e.outcome.recover_seconds).collect();
        times.sort_by(f64::total_cmp);
        let quantile = |q: f64| (!times.is_empty()).then(|| times[((times.len() - 1) as f64 * q).round() as usize]);
        TakeoverReport {
            scenario,
            recovery_rate: recovered as f64 / episodes.len().max(1) as f64,
            handed_back: count(&|e| e.outcome.handed_back_at.is_some()),
            recovered,
            wrong_way: count(&|e| e.outcome.wrong_way),
            recover_seconds_median: quantile(0.5),
            recover_seconds_p90: quantile(0.9),
            mean: scores.mean,
            std: scores.std,
            laps_finished: scores.laps_finished,
            episodes,
        }
    }
}

/// One episode of `driver` with the scripted person of `scenario` beside it, judged.
pub fn takeover_episode(driver: Box<dyn Driver>, scenario: Scenario, seed: u64, max_steps: u32, obs: ObsMode) -> anyhow::Result<TakeoverEpisode> {
    takeover_episode_with(driver, scenario, seed, max_steps, obs, Vec::new())
}

/// [`takeover_episode`] with sinks watching it (a Rerun stream).
pub fn takeover_episode_with(
    driver: Box<dyn Driver>,
    scenario: Scenario,
    seed: u64,
    max_steps: u32,
    obs: ObsMode,
    mut sinks: Vec<Box<dyn Sink>>,
) -> anyhow::Result<TakeoverEpisode> {
    let judge = std::rc::Rc::new(std::cell::RefCell::new(Judge::default()));
    let config = EnvConfig { max_episode_steps: Some(max_steps), ..EnvConfig::default() };
    let driver = Box::new(Takeover::new(driver, vec![scenario]));
    sinks.push(Box::new(SharedSink(judge.clone())));
    let score = episode_in(config, driver, seed, max_steps, obs, sinks)?;
    let Some(outcome) = judge.borrow_mut().outcome.take() else {
        anyhow::bail!("the take-over episode of seed {seed} was not judged");
    };
    Ok(TakeoverEpisode { score, outcome })
}

/// [`evaluate`] with the person of `scenario` taking over in every episode.
pub fn evaluate_takeover(
    scenario: Scenario,
    seeds: &[u64],
    max_steps: u32,
    obs: ObsMode,
    make_driver: impl Fn() -> Box<dyn Driver> + Sync,
    done: &(dyn Fn() + Sync),
) -> anyhow::Result<TakeoverReport> {
    let episodes = each_seed(seeds, done, |seed| takeover_episode(make_driver(), scenario, seed, max_steps, obs))?;
    Ok(TakeoverReport::new(scenario, episodes))
}

/// `run` on every seed in parallel on all cores, `done` after each; the results in `seeds` order.
fn each_seed<T: Send>(seeds: &[u64], done: &(dyn Fn() + Sync), run: impl Fn(u64) -> anyhow::Result<T> + Sync) -> anyhow::Result<Vec<T>> {
    seeds
        .par_iter()
        .map(|&seed| {
            let result = run(seed);
            done();
            result
        })
        .collect()
}
