//! Models (candle): the paper's nets, their training, and checkpoints.

pub mod checkpoint;
pub mod nets;
pub mod train;
