//! The drive loop, the scripted expert and evaluation.

use pitlane::data::codec::ActionClass;
use pitlane::drive::eval;
use pitlane::drive::expert::{ClassExpert, Expert, ExpertConfig};
use pitlane::drive::session::{Ending, EpisodeEnd, EpisodeStart, Frame, Pacing, Seeds, Session, Sink, Tick};
use pitlane::drive::{Control, Driver, Source, View};
use pitlane::render::{ObsMode, new_env};
use pitlane::sim::EnvConfig;
use std::sync::{Arc, Mutex};

#[derive(Debug, Clone, PartialEq)]
enum Event {
    Start(u64),
    Frame(u32, bool),
    Erase(u32),
    End(Ending, u32),
}

/// A sink that writes down what it is told.
struct Log(Arc<Mutex<Vec<Event>>>);

impl Sink for Log {
    fn episode_start(&mut self, start: &EpisodeStart) -> anyhow::Result<()> {
        self.0.lock().unwrap().push(Event::Start(start.seed));
        Ok(())
    }
    fn frame(&mut self, frame: &Frame<'_>) -> anyhow::Result<()> {
        assert_eq!(frame.obs.len(), 96 * 96 * 3);
        self.0.lock().unwrap().push(Event::Frame(frame.index, frame.done));
        Ok(())
    }
    fn erase_last(&mut self, frames: u32) -> anyhow::Result<()> {
        self.0.lock().unwrap().push(Event::Erase(frames));
        Ok(())
    }
    fn episode_end(&mut self, end: &EpisodeEnd) -> anyhow::Result<()> {
        self.0.lock().unwrap().push(Event::End(end.ending, end.frames));
        Ok(())
    }
}

/// Standing still (so the car neither laps nor leaves), and the given controls at the given steps.
struct Scripted {
    step: u32,
    controls: Vec<(u32, Control)>,
    pending: Vec<Control>,
}

impl Driver for Scripted {
    fn source(&self) -> Source {
        Source::Human
    }
    fn act(&mut self, view: &View<'_>, _dt: f64) -> anyhow::Result<[f64; 3]> {
        assert!(view.world.is_none(), "a non-privileged driver never sees the world");
        self.step += 1;
        let now: Vec<Control> = self.controls.iter().filter(|(s, _)| *s == self.step).map(|(_, c)| *c).collect();
        self.pending.extend(now);
        Ok([0.0, 0.0, 0.0])
    }
    fn take_controls(&mut self) -> Vec<Control> {
        std::mem::take(&mut self.pending)
    }
}

fn session(controls: Vec<(u32, Control)>) -> (Session, Arc<Mutex<Vec<Event>>>) {
    let log = Arc::new(Mutex::new(Vec::new()));
    let driver = Box::new(Scripted { step: 0, controls, pending: Vec::new() });
    let env = new_env(EnvConfig::default(), ObsMode::Off);
    let session = Session::new(env, driver, vec![Box::new(Log(log.clone()))], Pacing::AsFastAsPossible, Seeds::From(7));
    (session, log)
}

#[test]
fn save_ends_the_episode_and_the_next_seed_follows() {
    let (mut s, log) = session(vec![(5, Control::Save)]);
    let ended = s.run(2, |_, _| {}).unwrap();
    assert_eq!(ended[0].ending, Ending::Saved);
    assert_eq!(ended[0].frames, 5);
    assert_eq!(ended[1].seed, 8);
    assert_eq!(ended[1].ending, Ending::Truncated);
    assert_eq!(ended[1].frames, 1000, "the env's TimeLimit");
    let log = log.lock().unwrap();
    assert_eq!(log[0], Event::Start(7));
    assert_eq!(log[5], Event::Frame(4, false));
    assert_eq!(log[6], Event::End(Ending::Saved, 5));
    assert!(log.contains(&Event::Frame(999, true)), "the last frame of a truncated episode is done");
}

#[test]
fn re_record_discards_and_drives_the_same_seed_again() {
    let (mut s, log) = session(vec![(3, Control::ReRecord), (10, Control::Discard), (20, Control::Save)]);
    let ended = s.run(1, |_, _| {}).unwrap();
    let log = log.lock().unwrap();
    let starts: Vec<&Event> = log.iter().filter(|e| matches!(e, Event::Start(_))).collect();
    // Seed 7 re-recorded as 7; after the discard a new seed (8).
    assert_eq!(starts, vec![&Event::Start(7), &Event::Start(7), &Event::Start(8)]);
    assert_eq!(ended.len(), 1);
    assert_eq!((ended[0].seed, ended[0].ending, ended[0].frames), (8, Ending::Saved, 10));
}

#[test]
fn a_mode_switch_hands_the_wheel_over_mid_episode() {
    let (mut s, log) = session(vec![(3, Control::NextMode)]);
    for _ in 0..3 {
        s.tick().unwrap();
    }
    assert_eq!(s.take_requests(), vec![Control::NextMode]);
    assert!(s.take_requests().is_empty(), "asked once");
    s.set_driver(Box::new(Expert::new(ExpertConfig::default())));
    assert_eq!(s.driver().source(), Source::Expert);
    s.tick().unwrap();
    assert_eq!(s.open_episode(), Some((7, 4)), "the same episode goes on");
    assert_eq!(log.lock().unwrap().iter().filter(|e| matches!(e, Event::Start(_))).count(), 1);
}

#[test]
fn pause_stops_the_clock_and_erase_reaches_the_sinks() {
    let (mut s, log) = session(vec![(4, Control::EraseLast(0.04)), (6, Control::TogglePause)]);
    for _ in 0..6 {
        assert!(matches!(s.tick().unwrap(), Tick::Stepped));
    }
    assert!(s.paused);
    assert!(matches!(s.tick().unwrap(), Tick::Paused));
    assert_eq!(s.open_episode(), Some((7, 6)));
    s.paused = false;
    assert!(matches!(s.tick().unwrap(), Tick::Stepped));
    assert!(log.lock().unwrap().contains(&Event::Erase(2)), "0.04 s is 2 frames at 50 Hz");
}

#[test]
fn real_time_pacing_runs_at_50_hz() {
    let (mut s, _) = session(vec![]);
    s.pacing = Pacing::RealTime;
    s.tick().unwrap();
    let t = std::time::Instant::now();
    for _ in 0..25 {
        s.tick().unwrap();
    }
    let elapsed = t.elapsed().as_secs_f64();
    // 25 steps of 20 ms: half a second of simulated time takes half a second.
    assert!(elapsed >= 0.48, "{elapsed} s");
}

#[test]
fn the_expert_finishes_laps_above_900_on_unseen_seeds() {
    // Seeds far from the 0..100 it was tuned on.
    let seeds: Vec<u64> = (5000..5008).collect();
    let report = eval::evaluate(&seeds, 1000, ObsMode::Off, || Box::new(Expert::new(ExpertConfig::default())), &|| {}).unwrap();
    assert_eq!(report.laps_finished, seeds.len(), "{:?}", report.episodes);
    assert!(report.mean >= 900.0, "mean {} ({:?})", report.mean, report.episodes);
    for e in &report.episodes {
        assert_eq!(e.tiles, e.tiles_total, "seed {} missed tiles", e.seed);
        assert!((e.score - (1000.0 - 0.1 * e.steps as f64)).abs() < 1e-6, "score = 1000 − 0.1·steps when every tile is visited");
    }
}

#[test]
fn the_class_expert_drives_laps_with_the_seven_classes_only() {
    let seeds: Vec<u64> = (5000..5004).collect();
    let report = eval::evaluate(&seeds, 1000, ObsMode::Off, || Box::new(ClassExpert(Expert::new(ExpertConfig::default()))), &|| {}).unwrap();
    assert_eq!(report.laps_finished, seeds.len(), "{:?}", report.episodes);
    assert!(report.mean >= 890.0, "mean {}", report.mean);
    // Every action it sends is one of the codec's seven.
    let env = new_env(EnvConfig::default(), ObsMode::Off);
    let log = Arc::new(Mutex::new(Vec::new()));
    let mut s = Session::new(
        env,
        Box::new(ClassExpert(Expert::new(ExpertConfig::default()))),
        vec![Box::new(Actions(log.clone()))],
        Pacing::AsFastAsPossible,
        Seeds::From(5000),
    );
    s.max_steps = 300;
    s.run(1, |_, _| {}).unwrap();
    let actions = log.lock().unwrap();
    assert_eq!(actions.len(), 300);
    assert!(actions.iter().all(|(a, c)| *a == c.action().map(|v| v as f32 as f64)), "actions are class actions (as the loop rounds them to f32)");
    let turns = actions.iter().filter(|(_, c)| matches!(c, ActionClass::Left | ActionClass::Right)).count();
    assert!(turns > 10 && actions.iter().any(|(_, c)| *c == ActionClass::Accelerate), "it steers and accelerates");
}

#[test]
fn the_class_expert_keeps_its_gas_through_small_corrections() {
    // Each turn class cuts the gas, which climbs back by 0.1 a step: holding the wheel through
    // corrections of less than `class_gas_hold` keeps the car accelerating. Over the paper's
    // 600 steps it gets further round, on seeds it was not tuned on.
    let seeds: Vec<u64> = (5000..5004).collect();
    let class_expert = |hold: f64| {
        move || -> Box<dyn pitlane::drive::Driver> { Box::new(ClassExpert(Expert::new(ExpertConfig { class_gas_hold: hold, ..ExpertConfig::default() }))) }
    };
    let held = eval::evaluate(&seeds, 600, ObsMode::Off, class_expert(ExpertConfig::default().class_gas_hold), &|| {}).unwrap();
    let corrected = eval::evaluate(&seeds, 600, ObsMode::Off, class_expert(0.0), &|| {}).unwrap();
    for (h, c) in held.episodes.iter().zip(&corrected.episodes) {
        assert!(h.tiles > c.tiles, "seed {}: {} tiles with the hold, {} without", h.seed, h.tiles, c.tiles);
    }
    assert!(held.mean > corrected.mean + 20.0, "{} against {}", held.mean, corrected.mean);
}

/// Every frame's action and label.
type Labelled = ([f64; 3], ActionClass);
struct Actions(Arc<Mutex<Vec<Labelled>>>);

impl Sink for Actions {
    fn episode_start(&mut self, _: &EpisodeStart) -> anyhow::Result<()> {
        Ok(())
    }
    fn frame(&mut self, frame: &Frame<'_>) -> anyhow::Result<()> {
        self.0.lock().unwrap().push((frame.action, frame.class));
        Ok(())
    }
    fn episode_end(&mut self, _: &EpisodeEnd) -> anyhow::Result<()> {
        Ok(())
    }
}

#[test]
fn evaluation_is_deterministic_and_matches_a_session() {
    let a = eval::evaluate(&[3], 1000, ObsMode::Off, || Box::new(Expert::new(ExpertConfig::default())), &|| {}).unwrap();
    let b = eval::evaluate(&[3], 1000, ObsMode::Fast, || Box::new(Expert::new(ExpertConfig::default())), &|| {}).unwrap();
    assert_eq!(a.episodes[0].score, b.episodes[0].score, "pictures do not change physics");
    let env = new_env(EnvConfig::default(), ObsMode::Off);
    let mut s = Session::new(env, Box::new(Expert::new(ExpertConfig::default())), vec![], Pacing::AsFastAsPossible, Seeds::From(3));
    let ended = s.run(1, |_, _| {}).unwrap();
    assert_eq!(ended[0].score, a.episodes[0].score);
    assert_eq!(ended[0].frames, a.episodes[0].steps);
    assert_eq!(ended[0].ending, Ending::LapFinished);
}
