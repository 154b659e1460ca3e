//! `dataset check`: everything lerobot 0.6.1 refuses or silently misreads, and everything Rerun
//! 0.36 needs to import the dataset, is an error here (the corpus in `tests/compat.sh` holds the
//! two to each other).

use super::read::{self, StoredFrame};
use super::schema::{self, EPISODES_PATH, INFO_PATH, STATS_PATH, TASKS_PATH};
use super::{Dataset, decode_png};
use crate::data::codec::ActionClass;
use arrow_schema::DataType;
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use serde::Serialize;
use serde_json::Value;
use std::path::Path;

/// What `check` found.
#[derive(Clone, Debug, Default, Serialize)]
pub struct CheckReport {
    pub episodes: usize,
    pub frames: i64,
    pub errors: Vec<String>,
    pub warnings: Vec<String>,
}

impl CheckReport {
    fn error(&mut self, path: &Path, what: impl std::fmt::Display) {
        self.errors.push(format!("{}: {what}", path.display()));
    }
}

/// lerobot's timestamp tolerance (`tolerance_s`).
const TIMESTAMP_TOLERANCE: f64 = 1e-4;

/// Validates a dataset written by anyone against what LeRobot 0.6.1 and Rerun 0.36 load.
pub fn check(root: &Path) -> CheckReport {
    let mut report = CheckReport::default();
    let dataset = match Dataset::open(root) {
        Ok(d) => d,
        Err(err) => {
            report.errors.push(err.to_string());
            if root.join(super::PITLANE_DIR).is_dir() {
                report.errors.push(format!("{}: a save was interrupted: `pitlane dataset recover {}` completes it", root.display(), root.display()));
            }
            return report;
        }
    };
    report.episodes = dataset.episodes.len();
    report.frames = dataset.total_frames();
    let info_path = root.join(INFO_PATH);
    let fps = check_info(&dataset, &info_path, &mut report);
    check_index(&dataset, &mut report);
    let tasks = check_tasks(root, &mut report);
    check_data(&dataset, fps, tasks, &mut report);
    check_stats(&dataset, &mut report);
    if crate::data::journal::journal_path(root).exists() {
        report.warnings.push(format!("{}: an unfinished episode waits in the journal (`pitlane dataset recover`)", root.display()));
    }
    report
}

/// `info.json`'s keys; returns the fps when it is usable.
fn check_info(dataset: &Dataset, path: &Path, report: &mut CheckReport) -> Option<f64> {
    let info = &dataset.info;
    let positive_int = |key: &str| info.get(key).and_then(Value::as_u64).filter(|&v| v > 0);
    let fps = positive_int("fps");
    if fps.is_none() {
        report.error(
            path,
            format!("fps is {}: it must be a whole number of frames per second above 0 (lerobot refuses or misreads anything else)", show(info.get("fps"))),
        );
    }
    if positive_int("chunks_size").is_none() {
        report.error(path, format!("chunks_size is {}: it must be a whole number above 0 (Rerun needs it)", show(info.get("chunks_size"))));
    }
    match info.get("data_path").and_then(Value::as_str) {
        Some(template) if template.contains("{chunk_index") && template.contains("{file_index") => {}
        other => {
            report.error(path, format!("data_path is {}: Rerun needs the template {:?}", show(other.map(Value::from).as_ref()), schema::DATA_PATH_TEMPLATE))
        }
    }
    let features = info.get("features").and_then(Value::as_object).cloned().unwrap_or_default();
    for key in ["timestamp", "frame_index", "episode_index", "index", "task_index"] {
        if !features.contains_key(key) {
            report.error(path, format!("features lacks the default feature {key:?} (lerobot fails with CastError)"));
        }
    }
    for (name, spec) in &features {
        let dtype = spec.get("dtype").and_then(Value::as_str);
        let shape: Option<Vec<u64>> = spec.get("shape").and_then(Value::as_array).map(|s| s.iter().filter_map(Value::as_u64).collect());
        match dtype {
            Some("image" | "float32" | "float64" | "int64" | "int32" | "bool" | "string" | "video") => {}
            other => report.error(path, format!("feature {name:?} has dtype {}, which lerobot does not know", show(other.map(Value::from).as_ref()))),
        }
        let declared = spec.get("shape").and_then(Value::as_array).map_or(0, Vec::len);
        if shape.as_ref().is_none_or(|s| s.is_empty() || s.len() != declared || s.contains(&0)) {
            report.error(path, format!("feature {name:?} has shape {}: a list of sizes above 0 is needed", show(spec.get("shape"))));
        }
        if let Some(ours) = schema::feature_named(name) {
            if dtype.is_some_and(|d| d != ours.dtype.name()) && !(ours.dtype == schema::Dtype::Float32 && dtype == Some("float64")) {
                report.error(path, format!("feature {name:?} is declared {} but Pitlane's {name} is {}", show(spec.get("dtype")), ours.dtype.name()));
            }
            if let Some(s) = &shape
                && s.iter().map(|&v| v as usize).collect::<Vec<_>>() != ours.shape
            {
                report.error(path, format!("feature {name:?} has shape {s:?}, expected {:?}", ours.shape));
            }
        }
    }
    let count = |key: &str| info.get(key).and_then(Value::as_i64);
    if count("total_episodes") != Some(dataset.episodes.len() as i64) {
        report.error(path, format!("total_episodes is {} but the episode index has {} rows", show(info.get("total_episodes")), dataset.episodes.len()));
    }
    if count("total_frames") != Some(dataset.total_frames()) {
        report.error(path, format!("total_frames is {} but the episodes hold {} frames", show(info.get("total_frames")), dataset.total_frames()));
    }
    match count("total_tasks") {
        Some(n) if n >= 1 => {}
        _ => report.error(path, format!("total_tasks is {}: lerobot loads no tasks and indexing fails", show(info.get("total_tasks")))),
    }
    fps.map(|f| f as f64)
}

fn check_index(dataset: &Dataset, report: &mut CheckReport) {
    let path = dataset.root.join(EPISODES_PATH);
    let mut expected_from = 0;
    for (k, e) in dataset.episodes.iter().enumerate() {
        for problem in super::index_row_problems(k, e, expected_from) {
            report.error(&path, problem);
        }
        if e.chunk < 0 || e.file < 0 || e.file as u64 >= dataset.info.get("chunks_size").and_then(Value::as_u64).unwrap_or(schema::CHUNKS_SIZE).max(1) {
            report.error(&path, format!("episode {}: data/chunk_index {} and data/file_index {} do not name a data file", e.index, e.chunk, e.file));
        }
        expected_from = e.to;
    }
}

/// The number of tasks, if tasks.parquet is readable.
fn check_tasks(root: &Path, report: &mut CheckReport) -> Option<usize> {
    match read::survive(|| check_tasks_unguarded(root, report)) {
        Ok(tasks) => tasks,
        Err(why) => {
            report.errors.push(read::malformed(&root.join(TASKS_PATH), &why).to_string());
            None
        }
    }
}

fn check_tasks_unguarded(root: &Path, report: &mut CheckReport) -> Option<usize> {
    let path = root.join(TASKS_PATH);
    let builder = match std::fs::File::open(&path).map(ParquetRecordBatchReaderBuilder::try_new) {
        Err(_) => {
            report.error(&path, "missing (lerobot then tries the Hub and fails offline)");
            return None;
        }
        Ok(Err(e)) => {
            report.error(&path, format!("not a readable parquet file ({e})"));
            return None;
        }
        Ok(Ok(builder)) => builder,
    };
    let schema = builder.schema();
    if schema.index_of("task_index").is_err() || schema.index_of("task").is_err() {
        report.error(&path, "needs the columns task_index and task");
    }
    let has_pandas = builder.metadata().file_metadata().key_value_metadata().is_some_and(|kv| kv.iter().any(|k| k.key == "pandas"))
        || schema.metadata().contains_key("pandas");
    if !has_pandas {
        report.warnings.push(format!("{}: no pandas metadata: lerobot returns the task as 0 instead of its text", path.display()));
    }
    let rows = builder.metadata().file_metadata().num_rows();
    if rows < 1 {
        report.error(&path, "holds no task");
    }
    usize::try_from(rows).ok()
}

/// Every data file, in sorted path order (how lerobot concatenates them), frame by frame.
fn check_data(dataset: &Dataset, fps: Option<f64>, tasks: Option<usize>, report: &mut CheckReport) {
    let features: Vec<String> = dataset.info.get("features").and_then(Value::as_object).map(|f| f.keys().cloned().collect()).unwrap_or_default();
    let mut files: Vec<(i64, i64)> = dataset.episodes.iter().map(|e| (e.chunk, e.file)).collect();
    files.sort();
    files.dedup();
    // lerobot reads every data/*/*.parquet, referenced or not.
    for path in data_files_on_disk(&dataset.root) {
        if !files.iter().any(|&(c, f)| super::data_path(&dataset.root, c, f) == path) {
            report.error(
                &path,
                format!(
                    "no episode refers to this data file, but lerobot would load its rows; if a save was interrupted, `pitlane dataset recover {}` removes it",
                    dataset.root.display()
                ),
            );
        }
    }
    let mut position = 0i64;
    for (chunk, file) in files {
        let path = dataset.data_path(chunk, file);
        if let Err(what) = check_columns(&path, &features) {
            report.error(&path, what);
            continue;
        }
        let frames = match read::read_frames(&path) {
            Ok(f) => f,
            Err(e) => {
                report.errors.push(e.to_string());
                continue;
            }
        };
        let missing = frames.first().and_then(|f| match (f.frame_index, f.timestamp, f.task_index) {
            (None, _, _) => Some("frame_index"),
            (_, None, _) => Some("timestamp"),
            (_, _, None) => Some("task_index"),
            _ => None,
        });
        if let Some(name) = missing {
            report.error(&path, format!("has no column {name:?}"));
            continue;
        }
        let mut last_episode = -1;
        let mut frame_in_episode = 0i64;
        for (row, stored) in frames.iter().enumerate() {
            let StoredFrame { episode, index, frame, .. } = stored;
            if *index != position {
                report.error(&path, format!("row {row}: index is {index}, expected {position} (the global index must be contiguous across files)"));
                break;
            }
            if *episode != last_episode {
                last_episode = *episode;
                frame_in_episode = 0;
                match dataset.episodes.get(*episode as usize) {
                    Some(e) if (e.chunk, e.file) == (chunk, file) && e.from == *index => {}
                    _ => report.error(&path, format!("row {row}: episode {episode} does not start here according to the episode index")),
                }
            }
            // (A file has a column for every row or for none: checked above.)
            let (frame_index, timestamp, task) = (stored.frame_index.unwrap_or(-1), stored.timestamp.unwrap_or(f64::NAN), stored.task_index.unwrap_or(-1));
            if frame_index != frame_in_episode {
                report.error(&path, format!("row {row}: frame_index is {frame_index}, expected {frame_in_episode} (0, 1, … within each episode)"));
                break;
            }
            if let Some(fps) = fps
                && (timestamp - frame_index as f64 / fps).abs() > TIMESTAMP_TOLERANCE
            {
                report.error(&path, format!("row {row}: timestamp {timestamp} is not frame_index / fps = {frame_index} / {fps}: fps does not match the data (lerobot's time windows would be wrong)"));
                break;
            }
            if task < 0 || tasks.is_some_and(|n| task as usize >= n) {
                report.error(&path, format!("row {row}: task_index {task} is not a row of meta/tasks.parquet"));
                break;
            }
            if let Err(what) = decode_png(&frame.image_png) {
                report.error(&path, format!("row {row} (episode {episode}, frame {frame_in_episode}): {what}"));
                break;
            }
            if frame.state.iter().chain(&frame.action).chain(std::iter::once(&frame.reward)).any(|v| !v.is_finite()) {
                report.error(&path, format!("row {row}: observation.state, action or next.reward holds a non-finite number"));
                break;
            }
            if ActionClass::from_index(frame.class).is_none() {
                report.error(&path, format!("row {row}: action.class {} is not one of the 7 classes (0..=6)", frame.class));
                break;
            }
            frame_in_episode += 1;
            position += 1;
        }
    }
    if position != dataset.total_frames() && report.errors.is_empty() {
        report.error(&dataset.root, format!("the data files hold {position} frames, the episode index {}", dataset.total_frames()));
    }
}

/// Each data file's columns against `info.json`'s features: the same set (lerobot's CastError
/// otherwise) and, for Pitlane's features, the type Pitlane reads.
fn check_columns(path: &Path, features: &[String]) -> Result<(), String> {
    read::survive(|| check_columns_unguarded(path, features))
        .unwrap_or_else(|why| Err(format!("not a readable parquet file (the reader failed: {why}); the file is damaged")))
}

fn check_columns_unguarded(path: &Path, features: &[String]) -> Result<(), String> {
    let file = std::fs::File::open(path).map_err(|e| format!("cannot be read ({e})"))?;
    let builder =
        ParquetRecordBatchReaderBuilder::try_new(file).map_err(|e| format!("not a readable parquet file ({e}); the file may be truncated or not parquet"))?;
    let schema = builder.schema();
    let columns: Vec<&str> = schema.fields().iter().map(|f| f.name().as_str()).collect();
    let missing: Vec<&String> = features.iter().filter(|f| !columns.contains(&f.as_str())).collect();
    if !missing.is_empty() {
        return Err(format!("has no column for the features {missing:?} that info.json lists"));
    }
    let unlisted: Vec<&&str> = columns.iter().filter(|c| !features.iter().any(|f| f == *c)).collect();
    if !unlisted.is_empty() {
        return Err(format!("has columns {unlisted:?} that info.json's features do not list (lerobot fails with CastError)"));
    }
    for field in schema.fields() {
        let Some(ours) = schema::feature_named(field.name()) else { continue };
        let element = match field.data_type() {
            DataType::List(inner) | DataType::FixedSizeList(inner, _) | DataType::LargeList(inner) => Some(inner.data_type().clone()),
            _ => None,
        };
        let fits = match ours.dtype {
            schema::Dtype::Image => matches!(field.data_type(), DataType::Struct(_)),
            schema::Dtype::Float32 if ours.dim() > 1 => matches!(element, Some(DataType::Float32 | DataType::Float64)),
            schema::Dtype::Float32 => matches!(field.data_type(), DataType::Float32 | DataType::Float64),
            // lerobot casts floats to the declared int64 (whole numbers are checked frame by frame).
            schema::Dtype::Int64 => matches!(field.data_type(), DataType::Int64 | DataType::Float64 | DataType::Float32),
            schema::Dtype::Bool => matches!(field.data_type(), DataType::Boolean),
        };
        if !fits {
            return Err(format!("column {:?} is {}, but the feature is {} (shape {:?})", field.name(), field.data_type(), ours.dtype.name(), ours.shape));
        }
    }
    Ok(())
}

fn check_stats(dataset: &Dataset, report: &mut CheckReport) {
    let path = dataset.root.join(STATS_PATH);
    match std::fs::read_to_string(&path) {
        Err(_) => report
            .warnings
            .push(format!("{}: missing (loading works; lerobot-train's normalisers need it: `pitlane dataset recover` writes it)", path.display())),
        Ok(text) => match serde_json::from_str::<Value>(&text) {
            Err(_) => report.error(&path, "is not valid JSON"),
            Ok(stats) => {
                if let Some(what) = super::stats::stale(&stats, dataset.total_frames()) {
                    report
                        .warnings
                        .push(format!("{}: {what} (other tools' normalisation would be off; `pitlane dataset recover` rewrites it)", path.display()));
                }
                for (name, feature) in stats.as_object().into_iter().flatten() {
                    let numbers = feature.as_object().into_iter().flatten().all(|(_, v)| all_finite(v));
                    if !numbers {
                        report.error(&path, format!("{name}: holds a value that is not a finite number"));
                    }
                }
            }
        },
    }
}

fn all_finite(v: &Value) -> bool {
    match v {
        Value::Number(n) => n.as_f64().is_some_and(f64::is_finite),
        Value::Array(a) => a.iter().all(all_finite),
        _ => false,
    }
}

/// `data/*/*.parquet`, as lerobot globs them.
fn data_files_on_disk(root: &Path) -> Vec<std::path::PathBuf> {
    let mut out = Vec::new();
    for chunk in std::fs::read_dir(root.join("data")).into_iter().flatten().flatten() {
        for file in std::fs::read_dir(chunk.path()).into_iter().flatten().flatten() {
            let path = file.path();
            if path.extension().is_some_and(|e| e == "parquet") {
                out.push(path);
            }
        }
    }
    out.sort();
    out
}

fn show(v: Option<&Value>) -> String {
    v.map_or_else(|| "missing".to_string(), Value::to_string)
}
