//! What the autopilot does after a person hands the car back: the way back to the road.
//!
//! A net trained on clean laps has never seen a car standing still, on the grass or facing the
//! wrong way, and one trained on those states as well drives clean laps worse (docs/autopilot.md).
//! So the autopilot keeps both: its lap model drives until a person takes the wheel; from the
//! hand-back the recovery model drives wherever the car is in trouble — off the road, slower than
//! a roll, pointing across the road — and the lap model wherever it rolls along the road the
//! right way, until it has done so at speed for half a second. Without a take-over the lap model
//! drives every step, so a clean lap is the lap model's own.
//!
//! Neither net can tell from one frame which way along the road is forward once the car has been
//! turned round: a stretch of road looks the same both ways. The autopilot remembers it. Its
//! [`Odometry`] integrates the gyro into a heading, turns the direction of travel after it as
//! fast as the tyres' grip allows, and integrates the speed along that into a position (sensors
//! the nets see too, and the car's friction; no track knowledge), and it keeps
//! - the course: the direction of travel averaged over the last [`COURSE_UNITS`] driven, followed
//!   until a person takes the wheel and, after that, whenever the car rolls along the road within
//!   90° of it (road grey beside the car in the observation), so the road's bends turn it and a
//!   spin, a swerve or a U-turn (tighter than any bend, and sliding: the car's heading turns
//!   faster than its travel) leave it behind;
//! - the path: where the lap model drove along the road, a point every [`PATH_STEP`] units (after
//!   a hand-back only once the shades have said the car drives the lap's way again).
//!
//! After a hand-back:
//!
//! - on the road, the course is set again where it disagrees with what says better which way is
//!   forward: the road's shades ahead ([`facing_along_road`], the tiles not yet driven over), or
//!   else the way the lap model drove this stretch before (the path within [`PATH_MATCH`]);
//! - on the road, pointing more than [`TURN_ROUND`] off the course, the car faces back the way it
//!   came: it is turned round towards the course (braking with straight wheels first while it
//!   still slides) until it points within [`TURNED`] of it;
//! - standing still for half a second, it pulls away straight ahead;
//! - with too little road in sight to steer by it heads back towards the nearest point of the
//!   path, until it is within [`PATH_MATCH`] of it;
//! - otherwise on the grass the recovery model finds the road; where it has gone round in circles
//!   ([`CIRCLED`]), the lap model tries, and the two take turns until the car is back on the road;
//! - back on the road, for the rest of the episode, shades that say for [`WATCH_STEPS`] steps in a
//!   row that the car drives the lap backwards turn it round again, and so does driving against
//!   the path's direction ([`PATH_AGAINST`]) for [`PATH_AGAINST_STEPS`]; a lap model that leaves
//!   the road for [`OFF_ROAD_STEPS`] hands the car to the recovery again.
//!
//! The window's autopilot, switched to in the middle of an episode, starts as after a hand-back.
//!
//! What it cannot know is which stretch of road it reaches where the shades are gone and the
//! odometry is too far out to say: sent spinning across the grass inside a hairpin, the car may
//! join the stretch that runs the other way, in the course's direction.

use super::View;
use super::expert::wrap;
use crate::data::pipeline::{BAR_ROW, SIDE};
use crate::learn::policy::{Decision, Policy};
use crate::sim::consts::GRASS_FRICTION_FACTOR;
use crate::sim::env::Sensors;
use std::f64::consts::{FRAC_PI_2, PI};
use std::sync::Arc;

/// Pointing further than this from the course, on the road, the car faces back the way it came.
const TURN_ROUND: f64 = 100.0 * PI / 180.0;
/// A turn round ends when the car points within this of the course.
const TURNED: f64 = 45.0 * PI / 180.0;
/// A turn round is made at full lock below this speed (units/s), with this gas below half of it.
const TURN_SPEED: f64 = 20.0;
const TURN_GAS: f64 = 0.3;
/// Faster than that, the car brakes with its wheels straight first.
const TURN_BRAKE: f64 = 0.8;
/// The course follows the direction of travel over this distance (units).
const COURSE_UNITS: f64 = 20.0;
/// Standing still, below this speed (units/s), for this many steps after a hand-back, the car
/// pulls away straight ahead with this gas until it rolls.
const STILL: f64 = 1.0;
const STILL_STEPS: u32 = 25;
const PULL_GAS: f64 = 0.5;
/// Having turned this far on the grass since it last had road under it, the recovery model is
/// lost (it circles with no road in sight), and the lap model tries instead.
const CIRCLED: f64 = 1.5 * std::f64::consts::TAU;
/// The road's shades say which way the car points with at least this many votes, and this many
/// times those against ([`road_direction_votes`]; a tile's step seen in every column ahead is
/// 13).
const DIRECTION_VOTES: u32 = 20;
const CLEAR: u32 = 3;
/// The road the lap model drives is remembered a point every this many units, up to this many
/// points (16,000 units: a dozen laps).
const PATH_STEP: f64 = 2.0;
const PATH_POINTS: usize = 8192;
/// Back on the road within this many units of a remembered point, the road there runs the way
/// the lap model drove it. (Chosen while the odometry followed the heading, which a spin left
/// 15–20 units out: 10 and 20 recovered fewer spins then. Following the travel, it strays a few
/// units, but 10 and 7 did no better: docs/autopilot.md.)
const PATH_MATCH: f64 = 15.0;
/// Back on the road after a hand-back, pointing further than this from the path's direction for
/// this many steps in a row, the car drives road it drove before the other way: it turns round.
const PATH_AGAINST: f64 = 120.0 * PI / 180.0;
const PATH_AGAINST_STEPS: u32 = 10;
/// Back on the road, the shades must say this many steps in a row that the car drives the lap
/// backwards before it is turned round again.
const WATCH_STEPS: u32 = 3;
/// After a hand-back, the lap model driving off the road this many steps in a row hands the car
/// to the recovery again.
const OFF_ROAD_STEPS: u32 = 25;
/// Homing: steering per radian off the target, gas below this speed (units/s).
const HOME_STEER: f64 = 2.0;
const HOME_SPEED: f64 = 25.0;
const HOME_GAS: f64 = 0.3;
/// The acceleration the tyres' friction gives the car on the road (units/s²): four wheels at
/// `FRICTION_LIMIT` over the car's mass is 219, the most a clean lap reaches across its travel;
/// a sliding car's travel turns at 96% of it (chosen on spins and swerves of seeds 1000..1100:
/// the four tyres never all push straight across the travel). On the grass the friction is
/// `GRASS_FRICTION_FACTOR` of it.
const GRIP: f64 = 210.0;
/// Rolling means at least this speed (units/s).
const ROLL_SPEED: f64 = 5.0;
/// Back on the road: rolling along it in line at this speed (units/s) or more, for this many steps
/// in a row; then the lap model drives again.
const BACK_SPEED: f64 = 15.0;
const BACK_STEPS: u32 = 25;

/// Who drives now.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Mode {
    /// The lap model (also while a person holds the wheel: its decision is shown).
    Lap,
    /// The recovery model, after a hand-back.
    Recover,
    /// Turning round towards the course: this action.
    TurnRound([f64; 3]),
    /// Too little road in sight to steer by: driving towards the road driven before, this action.
    Homing([f64; 3]),
    /// Pulling away from a standstill the recovery model does not leave: this action.
    PullAway([f64; 3]),
    /// The recovery model has driven round in a circle on the grass: the lap model tries.
    Circling,
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Stage {
    /// The lap model drives.
    Driving,
    /// A person has the wheel.
    Held,
    /// Handed back, not yet back on the road: `steady` steps in a row back on it so far, `still`
    /// steps in a row at a standstill; turning round, pulling away.
    Recovering { steady: u32, still: u32, turning: Option<Turn>, pulling: bool },
}

impl Stage {
    /// Recovering from the start: nothing counted yet, no turn round or pull-away under way.
    const AFRESH: Stage = Stage::Recovering { steady: 0, still: 0, turning: None, pulling: false };
}

/// A turn round under way.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Turn {
    /// Still sliding from the take-over: braking with straight wheels, the side not yet chosen
    /// (a spinning car may yet turn past 180°).
    Braking,
    /// At full lock to this side: −1 left, +1 right (the env's sign).
    Side(f64),
}

/// Where the car is, where it points and where it goes, from its own sensors: the gyro
/// integrated into a heading; the direction of travel, which follows the heading as fast as the
/// tyres' grip allows ([`GRIP`]); and the speed along that direction integrated into a position.
/// None of it knows the track; the frame is the car's at the reset (position 0, heading 0).
/// Along the road the car goes where it points; in a spin or a swerve it slides, its heading
/// turning faster than its travel can, and the position stays within a few units where the
/// heading alone would leave it 25–55 units out.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Odometry {
    /// Where the car points: radians, counter-clockwise positive.
    pub heading: f64,
    /// Where the car goes: radians, as the heading.
    pub travel: f64,
    /// World units.
    pub position: [f64; 2],
    /// The speed at the last step (units/s), once there was one.
    speed: Option<f64>,
}

impl Odometry {
    /// Takes in the sensors after a step of `dt` seconds, with the car's wheels on the road or
    /// on the grass (`on_road`: the grip there).
    pub fn advance(&mut self, sensors: &Sensors, dt: f64, on_road: bool) {
        // (A reading that is not a number, or one that makes none, would poison every position
        // after it.)
        let heading = self.heading + sensors.gyro * dt;
        let step = sensors.speed * dt;
        if !(heading.is_finite() && step.is_finite() && dt > 0.0) {
            return;
        }
        self.heading = heading;
        // The friction the tyres have is shared between speeding up or slowing down and turning
        // the car's travel; a car that slides on has its travel turned at what is left of it.
        // (The first reading has no change of speed to go by: a driver switched on in the middle
        // of an episode finds the car already moving.)
        let grip = if on_road { GRIP } else { GRIP * GRASS_FRICTION_FACTOR };
        let along = self.speed.map_or(0.0, |last| (sensors.speed - last) / dt);
        let across = (grip * grip - along * along).max(0.0).sqrt();
        let turn = across * dt / sensors.speed.max(ROLL_SPEED);
        self.travel += wrap(self.heading - self.travel).clamp(-turn, turn);
        self.speed = Some(sensors.speed);
        self.position[0] += step * self.travel.cos();
        self.position[1] += step * self.travel.sin();
    }

    fn distance_squared(&self, point: [f64; 2]) -> f64 {
        (point[0] - self.position[0]).powi(2) + (point[1] - self.position[1]).powi(2)
    }
}

/// The recovery model and the memory of where the car was going.
pub struct Rejoin {
    pub policy: Arc<Policy>,
    /// Since the driver was reset.
    odometry: Odometry,
    course: f64,
    /// Radians turned on the grass since the hand-back or the last road under the car.
    circled: f64,
    stage: Stage,
    /// A person has held the wheel since the reset: from then on the road's shades are watched
    /// for the rest of the episode, also once the car is back on the road.
    handed_back: bool,
    /// Since the last hand-back, the road's shades have said the car drives the lap's way.
    confirmed: bool,
    /// Steps in a row the shades have said the car drives the lap backwards, back on the road.
    backwards: u32,
    /// Steps in a row the car has driven against the path's direction, back on the road.
    path_against: u32,
    /// Steps in a row the lap model has driven off the road after a hand-back.
    off_road: u32,
    /// Where the lap model has driven along the road (odometry positions, [`PATH_STEP`] apart):
    /// where road is, when too little is in sight.
    path: Vec<[f64; 2]>,
}

impl Rejoin {
    pub fn new(policy: Arc<Policy>) -> Rejoin {
        Rejoin {
            policy,
            odometry: Odometry::default(),
            course: 0.0,
            circled: 0.0,
            stage: Stage::Driving,
            handed_back: false,
            confirmed: false,
            backwards: 0,
            path_against: 0,
            off_road: 0,
            path: Vec::new(),
        }
    }

    pub fn reset(&mut self) {
        self.odometry = Odometry::default();
        self.course = 0.0;
        self.circled = 0.0;
        self.stage = Stage::Driving;
        self.handed_back = false;
        self.confirmed = false;
        self.backwards = 0;
        self.path_against = 0;
        self.off_road = 0;
        self.path.clear();
    }

    /// The car's heading against the course, radians in [−π, π) (positive: turned left of it).
    fn off_course(&self) -> f64 {
        wrap(self.odometry.heading - self.course)
    }

    /// Takes in the step just driven (`held`: its action was a person's) and says who drives the
    /// next one.
    pub fn mode(&mut self, view: &View<'_>, dt: f64, held: bool) -> Mode {
        let on_road = road_under_car(view.obs);
        self.odometry.advance(view.sensors, dt, on_road);
        let speed = view.sensors.speed;
        // Where the road's shades say clearly which way the car points along it, and the course
        // says the other, the shades are right: the course is set again from them. (Not the
        // other way round in the middle of a turn round: the road may bend under a slow turn.)
        // Where they say nothing (the stretch was driven, its shades are gone), the way the lap
        // model drove it says. Back on the road after a hand-back, a car whose course led it
        // the wrong way along the road (it rejoined past a bend, across the grass) is caught by
        // the shades too: it turns round and recovers again.
        if on_road && (self.stage != Stage::Driving || self.handed_back && !held) {
            let facing_course = self.off_course().abs() < FRAC_PI_2;
            let turning = matches!(self.stage, Stage::Recovering { turning: Some(_), .. });
            let facing = facing_along_road(view.obs);
            let driving = self.stage == Stage::Driving;
            self.confirmed = match facing {
                Some(Facing::Forward) => self.confirmed || driving,
                Some(Facing::Backward) => false,
                None => self.confirmed,
            };
            self.backwards = if facing == Some(Facing::Backward) && driving { self.backwards + 1 } else { 0 };
            match facing {
                Some(Facing::Forward) if turning || !facing_course => self.course = self.odometry.heading,
                // Back on the road, a few steps in a row: one frame's verdict is not enough to
                // take the car off a lap.
                Some(Facing::Backward) if driving && self.backwards >= WATCH_STEPS => {
                    self.course = self.odometry.heading + PI;
                    self.stage = Stage::AFRESH;
                }
                Some(Facing::Backward) if driving => {}
                Some(Facing::Backward) if facing_course && !turning => self.course = self.odometry.heading + PI,
                None if !turning && !driving => {
                    if let Some(direction) = self.path_direction().filter(|d| wrap(d - self.course).abs() > FRAC_PI_2) {
                        self.course = direction;
                    }
                }
                // On road driven before, the path says so where the car drives against the way
                // the lap model drove it, for long enough not to be a wiggle.
                None if driving => {
                    let against = self.path_direction().filter(|d| wrap(d - self.odometry.heading).abs() > PATH_AGAINST);
                    self.path_against = if against.is_some() { self.path_against + 1 } else { 0 };
                    if let Some(direction) = against.filter(|_| self.path_against >= PATH_AGAINST_STEPS) {
                        self.course = direction;
                        self.stage = Stage::AFRESH;
                    }
                }
                _ => {}
            }
        }
        // After a hand-back, a lap model that has left the road for good hands back to the
        // recovery (and the memory) too.
        self.off_road = if self.stage == Stage::Driving && self.handed_back && !held && !on_road { self.off_road + 1 } else { 0 };
        if self.off_road >= OFF_ROAD_STEPS {
            self.stage = Stage::AFRESH;
        }
        let mut off = self.off_course();
        let in_line = on_road && off.abs() < FRAC_PI_2 && speed >= ROLL_SPEED;
        if in_line || self.stage == Stage::Driving && !held {
            self.course += wrap(self.odometry.travel - self.course) * (speed * dt / COURSE_UNITS).min(1.0);
            off = self.off_course();
        }
        self.circled = if held || on_road { 0.0 } else { self.circled + (view.sensors.gyro * dt).abs() };
        // The path is the road driven the lap's way: the lap model's from the start, and after a
        // hand-back once the shades have said it drives the right way again (a car that rejoined
        // the wrong way must not remember that as the way the road runs).
        let remembered = self.stage == Stage::Driving && !held && on_road && (!self.handed_back || self.confirmed);
        if remembered && self.path.len() < PATH_POINTS && self.path.last().is_none_or(|&p| self.odometry.distance_squared(p) >= PATH_STEP * PATH_STEP) {
            self.path.push(self.odometry.position);
        }
        if held {
            self.stage = Stage::Held;
            self.handed_back = true;
            self.confirmed = false;
            return Mode::Lap;
        }
        let (steady, still, turning, pulling) = match self.stage {
            Stage::Driving => return Mode::Lap,
            Stage::Held => (0, 0, None, false),
            Stage::Recovering { steady, still, turning, pulling } => (steady, still, turning, pulling),
        };
        // Turned left of the course (off > 0): steer right, towards it. The side is chosen once
        // the car has slowed (a car still spinning may yet turn past 180°), and kept until the
        // turn is done, also past 180°. On the grass the recovery model finds the road, or the
        // memory where too little is in sight.
        let wants_turn = match turning {
            Some(_) => off.abs() > TURNED,
            None => on_road && off.abs() > TURN_ROUND,
        };
        let turning = match turning {
            _ if !wants_turn => None,
            _ if speed > TURN_SPEED => Some(Turn::Braking),
            Some(Turn::Side(side)) => Some(Turn::Side(side)),
            Some(Turn::Braking) | None => Some(Turn::Side(off.signum())),
        };
        let steady = if turning.is_none() && in_line && speed >= BACK_SPEED { steady + 1 } else { 0 };
        if steady >= BACK_STEPS {
            self.stage = Stage::Driving;
            return Mode::Lap;
        }
        let still = if speed < STILL { still + 1 } else { 0 };
        let pulling = turning.is_none() && (still >= STILL_STEPS || pulling && speed < ROLL_SPEED);
        self.stage = Stage::Recovering { steady, still, turning, pulling };
        match turning {
            None if pulling => Mode::PullAway([0.0, PULL_GAS, 0.0]),
            // Rolling along the road the right way, the lap model drives: it is the better driver
            // there.
            None if in_line => Mode::Lap,
            // With too little road in sight neither model knows where to go; the memory does, until
            // the car is where it says road was (then the odometry is out, and the models search).
            None if !on_road
                && !road_to_steer_by(view.obs)
                && let Some(action) = self.homing(speed) =>
            {
                self.circled = 0.0;
                Mode::Homing(action)
            }
            // The two models take turns, one and a half circles each, until the road shows.
            None if self.circled % (2.0 * CIRCLED) > CIRCLED => Mode::Circling,
            None => Mode::Recover,
            Some(Turn::Braking) => Mode::TurnRound([0.0, 0.0, TURN_BRAKE]),
            Some(Turn::Side(side)) => Mode::TurnRound([side, if speed < TURN_SPEED / 2.0 { TURN_GAS } else { 0.0 }, 0.0]),
        }
    }

    /// The remembered point of road nearest the car, with its index in the path.
    fn nearest_driven(&self) -> Option<(usize, [f64; 2])> {
        let odometry = &self.odometry;
        let nearest = self.path.iter().enumerate().min_by(|a, b| odometry.distance_squared(*a.1).total_cmp(&odometry.distance_squared(*b.1)))?;
        Some((nearest.0, *nearest.1))
    }

    /// The direction the lap model drove the road here, where it drove within [`PATH_MATCH`].
    fn path_direction(&self) -> Option<f64> {
        let (i, nearest) = self.nearest_driven()?;
        if self.odometry.distance_squared(nearest) > PATH_MATCH * PATH_MATCH {
            return None;
        }
        // Its neighbours, where they were driven in one go (a take-over leaves a gap between one
        // point and the next).
        let beside = |j: usize| self.path.get(j).copied().filter(|p| (p[0] - nearest[0]).hypot(p[1] - nearest[1]) <= 2.0 * PATH_STEP);
        let a = i.checked_sub(1).and_then(beside).unwrap_or(nearest);
        let b = beside(i + 1).unwrap_or(nearest);
        (a != b).then(|| (b[1] - a[1]).atan2(b[0] - a[0]))
    }

    /// With too little road in sight: the action that drives towards the nearest point of road driven
    /// before, at `speed` now (none where none was driven, or where the car is within
    /// [`PATH_MATCH`] of it).
    fn homing(&self, speed: f64) -> Option<[f64; 3]> {
        let (_, target) = self.nearest_driven()?;
        let odometry = &self.odometry;
        if odometry.distance_squared(target) <= PATH_MATCH * PATH_MATCH {
            return None;
        }
        let bearing = (target[1] - odometry.position[1]).atan2(target[0] - odometry.position[0]);
        let off = wrap(bearing - odometry.heading);
        // The target to the left (off > 0): steer left, the env's −1. Gas once it lies ahead, and
        // a little at a crawl so that a car standing still can turn towards it.
        let steer = (-off * HOME_STEER).clamp(-1.0, 1.0);
        let gas = if speed < HOME_SPEED && (off.abs() < FRAC_PI_2 || speed < TURN_SPEED / 2.0) { HOME_GAS } else { 0.0 };
        Some([steer, gas, 0.0])
    }

    /// A scripted action (a turn round, a pull-away), with the recovery model's decision for the
    /// step (shown, not used).
    pub fn scripted(&self, view: &View<'_>, action: [f64; 3]) -> anyhow::Result<(Decision, [f64; 3])> {
        Ok((self.policy.decide(view.obs, view.sensors)?, action))
    }
}

/// Columns ahead of the car (the car is drawn at columns 46..50) and the rows above it, in a
/// 96x96 observation, where the shades of the road's tiles are read.
const AHEAD_COLUMNS: std::ops::Range<usize> = 42..55;
const AHEAD_ROWS: std::ops::Range<usize> = 8..64;
/// A shade counts once it holds for this many rows in a column (a tile's edge blends the two
/// shades beside it over a row or two; a tile is 6–10 rows long).
const SHADE_ROWS: u32 = 3;

/// Which way along the road the car points, read from the road's shades ahead of it: tile `i`
/// is drawn `0.01·(i mod 3)·255` brighter than the road (fact sheet §2: 102, 104, 107 cycling),
/// so driving the lap's way every channel steps up by 2 or 3 from one tile to the next (or down
/// by 4–6, from the brightest back to the darkest), and driving it backwards the other way
/// round. Up the observation is ahead of the car: each column above the car votes at every step
/// between two colours that each hold for [`SHADE_ROWS`] rows and differ by one of those steps in
/// every channel (grass, kerbs and the car do not). Returns the votes for (forward, backward):
/// none where no road runs ahead, or where it crosses the car's path (its tiles then lie side
/// by side up the picture). The domain-randomised road's shades step the same way.
pub fn road_direction_votes(obs: &[u8]) -> (u32, u32) {
    #[derive(PartialEq)]
    enum Step {
        Forward,
        Backward,
        Neither,
    }
    let step = |d: i32| match d {
        2 | 3 | -6..=-4 => Step::Forward,
        -3 | -2 | 4..=6 => Step::Backward,
        _ => Step::Neither,
    };
    let (mut forward, mut backward) = (0, 0);
    if obs.len() < SIDE * SIDE * 3 {
        return (0, 0);
    }
    for x in AHEAD_COLUMNS {
        // The last colour that held, and the one being read with how many rows it has held.
        let mut held: Option<[i32; 3]> = None;
        let mut run = ([0i32; 3], 0u32);
        for y in AHEAD_ROWS.rev() {
            let c = pixel(obs, x, y);
            run = if run.0 == c { (c, run.1 + 1) } else { (c, 1) };
            if run.1 != SHADE_ROWS {
                continue;
            }
            if let Some(h) = held {
                let steps = [step(c[0] - h[0]), step(c[1] - h[1]), step(c[2] - h[2])];
                if steps.iter().all(|s| *s == Step::Forward) {
                    forward += 1;
                } else if steps.iter().all(|s| *s == Step::Backward) {
                    backward += 1;
                }
            }
            held = Some(c);
        }
    }
    (forward, backward)
}

/// Which way along the road the car points.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Facing {
    /// The lap's way.
    Forward,
    Backward,
}

/// Which way along the road the car points, where the road's shades ahead say so clearly
/// ([`road_direction_votes`]): `None` where they say nothing, or both.
pub fn facing_along_road(obs: &[u8]) -> Option<Facing> {
    let (forward, backward) = road_direction_votes(obs);
    if forward >= DIRECTION_VOTES && forward >= CLEAR * backward {
        Some(Facing::Forward)
    } else if backward >= DIRECTION_VOTES && backward >= CLEAR * forward {
        Some(Facing::Backward)
    } else {
        None
    }
}

/// Columns beside the car and rows along it in a 96x96 observation (the car is drawn at
/// columns 46..50, rows 66..77 once the opening zoom is over).
const BESIDE: [std::ops::Range<usize>; 2] = [43..46, 50..53];
const ALONG: std::ops::Range<usize> = 64..80;

/// Road (grey) shows on either side of the car in the observation: a quarter of the pixels
/// beside it, or more.
pub fn road_under_car(obs: &[u8]) -> bool {
    if obs.len() < SIDE * SIDE * 3 {
        return false;
    }
    let mut road = 0;
    let mut all = 0;
    for y in ALONG {
        for x in BESIDE.iter().cloned().flatten() {
            all += 1;
            road += usize::from(road_grey(pixel(obs, x, y)));
        }
    }
    road * 4 >= all
}

/// Enough road shows in the observation for a net to steer by: a tenth of the picture above the
/// indicator panel. Less — none, or a sliver at the picture's edge — and the recovery model
/// drives on across the grass, or along beside the road with the sliver in sight; the memory
/// heads back instead (over the fast lap model's swerves, park-offroads and spins of seeds
/// 2000..2100, any road at all (20 pixels) left 16 episodes unrecovered, 150 pixels 15, 400 10,
/// a tenth 7, 1500 pixels 9).
pub fn road_to_steer_by(obs: &[u8]) -> bool {
    if obs.len() < SIDE * SIDE * 3 {
        return false;
    }
    let road = (0..BAR_ROW).flat_map(|y| (0..SIDE).map(move |x| (x, y))).filter(|&(x, y)| road_grey(pixel(obs, x, y))).count();
    road * 10 >= BAR_ROW * SIDE
}

/// The road's grey (any of its shades, also domain-randomised ones near grey), not grass, kerb
/// or car.
fn road_grey([r, g, b]: [i32; 3]) -> bool {
    (85..=125).contains(&r) && (r - g).abs() < 12 && (g - b).abs() < 12
}

/// The red, green and blue of pixel (`x`, `y`) of a 96x96 observation (at least that long).
fn pixel(obs: &[u8], x: usize, y: usize) -> [i32; 3] {
    let p = &obs[(y * SIDE + x) * 3..][..3];
    [i32::from(p[0]), i32::from(p[1]), i32::from(p[2])]
}
