//! Pictures of the world: the draw list (`scene`), the pygame ports (`pygame`, `smoothscale`)
//! and the CPU renderers of the observation (`raster`).

pub mod pygame;
pub mod raster;
pub mod scene;
pub mod smoothscale;

use crate::sim::consts::{STATE_H, STATE_W};
use crate::sim::env::{Env, EnvConfig, NoObservation, Observer};

/// How the env renders its observation.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ObsMode {
    /// Gymnasium's 1000x800 pygame pipeline, byte for byte.
    Exact,
    /// Drawn straight at 96x96 with anti-aliasing (≈ the reference, much faster).
    #[default]
    Fast,
    /// No observation (all black): physics and rewards only.
    Off,
}

impl ObsMode {
    pub const ALL: [ObsMode; 3] = [ObsMode::Exact, ObsMode::Fast, ObsMode::Off];

    /// The name on the command line, in settings files (serde) and in Python's `obs_mode=`.
    pub fn name(self) -> &'static str {
        match self {
            ObsMode::Exact => "exact",
            ObsMode::Fast => "fast",
            ObsMode::Off => "off",
        }
    }

    /// The mode called `name`, if one is.
    pub fn from_name(name: &str) -> Option<ObsMode> {
        ObsMode::ALL.into_iter().find(|m| m.name() == name)
    }
}

pub fn observer(mode: ObsMode) -> Box<dyn Observer> {
    match mode {
        ObsMode::Exact => Box::new(raster::ExactRenderer::default()),
        ObsMode::Fast => Box::new(raster::FastRenderer::new(STATE_W, STATE_H)),
        ObsMode::Off => Box::new(NoObservation),
    }
}

/// An env whose observations are rendered in `mode`.
pub fn new_env(config: EnvConfig, mode: ObsMode) -> Env {
    Env::new(config, observer(mode))
}
