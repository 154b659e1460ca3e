//! Pitlane: imitation learning on CarRacing-v3. See ARCHITECTURE.md for the map.
//!
//! The surface meant for use from outside (the binary, the tests, a Python binding):
//! - the world: [`Env`] with [`EnvConfig`], [`Action`] and [`Step`], and [`new_env`] for one with
//!   observations drawn ([`ObsMode`]);
//! - datasets: [`Dataset`] to read any LeRobot v3.0 dataset, [`Writer`] to append episodes
//!   (exactly once, one writer at a time), [`check`] to validate one;
//! - drivers and the drive loop: [`drive::Driver`], [`drive::session::Session`] and its sinks;
//! - models: [`learn::policy::load_policy`], [`learn::train::train`], [`learn::checkpoint`].
//!
//! The layers stay public as modules (`sim` ← `render` ← `data` ← `learn` ← `drive` ←
//! `telemetry` ← `ui` ← `cli`) because the integration tests hold their parts to references one
//! by one; what is not listed above is subject to change.

pub mod cli;
pub mod data;
pub mod drive;
pub mod learn;
pub mod parity;
/// The world, from its own crate ([`pitlane_world`]), at the paths the rest of the app uses.
pub use pitlane_world::{render, sim};
pub mod telemetry;
pub mod ui;

pub use data::lerobot::{Dataset, Writer, check};
pub use render::{ObsMode, new_env};
pub use sim::{Action, Env, EnvConfig, Step};
