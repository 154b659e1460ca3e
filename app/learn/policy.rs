//! A checkpoint as a policy: observation + sensors → class probabilities, with the checkpoint's
//! own preprocessing (input mode, sensor normalisation), so a checkpoint alone is enough to drive.

use super::checkpoint::{self, CheckpointError, CheckpointMeta};
use super::nets::{CLASSES, Net};
use crate::data::codec::ActionClass;
use crate::data::pipeline::{self, SIDE};
use candle_core::{Device, Tensor};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// What the policy made of one step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Decision {
    /// Softmax over the 7 classes, in `ActionClass` order.
    pub probs: [f32; CLASSES],
    /// The most probable class (the autopilot's choice).
    pub class: ActionClass,
}

impl Decision {
    /// The probability of the class chosen: how sure the policy is.
    pub fn confidence(&self) -> f32 {
        self.probs[self.class.index()]
    }
}

/// The lap model of the autopilot that ships in `assets/models/` (used when no `--model` is
/// named): `mynet-fast`, cloned from the class expert with its gas hold (docs/autopilot.md).
pub fn bundled_model() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/models/mynet-fast.safetensors")
}

/// The model that drives after a person hands the car back, shipped beside the bundled one
/// (`drive::rejoin`).
pub fn bundled_recovery_model() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/models/mynet-recovery.safetensors")
}

/// The lap model bundled before `mynet-fast`, kept for comparison: `mynet`, cloned from the
/// class expert before its gas hold. It drives clean laps as well (920.4 against 924.2 over seeds
/// 0..100) and slower, so it gets less far round in the paper's 600 steps (718.1 against 771.4).
pub fn previous_bundled_model() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/models/mynet.safetensors")
}

/// What `--recovery-model none` says: after a hand-back the autopilot's own model drives on.
const NO_RECOVERY_MODEL: &str = "none";

/// Loads the recovery model `choice` names (`None`: the bundled one; `none`: no recovery model).
/// Where nobody can hand the car back (`hand_back` false: no person beside the autopilot), the
/// bundled one is not needed and not loaded; a named one still is, so a wrong name is an error.
pub fn load_recovery_policy(choice: Option<&Path>, hand_back: bool) -> anyhow::Result<Option<Arc<Policy>>> {
    use anyhow::Context;
    if choice.is_some_and(|p| p == Path::new(NO_RECOVERY_MODEL)) || choice.is_none() && !hand_back {
        return Ok(None);
    }
    let path = choice.map_or_else(bundled_recovery_model, Path::to_path_buf);
    let policy = Policy::load(&path).with_context(|| {
        if choice.is_some() {
            format!("cannot use {} as the recovery model: pass a checkpoint written by `pitlane train` or `pitlane dagger`, or none", path.display())
        } else {
            format!(
                "the bundled recovery model {} is missing or broken: restore it with `git checkout assets/models`, or pass --recovery-model none",
                path.display()
            )
        }
    })?;
    Ok(Some(Arc::new(policy)))
}

/// Loads `model` (or the bundled one), with a message that says what to do when it fails.
pub fn load_policy(model: Option<&Path>) -> anyhow::Result<Policy> {
    use anyhow::Context;
    let path = model.map_or_else(bundled_model, Path::to_path_buf);
    Policy::load(&path).with_context(|| {
        if model.is_some() {
            format!("cannot use {} as an autopilot: pass a checkpoint written by `pitlane train` or `pitlane dagger`", path.display())
        } else {
            format!("the bundled autopilot {} is missing or broken: restore it with `git checkout assets/models`, or pass --model", path.display())
        }
    })
}

pub struct Policy {
    net: Net,
    pub meta: CheckpointMeta,
    pub path: PathBuf,
}

impl Policy {
    pub fn load(path: &Path) -> Result<Policy, CheckpointError> {
        let (net, _, meta) = checkpoint::load(path, None)?;
        Ok(Policy { net, meta, path: path.to_path_buf() })
    }

    /// Decisions for a batch of steps: 96x96 RGB observations and their raw sensors.
    pub fn decide_batch(&self, observations: &[&[u8]], sensors: &[crate::sim::Sensors]) -> anyhow::Result<Vec<Decision>> {
        let n = observations.len();
        anyhow::ensure!(n == sensors.len(), "{n} observations but {} sensor rows", sensors.len());
        let grayscale = self.meta.spec.input == crate::learn::nets::InputMode::Gray;
        let c = self.meta.spec.input.channels();
        let mut images = Vec::with_capacity(n * c * SIDE * SIDE);
        let mut buf = Vec::new();
        for obs in observations {
            anyhow::ensure!(obs.len() == SIDE * SIDE * 3, "an observation is {} bytes, not 96x96 RGB", obs.len());
            pipeline::planes(obs, grayscale, &mut buf);
            images.extend_from_slice(&buf);
        }
        let states: Vec<f32> = sensors.iter().flat_map(|s| self.meta.normalisation.apply(&s.to_array().map(|v| v as f32))).collect();
        let images = Tensor::from_vec(images, (n, c, SIDE, SIDE), &Device::Cpu)?;
        let states = Tensor::from_vec(states, (n, 7), &Device::Cpu)?;
        let logits = self.net.infer(&images, self.meta.spec.sensors.then_some(&states))?;
        let probs = candle_nn::ops::softmax_last_dim(&logits)?.to_vec2::<f32>()?;
        Ok(probs
            .into_iter()
            .map(|p| {
                let mut probs = [0f32; CLASSES];
                probs.copy_from_slice(&p);
                let best = (0..CLASSES).max_by(|&a, &b| probs[a].total_cmp(&probs[b])).unwrap_or(0);
                Decision { probs, class: ActionClass::from_index(best as i64).unwrap_or(ActionClass::Keep) }
            })
            .collect())
    }

    pub fn decide(&self, obs: &[u8], sensors: &crate::sim::Sensors) -> anyhow::Result<Decision> {
        let mut decisions = self.decide_batch(&[obs], std::slice::from_ref(sensors))?;
        decisions.pop().ok_or_else(|| anyhow::anyhow!("the policy returned no decision"))
    }
}
