//! What the person can ask of the window. Panels draw from what they are shown and from their
//! own state (a text being typed, a checkpoint list), and return what was asked for; keys and the
//! drive loop's requests become the same actions. [`crate::ui::App::apply`] carries each out. The
//! enum is closed: it is the whole list of what the window's controls can do.

use super::Mode;
use crate::drive::Control;
use crate::drive::autopilot::Split;
use crate::telemetry::RerunTarget;
use std::path::PathBuf;

#[derive(Clone, Debug, PartialEq)]
pub enum UiAction {
    SetMode(Mode),
    TogglePause,
    /// One step while paused.
    StepOnce,
    /// A new episode on this seed (`None`: the next one).
    NewEpisode(Option<u64>),
    ToggleRecording,
    /// An episode control for the drive loop: save, discard, re-record, erase.
    Episode(Control),
    /// What becomes of a recorded episode that leaves the playfield (from now on; `Discard`
    /// also answers a question open now).
    SetCrashes(crate::drive::session::Crashes),
    /// Seconds the erase control drops.
    SetEraseSeconds(f64),
    ToggleHelp,
    LoadModel(PathBuf),
    SetSplit(Split),
    StartRerun(RerunTarget),
    StopRerun,
    /// Record into this dataset of the recordings folder.
    OpenDataset(String),
    /// Review this episode of the dataset.
    Review(i64),
    /// Delete this episode of the dataset (confirmed in the list).
    DeleteEpisode(i64),
    /// A field held something that is not a value: why, shown as an error.
    Invalid(String),
}
