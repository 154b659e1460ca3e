//! CarRacing-v3 with Gymnasium's semantics (`gym.make("CarRacing-v3")`, i.e. with the
//! 1000-step `TimeLimit`): reset, step, rewards, termination, sensors (fact sheet §6, §7, §9).

use super::car::{Car, SolverSettings};
use super::consts::*;
use super::contact::{Convex, touching};
use super::rng::Pcg64;
use super::track::{Palette, Track};

/// Bytes of one observation: 96 × 96 RGB, row-major, row 0 at the top.
pub const OBS_LEN: usize = STATE_W * STATE_H * 3;

/// Names of the 7 sensors, in the order of [`Sensors::to_array`] (a dataset's `observation.state`).
pub const SENSOR_NAMES: [&str; 7] = ["speed", "abs_fl", "abs_fr", "abs_rl", "abs_rr", "steering", "gyro"];

/// What the indicator bar shows, as numbers: the 7 sensors after a step.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Sensors {
    /// Hull speed, world units per second (the bar's "true speed").
    pub speed: f64,
    /// Wheel spin rates, rad/s: front-left, front-right, rear-left, rear-right (the ABS bars).
    pub wheel_omega: [f64; 4],
    /// The front-left wheel's steering joint angle, rad (positive: turned left).
    pub steering: f64,
    /// Hull angular velocity, rad/s (positive: counter-clockwise).
    pub gyro: f64,
}

impl Sensors {
    /// In [`SENSOR_NAMES`] order: the layout of a dataset's `observation.state` and of a net's input.
    pub fn to_array(&self) -> [f64; 7] {
        let [fl, fr, rl, rr] = self.wheel_omega;
        [self.speed, fl, fr, rl, rr, self.steering, self.gyro]
    }

    pub fn from_array([speed, fl, fr, rl, rr, steering, gyro]: [f64; 7]) -> Sensors {
        Sensors { speed, wheel_omega: [fl, fr, rl, rr], steering, gyro }
    }

    /// What the sensors of the world mirrored left to right read: left and right wheels swap,
    /// steering and gyro change sign.
    pub fn mirrored(&self) -> Sensors {
        let [fl, fr, rl, rr] = self.wheel_omega;
        Sensors { speed: self.speed, wheel_omega: [fr, fl, rr, rl], steering: -self.steering, gyro: -self.gyro }
    }
}

/// Constructor options of `CarRacing-v3` (and the 1000-step limit `gym.make` adds).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EnvConfig {
    pub lap_complete_percent: f64,
    pub domain_randomize: bool,
    pub continuous: bool,
    /// `TimeLimit`'s `max_episode_steps`: a step at this count since reset is truncated. `None`
    /// never truncates, as Gymnasium's bare `CarRacing` class (without `gym.make`) does.
    pub max_episode_steps: Option<u32>,
    pub solver: SolverSettings,
}

impl Default for EnvConfig {
    fn default() -> Self {
        EnvConfig {
            lap_complete_percent: DEFAULT_LAP_COMPLETE_PERCENT,
            domain_randomize: false,
            continuous: true,
            max_episode_steps: Some(MAX_EPISODE_STEPS),
            solver: SolverSettings::default(),
        }
    }
}

/// What a driver hands the env.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Action {
    /// `[steer, gas, brake]`; steer −1 is full left.
    Continuous([f64; 3]),
    /// 0 nothing, 1 right, 2 left, 3 gas, 4 brake (only with `continuous = false`).
    Discrete(u8),
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ActionError {
    #[error("action component {index} ({name}) is {value}: actions must be finite numbers")]
    NonFinite { index: usize, name: &'static str, value: f64 },
    #[error("discrete action {0} is outside the action space: use 0 (nothing), 1 (right), 2 (left), 3 (gas) or 4 (brake)")]
    InvalidDiscrete(u8),
    #[error("a {given} action was given to an env created with continuous = {continuous}")]
    WrongKind { given: &'static str, continuous: bool },
}

/// `info` of a step.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StepInfo {
    /// Set on termination: true when the lap is complete, false when the car left the playfield.
    pub lap_finished: Option<bool>,
    pub tiles_visited: usize,
}

/// Result of `reset` or `step`.
#[derive(Clone, Debug, PartialEq)]
pub struct Step {
    pub obs: Vec<u8>,
    pub sensors: Sensors,
    pub reward: f64,
    pub terminated: bool,
    pub truncated: bool,
    pub info: StepInfo,
}

/// A road tile's mutable state.
#[derive(Clone, Debug)]
pub struct Tile {
    pub visited: bool,
    /// Current draw colour: the generated shade until any body touches it, then plain road.
    pub color: [f64; 3],
    pub shape: Convex,
}

/// Everything a picture of the world needs; the env's state without the observer.
pub struct World {
    pub config: EnvConfig,
    pub palette: Palette,
    pub track: Track,
    pub tiles: Vec<Tile>,
    pub car: Car,
    /// Simulated time since reset, seconds (reset's internal step makes it 0.02).
    pub t: f64,
    /// Running reward (what the indicator text shows).
    pub reward: f64,
    prev_reward: f64,
    pub tile_visited_count: usize,
    new_lap: bool,
    /// Tiles the hull touches (recolouring only).
    hull_tiles: Vec<usize>,
    /// The tiles near a point, for the contacts.
    tile_grid: super::contact::Grid,
    /// Env steps since reset (the TimeLimit counter).
    pub elapsed_steps: u32,
}

/// Grid cells for the tile contacts, in world units: about a tile's length.
const TILE_GRID_CELL: f64 = 8.0;

/// Turns the world into the 96x96 observation; `render` implements it. (`Sync` so that an env can
/// sit in a Python object, which any thread may hold.)
pub trait Observer: Send + Sync {
    fn observe(&mut self, world: &World, obs: &mut Vec<u8>);
}

/// An observer that leaves the observation black, for runs that need no pictures.
pub struct NoObservation;

impl Observer for NoObservation {
    fn observe(&mut self, _world: &World, obs: &mut Vec<u8>) {
        obs.clear();
        obs.resize(OBS_LEN, 0);
    }
}

pub struct Env {
    config: EnvConfig,
    rng: Option<Pcg64>,
    world: Option<World>,
    observer: Box<dyn Observer>,
}

#[derive(Debug, thiserror::Error)]
#[error("the env was stepped before its first reset: call reset() first")]
pub struct NotReset;

impl Env {
    pub fn new(config: EnvConfig, observer: Box<dyn Observer>) -> Env {
        Env { config, rng: None, world: None, observer }
    }

    pub fn config(&self) -> &EnvConfig {
        &self.config
    }

    /// The world after the last reset, if any.
    pub fn world(&self) -> Option<&World> {
        self.world.as_ref()
    }

    /// `reset(seed=…)`: a seed replaces the RNG; `None` continues the stream (or seeds from
    /// OS entropy if the env was never seeded).
    pub fn reset(&mut self, seed: Option<u64>) -> Step {
        self.reset_with(seed, self.config.domain_randomize)
    }

    /// [`Env::reset`] that draws new random colours or not, whatever the config says: Gymnasium's
    /// `reset(options={"randomize": …})`, which only an env made with `domain_randomize` honours.
    pub fn reset_with(&mut self, seed: Option<u64>, randomize: bool) -> Step {
        let rng = match (seed, self.rng.take()) {
            (Some(seed), _) => Pcg64::from_seed(seed),
            (None, Some(rng)) => rng,
            (None, None) => Pcg64::from_seed(entropy_seed()),
        };
        let mut rng = rng;
        // Without new colours the last ones stay (Gymnasium's `_reinit_colors(False)` keeps them).
        let palette = if randomize { Palette::randomized(&mut rng) } else { self.world.as_ref().map_or_else(Palette::default, |w| w.palette) };
        let track = Track::generate(&mut rng, palette.road);
        self.rng = Some(rng);
        let tiles = track
            .tile_poly
            .iter()
            .map(|&p| {
                let poly = &track.road_polys[p];
                Tile { visited: false, color: poly.color, shape: Convex::new(poly.quad.to_vec()) }
            })
            .collect::<Vec<Tile>>();
        let tile_grid = super::contact::Grid::new(tiles.iter().map(|t| &t.shape), TILE_GRID_CELL);
        let start = track.points[0];
        let car = Car::new(start.beta, start.x, start.y, self.config.solver);
        self.world = Some(World {
            config: self.config,
            palette,
            track,
            tiles,
            car,
            t: 0.0,
            reward: 0.0,
            prev_reward: 0.0,
            tile_visited_count: 0,
            new_lap: false,
            hull_tiles: Vec::new(),
            tile_grid,
            elapsed_steps: 0,
        });
        self.advance(None)
    }

    /// `step(action)`. Errors only for actions the reference would reject or that are not
    /// numbers; out-of-range numbers behave as in the reference.
    pub fn step(&mut self, action: Action) -> Result<Step, StepError> {
        let controls = self.controls(action)?;
        if self.world.is_none() {
            return Err(StepError::NotReset(NotReset));
        }
        Ok(self.advance(Some(controls)))
    }

    fn controls(&self, action: Action) -> Result<[f64; 3], ActionError> {
        match (action, self.config.continuous) {
            (Action::Continuous(a), true) => {
                for (index, (&value, name)) in a.iter().zip(["steer", "gas", "brake"]).enumerate() {
                    if !value.is_finite() {
                        return Err(ActionError::NonFinite { index, name, value });
                    }
                }
                Ok(a)
            }
            (Action::Discrete(d), false) => {
                if d > 4 {
                    return Err(ActionError::InvalidDiscrete(d));
                }
                // The reference's table, as a continuous action whose steer is negated again
                // below (action 1 hands the car −0.6, i.e. "steer right").
                let pick = |k: u8, v: f64| if d == k { v } else { 0.0 };
                Ok([pick(1, 0.6) - pick(2, 0.6), pick(3, 0.2), pick(4, 0.8)])
            }
            (Action::Continuous(_), false) => Err(ActionError::WrongKind { given: "continuous", continuous: false }),
            (Action::Discrete(_), true) => Err(ActionError::WrongKind { given: "discrete", continuous: true }),
        }
    }

    fn advance(&mut self, controls: Option<[f64; 3]>) -> Step {
        let Some(world) = self.world.as_mut() else { unreachable!("advance is only called after reset created the world") };
        if let Some([steer, gas, brake]) = controls {
            world.car.steer(-steer);
            world.car.gas(gas);
            world.car.brake(brake);
        }
        world.car.apply_tyre_forces(DT);
        world.update_contacts();
        world.car.step_world();
        world.t += DT;

        let mut obs = Vec::with_capacity(OBS_LEN);
        self.observer.observe(world, &mut obs);

        let mut step = Step { obs, sensors: world.sensors(), reward: 0.0, terminated: false, truncated: false, info: StepInfo::default() };
        if controls.is_some() {
            world.reward -= 0.1;
            step.reward = world.reward - world.prev_reward;
            world.prev_reward = world.reward;
            if world.tile_visited_count == world.tiles.len() || world.new_lap {
                step.terminated = true;
                step.info.lap_finished = Some(true);
            }
            let hull = world.car.hull_pose();
            if hull.x.abs() > PLAYFIELD || hull.y.abs() > PLAYFIELD {
                step.terminated = true;
                step.info.lap_finished = Some(false);
                step.reward = -100.0;
            }
            world.elapsed_steps += 1;
            step.truncated = world.config.max_episode_steps.is_some_and(|limit| world.elapsed_steps >= limit);
        }
        step.info.tiles_visited = world.tile_visited_count;
        step
    }
}

#[derive(Debug, thiserror::Error)]
pub enum StepError {
    #[error(transparent)]
    Action(#[from] ActionError),
    #[error(transparent)]
    NotReset(#[from] NotReset),
}

impl World {
    pub fn sensors(&self) -> Sensors {
        let car = &self.car;
        let [vx, vy] = car.hull_linvel();
        let w = &car.wheels;
        Sensors {
            speed: (vx * vx + vy * vy).sqrt(),
            wheel_omega: [w[0].omega, w[1].omega, w[2].omega, w[3].omega],
            steering: car.joint_angle(0),
            gyro: car.hull_angvel(),
        }
    }

    /// Box2D's narrow phase for the tile sensors: begin/end events from the poses the
    /// previous step left, before this step's integration.
    fn update_contacts(&mut self) {
        let n = self.tiles.len();
        let hull_pose = self.car.hull_pose();
        let hull_parts: Vec<Convex> =
            super::car::hull_polys().iter().map(|poly| Convex::new(transform(poly, hull_pose.x, hull_pose.y, hull_pose.angle))).collect();
        // The tiles near the car, in ascending order as a scan of all of them would visit them.
        let mut near = Vec::new();
        for part in &hull_parts {
            self.tile_grid.candidates(part, &mut near);
        }
        let now: Vec<usize> = near.iter().copied().filter(|&tile| hull_parts.iter().any(|part| touching(part, &self.tiles[tile].shape))).collect();
        for &tile in now.iter().chain(&self.hull_tiles) {
            // Begin and end contacts both recolour the tile.
            if now.contains(&tile) != self.hull_tiles.contains(&tile) {
                self.tiles[tile].color = self.palette.road;
            }
        }
        self.hull_tiles = now;

        for wi in 0..4 {
            let pose = self.car.wheel_pose(wi);
            let wheel = Convex::new(transform(&super::car::wheel_poly(), pose.x, pose.y, pose.angle));
            near.clear();
            self.tile_grid.candidates(&wheel, &mut near);
            let touched: Vec<usize> = near.iter().copied().filter(|&t| touching(&wheel, &self.tiles[t].shape)).collect();
            let before = std::mem::take(&mut self.car.wheels[wi].tiles);
            for &tile in &touched {
                if before.contains(&tile) {
                    continue;
                }
                self.tiles[tile].color = self.palette.road;
                if !self.tiles[tile].visited {
                    self.tiles[tile].visited = true;
                    self.reward += 1000.0 / n as f64;
                    self.tile_visited_count += 1;
                    if tile == 0 && self.tile_visited_count as f64 / n as f64 > self.config.lap_complete_percent {
                        self.new_lap = true;
                    }
                }
            }
            for &tile in &before {
                if !touched.contains(&tile) {
                    self.tiles[tile].color = self.palette.road;
                }
            }
            self.car.wheels[wi].tiles = touched;
        }
    }
}

/// Body-local polygon to world coordinates.
pub fn transform(poly: &[[f64; 2]], x: f64, y: f64, angle: f64) -> Vec<[f64; 2]> {
    let (s, c) = angle.sin_cos();
    poly.iter().map(|&[px, py]| [c * px - s * py + x, s * px + c * py + y]).collect()
}

/// A seed from the clock and a randomly keyed hash (for runs that ask for no seed).
pub fn entropy_seed() -> u64 {
    use std::hash::{BuildHasher, Hasher};
    let mut h = std::collections::hash_map::RandomState::new().build_hasher();
    h.write_u128(std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_nanos()));
    h.finish()
}
