//! Reading parquet: named columns of a file, a data file's frames, the episode index.

use super::stats::{EpisodeStats, FeatureStats, STAT_KEYS};
use super::{DatasetError, EpisodeMeta, EpisodeRow, FrameRecord, Result, invalid, io, schema};
use arrow_array::{Array, ArrayRef};
use arrow_schema::DataType;
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use std::collections::HashMap;
use std::path::Path;

/// The column of the episode index that holds each episode's id.
pub(super) const EPISODE_ID: &str = "pitlane/episode_id";
/// The column of the episode index that holds each episode's image histogram.
pub(super) const IMAGE_HISTOGRAM: &str = "pitlane/image_histogram";

/// Named columns of a parquet file (all row groups concatenated).
pub(super) fn read_columns(path: &Path, names: &[&str]) -> Result<HashMap<String, ArrayRef>> {
    survive(|| read_columns_unguarded(path, names)).unwrap_or_else(|why| Err(malformed(path, &why)))
}

/// An error for a file the parquet reader gave up on by panicking.
pub(super) fn malformed(path: &Path, why: &str) -> DatasetError {
    invalid(path, format!("not a readable parquet file (the reader failed: {why}); the file is damaged"))
}

thread_local! {
    static QUIET: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// Runs a decoder over bytes from a file. The parquet and arrow crates panic on some damaged
/// files (`tests/it/fuzz.rs` found several, all in the crates' own code): such a panic comes
/// back as an error (its message) and is not printed, and the program goes on.
pub(super) fn survive<T>(decode: impl FnOnce() -> T) -> std::result::Result<T, String> {
    static HOOK: std::sync::Once = std::sync::Once::new();
    HOOK.call_once(|| {
        let previous = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            if !QUIET.get() {
                previous(info);
            }
        }));
    });
    let was = QUIET.replace(true);
    let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(decode));
    QUIET.set(was);
    outcome.map_err(|e| e.downcast_ref::<String>().cloned().or_else(|| e.downcast_ref::<&str>().map(|s| s.to_string())).unwrap_or_else(|| "a panic".into()))
}

fn read_columns_unguarded(path: &Path, names: &[&str]) -> Result<HashMap<String, ArrayRef>> {
    let file = std::fs::File::open(path).map_err(io(path))?;
    let parquet = |error| DatasetError::Parquet { path: path.to_path_buf(), error };
    let builder = ParquetRecordBatchReaderBuilder::try_new(file).map_err(parquet)?;
    let schema = builder.schema().clone();
    let roots: Vec<usize> = names.iter().filter_map(|n| schema.index_of(n).ok()).collect();
    let mask = parquet::arrow::ProjectionMask::roots(builder.parquet_schema(), roots);
    let reader = builder.with_projection(mask).build().map_err(parquet)?;
    let mut batches = Vec::new();
    for batch in reader {
        batches.push(batch.map_err(|error| DatasetError::Arrow { path: path.to_path_buf(), error })?);
    }
    let mut out = HashMap::new();
    let Some(first) = batches.first() else {
        return Ok(out);
    };
    for (i, field) in first.schema().fields().iter().enumerate() {
        let parts: Vec<&dyn Array> = batches.iter().map(|b| b.column(i).as_ref()).collect();
        let joined = arrow_select::concat::concat(&parts).map_err(|error| DatasetError::Arrow { path: path.to_path_buf(), error })?;
        out.insert(field.name().clone(), joined);
    }
    Ok(out)
}

/// A whole-number column (int64, or floats that lerobot casts to int64) as i64; a fraction is an
/// error, since lerobot would silently truncate it.
pub(super) fn whole_numbers(columns: &HashMap<String, ArrayRef>, name: &str, path: &Path) -> Result<Vec<i64>> {
    let column = columns.get(name).ok_or_else(|| invalid(path, format!("has no column {name:?}")))?;
    let values = as_f64_rows(column.as_ref(), 1).map_err(|what| invalid(path, format!("column {name:?}: {what}")))?;
    match values.iter().position(|v| v.fract() != 0.0 || !v.is_finite()) {
        Some(row) => Err(invalid(path, format!("column {name:?}, row {row}: {} is not a whole number", values[row]))),
        None => Ok(values.into_iter().map(|v| v as i64).collect()),
    }
}

/// Rows of a numeric column (scalar, list or fixed-size list) as f64, `dim` values a row.
pub(super) fn as_f64_rows(column: &dyn Array, dim: usize) -> std::result::Result<Vec<f64>, String> {
    use arrow_array::cast::AsArray;
    use arrow_array::types::{Float32Type, Float64Type, Int64Type, UInt64Type};
    if column.null_count() > 0 {
        return Err(format!("{} null values", column.null_count()));
    }
    let flat: Vec<f64> = match column.data_type() {
        DataType::Float32 => column.as_primitive::<Float32Type>().values().iter().map(|&v| f64::from(v)).collect(),
        DataType::Float64 => column.as_primitive::<Float64Type>().values().to_vec(),
        DataType::Int64 => column.as_primitive::<Int64Type>().values().iter().map(|&v| v as f64).collect(),
        DataType::UInt64 => column.as_primitive::<UInt64Type>().values().iter().map(|&v| v as f64).collect(),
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

/// A row of a data file: the frame and its index columns.
pub(super) struct StoredFrame {
    pub episode: i64,
    /// The global `index`.
    pub index: i64,
    /// `frame_index`, `timestamp` and `task_index` (`None` where the file lacks the column,
    /// which `check` reports).
    pub frame_index: Option<i64>,
    pub timestamp: Option<f64>,
    pub task_index: Option<i64>,
    pub frame: FrameRecord,
}

/// Every frame of a data file, with its index columns.
pub(super) fn read_frames(path: &Path) -> Result<Vec<StoredFrame>> {
    use arrow_array::cast::AsArray;
    let names = [
        "observation.image",
        "observation.state",
        "action",
        "action.class",
        "next.reward",
        "next.done",
        "source",
        "intervention",
        "episode_index",
        "index",
        "frame_index",
        "timestamp",
        "task_index",
    ];
    let columns = read_columns(path, &names)?;
    let col = |name: &str| columns.get(name).ok_or_else(|| invalid(path, format!("has no column {name:?}")));
    let image = col("observation.image")?;
    let image = image.as_struct_opt().ok_or_else(|| invalid(path, "observation.image is not a struct<bytes, path>"))?;
    let bytes =
        image.column_by_name("bytes").and_then(|b| b.as_binary_opt::<i32>()).ok_or_else(|| invalid(path, "observation.image has no binary `bytes` field"))?;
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
    let class = whole_numbers(&columns, "action.class", path)?;
    if class.len() != bytes.len() {
        return Err(invalid(path, format!("column \"action.class\" has {} values for {} rows", class.len(), bytes.len())));
    }
    let reward = rows("next.reward", 1)?;
    let done = rows("next.done", 1)?;
    let source = optional("source")?;
    let intervention = optional("intervention")?;
    let episode = rows("episode_index", 1)?;
    let index = rows("index", 1)?;
    let present = |name: &str| columns.contains_key(name).then(|| rows(name, 1)).transpose();
    let (frame_index, timestamp, task_index) = (present("frame_index")?, present("timestamp")?, present("task_index")?);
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
        out.push(StoredFrame {
            episode: episode[i] as i64,
            index: index[i] as i64,
            frame_index: frame_index.as_ref().map(|v| v[i] as i64),
            timestamp: timestamp.as_ref().map(|v| v[i]),
            task_index: task_index.as_ref().map(|v| v[i] as i64),
            frame: FrameRecord {
                image_png: bytes.value(i).to_vec(),
                state: s,
                action: a,
                class: class[i],
                reward: reward[i] as f32,
                done: done[i] != 0.0,
                source: source[i] as i64,
                intervention: intervention[i] != 0.0,
            },
        });
    }
    Ok(out)
}

/// The episode index, with Pitlane's columns where they are there.
pub(super) fn read_episodes(path: &Path) -> Result<Vec<EpisodeRow>> {
    use arrow_array::cast::AsArray;
    use arrow_array::types::{Float64Type, Int64Type, UInt64Type};
    if !path.exists() {
        return Err(invalid(path, "missing: the episode index of the dataset is not there"));
    }
    let mut names: Vec<String> = [
        "episode_index",
        "length",
        "data/chunk_index",
        "data/file_index",
        "dataset_from_index",
        "dataset_to_index",
        "seed",
        "env",
        "driver",
        "settings",
        "score",
        "ending",
        "tiles",
        "tiles_total",
        "recovered",
        "erased_frames",
        EPISODE_ID,
        IMAGE_HISTOGRAM,
    ]
    .map(String::from)
    .to_vec();
    for feature in schema::FEATURES.iter().filter(|f| f.is_numeric()) {
        names.extend(STAT_KEYS.iter().map(|stat| stats_column(feature.name, stat)));
    }
    let names: Vec<&str> = names.iter().map(String::as_str).collect();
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
    let valid = |c: &ArrayRef, i: usize| i < c.len() && c.is_valid(i);
    let string = |name: &str, i: usize| {
        columns.get(name).filter(|c| valid(c, i)).and_then(|c| c.as_string_opt::<i32>()).map(|c| c.value(i).to_string()).unwrap_or_default()
    };
    let int = |name: &str, i: usize| columns.get(name).filter(|c| valid(c, i)).and_then(|c| c.as_primitive_opt::<Int64Type>()).map_or(0, |c| c.value(i));
    // Seeds are u64; datasets written before they were stored as such hold the same bits as i64.
    let seed = |i: usize| {
        let column = columns.get("seed").filter(|c| valid(c, i));
        column
            .and_then(|c| c.as_primitive_opt::<UInt64Type>())
            .map(|c| c.value(i))
            .or_else(|| column.and_then(|c| c.as_primitive_opt::<Int64Type>()).map(|c| c.value(i) as u64))
            .unwrap_or(0)
    };
    let list_f64 = |name: &str, i: usize| -> Option<Vec<f64>> {
        let list = columns.get(name).filter(|c| valid(c, i))?.as_list_opt::<i32>()?;
        as_f64_rows(list.value(i).as_ref(), 1).ok()
    };
    let histograms = columns.get(IMAGE_HISTOGRAM).and_then(|c| c.as_list_opt::<i32>());
    let rows = index.len();
    for (name, column) in &columns {
        if column.len() != rows {
            return Err(invalid(path, format!("column {name:?} has {} rows, episode_index {rows}", column.len())));
        }
    }
    let mut out = Vec::with_capacity(rows);
    for i in 0..rows {
        let meta = has_meta.then(|| EpisodeMeta {
            id: string(EPISODE_ID, i),
            seed: seed(i),
            env: string("env", i),
            driver: string("driver", i),
            settings: string("settings", i),
            score: columns.get("score").filter(|c| valid(c, i)).and_then(|c| c.as_primitive_opt::<Float64Type>()).map_or(0.0, |c| c.value(i)),
            ending: string("ending", i),
            tiles: int("tiles", i),
            tiles_total: int("tiles_total", i),
            recovered: columns.get("recovered").filter(|c| valid(c, i)).and_then(|c| c.as_boolean_opt()).is_some_and(|c| c.value(i)),
            erased_frames: int("erased_frames", i),
        });
        let image_histogram = histograms
            .filter(|h| h.is_valid(i))
            .and_then(|h| h.value(i).as_primitive_opt::<Int64Type>().map(|v| v.values().to_vec()))
            .filter(|h| h.len() == 768 && h.iter().all(|&n| n >= 0));
        let mut stats = EpisodeStats::new();
        for feature in schema::FEATURES.iter().filter(|f| f.is_numeric()) {
            let get = |stat: &str| list_f64(&stats_column(feature.name, stat), i).filter(|v| v.len() == if stat == "count" { 1 } else { feature.dim() });
            let (Some(min), Some(max), Some(mean), Some(std), Some(count)) = (get("min"), get("max"), get("mean"), get("std"), get("count")) else { continue };
            let quantiles = [get("q01"), get("q10"), get("q50"), get("q90"), get("q99")];
            let quantiles = if quantiles.iter().all(Option::is_some) { Some(quantiles.map(Option::unwrap_or_default)) } else { None };
            stats.insert(feature.name.to_string(), FeatureStats { min, max, mean, std, count: count[0].max(0.0) as u64, quantiles });
        }
        out.push(EpisodeRow {
            index: index[i],
            length: length[i],
            chunk: chunk[i],
            file: file[i],
            from: from[i],
            to: to[i],
            meta,
            image_histogram,
            stats: (!stats.is_empty()).then_some(stats),
        });
    }
    Ok(out)
}

/// The episode-index column of one statistic, as lerobot names it: `stats/action/mean`.
pub(super) fn stats_column(feature: &str, stat: &str) -> String {
    format!("stats/{feature}/{stat}")
}
