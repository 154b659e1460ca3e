//! The window app (DESIGN §2 `ui`): eframe on its wgpu backend over the same drive loop as the
//! headless commands. The window only adds input and views: the [`App`] holds a
//! [`crate::drive::session::Session`] and draws what it holds.
//!
//! Modes: manual driving with the assists and recording controls, the autopilot with take-over,
//! the scripted expert, and review of recorded episodes. The same [`App`] runs offscreen
//! ([`run_headless`], `pitlane run --headless`) and under `egui_kittest` in the tests.

pub mod action;
pub mod app;
pub mod bench;
pub mod dataset;
pub mod panels;
pub mod plugboard;
pub mod review;
pub mod world_view;

pub use action::UiAction;
pub use app::{App, Clock, Options};
pub use panels::RerunPanel;

use anyhow::Context;
use std::path::Path;

/// What the window is doing.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mode {
    /// A person drives (keyboard, gamepad) through the assists.
    Manual,
    /// The trained policy drives; any input of the person takes over.
    Autopilot,
    /// The scripted, track-reading expert drives.
    Expert,
    /// A recorded episode, frame by frame.
    Review,
}

impl Mode {
    pub const ALL: [Mode; 4] = [Mode::Manual, Mode::Autopilot, Mode::Expert, Mode::Review];

    pub fn name(self) -> &'static str {
        match self {
            Mode::Manual => "Manual",
            Mode::Autopilot => "Autopilot",
            Mode::Expert => "Expert",
            Mode::Review => "Review",
        }
    }

    /// M / pad Select cycles through the modes in this order.
    fn next(self) -> Mode {
        let i = Mode::ALL.iter().position(|&m| m == self).unwrap_or(0);
        Mode::ALL[(i + 1) % Mode::ALL.len()]
    }
}

/// A message at the bottom of the window.
#[derive(Clone, Debug, PartialEq)]
pub struct Notice {
    pub text: String,
    pub error: bool,
}

/// The window's size at start, in points.
pub const WINDOW_SIZE: [f32; 2] = [1600.0, 950.0];

/// The smallest size the layout is made for: below it the top bar says panels may be cut.
pub const LAYOUT_MIN: [f32; 2] = [1280.0, 720.0];

/// The window cannot be made smaller than this.
pub const WINDOW_MIN: [f32; 2] = [960.0, 600.0];

/// Whether there is a display to open a window on.
pub fn has_display() -> bool {
    ["DISPLAY", "WAYLAND_DISPLAY"].iter().any(|v| std::env::var_os(v).is_some_and(|s| !s.is_empty()))
}

/// Opens the window and runs until it is closed.
pub fn run_window(options: Options) -> anyhow::Result<()> {
    if !has_display() {
        anyhow::bail!(
            "there is no display to open the window on (neither DISPLAY nor WAYLAND_DISPLAY is set).\n\
             Without one, use the headless commands: `pitlane run --headless --driver autopilot --frames 300 --screenshot window.png` \
             renders the window offscreen, `pitlane record` records, `pitlane eval` evaluates; or start a virtual display: `xvfb-run -a pitlane run`"
        );
    }
    let app = App::new(options)?;
    let native = eframe::NativeOptions {
        viewport: egui::ViewportBuilder::default().with_inner_size(WINDOW_SIZE).with_min_inner_size(WINDOW_MIN).with_title("Pitlane"),
        renderer: eframe::Renderer::Wgpu,
        ..Default::default()
    };
    eframe::run_native("pitlane", native, Box::new(|_cc| Ok(Box::new(app)))).map_err(|err| anyhow::anyhow!("the window could not run: {err}"))
}

/// The window without a display: `app` under `egui_kittest`, rendered with wgpu (a software
/// adapter such as lavapipe where there is no GPU).
pub fn harness<'a>(app: App, size: [f32; 2]) -> egui_kittest::Harness<'a, App> {
    egui_kittest::Harness::builder().with_size(size).wgpu().build_ui_state(|ui, app: &mut App| app.ui(ui), app)
}

/// What an offscreen run did.
#[derive(Clone, Debug, serde::Serialize)]
pub struct HeadlessReport {
    pub frames: u32,
    pub mode: String,
    pub episodes_saved: usize,
    pub screenshot: Option<std::path::PathBuf>,
    pub notices: Vec<String>,
}

/// Runs the window offscreen for `frames` frames, one 50 Hz step each, pressing the keys of
/// `keys` (a key script: its steps are frames) as key events, and writes a screenshot of the
/// whole window.
pub fn run_headless(
    mut options: Options,
    frames: u32,
    keys: Option<&crate::drive::teleop::KeyScript>,
    screenshot: Option<&Path>,
    size: [f32; 2],
) -> anyhow::Result<HeadlessReport> {
    options.clock = Clock::Fixed(1);
    options.wait_for_input = false;
    let app = App::new(options)?;
    let saved_before = app.dataset.episodes.len();
    let mut harness = harness(app, size);
    for frame in 0..frames {
        for &(key, pressed) in keys.map_or(&[][..], |k| k.at(u64::from(frame))) {
            let event = egui::Event::Key { key: app::egui_key(key), physical_key: None, pressed, repeat: false, modifiers: egui::Modifiers::NONE };
            harness.input_mut().events.push(event);
        }
        harness.step();
    }
    if let Some(path) = screenshot {
        let image = harness
            .render()
            .map_err(|err| anyhow::anyhow!("cannot render the window offscreen: {err} (a Vulkan driver is needed; on Debian install mesa-vulkan-drivers)"))?;
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
        }
        image.save(path).with_context(|| format!("cannot write the screenshot {}", path.display()))?;
    }
    // As when the window closes: an open recording is saved and the recorder's thread finishes.
    let app = harness.state_mut();
    app.close();
    Ok(HeadlessReport {
        frames,
        mode: app.mode.name().to_string(),
        episodes_saved: app.dataset.episodes.len() - saved_before,
        screenshot: screenshot.map(Path::to_path_buf),
        notices: app.notices.iter().map(|n| n.text.clone()).collect(),
    })
}
