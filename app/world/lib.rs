//! The CarRacing-v3 world: the simulation (`sim`: tracks, car, contacts, rewards, the env) and its
//! pictures (`render`: the draw list, the pygame ports, the exact and fast observation renderers).
//!
//! A crate of its own so that everything that only needs the world — the Python extension above
//! all — builds without the app's window, Rerun, candle or arrow. `render` imports `sim`; `sim`
//! imports nothing of Pitlane's.

pub mod render;
pub mod sim;

pub use render::{ObsMode, new_env};
pub use sim::{Action, Env, EnvConfig, Sensors, Step, World};
