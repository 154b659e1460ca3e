//! The window's state and its frame. The state is plain data over the headless drive loop — a
//! [`Session`] whose one sink is the [`Plugboard`] — so a test builds an [`App`] and drives the
//! real UI through `egui_kittest` without a display.
//!
//! Each frame: keys and pad buttons go to the cockpit (the same controls the headless commands
//! use), the simulation catches up with the clock at 50 Hz whatever the display's refresh, and the
//! panels draw what the session holds. Disk writes happen on the recorder's thread and Rerun
//! sends behind its queue, so a frame never waits for either.

use super::action::UiAction;
use super::dataset::DatasetPanel;
use super::panels::{AutopilotPanel, DriveInfo, DrivingView, Help, LeftPanel, LeftView, TopBar, TopBarView};
use super::plugboard::Plugboard;
use super::review::Review;
use super::{Mode, Notice};
use super::{RerunPanel, panels};
use crate::drive::autopilot::{Autopilot, Split};
use crate::drive::config::Config;
use crate::drive::expert::Expert;
use crate::drive::session::{Ending, Seeds, Session, SharedSink, Tick};
use crate::drive::teleop::{Cockpit, Input, Key, Teleop};
use crate::drive::{Control, Driver};
use crate::learn::policy::Policy;
use crate::render::{ObsMode, new_env};
use crate::sim::EnvConfig;
use crate::sim::consts::DT;
use crate::telemetry::RerunTarget;
use crate::telemetry::sink::Telemetry;
use std::cell::RefCell;
use std::path::PathBuf;
use std::rc::Rc;
use std::sync::Arc;
use std::time::Instant;

/// How many 50 Hz steps a frame owes.
#[derive(Clone, Copy, Debug)]
pub enum Clock {
    /// Wall-clock time: as many steps as have come due since the last frame, so a slow frame
    /// costs pictures, never simulated time.
    RealTime { owed: f64, last: Option<Instant>, skipped: f64 },
    /// A fixed number of steps per frame (offscreen runs and tests: reproducible).
    Fixed(u32),
}

impl Clock {
    pub fn real_time() -> Clock {
        Clock::RealTime { owed: 0.0, last: None, skipped: 0.0 }
    }

    /// A gap longer than this between frames is a stall (the window dragged or hidden, the
    /// machine suspended), not a slow frame: its time is skipped rather than driven all at once.
    /// Nor are more steps owed than this, should the steps themselves be slower than real time.
    pub const STALL: f64 = 1.0;

    /// The steps to run this frame.
    pub fn steps_due(&mut self) -> u32 {
        match self {
            Clock::Fixed(n) => *n,
            Clock::RealTime { owed, last, skipped } => {
                let now = Instant::now();
                let elapsed = last.map_or(0.0, |l| (now - l).as_secs_f64());
                *last = Some(now);
                if elapsed > Self::STALL {
                    *skipped += elapsed;
                } else {
                    *owed += elapsed;
                    if *owed > Self::STALL {
                        *skipped += *owed - Self::STALL;
                        *owed = Self::STALL;
                    }
                }
                let steps = (*owed / DT).floor();
                *owed -= steps * DT;
                steps as u32
            }
        }
    }

    /// Seconds of wall-clock time skipped after stalls, since the start.
    pub fn skipped(&self) -> f64 {
        match self {
            Clock::RealTime { skipped, .. } => *skipped,
            Clock::Fixed(_) => 0.0,
        }
    }
}

/// How the window keeps up: frame times and simulated time against wall-clock time over the last
/// [`Pace::WINDOW`] frames, for the indicator in the top bar.
#[derive(Clone, Debug, Default)]
pub struct Pace {
    /// (wall-clock seconds of the frame, seconds simulated in it, the simulation was running).
    frames: std::collections::VecDeque<(f64, f64, bool)>,
    last: Option<Instant>,
}

impl Pace {
    const WINDOW: usize = 60;

    fn frame(&mut self, simulated: f64, running: bool) {
        let now = Instant::now();
        if let Some(last) = self.last.replace(now) {
            if self.frames.len() == Self::WINDOW {
                self.frames.pop_front();
            }
            self.frames.push_back(((now - last).as_secs_f64(), simulated, running));
        }
    }

    /// Median frame time, milliseconds.
    pub fn frame_ms(&self) -> Option<f64> {
        let mut times: Vec<f64> = self.frames.iter().map(|f| f.0).collect();
        times.sort_by(f64::total_cmp);
        times.get(times.len() / 2).map(|t| t * 1e3)
    }

    /// Simulated seconds per wall-clock second while running (1.0: real time).
    pub fn real_time(&self) -> Option<f64> {
        let (wall, sim) = self.frames.iter().filter(|f| f.2).fold((0.0, 0.0), |(w, s), f| (w + f.0, s + f.1));
        (wall > 0.2).then(|| sim / wall)
    }
}

/// The open episode's seed, its tiles visited, and the frame at which that count last changed
/// (or the autopilot was handed the car).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct Progress {
    seed: u64,
    tiles: usize,
    frame: u32,
}

/// Seconds without a new tile after which the window says the autopilot is stuck.
pub const STUCK_SECONDS: f64 = 2.0;

/// How the window starts.
#[derive(Clone, Debug)]
pub struct Options {
    /// Where datasets live (`recordings/`).
    pub recordings: PathBuf,
    /// The dataset recorded into, a folder of `recordings`.
    pub dataset: String,
    /// The autopilot's checkpoint (`None`: the bundled one).
    pub model: Option<PathBuf>,
    /// The model that drives after a hand-back (`None`: the bundled one; `none`: no other).
    pub recovery_model: Option<PathBuf>,
    pub config: Config,
    /// The first episode's seed (`None`: random).
    pub seed: Option<u64>,
    pub mode: Mode,
    pub obs: ObsMode,
    pub clock: Clock,
    /// Start recording right away.
    pub record: bool,
    /// The episode review mode opens (`None`: the last one).
    pub review: Option<i64>,
    /// Hold the simulation at the start line until the person drives (or presses Space): at
    /// launch, and in Manual mode after every new episode (N, a seed, re-record, an episode's
    /// end). Off for scripted runs.
    pub wait_for_input: bool,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            recordings: PathBuf::from("recordings"),
            dataset: "window".into(),
            model: None,
            recovery_model: None,
            config: Config::default(),
            seed: None,
            mode: Mode::Manual,
            obs: ObsMode::Fast,
            clock: Clock::real_time(),
            record: false,
            review: None,
            wait_for_input: true,
        }
    }
}

/// The window: the drive loop, what drives it, and the panels. Panels hold only their own state
/// and say what the person asked for ([`UiAction`]); [`App::apply`] does it.
pub struct App {
    pub session: Session,
    pub board: Rc<RefCell<Plugboard>>,
    pub cockpit: Rc<RefCell<Cockpit>>,
    pub mode: Mode,
    /// The mode review was entered from, which leaving it with M returns to.
    before_review: Mode,
    clock: Clock,
    pub pace: Pace,
    /// Seconds skipped after stalls that the person was told of.
    told_skipped: f64,
    pub config: Config,
    pub split: Split,
    pub policy: Option<Arc<Policy>>,
    /// The model that drives after a hand-back until the car is back on the road.
    pub recovery: Option<Arc<Policy>>,
    /// Run exactly one step while paused.
    step_once: bool,
    wait_for_input: bool,
    /// The simulation waits at the start line for the person's first input.
    pub waiting: bool,
    /// Where the autopilot last made progress: how the window sees that it is stuck.
    progress: Progress,
    pub notices: Vec<Notice>,
    pub top_bar: TopBar,
    pub left: LeftPanel,
    pub dataset: DatasetPanel,
    pub driving: DrivingView,
    pub review: Option<Review>,
    pub help: Help,
}

impl App {
    pub fn new(options: Options) -> anyhow::Result<App> {
        let Options { recordings, dataset, model, recovery_model, config, seed, mode, obs, clock, record, review, wait_for_input } = options;
        let cockpit = Rc::new(RefCell::new(Cockpit::new(config.gamepad, config.record.erase_seconds)));
        let board = Plugboard::shared();
        let mut notices = Vec::new();
        let model_path = model.clone().unwrap_or_else(crate::learn::policy::bundled_model);
        let policy = match crate::learn::policy::load_policy(model.as_deref()) {
            Ok(policy) => Some(Arc::new(policy)),
            // A model that was asked for must load; without one the window still drives.
            Err(err) if model.is_some() || mode == Mode::Autopilot => return Err(err),
            Err(err) => {
                notices.push(Notice { text: format!("{err:#}"), error: true });
                None
            }
        };
        // In the window the person at the keys can always hand back.
        let recovery = match crate::learn::policy::load_recovery_policy(recovery_model.as_deref(), true) {
            Ok(policy) => policy,
            Err(err) if recovery_model.is_some() => return Err(err),
            Err(err) => {
                notices.push(Notice { text: format!("{err:#}"), error: true });
                None
            }
        };
        let dataset = DatasetPanel::open(&recordings, &dataset, &mut notices)?;
        let teleop = Teleop::new(Input::Cockpit(cockpit.clone()), config.assists);
        let seeds = seed.map_or(Seeds::Random, Seeds::From);
        let session = Session::new(
            new_env(EnvConfig::default(), obs),
            Box::new(teleop),
            vec![Box::new(SharedSink(board.clone()))],
            crate::drive::session::Pacing::AsFastAsPossible,
            seeds,
        );
        let mut app = App {
            session,
            board,
            cockpit,
            mode: Mode::Manual,
            before_review: Mode::Manual,
            clock,
            pace: Pace::default(),
            told_skipped: 0.0,
            config,
            split: Split::Full,
            policy,
            recovery,
            step_once: false,
            wait_for_input,
            waiting: false,
            progress: Progress::default(),
            notices,
            top_bar: TopBar::default(),
            left: LeftPanel { autopilot: AutopilotPanel::new(&model_path, &recordings), rerun: RerunPanel::new(&recordings, &dataset.name) },
            dataset,
            driving: DrivingView::default(),
            review: None,
            help: Help::default(),
        };
        app.session.start_episode(None)?;
        if let Some(episode) = review {
            app.open_review(episode);
        }
        app.set_mode(mode);
        if record {
            app.toggle_recording();
        }
        if wait_for_input {
            app.wait();
        }
        Ok(app)
    }

    /// Holds the simulation at the start line until the first input.
    fn wait(&mut self) {
        self.waiting = true;
        self.session.paused = true;
    }

    /// The person's first input: the simulation starts.
    fn go(&mut self) {
        if self.waiting {
            self.waiting = false;
            self.session.paused = false;
        }
    }

    pub fn notice(&mut self, text: impl Into<String>) {
        self.notices.push(Notice { text: text.into(), error: false });
    }

    pub fn error(&mut self, text: impl Into<String>) {
        self.notices.push(Notice { text: text.into(), error: true });
    }

    fn teleop(&self) -> Teleop {
        Teleop::new(Input::Cockpit(self.cockpit.clone()), self.config.assists)
    }

    /// The driver of `mode`, or why it cannot drive.
    fn driver_for(&self, mode: Mode) -> Result<Box<dyn Driver>, String> {
        Ok(match mode {
            Mode::Manual => Box::new(self.teleop()),
            Mode::Autopilot => {
                let policy = self.policy.clone().ok_or("no autopilot is loaded: load a checkpoint in the Autopilot panel")?;
                Box::new(Autopilot::with_person(policy, self.teleop(), self.split).with_recovery(self.recovery.clone()))
            }
            Mode::Expert => Box::new(Expert::new(self.config.expert)),
            Mode::Review => return Err("review does not drive".into()),
        })
    }

    /// Switches mode; the open episode goes on with the new driver. Review holds the drive loop,
    /// and leaving it leaves the session paused (Space resumes), so the car never moves off
    /// while the person's eyes are elsewhere.
    pub fn set_mode(&mut self, mode: Mode) {
        if mode == Mode::Review {
            if self.review.is_none()
                && let Some(last) = self.dataset.episodes.last().map(|e| e.index)
            {
                self.open_review(last);
            }
            if self.mode != Mode::Review {
                self.before_review = self.mode;
            }
            self.mode = Mode::Review;
            return;
        }
        match self.driver_for(mode) {
            Ok(driver) => {
                self.session.set_driver(driver);
                // Switched to mid-episode, the autopilot takes the car from whoever drove it, as
                // after a hand-back: it may be anywhere, standing, facing any way.
                if mode == Mode::Autopilot && self.board.borrow().live.frames > 0 {
                    self.session.driver_mut().overridden(true);
                }
                if self.mode == Mode::Review {
                    self.session.paused = true;
                    self.notice(format!("{}, paused: Space resumes", mode.name()));
                }
                self.mode = mode;
            }
            Err(why) => self.error(why),
        }
    }

    /// The autopilot again, after its model or split changed.
    pub fn rebuild_autopilot(&mut self) {
        if self.mode == Mode::Autopilot {
            self.set_mode(Mode::Autopilot);
        }
    }

    pub fn load_model(&mut self, path: &std::path::Path) {
        match crate::learn::policy::load_policy(Some(path)) {
            Ok(policy) => {
                self.notice(format!(
                    "autopilot: {} ({:?}, {})",
                    path.display(),
                    policy.meta.spec.arch,
                    if policy.meta.spec.sensors { "with sensors" } else { "image only" }
                ));
                self.policy = Some(Arc::new(policy));
                self.rebuild_autopilot();
            }
            Err(err) => self.error(format!("{err:#}")),
        }
    }

    /// Starts streaming the session to Rerun (from the open episode on).
    fn start_rerun(&mut self, target: RerunTarget) {
        match crate::telemetry::Streams::open(std::slice::from_ref(&target)) {
            Ok(streams) => {
                let telemetry = Telemetry::new(streams, &self.dataset.name, self.dataset.episodes.len() as u64, self.dataset.raw, 0);
                self.board.borrow_mut().plug_rerun(telemetry);
                self.notice(format!("streaming to Rerun ({target:?})"));
            }
            Err(err) => self.error(format!("{err:#}")),
        }
    }

    fn stop_rerun(&mut self) {
        let finished = self.board.borrow_mut().unplug_rerun();
        match finished {
            Ok(Some(rrd)) => self.notice(format!("wrote {} (open it with `rerun {}`)", rrd.display(), rrd.display())),
            Ok(None) => self.notice("Rerun stream stopped"),
            Err(err) => self.error(format!("{err:#}")),
        }
    }

    /// Does what the person asked for, through a panel, a key or the drive loop.
    pub fn apply(&mut self, action: UiAction) {
        match action {
            UiAction::SetMode(mode) => self.set_mode(mode),
            UiAction::TogglePause => self.session.paused = !self.session.paused,
            UiAction::StepOnce => self.step_once = true,
            UiAction::NewEpisode(seed) => self.new_episode(seed),
            UiAction::ToggleRecording => self.toggle_recording(),
            UiAction::Episode(control) => self.cockpit.borrow_mut().keyboard.push(control),
            UiAction::SetCrashes(crashes) => {
                self.config.record.crashes = crashes;
                if crashes == crate::drive::session::Crashes::Discard && self.session.crashed() {
                    self.cockpit.borrow_mut().keyboard.push(Control::Discard);
                }
            }
            UiAction::SetEraseSeconds(seconds) => {
                self.config.record.erase_seconds = seconds;
                self.cockpit.borrow_mut().set_erase_seconds(seconds);
            }
            UiAction::ToggleHelp => self.help.open = !self.help.open,
            UiAction::LoadModel(path) => self.load_model(&path),
            UiAction::SetSplit(split) => {
                self.split = split;
                self.rebuild_autopilot();
            }
            UiAction::StartRerun(target) => self.start_rerun(target),
            UiAction::StopRerun => self.stop_rerun(),
            UiAction::OpenDataset(name) => self.switch_dataset(&name),
            UiAction::Review(episode) => {
                self.open_review(episode);
                self.set_mode(Mode::Review);
            }
            UiAction::DeleteEpisode(episode) => self.delete_episode(episode),
            UiAction::Invalid(why) => self.error(why),
        }
    }

    pub fn open_review(&mut self, episode: i64) {
        match Review::open(&self.dataset.root, episode) {
            Ok(review) => self.review = Some(review),
            Err(err) => self.error(format!("cannot review episode {episode}: {err:#}")),
        }
    }

    /// Recording on: the open episode starts again from the line on its seed, recorded. Off: the
    /// recorded episode is saved as it stands.
    pub fn toggle_recording(&mut self) {
        let (armed, recording) = {
            let board = self.board.borrow();
            (board.armed, board.recording())
        };
        if armed {
            self.board.borrow_mut().armed = false;
            if recording {
                // Only what is recorded is saved: an episode whose frames were all erased, or
                // that has not moved yet, is not.
                let recorded = self.board.borrow().live.recorded.len();
                let ending = if recorded == 0 { Ending::Discarded } else { Ending::Saved };
                match self.session.end_episode(ending) {
                    Ok(end) if recorded == 0 => self.notice(format!("recording stopped; seed {} had no recorded frames, so nothing was saved", end.seed)),
                    Ok(end) => self.notice(format!("recording stopped; saving seed {} ({recorded} frames)", end.seed)),
                    Err(err) => self.error(format!("{err:#}")),
                }
            }
            return;
        }
        if !self.board.borrow().has_recorder() {
            match self.dataset.recorder() {
                Ok(recorder) => self.board.borrow_mut().plug_recorder(recorder),
                Err(err) => return self.error(format!("cannot record into {}: {err:#}", self.dataset.root.display())),
            }
        }
        self.board.borrow_mut().armed = true;
        let seed = self.session.open_episode().map(|(seed, _)| seed);
        if let Err(err) = self.session.start_episode(seed) {
            self.error(format!("{err:#}"));
        }
        self.wait_in_manual();
    }

    /// Records into another dataset of `recordings/` (the open recording is saved first).
    pub fn switch_dataset(&mut self, name: &str) {
        if self.board.borrow().armed {
            self.toggle_recording();
        }
        self.board.borrow_mut().unplug_recorder();
        self.drain_reports();
        match DatasetPanel::open(&self.dataset.recordings, name, &mut self.notices) {
            Ok(panel) => {
                // The .rrd file follows the dataset unless the person named one of their own.
                if self.left.rerun.file == RerunPanel::file_for(&self.dataset.recordings, &self.dataset.root_name()) {
                    self.left.rerun.file = RerunPanel::file_for(&panel.recordings, &panel.name);
                }
                self.dataset = panel;
                self.review = None;
            }
            Err(err) => self.error(format!("{err:#}")),
        }
    }

    /// Deletes a saved episode (the later ones are renumbered). The recorder holds the dataset
    /// while it records, so that has to stop first; otherwise it is let go for the delete and
    /// taken again after.
    pub fn delete_episode(&mut self, episode: i64) {
        self.dataset.confirm_delete = None;
        if self.board.borrow().recording() {
            return self.error("stop recording first: the recorder holds the dataset while it records (C)");
        }
        let armed = self.board.borrow().armed;
        self.board.borrow_mut().unplug_recorder();
        self.drain_reports();
        let root = self.dataset.root.clone();
        let deleted = crate::data::lerobot::Writer::open(&root).and_then(|(mut writer, _)| writer.delete_episodes(&[episode], |_, _| {}));
        match deleted {
            Ok(rows) => {
                let frames: i64 = rows.iter().map(|r| r.length).sum();
                self.notice(format!("deleted episode {episode} ({frames} frames) from {}; the later episodes are renumbered", self.dataset.name));
            }
            Err(err) => self.error(format!("cannot delete episode {episode}: {err}")),
        }
        match DatasetPanel::open(&self.dataset.recordings, &self.dataset.root_name(), &mut self.notices) {
            Ok(panel) => self.dataset = panel,
            Err(err) => self.error(format!("{err:#}")),
        }
        if self.review.as_ref().is_some_and(|r| r.episode >= episode) {
            self.review = None;
        }
        if armed {
            match self.dataset.recorder() {
                Ok(recorder) => self.board.borrow_mut().plug_recorder(recorder),
                Err(err) => {
                    self.board.borrow_mut().armed = false;
                    self.error(format!("recording stopped: {err:#}"));
                }
            }
        }
    }

    pub fn new_episode(&mut self, seed: Option<u64>) {
        if let Err(err) = self.session.start_episode(seed) {
            self.error(format!("{err:#}"));
        }
        self.wait_in_manual();
    }

    /// A new episode in Manual mode waits for the person (the autopilot and the expert go on).
    fn wait_in_manual(&mut self) {
        if self.wait_for_input && self.mode == Mode::Manual {
            self.wait();
        }
    }

    /// Saved episodes and failures reported by the recorder's thread, and what erasing took.
    fn drain_reports(&mut self) {
        let erased = std::mem::take(&mut self.board.borrow_mut().erased);
        for e in erased {
            self.notice(format!(
                "erased the last {} frames ({:.1} s, reward {:+.1}): {} frames ({:.1} s) recorded",
                e.frames,
                f64::from(e.frames) * DT,
                -e.reward,
                e.left,
                f64::from(e.left) * DT
            ));
        }
        self.dataset.drain(&mut self.notices);
        self.notices.extend(self.board.borrow_mut().errors.drain(..).map(|text| Notice { text, error: true }));
    }

    /// Keys of this frame: driving keys to the cockpit, the window's own keys handled here.
    fn handle_keys(&mut self, ctx: &egui::Context) {
        if ctx.egui_wants_keyboard_input() {
            return;
        }
        let (events, focused) = ctx.input(|i| (i.events.clone(), i.focused));
        if !focused {
            self.cockpit.borrow_mut().keyboard.release_all();
        }
        for event in events {
            let egui::Event::Key { key, pressed, repeat, modifiers, .. } = event else { continue };
            if repeat {
                continue;
            }
            if pressed && modifiers.command && key == egui::Key::Q {
                // Closing goes through `on_exit`, which saves an open recording.
                ctx.send_viewport_cmd(egui::ViewportCommand::Close);
                continue;
            }
            // The window's own keys.
            let action = match key {
                egui::Key::F1 | egui::Key::H => Some(UiAction::ToggleHelp),
                egui::Key::Period => Some(UiAction::StepOnce),
                egui::Key::N => Some(UiAction::NewEpisode(None)),
                egui::Key::M if self.mode == Mode::Review => Some(UiAction::SetMode(self.before_review)),
                _ => None,
            };
            if let Some(action) = action {
                if pressed {
                    self.apply(action);
                }
                continue;
            }
            if self.mode == Mode::Review {
                if let (Some(review), true) = (&mut self.review, pressed) {
                    review.key(key);
                }
                continue;
            }
            if let Some(key) = pitlane_key(key) {
                if pressed && matches!(key, Key::Left | Key::Right | Key::Up | Key::Down) {
                    self.go();
                }
                self.cockpit.borrow_mut().keyboard.key(key, pressed);
            }
        }
    }

    fn ended(&mut self, end: &crate::drive::session::EpisodeEnd) {
        let kept = if self.board.borrow().armed && end.ending.keep() { ", saving" } else { "" };
        self.notice(format!("seed {}: {:?} after {} frames, score {:.1}{kept}", end.seed, end.ending, end.frames, end.score));
    }

    /// Runs the steps that came due.
    fn drive(&mut self) {
        if self.mode == Mode::Review {
            self.pace.frame(0.0, false);
            return;
        }
        let mut steps = self.clock.steps_due();
        let skipped = self.clock.skipped();
        if skipped - self.told_skipped >= 0.5 {
            self.told_skipped = skipped;
            self.error(format!("the window stalled (dragged, hidden or the machine busy): the simulation skipped {skipped:.1} s in all rather than race"));
        }
        let mut stepped = 0u32;
        let step_once = std::mem::take(&mut self.step_once) && self.session.paused;
        if step_once {
            self.session.paused = false;
            steps = 1;
        }
        if self.mode == Mode::Expert {
            // The expert reads no input, so the person's controls are applied here.
            let controls = self.cockpit.borrow_mut().take_controls();
            match self.session.apply_controls(controls) {
                Ok(Some(end)) => self.ended(&end),
                Ok(None) => {}
                Err(err) => self.error(format!("{err:#}")),
            }
        }
        // Only a recorded crash is worth a question.
        self.session.crashes = if self.board.borrow().armed { self.config.record.crashes } else { crate::drive::session::Crashes::Keep };
        let running = !self.session.paused && !self.session.crashed();
        for _ in 0..steps {
            match self.session.tick() {
                Ok(Tick::Ended(end)) => {
                    stepped += u32::from(end.frames > 0);
                    self.ended(&end);
                    // The next episode (or the same seed again) starts at the line: wait there.
                    self.wait_in_manual();
                    if self.waiting {
                        break;
                    }
                }
                Ok(Tick::Stepped) => stepped += 1,
                Ok(Tick::Crashed) => {
                    stepped += 1;
                    if let Some((seed, frames)) = self.session.open_episode() {
                        self.notice(format!("seed {seed}: the car left the playfield after {frames} frames; keep the episode or discard it?"));
                    }
                    break;
                }
                Ok(Tick::Paused) => {}
                Err(err) => {
                    self.error(format!("driving stopped: {err:#}"));
                    self.session.paused = true;
                    break;
                }
            }
        }
        if step_once {
            self.session.paused = true;
        }
        self.pace.frame(f64::from(stepped) * DT, running && !step_once);
        if !self.session.paused {
            // Space (or the pad's Start) resumed: that was the first input.
            self.waiting = false;
        }
        self.track_progress();
        for request in self.session.take_requests() {
            match request {
                Control::NextMode => self.apply(UiAction::SetMode(self.mode.next())),
                Control::ToggleRecording => self.apply(UiAction::ToggleRecording),
                _ => {}
            }
        }
        if let Some(assists) = self.session.driver_mut().assists_mut() {
            assists.settings = self.config.assists;
        }
    }

    /// Frames since the autopilot last reached a new tile, counted from when it was handed the
    /// car; the person driving, or another episode, starts the count again.
    fn track_progress(&mut self) {
        let (Some((seed, frames)), Some(step)) = (self.session.open_episode(), self.session.last_step()) else { return };
        let tiles = step.info.tiles_visited;
        let person = self.board.borrow().live.intervention;
        let p = self.progress;
        if p.seed != seed || p.tiles != tiles || frames == 0 || person || self.mode != Mode::Autopilot {
            self.progress = Progress { seed, tiles, frame: frames };
        }
    }

    /// Seconds the autopilot has driven without reaching a new tile, once that is
    /// [`STUCK_SECONDS`] or more.
    pub fn stuck(&self) -> Option<f64> {
        let frames = self.session.open_episode()?.1;
        let seconds = f64::from(frames.saturating_sub(self.progress.frame)) * DT;
        (self.mode == Mode::Autopilot && seconds >= STUCK_SECONDS).then_some(seconds)
    }

    /// One frame of the window: input, the steps that came due, then the panels, each handed
    /// what it shows; what they ask for is applied once all are drawn.
    pub fn ui(&mut self, ui: &mut egui::Ui) {
        let ctx = ui.ctx().clone();
        self.handle_keys(&ctx);
        self.drive();
        self.drain_reports();
        let mut actions = Vec::new();
        let (armed, recording) = {
            let board = self.board.borrow();
            (board.armed, board.recording())
        };
        let real_time = matches!(self.clock, Clock::RealTime { .. });
        let top = TopBarView {
            mode: self.mode,
            paused: self.session.paused,
            armed,
            // What the recorder holds: the frames driven less those erased.
            recorded: recording.then(|| self.board.borrow().live.recorded.len() as f64 * DT),
            erase_seconds: self.config.record.erase_seconds,
            // Offscreen, frames are not shown in time: there is no pace to show.
            frame_ms: real_time.then(|| self.pace.frame_ms()).flatten(),
            real_time: real_time.then(|| self.pace.real_time()).flatten(),
            small: {
                let size = ctx.content_rect().size();
                size.x < super::LAYOUT_MIN[0] || size.y < super::LAYOUT_MIN[1]
            },
        };
        actions.extend(self.top_bar.ui(ui, &top));
        panels::notices(ui, &self.notices);
        {
            let board = self.board.borrow();
            let view = LeftView {
                mode: self.mode,
                split: self.split,
                live: &board.live,
                gamepad: self.cockpit.borrow().gamepad_status(),
                streaming: board.streaming(),
                recordings: &self.dataset.recordings,
                stuck: self.stuck(),
            };
            actions.extend(self.left.ui(ui, &view, &mut self.config.assists));
        }
        actions.extend(self.dataset.ui(ui, self.config.record.crashes));
        // The central panel paints its background itself, around the world view.
        let fill = ui.visuals().panel_fill;
        let frame = egui::Frame::central_panel(ui.style()).fill(egui::Color32::TRANSPARENT);
        egui::CentralPanel::default_margins().frame(frame).show(ui, |ui| {
            let background = ui.painter().add(egui::Shape::Noop);
            let view = self.central(ui);
            ui.painter().set(background, panels::background_around(ui.clip_rect(), view, fill));
        });
        if self.session.crashed() {
            actions.extend(panels::crash_question(&ctx, self.session.score().unwrap_or(0.0), self.session.open_episode().map_or(0, |(_, f)| f)));
        }
        self.help.ui(&ctx);
        for action in actions {
            self.apply(action);
        }
        if real_time {
            ctx.request_repaint();
        }
    }

    /// The central panel: review, or the driving view; returns the world view's rectangle.
    fn central(&mut self, ui: &mut egui::Ui) -> egui::Rect {
        match (self.mode, &mut self.review) {
            (Mode::Review, Some(review)) => {
                review.ui(ui);
                egui::Rect::NOTHING
            }
            (Mode::Review, None) => {
                super::review::placeholder(ui);
                egui::Rect::NOTHING
            }
            _ => {
                let (Some(world), Some(step)) = (self.session.world(), self.session.last_step()) else {
                    ui.label("starting");
                    return egui::Rect::NOTHING;
                };
                let board = self.board.borrow();
                let info = DriveInfo {
                    world,
                    step,
                    live: &board.live,
                    gray: self.mode == Mode::Autopilot && self.policy.as_ref().is_some_and(|p| p.meta.spec.input == crate::learn::nets::InputMode::Gray),
                    score: self.session.score().unwrap_or(0.0),
                    recorded_score: board.recording().then(|| board.live.recorded_reward()),
                    seed: self.session.open_episode().map_or(0, |(s, _)| s),
                    paused: self.session.paused,
                    waiting: self.waiting,
                    stuck: self.stuck(),
                };
                self.driving.ui(ui, &info)
            }
        }
    }

    /// Ends the session: an open recording is saved, the recorder finishes writing, Rerun is
    /// flushed.
    pub fn close(&mut self) {
        if self.board.borrow().recording() {
            self.toggle_recording();
        }
        self.board.borrow_mut().unplug_recorder();
        if let Err(err) = self.board.borrow_mut().unplug_rerun() {
            eprintln!("Rerun: {err:#}");
        }
        self.drain_reports();
    }
}

/// The keys the drive loop listens to, in egui's terms (arrows or WASD drive).
pub fn pitlane_key(key: egui::Key) -> Option<Key> {
    crate::drive::teleop::BINDINGS.iter().find(|b| b.keyboard.contains(&key.name())).map(|b| b.key)
}

/// The egui key that [`pitlane_key`] reads as `key` (key scripts replayed in the window).
pub fn egui_key(key: Key) -> egui::Key {
    key.binding().keyboard.first().and_then(|name| egui::Key::from_name(name)).unwrap_or(egui::Key::Escape)
}

impl eframe::App for App {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        App::ui(self, ui);
    }

    fn on_exit(&mut self) {
        self.close();
    }
}
