//! `meta/stats.json`: each episode's statistics are computed once, when it is saved, and kept in
//! the episode index (`stats/<feature>/<stat>`, as lerobot keeps them); the dataset's file is
//! aggregated from them the way lerobot 0.6.1's `aggregate_stats` does — exact min, max, mean
//! and std, quantiles as the frame-weighted mean of the episodes' — so a save costs
//! O(episode), not O(dataset). The image's statistics come from per-episode pixel histograms
//! and are exact.

use super::schema::{self, FEATURES, IMAGE_SHAPE};
use super::{Dataset, EpisodeRow, FrameRecord, Result, invalid, read};
use serde_json::{Value, json};
use std::borrow::Cow;
use std::collections::BTreeMap;
use std::path::Path;

/// The statistics of a feature, in the order lerobot writes them.
pub const STAT_KEYS: [&str; 10] = ["min", "max", "mean", "std", "count", "q01", "q10", "q50", "q90", "q99"];
const QUANTILES: [f64; 5] = [0.01, 0.10, 0.50, 0.90, 0.99];

/// One feature's statistics over some frames, per dimension.
#[derive(Clone, Debug, PartialEq)]
pub struct FeatureStats {
    pub min: Vec<f64>,
    pub max: Vec<f64>,
    pub mean: Vec<f64>,
    pub std: Vec<f64>,
    /// Frames.
    pub count: u64,
    /// q01, q10, q50, q90, q99 (numpy's linear quantiles).
    pub quantiles: Option<[Vec<f64>; 5]>,
}

/// Feature name → statistics, for one episode.
pub type EpisodeStats = BTreeMap<String, FeatureStats>;

impl FeatureStats {
    /// Of `rows` rows of `dim` values (row-major).
    pub fn of(values: &[f64], dim: usize) -> FeatureStats {
        let rows = values.len().checked_div(dim).unwrap_or(0);
        let mut per_dim: Vec<Vec<f64>> = (0..dim).map(|d| (0..rows).map(|r| values[r * dim + d]).collect()).collect();
        for v in &mut per_dim {
            v.sort_by(f64::total_cmp);
        }
        let each = |f: &dyn Fn(&[f64]) -> f64| per_dim.iter().map(|v| f(v)).collect::<Vec<f64>>();
        let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
        FeatureStats {
            min: each(&|v| v.first().copied().unwrap_or(0.0)),
            max: each(&|v| v.last().copied().unwrap_or(0.0)),
            mean: each(&mean),
            std: each(&|v| {
                let m = mean(v);
                (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / v.len().max(1) as f64).sqrt()
            }),
            count: rows as u64,
            quantiles: Some(QUANTILES.map(|q| each(&|v| quantile(v, q)))),
        }
    }

    /// The value of one of [`STAT_KEYS`].
    pub fn get(&self, stat: &str) -> Vec<f64> {
        match stat {
            "min" => self.min.clone(),
            "max" => self.max.clone(),
            "mean" => self.mean.clone(),
            "std" => self.std.clone(),
            "count" => vec![self.count as f64],
            _ => {
                let q = STAT_KEYS[5..].iter().position(|k| *k == stat);
                q.zip(self.quantiles.as_ref()).map(|(q, qs)| qs[q].clone()).unwrap_or_default()
            }
        }
    }

    fn json(&self) -> Value {
        let mut out = serde_json::Map::new();
        for stat in STAT_KEYS {
            if stat == "count" {
                out.insert(stat.into(), json!([self.count]));
            } else if stat.starts_with('q') && self.quantiles.is_none() {
                continue;
            } else {
                out.insert(stat.into(), json!(self.get(stat)));
            }
        }
        Value::Object(out)
    }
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

/// The statistics of an episode about to be saved as episode `episode`, its first frame at
/// global index `first_index`: every numeric feature, computed from the values as stored.
pub(super) fn of_frames(frames: &[FrameRecord], episode: i64, first_index: i64) -> EpisodeStats {
    let mut out = EpisodeStats::new();
    for feature in FEATURES.iter().filter(|f| f.is_numeric()) {
        let values: Vec<f64> = match feature.name {
            "observation.state" => frames.iter().flat_map(|f| f.state).map(f64::from).collect(),
            "action" => frames.iter().flat_map(|f| f.action).map(f64::from).collect(),
            "action.class" => frames.iter().map(|f| f.class as f64).collect(),
            "next.reward" => frames.iter().map(|f| f64::from(f.reward)).collect(),
            "next.done" => frames.iter().map(|f| f64::from(u8::from(f.done))).collect(),
            "source" => frames.iter().map(|f| f.source as f64).collect(),
            "intervention" => frames.iter().map(|f| f64::from(u8::from(f.intervention))).collect(),
            "timestamp" => (0..frames.len()).map(|i| f64::from(super::write::timestamp(i))).collect(),
            "frame_index" => (0..frames.len()).map(|i| i as f64).collect(),
            "episode_index" => vec![episode as f64; frames.len()],
            "index" => (0..frames.len()).map(|i| (first_index + i as i64) as f64).collect(),
            "task_index" => vec![0.0; frames.len()],
            _ => continue,
        };
        out.insert(feature.name.to_string(), FeatureStats::of(&values, feature.dim()));
    }
    out
}

/// An episode with its statistics and image histogram: the row itself where the index stores
/// them, else a copy with them computed from its data file (other tools' datasets, older
/// Pitlane ones).
pub(super) fn filled<'a>(dataset: &Dataset, row: &'a EpisodeRow) -> Result<Cow<'a, EpisodeRow>> {
    if row.stats.is_some() && row.image_histogram.is_some() {
        return Ok(Cow::Borrowed(row));
    }
    let path = dataset.episode_path(row);
    let mut row = row.clone();
    if row.stats.is_none() {
        row.stats = Some(of_data_file(&path, &row)?);
    }
    if row.image_histogram.is_none() {
        let frames = dataset.read_episode(&row)?;
        row.image_histogram = Some(super::image::histogram(frames.iter().map(|f| f.image_png.as_slice()), &path)?);
    }
    Ok(Cow::Owned(row))
}

fn of_data_file(path: &Path, row: &EpisodeRow) -> Result<EpisodeStats> {
    let names: Vec<&str> = FEATURES.iter().filter(|f| f.is_numeric()).map(|f| f.name).collect();
    let columns = read::read_columns(path, &names)?;
    let episode = read::as_f64_rows(columns.get("episode_index").ok_or_else(|| invalid(path, "has no column \"episode_index\""))?.as_ref(), 1)
        .map_err(|what| invalid(path, format!("column \"episode_index\": {what}")))?;
    let mut out = EpisodeStats::new();
    for feature in FEATURES.iter().filter(|f| f.is_numeric()) {
        // Datasets of other tools may lack Pitlane's extra features.
        let Some(column) = columns.get(feature.name) else { continue };
        let dim = feature.dim();
        let flat = read::as_f64_rows(column.as_ref(), dim).map_err(|what| invalid(path, format!("column {:?}: {what}", feature.name)))?;
        if flat.len() != episode.len() * dim {
            return Err(invalid(path, format!("column {:?} has {} values for {} rows", feature.name, flat.len(), episode.len())));
        }
        let mine: Vec<f64> = flat.chunks(dim).zip(&episode).filter(|(_, e)| **e as i64 == row.index).flat_map(|(v, _)| v.iter().copied()).collect();
        out.insert(feature.name.to_string(), FeatureStats::of(&mine, dim));
    }
    Ok(out)
}

/// `stats.json` from the episodes' statistics (lerobot's `aggregate_stats`); rows without them
/// ([`filled`] gives them) add nothing.
pub(super) fn aggregate(rows: &[&EpisodeRow]) -> Value {
    let mut out = serde_json::Map::new();
    let mut histogram = vec![0i64; 768];
    for h in rows.iter().filter_map(|r| r.image_histogram.as_ref()) {
        for (total, n) in histogram.iter_mut().zip(h) {
            *total += n;
        }
    }
    if !rows.is_empty() {
        out.insert("observation.image".into(), image_stats(&histogram));
    }
    for feature in FEATURES.iter().filter(|f| f.is_numeric()) {
        let stats: Vec<&FeatureStats> = rows.iter().filter_map(|r| r.stats.as_ref()).filter_map(|s| s.get(feature.name)).filter(|s| s.count > 0).collect();
        if let Some(total) = aggregate_feature(&stats) {
            out.insert(feature.name.into(), total.json());
        }
    }
    Value::Object(out)
}

fn aggregate_feature(stats: &[&FeatureStats]) -> Option<FeatureStats> {
    let first = stats.first()?;
    let dim = first.mean.len();
    if stats.iter().any(|s| [&s.min, &s.max, &s.mean, &s.std].iter().any(|v| v.len() != dim)) {
        return None;
    }
    let count: u64 = stats.iter().map(|s| s.count).sum();
    let n = count as f64;
    let weighted =
        |f: &dyn Fn(&FeatureStats, usize) -> f64| (0..dim).map(|d| stats.iter().map(|s| f(s, d) * s.count as f64).sum::<f64>() / n).collect::<Vec<f64>>();
    let mean = weighted(&|s, d| s.mean[d]);
    // The parallel algorithm: each episode's variance plus its mean's distance from the total.
    let std = weighted(&|s, d| s.std[d].powi(2) + (s.mean[d] - mean[d]).powi(2)).into_iter().map(f64::sqrt).collect();
    let extreme = |f: &dyn Fn(&FeatureStats, usize) -> f64, pick: fn(f64, f64) -> f64| {
        (0..dim).map(|d| stats.iter().map(|s| f(s, d)).fold(f(first, d), pick)).collect::<Vec<f64>>()
    };
    let quantiles = stats
        .iter()
        .all(|s| s.quantiles.as_ref().is_some_and(|q| q.iter().all(|v| v.len() == dim)))
        .then(|| std::array::from_fn(|q| weighted(&|s, d| s.quantiles.as_ref().map_or(0.0, |qs| qs[q][d]))));
    Some(FeatureStats { min: extreme(&|s, d| s.min[d], f64::min), max: extreme(&|s, d| s.max[d], f64::max), mean, std, count, quantiles })
}

/// Per-channel image stats on LeRobot's 0..1 scale, shaped (3, 1, 1), from the histogram.
fn image_stats(histogram: &[i64]) -> Value {
    let mut per: BTreeMap<&str, Vec<f64>> = BTreeMap::new();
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
        for (name, q) in STAT_KEYS[5..].iter().zip(QUANTILES) {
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

/// Why a `stats.json` cannot be trusted for a dataset of `frames` frames (`None`: it can).
pub(super) fn stale(stats: &Value, frames: i64) -> Option<String> {
    let state = match stats.get("observation.state") {
        Some(s) => s,
        None => return Some("has no \"observation.state\" statistics".into()),
    };
    let dim = schema::feature_named("observation.state").map_or(7, |f| f.dim());
    for key in ["mean", "std"] {
        let values: Option<Vec<f64>> = state.get(key).and_then(Value::as_array).map(|a| a.iter().filter_map(Value::as_f64).collect());
        match values {
            Some(v) if v.len() == dim && v.iter().all(|x| x.is_finite()) => {
                if key == "std" && v.iter().any(|&x| x < 0.0) {
                    return Some("observation.state.std holds a negative value".into());
                }
            }
            _ => return Some(format!("observation.state.{key} is not {dim} finite numbers")),
        }
    }
    let count = state.get("count").and_then(Value::as_array).and_then(|a| a.first()).and_then(Value::as_f64);
    if count != Some(frames as f64) {
        return Some(format!("counts {} frames but the dataset has {frames}", count.map_or("no".into(), |c| c.to_string())));
    }
    None
}
