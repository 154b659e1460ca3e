//! LeRobot v3.0 datasets on disk (`../shared/spec/lerobot-v3.md`): the reader used by training,
//! `dataset info` and `view`; the [`Writer`] used by recording; `stats.json`; and `check`.
//!
//! Layout: `meta/info.json`, `meta/stats.json`, `meta/tasks.parquet`,
//! `meta/episodes/chunk-000/file-000.parquet` (the episode index, one row per episode) and one
//! data file per episode, `data/chunk-CCC/file-FFF.parquet`.
//!
//! Per frame: the columns of [`schema::FEATURES`]. Per episode, beyond LeRobot's columns: `seed`,
//! `env`, `driver`, `settings` (JSON), `score`, `ending`, `tiles`, `tiles_total`, `recovered`,
//! `erased_frames`, `pitlane/episode_id`, the image's channel histograms and the numeric
//! features' statistics (`stats/<feature>/<stat>`, as lerobot writes them), so `stats.json` is
//! aggregated without reading old episodes again.
//!
//! How a save survives a crash is in [`write`].

mod check;
mod image;
mod read;
pub mod schema;
mod stats;
mod write;

pub use super::episode::{EpisodeMeta, FrameRecord};
pub use check::{CheckReport, check};
pub use image::{PngError, decode_png, encode_png};
pub use schema::{ACTION_NAMES, CHUNKS_SIZE, ENV_NAME, FPS, STATE_NAMES, TASK};
pub use stats::{EpisodeStats, FeatureStats};
pub use write::{PITLANE_DIR, Recovery, Repair, Unfinished, Writer, recover_journal, written_by_pitlane};

use super::codec::{ActionClass, ClassHistogram};
use super::files::{FileError, LockError};
use schema::{EPISODES_PATH, INFO_PATH};
use serde_json::Value;
use std::path::{Path, PathBuf};

/// One row of the episode index.
#[derive(Clone, Debug, PartialEq)]
pub struct EpisodeRow {
    pub index: i64,
    pub length: i64,
    pub chunk: i64,
    pub file: i64,
    pub from: i64,
    pub to: i64,
    /// `None` for datasets written by other tools.
    pub meta: Option<EpisodeMeta>,
    /// Per channel, 256 bins of pixel counts (`None` when not stored).
    pub image_histogram: Option<Vec<i64>>,
    /// The numeric features' statistics over this episode (`None` when not stored).
    pub stats: Option<EpisodeStats>,
}

impl EpisodeRow {
    /// The id the journal and the index both hold (empty for episodes stored without one).
    pub fn id(&self) -> &str {
        self.meta.as_ref().map_or("", |m| m.id.as_str())
    }
}

#[derive(Debug, thiserror::Error)]
pub enum DatasetError {
    #[error("{path}: {what}")]
    Invalid { path: PathBuf, what: String },
    #[error(transparent)]
    File(#[from] FileError),
    #[error("{path}: not a readable parquet file ({error}); the file may be truncated or not parquet")]
    Parquet { path: PathBuf, error: parquet::errors::ParquetError },
    #[error("{path}: {error}")]
    Arrow { path: PathBuf, error: arrow_schema::ArrowError },
    #[error("{root}: another process is writing to this dataset ({holder}); wait for it to finish or stop it, then try again")]
    Locked { root: PathBuf, holder: String },
    /// The save failed before its commit: the dataset is as it was.
    #[error("the episode was not saved; the dataset is as it was and the episode is still in its journal: {error}")]
    NotSaved { error: Box<DatasetError> },
    /// The episode is stored, but a file written after the commit is not up to date.
    #[error("episode {index} is saved, but {error}; `pitlane dataset recover {}` brings the meta files up to date", root.display())]
    SavedStale { index: i64, root: PathBuf, error: Box<DatasetError> },
}

impl From<LockError> for DatasetError {
    fn from(err: LockError) -> Self {
        match err {
            LockError::Held { path, holder } => {
                let root = path.parent().and_then(Path::parent).map_or_else(|| path.clone(), Path::to_path_buf);
                DatasetError::Locked { root, holder }
            }
            LockError::File(err) => DatasetError::File(err),
        }
    }
}

pub type Result<T> = std::result::Result<T, DatasetError>;

fn invalid(path: &Path, what: impl Into<String>) -> DatasetError {
    DatasetError::Invalid { path: path.to_path_buf(), what: what.into() }
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> DatasetError + '_ {
    move |error| DatasetError::File(FileError { path: path.to_path_buf(), error })
}

/// A dataset on disk: its root, `info.json` and episode index.
#[derive(Clone, Debug)]
pub struct Dataset {
    pub root: PathBuf,
    pub info: Value,
    pub episodes: Vec<EpisodeRow>,
}

impl Dataset {
    /// Opens a dataset (written by Pitlane or anyone) and reads its episode index.
    pub fn open(root: &Path) -> Result<Dataset> {
        let info_path = root.join(INFO_PATH);
        let text = std::fs::read_to_string(&info_path).map_err(|source| {
            if source.kind() == std::io::ErrorKind::NotFound {
                invalid(&info_path, "missing: this is not a LeRobot dataset (no meta/info.json)")
            } else {
                io(&info_path)(source)
            }
        })?;
        let info = parse_info(&info_path, &text)?;
        let episodes = read::read_episodes(&root.join(EPISODES_PATH))?;
        Ok(Dataset { root: root.to_path_buf(), info, episodes })
    }

    pub fn total_frames(&self) -> i64 {
        self.episodes.last().map_or(0, |e| e.to)
    }

    fn data_path(&self, chunk: i64, file: i64) -> PathBuf {
        data_path(&self.root, chunk, file)
    }

    /// The data file of an episode.
    pub fn episode_path(&self, episode: &EpisodeRow) -> PathBuf {
        self.data_path(episode.chunk, episode.file)
    }

    /// Reads every frame of an episode.
    pub fn read_episode(&self, episode: &EpisodeRow) -> Result<Vec<FrameRecord>> {
        let path = self.episode_path(episode);
        let frames = read::read_frames(&path)?;
        let rows: Vec<FrameRecord> = frames.into_iter().filter(|f| f.episode == episode.index).map(|f| f.frame).collect();
        if rows.len() as i64 != episode.length {
            return Err(invalid(&path, format!("episode {} has {} frames here but the episode index says {}", episode.index, rows.len(), episode.length)));
        }
        Ok(rows)
    }

    /// `action.class` of every frame, per episode (without decoding images).
    pub fn classes(&self) -> Result<Vec<Vec<i64>>> {
        self.whole_numbers_per_episode("action.class")
    }

    /// A whole-number column (`action.class`, `source`) of every frame, per episode.
    pub fn whole_numbers_per_episode(&self, column: &str) -> Result<Vec<Vec<i64>>> {
        let mut out = Vec::with_capacity(self.episodes.len());
        for episode in &self.episodes {
            let path = self.episode_path(episode);
            let columns = read::read_columns(&path, &[column, "episode_index"])?;
            let values = read::whole_numbers(&columns, column, &path)?;
            let ep = read::whole_numbers(&columns, "episode_index", &path)?;
            out.push(values.iter().zip(ep).filter(|(_, e)| *e == episode.index).map(|(c, _)| *c).collect());
        }
        Ok(out)
    }

    /// Frames per action class over the whole dataset.
    pub fn class_histogram(&self) -> Result<ClassHistogram> {
        let mut histogram = [0u64; ActionClass::COUNT];
        for classes in self.classes()? {
            for class in classes {
                if let Some(c) = ActionClass::from_index(class) {
                    histogram[c.index()] += 1;
                }
            }
        }
        Ok(histogram)
    }

    /// `meta/stats.json` as LeRobot writes it (min, max, mean, std, count, q01…q99 per feature),
    /// aggregated from the episodes' statistics; episodes stored without them are read.
    pub fn compute_stats(&self) -> Result<Value> {
        let rows = self.filled_rows()?;
        Ok(stats::aggregate(&rows.iter().map(AsRef::as_ref).collect::<Vec<_>>()))
    }

    /// The episodes with their statistics: as stored, or computed for those stored without.
    pub(super) fn filled_rows(&self) -> Result<Vec<std::borrow::Cow<'_, EpisodeRow>>> {
        self.episodes.iter().map(|e| stats::filled(self, e)).collect()
    }

    /// `meta/stats.json` computed from the frames of every data file, ignoring the statistics
    /// kept per episode: what each save cost before they were kept (`pitlane bench save`).
    pub fn compute_stats_from_frames(&self) -> Result<Value> {
        let mut bare = self.clone();
        for row in &mut bare.episodes {
            row.stats = None;
            row.image_histogram = None;
        }
        bare.compute_stats()
    }
}

/// What is wrong with row `k` of an episode index whose earlier rows end at frame
/// `expected_from`: its episode number, and whether its frames follow on (`check` reports them
/// all, `Writer::open` refuses at the first).
pub(super) fn index_row_problems(k: usize, e: &EpisodeRow, expected_from: i64) -> Vec<String> {
    let mut problems = Vec::new();
    if e.index != k as i64 {
        problems.push(format!("row {k} has episode_index {} (expected {k})", e.index));
    }
    if e.from != expected_from || e.to - e.from != e.length || e.length <= 0 {
        problems.push(format!(
            "episode {}: dataset_from_index {}, dataset_to_index {}, length {} are not contiguous (expected to start at {expected_from})",
            e.index, e.from, e.to, e.length
        ));
    }
    problems
}

pub(crate) fn data_path(root: &Path, chunk: i64, file: i64) -> PathBuf {
    root.join(format!("data/chunk-{chunk:03}/file-{file:03}.parquet"))
}

/// `info.json`, with the keys every reader relies on checked.
fn parse_info(path: &Path, text: &str) -> Result<Value> {
    let info: Value = serde_json::from_str(text).map_err(|err| invalid(path, format!("not valid JSON: {err}")))?;
    match info.get("codebase_version").and_then(Value::as_str) {
        Some("v3.0") => {}
        Some(other) => return Err(invalid(path, format!("codebase_version is {other:?}; only LeRobot v3.0 datasets are supported"))),
        None => return Err(invalid(path, "has no codebase_version (expected \"v3.0\")")),
    }
    if info.get("features").and_then(Value::as_object).is_none() {
        return Err(invalid(path, "has no \"features\" object"));
    }
    Ok(info)
}
