//! The recorder: a [`Sink`] that journals the open episode frame by frame and appends each kept
//! episode to a LeRobot dataset.

use super::session::{EpisodeEnd, EpisodeStart, Frame, Sink};
use crate::data::journal::{self, Journal};
use crate::data::lerobot::{self, Dataset, EpisodeMeta, FrameRecord};

struct OpenEpisode {
    meta: EpisodeMeta,
    frames: Vec<FrameRecord>,
    journal: Journal,
}

/// A saved episode, as reported to the user.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Saved {
    pub index: i64,
    pub seed: u64,
    pub frames: usize,
    pub score: f64,
    pub ending: String,
}

pub struct Recorder {
    pub dataset: Dataset,
    /// `expert`, `keyboard`, `gamepad`, `autopilot` (stored per episode).
    driver: String,
    /// Frames dropped from the end of each kept episode (`--erase-last`).
    erase_at_end: u32,
    open: Option<OpenEpisode>,
    pub saved: Vec<Saved>,
}

impl Recorder {
    /// Records into `dataset`; its journal must have been recovered or discarded already.
    pub fn new(dataset: Dataset, driver: &str, erase_last_seconds: f64) -> anyhow::Result<Recorder> {
        if journal::journal_path(&dataset.root).exists() {
            anyhow::bail!(
                "{} holds an unfinished episode from an earlier run: run `pitlane dataset recover {} --keep` (or --discard) first",
                dataset.root.display(),
                dataset.root.display()
            );
        }
        let erase_at_end = super::session::frames_in(erase_last_seconds);
        Ok(Recorder { dataset, driver: driver.to_string(), erase_at_end, open: None, saved: Vec::new() })
    }
}

impl Sink for Recorder {
    fn episode_start(&mut self, start: &EpisodeStart) -> anyhow::Result<()> {
        let meta = EpisodeMeta {
            seed: start.seed,
            env: lerobot::ENV_NAME.to_string(),
            driver: self.driver.clone(),
            settings: start.driver_settings.to_string(),
            ..EpisodeMeta::default()
        };
        let journal = Journal::create(&self.dataset.root, &meta)
            .map_err(|err| anyhow::anyhow!("cannot start the episode journal in {}: {err}", self.dataset.root.display()))?;
        self.open = Some(OpenEpisode { meta, frames: Vec::new(), journal });
        Ok(())
    }

    fn frame(&mut self, frame: &Frame<'_>) -> anyhow::Result<()> {
        let Some(open) = self.open.as_mut() else {
            anyhow::bail!("a frame arrived outside an episode");
        };
        let record = FrameRecord {
            image_png: lerobot::encode_png(frame.obs).map_err(anyhow::Error::msg)?,
            state: frame.sensors.map(|v| v as f32),
            action: frame.action.map(|v| v as f32),
            class: frame.class.index() as i64,
            reward: frame.reward as f32,
            done: frame.done,
            source: frame.source as i64,
            intervention: frame.intervention,
        };
        open.journal.frame(&record).map_err(|err| anyhow::anyhow!("writing the episode journal failed: {err}"))?;
        open.frames.push(record);
        Ok(())
    }

    fn erase_last(&mut self, frames: u32) -> anyhow::Result<()> {
        if let Some(open) = self.open.as_mut() {
            let n = (frames as usize).min(open.frames.len());
            open.frames.truncate(open.frames.len() - n);
            open.meta.erased_frames += n as i64;
            open.journal.erase(n as u32).map_err(|err| anyhow::anyhow!("writing the episode journal failed: {err}"))?;
        }
        Ok(())
    }

    fn episode_end(&mut self, end: &EpisodeEnd) -> anyhow::Result<()> {
        let Some(mut open) = self.open.take() else {
            return Ok(());
        };
        if !end.ending.keep() {
            open.journal.remove()?;
            return Ok(());
        }
        let erase = (self.erase_at_end as usize).min(open.frames.len());
        open.frames.truncate(open.frames.len() - erase);
        if open.frames.is_empty() {
            // Nothing left to save once the erased end is gone.
            open.journal.remove()?;
            return Ok(());
        }
        open.meta.erased_frames += erase as i64;
        open.meta.score = end.score;
        open.meta.ending = serde_json::to_value(end.ending).ok().and_then(|v| v.as_str().map(String::from)).unwrap_or_default();
        open.meta.tiles = end.tiles as i64;
        open.meta.tiles_total = end.tiles_total as i64;
        let index = self.dataset.episodes.len() as i64;
        let saved = Saved { index, seed: end.seed, frames: open.frames.len(), score: end.score, ending: open.meta.ending.clone() };
        // On failure the journal stays, so the episode can still be recovered.
        self.dataset.append_episode(open.meta, &open.frames)?;
        open.journal.remove()?;
        self.saved.push(saved);
        Ok(())
    }
}
