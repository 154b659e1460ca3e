//! The window's one sink. Recording into the dataset and streaming to Rerun are switched on and
//! off while driving, so the session holds the board itself (a `SharedSink`) and it decides who gets
//! each frame; it also keeps what the window shows of the episode (the trail, the last action and
//! decision).
//!
//! A sink that fails here is unplugged and its error kept for the window to show: driving goes
//! on, and nothing already written is touched (the recorder's journal keeps its episode).

use crate::data::codec::ActionClass;
use crate::drive::record::BackgroundRecorder;
use crate::drive::session::{EpisodeEnd, EpisodeStart, Frame, Sink};
use crate::drive::{Decision, Source};
use crate::telemetry::sink::Telemetry;
use std::cell::RefCell;
use std::rc::Rc;

/// What the window shows of the open episode.
#[derive(Clone, Debug, Default)]
pub struct Live {
    /// Hull positions, one per step (metres).
    pub trail: Vec<[f32; 2]>,
    pub frames: u32,
    /// The last step's action, its label and who drove it.
    pub action: [f64; 3],
    pub class: Option<ActionClass>,
    pub source: Option<Source>,
    pub intervention: bool,
    pub decision: Option<Decision>,
    /// What drove the last step, when not the autopilot's lap model (`Driver::activity`).
    pub activity: Option<&'static str>,
    /// Frames a person took over in this episode.
    pub interventions: u32,
    /// `[steer, gas, brake]` of the last [`HISTORY`] steps, oldest first.
    pub history: std::collections::VecDeque<[f64; 3]>,
    /// The policy's confidence in its class over the same steps (NaN where no policy decided).
    pub confidence: std::collections::VecDeque<f64>,
    /// The last hand-back from the person to the autopilot, judged as `pitlane eval --takeover`
    /// judges it.
    pub recovery: crate::drive::takeover::Recovery,
    /// The rewards of the frames the recorder holds (erasing drops the last ones).
    pub recorded: Vec<f64>,
}

impl Live {
    /// The reward of the frames recorded (after erasing).
    pub fn recorded_reward(&self) -> f64 {
        self.recorded.iter().sum()
    }
}

/// What one erase took from the recording.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Erased {
    pub frames: u32,
    pub reward: f64,
    /// Frames the recording holds afterwards.
    pub left: u32,
}

/// Steps of action history the window plots (10 s).
pub const HISTORY: usize = 500;

/// A plugged sink and whether it saw the open episode start.
struct Plug<S> {
    sink: S,
    open: bool,
}

#[derive(Default)]
pub struct Plugboard {
    pub live: Live,
    recorder: Option<Plug<BackgroundRecorder>>,
    /// Recording is on: the next episode that starts is recorded.
    pub armed: bool,
    rerun: Option<Plug<Telemetry>>,
    /// The open episode's start, for a Rerun stream switched on midway.
    start: Option<EpisodeStart>,
    /// Errors of unplugged sinks, for the window.
    pub errors: Vec<String>,
    /// Erases carried out since the window last looked.
    pub erased: Vec<Erased>,
}

impl Plugboard {
    pub fn shared() -> Rc<RefCell<Plugboard>> {
        Rc::new(RefCell::new(Plugboard::default()))
    }

    /// The dataset's recorder; recording starts with the next episode while `armed`.
    pub fn plug_recorder(&mut self, recorder: BackgroundRecorder) {
        self.recorder = Some(Plug { sink: recorder, open: false });
    }

    /// Unplugs the recorder (its thread finishes writing what was queued).
    pub fn unplug_recorder(&mut self) {
        self.recorder = None;
    }

    /// The recorder has the open episode.
    pub fn recording(&self) -> bool {
        self.recorder.as_ref().is_some_and(|p| p.open)
    }

    pub fn has_recorder(&self) -> bool {
        self.recorder.is_some()
    }

    /// Streams from now on, starting with the open episode.
    pub fn plug_rerun(&mut self, mut telemetry: Telemetry) {
        let open = match &self.start {
            Some(start) => match telemetry.episode_start(start) {
                Ok(()) => true,
                Err(err) => {
                    self.errors.push(format!("Rerun: {err:#}"));
                    return;
                }
            },
            None => false,
        };
        self.rerun = Some(Plug { sink: telemetry, open });
    }

    /// Stops streaming; returns the `.rrd` written, if any.
    pub fn unplug_rerun(&mut self) -> anyhow::Result<Option<std::path::PathBuf>> {
        match self.rerun.take() {
            Some(plug) => plug.sink.finish(),
            None => Ok(None),
        }
    }

    pub fn streaming(&self) -> bool {
        self.rerun.is_some()
    }

    /// Calls `f(sink, open, is_recorder)` for each plugged sink, unplugging those that fail.
    fn each(&mut self, what: &str, mut f: impl FnMut(&mut dyn Sink, &mut bool, bool) -> anyhow::Result<()>) {
        if let Some(plug) = &mut self.recorder
            && let Err(err) = f(&mut plug.sink, &mut plug.open, true)
        {
            self.errors.push(format!("recording stopped ({what}): {err:#}"));
            self.recorder = None;
            self.armed = false;
        }
        if let Some(plug) = &mut self.rerun
            && let Err(err) = f(&mut plug.sink, &mut plug.open, false)
        {
            self.errors.push(format!("Rerun stream stopped ({what}): {err:#}"));
            self.rerun = None;
        }
    }
}

impl Sink for Plugboard {
    fn episode_start(&mut self, start: &EpisodeStart) -> anyhow::Result<()> {
        self.live = Live::default();
        self.start = Some(start.clone());
        let armed = self.armed;
        self.each("start", |sink, open, is_recorder| {
            // Only an armed recorder takes the episode; Rerun always does.
            *open = armed || !is_recorder;
            if *open { sink.episode_start(start) } else { Ok(()) }
        });
        Ok(())
    }

    fn frame(&mut self, frame: &Frame<'_>) -> anyhow::Result<()> {
        let recording = self.recording();
        let live = &mut self.live;
        let hull = frame.world.car.hull_pose();
        live.trail.push([hull.x as f32, hull.y as f32]);
        live.frames = frame.index + 1;
        live.action = frame.action;
        live.class = Some(frame.class);
        live.source = Some(frame.source);
        live.intervention = frame.intervention;
        live.interventions += u32::from(frame.intervention);
        live.decision = frame.decision;
        live.activity = frame.activity;
        if live.history.len() == HISTORY {
            live.history.pop_front();
            live.confidence.pop_front();
        }
        live.history.push_back(frame.action);
        live.confidence.push_back(frame.decision.map_or(f64::NAN, |d| f64::from(d.confidence())));
        live.recovery.frame(frame.index, frame.intervention, frame.world);
        if recording {
            live.recorded.push(frame.reward);
        }
        self.each("frame", |sink, open, _| if *open { sink.frame(frame) } else { Ok(()) });
        Ok(())
    }

    fn erase_last(&mut self, frames: u32) -> anyhow::Result<()> {
        if self.recording() {
            // As the recorder does: the last `frames`, or all there are.
            let recorded = &mut self.live.recorded;
            let before = recorded.len();
            let keep = before.saturating_sub(frames as usize);
            let reward = recorded.drain(keep..).sum();
            self.erased.push(Erased { frames: (before - keep) as u32, reward, left: keep as u32 });
        }
        self.each("erase", |sink, open, _| if *open { sink.erase_last(frames) } else { Ok(()) });
        Ok(())
    }

    fn episode_end(&mut self, end: &EpisodeEnd) -> anyhow::Result<()> {
        self.start = None;
        self.each("end", |sink, open, _| {
            if !std::mem::take(open) {
                return Ok(());
            }
            sink.episode_end(end)
        });
        Ok(())
    }
}
