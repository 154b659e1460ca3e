//! The paper's driving assists, applied between a person's input and the env: stronger brakes,
//! gas cut while turning, and rate-limited steering and throttle (keyboard keys are all-or-
//! nothing; ramping them makes the car drivable). Each assist can be switched off and tuned in
//! `pitlane.toml` (see `docs/recording.md`); the settings in force are stored with every episode.

use serde::{Deserialize, Serialize};

/// All assists; `Default` is what a person gets without a config file.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AssistSettings {
    pub brake_boost: BrakeBoost,
    pub gas_cut: GasCut,
    pub steering: SteeringRate,
    pub throttle: ThrottleRate,
}

/// Brake strength is multiplied by `gain` (clamped to 1). At 0.9 and above CarRacing locks the
/// wheels, which stops hardest but cannot steer.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BrakeBoost {
    pub enabled: bool,
    pub gain: f64,
}

impl Default for BrakeBoost {
    fn default() -> Self {
        BrakeBoost { enabled: true, gain: 1.25 }
    }
}

/// No gas while `|steer|` is above `steer_threshold`: the rear-wheel-drive car spins out when
/// it accelerates through a turn.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GasCut {
    pub enabled: bool,
    pub steer_threshold: f64,
}

impl Default for GasCut {
    fn default() -> Self {
        GasCut { enabled: true, steer_threshold: 0.4 }
    }
}

/// Steering moves towards the input at `rate` (full range per second) and back to the centre at
/// `return_rate` when the input is released.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SteeringRate {
    pub enabled: bool,
    pub rate: f64,
    pub return_rate: f64,
}

impl Default for SteeringRate {
    fn default() -> Self {
        SteeringRate { enabled: true, rate: 3.0, return_rate: 6.0 }
    }
}

/// Gas rises at `rate` per second; releasing it is immediate.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ThrottleRate {
    pub enabled: bool,
    pub rate: f64,
}

impl Default for ThrottleRate {
    fn default() -> Self {
        ThrottleRate { enabled: true, rate: 4.0 }
    }
}

/// A raw command of a person: steer in [−1, 1] (negative left), gas and brake in [0, 1].
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RawCommand {
    pub steer: f64,
    pub gas: f64,
    pub brake: f64,
}

/// The assists with the state their rates need.
#[derive(Clone, Debug)]
pub struct Assists {
    pub settings: AssistSettings,
    steer: f64,
    gas: f64,
}

impl Assists {
    pub fn new(settings: AssistSettings) -> Assists {
        Assists { settings, steer: 0.0, gas: 0.0 }
    }

    pub fn reset(&mut self) {
        self.steer = 0.0;
        self.gas = 0.0;
    }

    /// The action `[steer, gas, brake]` for `raw` held over `dt` seconds.
    pub fn apply(&mut self, raw: RawCommand, dt: f64) -> [f64; 3] {
        let s = &self.settings;
        let target_steer = raw.steer.clamp(-1.0, 1.0);
        self.steer = if s.steering.enabled {
            // Releasing (towards 0) or reversing uses the return rate until the centre.
            let returning = target_steer.abs() < self.steer.abs() || target_steer * self.steer < 0.0;
            let rate = if returning { s.steering.return_rate } else { s.steering.rate };
            approach(self.steer, target_steer, rate * dt)
        } else {
            target_steer
        };

        let target_gas = raw.gas.clamp(0.0, 1.0);
        self.gas = if s.throttle.enabled && target_gas > self.gas { approach(self.gas, target_gas, s.throttle.rate * dt) } else { target_gas };
        let mut gas = self.gas;
        if s.gas_cut.enabled && self.steer.abs() > s.gas_cut.steer_threshold {
            gas = 0.0;
        }

        let mut brake = raw.brake.clamp(0.0, 1.0);
        if s.brake_boost.enabled {
            brake = (brake * s.brake_boost.gain).clamp(0.0, 1.0);
        }
        [self.steer, gas, brake]
    }
}

/// `from` moved towards `to` by at most `step`.
fn approach(from: f64, to: f64, step: f64) -> f64 {
    if (to - from).abs() <= step { to } else { from + step.copysign(to - from) }
}
