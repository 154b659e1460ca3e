//! What a Pitlane dataset holds: one table of features, from which `info.json`, the data files'
//! Arrow schema, the statistics and `check` are all derived.

use serde_json::{Value, json};

pub const FPS: u32 = 50;
pub const CHUNKS_SIZE: u64 = 1000;
pub const TASK: &str = "Drive a lap of the CarRacing-v3 track";
pub const ENV_NAME: &str = concat!("CarRacing-v3 (Gymnasium 1.4.0 semantics, pitlane ", env!("CARGO_PKG_VERSION"), ")");
pub const STATE_NAMES: [&str; 7] = crate::sim::env::SENSOR_NAMES;
pub const ACTION_NAMES: [&str; 3] = ["steer", "gas", "brake"];
/// `observation.image`: the env's observation, height × width × RGB.
pub const IMAGE_SHAPE: [usize; 3] = [crate::sim::consts::STATE_H, crate::sim::consts::STATE_W, 3];
pub const INFO_PATH: &str = "meta/info.json";
pub const STATS_PATH: &str = "meta/stats.json";
pub const TASKS_PATH: &str = "meta/tasks.parquet";
pub const EPISODES_PATH: &str = "meta/episodes/chunk-000/file-000.parquet";
pub const DATA_PATH_TEMPLATE: &str = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet";

/// A feature's type as `info.json` names it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Dtype {
    /// A PNG file in a `struct<bytes, path>`.
    Image,
    Float32,
    Int64,
    Bool,
}

impl Dtype {
    pub fn name(self) -> &'static str {
        match self {
            Dtype::Image => "image",
            Dtype::Float32 => "float32",
            Dtype::Int64 => "int64",
            Dtype::Bool => "bool",
        }
    }
}

/// One column of the data files.
#[derive(Clone, Copy, Debug)]
pub struct Feature {
    pub name: &'static str,
    pub dtype: Dtype,
    pub shape: &'static [usize],
    /// Names of the vector's entries (`null` in `info.json` for scalars).
    pub names: Option<&'static [&'static str]>,
    /// Pitlane's own: datasets written by other tools may lack it.
    pub pitlane_only: bool,
    /// One of LeRobot's five index features, which every dataset has.
    pub default: bool,
}

impl Feature {
    /// Values per frame.
    pub fn dim(&self) -> usize {
        self.shape.iter().product()
    }

    pub fn is_numeric(&self) -> bool {
        self.dtype != Dtype::Image
    }
}

const fn feature(name: &'static str, dtype: Dtype, shape: &'static [usize], names: Option<&'static [&'static str]>) -> Feature {
    Feature { name, dtype, shape, names, pitlane_only: false, default: false }
}

const fn ours(mut f: Feature) -> Feature {
    f.pitlane_only = true;
    f
}

const fn index(name: &'static str, dtype: Dtype) -> Feature {
    let mut f = feature(name, dtype, &[1], None);
    f.default = true;
    f
}

/// Every feature of a Pitlane dataset, in column order.
pub const FEATURES: [Feature; 13] = [
    feature("observation.image", Dtype::Image, &IMAGE_SHAPE, Some(&["height", "width", "channels"])),
    feature("observation.state", Dtype::Float32, &[7], Some(&STATE_NAMES)),
    feature("action", Dtype::Float32, &[3], Some(&ACTION_NAMES)),
    ours(feature("action.class", Dtype::Int64, &[1], None)),
    feature("next.reward", Dtype::Float32, &[1], None),
    feature("next.done", Dtype::Bool, &[1], None),
    ours(feature("source", Dtype::Int64, &[1], None)),
    ours(feature("intervention", Dtype::Bool, &[1], None)),
    index("timestamp", Dtype::Float32),
    index("frame_index", Dtype::Int64),
    index("episode_index", Dtype::Int64),
    index("index", Dtype::Int64),
    index("task_index", Dtype::Int64),
];

/// The features Pitlane records and reads; a dataset to append to must have them all.
pub const RECORDED: [&str; 6] = ["observation.image", "observation.state", "action", "action.class", "source", "intervention"];

pub fn feature_named(name: &str) -> Option<&'static Feature> {
    FEATURES.iter().find(|f| f.name == name)
}

/// `info.json`'s `features` object.
pub fn features_json() -> Value {
    let mut out = serde_json::Map::new();
    for f in &FEATURES {
        out.insert(f.name.into(), json!({"dtype": f.dtype.name(), "shape": f.shape, "names": f.names}));
    }
    Value::Object(out)
}

/// `info.json` for a dataset of `episodes` episodes and `frames` frames. `keep` is the file as it
/// was: every key Pitlane does not own (`license`, a changed `robot_type`, …) is kept as it is.
pub fn info_json(episodes: usize, frames: i64, keep: &Value) -> Value {
    let mut info = json!({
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
        "data_path": DATA_PATH_TEMPLATE,
        "video_path": null,
        "features": features_json(),
    });
    let Some(old) = keep.as_object() else { return info };
    let owned = ["codebase_version", "total_episodes", "total_frames", "total_tasks", "chunks_size", "fps", "data_path", "features", "splits"];
    if let Some(map) = info.as_object_mut() {
        for (key, value) in old {
            if !owned.contains(&key.as_str()) {
                map.insert(key.clone(), value.clone());
            }
        }
    }
    info
}
