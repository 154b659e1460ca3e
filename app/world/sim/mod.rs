//! The CarRacing-v3 world. No I/O, no GPU, no UI: everything here is deterministic
//! computation that the rest of Pitlane drives.

pub mod box2d;
pub mod car;
pub mod consts;
pub mod contact;
pub mod env;
pub mod rng;
pub mod track;

pub use env::{Action, Env, EnvConfig, Sensors, Step, World};

/// The sign as the reference computes it (`np.sign`, `(v > 0) - (v < 0)`): 0 for 0.
pub fn sign(v: f64) -> f64 {
    f64::from(i8::from(v > 0.0) - i8::from(v < 0.0))
}
