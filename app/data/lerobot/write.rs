//! Saving episodes exactly once.
//!
//! One process writes a dataset at a time: a [`Writer`] holds `.pitlane/lock` (`flock`, freed
//! by the OS however the process ends) for as long as it lives.
//!
//! A save has one commit point, the rename of the episode index. Before it, the episode's data
//! file is renamed into place under a number no committed episode uses, and `stats.json`,
//! `info.json` and the new index are written and synced under temporary names; none of that
//! changes what the dataset holds. The index rename commits (the new row carries the episode's
//! id, which its journal also holds); `stats.json` and `info.json` are renamed after it. A save
//! that fails before the commit removes what it wrote; one killed before it leaves a data file
//! no episode refers to, which the next [`Writer::open`] removes. One killed after it leaves
//! meta files behind the index, which the next open rewrites, and a journal whose episode the
//! index already holds, which [`recover_journal`] then deletes instead of saving again.
//!
//! Deleting episodes ([`Writer::delete_episodes`]) commits the same way: the episodes after the
//! first deleted one are renumbered (their `episode_index` and `index` columns change), so each
//! is written again to a new file past the last one; the new index, referring to them, is the
//! commit; the files no episode refers to any more are removed after it, or by the next open.

use super::read::{EPISODE_ID, IMAGE_HISTOGRAM, read_episodes, stats_column};
use super::schema::{self, Dtype, EPISODES_PATH, FEATURES, FPS, INFO_PATH, STATS_PATH, TASK, TASKS_PATH};
use super::stats::{self, STAT_KEYS};
use super::{Dataset, DatasetError, EpisodeMeta, EpisodeRow, FrameRecord, Result, data_path, invalid, io, parse_info};
use crate::data::files::{self, Lock};
use crate::data::journal;
use arrow_array::builder::{BinaryBuilder, Float32Builder, Float64Builder, Int64Builder, ListBuilder, StringBuilder};
use arrow_array::{ArrayRef, BooleanArray, Float32Array, Float64Array, Int64Array, RecordBatch, StringArray, StructArray, UInt64Array};
use arrow_schema::{DataType, Field, Fields, Schema};
use parquet::arrow::ArrowWriter;
use parquet::basic::Compression;
use parquet::file::properties::WriterProperties;
use serde::Serialize;
use serde_json::Value;
use std::borrow::Cow;
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

pub use crate::data::journal::PITLANE_DIR;

/// Whether Pitlane has written to `root`: a dataset, or one whose first save never completed.
pub fn written_by_pitlane(root: &Path) -> bool {
    root.join(INFO_PATH).exists() || root.join(PITLANE_DIR).is_dir() || root.join(EPISODES_PATH).exists()
}

/// The dataset, opened for appending by this process alone.
#[derive(Debug)]
pub struct Writer {
    dataset: Dataset,
    _lock: Lock,
}

/// What [`Writer::open`] found left by an interrupted save, and fixed.
#[derive(Debug, Default, PartialEq)]
pub struct Repair {
    /// Files of a save that never committed (data files no episode refers to, temporary files).
    pub removed: Vec<PathBuf>,
    /// `info.json` / `stats.json` were behind the episode index and were rewritten.
    pub rewrote_meta: bool,
}

impl Repair {
    pub fn is_empty(&self) -> bool {
        self.removed.is_empty() && !self.rewrote_meta
    }
}

impl std::fmt::Display for Repair {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let mut parts = Vec::new();
        if !self.removed.is_empty() {
            let names: Vec<String> = self.removed.iter().map(|p| p.display().to_string()).collect();
            parts.push(format!("removed {} file(s) of a save that never completed ({})", names.len(), names.join(", ")));
        }
        if self.rewrote_meta {
            parts.push("brought meta/info.json and meta/stats.json up to date with the episode index".into());
        }
        write!(f, "{}", parts.join("; "))
    }
}

impl Writer {
    /// Opens `root` for appending, creating the dataset if there is none yet, and repairs what an
    /// interrupted save left. Fails if another process is writing to it.
    pub fn open(root: &Path) -> Result<(Writer, Repair)> {
        let has_info = root.join(INFO_PATH).exists();
        if !written_by_pitlane(root) && root.exists() && std::fs::read_dir(root).map_err(io(root))?.next().is_some() {
            return Err(invalid(root, "exists, is not empty and holds no meta/info.json: pick a new directory for the dataset"));
        }
        files::create_dir_all(root)?;
        let lock = Lock::try_take(&root.join(PITLANE_DIR).join("lock"), &files::holder_description())?;

        let info = if has_info {
            let path = root.join(INFO_PATH);
            let text = std::fs::read_to_string(&path).map_err(io(&path))?;
            let info = parse_info(&path, &text)?;
            check_appendable(&path, &info)?;
            info
        } else {
            Value::Null
        };
        let index = root.join(EPISODES_PATH);
        let episodes = if index.exists() { read_episodes(&index)? } else { Vec::new() };
        let mut expected_from = 0;
        for (k, e) in episodes.iter().enumerate() {
            if let Some(problem) = super::index_row_problems(k, e, expected_from).first() {
                return Err(invalid(&index, format!("{problem}: the episode index is damaged; `pitlane dataset check {}` says more", root.display())));
            }
            expected_from = e.to;
        }
        let mut writer = Writer { dataset: Dataset { root: root.to_path_buf(), info, episodes }, _lock: lock };
        let repair = writer.repair()?;
        Ok((writer, repair))
    }

    /// The dataset as committed.
    pub fn dataset(&self) -> &Dataset {
        &self.dataset
    }

    pub fn root(&self) -> &Path {
        &self.dataset.root
    }

    /// The committed episode with this id.
    pub fn find(&self, id: &str) -> Option<&EpisodeRow> {
        if id.is_empty() {
            return None;
        }
        self.dataset.episodes.iter().find(|e| e.id() == id)
    }

    /// Removes what a save that never committed left, and rewrites meta files that are behind
    /// the index.
    fn repair(&mut self) -> Result<Repair> {
        let root = self.dataset.root.clone();
        let mut repair = Repair::default();
        let referenced: std::collections::HashSet<(i64, i64)> = self.dataset.episodes.iter().map(|e| (e.chunk, e.file)).collect();
        let mut dirs = vec![root.join("meta"), root.join("meta/episodes/chunk-000")];
        for chunk in list_dir(&root.join("data"))? {
            let Some(c) = parse_numbered(&chunk, "chunk-", "") else { continue };
            let dir = root.join("data").join(&chunk);
            for name in list_dir(&dir)? {
                // An uncommitted save's file sits where the next episode's would, past the last
                // one; a delete leaves the files it replaced anywhere. No episode refers to either.
                if let Some(f) = parse_numbered(&name, "file-", ".parquet")
                    && !referenced.contains(&(c, f))
                {
                    let path = dir.join(&name);
                    files::remove_file(&path)?;
                    repair.removed.push(path);
                }
            }
            dirs.push(dir);
        }
        for dir in dirs {
            for name in list_dir(&dir)? {
                if files::is_temp_name(&name) {
                    let path = dir.join(&name);
                    files::remove_file(&path)?;
                    repair.removed.push(path);
                }
            }
        }
        if !self.dataset.episodes.is_empty() && self.meta_is_behind() {
            let filled = self.dataset.filled_rows()?;
            let (stats, info) = self.meta_files(&filled.iter().map(AsRef::as_ref).collect::<Vec<_>>());
            if !root.join(TASKS_PATH).exists() {
                write_parquet(&root.join(TASKS_PATH), &tasks_batch().map_err(arrow(&root.join(TASKS_PATH)))?)?;
            }
            files::write_atomic(&root.join(STATS_PATH), &pretty(&stats))?;
            files::write_atomic(&root.join(INFO_PATH), &pretty(&info))?;
            self.dataset.info = info;
            repair.rewrote_meta = true;
        }
        Ok(repair)
    }

    /// `stats.json` and `info.json` for a dataset of these episodes.
    fn meta_files(&self, rows: &[&EpisodeRow]) -> (Value, Value) {
        let frames = rows.last().map_or(0, |r| r.to);
        (stats::aggregate(rows), schema::info_json(rows.len(), frames, &self.dataset.info))
    }

    fn meta_is_behind(&self) -> bool {
        let info = &self.dataset.info;
        let episodes = info.get("total_episodes").and_then(Value::as_i64);
        let frames = info.get("total_frames").and_then(Value::as_i64);
        if episodes != Some(self.dataset.episodes.len() as i64) || frames != Some(self.dataset.total_frames()) {
            return true;
        }
        let text = std::fs::read_to_string(self.dataset.root.join(STATS_PATH)).ok();
        let stats: Option<Value> = text.and_then(|t| serde_json::from_str(&t).ok());
        stats.is_none_or(|s| stats::stale(&s, self.dataset.total_frames()).is_some())
    }

    /// Saves one episode, exactly once: an episode whose id the index already holds is not
    /// stored again (its row is returned). On an error before the commit the dataset is left as
    /// it was ([`DatasetError::NotSaved`]); after it, the episode is stored and the error says
    /// which meta file is behind ([`DatasetError::SavedStale`]).
    pub fn append(&mut self, mut meta: EpisodeMeta, frames: &[FrameRecord]) -> Result<EpisodeRow> {
        if let Some(row) = self.find(&meta.id) {
            return Ok(row.clone());
        }
        if frames.is_empty() {
            return Err(invalid(&self.dataset.root, "an episode needs at least one frame"));
        }
        if meta.id.is_empty() {
            meta.id = crate::data::episode::new_episode_id();
        }
        let root = self.dataset.root.clone();
        let index = self.dataset.episodes.len() as i64;
        let (chunk, file) = self.dataset.episodes.last().map_or((0, 0), |last| file_after((last.chunk, last.file)));
        let from = self.dataset.total_frames();
        let row = EpisodeRow {
            index,
            length: frames.len() as i64,
            chunk,
            file,
            from,
            to: from + frames.len() as i64,
            meta: Some(meta),
            image_histogram: None,
            stats: Some(stats::of_frames(frames, index, from)),
        };

        let mut written = Vec::new();
        let prepared = self.prepare(row, frames, &mut written);
        let (row, pending) = match prepared {
            Ok(p) => p,
            Err(err) => {
                self.roll_back(&written);
                return Err(DatasetError::NotSaved { error: Box::new(err) });
            }
        };

        // The commit.
        let index_path = root.join(EPISODES_PATH);
        if let Err(err) = files::rename(&pending.index_tmp, &index_path) {
            // The rename may have happened with only the directory sync failing: ask the disk.
            let committed = !files::killed() && read_episodes(&index_path).is_ok_and(|rows| rows.iter().any(|r| r.id() == row.id()));
            if !committed {
                self.roll_back(&written);
                return Err(DatasetError::NotSaved { error: Box::new(err.into()) });
            }
        }
        for (k, upgraded) in pending.upgraded {
            self.dataset.episodes[k] = upgraded;
        }
        self.dataset.episodes.push(row.clone());
        let after = files::rename(&pending.stats_tmp, &root.join(STATS_PATH)).and_then(|()| files::rename(&pending.info_tmp, &root.join(INFO_PATH)));
        match after {
            Ok(()) => {
                self.dataset.info = pending.info;
                Ok(row)
            }
            Err(err) => Err(DatasetError::SavedStale { index, root, error: Box::new(err.into()) }),
        }
    }

    /// Everything of a save up to its commit; `written` collects what to remove if it fails.
    fn prepare(&self, mut row: EpisodeRow, frames: &[FrameRecord], written: &mut Vec<PathBuf>) -> Result<(EpisodeRow, Pending)> {
        let root = &self.dataset.root;
        let path = data_path(root, row.chunk, row.file);
        let batch = frames_batch(frames, row.index, row.from).map_err(arrow(&path))?;
        write_new_file(&path, &parquet_bytes(&path, &batch)?, written)?;
        row.image_histogram = Some(super::image::histogram(frames.iter().map(|f| f.image_png.as_slice()), &path)?);
        // Episodes stored without statistics (older Pitlane, other tools) get them now, once, from
        // their data files; the others are used as stored.
        let filled = self.dataset.filled_rows()?;
        let episodes: Vec<&EpisodeRow> = filled.iter().map(AsRef::as_ref).chain(std::iter::once(&row)).collect();
        let (stats, info) = self.meta_files(&episodes);
        let tasks = root.join(TASKS_PATH);
        if !tasks.exists() {
            // Always the same bytes: written before the commit, it changes nothing a reader sees.
            written.push(files::temp_name(&tasks));
            written.push(tasks.clone());
            files::write_atomic(&tasks, &parquet_bytes(&tasks, &tasks_batch().map_err(arrow(&tasks))?)?)?;
        }
        let (stats_tmp, info_tmp, index_tmp) = self.meta_temps(&episodes, &stats, &info, written)?;
        let upgraded = filled.into_iter().enumerate().filter_map(|(k, r)| match r {
            Cow::Owned(r) => Some((k, r)),
            Cow::Borrowed(_) => None,
        });
        let upgraded = upgraded.collect();
        Ok((row, Pending { upgraded, info, stats_tmp, info_tmp, index_tmp }))
    }

    /// Deletes these episodes (by `episode_index`); the others are renumbered from 0 in order,
    /// as lerobot's `delete_episodes` does, and `stats.json` and `info.json` describe what is
    /// left. One commit, the index rename: before it the dataset is as it was, after it the
    /// episodes are gone. Returns the rows deleted.
    pub fn delete_episodes(&mut self, indices: &[i64], mut progress: impl FnMut(usize, usize)) -> Result<Vec<EpisodeRow>> {
        let root = self.dataset.root.clone();
        let total = self.dataset.episodes.len() as i64;
        if let Some(bad) = indices.iter().find(|&&k| !(0..total).contains(&k)) {
            return Err(invalid(&root, format!("has no episode {bad} (its episodes are 0 to {})", total - 1)));
        }
        if indices.is_empty() {
            return Ok(Vec::new());
        }
        let gone: std::collections::BTreeSet<i64> = indices.iter().copied().collect();
        if gone.len() as i64 == total {
            return Err(invalid(&root, "deleting every episode would leave no dataset: remove the folder instead"));
        }
        let first = gone.first().copied().unwrap_or(total);
        let filled: Vec<EpisodeRow> = self.dataset.filled_rows()?.into_iter().map(Cow::into_owned).collect();
        let (deleted, kept): (Vec<EpisodeRow>, Vec<EpisodeRow>) = filled.into_iter().partition(|e| gone.contains(&e.index));
        // Renumbered episodes go to files past every file there is now.
        let mut next = self.dataset.episodes.iter().map(|e| (e.chunk, e.file)).max().unwrap_or((0, -1));
        let mut written = Vec::new();
        let mut rows = Vec::with_capacity(kept.len());
        let moving = kept.iter().filter(|e| e.index > first).count();
        let result = (|| -> Result<()> {
            let (mut from, mut moved) = (0, 0);
            for (i, old) in kept.iter().enumerate() {
                let index = i as i64;
                if old.index == index {
                    rows.push(old.clone());
                    from = old.to;
                    continue;
                }
                let frames: Vec<FrameRecord> = self.dataset.read_episode(old)?;
                next = file_after(next);
                let path = data_path(&root, next.0, next.1);
                write_new_file(&path, &parquet_bytes(&path, &frames_batch(&frames, index, from).map_err(arrow(&path))?)?, &mut written)?;
                let length = frames.len() as i64;
                rows.push(EpisodeRow {
                    index,
                    length,
                    chunk: next.0,
                    file: next.1,
                    from,
                    to: from + length,
                    meta: old.meta.clone(),
                    image_histogram: old.image_histogram.clone(),
                    stats: Some(stats::of_frames(&frames, index, from)),
                });
                from += length;
                moved += 1;
                progress(moved, moving);
            }
            Ok(())
        })();
        let prepared = result.and_then(|()| {
            let refs: Vec<&EpisodeRow> = rows.iter().collect();
            let (stats, info) = self.meta_files(&refs);
            let (stats_tmp, info_tmp, index_tmp) = self.meta_temps(&refs, &stats, &info, &mut written)?;
            Ok((info, stats_tmp, info_tmp, index_tmp))
        });
        let (info, stats_tmp, info_tmp, index_tmp) = match prepared {
            Ok(p) => p,
            Err(err) => {
                self.roll_back(&written);
                return Err(err);
            }
        };
        // The commit.
        let index_path = root.join(EPISODES_PATH);
        if let Err(err) = files::rename(&index_tmp, &index_path) {
            let committed = !files::killed() && read_episodes(&index_path).is_ok_and(|r| r.len() == rows.len());
            if !committed {
                self.roll_back(&written);
                return Err(err.into());
            }
        }
        let replaced: Vec<PathBuf> = deleted.iter().chain(kept.iter().filter(|e| e.index > first)).map(|e| data_path(&root, e.chunk, e.file)).collect();
        self.dataset.episodes = rows;
        files::rename(&stats_tmp, &root.join(STATS_PATH))?;
        files::rename(&info_tmp, &root.join(INFO_PATH))?;
        self.dataset.info = info;
        // (What is not removed now, the next open removes: no episode refers to it.)
        for path in replaced {
            files::remove_file(&path)?;
        }
        Ok(deleted)
    }

    /// `stats.json`, `info.json` and the episode index of a dataset of `rows`, written and synced
    /// under temporary names (each on `written` first, to be removed if what follows fails):
    /// what a commit renames into place.
    fn meta_temps(&self, rows: &[&EpisodeRow], stats: &Value, info: &Value, written: &mut Vec<PathBuf>) -> Result<(PathBuf, PathBuf, PathBuf)> {
        let root = &self.dataset.root;
        written.push(files::temp_name(&root.join(STATS_PATH)));
        let stats_tmp = files::write_temp(&root.join(STATS_PATH), &pretty(stats))?;
        written.push(files::temp_name(&root.join(INFO_PATH)));
        let info_tmp = files::write_temp(&root.join(INFO_PATH), &pretty(info))?;
        let index_path = root.join(EPISODES_PATH);
        let index_bytes = parquet_bytes(&index_path, &episodes_batch(rows).map_err(arrow(&index_path))?)?;
        written.push(files::temp_name(&index_path));
        let index_tmp = files::write_temp(&index_path, &index_bytes)?;
        Ok((stats_tmp, info_tmp, index_tmp))
    }

    /// Removes what a failed save wrote (best effort: the next open removes what is left). A
    /// killed process does nothing more.
    fn roll_back(&self, written: &[PathBuf]) {
        if files::killed() {
            return;
        }
        for path in written.iter().rev() {
            let _ = files::remove_file(path);
        }
    }
}

/// The data file numbered after `(chunk, file)`: the next in its chunk, or the first of the next
/// chunk.
fn file_after((chunk, file): (i64, i64)) -> (i64, i64) {
    if (file + 1) as u64 >= schema::CHUNKS_SIZE { (chunk + 1, 0) } else { (chunk, file + 1) }
}

/// Writes `bytes` as a new file at `path`, never over an existing one. Each path goes on
/// `written` before it can exist, so a write that fails half-way is removed too; a file found in
/// the way is not ours, and stays.
fn write_new_file(path: &Path, bytes: &[u8], written: &mut Vec<PathBuf>) -> Result<()> {
    written.push(files::temp_name(path));
    let tmp = files::write_temp(path, bytes)?;
    match files::rename_new(&tmp, path) {
        Err(err) if err.error.kind() == std::io::ErrorKind::AlreadyExists => Err(err.into()),
        // Renamed, perhaps, with the directory sync failing: it is ours to remove.
        Err(err) => {
            written.push(path.to_path_buf());
            Err(err.into())
        }
        Ok(()) => {
            written.push(path.to_path_buf());
            Ok(())
        }
    }
}

/// A save between its preparation and its commit.
struct Pending {
    /// Committed rows that were stored without statistics, with them (the new index holds them).
    upgraded: Vec<(usize, EpisodeRow)>,
    info: Value,
    stats_tmp: PathBuf,
    info_tmp: PathBuf,
    index_tmp: PathBuf,
}

/// A dataset must have every feature Pitlane records, and no others, to be appended to.
fn check_appendable(path: &Path, info: &Value) -> Result<()> {
    let features = info.get("features").and_then(Value::as_object);
    let missing: Vec<&str> = schema::RECORDED.into_iter().filter(|k| features.is_none_or(|f| !f.contains_key(*k))).collect();
    if !missing.is_empty() {
        return Err(invalid(path, format!("lacks the features {missing:?} that Pitlane records; record into a new directory instead")));
    }
    let extra: Vec<&String> = features.into_iter().flat_map(|f| f.keys()).filter(|k| schema::feature_named(k).is_none()).collect();
    if !extra.is_empty() {
        return Err(invalid(
            path,
            format!("has features Pitlane does not record ({extra:?}): episodes appended here would lack those columns; record into a new directory instead"),
        ));
    }
    Ok(())
}

/// The names in a directory (none if it is not there).
fn list_dir(dir: &Path) -> Result<Vec<String>> {
    match std::fs::read_dir(dir) {
        Ok(entries) => Ok(entries.filter_map(|e| e.ok()).map(|e| e.file_name().to_string_lossy().into_owned()).collect()),
        Err(err) if err.kind() == std::io::ErrorKind::NotFound => Ok(Vec::new()),
        Err(err) => Err(io(dir)(err)),
    }
}

/// `file-007.parquet` → 7 (for prefix `file-`, suffix `.parquet`).
fn parse_numbered(name: &str, prefix: &str, suffix: &str) -> Option<i64> {
    let digits = name.strip_prefix(prefix)?.strip_suffix(suffix)?;
    (digits.len() >= 3 && digits.bytes().all(|b| b.is_ascii_digit())).then(|| digits.parse().ok()).flatten()
}

/// What [`recover_journal`] did with an unfinished episode.
#[derive(Debug, Clone, PartialEq)]
pub enum Recovery {
    /// Saved as episode `index` with `frames` frames (marked `recovered`); `dropped_bytes` at the
    /// journal's end were torn or damaged and not kept.
    Kept { index: i64, frames: usize, seed: u64, dropped_bytes: usize },
    /// Deleted, with the frames it held.
    Discarded { frames: usize, seed: u64 },
    /// Deleted: its header was unreadable, so nothing in it could be saved.
    DiscardedUnreadable,
    /// A save that was interrupted after its commit: the episode is already episode `index`, so
    /// only the journal was deleted.
    AlreadySaved { index: i64, seed: u64 },
}

impl std::fmt::Display for Recovery {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Recovery::Kept { index, frames, seed, dropped_bytes } => {
                write!(f, "recovered the unfinished episode of an earlier run (seed {seed}, {frames} frames) as episode {index}")?;
                if *dropped_bytes > 0 {
                    write!(
                        f,
                        "; the last {dropped_bytes} bytes of its journal were torn or damaged and were dropped, the {frames} frames before them are kept"
                    )?;
                }
                Ok(())
            }
            Recovery::Discarded { frames, seed } => write!(f, "discarded the unfinished episode of an earlier run (seed {seed}, {frames} frames)"),
            Recovery::DiscardedUnreadable => write!(f, "discarded the journal of an earlier run, whose header was unreadable"),
            Recovery::AlreadySaved { index, seed } => {
                write!(f, "the episode of an earlier run (seed {seed}) had been saved as episode {index} before it stopped; removed its journal")
            }
        }
    }
}

/// What to do with the unfinished episode a journal holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Unfinished {
    /// Save it as an episode marked `recovered`.
    Keep,
    /// Delete it.
    Discard,
}

/// Saves or deletes the unfinished episode in the journal of the writer's dataset, if there is
/// one. Idempotent: an episode the index already holds is never saved twice, and a journal
/// without frames is simply removed.
pub fn recover_journal(writer: &mut Writer, unfinished: Unfinished) -> Result<Option<Recovery>> {
    let root = writer.root().to_path_buf();
    let path = journal::journal_path(&root);
    let found = match journal::read(&root) {
        Ok(Some(found)) => found,
        Ok(None) => return Ok(None),
        // A journal whose header is gone can still be deleted: nothing else can be done with it.
        Err(_) if unfinished == Unfinished::Discard && path.exists() => {
            journal::discard(&root)?;
            return Ok(Some(Recovery::DiscardedUnreadable));
        }
        Err(what) => return Err(invalid(&path, what)),
    };
    let mut meta = found.meta;
    let frames = found.frames.len();
    let seed = meta.seed;
    if let Some(row) = writer.find(&meta.id) {
        let index = row.index;
        journal::discard(&root)?;
        return Ok(Some(Recovery::AlreadySaved { index, seed }));
    }
    if unfinished == Unfinished::Keep && frames > 0 {
        meta.recovered = true;
        meta.ending = "interrupted".into();
        meta.score = found.frames.iter().map(|f| f64::from(f.reward)).sum();
        let row = writer.append(meta, &found.frames)?;
        journal::discard(&root)?;
        return Ok(Some(Recovery::Kept { index: row.index, frames, seed, dropped_bytes: found.dropped_bytes }));
    }
    journal::discard(&root)?;
    Ok(Some(Recovery::Discarded { frames, seed }))
}

pub(super) fn timestamp(frame: usize) -> f32 {
    frame as f32 / FPS as f32
}

fn arrow(path: &Path) -> impl FnOnce(arrow_schema::ArrowError) -> DatasetError + '_ {
    move |error| DatasetError::Arrow { path: path.to_path_buf(), error }
}

fn pretty(value: &Value) -> Vec<u8> {
    // LeRobot writes its meta JSON with an indent of 4.
    let mut out = Vec::new();
    let mut ser = serde_json::Serializer::with_formatter(&mut out, serde_json::ser::PrettyFormatter::with_indent(b"    "));
    if value.serialize(&mut ser).is_err() {
        out = value.to_string().into_bytes();
    }
    out.push(b'\n');
    out
}

fn list_of(t: DataType) -> DataType {
    DataType::List(Arc::new(Field::new("element", t, true)))
}

fn float_list(values: impl Iterator<Item = f32>, per_row: usize, rows: usize) -> ArrayRef {
    let mut builder = ListBuilder::new(Float32Builder::new()).with_field(Arc::new(Field::new("element", DataType::Float32, true)));
    let values: Vec<f32> = values.collect();
    for r in 0..rows {
        builder.values().append_slice(&values[r * per_row..(r + 1) * per_row]);
        builder.append(true);
    }
    Arc::new(builder.finish())
}

fn image_fields() -> Fields {
    Fields::from(vec![Field::new("bytes", DataType::Binary, true), Field::new("path", DataType::Utf8, true)])
}

/// A data file's rows: the columns of [`FEATURES`], in its order.
fn frames_batch(frames: &[FrameRecord], episode: i64, first_index: i64) -> std::result::Result<RecordBatch, arrow_schema::ArrowError> {
    let n = frames.len();
    let mut fields = Vec::with_capacity(FEATURES.len());
    let mut columns: Vec<ArrayRef> = Vec::with_capacity(FEATURES.len());
    for feature in &FEATURES {
        let column: ArrayRef = match feature.name {
            "observation.image" => {
                let mut bytes = BinaryBuilder::new();
                let mut paths = StringBuilder::new();
                for (i, f) in frames.iter().enumerate() {
                    bytes.append_value(&f.image_png);
                    paths.append_value(format!("frame-{i:06}.png"));
                }
                Arc::new(StructArray::try_new(image_fields(), vec![Arc::new(bytes.finish()) as ArrayRef, Arc::new(paths.finish())], None)?)
            }
            "observation.state" => float_list(frames.iter().flat_map(|f| f.state), feature.dim(), n),
            "action" => float_list(frames.iter().flat_map(|f| f.action), feature.dim(), n),
            "action.class" => Arc::new(Int64Array::from_iter_values(frames.iter().map(|f| f.class))),
            "next.reward" => Arc::new(Float32Array::from_iter_values(frames.iter().map(|f| f.reward))),
            "next.done" => Arc::new(BooleanArray::from(frames.iter().map(|f| f.done).collect::<Vec<_>>())),
            "source" => Arc::new(Int64Array::from_iter_values(frames.iter().map(|f| f.source))),
            "intervention" => Arc::new(BooleanArray::from(frames.iter().map(|f| f.intervention).collect::<Vec<_>>())),
            "timestamp" => Arc::new(Float32Array::from_iter_values((0..n).map(timestamp))),
            "frame_index" => Arc::new(Int64Array::from_iter_values(0..n as i64)),
            "episode_index" => Arc::new(Int64Array::from_iter_values(std::iter::repeat_n(episode, n))),
            "index" => Arc::new(Int64Array::from_iter_values(first_index..first_index + n as i64)),
            "task_index" => Arc::new(Int64Array::from_iter_values(std::iter::repeat_n(0, n))),
            other => return Err(arrow_schema::ArrowError::SchemaError(format!("no column is written for the feature {other:?}"))),
        };
        let data_type = match feature.dtype {
            Dtype::Image => DataType::Struct(image_fields()),
            Dtype::Float32 if feature.dim() > 1 => list_of(DataType::Float32),
            Dtype::Float32 => DataType::Float32,
            Dtype::Int64 => DataType::Int64,
            Dtype::Bool => DataType::Boolean,
        };
        fields.push(Field::new(feature.name, data_type, true));
        columns.push(column);
    }
    RecordBatch::try_new(Arc::new(Schema::new(fields)), columns)
}

fn tasks_batch() -> std::result::Result<RecordBatch, arrow_schema::ArrowError> {
    // pandas metadata makes `task` the index column, which is how lerobot reads task strings.
    let pandas = r#"{"index_columns": ["task"], "column_indexes": [{"name": null, "field_name": null, "pandas_type": "unicode", "numpy_type": "object", "metadata": {"encoding": "UTF-8"}}], "columns": [{"name": "task_index", "field_name": "task_index", "pandas_type": "int64", "numpy_type": "int64", "metadata": null}, {"name": "task", "field_name": "task", "pandas_type": "unicode", "numpy_type": "object", "metadata": null}]}"#;
    let schema = Schema::new_with_metadata(
        vec![Field::new("task_index", DataType::Int64, true), Field::new("task", DataType::Utf8, true)],
        HashMap::from([("pandas".to_string(), pandas.to_string())]),
    );
    RecordBatch::try_new(Arc::new(schema), vec![Arc::new(Int64Array::from(vec![0i64])), Arc::new(StringArray::from(vec![TASK]))])
}

/// The episode index: LeRobot's columns, Pitlane's metadata, and each episode's statistics.
fn episodes_batch(episodes: &[&EpisodeRow]) -> std::result::Result<RecordBatch, arrow_schema::ArrowError> {
    let ints = |f: &dyn Fn(&EpisodeRow) -> i64| Arc::new(Int64Array::from_iter_values(episodes.iter().copied().map(f))) as ArrayRef;
    let meta = |e: &EpisodeRow| e.meta.clone().unwrap_or_default();
    let strings = |f: &dyn Fn(EpisodeMeta) -> String| Arc::new(StringArray::from_iter_values(episodes.iter().copied().map(|e| f(meta(e))))) as ArrayRef;
    let mut tasks = ListBuilder::new(StringBuilder::new()).with_field(Arc::new(Field::new("element", DataType::Utf8, true)));
    let mut histograms = ListBuilder::new(Int64Builder::new()).with_field(Arc::new(Field::new("element", DataType::Int64, true)));
    for e in episodes {
        tasks.values().append_value(TASK);
        tasks.append(true);
        match &e.image_histogram {
            Some(h) => {
                histograms.values().append_slice(h);
                histograms.append(true);
            }
            None => histograms.append(false),
        }
    }
    let mut fields = vec![
        Field::new("episode_index", DataType::Int64, true),
        Field::new("tasks", list_of(DataType::Utf8), true),
        Field::new("length", DataType::Int64, true),
        Field::new("data/chunk_index", DataType::Int64, true),
        Field::new("data/file_index", DataType::Int64, true),
        Field::new("dataset_from_index", DataType::Int64, true),
        Field::new("dataset_to_index", DataType::Int64, true),
        // Where the episode's own row is: the index is one file (lerobot's tools, such as
        // lerobot-edit-dataset, read these).
        Field::new("meta/episodes/chunk_index", DataType::Int64, true),
        Field::new("meta/episodes/file_index", DataType::Int64, true),
        Field::new("seed", DataType::UInt64, true),
        Field::new("env", DataType::Utf8, true),
        Field::new("driver", DataType::Utf8, true),
        Field::new("settings", DataType::Utf8, true),
        Field::new("score", DataType::Float64, true),
        Field::new("ending", DataType::Utf8, true),
        Field::new("tiles", DataType::Int64, true),
        Field::new("tiles_total", DataType::Int64, true),
        Field::new("recovered", DataType::Boolean, true),
        Field::new("erased_frames", DataType::Int64, true),
        Field::new(EPISODE_ID, DataType::Utf8, true),
        Field::new(IMAGE_HISTOGRAM, list_of(DataType::Int64), true),
    ];
    let mut columns: Vec<ArrayRef> = vec![
        ints(&|e| e.index),
        Arc::new(tasks.finish()),
        ints(&|e| e.length),
        ints(&|e| e.chunk),
        ints(&|e| e.file),
        ints(&|e| e.from),
        ints(&|e| e.to),
        ints(&|_| 0),
        ints(&|_| 0),
        Arc::new(UInt64Array::from_iter_values(episodes.iter().copied().map(|e| meta(e).seed))),
        strings(&|m| m.env),
        strings(&|m| m.driver),
        strings(&|m| m.settings),
        Arc::new(Float64Array::from_iter_values(episodes.iter().copied().map(|e| meta(e).score))),
        strings(&|m| m.ending),
        ints(&|e| meta(e).tiles),
        ints(&|e| meta(e).tiles_total),
        Arc::new(BooleanArray::from(episodes.iter().copied().map(|e| meta(e).recovered).collect::<Vec<_>>())),
        ints(&|e| meta(e).erased_frames),
        strings(&|m| m.id),
        Arc::new(histograms.finish()),
    ];
    // stats/<feature>/<stat>, as lerobot writes them: list<double>, the count list<int64>.
    for feature in FEATURES.iter().filter(|f| f.is_numeric()) {
        for stat in STAT_KEYS {
            let of = |e: &EpisodeRow| -> Option<Vec<f64>> {
                let s = e.stats.as_ref()?.get(feature.name)?;
                let v = s.get(stat);
                (!v.is_empty()).then_some(v)
            };
            let column: ArrayRef = if stat == "count" {
                let mut b = ListBuilder::new(Int64Builder::new()).with_field(Arc::new(Field::new("element", DataType::Int64, true)));
                for e in episodes {
                    match of(e) {
                        Some(v) => {
                            b.values().append_slice(&v.iter().map(|&c| c as i64).collect::<Vec<_>>());
                            b.append(true);
                        }
                        None => b.append(false),
                    }
                }
                Arc::new(b.finish())
            } else {
                let mut b = ListBuilder::new(Float64Builder::new()).with_field(Arc::new(Field::new("element", DataType::Float64, true)));
                for e in episodes {
                    match of(e) {
                        Some(v) => {
                            b.values().append_slice(&v);
                            b.append(true);
                        }
                        None => b.append(false),
                    }
                }
                Arc::new(b.finish())
            };
            fields.push(Field::new(stats_column(feature.name, stat), column.data_type().clone(), true));
            columns.push(column);
        }
    }
    RecordBatch::try_new(Arc::new(Schema::new(fields)), columns)
}

fn parquet_bytes(path: &Path, batch: &RecordBatch) -> Result<Vec<u8>> {
    let props = WriterProperties::builder().set_compression(Compression::SNAPPY).build();
    let mut buffer = Vec::new();
    let parquet = |error| DatasetError::Parquet { path: path.to_path_buf(), error };
    let mut writer = ArrowWriter::try_new(&mut buffer, batch.schema(), Some(props)).map_err(parquet)?;
    writer.write(batch).map_err(parquet)?;
    writer.close().map_err(parquet)?;
    Ok(buffer)
}

fn write_parquet(path: &Path, batch: &RecordBatch) -> Result<()> {
    Ok(files::write_atomic(path, &parquet_bytes(path, batch)?)?)
}
