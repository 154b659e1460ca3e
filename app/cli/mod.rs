//! What the subcommands do; `main.rs` only parses arguments.

pub mod dataset;
pub mod learn;
pub mod record;
mod sim;

pub use sim::*;
