//! `Telemetry`: the drive loop's Rerun sink.

use super::Streams;
use super::scene::{self, Picture};
use crate::data::codec::{ActionClass, ClassHistogram};
use crate::data::stats;
use crate::drive::session::{Ending, EpisodeEnd, EpisodeStart, Frame, Sink};
use re_sdk::RecordingStream;

pub struct Telemetry {
    streams: Streams,
    /// Recording ids are `NAME/episode_K`.
    name: String,
    next_episode: u64,
    rec: Option<RecordingStream>,
    seed: u64,
    trail: Vec<[f32; 2]>,
    total: f64,
    off_track: bool,
    /// The last frame was a person overriding the autopilot.
    intervening: bool,
    /// Classes of the saved episodes (the dataset's, when recording into one).
    balance: ClassHistogram,
    open_classes: Vec<ActionClass>,
    /// Frames the recorder drops from the end of kept episodes (`--erase-last`).
    erase_at_end: u32,
    /// The track is logged with the recording's first frame (which is not frame 0 when the
    /// window starts streaming midway).
    statics_logged: bool,
}

impl Telemetry {
    /// `first_episode` and `balance` describe the dataset being recorded into (0 and empty
    /// when there is none).
    pub fn new(streams: Streams, name: &str, first_episode: u64, balance: ClassHistogram, erase_at_end: u32) -> Telemetry {
        Telemetry {
            streams,
            name: name.to_string(),
            next_episode: first_episode,
            rec: None,
            seed: 0,
            trail: Vec::new(),
            total: 0.0,
            off_track: false,
            intervening: false,
            balance,
            open_classes: Vec::new(),
            erase_at_end,
            statics_logged: false,
        }
    }

    /// Ends the open recording and flushes every destination; returns the `.rrd` written.
    pub fn finish(mut self) -> anyhow::Result<Option<std::path::PathBuf>> {
        self.rec = None;
        self.streams.finish()
    }
}

impl Sink for Telemetry {
    fn episode_start(&mut self, start: &EpisodeStart) -> anyhow::Result<()> {
        let k = self.next_episode;
        self.next_episode += 1;
        let rec = self.streams.recording(
            &format!("{}/episode_{k}", self.name),
            &format!("{} episode {k} (seed {})", self.name, start.seed),
            start.source == crate::drive::Source::Autopilot,
        )?;
        scene::set_time(&rec, 0);
        scene::log_event(&rec, &format!("episode {k} starts: seed {}, {} driving", start.seed, start.source.name()), false)?;
        scene::log_balance(&rec, &self.balance)?;
        self.rec = Some(rec);
        self.seed = start.seed;
        self.trail.clear();
        self.total = 0.0;
        self.off_track = false;
        self.intervening = false;
        self.open_classes.clear();
        self.statics_logged = false;
        Ok(())
    }

    fn frame(&mut self, frame: &Frame<'_>) -> anyhow::Result<()> {
        let Some(rec) = self.rec.as_ref() else {
            anyhow::bail!("telemetry got a frame outside an episode");
        };
        if !std::mem::replace(&mut self.statics_logged, true) {
            scene::log_statics(rec, Some(&frame.world.track))?;
        }
        scene::set_time(rec, frame.index);
        self.total += frame.reward;
        scene::log_values(rec, Picture::Rgb(frame.obs), &frame.sensors, &frame.action, frame.class, frame.reward, self.total)?;
        scene::log_car(rec, frame.world)?;
        if let Some(decision) = &frame.decision {
            scene::log_policy(rec, &decision.probs)?;
        }
        if frame.intervention && !self.intervening {
            scene::log_event(rec, "a person took over from the autopilot", false)?;
        } else if !frame.intervention && self.intervening {
            scene::log_event(rec, "handed back to the autopilot", false)?;
        }
        self.intervening = frame.intervention;
        self.trail.push(scene::trail_point(frame.world));
        if frame.index.is_multiple_of(scene::TRAIL_EVERY) || frame.done {
            scene::log_trail(rec, &self.trail)?;
        }
        let off = !frame.world.car.on_road();
        if off != self.off_track {
            scene::log_event(rec, if off { "off track: all four wheels on grass" } else { "back on track" }, off)?;
            self.off_track = off;
        }
        self.open_classes.push(frame.class);
        if frame.index.is_multiple_of(50) {
            self.streams.check_viewer();
        }
        Ok(())
    }

    fn erase_last(&mut self, frames: u32) -> anyhow::Result<()> {
        let n = (frames as usize).min(self.open_classes.len());
        self.open_classes.truncate(self.open_classes.len() - n);
        if let Some(rec) = &self.rec {
            scene::log_event(rec, &format!("erased the last {n} frames from the recording"), true)?;
        }
        Ok(())
    }

    fn episode_end(&mut self, end: &EpisodeEnd) -> anyhow::Result<()> {
        let Some(rec) = self.rec.take() else { return Ok(()) };
        scene::set_time(&rec, end.frames.saturating_sub(1));
        scene::log_trail(&rec, &self.trail)?;
        let what = match end.ending {
            Ending::LapFinished => "lap finished",
            Ending::OffPlayfield => "left the playfield",
            Ending::Truncated => "step limit reached",
            Ending::Saved => "saved by the driver",
            Ending::Discarded => "discarded",
        };
        scene::log_event(
            &rec,
            &format!("episode ends ({what}): score {:.1}, {} frames, {}/{} tiles", end.score, end.frames, end.tiles, end.tiles_total),
            end.ending == Ending::OffPlayfield,
        )?;
        if end.ending.keep() {
            let kept = self.open_classes.len().saturating_sub(self.erase_at_end as usize);
            let saved = stats::histogram(self.open_classes[..kept].iter().copied());
            for (total, n) in self.balance.iter_mut().zip(saved) {
                *total += n;
            }
            scene::log_balance(&rec, &self.balance)?;
        }
        Ok(())
    }
}
