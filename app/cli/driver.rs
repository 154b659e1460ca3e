//! Who drives `record` and `eval`: the driver flags, the assist flags, and the drivers they make.

use crate::drive::Driver;
use crate::drive::assists::AssistSettings;
use crate::drive::autopilot::{Autopilot, Split};
use crate::drive::config::Config;
use crate::drive::expert::{ClassExpert, Expert};
use crate::drive::teleop::{Input, KeyScript, Teleop};
use crate::learn::policy::{load_policy, load_recovery_policy};
use anyhow::bail;
use std::path::Path;

/// Who drives a recording or an evaluation.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum DriverKind {
    /// The scripted, track-reading expert.
    Expert,
    /// The scripted expert driving with the 7 action classes only (what a cloned policy can
    /// do; DAgger's labeller).
    ExpertClasses,
    /// A person on the keyboard (headless: replays `--keys`).
    Keyboard,
    /// A person with a gamepad (gilrs).
    Gamepad,
    /// A trained policy (`--model`, default the bundled one); a person may take over with
    /// `--keys` or `--takeover gamepad`.
    Autopilot,
}

impl DriverKind {
    pub fn name(self) -> &'static str {
        match self {
            DriverKind::Expert => "expert",
            DriverKind::ExpertClasses => "expert-classes",
            DriverKind::Keyboard => "keyboard",
            DriverKind::Gamepad => "gamepad",
            DriverKind::Autopilot => "autopilot",
        }
    }
}

/// Assist flags that override `pitlane.toml`.
#[derive(Clone, Debug, Default, clap::Args)]
pub struct AssistFlags {
    /// Switch every assist off (raw input reaches the car).
    #[arg(long)]
    pub no_assists: bool,
    /// Brake boost gain (brake × gain, clamped to 1).
    #[arg(long)]
    pub brake_gain: Option<f64>,
    /// Cut gas while |steer| is above this.
    #[arg(long)]
    pub gas_cut_threshold: Option<f64>,
    /// Steering speed towards the input, full range per second.
    #[arg(long)]
    pub steer_rate: Option<f64>,
    /// Throttle rise per second.
    #[arg(long)]
    pub throttle_rate: Option<f64>,
}

impl AssistFlags {
    pub fn apply(&self, mut a: AssistSettings) -> anyhow::Result<AssistSettings> {
        let flags = [
            ("--brake-gain", "assists.brake_boost.gain", self.brake_gain),
            ("--gas-cut-threshold", "assists.gas_cut.steer_threshold", self.gas_cut_threshold),
            ("--steer-rate", "assists.steering.rate", self.steer_rate),
            ("--throttle-rate", "assists.throttle.rate", self.throttle_rate),
        ];
        for (flag, key, value) in flags {
            if let Some(v) = value {
                crate::drive::config::check_setting(key, v).map_err(|err| anyhow::anyhow!("{flag} {v}: {err}"))?;
            }
        }
        if self.no_assists {
            a.brake_boost.enabled = false;
            a.gas_cut.enabled = false;
            a.steering.enabled = false;
            a.throttle.enabled = false;
        }
        if let Some(v) = self.brake_gain {
            a.brake_boost = crate::drive::assists::BrakeBoost { enabled: true, gain: v };
        }
        if let Some(v) = self.gas_cut_threshold {
            a.gas_cut = crate::drive::assists::GasCut { enabled: true, steer_threshold: v };
        }
        if let Some(v) = self.steer_rate {
            a.steering.enabled = true;
            a.steering.rate = v;
        }
        if let Some(v) = self.throttle_rate {
            a.throttle = crate::drive::assists::ThrottleRate { enabled: true, rate: v };
        }
        Ok(a)
    }
}

pub(super) fn key_script_teleop(keys: &Path, config: &Config, assists: AssistSettings) -> anyhow::Result<Teleop> {
    let script = KeyScript::load(keys)?;
    let input = Input::KeyScript { keyboard: crate::drive::teleop::Keyboard::new(config.record.erase_seconds), script, step: 0 };
    Ok(Teleop::new(input, assists))
}

pub(super) fn make_driver(
    kind: DriverKind,
    config: &Config,
    assists: AssistSettings,
    keys: Option<&Path>,
    model: Option<&Path>,
    recovery: Option<&Path>,
    split: Split,
) -> anyhow::Result<Box<dyn Driver>> {
    if model.is_some() && kind != DriverKind::Autopilot {
        bail!("--model is for --driver autopilot");
    }
    if recovery.is_some() && kind != DriverKind::Autopilot {
        bail!("--recovery-model is for --driver autopilot");
    }
    Ok(match kind {
        DriverKind::Autopilot => {
            let policy = std::sync::Arc::new(load_policy(model)?);
            // Only the person of --keys can hand back.
            let recovery = load_recovery_policy(recovery, keys.is_some())?;
            match keys {
                // The key script is the person beside the autopilot: its keys take over.
                Some(keys) => Box::new(Autopilot::with_person(policy, key_script_teleop(keys, config, assists)?, split).with_recovery(recovery)),
                None => Box::new(Autopilot::new(policy).with_recovery(recovery)),
            }
        }
        DriverKind::Expert => Box::new(Expert::new(config.expert)),
        DriverKind::ExpertClasses => Box::new(ClassExpert(Expert::new(config.expert))),
        DriverKind::Keyboard => {
            let Some(keys) = keys else {
                bail!(
                    "--driver keyboard needs key-up events, which a terminal cannot give: pass --keys FILE (a key script, see docs/recording.md) or drive in the window app"
                );
            };
            Box::new(key_script_teleop(keys, config, assists)?)
        }
        DriverKind::Gamepad => {
            let input = Input::gamepad(config.gamepad, config.record.erase_seconds)?;
            if let Input::Gamepad { pads, .. } = &input
                && pads.connected() == 0
            {
                eprintln!("no gamepad is connected yet: plug one in (pads are picked up while recording)");
            }
            eprintln!(
                "gamepad: left stick/d-pad steer, RT gas, LT brake; A save, B discard, Y re-record, X erase last seconds, Start pause/resume. Ctrl-C stops: the open episode stays in the journal."
            );
            eprintln!("paused: press Start to drive");
            Box::new(Teleop::new(input, assists))
        }
    })
}
