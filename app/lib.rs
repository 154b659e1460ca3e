//! Pitlane: imitation learning on CarRacing-v3. See ARCHITECTURE.md for the map.

pub mod cli;
pub mod data;
pub mod drive;
pub mod learn;
pub mod parity;
pub mod render;
pub mod sim;
pub mod telemetry;
pub mod ui;
