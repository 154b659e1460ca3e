//! `pitlane.toml`: the settings of the assists, gamepads, the scripted expert and recording.
//! Every key is optional; a missing file means the documented defaults.
//!
//! ```toml
//! [assists.brake_boost]
//! enabled = true
//! gain = 1.25              # brake × gain, clamped to 1
//! [assists.gas_cut]
//! enabled = true
//! steer_threshold = 0.4    # no gas while |steer| is above this
//! [assists.steering]
//! enabled = true
//! rate = 3.0               # steer change per second towards the input
//! return_rate = 6.0        # … and back to the centre
//! [assists.throttle]
//! enabled = true
//! rate = 4.0               # gas rise per second
//! [gamepad]
//! deadzone = 0.12
//! [record]
//! erase_seconds = 3.0      # what the erase key/button drops
//! [expert]                 # the scripted expert's tuning (drive::expert::ExpertConfig)
//! lateral_accel = 180.0
//! ```

use super::assists::AssistSettings;
use super::expert::ExpertConfig;
use super::teleop::GamepadSettings;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The file looked for in the working directory when no `--config` is given.
pub const DEFAULT_CONFIG: &str = "pitlane.toml";

#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Config {
    pub assists: AssistSettings,
    pub gamepad: GamepadSettings,
    pub expert: ExpertConfig,
    pub record: RecordSettings,
}

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RecordSettings {
    /// Seconds the erase key (E, pad West) drops from the open episode.
    pub erase_seconds: f64,
}

impl Default for RecordSettings {
    fn default() -> Self {
        RecordSettings { erase_seconds: 3.0 }
    }
}

impl Config {
    pub fn parse(text: &str) -> Result<Config, toml::de::Error> {
        toml::from_str(text)
    }

    /// `path`, or `pitlane.toml` in the working directory if it exists, or the defaults.
    /// Returns the file that was read.
    pub fn load(path: Option<&Path>) -> anyhow::Result<(Config, Option<PathBuf>)> {
        let path = match path {
            Some(p) => p.to_path_buf(),
            None if Path::new(DEFAULT_CONFIG).exists() => PathBuf::from(DEFAULT_CONFIG),
            None => return Ok((Config::default(), None)),
        };
        let text = std::fs::read_to_string(&path).map_err(|err| anyhow::anyhow!("cannot read the config {}: {err}", path.display()))?;
        let config = Config::parse(&text).map_err(|err| anyhow::anyhow!("config {} is invalid: {err}", path.display()))?;
        Ok((config, Some(path)))
    }
}
