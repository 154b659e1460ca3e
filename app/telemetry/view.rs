//! `pitlane view`: a dataset on disk through the same entity layout as live driving. Episodes
//! recorded by Pitlane carry their seed and bit-exact actions, so the world (track, car,
//! trail) is driven again alongside the recorded frames.

use super::Streams;
use super::scene::{self, Picture};
use crate::data::codec::ActionClass;
use crate::data::lerobot::Dataset;
use crate::render::{ObsMode, new_env};
use crate::sim::env::{Action, EnvConfig};

#[derive(Clone, Debug, serde::Serialize)]
pub struct ViewedEpisode {
    pub episode: i64,
    pub frames: usize,
    /// Frames for which the world could be replayed (all of them unless frames were erased
    /// mid-episode or the dataset comes from elsewhere).
    pub replayed: usize,
}

pub fn view(dataset: &Dataset, episode: Option<i64>, streams: &Streams) -> anyhow::Result<Vec<ViewedEpisode>> {
    let name = dataset.root.file_name().map_or_else(|| "dataset".to_string(), |n| n.to_string_lossy().into_owned());
    let chosen: Vec<_> = match episode {
        Some(k) => match dataset.episodes.iter().find(|e| e.index == k) {
            Some(e) => vec![e.clone()],
            None => anyhow::bail!("{} has no episode {k} (it has 0..{})", dataset.root.display(), dataset.episodes.len()),
        },
        None => dataset.episodes.clone(),
    };
    let balance = dataset.class_histogram()?;
    let mut viewed = Vec::new();
    for row in chosen {
        let frames = dataset.read_episode(&row)?;
        let rec = streams.recording(&format!("{name}/episode_{}", row.index), &format!("{name} episode {}", row.index), false)?;
        scene::set_time(&rec, 0);
        let mut env = row.meta.as_ref().map(|m| {
            let mut env = new_env(EnvConfig::default(), ObsMode::Off);
            let first = env.reset(Some(m.seed));
            (env, first.sensors)
        });
        scene::log_statics(&rec, env.as_ref().and_then(|(e, _)| e.world()).map(|w| &w.track))?;
        let about = match &row.meta {
            Some(m) => format!("episode {}: seed {}, {} driving, score {:.1}, {}", row.index, m.seed, m.driver, m.score, m.ending),
            None => format!("episode {}: recorded elsewhere (no seed), the world is not replayed", row.index),
        };
        scene::log_event(&rec, &about, false)?;
        scene::log_balance(&rec, &balance)?;
        let mut total = 0.0;
        let mut trail = Vec::new();
        let mut replayed = 0;
        for (i, f) in frames.iter().enumerate() {
            scene::set_time(&rec, i as u32);
            let sensors = crate::sim::Sensors::from_array(f.state.map(f64::from));
            let action = f.action.map(f64::from);
            total += f64::from(f.reward);
            let class = ActionClass::from_index(f.class).unwrap_or(ActionClass::Keep);
            scene::log_values(&rec, Picture::Png(&f.image_png), &sensors, &action, class, f64::from(f.reward), total)?;
            let mut diverged = false;
            if let Some((sim, expected)) = env.as_mut() {
                // The replay holds while the world is where the recording says it was.
                if expected.to_array().map(|v| v as f32) != f.state {
                    scene::log_event(
                        &rec,
                        &format!("the world replay stops at frame {i}: the recorded state differs here (frames erased while driving?)"),
                        true,
                    )?;
                    diverged = true;
                } else if let Some(world) = sim.world() {
                    scene::log_car(&rec, world)?;
                    trail.push(scene::trail_point(world));
                    if (i as u32).is_multiple_of(scene::TRAIL_EVERY) || i + 1 == frames.len() {
                        scene::log_trail(&rec, &trail)?;
                    }
                    replayed += 1;
                    *expected = sim.step(Action::Continuous(action))?.sensors;
                }
            }
            if diverged {
                env = None;
            }
        }
        viewed.push(ViewedEpisode { episode: row.index, frames: frames.len(), replayed });
    }
    Ok(viewed)
}
