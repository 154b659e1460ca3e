pub mod codec;
pub mod episode;
pub mod files;
pub mod journal;
pub mod lerobot;
pub mod pipeline;
pub mod stats;
