//! The scripted expert: a privileged driver that reads the track (it sees the centre line and
//! the car's pose, which no camera-only driver can), so datasets can be made without a person.
//!
//! Steering is pure pursuit on the centre line with a speed-dependent look-ahead. Speed is
//! planned from the curvature ahead: every point within the braking horizon limits the speed
//! to what the tyres can hold there (`v² · κ ≤ lateral_accel`) plus what braking can shed on
//! the way (`v² ≤ v_point² + 2 · brake_decel · distance`). Gas when below the plan, brake when
//! well above it.

use crate::data::codec::ActionClass;
use crate::sim::consts::TRACK_WIDTH;
use crate::sim::env::World;
use crate::sim::track::TrackPoint;
use serde::{Deserialize, Serialize};

/// Tuning of the expert; the defaults are what `pitlane eval --driver expert` reports.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ExpertConfig {
    /// Look-ahead of pure pursuit: `lookahead_base + lookahead_per_speed · speed` (world units).
    pub lookahead_base: f64,
    pub lookahead_per_speed: f64,
    /// Steer command per radian of heading error towards the pursuit point.
    pub steer_gain: f64,
    /// Lateral acceleration the planner allows in curves (units/s²).
    pub lateral_accel: f64,
    /// Deceleration the planner counts on when braking (units/s²).
    pub brake_decel: f64,
    /// Top speed the planner aims for on straights (units/s).
    pub max_speed: f64,
    /// Brake only when this much faster than the plan (units/s).
    pub brake_margin: f64,
    /// Brake strength (below 0.9, which locks the wheels and loses steering).
    pub brake: f64,
    /// No gas while |steer| is above this: rear-wheel drive spins the car out in a turn.
    pub gas_cut_steer: f64,
    /// With the 7 classes only ([`Expert::act_class`]): while the car wants gas on the road, a
    /// wheel angle that a straight step leaves within this many radians of the wanted one is not
    /// corrected with a turn (the step accelerates; the wheels drift back towards the centre).
    /// Every turn class cuts the gas, and the engine's gas then climbs back by only 0.1 a step,
    /// so a small correction costs the ten steps back to full gas (0.12 rad: the paper protocol
    /// 693.8 → 754.2, seeds 1000..1100 915.7 → 923.1, laps 98 → 100).
    pub class_gas_hold: f64,
}

impl Default for ExpertConfig {
    fn default() -> Self {
        ExpertConfig {
            lookahead_base: 11.0,
            lookahead_per_speed: 0.15,
            steer_gain: 1.5,
            lateral_accel: 180.0,
            brake_decel: 150.0,
            max_speed: 130.0,
            brake_margin: 3.0,
            brake: 0.8,
            gas_cut_steer: 0.4,
            class_gas_hold: 0.12,
        }
    }
}

/// Front-wheel joint limit (rad) and the joint motor's top speed (rad/s), as in Gymnasium's
/// car_dynamics.
/// The front wheels' steering range, rad, and how fast the joint motor turns them, rad/s.
const MAX_WHEEL: f64 = crate::sim::consts::STEER_RANGE;
const WHEEL_RATE: f64 = crate::sim::consts::STEER_MOTOR_SPEED;

/// Below this speed (units/s) the class expert alternates turning with gas.
const CRAWL: f64 = 10.0;

/// Beyond the road's edge by this much (units), or with no wheel on the road, the car is off the
/// road...
const OFF_ROAD_MARGIN: f64 = 2.0;
/// ...and pure pursuit looks only this far ahead (units): 0 aims at the next point.
const OFF_ROAD_LOOKAHEAD: f64 = 0.0;

struct Intent {
    steer: f64,
    off_road: bool,
    speed: f64,
    plan: f64,
}

/// The expert's state: where on the track it believes the car is.
#[derive(Clone, Debug)]
pub struct Expert {
    pub config: ExpertConfig,
    /// The centre-line point nearest the car, tracked from step to step.
    position: Locator,
    /// The class [`Expert::act_class`] chose last.
    last_class: Option<ActionClass>,
}

impl Expert {
    pub fn new(config: ExpertConfig) -> Expert {
        Expert { config, position: Locator::new(3, 5), last_class: None }
    }

    /// Forget the car's position (a new episode).
    pub fn reset(&mut self) {
        self.position.reset();
        self.last_class = None;
    }

    /// `[steer, gas, brake]` for the world as it is now.
    pub fn act(&mut self, world: &World) -> [f64; 3] {
        let Intent { steer, speed, plan, .. } = self.intent(world);
        let c = &self.config;
        let (gas, brake) = if speed > plan + c.brake_margin {
            (0.0, c.brake)
        } else if speed < plan && steer.abs() <= c.gas_cut_steer {
            (1.0, 0.0)
        } else {
            (0.0, 0.0)
        };
        [steer, gas, brake]
    }

    /// The same intent as [`Expert::act`], driven with the 7 classes only (full lock or none,
    /// no gas in a turn): what DAgger's labels and a cloned policy can do.
    ///
    /// Full lock moves the front wheels towards ±0.4 rad at the joint motor's 3 rad/s, no steer
    /// lets them return towards 0 at up to the same rate, so the class whose next wheel angle
    /// lands closest to the pursuit's wanted angle is chosen; alternating turn and straight
    /// steps then holds any angle in between. Speed is kept with the straight classes.
    pub fn act_class(&mut self, world: &World) -> ActionClass {
        let Intent { steer, off_road, speed, plan } = self.intent(world);
        let c = &self.config;
        // The env steers the wheels to −steer rad, within the joint's ±0.4.
        let wanted = -steer.clamp(-MAX_WHEEL, MAX_WHEEL);
        let angle = world.car.joint_angle(0);
        let step = WHEEL_RATE * crate::sim::consts::DT;
        let straight = angle - angle.signum() * step.min(angle.abs());
        let candidates =
            [(ActionClass::Left, (angle + step).min(MAX_WHEEL)), (ActionClass::Right, (angle - step).max(-MAX_WHEEL)), (ActionClass::Keep, straight)];
        let (turn, _) = candidates.into_iter().min_by(|a, b| (a.1 - wanted).abs().total_cmp(&(b.1 - wanted).abs())).unwrap_or((ActionClass::Keep, straight));
        let braking = speed > plan + c.brake_margin;
        let wants_gas = !off_road && !braking && speed < plan;
        let turn = if wants_gas && (straight - wanted).abs() <= c.class_gas_hold { ActionClass::Keep } else { turn };
        let turned = matches!(self.last_class, Some(ActionClass::Left | ActionClass::Right));
        let class = match (turn, braking) {
            (ActionClass::Left, true) => ActionClass::LeftBrake,
            (ActionClass::Right, true) => ActionClass::RightBrake,
            // Turns carry no gas: when crawling, every other step at most is a turn, or a car
            // at full lock would never gather speed (from the start, out of a spin).
            (ActionClass::Left | ActionClass::Right, false) if !(turned && speed < CRAWL) => turn,
            (_, true) => ActionClass::Brake,
            (_, false) if speed < plan => ActionClass::Accelerate,
            _ => ActionClass::Keep,
        };
        self.last_class = Some(class);
        class
    }

    /// Where the expert wants to go: the pursuit's steer, the car's speed and the planned one.
    fn intent(&mut self, world: &World) -> Intent {
        let points = &world.track.points;
        let n = points.len();
        let pose = world.car.hull_pose();
        let [vx, vy] = world.car.hull_linvel();
        let speed = vx.hypot(vy);
        let i = self.position.locate(points, pose.x, pose.y);
        let c = &self.config;

        // Pure pursuit: the first centre-line point at least `lookahead` away along the track.
        // Well off the road (a person left the car on the grass) it aims just ahead of the
        // nearest point, so it drives back onto the road rather than along beside it.
        let off_road = !world.car.on_road() || points.get(i).is_some_and(|p| (p.x - pose.x).hypot(p.y - pose.y) > TRACK_WIDTH + OFF_ROAD_MARGIN);
        let lookahead = if off_road { OFF_ROAD_LOOKAHEAD } else { c.lookahead_base + c.lookahead_per_speed * speed };
        let mut target = i;
        let mut along = 0.0;
        for k in 1..n {
            let j = (i + k) % n;
            along += dist(points[(j + n - 1) % n], points[j]);
            target = j;
            if along >= lookahead {
                break;
            }
        }
        let (tx, ty) = (points[target].x - pose.x, points[target].y - pose.y);
        let error = wrap(f64::atan2(ty, tx) - car_heading(world));
        // A positive error is to the left; the env's steer −1 is full left.
        let steer = (-c.steer_gain * error).clamp(-1.0, 1.0);
        Intent { steer, off_road, speed, plan: self.planned_speed(points, i, speed) }
    }

    /// The speed allowed now by every curve within the braking horizon.
    fn planned_speed(&self, points: &[TrackPoint], i: usize, speed: f64) -> f64 {
        let c = &self.config;
        let n = points.len();
        let horizon = speed * speed / (2.0 * c.brake_decel) + 20.0;
        let mut allowed = c.max_speed;
        let mut along = 0.0;
        for k in 1..n {
            let j = (i + k) % n;
            along += dist(points[(j + n - 1) % n], points[j]);
            if along > horizon {
                break;
            }
            let kappa = curvature(points, j);
            let corner = (c.lateral_accel / kappa.max(1e-6)).sqrt();
            allowed = allowed.min((corner * corner + 2.0 * c.brake_decel * along).sqrt());
        }
        allowed
    }
}

/// The centre-line point nearest a moving car, searched from `behind` points behind the last one
/// to `ahead` points ahead of it (the whole track the first time): a car moves less than a point
/// per step, and a track that passes near itself is not mistaken for where the car is.
#[derive(Clone, Debug)]
pub struct Locator {
    nearest: Option<usize>,
    behind: usize,
    ahead: usize,
}

impl Locator {
    pub fn new(behind: usize, ahead: usize) -> Locator {
        Locator { nearest: None, behind, ahead }
    }

    /// Forget the last point (a new episode).
    pub fn reset(&mut self) {
        self.nearest = None;
    }

    pub fn locate(&mut self, points: &[TrackPoint], x: f64, y: f64) -> usize {
        let n = points.len();
        let d2 = |j: usize| (points[j].x - x).powi(2) + (points[j].y - y).powi(2);
        let best = match self.nearest {
            Some(last) if n > 0 => {
                let window = (self.behind + self.ahead + 1).min(n);
                (0..window).map(|k| (last + n - self.behind % n + k) % n).min_by(|&a, &b| d2(a).total_cmp(&d2(b))).unwrap_or(last)
            }
            _ => (0..n).min_by(|&a, &b| d2(a).total_cmp(&d2(b))).unwrap_or(0),
        };
        self.nearest = Some(best);
        best
    }
}

/// The road's direction at point `j` (towards the next point), radians.
pub fn road_direction(points: &[TrackPoint], j: usize) -> f64 {
    let n = points.len();
    let (a, b) = (points[j % n], points[(j + 1) % n]);
    (b.y - a.y).atan2(b.x - a.x)
}

/// The direction the car's nose points, radians (the hull's forward axis is its local +y).
pub fn car_heading(world: &World) -> f64 {
    let angle = world.car.hull_pose().angle;
    f64::atan2(angle.cos(), -angle.sin())
}

fn dist(a: TrackPoint, b: TrackPoint) -> f64 {
    (b.x - a.x).hypot(b.y - a.y)
}

/// Curvature at point `j` from the heading change to the next point (1/units).
pub fn curvature(points: &[TrackPoint], j: usize) -> f64 {
    let n = points.len();
    let (a, b, c) = (points[(j + n - 1) % n], points[j], points[(j + 1) % n]);
    let turn = wrap((c.y - b.y).atan2(c.x - b.x) - (b.y - a.y).atan2(b.x - a.x));
    turn.abs() / (0.5 * (dist(a, b) + dist(b, c))).max(1e-9)
}

/// `a` wrapped into [−π, π).
pub fn wrap(a: f64) -> f64 {
    let two_pi = std::f64::consts::TAU;
    (a + std::f64::consts::PI).rem_euclid(two_pi) - std::f64::consts::PI
}

/// The expert driving with the 7 classes ([`Expert::act_class`]).
pub struct ClassExpert(pub Expert);

impl super::Driver for ClassExpert {
    fn source(&self) -> super::Source {
        super::Source::Expert
    }

    fn privileged(&self) -> bool {
        true
    }

    fn reset(&mut self) {
        self.0.reset();
    }

    fn act(&mut self, view: &super::View<'_>, _dt: f64) -> anyhow::Result<[f64; 3]> {
        Ok(self.0.act_class(view.privileged_world()?).action())
    }

    /// Its own class: where a person overrides it (a take-over), the frame is still labelled
    /// with what the expert would have done.
    fn label(&self) -> Option<ActionClass> {
        self.0.last_class
    }

    fn settings(&self) -> serde_json::Value {
        serde_json::json!({ "classes": true, "expert": self.0.config })
    }
}
