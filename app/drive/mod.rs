//! Who drives, and the one loop they drive in (DESIGN §1).
//!
//! A [`Driver`] turns what it may see into an action. Teleop (a person, through
//! [`assists`]) and the autopilot see only the observation and the sensors; the scripted
//! [`expert`] is privileged: it reads the track, and says so through [`Driver::privileged`].

pub mod assists;
pub mod autopilot;
pub mod config;
pub mod dagger;
pub mod eval;
pub mod expert;
pub mod record;
pub mod rejoin;
pub mod session;
pub mod takeover;
pub mod teleop;

pub use crate::learn::policy::Decision;
use crate::sim::env::World;
use serde::{Deserialize, Serialize};

/// Who produced a frame's action (the per-frame `source` of a dataset).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Source {
    Human = 0,
    Expert = 1,
    Autopilot = 2,
}

impl Source {
    pub const NAMES: [&'static str; 3] = ["human", "expert", "autopilot"];

    pub fn name(self) -> &'static str {
        Source::NAMES[self as usize]
    }
}

/// What a driver is shown before each step.
pub struct View<'a> {
    /// The observation the env returned last (96x96 RGB, row 0 at the top).
    pub obs: &'a [u8],
    /// The 7 sensors of that step.
    pub sensors: &'a crate::sim::Sensors,
    /// The whole world, for privileged drivers only (`None` for the others).
    pub world: Option<&'a World>,
}

impl<'a> View<'a> {
    /// The world, for a privileged driver; an error if the drive loop did not hand it over.
    pub fn privileged_world(&self) -> anyhow::Result<&'a World> {
        self.world.ok_or_else(|| anyhow::anyhow!("a privileged driver was not handed the world: its `privileged()` must be true"))
    }
}

/// Episode controls a driver can ask for (buttons, keys, a script).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Control {
    /// End the episode now and keep it.
    Save,
    /// End the episode now and throw it away.
    Discard,
    /// Throw the episode away and drive the same seed again.
    ReRecord,
    /// Drop the last seconds of the open episode from the recording (the car is not rewound:
    /// the frames of a mistake leave the dataset, driving goes on from here).
    EraseLast(f64),
    /// Pause or resume the simulation.
    TogglePause,
    /// Pause (the driving gamepad was pulled).
    Pause,
    /// Switch to the next driving mode (the window decides what that is).
    NextMode,
    /// Start or stop recording into the dataset (the window's recording switch).
    ToggleRecording,
}

pub trait Driver {
    fn source(&self) -> Source;

    /// A privileged driver is handed the world in its [`View`].
    fn privileged(&self) -> bool {
        false
    }

    /// A new episode starts (forget per-episode state).
    fn reset(&mut self) {}

    /// The seed of the episode that starts, told after [`Driver::reset`]: a driver whose
    /// randomness follows the episode (a scripted take-over) draws from it.
    fn episode_seed(&mut self, _seed: u64) {}

    /// The action `[steer, gas, brake]` for the next step; `dt` is the simulated time it covers.
    fn act(&mut self, view: &View<'_>, dt: f64) -> anyhow::Result<[f64; 3]>;

    /// What a policy decided on the last step (class probabilities), for sinks to show.
    fn decision(&self) -> Option<Decision> {
        None
    }

    /// What drove the last step, in words for the window, where the driver has more than one way
    /// to drive (the autopilot after a hand-back: its recovery model, a turn round).
    fn activity(&self) -> Option<&'static str> {
        None
    }

    /// The last action came from a person overriding the autopilot (an intervention frame).
    fn intervening(&self) -> bool {
        false
    }

    /// Told after each [`Driver::act`] by a driver wrapped round this one (a scripted person):
    /// whether the action it returned was replaced by a person's.
    fn overridden(&mut self, _by_person: bool) {}

    /// The class a teacher gave the last step when it is not the class of the action taken
    /// (DAgger: the learner drives, the expert labels). `None`: the action's own class.
    fn label(&self) -> Option<crate::data::codec::ActionClass> {
        None
    }

    /// Episode controls asked for since the last call.
    fn take_controls(&mut self) -> Vec<Control> {
        Vec::new()
    }

    /// The assists between a person and the car, for a driver with a person at the wheel (the
    /// window changes their settings while driving).
    fn assists_mut(&mut self) -> Option<&mut assists::Assists> {
        None
    }

    /// Settings worth keeping in a dataset's episode metadata (assists, tuning), as JSON.
    fn settings(&self) -> serde_json::Value {
        serde_json::Value::Null
    }
}

impl Driver for expert::Expert {
    fn source(&self) -> Source {
        Source::Expert
    }

    fn privileged(&self) -> bool {
        true
    }

    fn reset(&mut self) {
        expert::Expert::reset(self);
    }

    fn act(&mut self, view: &View<'_>, _dt: f64) -> anyhow::Result<[f64; 3]> {
        Ok(expert::Expert::act(self, view.privileged_world()?))
    }

    fn settings(&self) -> serde_json::Value {
        serde_json::to_value(self.config).unwrap_or_default()
    }
}
