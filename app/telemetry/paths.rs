//! Entity paths (DESIGN §5), one place for each.

pub const CAMERA_OBS: &str = "camera/obs";
pub const WORLD_TRACK_ROAD: &str = "world/track/road";
pub const WORLD_TRACK_TILES: &str = "world/track/tiles";
pub const WORLD_TRACK_KERBS: &str = "world/track/kerbs";
pub const WORLD_CAR: &str = "world/car";
pub const WORLD_CAR_HULL: &str = "world/car/hull";
pub const WORLD_TRAIL: &str = "world/trail";
pub const SENSORS: &str = "sensors";
/// In the order of `Step::sensors`.
pub const SENSOR_PATHS: [&str; 7] = ["sensors/speed", "sensors/abs/0", "sensors/abs/1", "sensors/abs/2", "sensors/abs/3", "sensors/steering", "sensors/gyro"];
pub const ACTION: &str = "action";
pub const ACTION_PATHS: [&str; 3] = ["action/steer", "action/gas", "action/brake"];
pub const ACTION_CLASS: &str = "action/class";
pub const POLICY_PROBS: &str = "policy/probs";
pub const REWARD: &str = "reward";
pub const REWARD_STEP: &str = "reward/step";
pub const REWARD_TOTAL: &str = "reward/total";
pub const EVENTS: &str = "events";
pub const BALANCE_RAW: &str = "dataset/balance/raw";
pub const BALANCE_BALANCED: &str = "dataset/balance/balanced";

pub const TRAIN_LOSS: &str = "train/loss";
pub const TRAIN_ACCURACY: &str = "train/accuracy";
pub const VALIDATION_LOSS: &str = "train/validation_loss";
pub const VALIDATION_ACCURACY: &str = "train/validation_accuracy";
/// Timelines of a training run.
pub const EPOCH: &str = "epoch";
pub const BATCH: &str = "batch";

/// The wheel `i` (0 front left, 1 front right, 2 rear left, 3 rear right).
pub fn wheel(i: usize) -> String {
    format!("world/car/wheel/{i}")
}

/// Timelines.
pub const STEP: &str = "step";
pub const SIM_TIME: &str = "sim_time";
