//! The CarRacing-v3 world. No I/O, no GPU, no UI: everything here is deterministic
//! computation that the rest of Pitlane drives.

pub mod box2d;
pub mod car;
pub mod consts;
pub mod contact;
pub mod env;
pub mod rng;
pub mod track;

pub use env::{Action, Env, EnvConfig, Step, World};
