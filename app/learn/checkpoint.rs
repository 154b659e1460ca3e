//! Checkpoints: safetensors weights plus everything needed to drive with them (architecture,
//! input mode, action codec, sensor normalisation, pipeline settings, the datasets' fingerprint,
//! epoch and validation accuracy) in the file's `__metadata__`, under the key `pitlane`.

use super::nets::{Net, NetSpec};
use crate::data::codec::ActionClass;
use crate::data::pipeline::{Normalisation, PipelineSettings};
use candle_core::{DType, Device};
use candle_nn::{VarBuilder, VarMap};
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::path::Path;

pub const FORMAT: &str = "pitlane-checkpoint-1";
const KEY: &str = "pitlane";

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CheckpointMeta {
    pub format: String,
    pub spec: NetSpec,
    /// Class names in output order (the codec of `data::codec`).
    pub classes: Vec<String>,
    pub normalisation: Normalisation,
    pub pipeline: PipelineSettings,
    /// sha256 over the datasets' `info.json` and episode index.
    pub dataset_fingerprint: String,
    pub datasets: Vec<String>,
    pub epoch: usize,
    pub validation_accuracy: Option<f64>,
    pub validation_loss: Option<f64>,
    pub train_loss: f64,
}

impl CheckpointMeta {
    pub fn classes() -> Vec<String> {
        ActionClass::ALL.iter().map(|c| c.name().to_string()).collect()
    }
}

#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    #[error("{path}: {what}")]
    Invalid { path: String, what: String },
    #[error("{path}: {error}")]
    Io { path: String, error: std::io::Error },
}

fn invalid(path: &Path, what: impl Into<String>) -> CheckpointError {
    CheckpointError::Invalid { path: path.display().to_string(), what: what.into() }
}

/// Writes the weights of `vars` with `meta` (temporary file, then rename).
pub fn save(path: &Path, vars: &VarMap, meta: &CheckpointMeta) -> Result<(), CheckpointError> {
    let json = serde_json::to_string(meta).map_err(|e| invalid(path, e.to_string()))?;
    let data = vars.data().lock().map_err(|_| invalid(path, "the weights are poisoned by a panicked thread"))?;
    let tensors: Vec<(String, candle_core::Tensor)> = data.iter().map(|(k, v)| (k.clone(), v.as_tensor().clone())).collect();
    drop(data);
    let bytes = safetensors::tensor::serialize(tensors, Some(HashMap::from([(KEY.to_string(), json)]))).map_err(|e| invalid(path, e.to_string()))?;
    crate::data::files::write_atomic(path, &bytes).map_err(|e| invalid(path, e.to_string()))
}

/// Every weight finite (a checkpoint with a NaN or an infinity drives nonsense).
pub fn check_finite(vars: &VarMap) -> Result<(), String> {
    let data = vars.data().lock().map_err(|_| "the weights are poisoned by a panicked thread".to_string())?;
    for (name, var) in data.iter() {
        let values =
            var.as_tensor().flatten_all().and_then(|t| t.to_dtype(DType::F32)).and_then(|t| t.to_vec1::<f32>()).map_err(|e| format!("weight {name}: {e}"))?;
        if let Some(bad) = values.iter().find(|v| !v.is_finite()) {
            return Err(format!("the weight {name} holds {bad}"));
        }
    }
    Ok(())
}

/// The metadata a checkpoint must have to be driven with: the codec's classes in its order, and a
/// usable sensor normalisation.
fn check_meta(path: &Path, meta: &CheckpointMeta) -> Result<(), CheckpointError> {
    if meta.classes != CheckpointMeta::classes() {
        return Err(invalid(
            path,
            format!(
                "its classes are {:?}, but this Pitlane's action codec is {:?}: the outputs would mean other actions",
                meta.classes,
                CheckpointMeta::classes()
            ),
        ));
    }
    let n = &meta.normalisation;
    if n.mean.iter().any(|v| !v.is_finite()) || n.std.iter().any(|v| !(v.is_finite() && *v > 0.0)) {
        return Err(invalid(path, format!("its sensor normalisation is unusable (mean {:?}, std {:?}: every std must be a positive number)", n.mean, n.std)));
    }
    Ok(())
}

/// Reads only the metadata of a checkpoint.
pub fn read_meta(path: &Path) -> Result<(CheckpointMeta, Vec<u8>), CheckpointError> {
    let bytes = std::fs::read(path).map_err(|error| CheckpointError::Io { path: path.display().to_string(), error })?;
    let (_, header) = safetensors::SafeTensors::read_metadata(&bytes).map_err(|e| invalid(path, format!("not a safetensors file ({e})")))?;
    let json =
        header.metadata().as_ref().and_then(|m| m.get(KEY)).ok_or_else(|| invalid(path, "has no Pitlane metadata: it was not written by `pitlane train`"))?;
    let meta: CheckpointMeta = serde_json::from_str(json).map_err(|e| invalid(path, format!("its Pitlane metadata is unreadable ({e})")))?;
    if meta.format != FORMAT {
        return Err(invalid(path, format!("is a {:?} checkpoint; this Pitlane reads {FORMAT:?}", meta.format)));
    }
    check_meta(path, &meta)?;
    Ok((meta, bytes))
}

/// The net of a checkpoint, with its weights in a `VarMap` (so training can resume). With
/// `expected`, a checkpoint of another architecture or input is refused.
pub fn load(path: &Path, expected: Option<NetSpec>) -> Result<(Net, VarMap, CheckpointMeta), CheckpointError> {
    let (meta, bytes) = read_meta(path)?;
    if let Some(want) = expected
        && want != meta.spec
    {
        return Err(invalid(path, format!("holds {:?} but {:?} was asked for", meta.spec, want)));
    }
    let vars = VarMap::new();
    let net = Net::new(meta.spec, VarBuilder::from_varmap(&vars, DType::F32, &Device::Cpu)).map_err(|e| invalid(path, e.to_string()))?;
    let stored = candle_core::safetensors::load_buffer(&bytes, &Device::Cpu).map_err(|e| invalid(path, format!("unreadable weights ({e})")))?;
    let data = vars.data().lock().map_err(|_| invalid(path, "poisoned weights"))?;
    for (name, var) in data.iter() {
        let tensor = stored.get(name).ok_or_else(|| invalid(path, format!("lacks the weight {name} of a {:?} net", meta.spec.arch)))?;
        var.set(tensor).map_err(|e| invalid(path, format!("weight {name}: {e}")))?;
    }
    drop(data);
    check_finite(&vars).map_err(|what| invalid(path, format!("{what}: the checkpoint is damaged or training diverged")))?;
    Ok((net, vars, meta))
}
