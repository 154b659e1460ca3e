//! The drive loop (DESIGN §1): driver → action → env step → sinks, at a fixed 50 Hz of
//! simulated time, paced in real time for a person or as fast as possible headless.
//!
//! Sinks consume finished frames and cannot change the simulation. The recorder, Rerun and the
//! window are sinks; a sink's error stops the loop (the recorder keeps what it already wrote).

use super::{Control, Driver, Source, View};
use crate::data::codec::ActionClass;
use crate::sim::consts::DT;
use crate::sim::env::{Action, Env, Step, World};
use std::time::{Duration, Instant};

/// Frames that `seconds` of driving make at the env's 50 Hz.
pub fn frames_in(seconds: f64) -> u32 {
    (seconds.max(0.0) / DT).round() as u32
}

/// What a sink learns when an episode starts.
#[derive(Clone, Debug)]
pub struct EpisodeStart {
    pub seed: u64,
    pub source: Source,
    /// The driver's settings (assists, tuning) as JSON, for episode metadata.
    pub driver_settings: serde_json::Value,
}

/// One step as recorded: the observation and sensors the driver saw, the action it took, and
/// what the env answered (`reward`, `done`).
pub struct Frame<'a> {
    /// 0-based position in the episode.
    pub index: u32,
    pub obs: &'a [u8],
    pub sensors: crate::sim::Sensors,
    pub action: [f64; 3],
    /// The label: the class of `action`, or the teacher's class where a driver has one (DAgger).
    pub class: ActionClass,
    pub reward: f64,
    /// Terminated or truncated by this step.
    pub done: bool,
    pub source: Source,
    /// A person took over from the autopilot for this frame (its source is then human).
    pub intervention: bool,
    /// The policy's decision, when a policy drives.
    pub decision: Option<super::Decision>,
    /// [`super::Driver::activity`] of the step.
    pub activity: Option<&'static str>,
    /// The world after the step (for views; sinks must not keep it).
    pub world: &'a World,
}

/// How an episode ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Ending {
    /// The lap was completed.
    LapFinished,
    /// The car left the playfield.
    OffPlayfield,
    /// The step limit was reached.
    Truncated,
    /// The driver asked to end and keep it.
    Saved,
    /// The driver threw it away (or asked to drive it again).
    Discarded,
}

impl Ending {
    pub fn keep(self) -> bool {
        self != Ending::Discarded
    }
}

#[derive(Clone, Debug, serde::Serialize)]
pub struct EpisodeEnd {
    pub seed: u64,
    pub ending: Ending,
    /// Frames driven (before any erasing by the recorder).
    pub frames: u32,
    pub score: f64,
    pub tiles: usize,
    pub tiles_total: usize,
    /// The driver's settings at the end (the window can change the assists while driving).
    #[serde(skip)]
    pub driver_settings: serde_json::Value,
}

pub trait Sink {
    fn episode_start(&mut self, _start: &EpisodeStart) -> anyhow::Result<()> {
        Ok(())
    }
    fn frame(&mut self, frame: &Frame<'_>) -> anyhow::Result<()>;
    /// Forget the last `frames` frames of the open episode.
    fn erase_last(&mut self, _frames: u32) -> anyhow::Result<()> {
        Ok(())
    }
    fn episode_end(&mut self, _end: &EpisodeEnd) -> anyhow::Result<()> {
        Ok(())
    }
}

/// A sink behind a shared handle: the owner keeps one to look at it or finish it while (and
/// after) the session drives it.
pub struct SharedSink<S: Sink>(pub std::rc::Rc<std::cell::RefCell<S>>);

impl<S: Sink> Sink for SharedSink<S> {
    fn episode_start(&mut self, start: &EpisodeStart) -> anyhow::Result<()> {
        self.0.borrow_mut().episode_start(start)
    }
    fn frame(&mut self, frame: &Frame<'_>) -> anyhow::Result<()> {
        self.0.borrow_mut().frame(frame)
    }
    fn erase_last(&mut self, frames: u32) -> anyhow::Result<()> {
        self.0.borrow_mut().erase_last(frames)
    }
    fn episode_end(&mut self, end: &EpisodeEnd) -> anyhow::Result<()> {
        self.0.borrow_mut().episode_end(end)
    }
}

/// What becomes of an episode that ends by leaving the playfield.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Crashes {
    /// Ended and kept, as any other ending (headless recording).
    #[default]
    Keep,
    /// Ended and thrown away.
    Discard,
    /// Held open for the driver's answer: Save keeps it (ending `off_playfield`), Discard
    /// throws it away, ReRecord drives the seed again. Nothing steps meanwhile.
    Ask,
}

/// Real time for a person; as fast as possible for headless runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Pacing {
    RealTime,
    AsFastAsPossible,
}

/// Which seeds episodes use.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Seeds {
    /// `first`, `first + 1`, … (a re-recorded episode keeps its seed).
    From(u64),
    /// A fresh random seed per episode (recorded, so every episode can be replayed).
    Random,
}

/// What one call of [`Session::tick`] did.
#[derive(Clone, Debug)]
pub enum Tick {
    Paused,
    Stepped,
    Ended(EpisodeEnd),
    /// The car left the playfield and [`Crashes::Ask`] holds the episode for an answer.
    Crashed,
}

struct Open {
    seed: u64,
    last: Step,
    frames: u32,
    score: f64,
    /// Left the playfield, held for the driver's answer ([`Crashes::Ask`]).
    crashed: bool,
}

pub struct Session {
    env: Env,
    driver: Box<dyn Driver>,
    sinks: Vec<Box<dyn Sink>>,
    pub pacing: Pacing,
    seeds: Seeds,
    next_seed: u64,
    pub paused: bool,
    /// Steps after which an episode is cut (the env truncates at 1000 anyway).
    pub max_steps: u32,
    pub crashes: Crashes,
    open: Option<Open>,
    /// Wall-clock deadline of the next real-time step.
    next_due: Option<Instant>,
    /// Controls for whoever owns the session (next mode, recording on/off), in order.
    requests: Vec<Control>,
}

impl Session {
    pub fn new(env: Env, driver: Box<dyn Driver>, sinks: Vec<Box<dyn Sink>>, pacing: Pacing, seeds: Seeds) -> Session {
        let next_seed = match seeds {
            Seeds::From(first) => first,
            Seeds::Random => 0,
        };
        Session {
            env,
            driver,
            sinks,
            pacing,
            seeds,
            next_seed,
            paused: false,
            max_steps: u32::MAX,
            crashes: Crashes::Keep,
            open: None,
            next_due: None,
            requests: Vec::new(),
        }
    }

    pub fn driver(&self) -> &dyn Driver {
        self.driver.as_ref()
    }

    pub fn driver_mut(&mut self) -> &mut dyn Driver {
        self.driver.as_mut()
    }

    /// The env's answer to the last step (or the reset) of the open episode: what the driver
    /// sees next.
    pub fn last_step(&self) -> Option<&Step> {
        self.open.as_ref().map(|o| &o.last)
    }

    /// The open episode's reward so far.
    pub fn score(&self) -> Option<f64> {
        self.open.as_ref().map(|o| o.score)
    }

    /// Hands the wheel to another driver (a mode switch); the open episode goes on.
    pub fn set_driver(&mut self, mut driver: Box<dyn Driver>) {
        driver.reset();
        self.driver = driver;
    }

    /// The controls the session leaves to its owner ([`Control::NextMode`],
    /// [`Control::ToggleRecording`]) asked for since the last call.
    pub fn take_requests(&mut self) -> Vec<Control> {
        std::mem::take(&mut self.requests)
    }

    pub fn world(&self) -> Option<&World> {
        self.env.world()
    }

    /// The open episode left the playfield and waits for keep / discard ([`Crashes::Ask`]).
    pub fn crashed(&self) -> bool {
        self.open.as_ref().is_some_and(|o| o.crashed)
    }

    /// The seed and frame count of the open episode.
    pub fn open_episode(&self) -> Option<(u64, u32)> {
        self.open.as_ref().map(|o| (o.seed, o.frames))
    }

    fn draw_seed(&mut self) -> u64 {
        match self.seeds {
            Seeds::From(_) => {
                let seed = self.next_seed;
                self.next_seed = self.next_seed.wrapping_add(1);
                seed
            }
            // Kept short to type when replaying an episode.
            Seeds::Random => crate::sim::env::entropy_seed() % 1_000_000_000,
        }
    }

    /// Starts an episode on `seed` (or the next of the plan), ending an open one as discarded.
    pub fn start_episode(&mut self, seed: Option<u64>) -> anyhow::Result<()> {
        if self.open.is_some() {
            self.end_episode(Ending::Discarded)?;
        }
        let seed = match seed {
            Some(seed) => seed,
            None => self.draw_seed(),
        };
        self.driver.reset();
        self.driver.episode_seed(seed);
        let last = self.env.reset(Some(seed));
        let start = EpisodeStart { seed, source: self.driver.source(), driver_settings: self.driver.settings() };
        for sink in &mut self.sinks {
            sink.episode_start(&start)?;
        }
        self.open = Some(Open { seed, last, frames: 0, score: 0.0, crashed: false });
        self.next_due = None;
        Ok(())
    }

    /// Ends the open episode now (the window's "stop recording" saves it this way).
    pub fn end_episode(&mut self, ending: Ending) -> anyhow::Result<EpisodeEnd> {
        let Some(open) = self.open.take() else {
            anyhow::bail!("no episode is open");
        };
        let world = self.env.world();
        let end = EpisodeEnd {
            seed: open.seed,
            ending,
            frames: open.frames,
            score: open.score,
            tiles: open.last.info.tiles_visited,
            tiles_total: world.map_or(0, |w| w.tiles.len()),
            driver_settings: self.driver.settings(),
        };
        for sink in &mut self.sinks {
            sink.episode_end(&end)?;
        }
        Ok(end)
    }

    /// One 50 Hz step of the open episode (starting one if none is open). In real time it
    /// first waits until the step is due.
    pub fn tick(&mut self) -> anyhow::Result<Tick> {
        if self.open.is_none() {
            self.start_episode(None)?;
        }
        if self.crashed() || self.paused {
            if self.pacing == Pacing::RealTime {
                // Poll the driver at the step rate instead of spinning.
                std::thread::sleep(Duration::from_secs_f64(DT));
            }
            // The driver may still unpause (or save, discard) while paused.
            let controls = self.driver.take_controls();
            let waiting = if self.crashed() { Tick::Crashed } else { Tick::Paused };
            return self.handle_controls(controls).map(|ended| ended.map_or(waiting, Tick::Ended));
        }
        self.pace();
        let Some(open) = self.open.as_mut() else {
            anyhow::bail!("no episode is open");
        };
        let world = if self.driver.privileged() { self.env.world() } else { None };
        let view = View { obs: &open.last.obs, sensors: &open.last.sensors, world };
        // Rounded to the f32 that datasets store, so a recorded episode replays bit for bit.
        let action = self.driver.act(&view, DT)?.map(|v| v as f32 as f64);
        let intervention = self.driver.intervening();
        let step = self
            .env
            .step(Action::Continuous(action))
            .map_err(|err| anyhow::anyhow!("the {} driver gave an invalid action: {err}", self.driver.source().name()))?;
        let Some(world) = self.env.world() else {
            anyhow::bail!("the env lost its world after a step");
        };
        let done = step.terminated || step.truncated || open.frames + 1 >= self.max_steps;
        let frame = Frame {
            index: open.frames,
            obs: &open.last.obs,
            sensors: open.last.sensors,
            action,
            class: self.driver.label().unwrap_or_else(|| ActionClass::of(action)),
            reward: step.reward,
            done,
            source: if intervention { Source::Human } else { self.driver.source() },
            intervention,
            decision: self.driver.decision(),
            activity: self.driver.activity(),
            world,
        };
        for sink in &mut self.sinks {
            sink.frame(&frame)?;
        }
        open.frames += 1;
        open.score += step.reward;
        let ending = if step.terminated {
            Some(if step.info.lap_finished == Some(true) { Ending::LapFinished } else { Ending::OffPlayfield })
        } else if done {
            Some(Ending::Truncated)
        } else {
            None
        };
        open.last = step;
        let ending = match (ending, self.crashes) {
            (Some(Ending::OffPlayfield), Crashes::Ask) => {
                open.crashed = true;
                return Ok(Tick::Crashed);
            }
            (Some(Ending::OffPlayfield), Crashes::Discard) => Some(Ending::Discarded),
            (ending, _) => ending,
        };
        if let Some(ending) = ending {
            return self.end_episode(ending).map(Tick::Ended);
        }
        let controls = self.driver.take_controls();
        Ok(self.handle_controls(controls)?.map_or(Tick::Stepped, Tick::Ended))
    }

    /// Applies episode controls that did not come from the driver (the window's buttons while
    /// the scripted expert drives); returns the episode they ended, if any.
    pub fn apply_controls(&mut self, controls: Vec<Control>) -> anyhow::Result<Option<EpisodeEnd>> {
        self.handle_controls(controls)
    }

    fn handle_controls(&mut self, controls: Vec<Control>) -> anyhow::Result<Option<EpisodeEnd>> {
        let crashed = self.crashed();
        for control in controls {
            match control {
                // A held crash is answered (erasing its last seconds first, if wanted), not resumed.
                Control::TogglePause | Control::Pause if crashed => {}
                Control::Save if crashed => return self.end_episode(Ending::OffPlayfield).map(Some),
                Control::TogglePause => self.paused = !self.paused,
                Control::Pause => self.paused = true,
                Control::NextMode | Control::ToggleRecording => self.requests.push(control),
                Control::EraseLast(seconds) => self.erase_last(seconds)?,
                Control::Save => return self.end_episode(Ending::Saved).map(Some),
                Control::Discard => return self.end_episode(Ending::Discarded).map(Some),
                Control::ReRecord => {
                    let seed = self.open.as_ref().map(|o| o.seed);
                    let end = self.end_episode(Ending::Discarded)?;
                    self.start_episode(seed)?;
                    return Ok(Some(end));
                }
            }
        }
        Ok(None)
    }

    /// Tells the sinks to drop the last `seconds` of the open episode.
    pub fn erase_last(&mut self, seconds: f64) -> anyhow::Result<()> {
        let frames = frames_in(seconds);
        for sink in &mut self.sinks {
            sink.erase_last(frames)?;
        }
        Ok(())
    }

    fn pace(&mut self) {
        if self.pacing != Pacing::RealTime {
            return;
        }
        let period = Duration::from_secs_f64(DT);
        let now = Instant::now();
        match self.next_due {
            Some(due) if due > now => std::thread::sleep(due - now),
            // More than a step late (a pause, a slow frame): start the clock again.
            Some(due) if now - due > period => self.next_due = Some(now),
            _ => {}
        }
        let base = self.next_due.unwrap_or(now);
        self.next_due = Some(base + period);
    }

    /// Drives until `episodes` episodes were kept (discarded ones are driven again on a new
    /// seed), calling `progress` after every step.
    pub fn run(&mut self, episodes: usize, mut progress: impl FnMut(&Session, &Tick)) -> anyhow::Result<Vec<EpisodeEnd>> {
        let mut kept = Vec::new();
        while kept.len() < episodes {
            let tick = self.tick()?;
            progress(self, &tick);
            if let Tick::Ended(end) = tick
                && end.ending.keep()
            {
                kept.push(end);
            }
        }
        Ok(kept)
    }

    /// Ends the open episode as discarded and hands the sinks back.
    pub fn finish(mut self) -> anyhow::Result<Vec<Box<dyn Sink>>> {
        if self.open.is_some() {
            self.end_episode(Ending::Discarded)?;
        }
        Ok(self.sinks)
    }
}
