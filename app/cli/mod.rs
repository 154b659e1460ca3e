//! What the subcommands do; `main.rs` only parses arguments.

pub mod dagger;
pub mod dataset;
pub mod learn;
pub mod record;
mod sim;
pub mod table3;
pub mod window;

pub use sim::*;
