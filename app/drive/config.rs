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
//! crashes = "ask"          # a recorded episode that leaves the playfield: ask, keep, discard
//! [expert]                 # the scripted expert's tuning (drive::expert::ExpertConfig)
//! lateral_accel = 180.0
//! class_gas_hold = 0.12    # with the 7 classes: wheel error (rad) left uncorrected while gassing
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
    /// What becomes of a recorded episode that ends by leaving the playfield (the window asks by
    /// default; headless recording keeps it).
    pub crashes: crate::drive::session::Crashes,
}

impl Default for RecordSettings {
    fn default() -> Self {
        RecordSettings { erase_seconds: 3.0, crashes: crate::drive::session::Crashes::Ask }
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
        config.validate().map_err(|err| anyhow::anyhow!("config {} is invalid: {err}", path.display()))?;
        Ok((config, Some(path)))
    }

    /// Every numeric setting finite and within its range ([`check_setting`]), naming the key.
    pub fn validate(&self) -> Result<(), SettingError> {
        fn walk(prefix: &str, value: &serde_json::Value, out: &mut Vec<(String, Option<f64>)>) {
            match value {
                serde_json::Value::Object(map) => {
                    for (k, v) in map {
                        walk(&if prefix.is_empty() { k.clone() } else { format!("{prefix}.{k}") }, v, out);
                    }
                }
                // serde_json writes a NaN or an infinity as null.
                serde_json::Value::Null => out.push((prefix.to_string(), None)),
                serde_json::Value::Number(n) => out.push((prefix.to_string(), n.as_f64())),
                _ => {}
            }
        }
        let mut numbers = Vec::new();
        // Plain numbers and booleans: serialising them cannot fail.
        walk("", &serde_json::to_value(self).unwrap_or_default(), &mut numbers);
        for (key, value) in numbers {
            check_setting(&key, value.unwrap_or(f64::NAN))?;
        }
        Ok(())
    }
}

/// Where a numeric setting may lie: `min..=max`, `min` itself excluded where `open_min`.
struct Range {
    min: f64,
    open_min: bool,
    max: f64,
    what: &'static str,
}

const fn range(min: f64, open_min: bool, max: f64, what: &'static str) -> Range {
    Range { min, open_min, max, what }
}

/// Every numeric setting's range, by its key in `pitlane.toml`; the flags that override a
/// setting are checked against the same entry.
const RANGES: [(&str, Range); 17] = [
    ("assists.brake_boost.gain", range(0.0, true, 100.0, "a brake multiplier")),
    ("assists.gas_cut.steer_threshold", range(0.0, false, 1.0, "a steering magnitude")),
    ("assists.steering.rate", range(0.0, true, 1000.0, "full steering ranges per second")),
    ("assists.steering.return_rate", range(0.0, true, 1000.0, "full steering ranges per second")),
    ("assists.throttle.rate", range(0.0, true, 1000.0, "gas per second")),
    ("gamepad.deadzone", range(0.0, false, 0.99, "a stick deflection")),
    ("record.erase_seconds", range(0.0, false, 20.0, "seconds (an episode is at most 20 s)")),
    ("expert.lookahead_base", range(0.0, true, 1000.0, "metres")),
    ("expert.lookahead_per_speed", range(0.0, false, 100.0, "seconds")),
    ("expert.steer_gain", range(0.0, true, 1000.0, "a gain")),
    ("expert.lateral_accel", range(0.0, true, 10_000.0, "m/s²")),
    ("expert.brake_decel", range(0.0, true, 10_000.0, "m/s²")),
    ("expert.max_speed", range(0.0, true, 1000.0, "m/s")),
    ("expert.brake_margin", range(0.0, false, 1000.0, "m/s")),
    ("expert.brake", range(0.0, false, 1.0, "a brake command")),
    ("expert.gas_cut_steer", range(0.0, false, 1.0, "a steering magnitude")),
    ("expert.class_gas_hold", range(0.0, false, 0.8, "radians of wheel angle")),
];

/// A numeric setting out of its range.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum SettingError {
    #[error("{key} = {value}: must be a finite number")]
    NotFinite { key: String, value: f64 },
    #[error("{key} = {value}: must be within {range} ({what})")]
    OutOfRange { key: String, value: f64, range: String, what: &'static str },
}

/// Checks one numeric setting, by its `pitlane.toml` key, whether it came from the file or a flag.
pub fn check_setting(key: &str, value: f64) -> Result<(), SettingError> {
    if !value.is_finite() {
        return Err(SettingError::NotFinite { key: key.into(), value });
    }
    let Some((_, r)) = RANGES.iter().find(|(k, _)| *k == key) else { return Ok(()) };
    let low = if r.open_min { value <= r.min } else { value < r.min };
    if low || value > r.max {
        let open = if r.open_min { "(" } else { "[" };
        return Err(SettingError::OutOfRange { key: key.into(), value, range: format!("{open}{}, {}]", r.min, r.max), what: r.what });
    }
    Ok(())
}
