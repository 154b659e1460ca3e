//! Headless evaluation under the Gymnasium protocol: reset(seed), drive until terminated or
//! truncated (1000 steps, or fewer when asked), score = the summed reward.

use super::Driver;
use super::session::{Ending, Pacing, Seeds, Session, Sink};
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
    let env = new_env(EnvConfig::default(), obs);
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
    let episodes = seeds
        .par_iter()
        .map(|&seed| {
            let score = episode(make_driver(), seed, max_steps, obs);
            done();
            score
        })
        .collect::<anyhow::Result<Vec<_>>>()?;
    Ok(EvalReport::new(episodes))
}
