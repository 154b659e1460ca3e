//! Gymnasium reference files (`shared/reference/reference-*.json`, written by
//! `dump_reference.py`) and the comparison of Pitlane's world against them.

use crate::render::{ObsMode, new_env};
use crate::sim::{Action, EnvConfig};
use anyhow::Context;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

#[derive(Debug, Deserialize)]
pub struct ReferenceFile {
    pub seeds: Vec<SeedReference>,
}

#[derive(Debug, Deserialize)]
pub struct SeedReference {
    pub seed: u64,
    pub n_tiles: usize,
    pub failed_attempts: u32,
    pub track: Vec<[f64; 4]>,
    pub road_poly_xy: Vec<[f64; 8]>,
    pub road_poly_rgb: Vec<[f64; 3]>,
    pub n_border_polys: usize,
    pub car_create: CarCreate,
    pub scripts: BTreeMap<String, ScriptReference>,
}

#[derive(Debug, Deserialize, Serialize, PartialEq, Clone, Copy)]
pub struct CarCreate {
    pub angle: f64,
    pub x: f64,
    pub y: f64,
}

/// An open-loop action script: `[[repeat, [steer, gas, brake]], …]`.
pub type Script = Vec<(u32, [f64; 3])>;

#[derive(Debug, Deserialize)]
pub struct ScriptReference {
    pub actions: Script,
    pub n_steps: usize,
    #[serde(rename = "return")]
    pub total: f64,
    pub steps: StepColumns,
    #[serde(default)]
    pub obs: BTreeMap<String, ObsDigest>,
}

/// Per-step columns; `omega`, `joint`, velocities are absent for the long off-track script.
#[derive(Debug, Default, Deserialize, Serialize, Clone)]
pub struct StepColumns {
    pub x: Vec<f64>,
    pub y: Vec<f64>,
    pub angle: Vec<f64>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub vx: Vec<f64>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub vy: Vec<f64>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub angvel: Vec<f64>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub omega: Vec<[f64; 4]>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub joint: Vec<[f64; 2]>,
    pub reward: Vec<f64>,
    pub terminated: Vec<bool>,
    pub truncated: Vec<bool>,
    pub tiles_visited: Vec<usize>,
}

#[derive(Debug, Deserialize, Serialize, Clone, PartialEq)]
pub struct ObsDigest {
    pub sha256: String,
    pub mean_rgb: [f64; 3],
}

pub fn load_reference(path: &Path) -> anyhow::Result<ReferenceFile> {
    let text = std::fs::read_to_string(path).with_context(|| format!("cannot read the reference file {}", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("{} is not a reference file of dump_reference.py (seeds with tracks and scripts)", path.display()))
}

/// The steps at which rollouts record observation digests, as the reference does.
pub const OBS_STEPS: [usize; 3] = [0, 60, 100];

/// What a rollout of an open-loop script produced, in the reference's layout.
#[derive(Debug, Serialize, Clone)]
pub struct Rollout {
    pub n_steps: usize,
    #[serde(rename = "return")]
    pub total: f64,
    pub steps: StepColumns,
    pub obs: BTreeMap<String, ObsDigest>,
}

pub fn digest(obs: &[u8]) -> ObsDigest {
    use sha2::Digest;
    let sha256 = sha2::Sha256::digest(obs).iter().map(|b| format!("{b:02x}")).collect();
    let mut sum = [0u64; 3];
    for px in obs.chunks_exact(3) {
        for c in 0..3 {
            sum[c] += u64::from(px[c]);
        }
    }
    let n = (obs.len() / 3).max(1) as f64;
    ObsDigest { sha256, mean_rgb: sum.map(|s| s as f64 / n) }
}

/// Plays `script` from `reset(seed)`, stopping at termination or truncation as the
/// reference's dump does.
pub fn rollout(seed: u64, script: &Script, mode: ObsMode, config: EnvConfig) -> anyhow::Result<Rollout> {
    let mut env = new_env(config, mode);
    let first = env.reset(Some(seed));
    let mut obs = BTreeMap::new();
    obs.insert("0".to_string(), digest(&first.obs));
    let mut cols = StepColumns::default();
    let mut total = 0.0;
    let mut k = 0;
    'script: for &(repeat, action) in script {
        for _ in 0..repeat {
            let step = env.step(Action::Continuous(action))?;
            k += 1;
            let world = env.world().context("the env has a world after reset")?;
            let car = &world.car;
            let pose = car.hull_pose();
            let [vx, vy] = car.hull_linvel();
            cols.x.push(pose.x);
            cols.y.push(pose.y);
            cols.angle.push(pose.angle);
            cols.vx.push(vx);
            cols.vy.push(vy);
            cols.angvel.push(car.hull_angvel());
            cols.omega.push(std::array::from_fn(|i| car.wheels[i].omega));
            cols.joint.push([car.joint_angle(0), car.joint_angle(1)]);
            cols.reward.push(step.reward);
            cols.terminated.push(step.terminated);
            cols.truncated.push(step.truncated);
            cols.tiles_visited.push(step.info.tiles_visited);
            total += step.reward;
            if OBS_STEPS.contains(&k) {
                obs.insert(k.to_string(), digest(&step.obs));
            }
            if step.terminated || step.truncated {
                break 'script;
            }
        }
    }
    Ok(Rollout { n_steps: k, total, steps: cols, obs })
}
