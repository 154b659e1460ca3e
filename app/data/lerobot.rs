//! LeRobot v3.0 datasets on disk (`../shared/spec/lerobot-v3.md`): the writer used by recording,
//! the reader used by training, `dataset info` and `dataset check`.
//!
//! Layout: `meta/info.json`, `meta/stats.json`, `meta/tasks.parquet`,
//! `meta/episodes/chunk-000/file-000.parquet` (one row per episode) and one data file per
//! episode, `data/chunk-CCC/file-FFF.parquet`. Appending an episode writes its data file and
//! then rewrites the small meta files; every file is written under a temporary name and renamed,
//! and `info.json` goes last, so a crash leaves either the old dataset or the new one.
//!
//! Per frame: `observation.image` (PNG bytes in a struct<bytes, path>), `observation.state`
//! (the 7 sensors), `action`, `action.class` (the codec's label), `next.reward`, `next.done`,
//! `source` (0 human, 1 expert, 2 autopilot), `intervention`, and LeRobot's five index columns.
//! Per episode, beyond LeRobot's columns: `seed`, `env`, `driver`, `settings` (JSON), `score`,
//! `ending`, `tiles`, `tiles_total`, `recovered`, `erased_frames`, and the image's channel
//! histograms (for `stats.json` without decoding old episodes again).

use super::codec::{ActionClass, ClassHistogram};
use arrow_array::builder::{BinaryBuilder, Float32Builder, Int64Builder, ListBuilder, StringBuilder};
use arrow_array::{Array, ArrayRef, BooleanArray, Float32Array, Float64Array, Int64Array, RecordBatch, StringArray, StructArray};
use arrow_schema::{DataType, Field, Fields, Schema};
use parquet::arrow::ArrowWriter;
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use parquet::basic::Compression;
use parquet::file::properties::WriterProperties;
use serde::{Deserialize, Serialize};
use serde_json::{Value, json};
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

pub const FPS: u32 = 50;
pub const CHUNKS_SIZE: u64 = 1000;
pub const TASK: &str = "Drive a lap of the CarRacing-v3 track";
pub const ENV_NAME: &str = concat!("CarRacing-v3 (Gymnasium 1.4.0 semantics, pitlane ", env!("CARGO_PKG_VERSION"), ")");
pub const STATE_NAMES: [&str; 7] = crate::sim::env::SENSOR_NAMES;
pub const ACTION_NAMES: [&str; 3] = ["steer", "gas", "brake"];
const IMAGE_SHAPE: [usize; 3] = [96, 96, 3];
const INFO_PATH: &str = "meta/info.json";
const STATS_PATH: &str = "meta/stats.json";
const TASKS_PATH: &str = "meta/tasks.parquet";
const EPISODES_PATH: &str = "meta/episodes/chunk-000/file-000.parquet";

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
}

#[derive(Debug, thiserror::Error)]
pub enum DatasetError {
    #[error("{path}: {what}")]
    Invalid { path: PathBuf, what: String },
    #[error("{path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{path}: not a readable parquet file ({source}); the file may be truncated or not parquet")]
    Parquet { path: PathBuf, source: parquet::errors::ParquetError },
    #[error("{path}: {source}")]
    Arrow { path: PathBuf, source: arrow_schema::ArrowError },
}

pub type Result<T> = std::result::Result<T, DatasetError>;

fn invalid(path: &Path, what: impl Into<String>) -> DatasetError {
    DatasetError::Invalid { path: path.to_path_buf(), what: what.into() }
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> DatasetError + '_ {
    move |source| DatasetError::Io { path: path.to_path_buf(), source }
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
                DatasetError::Io { path: info_path.clone(), source }
            }
        })?;
        let info: Value = serde_json::from_str(&text).map_err(|err| invalid(&info_path, format!("not valid JSON: {err}")))?;
        match info.get("codebase_version").and_then(Value::as_str) {
            Some("v3.0") => {}
            Some(other) => return Err(invalid(&info_path, format!("codebase_version is {other:?}; only LeRobot v3.0 datasets are supported"))),
            None => return Err(invalid(&info_path, "has no codebase_version (expected \"v3.0\")")),
        }
        if info.get("features").and_then(Value::as_object).is_none() {
            return Err(invalid(&info_path, "has no \"features\" object"));
        }
        let episodes = read_episodes(&root.join(EPISODES_PATH))?;
        Ok(Dataset { root: root.to_path_buf(), info, episodes })
    }

    /// Opens `root`, or prepares a new dataset there if it holds none yet.
    pub fn open_or_create(root: &Path) -> Result<Dataset> {
        if root.join(INFO_PATH).exists() {
            let dataset = Dataset::open(root)?;
            let features = dataset.info.get("features").and_then(Value::as_object);
            let missing: Vec<&str> = ["observation.image", "observation.state", "action", "action.class", "source", "intervention"]
                .into_iter()
                .filter(|k| features.is_none_or(|f| !f.contains_key(*k)))
                .collect();
            if !missing.is_empty() {
                return Err(invalid(
                    &root.join(INFO_PATH),
                    format!("lacks the features {missing:?} that Pitlane records; record into a new directory instead"),
                ));
            }
            return Ok(dataset);
        }
        if root.exists() && std::fs::read_dir(root).map_err(io(root))?.filter_map(|e| e.ok()).any(|e| e.file_name() != ".pitlane") {
            return Err(invalid(root, "exists, is not empty and holds no meta/info.json: pick a new directory for the dataset"));
        }
        std::fs::create_dir_all(root).map_err(io(root))?;
        Ok(Dataset { root: root.to_path_buf(), info: Value::Null, episodes: Vec::new() })
    }

    pub fn total_frames(&self) -> i64 {
        self.episodes.last().map_or(0, |e| e.to)
    }

    fn data_path(&self, chunk: i64, file: i64) -> PathBuf {
        self.root.join(format!("data/chunk-{chunk:03}/file-{file:03}.parquet"))
    }

    /// The data file of an episode.
    pub fn episode_path(&self, episode: &EpisodeRow) -> PathBuf {
        self.data_path(episode.chunk, episode.file)
    }

    /// Appends one episode: its data file, then the meta files, `info.json` last. Writing the
    /// same episode again after a crash (the journal is still there) overwrites the same file.
    pub fn append_episode(&mut self, meta: EpisodeMeta, frames: &[FrameRecord]) -> Result<()> {
        if frames.is_empty() {
            return Err(invalid(&self.root, "an episode needs at least one frame"));
        }
        let index = self.episodes.len() as i64;
        let (chunk, file) = match self.episodes.last() {
            None => (0, 0),
            Some(last) if (last.file + 1) as u64 >= CHUNKS_SIZE => (last.chunk + 1, 0),
            Some(last) => (last.chunk, last.file + 1),
        };
        let from = self.total_frames();
        let to = from + frames.len() as i64;
        let path = self.data_path(chunk, file);
        let batch = frames_batch(frames, index, from).map_err(|source| DatasetError::Arrow { path: path.clone(), source })?;
        write_parquet(&path, &batch)?;

        let image_histogram = Some(image_histogram(frames.iter().map(|f| f.image_png.as_slice()), &path)?);
        let mut episodes = self.episodes.clone();
        episodes.push(EpisodeRow { index, length: to - from, chunk, file, from, to, meta: Some(meta), image_histogram });
        write_parquet(&self.root.join(TASKS_PATH), &tasks_batch().map_err(|source| DatasetError::Arrow { path: self.root.join(TASKS_PATH), source })?)?;
        let episodes_path = self.root.join(EPISODES_PATH);
        let batch = episodes_batch(&episodes).map_err(|source| DatasetError::Arrow { path: episodes_path.clone(), source })?;
        write_parquet(&episodes_path, &batch)?;
        let probe = Dataset { root: self.root.clone(), info: self.info.clone(), episodes: episodes.clone() };
        let stats = probe.compute_stats()?;
        write_atomic(&self.root.join(STATS_PATH), &pretty(&stats))?;
        let info = info_json(episodes.len(), to);
        write_atomic(&self.root.join(INFO_PATH), &pretty(&info))?;
        self.episodes = episodes;
        self.info = info;
        Ok(())
    }

    /// Reads every frame of an episode.
    pub fn read_episode(&self, episode: &EpisodeRow) -> Result<Vec<FrameRecord>> {
        let path = self.episode_path(episode);
        let frames = read_frames(&path)?;
        let rows: Vec<FrameRecord> = frames.into_iter().filter(|(ep, _, _)| *ep == episode.index).map(|(_, _, f)| f).collect();
        if rows.len() as i64 != episode.length {
            return Err(invalid(&path, format!("episode {} has {} frames here but the episode index says {}", episode.index, rows.len(), episode.length)));
        }
        Ok(rows)
    }

    /// `action.class` of every frame, per episode (without decoding images).
    pub fn classes(&self) -> Result<Vec<Vec<i64>>> {
        let mut out = Vec::with_capacity(self.episodes.len());
        for episode in &self.episodes {
            let path = self.episode_path(episode);
            let columns = read_columns(&path, &["action.class", "episode_index"])?;
            let class = int64_column(&columns, "action.class", &path)?;
            let ep = int64_column(&columns, "episode_index", &path)?;
            out.push(class.iter().zip(ep).filter(|(_, e)| **e == episode.index).map(|(c, _)| *c).collect());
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

    /// `meta/stats.json` as LeRobot writes it: min, max, mean, std, count, q01…q99 per feature.
    pub fn compute_stats(&self) -> Result<Value> {
        let numeric: [(&str, usize); 11] = [
            ("observation.state", 7),
            ("action", 3),
            ("action.class", 1),
            ("next.reward", 1),
            ("next.done", 1),
            ("source", 1),
            ("intervention", 1),
            ("timestamp", 1),
            ("frame_index", 1),
            ("episode_index", 1),
            ("index", 1),
        ];
        let mut values: HashMap<&str, Vec<Vec<f64>>> = numeric.iter().map(|&(k, d)| (k, vec![Vec::new(); d])).collect();
        let mut histogram = vec![0i64; 768];
        for episode in &self.episodes {
            let path = self.episode_path(episode);
            let names: Vec<&str> = numeric.iter().map(|(k, _)| *k).collect();
            let columns = read_columns(&path, &names)?;
            for &(name, dim) in &numeric {
                // Datasets of other tools may lack Pitlane's extra features.
                let Some(column) = columns.get(name) else { continue };
                let flat = as_f64_rows(column.as_ref(), dim).map_err(|what| invalid(&path, format!("column {name:?}: {what}")))?;
                let per_dim = values.get_mut(name).ok_or_else(|| invalid(&path, "stats table"))?;
                for row in flat.chunks(dim) {
                    for (d, v) in row.iter().enumerate() {
                        per_dim[d].push(*v);
                    }
                }
            }
            let episode_histogram = match &episode.image_histogram {
                Some(h) if h.len() == 768 => h.clone(),
                _ => {
                    let frames = self.read_episode(episode)?;
                    image_histogram(frames.iter().map(|f| f.image_png.as_slice()), &path)?
                }
            };
            for (total, h) in histogram.iter_mut().zip(episode_histogram) {
                *total += h;
            }
        }
        let mut stats = serde_json::Map::new();
        stats.insert("observation.image".into(), image_stats(&histogram));
        for (name, _) in numeric {
            if let Some(per_dim) = values.get_mut(name).filter(|v| v.first().is_some_and(|d| !d.is_empty())) {
                stats.insert(name.into(), vector_stats(per_dim));
            }
        }
        Ok(Value::Object(stats))
    }
}

/// The 768-bin (3 × 256) pixel histogram of a run of PNG frames.
fn image_histogram<'a>(pngs: impl Iterator<Item = &'a [u8]>, path: &Path) -> Result<Vec<i64>> {
    let mut histogram = vec![0i64; 768];
    for (i, png) in pngs.enumerate() {
        let rgb = decode_png(png).map_err(|what| invalid(path, format!("frame {i}: {what}")))?;
        for px in rgb.chunks_exact(3) {
            for c in 0..3 {
                histogram[c * 256 + px[c] as usize] += 1;
            }
        }
    }
    Ok(histogram)
}

/// A 96x96 RGB PNG to its pixels, with a message a person can act on otherwise.
pub fn decode_png(png: &[u8]) -> std::result::Result<Vec<u8>, String> {
    let image = image::load_from_memory_with_format(png, image::ImageFormat::Png).map_err(|err| format!("the image is not a readable PNG ({err})"))?;
    if image.color() != image::ColorType::Rgb8 {
        return Err(format!("the image is {:?}; LeRobot's 3-channel feature needs 8-bit RGB", image.color()));
    }
    if (image.width() as usize, image.height() as usize) != (IMAGE_SHAPE[1], IMAGE_SHAPE[0]) {
        return Err(format!("the image is {}x{}, the feature is 96x96", image.width(), image.height()));
    }
    Ok(image.into_rgb8().into_raw())
}

/// 96x96 RGB pixels to a PNG file's bytes.
pub fn encode_png(rgb: &[u8]) -> std::result::Result<Vec<u8>, String> {
    use image::ImageEncoder;
    let mut out = Vec::with_capacity(16 * 1024);
    image::codecs::png::PngEncoder::new_with_quality(&mut out, image::codecs::png::CompressionType::Fast, image::codecs::png::FilterType::Adaptive)
        .write_image(rgb, IMAGE_SHAPE[1] as u32, IMAGE_SHAPE[0] as u32, image::ExtendedColorType::Rgb8)
        .map_err(|err| format!("PNG encoding failed: {err}"))?;
    Ok(out)
}

fn quantile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return 0.0;
    }
    // numpy's default (linear) quantile.
    let pos = q * (sorted.len() - 1) as f64;
    let (lo, hi) = (pos.floor() as usize, pos.ceil() as usize);
    sorted[lo] + (sorted[hi] - sorted[lo]) * (pos - lo as f64)
}

const QUANTILES: [(&str, f64); 5] = [("q01", 0.01), ("q10", 0.10), ("q50", 0.50), ("q90", 0.90), ("q99", 0.99)];

fn vector_stats(per_dim: &mut [Vec<f64>]) -> Value {
    let mut out = serde_json::Map::new();
    let count = per_dim.first().map_or(0, Vec::len);
    for v in per_dim.iter_mut() {
        v.sort_by(f64::total_cmp);
    }
    let each = |f: &dyn Fn(&[f64]) -> f64| Value::from(per_dim.iter().map(|v| f(v)).collect::<Vec<f64>>());
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
    out.insert("min".into(), each(&|v| v.first().copied().unwrap_or(0.0)));
    out.insert("max".into(), each(&|v| v.last().copied().unwrap_or(0.0)));
    out.insert("mean".into(), each(&mean));
    out.insert("std".into(), each(&|v| {
        let m = mean(v);
        (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / v.len().max(1) as f64).sqrt()
    }));
    out.insert("count".into(), json!([count]));
    for (name, q) in QUANTILES {
        out.insert(name.into(), each(&|v| quantile(v, q)));
    }
    Value::Object(out)
}

/// Per-channel image stats on LeRobot's 0..1 scale, shaped (3, 1, 1), from the histogram.
fn image_stats(histogram: &[i64]) -> Value {
    let mut per: HashMap<&str, Vec<f64>> = HashMap::new();
    let mut count = 0;
    for c in 0..3 {
        let h = &histogram[c * 256..(c + 1) * 256];
        let n: i64 = h.iter().sum();
        count = n;
        let nf = n.max(1) as f64;
        let level = |i: usize| i as f64 / 255.0;
        let mean = h.iter().enumerate().map(|(i, &k)| level(i) * k as f64).sum::<f64>() / nf;
        let var = h.iter().enumerate().map(|(i, &k)| (level(i) - mean).powi(2) * k as f64).sum::<f64>() / nf;
        let min = h.iter().position(|&k| k > 0).map_or(0.0, level);
        let max = h.iter().rposition(|&k| k > 0).map_or(0.0, level);
        per.entry("min").or_default().push(min);
        per.entry("max").or_default().push(max);
        per.entry("mean").or_default().push(mean);
        per.entry("std").or_default().push(var.sqrt());
        for (name, q) in QUANTILES {
            // The level at which the cumulative count first reaches q of the pixels.
            let target = (q * n as f64).ceil() as i64;
            let mut acc = 0;
            let at = h.iter().position(|&k| {
                acc += k;
                acc >= target.max(1)
            });
            per.entry(name).or_default().push(at.map_or(0.0, level));
        }
    }
    let mut out = serde_json::Map::new();
    for (name, v) in per {
        out.insert(name.into(), Value::from(v.into_iter().map(|x| json!([[x]])).collect::<Vec<_>>()));
    }
    out.insert("count".into(), json!([count / (IMAGE_SHAPE[0] * IMAGE_SHAPE[1]) as i64]));
    Value::Object(out)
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

fn info_json(episodes: usize, frames: i64) -> Value {
    let scalar = |dtype: &str| json!({"dtype": dtype, "shape": [1], "names": null});
    json!({
        "codebase_version": "v3.0",
        "robot_type": "car_racing",
        "total_episodes": episodes,
        "total_frames": frames,
        "total_tasks": 1,
        "chunks_size": CHUNKS_SIZE,
        "data_files_size_in_mb": 100,
        "video_files_size_in_mb": 200,
        "fps": FPS,
        "splits": {"train": format!("0:{episodes}")},
        "data_path": "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet",
        "video_path": null,
        "features": {
            "observation.image": {"dtype": "image", "shape": IMAGE_SHAPE, "names": ["height", "width", "channels"]},
            "observation.state": {"dtype": "float32", "shape": [7], "names": STATE_NAMES},
            "action": {"dtype": "float32", "shape": [3], "names": ACTION_NAMES},
            "action.class": scalar("int64"),
            "next.reward": scalar("float32"),
            "next.done": scalar("bool"),
            "source": scalar("int64"),
            "intervention": scalar("bool"),
            "timestamp": scalar("float32"),
            "frame_index": scalar("int64"),
            "episode_index": scalar("int64"),
            "index": scalar("int64"),
            "task_index": scalar("int64"),
        }
    })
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

fn frames_batch(frames: &[FrameRecord], episode: i64, first_index: i64) -> std::result::Result<RecordBatch, arrow_schema::ArrowError> {
    let n = frames.len();
    let mut bytes = BinaryBuilder::new();
    let mut paths = StringBuilder::new();
    for (i, f) in frames.iter().enumerate() {
        bytes.append_value(&f.image_png);
        paths.append_value(format!("frame-{i:06}.png"));
    }
    let image = StructArray::try_new(image_fields(), vec![Arc::new(bytes.finish()) as ArrayRef, Arc::new(paths.finish())], None)?;
    let list_type = DataType::List(Arc::new(Field::new("element", DataType::Float32, true)));
    let schema = Schema::new(vec![
        Field::new("observation.image", DataType::Struct(image_fields()), true),
        Field::new("observation.state", list_type.clone(), true),
        Field::new("action", list_type, true),
        Field::new("action.class", DataType::Int64, true),
        Field::new("next.reward", DataType::Float32, true),
        Field::new("next.done", DataType::Boolean, true),
        Field::new("source", DataType::Int64, true),
        Field::new("intervention", DataType::Boolean, true),
        Field::new("timestamp", DataType::Float32, true),
        Field::new("frame_index", DataType::Int64, true),
        Field::new("episode_index", DataType::Int64, true),
        Field::new("index", DataType::Int64, true),
        Field::new("task_index", DataType::Int64, true),
    ]);
    let columns: Vec<ArrayRef> = vec![
        Arc::new(image),
        float_list(frames.iter().flat_map(|f| f.state), 7, n),
        float_list(frames.iter().flat_map(|f| f.action), 3, n),
        Arc::new(Int64Array::from_iter_values(frames.iter().map(|f| f.class))),
        Arc::new(Float32Array::from_iter_values(frames.iter().map(|f| f.reward))),
        Arc::new(BooleanArray::from(frames.iter().map(|f| f.done).collect::<Vec<_>>())),
        Arc::new(Int64Array::from_iter_values(frames.iter().map(|f| f.source))),
        Arc::new(BooleanArray::from(frames.iter().map(|f| f.intervention).collect::<Vec<_>>())),
        Arc::new(Float32Array::from_iter_values((0..n).map(|i| i as f32 / FPS as f32))),
        Arc::new(Int64Array::from_iter_values(0..n as i64)),
        Arc::new(Int64Array::from_iter_values(std::iter::repeat_n(episode, n))),
        Arc::new(Int64Array::from_iter_values(first_index..first_index + n as i64)),
        Arc::new(Int64Array::from_iter_values(std::iter::repeat_n(0, n))),
    ];
    RecordBatch::try_new(Arc::new(schema), columns)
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

fn episodes_batch(episodes: &[EpisodeRow]) -> std::result::Result<RecordBatch, arrow_schema::ArrowError> {
    let ints = |f: &dyn Fn(&EpisodeRow) -> i64| Arc::new(Int64Array::from_iter_values(episodes.iter().map(f))) as ArrayRef;
    let meta = |e: &EpisodeRow| e.meta.clone().unwrap_or_default();
    let strings = |f: &dyn Fn(EpisodeMeta) -> String| Arc::new(StringArray::from_iter_values(episodes.iter().map(|e| f(meta(e))))) as ArrayRef;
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
    let list = |t: DataType| DataType::List(Arc::new(Field::new("element", t, true)));
    let schema = Schema::new(vec![
        Field::new("episode_index", DataType::Int64, true),
        Field::new("tasks", list(DataType::Utf8), true),
        Field::new("length", DataType::Int64, true),
        Field::new("data/chunk_index", DataType::Int64, true),
        Field::new("data/file_index", DataType::Int64, true),
        Field::new("dataset_from_index", DataType::Int64, true),
        Field::new("dataset_to_index", DataType::Int64, true),
        Field::new("seed", DataType::Int64, true),
        Field::new("env", DataType::Utf8, true),
        Field::new("driver", DataType::Utf8, true),
        Field::new("settings", DataType::Utf8, true),
        Field::new("score", DataType::Float64, true),
        Field::new("ending", DataType::Utf8, true),
        Field::new("tiles", DataType::Int64, true),
        Field::new("tiles_total", DataType::Int64, true),
        Field::new("recovered", DataType::Boolean, true),
        Field::new("erased_frames", DataType::Int64, true),
        Field::new("pitlane/image_histogram", list(DataType::Int64), true),
    ]);
    let columns: Vec<ArrayRef> = vec![
        ints(&|e| e.index),
        Arc::new(tasks.finish()),
        ints(&|e| e.length),
        ints(&|e| e.chunk),
        ints(&|e| e.file),
        ints(&|e| e.from),
        ints(&|e| e.to),
        ints(&|e| meta(e).seed as i64),
        strings(&|m| m.env),
        strings(&|m| m.driver),
        strings(&|m| m.settings),
        Arc::new(Float64Array::from_iter_values(episodes.iter().map(|e| meta(e).score))),
        strings(&|m| m.ending),
        ints(&|e| meta(e).tiles),
        ints(&|e| meta(e).tiles_total),
        Arc::new(BooleanArray::from(episodes.iter().map(|e| meta(e).recovered).collect::<Vec<_>>())),
        ints(&|e| meta(e).erased_frames),
        Arc::new(histograms.finish()),
    ];
    RecordBatch::try_new(Arc::new(schema), columns)
}

/// Writes `bytes` to `path` through a temporary file in the same directory and a rename.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    use std::io::Write;
    let dir = path.parent().unwrap_or(Path::new("."));
    std::fs::create_dir_all(dir).map_err(io(dir))?;
    let tmp = temp_name(path);
    let mut file = std::fs::File::create(&tmp).map_err(io(&tmp))?;
    file.write_all(bytes).map_err(io(&tmp))?;
    file.sync_all().map_err(io(&tmp))?;
    std::fs::rename(&tmp, path).map_err(io(path))
}

fn temp_name(path: &Path) -> PathBuf {
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    path.with_file_name(format!(".{name}.tmp"))
}

fn write_parquet(path: &Path, batch: &RecordBatch) -> Result<()> {
    let props = WriterProperties::builder().set_compression(Compression::SNAPPY).build();
    let mut buffer = Vec::new();
    let parquet = |source| DatasetError::Parquet { path: path.to_path_buf(), source };
    let mut writer = ArrowWriter::try_new(&mut buffer, batch.schema(), Some(props)).map_err(parquet)?;
    writer.write(batch).map_err(parquet)?;
    writer.close().map_err(parquet)?;
    write_atomic(path, &buffer)
}

/// Named columns of a parquet file (all row groups concatenated).
fn read_columns(path: &Path, names: &[&str]) -> Result<HashMap<String, ArrayRef>> {
    let file = std::fs::File::open(path).map_err(io(path))?;
    let parquet = |source| DatasetError::Parquet { path: path.to_path_buf(), source };
    let builder = ParquetRecordBatchReaderBuilder::try_new(file).map_err(parquet)?;
    let schema = builder.schema().clone();
    let roots: Vec<usize> = names.iter().filter_map(|n| schema.index_of(n).ok()).collect();
    let mask = parquet::arrow::ProjectionMask::roots(builder.parquet_schema(), roots);
    let reader = builder.with_projection(mask).build().map_err(parquet)?;
    let mut batches = Vec::new();
    for batch in reader {
        batches.push(batch.map_err(|source| DatasetError::Arrow { path: path.to_path_buf(), source })?);
    }
    let mut out = HashMap::new();
    let Some(first) = batches.first() else {
        return Ok(out);
    };
    for (i, field) in first.schema().fields().iter().enumerate() {
        let parts: Vec<&dyn Array> = batches.iter().map(|b| b.column(i).as_ref()).collect();
        let joined = arrow_select::concat::concat(&parts).map_err(|source| DatasetError::Arrow { path: path.to_path_buf(), source })?;
        out.insert(field.name().clone(), joined);
    }
    Ok(out)
}

fn int64_column<'a>(columns: &'a HashMap<String, ArrayRef>, name: &str, path: &Path) -> Result<&'a [i64]> {
    let column = columns.get(name).ok_or_else(|| invalid(path, format!("has no column {name:?}")))?;
    column
        .as_any()
        .downcast_ref::<Int64Array>()
        .map(|a| a.values().as_ref())
        .ok_or_else(|| invalid(path, format!("column {name:?} is {}, expected int64", column.data_type())))
}

/// Rows of a numeric column (scalar, list or fixed-size list) as f64, `dim` values a row.
fn as_f64_rows(column: &dyn Array, dim: usize) -> std::result::Result<Vec<f64>, String> {
    use arrow_array::cast::AsArray;
    use arrow_array::types::{Float32Type, Float64Type, Int64Type};
    if column.null_count() > 0 {
        return Err(format!("{} null values", column.null_count()));
    }
    let flat: Vec<f64> = match column.data_type() {
        DataType::Float32 => column.as_primitive::<Float32Type>().values().iter().map(|&v| f64::from(v)).collect(),
        DataType::Float64 => column.as_primitive::<Float64Type>().values().to_vec(),
        DataType::Int64 => column.as_primitive::<Int64Type>().values().iter().map(|&v| v as f64).collect(),
        DataType::Boolean => column.as_boolean().iter().map(|v| if v == Some(true) { 1.0 } else { 0.0 }).collect(),
        DataType::List(_) => {
            let list = column.as_list::<i32>();
            let offsets = list.value_offsets();
            if offsets.windows(2).any(|w| (w[1] - w[0]) as usize != dim) {
                return Err(format!("rows are not all {dim} values long"));
            }
            as_f64_rows(list.values().as_ref(), 1)?.into_iter().skip(offsets[0] as usize).take(list.len() * dim).collect()
        }
        DataType::FixedSizeList(_, size) if *size as usize == dim => as_f64_rows(column.as_fixed_size_list().values().as_ref(), 1)?,
        other => return Err(format!("type {other} is not numeric")),
    };
    if dim == 1 || matches!(column.data_type(), DataType::List(_) | DataType::FixedSizeList(..)) {
        Ok(flat)
    } else {
        Err(format!("a scalar column where {dim} values a row were expected"))
    }
}

/// Every frame of a data file, with its `(episode_index, index)`.
fn read_frames(path: &Path) -> Result<Vec<(i64, i64, FrameRecord)>> {
    use arrow_array::cast::AsArray;
    let names = ["observation.image", "observation.state", "action", "action.class", "next.reward", "next.done", "source", "intervention", "episode_index", "index"];
    let columns = read_columns(path, &names)?;
    let col = |name: &str| columns.get(name).ok_or_else(|| invalid(path, format!("has no column {name:?}")));
    let image = col("observation.image")?;
    let image = image.as_struct_opt().ok_or_else(|| invalid(path, "observation.image is not a struct<bytes, path>"))?;
    let bytes = image
        .column_by_name("bytes")
        .and_then(|b| b.as_binary_opt::<i32>())
        .ok_or_else(|| invalid(path, "observation.image has no binary `bytes` field"))?;
    let rows = |name: &str, dim: usize| -> Result<Vec<f64>> {
        let values = as_f64_rows(col(name)?.as_ref(), dim).map_err(|what| invalid(path, format!("column {name:?}: {what}")))?;
        if values.len() != bytes.len() * dim {
            return Err(invalid(path, format!("column {name:?} has {} values for {} rows", values.len(), bytes.len())));
        }
        Ok(values)
    };
    let state = rows("observation.state", 7)?;
    let action = rows("action", 3)?;
    let optional = |name: &str| if columns.contains_key(name) { rows(name, 1) } else { Ok(vec![0.0; bytes.len()]) };
    let class = rows("action.class", 1)?;
    let reward = rows("next.reward", 1)?;
    let done = rows("next.done", 1)?;
    let source = optional("source")?;
    let intervention = optional("intervention")?;
    let episode = rows("episode_index", 1)?;
    let index = rows("index", 1)?;
    let mut out = Vec::with_capacity(bytes.len());
    for i in 0..bytes.len() {
        if bytes.is_null(i) {
            return Err(invalid(path, format!("row {i}: the image has no bytes")));
        }
        let mut s = [0f32; 7];
        let mut a = [0f32; 3];
        for d in 0..7 {
            s[d] = state[i * 7 + d] as f32;
        }
        for d in 0..3 {
            a[d] = action[i * 3 + d] as f32;
        }
        out.push((
            episode[i] as i64,
            index[i] as i64,
            FrameRecord {
                image_png: bytes.value(i).to_vec(),
                state: s,
                action: a,
                class: class[i] as i64,
                reward: reward[i] as f32,
                done: done[i] != 0.0,
                source: source[i] as i64,
                intervention: intervention[i] != 0.0,
            },
        ));
    }
    Ok(out)
}

fn read_episodes(path: &Path) -> Result<Vec<EpisodeRow>> {
    use arrow_array::cast::AsArray;
    if !path.exists() {
        return Err(invalid(path, "missing: the episode index of the dataset is not there"));
    }
    let names = [
        "episode_index", "length", "data/chunk_index", "data/file_index", "dataset_from_index", "dataset_to_index", "seed", "env", "driver", "settings", "score",
        "ending", "tiles", "tiles_total", "recovered", "erased_frames", "pitlane/image_histogram",
    ];
    let columns = read_columns(path, &names)?;
    let required = |name: &str| -> Result<Vec<i64>> {
        let column = columns.get(name).ok_or_else(|| invalid(path, format!("has no column {name:?}")))?;
        Ok(as_f64_rows(column.as_ref(), 1).map_err(|what| invalid(path, format!("column {name:?}: {what}")))?.into_iter().map(|v| v as i64).collect())
    };
    let index = required("episode_index")?;
    let length = required("length")?;
    let chunk = required("data/chunk_index")?;
    let file = required("data/file_index")?;
    let from = required("dataset_from_index")?;
    let to = required("dataset_to_index")?;
    let has_meta = columns.contains_key("seed");
    let string = |name: &str, i: usize| columns.get(name).and_then(|c| c.as_string_opt::<i32>()).map(|c| c.value(i).to_string()).unwrap_or_default();
    let int = |name: &str, i: usize| columns.get(name).and_then(|c| c.as_primitive_opt::<arrow_array::types::Int64Type>()).map_or(0, |c| c.value(i));
    let histograms = columns.get("pitlane/image_histogram").and_then(|c| c.as_list_opt::<i32>());
    let mut out = Vec::with_capacity(index.len());
    for i in 0..index.len() {
        let meta = has_meta.then(|| EpisodeMeta {
            seed: int("seed", i) as u64,
            env: string("env", i),
            driver: string("driver", i),
            settings: string("settings", i),
            score: columns.get("score").and_then(|c| c.as_primitive_opt::<arrow_array::types::Float64Type>()).map_or(0.0, |c| c.value(i)),
            ending: string("ending", i),
            tiles: int("tiles", i),
            tiles_total: int("tiles_total", i),
            recovered: columns.get("recovered").and_then(|c| c.as_boolean_opt()).is_some_and(|c| c.value(i)),
            erased_frames: int("erased_frames", i),
        });
        let image_histogram = histograms.filter(|h| h.is_valid(i)).and_then(|h| {
            let values = h.value(i);
            values.as_primitive_opt::<arrow_array::types::Int64Type>().map(|v| v.values().to_vec())
        });
        out.push(EpisodeRow { index: index[i], length: length[i], chunk: chunk[i], file: file[i], from: from[i], to: to[i], meta, image_histogram });
    }
    Ok(out)
}

/// What `check` found.
#[derive(Clone, Debug, Default, Serialize)]
pub struct CheckReport {
    pub episodes: usize,
    pub frames: i64,
    pub errors: Vec<String>,
    pub warnings: Vec<String>,
}

/// Validates a dataset written by anyone against the layout LeRobot 0.6.1 and Rerun 0.36 load.
pub fn check(root: &Path) -> CheckReport {
    let mut report = CheckReport::default();
    let dataset = match Dataset::open(root) {
        Ok(d) => d,
        Err(err) => {
            report.errors.push(err.to_string());
            return report;
        }
    };
    report.episodes = dataset.episodes.len();
    report.frames = dataset.total_frames();
    let info_path = root.join(INFO_PATH);
    let err = |r: &mut CheckReport, path: &Path, what: String| r.errors.push(format!("{}: {what}", path.display()));
    let features = dataset.info.get("features").and_then(Value::as_object).cloned().unwrap_or_default();
    for key in ["timestamp", "frame_index", "episode_index", "index", "task_index"] {
        if !features.contains_key(key) {
            err(&mut report, &info_path, format!("features lacks the default feature {key:?} (lerobot fails with CastError)"));
        }
    }
    for key in ["fps", "total_episodes", "total_frames", "total_tasks", "chunks_size", "data_path"] {
        if dataset.info.get(key).is_none() {
            err(&mut report, &info_path, format!("has no {key:?} (needed by lerobot or Rerun)"));
        }
    }
    let total_episodes = dataset.info.get("total_episodes").and_then(Value::as_i64);
    if total_episodes != Some(dataset.episodes.len() as i64) {
        err(&mut report, &info_path, format!("total_episodes is {total_episodes:?} but the episode index has {} rows", dataset.episodes.len()));
    }
    let total_frames = dataset.info.get("total_frames").and_then(Value::as_i64);
    let mut expected_from = 0;
    let episodes_path = root.join(EPISODES_PATH);
    for (k, e) in dataset.episodes.iter().enumerate() {
        if e.index != k as i64 {
            err(&mut report, &episodes_path, format!("row {k} has episode_index {} (expected {k})", e.index));
        }
        if e.from != expected_from || e.to - e.from != e.length || e.length <= 0 {
            err(&mut report, &episodes_path, format!("episode {}: dataset_from_index {}, dataset_to_index {}, length {} are not contiguous (expected to start at {expected_from})", e.index, e.from, e.to, e.length));
        }
        expected_from = e.to;
    }
    if total_frames != Some(expected_from) {
        err(&mut report, &info_path, format!("total_frames is {total_frames:?} but the episodes hold {expected_from} frames"));
    }

    // Frames, file by file in sorted path order (how lerobot concatenates them).
    let mut files: Vec<(i64, i64)> = dataset.episodes.iter().map(|e| (e.chunk, e.file)).collect();
    files.sort();
    files.dedup();
    let mut position = 0i64;
    for (chunk, file) in files {
        let path = dataset.data_path(chunk, file);
        let frames = match read_frames(&path) {
            Ok(f) => f,
            Err(e) => {
                report.errors.push(e.to_string());
                continue;
            }
        };
        let mut last_episode = -1;
        let mut frame_in_episode = 0;
        for (row, (episode, index, frame)) in frames.iter().enumerate() {
            if *index != position {
                err(&mut report, &path, format!("row {row}: index is {index}, expected {position} (the global index must be contiguous across files)"));
                break;
            }
            if *episode != last_episode {
                last_episode = *episode;
                frame_in_episode = 0;
                match dataset.episodes.get(*episode as usize) {
                    Some(e) if (e.chunk, e.file) == (chunk, file) && e.from == *index => {}
                    _ => err(&mut report, &path, format!("row {row}: episode {episode} does not start here according to the episode index")),
                }
            }
            if let Err(what) = decode_png(&frame.image_png) {
                err(&mut report, &path, format!("row {row} (episode {episode}, frame {frame_in_episode}): {what}"));
                break;
            }
            if frame.state.iter().chain(&frame.action).any(|v| !v.is_finite()) {
                err(&mut report, &path, format!("row {row}: observation.state or action holds a non-finite number"));
            }
            if ActionClass::from_index(frame.class).is_none() {
                err(&mut report, &path, format!("row {row}: action.class {} is not one of the 7 classes (0..=6)", frame.class));
            }
            frame_in_episode += 1;
            position += 1;
        }
    }
    if position != expected_from && report.errors.is_empty() {
        err(&mut report, root, format!("the data files hold {position} frames, the episode index {expected_from}"));
    }

    let tasks_path = root.join(TASKS_PATH);
    match std::fs::File::open(&tasks_path).map(ParquetRecordBatchReaderBuilder::try_new) {
        Err(_) => err(&mut report, &tasks_path, "missing (lerobot then tries the Hub and fails offline)".into()),
        Ok(Err(e)) => err(&mut report, &tasks_path, format!("not a readable parquet file ({e})")),
        Ok(Ok(builder)) => {
            let schema = builder.schema();
            if schema.index_of("task_index").is_err() || schema.index_of("task").is_err() {
                err(&mut report, &tasks_path, "needs the columns task_index and task".into());
            }
            let has_pandas = builder.metadata().file_metadata().key_value_metadata().is_some_and(|kv| kv.iter().any(|k| k.key == "pandas"))
                || schema.metadata().contains_key("pandas");
            if !has_pandas {
                report.warnings.push(format!("{}: no pandas metadata: lerobot returns the task as 0 instead of its text", tasks_path.display()));
            }
        }
    }
    let stats_path = root.join(STATS_PATH);
    match std::fs::read_to_string(&stats_path) {
        Err(_) => report.warnings.push(format!("{}: missing (loading works; training normalisation needs it)", stats_path.display())),
        Ok(text) => {
            if serde_json::from_str::<Value>(&text).is_err() {
                err(&mut report, &stats_path, "is not valid JSON".into());
            }
        }
    }
    if super::journal::journal_path(root).exists() {
        report.warnings.push(format!("{}: an unfinished episode waits in the journal (`pitlane dataset recover`)", root.display()));
    }
    report
}
