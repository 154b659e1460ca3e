//! The paper's data pipeline, applied when datasets are *read* for training (recorded frames are
//! never deleted): drop the zoom-in at the start of each episode, drop part of the Accelerate
//! samples, augment by random shift (pad + crop) and horizontal flip, grayscale, sensor
//! normalisation, and a train/validation split by episode. Every step can be switched off, and
//! every random choice comes from the seed.
//!
//! A flip mirrors the road and the car, so it negates the steering angle, the gyro and the steer
//! action, swaps the left and right wheel speeds and the Left/Right labels. The indicator bar is
//! mirrored *consistently*: the speed and wheel-speed bars and the reward digits stay where they
//! are, while the steering bar (centred at column 48) and the gyro bar (centred at column 72) are
//! mirrored about their own centres, so they show the negated values as the env would draw them.

use super::codec::{ActionClass, ClassHistogram};
use super::lerobot::{self, Dataset};
use crate::sim::rng::Pcg64;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// The observation's side (square).
pub use crate::sim::consts::STATE_W as SIDE;
/// First row of the indicator bar (the bottom 12 rows).
pub const BAR_ROW: usize = 84;
/// Columns of the steering bar (mirrored about x = 48) and of the gyro bar (about x = 72).
const STEER_COLUMNS: std::ops::Range<usize> = 38..58;
const GYRO_COLUMNS: std::ops::Range<usize> = 62..82;

/// How a checkpoint's training data was made from the recordings. (Grayscale is not here: it is
/// the net's input, `NetSpec::input`. Checkpoints written before carry a `grayscale` key too,
/// which is why unknown keys are ignored when reading.)
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct PipelineSettings {
    /// Frames dropped at the start of every episode (the camera's zoom-in); 0 keeps them.
    pub skip_first: usize,
    /// Share of Accelerate samples dropped (the paper: half); 0 keeps them all.
    pub accelerate_drop: f64,
    /// Training copies of every sample (the paper: ×4); the first is the sample as recorded,
    /// the others are randomly shifted and/or flipped. 1 switches augmentation off.
    pub augment_copies: usize,
    /// Largest random shift of an augmented copy, pixels (pad with black, then crop); 0 is off.
    pub max_shift: usize,
    /// Whether augmented copies may be flipped (each with probability ½).
    pub flip: bool,
    /// Standardise the 7 sensors with the datasets' mean and std.
    pub normalise_sensors: bool,
    /// Share of *episodes* held out for validation (at least one when there are two or more).
    pub validation_fraction: f64,
    pub seed: u64,
}

impl Default for PipelineSettings {
    fn default() -> Self {
        PipelineSettings {
            skip_first: 50,
            accelerate_drop: super::stats::PAPER_ACCELERATE_DROP,
            augment_copies: 4,
            max_shift: 4,
            flip: true,
            normalise_sensors: true,
            validation_fraction: 0.1,
            seed: 0,
        }
    }
}

/// Pipeline settings that cannot be trained with, or a training plan that would not fit.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum PipelineError {
    #[error("accelerate_drop (--accelerate-drop) {0} must be within 0..=1")]
    AccelerateDrop(f64),
    #[error("validation_fraction (--validation) {0} must be within 0..1")]
    ValidationFraction(f64),
    #[error("augment_copies (--augment) {0} must be within 1..={MAX_AUGMENT} (1 = no augmentation)")]
    Augment(usize),
    #[error("max_shift {0} is too large for a {SIDE}-pixel image")]
    MaxShift(usize),
    #[error("{frames} frames × {copies} augmented copies is more samples than can be counted: lower --augment")]
    Uncountable { frames: usize, copies: usize },
    #[error("{frames} frames × {copies} augmented copies need {:.1} GB for the sample list alone, and {:.1} GB are free: lower --augment", *needed as f64 / 1e9, *available as f64 / 1e9)]
    OutOfMemory { frames: usize, copies: usize, needed: usize, available: usize },
}

impl PipelineSettings {
    pub fn validate(&self) -> Result<(), PipelineError> {
        if !(0.0..=1.0).contains(&self.accelerate_drop) {
            return Err(PipelineError::AccelerateDrop(self.accelerate_drop));
        }
        if !(0.0..1.0).contains(&self.validation_fraction) {
            return Err(PipelineError::ValidationFraction(self.validation_fraction));
        }
        if self.augment_copies == 0 || self.augment_copies > MAX_AUGMENT {
            return Err(PipelineError::Augment(self.augment_copies));
        }
        if self.max_shift >= SIDE / 2 {
            return Err(PipelineError::MaxShift(self.max_shift));
        }
        Ok(())
    }
}

/// One recorded frame, decoded once and kept for every epoch.
#[derive(Clone, Debug)]
pub struct Frame {
    pub rgb: Vec<u8>,
    pub state: [f32; 7],
    pub action: [f32; 3],
    pub class: ActionClass,
}

/// More augmented copies of a frame than this add nothing a few epochs more would not.
pub const MAX_AUGMENT: usize = 1000;

/// Whether the training plan of `frames` frames fits in the memory this machine has free: the
/// samples (each frame × its augmented copies) are listed twice (the plan and its shuffled
/// order). Checked before anything is allocated.
pub fn check_memory(frames: usize, settings: &PipelineSettings) -> Result<(), PipelineError> {
    let per_sample = 2 * std::mem::size_of::<Sample>();
    let copies = settings.augment_copies;
    let needed = frames.checked_mul(copies).and_then(|n| n.checked_mul(per_sample));
    match (needed, available_memory()) {
        (None, _) => Err(PipelineError::Uncountable { frames, copies }),
        (Some(needed), Some(available)) if needed > available => Err(PipelineError::OutOfMemory { frames, copies, needed, available }),
        _ => Ok(()),
    }
}

/// `MemAvailable` of `/proc/meminfo`, in bytes (`None` where there is no such file).
fn available_memory() -> Option<usize> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kb: usize = line.split_whitespace().nth(1)?.parse().ok()?;
    kb.checked_mul(1024)
}

/// The frames of every episode of the datasets read.
#[derive(Clone, Debug, Default)]
pub struct Loaded {
    pub episodes: Vec<Vec<Frame>>,
    /// Dataset each episode came from.
    pub sources: Vec<PathBuf>,
    /// Sensor mean and std over every frame read.
    pub normalisation: Normalisation,
}

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Normalisation {
    pub mean: [f32; 7],
    pub std: [f32; 7],
}

impl Default for Normalisation {
    fn default() -> Self {
        Normalisation { mean: [0.0; 7], std: [1.0; 7] }
    }
}

impl Normalisation {
    pub fn apply(&self, state: &[f32; 7]) -> [f32; 7] {
        let mut out = [0f32; 7];
        for i in 0..7 {
            // Checked positive when a checkpoint is loaded; computed so when training.
            out[i] = (state[i] - self.mean[i]) / self.std[i];
        }
        out
    }
}

impl Loaded {
    /// Reads and decodes every frame of `datasets` (both cores), reporting frames decoded. A
    /// dataset listed twice, or a frame with a non-finite sensor or action, is an error.
    pub fn read(datasets: &[PathBuf], progress: &(dyn Fn(usize) + Sync)) -> anyhow::Result<Loaded> {
        let mut seen = std::collections::HashSet::new();
        for root in datasets {
            let key = std::fs::canonicalize(root).unwrap_or_else(|_| root.clone());
            if !seen.insert(key) {
                anyhow::bail!("--data {} is given twice: its episodes would be in both the training and the validation split", root.display());
            }
        }
        let mut loaded = Loaded::default();
        for root in datasets {
            let dataset = Dataset::open(root)?;
            for row in &dataset.episodes {
                let records = dataset.read_episode(row)?;
                let frames = records
                    .par_iter()
                    .enumerate()
                    .map(|(i, r)| {
                        let at = || format!("{} episode {} frame {i}", root.display(), row.index);
                        if r.state.iter().chain(&r.action).any(|v| !v.is_finite()) {
                            anyhow::bail!("{}: the sensors or the action hold a non-finite number (state {:?}, action {:?}); `pitlane dataset check {}` lists every such frame", at(), r.state, r.action, root.display());
                        }
                        let rgb = lerobot::decode_png(&r.image_png).map_err(|what| anyhow::anyhow!("{}: {what}", at()))?;
                        let class = ActionClass::from_index(r.class).ok_or_else(|| anyhow::anyhow!("{}: action.class {} is not one of the 7 classes", at(), r.class))?;
                        Ok(Frame { rgb, state: r.state, action: r.action, class })
                    })
                    .collect::<anyhow::Result<Vec<Frame>>>()?;
                progress(frames.len());
                loaded.episodes.push(frames);
                loaded.sources.push(root.clone());
            }
        }
        loaded.normalisation = Normalisation::of(loaded.episodes.iter().flatten().map(|f| &f.state));
        Ok(loaded)
    }

    pub fn frames(&self) -> usize {
        self.episodes.iter().map(Vec::len).sum()
    }
}

impl Normalisation {
    /// Mean and std of the sensors over these frames (all of them, as read: the statistics
    /// `stats.json` holds too, computed from the frames so a missing or stale file cannot skew
    /// them). A sensor that never changes keeps std 1: normalising then only centres it.
    pub fn of<'a>(states: impl Iterator<Item = &'a [f32; 7]>) -> Normalisation {
        let (mut n, mut sum, mut sq) = (0f64, [0f64; 7], [0f64; 7]);
        for s in states {
            n += 1.0;
            for d in 0..7 {
                sum[d] += f64::from(s[d]);
                sq[d] += f64::from(s[d]).powi(2);
            }
        }
        let mut norm = Normalisation::default();
        if n == 0.0 {
            return norm;
        }
        for d in 0..7 {
            let mean = sum[d] / n;
            let std = (sq[d] / n - mean * mean).max(0.0).sqrt();
            norm.mean[d] = mean as f32;
            norm.std[d] = if std < 1e-6 { 1.0 } else { std as f32 };
        }
        norm
    }
}

/// How one training sample is made from a recorded frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Sample {
    pub episode: usize,
    pub frame: usize,
    pub flip: bool,
    /// Shift of the picture, pixels (positive: right / down).
    pub shift: (i32, i32),
}

/// Histograms of the training split, for the balance charts.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct Histograms {
    /// Every recorded frame of the training episodes.
    pub raw: ClassHistogram,
    /// After dropping the zoom-in and part of Accelerate (before augmentation).
    pub balanced: ClassHistogram,
    /// What training sees, augmented copies and flipped labels included.
    pub augmented: ClassHistogram,
}

#[derive(Clone, Debug)]
pub struct Plan {
    pub train: Vec<Sample>,
    pub validation: Vec<Sample>,
    pub train_episodes: Vec<usize>,
    pub validation_episodes: Vec<usize>,
    pub histograms: Histograms,
}

/// Shuffles `v` in place with the env's PCG64 (Fisher–Yates).
pub fn shuffle<T>(v: &mut [T], rng: &mut Pcg64) {
    for i in (1..v.len()).rev() {
        let j = rng.integers(i as u32 + 1) as usize;
        v.swap(i, j);
    }
}

/// Frames of `episodes` kept after the zoom-in skip and the Accelerate drop.
fn select(loaded: &Loaded, episodes: &[usize], s: &PipelineSettings, rng: &mut Pcg64) -> Vec<Sample> {
    let mut kept: Vec<Sample> = Vec::new();
    let mut accelerate: Vec<usize> = Vec::new();
    for &e in episodes {
        for f in s.skip_first.min(loaded.episodes[e].len())..loaded.episodes[e].len() {
            if loaded.episodes[e][f].class == ActionClass::Accelerate {
                accelerate.push(kept.len());
            }
            kept.push(Sample { episode: e, frame: f, flip: false, shift: (0, 0) });
        }
    }
    let drop = (accelerate.len() as f64 * s.accelerate_drop).floor() as usize;
    shuffle(&mut accelerate, rng);
    let mut dropped = vec![false; kept.len()];
    for &i in &accelerate[..drop] {
        dropped[i] = true;
    }
    kept.into_iter().zip(dropped).filter(|(_, d)| !d).map(|(k, _)| k).collect()
}

/// The samples of an epoch-independent plan: which frames, which copies, which split.
pub fn plan(loaded: &Loaded, s: &PipelineSettings) -> Plan {
    let mut rng = Pcg64::from_seed(s.seed);
    let mut episodes: Vec<usize> = (0..loaded.episodes.len()).collect();
    shuffle(&mut episodes, &mut rng);
    let n_val = if episodes.len() >= 2 { ((episodes.len() as f64 * s.validation_fraction).ceil() as usize).clamp(1, episodes.len() - 1) } else { 0 };
    let mut validation_episodes = episodes[..n_val].to_vec();
    let mut train_episodes = episodes[n_val..].to_vec();
    validation_episodes.sort_unstable();
    train_episodes.sort_unstable();

    let mut histograms = Histograms::default();
    for &e in &train_episodes {
        for f in &loaded.episodes[e] {
            histograms.raw[f.class.index()] += 1;
        }
    }
    let base = select(loaded, &train_episodes, s, &mut rng);
    let validation = select(loaded, &validation_episodes, s, &mut rng);
    let mut train = Vec::with_capacity(base.len() * s.augment_copies);
    let shift = s.max_shift as i64;
    for sample in base {
        let class = loaded.episodes[sample.episode][sample.frame].class;
        histograms.balanced[class.index()] += 1;
        train.push(sample);
        for _ in 1..s.augment_copies {
            let mut copy = sample;
            if shift > 0 {
                copy.shift = ((rng.integers(2 * shift as u32 + 1) as i64 - shift) as i32, (rng.integers(2 * shift as u32 + 1) as i64 - shift) as i32);
            }
            copy.flip = s.flip && rng.integers(2) == 1;
            train.push(copy);
        }
    }
    for sample in &train {
        histograms.augmented[label(loaded, sample).index()] += 1;
    }
    Plan { train, validation, train_episodes, validation_episodes, histograms }
}

/// The class a sample teaches (mirrored when flipped).
pub fn label(loaded: &Loaded, s: &Sample) -> ActionClass {
    let class = loaded.episodes[s.episode][s.frame].class;
    if s.flip { class.mirrored() } else { class }
}

/// The 7 sensors as a flipped world would report them (normalisation applied by the caller).
pub fn sensors(loaded: &Loaded, s: &Sample) -> [f32; 7] {
    let st = loaded.episodes[s.episode][s.frame].state;
    if s.flip { flip_state(&st) } else { st }
}

/// A stored `observation.state` mirrored left to right ([`crate::sim::Sensors::mirrored`]; exact in f32).
pub fn flip_state(st: &[f32; 7]) -> [f32; 7] {
    crate::sim::Sensors::from_array(st.map(f64::from)).mirrored().to_array().map(|v| v as f32)
}

/// `[steer, gas, brake]` mirrored.
pub fn flip_action(a: &[f32; 3]) -> [f32; 3] {
    [-a[0], a[1], a[2]]
}

/// The picture of a sample: shifted, flipped and (optionally) grayscale, channel-first floats
/// in [0, 1] written to `out` (`channels × 96 × 96`).
pub fn picture(loaded: &Loaded, s: &Sample, grayscale: bool, out: &mut Vec<f32>) {
    let rgb = &loaded.episodes[s.episode][s.frame].rgb;
    let mut pixels = if s.flip { flip_rgb(rgb) } else { rgb.clone() };
    if s.shift != (0, 0) {
        pixels = shift_rgb(&pixels, s.shift);
    }
    planes(&pixels, grayscale, out);
}

/// A 96x96 RGB observation as the nets take it: channel-first floats in [0, 1], or one luma
/// plane. Training and the autopilot both go through here.
pub fn planes(pixels: &[u8], grayscale: bool, out: &mut Vec<f32>) {
    out.clear();
    let plane = SIDE * SIDE;
    if grayscale {
        out.resize(plane, 0.0);
        for (i, px) in pixels.chunks_exact(3).enumerate() {
            // ITU-R BT.601 luma, as PIL's "L" and OpenCV compute it.
            out[i] = (0.299 * f32::from(px[0]) + 0.587 * f32::from(px[1]) + 0.114 * f32::from(px[2])) / 255.0;
        }
    } else {
        out.resize(3 * plane, 0.0);
        for (i, px) in pixels.chunks_exact(3).enumerate() {
            for c in 0..3 {
                out[c * plane + i] = f32::from(px[c]) / 255.0;
            }
        }
    }
}

/// Mirrors a 96x96 RGB observation left to right, with the indicator bar mirrored
/// consistently (module docs).
pub fn flip_rgb(rgb: &[u8]) -> Vec<u8> {
    let mut out = rgb.to_vec();
    let px = |row: usize, col: usize| (row * SIDE + col) * 3;
    for row in 0..SIDE {
        let mirror = |col: usize| -> usize {
            // The road above the bar, and the steering bar (drawn about the centre column), mirror
            // about the image's centre; the gyro bar about its own.
            if row < BAR_ROW || STEER_COLUMNS.contains(&col) {
                SIDE - 1 - col
            } else if GYRO_COLUMNS.contains(&col) {
                143 - col
            } else {
                col
            }
        };
        for col in 0..SIDE {
            let from = px(row, mirror(col));
            out[px(row, col)..px(row, col) + 3].copy_from_slice(&rgb[from..from + 3]);
        }
    }
    out
}

/// Shifts a 96x96 RGB picture by `(dx, dy)` pixels, filling with black (pad, then crop).
pub fn shift_rgb(rgb: &[u8], (dx, dy): (i32, i32)) -> Vec<u8> {
    let mut out = vec![0u8; rgb.len()];
    for row in 0..SIDE as i32 {
        let from_row = row - dy;
        if !(0..SIDE as i32).contains(&from_row) {
            continue;
        }
        for col in 0..SIDE as i32 {
            let from_col = col - dx;
            if !(0..SIDE as i32).contains(&from_col) {
                continue;
            }
            let (to, from) = (((row as usize) * SIDE + col as usize) * 3, ((from_row as usize) * SIDE + from_col as usize) * 3);
            out[to..to + 3].copy_from_slice(&rgb[from..from + 3]);
        }
    }
    out
}
