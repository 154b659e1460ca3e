//! A trained policy as a driver, with a person who can take over at any moment, and (with
//! [`Autopilot::with_recovery`]) a second policy and a memory for after the person hands the car
//! back ([`super::rejoin`]).
//!
//! Every step the policy sees the observation and the 7 sensors, and its most probable class
//! becomes the action through the codec (`ActionClass::action`). When a person is attached
//! (the window, a gamepad, a key script), any manual input overrides the policy for as long as
//! it lasts; those frames are recorded as `intervention = true` with source `human` — the labels
//! DAgger learns from. In [`Split::SteerOnly`] the policy steers and the person works gas and
//! brake (steering input still takes over completely).

use super::rejoin::{Mode, Rejoin};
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
    /// The recovery model and the memory (course, odometry, path) that drive after a hand-back
    /// (`None`: the lap model drives then too).
    rejoin: Option<Rejoin>,
    person: Option<Teleop>,
    pub split: Split,
    last: Option<Decision>,
    intervening: bool,
    /// The last step's action was a person's (this autopilot's own, or one beside it who
    /// told it through [`Driver::overridden`]).
    held: bool,
    /// Who drove the last step.
    mode: Mode,
}

impl Autopilot {
    /// The policy alone (headless evaluation).
    pub fn new(policy: Arc<Policy>) -> Autopilot {
        Autopilot { policy, rejoin: None, person: None, split: Split::Full, last: None, intervening: false, held: false, mode: Mode::Lap }
    }

    /// The policy with a person beside it who may take over.
    pub fn with_person(policy: Arc<Policy>, person: Teleop, split: Split) -> Autopilot {
        Autopilot { person: Some(person), split, ..Autopilot::new(policy) }
    }

    /// After a hand-back `recovery` drives, until the car is back on the road (`drive::rejoin`).
    pub fn with_recovery(mut self, recovery: Option<Arc<Policy>>) -> Autopilot {
        self.rejoin = recovery.map(Rejoin::new);
        self
    }

    /// Who drives the next step, and what it decided.
    fn model(&mut self, view: &View<'_>, dt: f64) -> anyhow::Result<(Decision, [f64; 3])> {
        let mode = match &mut self.rejoin {
            Some(rejoin) => rejoin.mode(view, dt, self.held),
            None => Mode::Lap,
        };
        self.mode = mode;
        let decide = |policy: &Policy| -> anyhow::Result<(Decision, [f64; 3])> {
            let decision = policy.decide(view.obs, view.sensors)?;
            Ok((decision, decision.class.action()))
        };
        match (mode, &self.rejoin) {
            (Mode::Recover, Some(rejoin)) => decide(&rejoin.policy),
            // Beside a steering autopilot the person works the pedals: a turn round's or a
            // pull-away's gas and brake would never reach the car, so the recovery model steers
            // instead. Heading back is steering, and stays.
            (Mode::TurnRound(_) | Mode::PullAway(_), Some(rejoin)) if self.split == Split::SteerOnly => decide(&rejoin.policy),
            (Mode::TurnRound(action) | Mode::PullAway(action) | Mode::Homing(action), Some(rejoin)) => rejoin.scripted(view, action),
            _ => decide(&self.policy),
        }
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
        if let Some(rejoin) = &mut self.rejoin {
            rejoin.reset();
        }
        self.last = None;
        self.intervening = false;
        self.held = false;
        self.mode = Mode::Lap;
    }

    fn act(&mut self, view: &View<'_>, dt: f64) -> anyhow::Result<[f64; 3]> {
        let (decision, model) = self.model(view, dt)?;
        self.last = Some(decision);
        self.intervening = false;
        self.held = false;
        let Some(person) = &mut self.person else {
            return Ok(model);
        };
        let (raw, assisted) = person.command(dt);
        let steers = raw.steer != 0.0;
        let pedals = raw.gas > 0.0 || raw.brake > 0.0;
        // Gas and brake of a person beside a steering autopilot are not a take-over.
        self.held = steers || pedals && self.split == Split::Full;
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

    fn activity(&self) -> Option<&'static str> {
        match self.mode {
            Mode::TurnRound(_) | Mode::PullAway(_) if self.split == Split::SteerOnly => Some("the recovery model steers: the car is off the road or slow"),
            Mode::Lap => None,
            Mode::Recover => Some("the recovery model drives: the car is off the road or slow"),
            Mode::TurnRound(_) => Some("turning round: the car points back the way it came"),
            Mode::Homing(_) => Some("heading back: too little road in sight, the car drives towards the road it drove before"),
            Mode::PullAway(_) => Some("pulling away: the recovery model left the car standing"),
            Mode::Circling => Some("the lap model drives again: the recovery model went round in circles on the grass"),
        }
    }

    fn overridden(&mut self, by_person: bool) {
        self.held |= by_person;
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
            "recovery_model": self.rejoin.as_ref().map(|r| r.policy.path.display().to_string()),
            "split": self.split,
            "assists": self.person.as_ref().map(|p| p.assists.settings),
        })
    }
}
