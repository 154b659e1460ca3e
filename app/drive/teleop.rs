//! A person at the wheel: keyboard state and gamepads (gilrs) become a [`RawCommand`] and episode
//! [`Control`]s; [`Teleop`] passes the command through the [`Assists`] and drives.
//!
//! Keyboard: arrows or WASD drive (digital: the assists ramp them), Enter saves the episode,
//! Backspace discards it, R re-records it, E erases the last seconds, Space pauses, Tab (M in
//! the window, where Tab moves the focus) switches mode, C starts or stops recording. The window
//! feeds key events; headless runs and tests replay a key script.
//!
//! Gamepad: left stick (with a deadzone) or d-pad steers, right trigger is gas, left trigger is
//! brake; South (A) saves, East (B) discards, North (Y) re-records, West (X) erases the last
//! seconds, Start pauses, Select switches mode, the right bumper (RB) starts or stops recording.
//! Pads may come and go: the pad that last moved while the driving pad was idle drives, and
//! pulling the driving pad pauses the session.

use super::assists::{AssistSettings, Assists, RawCommand};
use super::{Control, Driver, Source, View};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Keys Pitlane listens to.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Key {
    Left,
    Right,
    Up,
    Down,
    Save,
    Discard,
    ReRecord,
    Erase,
    Pause,
    Mode,
    Record,
}

/// One key's bindings: what it does, its names in key scripts, the keyboard keys that press it
/// (by their names in the window toolkit, egui), and the gamepad button.
pub struct Binding {
    pub key: Key,
    pub what: &'static str,
    /// Lower case; the first is the one help and error messages show.
    pub script_names: &'static [&'static str],
    /// egui's `Key::name`s; the first is what a replayed key script presses.
    pub keyboard: &'static [&'static str],
    pub pad: &'static str,
}

const fn bind(key: Key, what: &'static str, script_names: &'static [&'static str], keyboard: &'static [&'static str], pad: &'static str) -> Binding {
    Binding { key, what, script_names, keyboard, pad }
}

/// The one key map: key scripts, the window's keyboard, replayed scripts and the help overlay
/// are all read from it. (Not Tab in the window: egui moves the keyboard focus with it; key
/// scripts still know it as `tab`.)
pub const BINDINGS: [Binding; 11] = [
    bind(Key::Left, "steer left", &["left", "a"], &["Left", "A"], "left stick or d-pad"),
    bind(Key::Right, "steer right", &["right", "d"], &["Right", "D"], "left stick or d-pad"),
    bind(Key::Up, "gas", &["up", "w"], &["Up", "W"], "RT"),
    bind(Key::Down, "brake", &["down", "s"], &["Down", "S"], "LT"),
    bind(Key::Record, "start / stop recording", &["c"], &["C"], "RB"),
    bind(Key::Save, "save the episode", &["enter", "return"], &["Enter"], "A (South)"),
    bind(Key::Discard, "discard the episode", &["backspace"], &["Backspace"], "B (East)"),
    bind(Key::ReRecord, "re-record (same seed)", &["r"], &["R"], "Y (North)"),
    bind(Key::Erase, "erase the last seconds", &["e"], &["E"], "X (West)"),
    bind(Key::Pause, "pause / resume", &["space"], &["Space"], "Start"),
    bind(Key::Mode, "next mode", &["m", "tab"], &["M"], "Select"),
];

impl Key {
    /// The key of a name as written in key scripts: arrows and WASD drive.
    pub fn parse(name: &str) -> Option<Key> {
        let name = name.to_ascii_lowercase();
        BINDINGS.iter().find(|b| b.script_names.contains(&name.as_str())).map(|b| b.key)
    }

    pub fn binding(self) -> &'static Binding {
        // Every key has its row (a test checks).
        BINDINGS.iter().find(|b| b.key == self).unwrap_or(&BINDINGS[0])
    }
}

/// Every name a key script knows, for error messages.
pub fn script_key_names() -> String {
    BINDINGS.iter().flat_map(|b| b.script_names.iter().copied()).collect::<Vec<_>>().join(" ")
}

/// Which driving keys are held, and the controls pressed since last asked.
#[derive(Clone, Debug)]
pub struct Keyboard {
    held: [bool; 4],
    controls: Vec<Control>,
    /// What the erase key drops.
    pub erase_seconds: f64,
}

impl Keyboard {
    pub fn new(erase_seconds: f64) -> Keyboard {
        Keyboard { held: [false; 4], controls: Vec::new(), erase_seconds }
    }

    pub fn key(&mut self, key: Key, pressed: bool) {
        let drive = match key {
            Key::Left => Some(0),
            Key::Right => Some(1),
            Key::Up => Some(2),
            Key::Down => Some(3),
            _ => None,
        };
        if let Some(i) = drive {
            self.held[i] = pressed;
            return;
        }
        if !pressed {
            return;
        }
        self.controls.push(match key {
            Key::Save => Control::Save,
            Key::Discard => Control::Discard,
            Key::ReRecord => Control::ReRecord,
            Key::Erase => Control::EraseLast(self.erase_seconds),
            Key::Pause => Control::TogglePause,
            Key::Record => Control::ToggleRecording,
            _ => Control::NextMode,
        });
    }

    /// Left and right together cancel out.
    pub fn command(&self) -> RawCommand {
        let [left, right, up, down] = self.held.map(|h| if h { 1.0 } else { 0.0 });
        RawCommand { steer: right - left, gas: up, brake: down }
    }

    pub fn take_controls(&mut self) -> Vec<Control> {
        std::mem::take(&mut self.controls)
    }

    /// Queues a control as if its key was pressed (the window's buttons).
    pub fn push(&mut self, control: Control) {
        self.controls.push(control);
    }

    /// Releases every driving key (the window lost focus: no key-up will come).
    pub fn release_all(&mut self) {
        self.held = [false; 4];
    }
}

/// Gamepad settings (`[gamepad]` in `pitlane.toml`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GamepadSettings {
    /// Stick deflection below this reads as centred; above it the range is rescaled to [0, 1].
    pub deadzone: f64,
}

impl Default for GamepadSettings {
    fn default() -> Self {
        GamepadSettings { deadzone: 0.12 }
    }
}

/// A pad's input, as gilrs reports it (tests build these directly).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum PadInput {
    Connected,
    Disconnected,
    /// Left stick x in [−1, 1].
    StickX(f64),
    DpadLeft(bool),
    DpadRight(bool),
    /// Trigger value in [0, 1].
    Gas(f64),
    Brake(f64),
    Button(PadButton),
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PadButton {
    South,
    East,
    North,
    West,
    Start,
    Select,
    RightBumper,
}

#[derive(Clone, Copy, Debug, Default)]
struct PadState {
    stick: f64,
    dpad_left: bool,
    dpad_right: bool,
    gas: f64,
    brake: f64,
}

impl PadState {
    fn command(&self, deadzone: f64) -> RawCommand {
        let dpad = f64::from(u8::from(self.dpad_right)) - f64::from(u8::from(self.dpad_left));
        let stick = if self.stick.abs() <= deadzone { 0.0 } else { (self.stick.abs() - deadzone) / (1.0 - deadzone).max(1e-9) * self.stick.signum() };
        let steer = if dpad != 0.0 { dpad } else { stick.clamp(-1.0, 1.0) };
        RawCommand { steer, gas: self.gas.clamp(0.0, 1.0), brake: self.brake.clamp(0.0, 1.0) }
    }
}

/// Every connected pad and which one drives.
#[derive(Clone, Debug)]
pub struct Gamepads {
    pub settings: GamepadSettings,
    pads: BTreeMap<usize, PadState>,
    active: Option<usize>,
    controls: Vec<Control>,
    erase_seconds: f64,
}

impl Gamepads {
    pub fn new(settings: GamepadSettings, erase_seconds: f64) -> Gamepads {
        Gamepads { settings, pads: BTreeMap::new(), active: None, controls: Vec::new(), erase_seconds }
    }

    /// The pads gilrs already sees, registered as connected.
    pub fn from_gilrs(gilrs: &gilrs::Gilrs, settings: GamepadSettings, erase_seconds: f64) -> Gamepads {
        let mut pads = Gamepads::new(settings, erase_seconds);
        for (id, _) in gilrs.gamepads() {
            pads.input(usize::from(id), PadInput::Connected);
        }
        pads
    }

    pub fn connected(&self) -> usize {
        self.pads.len()
    }

    /// The pad that drives, if any.
    pub fn active(&self) -> Option<usize> {
        self.active
    }

    pub fn input(&mut self, pad: usize, input: PadInput) {
        if input == PadInput::Disconnected {
            self.pads.remove(&pad);
            if self.active == Some(pad) {
                self.active = None;
                self.controls.push(Control::Pause);
            }
            return;
        }
        let state = self.pads.entry(pad).or_default();
        match input {
            PadInput::Connected | PadInput::Disconnected => return,
            PadInput::StickX(v) => state.stick = v,
            PadInput::DpadLeft(on) => state.dpad_left = on,
            PadInput::DpadRight(on) => state.dpad_right = on,
            PadInput::Gas(v) => state.gas = v,
            PadInput::Brake(v) => state.brake = v,
            PadInput::Button(button) => {
                self.controls.push(match button {
                    PadButton::South => Control::Save,
                    PadButton::East => Control::Discard,
                    PadButton::North => Control::ReRecord,
                    PadButton::West => Control::EraseLast(self.erase_seconds),
                    PadButton::Start => Control::TogglePause,
                    PadButton::Select => Control::NextMode,
                    PadButton::RightBumper => Control::ToggleRecording,
                });
            }
        }
        let moved = state.command(self.settings.deadzone) != RawCommand::default();
        let active_idle = self.active.is_none_or(|a| self.pad_command(a) == RawCommand::default());
        if moved && active_idle {
            self.active = Some(pad);
        }
    }

    fn pad_command(&self, pad: usize) -> RawCommand {
        self.pads.get(&pad).map_or_else(RawCommand::default, |s| s.command(self.settings.deadzone))
    }

    pub fn command(&self) -> RawCommand {
        self.active.map_or_else(RawCommand::default, |a| self.pad_command(a))
    }

    pub fn take_controls(&mut self) -> Vec<Control> {
        std::mem::take(&mut self.controls)
    }

    /// Feeds every event gilrs has queued.
    pub fn poll(&mut self, gilrs: &mut gilrs::Gilrs) {
        while let Some(gilrs::Event { id, event, .. }) = gilrs.next_event() {
            if let Some(input) = pad_input(event) {
                self.input(usize::from(id), input);
            }
        }
    }
}

/// What pressing gilrs' button `b` means to Pitlane. (gilrs calls the bumpers `LeftTrigger` and
/// `RightTrigger`, the analog triggers `…Trigger2`.)
pub fn pressed_button(b: gilrs::Button) -> Option<PadInput> {
    use gilrs::Button;
    match b {
        Button::South => Some(PadInput::Button(PadButton::South)),
        Button::East => Some(PadInput::Button(PadButton::East)),
        Button::North => Some(PadInput::Button(PadButton::North)),
        Button::West => Some(PadInput::Button(PadButton::West)),
        Button::Start => Some(PadInput::Button(PadButton::Start)),
        Button::Select => Some(PadInput::Button(PadButton::Select)),
        Button::RightTrigger => Some(PadInput::Button(PadButton::RightBumper)),
        Button::DPadLeft => Some(PadInput::DpadLeft(true)),
        Button::DPadRight => Some(PadInput::DpadRight(true)),
        _ => None,
    }
}

/// gilrs' event in Pitlane's terms (`None` for what Pitlane ignores).
pub fn pad_input(event: gilrs::EventType) -> Option<PadInput> {
    use gilrs::{Axis, Button, EventType};
    match event {
        EventType::Connected => Some(PadInput::Connected),
        EventType::Disconnected => Some(PadInput::Disconnected),
        EventType::AxisChanged(Axis::LeftStickX, v, _) => Some(PadInput::StickX(f64::from(v))),
        EventType::ButtonChanged(Button::RightTrigger2, v, _) => Some(PadInput::Gas(f64::from(v))),
        EventType::ButtonChanged(Button::LeftTrigger2, v, _) => Some(PadInput::Brake(f64::from(v))),
        EventType::ButtonPressed(b, _) => pressed_button(b),
        EventType::ButtonReleased(Button::DPadLeft, _) => Some(PadInput::DpadLeft(false)),
        EventType::ButtonReleased(Button::DPadRight, _) => Some(PadInput::DpadRight(false)),
        _ => None,
    }
}

/// The window's controls: the keyboard and every gamepad, read together. A held driving key
/// wins over the pad; controls come from both.
pub struct Cockpit {
    pub keyboard: Keyboard,
    pub pads: Gamepads,
    /// gilrs, or why gamepads cannot be read.
    gilrs: Result<gilrs::Gilrs, String>,
}

impl Cockpit {
    pub fn new(settings: GamepadSettings, erase_seconds: f64) -> Cockpit {
        let gilrs = gilrs::Gilrs::new().map_err(|err| format!("cannot read gamepads ({err}); check that /dev/input is readable"));
        let pads = match &gilrs {
            Ok(gilrs) => Gamepads::from_gilrs(gilrs, settings, erase_seconds),
            Err(_) => Gamepads::new(settings, erase_seconds),
        };
        Cockpit { keyboard: Keyboard::new(erase_seconds), pads, gilrs }
    }

    /// What the erase key and pad button drop from the open episode.
    pub fn set_erase_seconds(&mut self, seconds: f64) {
        self.keyboard.erase_seconds = seconds;
        self.pads.erase_seconds = seconds;
    }

    /// One line for the window: how many pads, which one drives, or why there are none.
    pub fn gamepad_status(&self) -> String {
        match (&self.gilrs, self.pads.connected(), self.pads.active()) {
            (Err(why), _, _) => why.clone(),
            (Ok(_), 0, _) => "no gamepad connected".to_string(),
            (Ok(_), n, Some(active)) => format!("{n} gamepad(s); pad {active} drives"),
            (Ok(_), n, None) => format!("{n} gamepad(s); move a stick or trigger to drive"),
        }
    }

    /// The controls pressed since the last call, without driving (for a driver that has no
    /// person at the wheel, such as the scripted expert).
    pub fn take_controls(&mut self) -> Vec<Control> {
        self.poll().1
    }

    fn poll(&mut self) -> (RawCommand, Vec<Control>) {
        if let Ok(gilrs) = &mut self.gilrs {
            self.pads.poll(gilrs);
        }
        let keys = self.keyboard.command();
        let command = if keys != RawCommand::default() { keys } else { self.pads.command() };
        let mut controls = self.keyboard.take_controls();
        controls.extend(self.pads.take_controls());
        (command, controls)
    }
}

/// Where a person's input comes from.
pub enum Input {
    /// The window's keyboard and gamepads (shared with the window, which feeds the keys).
    Cockpit(std::rc::Rc<std::cell::RefCell<Cockpit>>),
    /// A key script replayed step by step (headless keyboard driving, tests).
    KeyScript { keyboard: Keyboard, script: KeyScript, step: u64 },
    /// Gamepads through gilrs (boxed: gilrs' state is ten times the other inputs').
    Gamepad { gilrs: Box<gilrs::Gilrs>, pads: Gamepads },
}

impl Input {
    /// Opens gilrs; an error says why no gamepad can be read.
    pub fn gamepad(settings: GamepadSettings, erase_seconds: f64) -> anyhow::Result<Input> {
        let gilrs = gilrs::Gilrs::new()
            .map_err(|err| anyhow::anyhow!("cannot read gamepads ({err}); check that /dev/input is readable, or drive with --driver keyboard"))?;
        let pads = Gamepads::from_gilrs(&gilrs, settings, erase_seconds);
        Ok(Input::Gamepad { gilrs: Box::new(gilrs), pads })
    }

    /// Controls pressed since the last poll, without stepping a key script (a paused session
    /// still has to hear "resume").
    fn controls(&mut self) -> Vec<Control> {
        match self {
            Input::Cockpit(cockpit) => cockpit.borrow_mut().take_controls(),
            Input::KeyScript { .. } => Vec::new(),
            Input::Gamepad { gilrs, pads } => {
                pads.poll(gilrs);
                pads.take_controls()
            }
        }
    }

    fn poll(&mut self) -> (RawCommand, Vec<Control>) {
        match self {
            Input::Cockpit(cockpit) => cockpit.borrow_mut().poll(),
            Input::KeyScript { keyboard, script, step } => {
                for &(key, pressed) in script.at(*step) {
                    keyboard.key(key, pressed);
                }
                *step += 1;
                (keyboard.command(), keyboard.take_controls())
            }
            Input::Gamepad { gilrs, pads } => {
                pads.poll(gilrs);
                (pads.command(), pads.take_controls())
            }
        }
    }
}

/// Key events by env step: lines `STEP +KEY` (press) or `STEP -KEY` (release); `#` comments.
#[derive(Clone, Debug, Default)]
pub struct KeyScript {
    events: BTreeMap<u64, Vec<(Key, bool)>>,
}

impl KeyScript {
    /// Reads and parses the key script file at `path`; errors name the file.
    pub fn load(path: &std::path::Path) -> anyhow::Result<KeyScript> {
        use anyhow::Context;
        let text = std::fs::read_to_string(path).with_context(|| format!("cannot read the key script {}", path.display()))?;
        KeyScript::parse(&text).with_context(|| format!("in {}", path.display()))
    }

    pub fn parse(text: &str) -> anyhow::Result<KeyScript> {
        let mut events: BTreeMap<u64, Vec<(Key, bool)>> = BTreeMap::new();
        for (n, line) in text.lines().enumerate() {
            let line = line.split('#').next().unwrap_or("").trim();
            if line.is_empty() {
                continue;
            }
            let bad = || anyhow::anyhow!("key script line {}: {line:?} is not `STEP +KEY` or `STEP -KEY` (keys: {})", n + 1, script_key_names());
            let (step, event) = line.split_once(char::is_whitespace).ok_or_else(bad)?;
            let step: u64 = step.parse().map_err(|_| bad())?;
            let event = event.trim();
            let (pressed, name) = match event.split_at_checked(1) {
                Some(("+", name)) => (true, name),
                Some(("-", name)) => (false, name),
                _ => return Err(bad()),
            };
            let key = Key::parse(name).ok_or_else(bad)?;
            events.entry(step).or_default().push((key, pressed));
        }
        Ok(KeyScript { events })
    }

    /// The key events of `step`: `(key, pressed)`.
    pub fn at(&self, step: u64) -> &[(Key, bool)] {
        self.events.get(&step).map_or(&[], Vec::as_slice)
    }
}

/// A person driving through the assists.
pub struct Teleop {
    pub input: Input,
    pub assists: Assists,
    pending: Vec<Control>,
}

impl Teleop {
    pub fn new(input: Input, assists: AssistSettings) -> Teleop {
        Teleop { input, assists: Assists::new(assists), pending: Vec::new() }
    }

    /// Reads the input once: the person's raw command and the action the assists make of it
    /// (controls are queued for `take_controls`).
    pub fn command(&mut self, dt: f64) -> (RawCommand, [f64; 3]) {
        let (command, controls) = self.input.poll();
        self.pending.extend(controls);
        (command, self.assists.apply(command, dt))
    }
}

impl Driver for Teleop {
    fn source(&self) -> Source {
        Source::Human
    }

    fn reset(&mut self) {
        self.assists.reset();
    }

    fn act(&mut self, _view: &View<'_>, dt: f64) -> anyhow::Result<[f64; 3]> {
        Ok(self.command(dt).1)
    }

    fn take_controls(&mut self) -> Vec<Control> {
        let mut controls = std::mem::take(&mut self.pending);
        controls.extend(self.input.controls());
        controls
    }

    fn settings(&self) -> serde_json::Value {
        serde_json::json!({ "assists": self.assists.settings })
    }

    fn assists_mut(&mut self) -> Option<&mut Assists> {
        Some(&mut self.assists)
    }
}
