//! The paper's seven action classes (Zhang & Sun, Table 1): continuous action ↔ class.
//!
//! Recording labels every frame with `ActionClass::of`; training predicts a class; the autopilot
//! turns the predicted class back into an action with `ActionClass::action`; the charts count
//! classes. One table here, shared by all of them.
//!
//! From action to class (`of`), with `[steer, gas, brake]`:
//! - a turn is `|steer| > STEER_THRESHOLD` (0.1); left is negative steer;
//! - braking is `brake > BRAKE_THRESHOLD` (0.1);
//! - a turn with braking is Left+Brake / Right+Brake, a turn without is Left / Right (gas is
//!   ignored in a turn: the gas-cut assist removes it anyway);
//! - straight: braking is Brake, else `gas > GAS_THRESHOLD` (0.1) is Accelerate, else Keep.
//!
//! From class to action (`action`): turns carry no gas (the gas cut), brakes are 0.8 (below the
//! 0.9 at which CarRacing locks the wheels, so the car still steers):
//!
//! | class       | steer | gas | brake |
//! |-------------|-------|-----|-------|
//! | Left        | −1    | 0   | 0     |
//! | Left+Brake  | −1    | 0   | 0.8   |
//! | Right       | +1    | 0   | 0     |
//! | Right+Brake | +1    | 0   | 0.8   |
//! | Keep        | 0     | 0   | 0     |
//! | Accelerate  | 0     | 1   | 0     |
//! | Brake       | 0     | 0   | 0.8   |

use serde::{Deserialize, Serialize};

/// `|steer|` above this is a turn.
pub const STEER_THRESHOLD: f64 = 0.1;
/// `gas` above this (driving straight) is Accelerate.
pub const GAS_THRESHOLD: f64 = 0.1;
/// `brake` above this is braking.
pub const BRAKE_THRESHOLD: f64 = 0.1;
/// Brake strength of the braking classes.
pub const CLASS_BRAKE: f64 = 0.8;

/// One of the paper's 7 classes; the discriminant is the label stored in datasets
/// (`action.class`) and the index of the model's output.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum ActionClass {
    Left = 0,
    LeftBrake = 1,
    Right = 2,
    RightBrake = 3,
    Keep = 4,
    Accelerate = 5,
    Brake = 6,
}

impl ActionClass {
    pub const COUNT: usize = 7;
    pub const ALL: [ActionClass; 7] = [
        ActionClass::Left,
        ActionClass::LeftBrake,
        ActionClass::Right,
        ActionClass::RightBrake,
        ActionClass::Keep,
        ActionClass::Accelerate,
        ActionClass::Brake,
    ];

    /// The class of a continuous `[steer, gas, brake]` (thresholds in the module docs).
    pub fn of(action: [f64; 3]) -> ActionClass {
        let [steer, gas, brake] = action;
        let braking = brake > BRAKE_THRESHOLD;
        if steer < -STEER_THRESHOLD {
            if braking { ActionClass::LeftBrake } else { ActionClass::Left }
        } else if steer > STEER_THRESHOLD {
            if braking { ActionClass::RightBrake } else { ActionClass::Right }
        } else if braking {
            ActionClass::Brake
        } else if gas > GAS_THRESHOLD {
            ActionClass::Accelerate
        } else {
            ActionClass::Keep
        }
    }

    /// The continuous action the autopilot sends for this class (table in the module docs).
    pub fn action(self) -> [f64; 3] {
        match self {
            ActionClass::Left => [-1.0, 0.0, 0.0],
            ActionClass::LeftBrake => [-1.0, 0.0, CLASS_BRAKE],
            ActionClass::Right => [1.0, 0.0, 0.0],
            ActionClass::RightBrake => [1.0, 0.0, CLASS_BRAKE],
            ActionClass::Keep => [0.0, 0.0, 0.0],
            ActionClass::Accelerate => [0.0, 1.0, 0.0],
            ActionClass::Brake => [0.0, 0.0, CLASS_BRAKE],
        }
    }

    pub fn index(self) -> usize {
        self as usize
    }

    /// The class with this label, if it is one (labels read from files are checked here).
    pub fn from_index(index: i64) -> Option<ActionClass> {
        usize::try_from(index).ok().and_then(|i| ActionClass::ALL.get(i).copied())
    }

    /// The class a horizontally mirrored frame has: Left ↔ Right, the rest unchanged.
    pub fn mirrored(self) -> ActionClass {
        match self {
            ActionClass::Left => ActionClass::Right,
            ActionClass::Right => ActionClass::Left,
            ActionClass::LeftBrake => ActionClass::RightBrake,
            ActionClass::RightBrake => ActionClass::LeftBrake,
            other => other,
        }
    }

    /// Display name as in the paper.
    pub fn name(self) -> &'static str {
        match self {
            ActionClass::Left => "Left",
            ActionClass::LeftBrake => "Left+Brake",
            ActionClass::Right => "Right",
            ActionClass::RightBrake => "Right+Brake",
            ActionClass::Keep => "Keep",
            ActionClass::Accelerate => "Accelerate",
            ActionClass::Brake => "Brake",
        }
    }
}

impl std::fmt::Display for ActionClass {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Frames per class, indexed by `ActionClass::index`.
pub type ClassHistogram = [u64; ActionClass::COUNT];
