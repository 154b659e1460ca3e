//! A trained policy as a driver, with a person who can take over at any moment.
//!
//! Every step the policy sees the observation and the 7 sensors, and its most probable class
//! becomes the action through the codec (`ActionClass::action`). When a person is attached
//! (the window, a gamepad, a key script), any manual input overrides the policy for as long as
//! it lasts; those frames are recorded as `intervention = true` with source `human` — the labels
//! DAgger learns from. In [`Split::SteerOnly`] the policy steers and the person works gas and
//! brake (steering input still takes over completely).

use super::teleop::Teleop;
use super::{Control, Decision, Driver, Source, View};
use crate::learn::policy::Policy;
use serde::{Deserialize, Serialize};
use std::sync::Arc;

/// Who controls what while the autopilot drives.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Split {
    /// The policy drives; any input of the person takes over.
    #[default]
    Full,
    /// The policy steers, the person controls gas and brake.
    SteerOnly,
}

pub struct Autopilot {
    policy: Arc<Policy>,
    person: Option<Teleop>,
    pub split: Split,
    last: Option<Decision>,
    intervening: bool,
}

impl Autopilot {
    /// The policy alone (headless evaluation).
    pub fn new(policy: Arc<Policy>) -> Autopilot {
        Autopilot { policy, person: None, split: Split::Full, last: None, intervening: false }
    }

    /// The policy with a person beside it who may take over.
    pub fn with_person(policy: Arc<Policy>, person: Teleop, split: Split) -> Autopilot {
        Autopilot { policy, person: Some(person), split, last: None, intervening: false }
    }
}

impl Driver for Autopilot {
    fn source(&self) -> Source {
        Source::Autopilot
    }

    fn reset(&mut self) {
        if let Some(person) = &mut self.person {
            person.reset();
        }
        self.last = None;
        self.intervening = false;
    }

    fn act(&mut self, view: &View<'_>, dt: f64) -> anyhow::Result<[f64; 3]> {
        let decision = self.policy.decide(view.obs, view.sensors)?;
        self.last = Some(decision);
        let model = decision.class.action();
        self.intervening = false;
        let Some(person) = &mut self.person else {
            return Ok(model);
        };
        let (raw, assisted) = person.command(dt);
        let steers = raw.steer != 0.0;
        let pedals = raw.gas > 0.0 || raw.brake > 0.0;
        Ok(match self.split {
            Split::Full if steers || pedals => {
                self.intervening = true;
                assisted
            }
            Split::SteerOnly if steers => {
                self.intervening = true;
                assisted
            }
            Split::SteerOnly => [model[0], assisted[1], assisted[2]],
            Split::Full => model,
        })
    }

    fn take_controls(&mut self) -> Vec<Control> {
        self.person.as_mut().map(|p| p.take_controls()).unwrap_or_default()
    }

    fn decision(&self) -> Option<Decision> {
        self.last
    }

    fn assists_mut(&mut self) -> Option<&mut super::assists::Assists> {
        self.person.as_mut().map(|p| &mut p.assists)
    }

    fn intervening(&self) -> bool {
        self.intervening
    }

    fn settings(&self) -> serde_json::Value {
        let meta = &self.policy.meta;
        serde_json::json!({
            "model": self.policy.path.display().to_string(),
            "spec": meta.spec,
            "dataset_fingerprint": meta.dataset_fingerprint,
            "split": self.split,
            "assists": self.person.as_ref().map(|p| p.assists.settings),
        })
    }
}
