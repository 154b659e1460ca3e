//! Headless evaluation under the Gymnasium protocol: reset(seed), drive until terminated or
//! truncated (1000 steps, or fewer when asked), score = the summed reward.

use super::{Driver, View};
use crate::render::{ObsMode, new_env};
use crate::sim::env::{Action, EnvConfig};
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

/// One episode of `driver` from `reset(seed)`, at most `max_steps` steps.
pub fn episode(driver: &mut dyn Driver, seed: u64, max_steps: u32, obs: ObsMode) -> EpisodeScore {
    let mut env = new_env(EnvConfig::default(), obs);
    driver.reset();
    let mut last = env.reset(Some(seed));
    let mut score = 0.0;
    let mut steps = 0;
    let mut lap_finished = false;
    while steps < max_steps {
        let world = if driver.privileged() { env.world() } else { None };
        let view = View { obs: &last.obs, sensors: &last.sensors, world };
        let action = driver.act(&view, crate::sim::consts::DT);
        let step = match env.step(Action::Continuous(action)) {
            Ok(step) => step,
            // A driver that produces a non-number ends its episode where it is.
            Err(_) => break,
        };
        steps += 1;
        score += step.reward;
        lap_finished = step.info.lap_finished == Some(true);
        let done = step.terminated || step.truncated;
        last = step;
        if done {
            break;
        }
    }
    let tiles_total = env.world().map_or(0, |w| w.tiles.len());
    EpisodeScore { seed, score, steps, tiles: last.info.tiles_visited, tiles_total, lap_finished }
}

/// Every seed in parallel, each with its own driver from `make_driver`.
pub fn evaluate<D: Driver + Send>(seeds: &[u64], max_steps: u32, obs: ObsMode, make_driver: impl Fn() -> D + Sync) -> EvalReport {
    let episodes = seeds
        .par_iter()
        .map(|&seed| {
            let mut driver = make_driver();
            episode(&mut driver, seed, max_steps, obs)
        })
        .collect();
    EvalReport::new(episodes)
}
