//! Every constant of CarRacing-v3, named as in Gymnasium's `car_racing.py` and
//! `car_dynamics.py` so that the fact sheet (`shared/spec/carracing-v3.md` §2) maps 1:1.
//! Values are written the way the reference computes them, so they are the same doubles.

// --- environment (car_racing.py) ---
pub const STATE_W: usize = 96;
pub const STATE_H: usize = 96;
pub const WINDOW_W: usize = 1000;
pub const WINDOW_H: usize = 800;
/// The frame `render()` returns in `rgb_array` mode.
pub const VIDEO_W: usize = 600;
pub const VIDEO_H: usize = 400;
pub const SCALE: f64 = 6.0;
pub const TRACK_RAD: f64 = 900.0 / SCALE;
pub const PLAYFIELD: f64 = 2000.0 / SCALE;
pub const FPS: f64 = 50.0;
pub const DT: f64 = 1.0 / FPS;
pub const ZOOM: f64 = 2.7;
pub const TRACK_DETAIL_STEP: f64 = 21.0 / SCALE;
pub const TRACK_TURN_RATE: f64 = 0.31;
pub const TRACK_WIDTH: f64 = 40.0 / SCALE;
pub const BORDER: f64 = 8.0 / SCALE;
pub const BORDER_MIN_COUNT: usize = 4;
pub const GRASS_DIM: f64 = PLAYFIELD / 20.0;
/// Off-screen culling margin in pixels of the 1000x800 surface.
pub const MAX_SHAPE_DIM: f64 = GRASS_DIM.max(TRACK_WIDTH).max(TRACK_DETAIL_STEP) * std::f64::consts::SQRT_2 * ZOOM * SCALE;
pub const CHECKPOINTS: usize = 12;
/// `TimeLimit(max_episode_steps=1000)` of `gym.make("CarRacing-v3")`.
pub const MAX_EPISODE_STEPS: u32 = 1000;
pub const REWARD_THRESHOLD: f64 = 900.0;
pub const DEFAULT_LAP_COMPLETE_PERCENT: f64 = 0.95;

// --- colours (default, domain_randomize = false) ---
pub const ROAD_COLOR: [f64; 3] = [102.0, 102.0, 102.0];
pub const BG_COLOR: [f64; 3] = [102.0, 204.0, 102.0];
pub const GRASS_COLOR: [f64; 3] = [102.0, 230.0, 102.0];
pub const KERB_WHITE: [f64; 3] = [255.0, 255.0, 255.0];
pub const KERB_RED: [f64; 3] = [255.0, 0.0, 0.0];

// --- car (car_dynamics.py) ---
pub const SIZE: f64 = 0.02;
pub const ENGINE_POWER: f64 = 100_000_000.0 * SIZE * SIZE;
pub const WHEEL_MOMENT_OF_INERTIA: f64 = 4000.0 * SIZE * SIZE;
pub const FRICTION_LIMIT: f64 = 1_000_000.0 * SIZE * SIZE;
pub const WHEEL_R: f64 = 27.0;
pub const WHEEL_W: f64 = 14.0;
/// Wheel anchors in design units: front-left, front-right, rear-left, rear-right.
pub const WHEELPOS: [(f64, f64); 4] = [(-55.0, 80.0), (55.0, 80.0), (-55.0, -82.0), (55.0, -82.0)];
pub const HULL_POLY1: [(f64, f64); 4] = [(-60.0, 130.0), (60.0, 130.0), (60.0, 110.0), (-60.0, 110.0)];
pub const HULL_POLY2: [(f64, f64); 4] = [(-15.0, 120.0), (15.0, 120.0), (20.0, 20.0), (-20.0, 20.0)];
pub const HULL_POLY3: [(f64, f64); 8] =
    [(25.0, 20.0), (50.0, -10.0), (50.0, -40.0), (20.0, -90.0), (-20.0, -90.0), (-50.0, -40.0), (-50.0, -10.0), (-25.0, 20.0)];
pub const HULL_POLY4: [(f64, f64); 4] = [(-50.0, -120.0), (50.0, -120.0), (50.0, -90.0), (-50.0, -90.0)];
pub const SLIP_FORCE_GAIN: f64 = 205_000.0 * SIZE * SIZE;
pub const STEER_MOTOR_MAX_TORQUE: f64 = 180.0 * 900.0 * SIZE * SIZE;
/// The steering joint's limits, ±rad (car_dynamics.py).
pub const STEER_RANGE: f64 = 0.4;
/// Box2D stores the joint limits as float32.
pub const STEER_LIMIT: f32 = STEER_RANGE as f32;
/// The steering joint motor's speed limit, rad/s (`min(50·err, 3)` in car_dynamics.py).
pub const STEER_MOTOR_SPEED: f64 = 3.0;
/// The steering motor's gain on the angle error, 1/s.
pub const STEER_MOTOR_GAIN: f64 = 50.0;
pub const BRAKE_RATE: f64 = 15.0;
pub const GRASS_FRICTION_FACTOR: f64 = 0.6;
pub const HULL_DENSITY: f64 = 1.0;
pub const WHEEL_DENSITY: f64 = 0.1;
pub const WHEEL_COLOR: [u8; 3] = [0, 0, 0];
pub const WHEEL_WHITE: [u8; 3] = [77, 77, 77];
/// `(0.8, 0, 0)` drawn as `int(0.8 * 255)`.
pub const HULL_COLOR: [u8; 3] = [204, 0, 0];

// --- Box2D 2.3 sleeping ---
pub const LINEAR_SLEEP_TOLERANCE: f32 = 0.01;
pub const ANGULAR_SLEEP_TOLERANCE: f32 = 2.0 / 180.0 * std::f32::consts::PI;
pub const TIME_TO_SLEEP: f32 = 0.5;
/// `b2_maxTranslation`: most a body moves in one step (m).
pub const BOX2D_MAX_TRANSLATION: f32 = 2.0;
/// `b2_angularSlop`: joint limit error Box2D's position solver tolerates.
pub const ANGULAR_SLOP: f32 = 2.0 / 180.0 * std::f32::consts::PI;
/// `b2_polygonRadius` (2 × linear slop): every Box2D polygon carries this skin.
pub const POLYGON_RADIUS: f64 = 0.01;
