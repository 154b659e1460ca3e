//! An episode as Pitlane records it: its frames and what is known about it. The journal and the
//! LeRobot dataset both store these; neither depends on the other.

use serde::{Deserialize, Serialize};

/// One recorded frame, as stored.
#[derive(Clone, Debug, PartialEq)]
pub struct FrameRecord {
    /// A PNG file: 96x96 8-bit RGB.
    pub image_png: Vec<u8>,
    pub state: [f32; 7],
    pub action: [f32; 3],
    pub class: i64,
    pub reward: f32,
    pub done: bool,
    /// 0 human, 1 expert, 2 autopilot (`drive::Source`).
    pub source: i64,
    pub intervention: bool,
}

/// What Pitlane stores about an episode beyond its frames.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct EpisodeMeta {
    /// Unique per recorded episode; the journal and the episode index both hold it, so a save
    /// that was interrupted after its commit is recognised and never stored twice. Empty in
    /// datasets and journals written before ids existed.
    #[serde(default)]
    pub id: String,
    pub seed: u64,
    pub env: String,
    /// `expert`, `keyboard`, `gamepad`, `autopilot`.
    pub driver: String,
    /// Driver settings (assists, tuning) as JSON text.
    pub settings: String,
    pub score: f64,
    /// How the episode ended (`lap_finished`, `truncated`, `saved`, `interrupted`, …).
    pub ending: String,
    pub tiles: i64,
    pub tiles_total: i64,
    /// Restored from the journal after a crash.
    pub recovered: bool,
    /// Frames dropped by erase-last (from the end or during driving).
    pub erased_frames: i64,
}

/// A fresh episode id: 32 hex digits, from the clock, the process and a counter, hashed.
pub fn new_episode_id() -> String {
    use sha2::Digest;
    use std::sync::atomic::{AtomicU64, Ordering};
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let now = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_nanos());
    let mut hash = sha2::Sha256::new();
    hash.update(now.to_le_bytes());
    hash.update(std::process::id().to_le_bytes());
    hash.update(COUNTER.fetch_add(1, Ordering::Relaxed).to_le_bytes());
    hash.update(format!("{:?}", std::thread::current().id()).as_bytes());
    hash.finalize()[..16].iter().map(|b| format!("{b:02x}")).collect()
}
