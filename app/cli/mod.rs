//! What the subcommands do; `main.rs` only parses arguments.

pub mod dagger;
pub mod dataset;
pub mod learn;
pub mod record;
pub mod table3;
pub mod window;
mod sim;

pub use sim::*;
