//! The recorder: a [`Sink`] that journals the open episode frame by frame and appends each kept
//! episode to a LeRobot dataset; [`BackgroundRecorder`] does the same on a thread of its own, so
//! a window never waits for the disk.

use super::session::{EpisodeEnd, EpisodeStart, Frame, Sink};
use crate::data::journal::{self, Journal};
use crate::data::lerobot::{self, EpisodeMeta, FrameRecord, Writer};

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
    /// The episode's driver (as stored in its metadata).
    pub driver: String,
    /// The episode's frames per action class.
    pub classes: crate::data::codec::ClassHistogram,
    /// Frames driven by each source (human, expert, autopilot).
    pub sources: [usize; 3],
}

pub struct Recorder {
    /// The dataset, locked for this recorder alone.
    writer: Writer,
    /// `expert`, `keyboard`, `gamepad`, `autopilot` (stored per episode); `None`: each episode
    /// is named by its driver's source (the window, where the driver changes with the mode).
    driver: Option<String>,
    /// Frames dropped from the end of each kept episode (`--erase-last`).
    erase_at_end: u32,
    open: Option<OpenEpisode>,
    pub saved: Vec<Saved>,
}

impl Recorder {
    /// Records into the writer's dataset; its journal must have been recovered or discarded
    /// already (`lerobot::recover_journal`).
    pub fn new(writer: Writer, driver: Option<&str>, erase_last_seconds: f64) -> anyhow::Result<Recorder> {
        let root = writer.root();
        if journal::journal_path(root).exists() {
            anyhow::bail!(
                "{} holds an unfinished episode from an earlier run: run `pitlane dataset recover {} --keep` (or --discard) first",
                root.display(),
                root.display()
            );
        }
        let erase_at_end = super::session::frames_in(erase_last_seconds);
        Ok(Recorder { writer, driver: driver.map(String::from), erase_at_end, open: None, saved: Vec::new() })
    }

    /// The dataset as saved so far.
    pub fn dataset(&self) -> &lerobot::Dataset {
        self.writer.dataset()
    }
}

/// A frame as the dataset stores it.
pub fn record_of(frame: &Frame<'_>) -> anyhow::Result<FrameRecord> {
    Ok(FrameRecord {
        image_png: lerobot::encode_png(frame.obs)?,
        state: frame.sensors.to_array().map(|v| v as f32),
        action: frame.action.map(|v| v as f32),
        class: frame.class.index() as i64,
        reward: frame.reward as f32,
        done: frame.done,
        source: frame.source as i64,
        intervention: frame.intervention,
    })
}

impl Recorder {
    /// Journals one frame of the open episode.
    pub fn push(&mut self, record: FrameRecord) -> anyhow::Result<()> {
        let Some(open) = self.open.as_mut() else {
            anyhow::bail!("a frame arrived outside an episode");
        };
        open.journal.frame(&record).map_err(|err| anyhow::anyhow!("writing the episode journal failed: {err}"))?;
        open.frames.push(record);
        Ok(())
    }
}

impl Sink for Recorder {
    fn episode_start(&mut self, start: &EpisodeStart) -> anyhow::Result<()> {
        let meta = EpisodeMeta {
            id: crate::data::episode::new_episode_id(),
            seed: start.seed,
            env: lerobot::ENV_NAME.to_string(),
            driver: self.driver.clone().unwrap_or_else(|| start.source.name().to_string()),
            settings: start.driver_settings.to_string(),
            ..EpisodeMeta::default()
        };
        let root = self.writer.root();
        let journal = Journal::create(root, &meta).map_err(|err| anyhow::anyhow!("cannot start the episode journal in {}: {err}", root.display()))?;
        self.open = Some(OpenEpisode { meta, frames: Vec::new(), journal });
        Ok(())
    }

    fn frame(&mut self, frame: &Frame<'_>) -> anyhow::Result<()> {
        self.push(record_of(frame)?)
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
        let at_end = end.driver_settings.to_string();
        if !end.driver_settings.is_null() && at_end != open.meta.settings {
            // Changed while driving (the window's assists panel): keep both.
            let at_start: serde_json::Value = serde_json::from_str(&open.meta.settings).unwrap_or_default();
            open.meta.settings = serde_json::json!({ "at_start": at_start, "at_end": end.driver_settings }).to_string();
        }
        open.meta.score = end.score;
        open.meta.ending = serde_json::to_value(end.ending).ok().and_then(|v| v.as_str().map(String::from)).unwrap_or_default();
        open.meta.tiles = end.tiles as i64;
        open.meta.tiles_total = end.tiles_total as i64;
        let classes = crate::data::stats::histogram(open.frames.iter().filter_map(|f| crate::data::codec::ActionClass::from_index(f.class)));
        let mut sources = [0; 3];
        for frame in &open.frames {
            if let Some(n) = usize::try_from(frame.source).ok().and_then(|s| sources.get_mut(s)) {
                *n += 1;
            }
        }
        let mut saved = Saved {
            index: 0,
            seed: end.seed,
            frames: open.frames.len(),
            score: end.score,
            ending: open.meta.ending.clone(),
            driver: open.meta.driver.clone(),
            classes,
            sources,
        };
        // On failure the journal stays, so the episode can still be recovered (and is never
        // stored twice: the journal and the index share its id).
        saved.index = self.writer.append(open.meta, &open.frames)?.index;
        open.journal.remove()?;
        self.saved.push(saved);
        Ok(())
    }
}

enum Job {
    Start(EpisodeStart),
    Frame(FrameRecord),
    Erase(u32),
    End(EpisodeEnd),
}

/// What the recording thread reports back.
#[derive(Clone, Debug)]
pub enum Report {
    Saved(Saved),
    /// A write failed; the episode's journal keeps what was recorded (recover it on the next
    /// start). The thread records nothing more.
    Failed(String),
}

/// A [`Recorder`] on a thread of its own: the drive loop only encodes the frame and queues it,
/// the thread journals it and writes the dataset when an episode is kept. Dropping it waits for
/// the queued work to be written.
pub struct BackgroundRecorder {
    jobs: Option<std::sync::mpsc::Sender<Job>>,
    worker: Option<std::thread::JoinHandle<()>>,
}

impl BackgroundRecorder {
    /// Starts the thread; its reports (saved episodes, a failure) arrive on the receiver.
    pub fn spawn(mut recorder: Recorder) -> anyhow::Result<(BackgroundRecorder, std::sync::mpsc::Receiver<Report>)> {
        let (jobs, queue) = std::sync::mpsc::channel::<Job>();
        let (reports, received) = std::sync::mpsc::channel();
        let worker = std::thread::Builder::new().name("recorder".into()).spawn(move || {
            for job in queue {
                let done = match job {
                    Job::Start(start) => recorder.episode_start(&start),
                    Job::Frame(record) => recorder.push(record),
                    Job::Erase(frames) => recorder.erase_last(frames),
                    Job::End(end) => {
                        let before = recorder.saved.len();
                        let done = recorder.episode_end(&end);
                        if done.is_ok()
                            && recorder.saved.len() > before
                            && let Some(saved) = recorder.saved.last()
                        {
                            let _ = reports.send(Report::Saved(saved.clone()));
                        }
                        done
                    }
                };
                if let Err(err) = done {
                    let _ = reports.send(Report::Failed(format!("{err:#}")));
                    return;
                }
            }
        })?;
        Ok((BackgroundRecorder { jobs: Some(jobs), worker: Some(worker) }, received))
    }

    fn send(&self, job: Job) -> anyhow::Result<()> {
        let sent = self.jobs.as_ref().is_some_and(|jobs| jobs.send(job).is_ok());
        if !sent {
            anyhow::bail!("the recorder stopped after an error (see above); what it recorded is in the episode journal");
        }
        Ok(())
    }
}

impl Sink for BackgroundRecorder {
    fn episode_start(&mut self, start: &EpisodeStart) -> anyhow::Result<()> {
        self.send(Job::Start(start.clone()))
    }

    fn frame(&mut self, frame: &Frame<'_>) -> anyhow::Result<()> {
        self.send(Job::Frame(record_of(frame)?))
    }

    fn erase_last(&mut self, frames: u32) -> anyhow::Result<()> {
        self.send(Job::Erase(frames))
    }

    fn episode_end(&mut self, end: &EpisodeEnd) -> anyhow::Result<()> {
        self.send(Job::End(end.clone()))
    }
}

impl Drop for BackgroundRecorder {
    fn drop(&mut self) {
        self.jobs = None;
        if let Some(worker) = self.worker.take() {
            let _ = worker.join();
        }
    }
}
