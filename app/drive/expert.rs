//! The scripted expert: a privileged driver that reads the track (it sees the centre line and
//! the car's pose, which no camera-only driver can), so datasets can be made without a person.
//!
//! Steering is pure pursuit on the centre line with a speed-dependent look-ahead. Speed is
//! planned from the curvature ahead: every point within the braking horizon limits the speed
//! to what the tyres can hold there (`v² · κ ≤ lateral_accel`) plus what braking can shed on
//! the way (`v² ≤ v_point² + 2 · brake_decel · distance`). Gas when below the plan, brake when
//! well above it.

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
        }
    }
}

/// The expert's state: where on the track it believes the car is.
#[derive(Clone, Debug)]
pub struct Expert {
    pub config: ExpertConfig,
    /// Index of the centre-line point nearest the car, tracked from step to step.
    nearest: Option<usize>,
}

impl Expert {
    pub fn new(config: ExpertConfig) -> Expert {
        Expert { config, nearest: None }
    }

    /// Forget the car's position (a new episode).
    pub fn reset(&mut self) {
        self.nearest = None;
    }

    /// `[steer, gas, brake]` for the world as it is now.
    pub fn act(&mut self, world: &World) -> [f64; 3] {
        let points = &world.track.points;
        let n = points.len();
        let pose = world.car.hull_pose();
        let [vx, vy] = world.car.hull_linvel();
        let speed = vx.hypot(vy);
        let i = self.locate(points, pose.x, pose.y);
        let c = &self.config;

        // Pure pursuit: the first centre-line point at least `lookahead` away along the track.
        let lookahead = c.lookahead_base + c.lookahead_per_speed * speed;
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
        // The hull's forward axis is its local +y.
        let heading = f64::atan2(pose.angle.cos(), -pose.angle.sin());
        let error = wrap(f64::atan2(ty, tx) - heading);
        // A positive error is to the left; the env's steer −1 is full left.
        let steer = (-c.steer_gain * error).clamp(-1.0, 1.0);

        let plan = self.planned_speed(points, i, speed);
        let (gas, brake) = if speed > plan + c.brake_margin {
            (0.0, c.brake)
        } else if speed < plan && steer.abs() <= c.gas_cut_steer {
            (1.0, 0.0)
        } else {
            (0.0, 0.0)
        };
        [steer, gas, brake]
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

    /// Nearest centre-line point, searched near the last one (whole track the first time).
    fn locate(&mut self, points: &[TrackPoint], x: f64, y: f64) -> usize {
        let n = points.len();
        let d2 = |j: usize| (points[j].x - x).powi(2) + (points[j].y - y).powi(2);
        let best = match self.nearest {
            None => (0..n).min_by(|&a, &b| d2(a).total_cmp(&d2(b))).unwrap_or(0),
            Some(last) => (0..40).map(|k| (last + n - 10 + k) % n).min_by(|&a, &b| d2(a).total_cmp(&d2(b))).unwrap_or(last),
        };
        self.nearest = Some(best);
        best
    }
}

fn dist(a: TrackPoint, b: TrackPoint) -> f64 {
    (b.x - a.x).hypot(b.y - a.y)
}

/// Curvature at point `j` from the heading change to the next point (1/units).
fn curvature(points: &[TrackPoint], j: usize) -> f64 {
    let n = points.len();
    let (a, b, c) = (points[(j + n - 1) % n], points[j], points[(j + 1) % n]);
    let turn = wrap((c.y - b.y).atan2(c.x - b.x) - (b.y - a.y).atan2(b.x - a.x));
    turn.abs() / (0.5 * (dist(a, b) + dist(b, c))).max(1e-9)
}

fn wrap(a: f64) -> f64 {
    let two_pi = std::f64::consts::TAU;
    (a + std::f64::consts::PI).rem_euclid(two_pi) - std::f64::consts::PI
}
