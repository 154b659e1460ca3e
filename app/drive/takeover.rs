//! Take-overs: a scripted person takes the wheel from whoever drives (the autopilot, the class
//! expert, a DAgger learner) and hands it back, and [`Recovery`] judges what became of the car
//! after the hand-back. `pitlane eval --takeover` reports it per scenario, `pitlane dagger
//! --takeover` has the expert label the states a person leaves the car in, and the window judges
//! its own hand-backs the same way.
//!
//! The person presses keys as one does in the window: they go through a [`Keyboard`] and the
//! [`Assists`], and while any key is held its action replaces the driver's (the autopilot's
//! `Split::Full`), so those frames are interventions with source `human`. The driver is asked
//! every step all the same, so it keeps following the car (the expert's position on the track,
//! DAgger's labels). Each episode's plan — when, which side, how long — is drawn from its seed.

use super::assists::{AssistSettings, Assists, RawCommand};
use super::expert::{Locator, car_heading, curvature, road_direction, wrap};
use super::session::{Ending, EpisodeEnd, EpisodeStart, Frame, Sink};
use super::teleop::{Key, Keyboard};
use super::{Control, Decision, Driver, Source, View};
use crate::data::codec::ActionClass;
use crate::sim::consts::{FPS, TRACK_WIDTH};
use crate::sim::env::World;
use crate::sim::rng::Pcg64;
use serde::Serialize;

/// What the scripted person does.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Scenario {
    BrakeToStop,
    Swerve,
    ParkOffroad,
    Spin,
    LateBrake,
}

impl Scenario {
    pub const ALL: [Scenario; 5] = [Scenario::BrakeToStop, Scenario::Swerve, Scenario::ParkOffroad, Scenario::Spin, Scenario::LateBrake];

    pub fn name(self) -> &'static str {
        match self {
            Scenario::BrakeToStop => "brake-to-stop",
            Scenario::Swerve => "swerve",
            Scenario::ParkOffroad => "park-offroad",
            Scenario::Spin => "spin",
            Scenario::LateBrake => "late-brake",
        }
    }

    /// What the person does.
    pub fn what(self) -> &'static str {
        match self {
            Scenario::BrakeToStop => "brakes to a standstill at a random step and holds it 1–3 s",
            Scenario::Swerve => "full lock to one side for 0.3–1 s at speed, often onto the grass",
            Scenario::ParkOffroad => "slows down, steers off the road onto the grass and stops there for 0.5–2 s",
            Scenario::Spin => "full lock with gas at speed until the car points 120° off the road, then stops",
            Scenario::LateBrake => "brakes with locked wheels for 0.5–1.5 s inside a corner",
        }
    }

    pub fn parse(name: &str) -> Option<Scenario> {
        Scenario::ALL.into_iter().find(|s| s.name() == name)
    }

    /// `all`, or scenario names separated by commas.
    pub fn parse_list(text: &str) -> anyhow::Result<Vec<Scenario>> {
        if text.trim() == "all" {
            return Ok(Scenario::ALL.to_vec());
        }
        let names = || Scenario::ALL.map(Scenario::name).join(", ");
        text.split(',')
            .map(|name| {
                Scenario::parse(name.trim())
                    .ok_or_else(|| anyhow::anyhow!("unknown take-over scenario {:?}: use all, or one or more of {}", name.trim(), names()))
            })
            .collect()
    }

    /// The window's default assists, but for the spin, whose gas at full lock the gas cut would
    /// take away (a person provoking a spin has switched it off).
    fn assists(self) -> AssistSettings {
        let mut settings = AssistSettings::default();
        if self == Scenario::Spin {
            settings.gas_cut.enabled = false;
        }
        settings
    }
}

/// Below this speed (units/s) the car stands still.
const STILL: f64 = 1.0;
/// The speed (units/s) the person slows to before steering off the road to park.
const SLOW: f64 = 30.0;
/// The speed (units/s) at which the person swerves, spins or brakes late.
const AT_SPEED: f64 = 40.0;
/// The curvature (1/units) of a corner worth braking in: a radius of 30 units or less.
const CORNER: f64 = 1.0 / 30.0;

fn steps(seconds: f64) -> u32 {
    (seconds * FPS).round() as u32
}

/// One episode's plan, drawn from its seed.
#[derive(Clone, Copy, Debug)]
struct Plan {
    /// The first step the person may act at.
    start: u32,
    /// Steer towards: −1 left, +1 right (the env's sign).
    side: f64,
    /// How long the scenario's main action lasts, in steps (the hold at a standstill, the lock,
    /// the late brake).
    steps: u32,
}

impl Plan {
    fn draw(scenario: Scenario, seed: u64) -> Plan {
        let mut rng = Pcg64::from_seed(seed);
        let start = rng.uniform(120.0, 480.0).round() as u32;
        let side = if rng.random() < 0.5 { -1.0 } else { 1.0 };
        let (low, high) = match scenario {
            Scenario::BrakeToStop => (1.0, 3.0),
            Scenario::Swerve => (0.3, 1.0),
            Scenario::ParkOffroad => (0.5, 2.0),
            Scenario::Spin => (0.5, 0.5),
            Scenario::LateBrake => (0.5, 1.5),
        };
        Plan { start, side, steps: steps(rng.uniform(low, high)) }
    }
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Stage {
    /// Hands off, until the plan's step and the moment the scenario needs.
    Wait,
    /// Braking until the car stands still, for at most `left` more steps.
    Stop { left: u32 },
    /// Holding the brake at a standstill.
    Hold { left: u32 },
    /// Full lock (with gas, in the spin).
    Lock { left: u32 },
    /// Braking to a crawl on the road, to steer off it.
    Slow { left: u32 },
    /// Steering off the road and onto the grass.
    Leave { left: u32 },
    /// Braking with locked wheels.
    Brake { left: u32 },
    /// Let go: the driver has the car again.
    Done,
}

/// What the person sees of the car.
struct Seen {
    speed: f64,
    /// The car's heading against the road's direction, radians (positive: turned left).
    heading_error: f64,
    on_road: bool,
    /// Distance from the centre line (units).
    offset: f64,
    /// The sharpest curvature within the next 8 points (1/units).
    corner: f64,
}

/// The road's view of the car: where it is on the track and how it moves against it.
fn seen(world: &World, position: &mut Locator) -> Seen {
    let points = &world.track.points;
    let pose = world.car.hull_pose();
    let [vx, vy] = world.car.hull_linvel();
    let i = position.locate(points, pose.x, pose.y);
    let n = points.len().max(1);
    let offset = points.get(i).map_or(0.0, |p| (p.x - pose.x).hypot(p.y - pose.y));
    let corner = (0..8).map(|k| curvature(points, (i + k) % n)).fold(0.0, f64::max);
    Seen { speed: vx.hypot(vy), heading_error: wrap(car_heading(world) - road_direction(points, i)), on_road: world.car.on_road(), offset, corner }
}

/// The scripted person of one scenario.
#[derive(Clone, Debug)]
pub struct Person {
    scenario: Scenario,
    plan: Plan,
    stage: Stage,
    step: u32,
    position: Locator,
}

/// The driving keys a person holds: left, right, gas, brake.
type Held = [bool; 4];

impl Person {
    pub fn new(scenario: Scenario, seed: u64) -> Person {
        Person { scenario, plan: Plan::draw(scenario, seed), stage: Stage::Wait, step: 0, position: Locator::new(3, 5) }
    }

    /// The person has let go for good.
    pub fn done(&self) -> bool {
        self.stage == Stage::Done
    }

    /// The keys held for the next step, seeing the world as it is now.
    fn keys(&mut self, world: &World) -> Held {
        let s = seen(world, &mut self.position);
        let step = self.step;
        self.step += 1;
        self.stage = self.next(&s, step);
        let side = if self.plan.side < 0.0 { [true, false, false, false] } else { [false, true, false, false] };
        let brake = [false, false, false, true];
        match self.stage {
            Stage::Wait | Stage::Done => [false; 4],
            Stage::Stop { .. } | Stage::Hold { .. } | Stage::Brake { .. } | Stage::Slow { .. } => brake,
            Stage::Lock { .. } => [side[0], side[1], self.scenario == Scenario::Spin, false],
            Stage::Leave { .. } => {
                // Turned towards the side by less than 30°: keep steering; then straight on, with gas.
                let away = -self.plan.side * s.heading_error;
                if away < 30f64.to_radians() { side } else { [false, false, true, false] }
            }
        }
    }

    fn next(&self, s: &Seen, step: u32) -> Stage {
        let plan = self.plan;
        match self.stage {
            Stage::Wait => {
                let ready = match self.scenario {
                    Scenario::BrakeToStop | Scenario::ParkOffroad => s.speed >= 20.0,
                    Scenario::Swerve | Scenario::Spin => s.speed >= AT_SPEED,
                    Scenario::LateBrake => s.speed >= AT_SPEED && s.corner >= CORNER,
                };
                // A car that never gets there (stuck, crawling) is taken over all the same.
                if !(step >= plan.start && ready || step >= plan.start + steps(5.0)) {
                    return Stage::Wait;
                }
                match self.scenario {
                    Scenario::BrakeToStop => Stage::Stop { left: steps(5.0) },
                    Scenario::Swerve => Stage::Lock { left: plan.steps },
                    Scenario::ParkOffroad => Stage::Slow { left: steps(3.0) },
                    Scenario::Spin => Stage::Lock { left: steps(3.0) },
                    Scenario::LateBrake => Stage::Brake { left: plan.steps },
                }
            }
            Stage::Stop { left } if s.speed < STILL || left == 0 => Stage::Hold { left: plan.steps },
            Stage::Stop { left } => Stage::Stop { left: left - 1 },
            Stage::Lock { left } if self.scenario == Scenario::Spin && (s.heading_error.abs() >= 120f64.to_radians() || left == 0) => {
                Stage::Stop { left: steps(3.0) }
            }
            Stage::Slow { left } if s.speed < SLOW || left == 0 => Stage::Leave { left: steps(4.0) },
            Stage::Slow { left } => Stage::Slow { left: left - 1 },
            Stage::Leave { left } if !s.on_road && s.offset >= TRACK_WIDTH + 2.0 || left == 0 => Stage::Stop { left: steps(5.0) },
            Stage::Leave { left } => Stage::Leave { left: left - 1 },
            Stage::Hold { left: 0 } | Stage::Lock { left: 0 } | Stage::Brake { left: 0 } | Stage::Done => Stage::Done,
            Stage::Hold { left } => Stage::Hold { left: left - 1 },
            Stage::Lock { left } => Stage::Lock { left: left - 1 },
            Stage::Brake { left } => Stage::Brake { left: left - 1 },
        }
    }
}

/// A driver with a scripted person beside it who takes over once an episode and lets go.
pub struct Takeover {
    inner: Box<dyn Driver>,
    scenarios: Vec<Scenario>,
    person: Person,
    keyboard: Keyboard,
    assists: Assists,
    intervening: bool,
}

impl Takeover {
    /// `inner` drives; each episode the person of one of `scenarios` (the seed picks, when there
    /// are several) takes over. An empty list means every scenario.
    pub fn new(inner: Box<dyn Driver>, scenarios: Vec<Scenario>) -> Takeover {
        let scenarios = if scenarios.is_empty() { Scenario::ALL.to_vec() } else { scenarios };
        let first = scenarios[0];
        Takeover { inner, person: Person::new(first, 0), scenarios, keyboard: Keyboard::new(0.0), assists: Assists::new(first.assists()), intervening: false }
    }

    /// The scenario of the open episode.
    pub fn scenario(&self) -> Scenario {
        self.person.scenario
    }
}

impl Driver for Takeover {
    fn source(&self) -> Source {
        self.inner.source()
    }

    /// The person looks at the car and the road.
    fn privileged(&self) -> bool {
        true
    }

    fn reset(&mut self) {
        self.inner.reset();
        self.keyboard.release_all();
        self.assists.reset();
        self.intervening = false;
    }

    fn episode_seed(&mut self, seed: u64) {
        self.inner.episode_seed(seed);
        let scenario = self.scenarios[(seed % self.scenarios.len() as u64) as usize];
        self.person = Person::new(scenario, seed);
        self.assists = Assists::new(scenario.assists());
    }

    fn act(&mut self, view: &View<'_>, dt: f64) -> anyhow::Result<[f64; 3]> {
        let world = view.privileged_world()?;
        let inner_view = View { obs: view.obs, sensors: view.sensors, world: if self.inner.privileged() { view.world } else { None } };
        let driven = self.inner.act(&inner_view, dt)?;
        let [left, right, gas, brake] = self.person.keys(world);
        for (key, held) in [(Key::Left, left), (Key::Right, right), (Key::Up, gas), (Key::Down, brake)] {
            self.keyboard.key(key, held);
        }
        let raw = self.keyboard.command();
        let assisted = self.assists.apply(raw, dt);
        self.intervening = raw != RawCommand::default();
        self.inner.overridden(self.intervening);
        Ok(if self.intervening { assisted } else { driven })
    }

    fn decision(&self) -> Option<Decision> {
        self.inner.decision()
    }

    fn activity(&self) -> Option<&'static str> {
        self.inner.activity()
    }

    fn intervening(&self) -> bool {
        self.intervening || self.inner.intervening()
    }

    fn label(&self) -> Option<ActionClass> {
        self.inner.label()
    }

    fn take_controls(&mut self) -> Vec<Control> {
        self.inner.take_controls()
    }

    fn settings(&self) -> serde_json::Value {
        serde_json::json!({ "takeover": self.person.scenario, "assists": self.assists.settings, "driver": self.inner.settings() })
    }
}

/// Units a car may drive against the road's direction, on the road, after the hand-back before it
/// counts as driving the wrong way: a U-turn on the road needs less than half of this.
const WRONG_WAY: f64 = 50.0;
/// Back on the road means: a wheel on a tile, at least this speed (units/s), and moving within
/// 45° of the road's direction.
const ROLLING: f64 = 10.0;

/// The moment the person let go.
#[derive(Clone, Debug)]
struct HandBack {
    step: u32,
    /// The tiles from where the car was to the end of the lap that were not yet visited: what is
    /// left for the driver (tiles the person drove past on the grass are behind it).
    ahead: Vec<usize>,
}

/// What became of a hand-back, as the evaluator reports it.
#[derive(Clone, Debug, Serialize)]
pub struct Outcome {
    /// The step at which the person let go (`None`: the episode ended before).
    pub handed_back_at: Option<u32>,
    /// Tiles not yet visited at the hand-back between the car and the end of the lap.
    pub tiles_left: usize,
    /// Of those, the tiles visited by the end of the episode.
    pub tiles_after: usize,
    /// Seconds from the hand-back until the car was back on the road, driving the right way.
    pub recover_seconds: Option<f64>,
    /// After the hand-back the car drove more than 50 units against the road's direction, on the
    /// road: it turned round.
    pub wrong_way: bool,
    /// Back on the road the right way, never the wrong way, and then 95% of the tiles left
    /// visited (or the lap finished) within the episode.
    pub recovered: bool,
}

/// Judges a hand-back frame by frame: where the person let go, whether and when the car got
/// back on the road the right way, whether it turned round. The last take-over is the one judged.
#[derive(Clone, Debug)]
pub struct Recovery {
    position: Locator,
    taken: bool,
    handed_back: Option<HandBack>,
    /// Of the tiles ahead at the hand-back, those visited since.
    tiles_after: usize,
    /// Units driven against the road's direction on the road since the hand-back.
    backwards: f64,
    back_on_road: Option<u32>,
    wrong_way: bool,
}

impl Default for Recovery {
    fn default() -> Self {
        Recovery::new()
    }
}

impl Recovery {
    pub fn new() -> Recovery {
        Recovery { position: Locator::new(3, 5), taken: false, handed_back: None, tiles_after: 0, backwards: 0.0, back_on_road: None, wrong_way: false }
    }

    /// The frame `index` was driven (`intervention`: by the person); `world` is after its step.
    pub fn frame(&mut self, index: u32, intervention: bool, world: &World) {
        let points = &world.track.points;
        let pose = world.car.hull_pose();
        let point = self.position.locate(points, pose.x, pose.y);
        if intervention {
            if self.handed_back.is_some() {
                // A new take-over: its hand-back is judged afresh (the window's person may take
                // the wheel many times).
                *self = Recovery { position: self.position.clone(), ..Recovery::new() };
            }
            self.taken = true;
            return;
        }
        if !self.taken {
            return;
        }
        let hand = self.handed_back.get_or_insert_with(|| {
            // The point is followed from step to step, 3 behind to 5 ahead (a car moves less than
            // one a step), so it never jumps to the other side of a hairpin.
            let ahead = (point.min(world.tiles.len())..world.tiles.len()).filter(|&t| !world.tiles[t].visited).collect();
            HandBack { step: index, ahead }
        });
        self.tiles_after = hand.ahead.iter().filter(|&&t| world.tiles[t].visited).count();
        // On the road, the tile under a wheel says which way the road runs (tile t runs from
        // point t − 1 to point t).
        let Some(&tile) = world.car.wheels.iter().find_map(|w| w.tiles.first()) else { return };
        let n = points.len().max(1);
        let direction = road_direction(points, (tile + n - 1) % n);
        let [vx, vy] = world.car.hull_linvel();
        let along = vx * direction.cos() + vy * direction.sin();
        self.backwards += (-along).max(0.0) / FPS;
        if self.backwards > WRONG_WAY {
            self.wrong_way = true;
        }
        if self.back_on_road.is_none() && vx.hypot(vy) >= ROLLING && along >= vx.hypot(vy) * 45f64.to_radians().cos() {
            self.back_on_road = Some(index);
        }
    }

    /// The person has let go and the car is not yet back on the road the right way.
    pub fn recovering(&self) -> bool {
        self.handed_back.is_some() && self.back_on_road.is_none()
    }

    /// The step at which the person last let go.
    pub fn handed_back_at(&self) -> Option<u32> {
        Some(self.handed_back.as_ref()?.step)
    }

    /// Seconds since the hand-back that it took to get back on the road, once it did.
    pub fn back_after(&self) -> Option<f64> {
        Some(f64::from(self.back_on_road? - self.handed_back.as_ref()?.step) / FPS)
    }

    pub fn wrong_way(&self) -> bool {
        self.wrong_way
    }

    /// The verdict at the end of the episode (`lap_finished`: it ended with the lap).
    pub fn outcome(&self, lap_finished: bool) -> Outcome {
        let Some(hand) = &self.handed_back else {
            return Outcome { handed_back_at: None, tiles_left: 0, tiles_after: 0, recover_seconds: None, wrong_way: false, recovered: false };
        };
        let (tiles_left, tiles_after) = (hand.ahead.len(), self.tiles_after);
        let covered = lap_finished || tiles_after * 100 >= tiles_left * 95;
        let recover_seconds = self.back_after();
        Outcome {
            handed_back_at: Some(hand.step),
            tiles_left,
            tiles_after,
            recover_seconds,
            wrong_way: self.wrong_way,
            recovered: recover_seconds.is_some() && !self.wrong_way && covered,
        }
    }
}

/// [`Recovery`] as a sink: judges each episode it sees; `outcome` holds the last one's verdict.
#[derive(Default)]
pub struct Judge {
    recovery: Recovery,
    pub outcome: Option<Outcome>,
}

impl Sink for Judge {
    fn episode_start(&mut self, _start: &EpisodeStart) -> anyhow::Result<()> {
        self.recovery = Recovery::new();
        self.outcome = None;
        Ok(())
    }

    fn frame(&mut self, frame: &Frame<'_>) -> anyhow::Result<()> {
        self.recovery.frame(frame.index, frame.intervention, frame.world);
        Ok(())
    }

    fn episode_end(&mut self, end: &EpisodeEnd) -> anyhow::Result<()> {
        self.outcome = Some(self.recovery.outcome(end.ending == Ending::LapFinished));
        Ok(())
    }
}
