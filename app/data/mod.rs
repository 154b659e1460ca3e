pub mod codec;
pub mod journal;
pub mod lerobot;
pub mod pipeline;
pub mod stats;
