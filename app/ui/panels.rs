//! The window's panels: the top bar (mode, pause/step/reset, recording), the left panel (assists,
//! autopilot, Rerun, gamepad), the driving view (world, observation, HUD, minimap), the
//! notices and the help overlay. Each panel is a struct holding only its own state, drawn from a
//! view of the window it is handed, and returns the [`UiAction`] the person asked for, if any
//! (the dataset panel and review live in their own modules).

use super::action::UiAction;
use super::plugboard::Live;
use super::world_view::{self, WorldView};
use super::{Mode, Notice};
use crate::data::codec::ActionClass;
use crate::drive::Control;
use crate::drive::assists::AssistSettings;
use crate::drive::autopilot::Split;
use crate::sim::consts::{STATE_H, STATE_W};
use crate::telemetry::RerunTarget;
use egui::{Color32, RichText, Ui};
use std::path::{Path, PathBuf};

const RECORDING: Color32 = Color32::from_rgb(220, 50, 50);

/// What the top bar shows of the window.
pub struct TopBarView {
    pub mode: Mode,
    pub paused: bool,
    /// Recording is on (from the start line of each episode).
    pub armed: bool,
    /// Seconds recorded of the open episode, while recording.
    pub recorded: Option<f64>,
    pub erase_seconds: f64,
    /// Median frame time, ms.
    pub frame_ms: Option<f64>,
    /// Simulated seconds per wall-clock second while driving (`None`: not measured, or a fixed
    /// number of steps per frame, as offscreen).
    pub real_time: Option<f64>,
    /// The window is smaller than the layout is made for.
    pub small: bool,
}

/// Below this share of real time the top bar warns that the simulation is behind.
pub const BEHIND: f64 = 0.98;

/// Mode, pause/step/new episode, the seed field, recording controls, help.
#[derive(Default)]
pub struct TopBar {
    /// The seed being typed.
    pub seed_text: String,
}

impl TopBar {
    pub fn ui(&mut self, ui: &mut Ui, view: &TopBarView) -> Option<UiAction> {
        let mut action = None;
        egui::Panel::top("top").show(ui, |ui| {
            ui.horizontal_wrapped(|ui| {
                for mode in Mode::ALL {
                    if ui.selectable_label(view.mode == mode, mode.name()).clicked() && view.mode != mode {
                        action = Some(UiAction::SetMode(mode));
                    }
                }
                ui.separator();
                if ui.button(if view.paused { "resume" } else { "pause" }).on_hover_text("Space").clicked() {
                    action = Some(UiAction::TogglePause);
                }
                if ui.add_enabled(view.paused, egui::Button::new("step")).on_hover_text(". (while paused)").clicked() {
                    action = Some(UiAction::StepOnce);
                }
                if ui.button("new seed").on_hover_text("N").clicked() {
                    action = Some(UiAction::NewEpisode(None));
                }
                let label = ui.label("seed");
                let field = ui.add(egui::TextEdit::singleline(&mut self.seed_text).desired_width(90.0).hint_text("0, 1, …")).labelled_by(label.id);
                // A seed is a whole number: anything else typed is dropped as it is typed.
                self.seed_text.retain(|c| c.is_ascii_digit());
                let enter = field.lost_focus() && ui.input(|i| i.key_pressed(egui::Key::Enter));
                if ui.button("go").on_hover_text("Enter in the seed field").clicked() || enter {
                    action = Some(match self.seed_text.parse::<u64>() {
                        Ok(seed) => UiAction::NewEpisode(Some(seed)),
                        Err(_) if self.seed_text.is_empty() => UiAction::Invalid("type a seed (a whole number) first".into()),
                        Err(_) => UiAction::Invalid(format!("{} is too large for a seed: the largest is {}", self.seed_text, u64::MAX)),
                    });
                }
                ui.separator();
                action = recording_controls(ui, view).or(action.take());
                ui.separator();
                if ui.button("help").on_hover_text("F1").clicked() {
                    action = Some(UiAction::ToggleHelp);
                }
                pace(ui, view);
                if view.small {
                    let [w, h] = super::LAYOUT_MIN;
                    ui.label(RichText::new(format!("the window is below {w}x{h}: some panels are cut")).color(RECORDING));
                }
            });
        });
        action
    }
}

/// Frame time, and whether the simulation keeps real time.
fn pace(ui: &mut Ui, view: &TopBarView) {
    let Some(ms) = view.frame_ms else { return };
    let fps = format!("{ms:.0} ms/frame ({:.0} fps)", 1e3 / ms.max(1e-3));
    let hover = "The simulation runs 50 steps per wall-clock second whatever the frame rate: a slow frame draws fewer pictures, never slower driving.";
    match view.real_time {
        Some(r) if r < BEHIND => {
            ui.label(RichText::new(format!("{fps} · BEHIND real time: {:.0}%", 100.0 * r)).color(RECORDING).strong()).on_hover_text(
                "The steps themselves are slower than real time here (or the window stalled): the simulation skips ahead rather than run in slow motion. A smaller window, or --render fast, helps.",
            );
        }
        Some(r) => {
            ui.label(format!("{fps} · real time {:.0}%", 100.0 * r)).on_hover_text(hover);
        }
        None => {
            ui.label(fps).on_hover_text(hover);
        }
    }
}

fn recording_controls(ui: &mut Ui, view: &TopBarView) -> Option<UiAction> {
    let mut action = None;
    let label = if view.armed { RichText::new("stop recording").color(RECORDING) } else { RichText::new("record") };
    if ui.button(label).on_hover_text("C / pad RB: record into the dataset from the start line").clicked() {
        action = Some(UiAction::ToggleRecording);
    }
    ui.add_enabled_ui(view.mode != Mode::Review, |ui| {
        action = episode_buttons(
            ui,
            &[
                ("save", "Enter / pad A", Control::Save),
                ("discard", "Backspace / pad B", Control::Discard),
                ("re-record", "R / pad Y: the same seed again", Control::ReRecord),
                ("erase last", "E / pad X: drop the last seconds from the recording", Control::EraseLast(view.erase_seconds)),
            ],
        )
        .or(action.take());
        let mut seconds = view.erase_seconds;
        if ui.add(egui::DragValue::new(&mut seconds).range(0.5..=30.0).speed(0.1).suffix(" s")).on_hover_text("seconds the erase key drops").changed() {
            action = Some(UiAction::SetEraseSeconds(seconds));
        }
    });
    if let Some(seconds) = view.recorded {
        ui.label(RichText::new(format!("REC {seconds:.1} s")).color(RECORDING).strong());
    }
    action
}

/// A row of buttons, each sending an episode control (its key and pad button in its tooltip).
fn episode_buttons(ui: &mut Ui, buttons: &[(&str, &str, Control)]) -> Option<UiAction> {
    let mut action = None;
    for &(label, keys, control) in buttons {
        if ui.button(label).on_hover_text(keys).clicked() {
            action = Some(UiAction::Episode(control));
        }
    }
    action
}

/// The question a recorded episode that left the playfield waits on: keep, discard, drive the
/// seed again (with the keys and pad buttons that answer it too), or always discard.
pub fn crash_question(ctx: &egui::Context, score: f64, frames: u32) -> Option<UiAction> {
    let mut action = None;
    egui::Window::new("The car left the playfield").collapsible(false).resizable(false).anchor(egui::Align2::CENTER_CENTER, [0.0, 0.0]).show(ctx, |ui| {
        ui.label(format!(
            "{frames} frames recorded ({:.1} s), score {score:.1}. Keep this episode in the dataset?",
            f64::from(frames) * crate::sim::consts::DT
        ));
        ui.horizontal(|ui| {
            action = episode_buttons(
                ui,
                &[
                    ("keep it", "Enter / pad A", Control::Save),
                    ("discard it", "Backspace / pad B", Control::Discard),
                    ("drive it again", "R / pad Y: the same seed, recorded from the line", Control::ReRecord),
                ],
            );
        });
        if ui.button("always discard episodes that leave the playfield").on_hover_text("[record] crashes = \"discard\" in pitlane.toml does the same").clicked()
        {
            action = Some(UiAction::SetCrashes(crate::drive::session::Crashes::Discard));
        }
    });
    action
}

/// The last messages, at the bottom of the window.
pub fn notices(ui: &mut Ui, notices: &[Notice]) {
    egui::Panel::bottom("notices").show(ui, |ui| {
        let shown = notices.len().saturating_sub(3);
        for notice in &notices[shown..] {
            let text = RichText::new(&notice.text);
            ui.label(if notice.error { text.color(Color32::from_rgb(240, 90, 90)) } else { text });
        }
        if notices.is_empty() {
            ui.label("Drive with the arrows or WASD; C records, M switches mode, F1 lists every key.");
        }
    });
}

/// What the left panel shows of the window.
pub struct LeftView<'a> {
    pub mode: Mode,
    pub split: Split,
    pub live: &'a Live,
    pub gamepad: String,
    pub streaming: bool,
    /// Where to look for checkpoints beside the bundled models.
    pub recordings: &'a Path,
    /// Seconds the autopilot has gone without reaching a new tile, when it is stuck.
    pub stuck: Option<f64>,
}

/// The left panel: the autopilot (in its mode), the assists, the gamepad, Rerun.
pub struct LeftPanel {
    pub autopilot: AutopilotPanel,
    pub rerun: RerunPanel,
}

impl LeftPanel {
    /// `assists` are edited in place: they act at once.
    pub fn ui(&mut self, ui: &mut Ui, view: &LeftView, assists: &mut AssistSettings) -> Option<UiAction> {
        let mut action = None;
        egui::Panel::left("controls").resizable(true).default_size(250.0).min_size(200.0).show(ui, |ui| {
            egui::ScrollArea::vertical().show(ui, |ui| {
                if view.mode == Mode::Autopilot {
                    action = self.autopilot.ui(ui, view);
                    ui.separator();
                }
                // Under the autopilot the assists only serve a take-over: folded away at first,
                // so the panel fits.
                let autopilot = view.mode == Mode::Autopilot;
                egui::CollapsingHeader::new(RichText::new("Assists").heading())
                    .id_salt(("assists", autopilot))
                    .default_open(!autopilot)
                    .show(ui, |ui| assists_ui(ui, assists));
                ui.separator();
                ui.heading("Gamepad");
                ui.label(&view.gamepad);
                ui.separator();
                action = self.rerun.ui(ui, view.streaming).or(action.take());
            });
        });
        action
    }
}

/// The setting for recorded episodes that leave the playfield.
pub fn crashes_ui(ui: &mut Ui, now: crate::drive::session::Crashes) -> Option<UiAction> {
    use crate::drive::session::Crashes;
    let mut chosen = now;
    ui.horizontal_wrapped(|ui| {
        ui.label("a recorded episode leaving the playfield:");
        for (crashes, name) in [(Crashes::Ask, "ask"), (Crashes::Keep, "keep"), (Crashes::Discard, "discard")] {
            ui.radio_value(&mut chosen, crashes, name);
        }
    })
    .response
    .on_hover_text("what becomes of a recorded episode that ends by leaving the playfield ([record] crashes in pitlane.toml)");
    (chosen != now).then_some(UiAction::SetCrashes(chosen))
}

fn assists_ui(ui: &mut Ui, a: &mut AssistSettings) {
    ui.label("for the person at the wheel; they act at once");
    ui.checkbox(&mut a.brake_boost.enabled, "stronger brakes");
    ui.add_enabled(a.brake_boost.enabled, egui::Slider::new(&mut a.brake_boost.gain, 1.0..=3.0).text("brake ×"));
    ui.checkbox(&mut a.gas_cut.enabled, "gas cut while turning");
    ui.add_enabled(a.gas_cut.enabled, egui::Slider::new(&mut a.gas_cut.steer_threshold, 0.0..=1.0).text("above |steer|"));
    ui.checkbox(&mut a.steering.enabled, "steering rate");
    ui.add_enabled(a.steering.enabled, egui::Slider::new(&mut a.steering.rate, 0.5..=20.0).logarithmic(true).text("steer /s"));
    ui.add_enabled(a.steering.enabled, egui::Slider::new(&mut a.steering.return_rate, 0.5..=20.0).logarithmic(true).text("return /s"));
    ui.checkbox(&mut a.throttle.enabled, "throttle rate");
    ui.add_enabled(a.throttle.enabled, egui::Slider::new(&mut a.throttle.rate, 0.5..=20.0).logarithmic(true).text("gas /s"));
}

/// The autopilot's checkpoint (typed or picked), the split, and what the model decides.
pub struct AutopilotPanel {
    /// The checkpoint path being typed.
    pub model_path: String,
    /// Checkpoints found in `assets/models` and the recordings folder.
    pub checkpoints: Vec<PathBuf>,
}

impl AutopilotPanel {
    pub fn new(model_path: &Path, recordings: &Path) -> AutopilotPanel {
        AutopilotPanel { model_path: model_path.display().to_string(), checkpoints: find_checkpoints(recordings) }
    }

    fn ui(&mut self, ui: &mut Ui, view: &LeftView) -> Option<UiAction> {
        let mut action = None;
        ui.heading("Autopilot");
        // A path is long: the field takes the panel's width, and its tooltip the whole path.
        let path = self.model_path.clone();
        ui.add(egui::TextEdit::singleline(&mut self.model_path).desired_width(ui.available_width()).hint_text("checkpoint .safetensors")).on_hover_text(path);
        if ui.button("load").clicked() {
            action = Some(UiAction::LoadModel(PathBuf::from(self.model_path.trim())));
        }
        egui::ComboBox::from_label("checkpoints").selected_text(format!("{} found", self.checkpoints.len())).show_ui(ui, |ui| {
            for path in &self.checkpoints {
                if ui.selectable_label(path.display().to_string() == self.model_path, path.display().to_string()).clicked() {
                    action = Some(UiAction::LoadModel(path.clone()));
                }
            }
        });
        if let Some(UiAction::LoadModel(path)) = &action {
            self.model_path = path.display().to_string();
        }
        if ui.small_button("rescan").on_hover_text("look for .safetensors in assets/models and the recordings folder").clicked() {
            self.checkpoints = find_checkpoints(view.recordings);
        }
        let mut split = view.split;
        ui.radio_value(&mut split, Split::Full, "model drives (any input takes over)");
        ui.radio_value(&mut split, Split::SteerOnly, "model steers, person works gas/brake");
        if split != view.split {
            action = Some(UiAction::SetSplit(split));
        }
        let live = view.live;
        let Some(decision) = live.decision else {
            ui.label("waiting for the first step");
            return action;
        };
        let chosen = decision.class;
        let colour = |c: ActionClass| if c == chosen { Color32::from_rgb(240, 160, 40) } else { Color32::from_rgb(90, 140, 220) };
        super::dataset::class_chart(ui, "policy_probs", "class probabilities", decision.probs.map(f64::from), colour, 130.0, 1.0);
        let confidence = decision.confidence();
        ui.label(RichText::new(format!("chose {} ({:.0}%)", decision.class, 100.0 * confidence)).strong());
        let sure = RichText::new(format!("confidence {:.0}%{}", 100.0 * confidence, if confidence < LOW_CONFIDENCE { ": unsure" } else { "" }));
        ui.label(if confidence < LOW_CONFIDENCE { sure.color(RECORDING) } else { sure })
            .on_hover_text("the probability of the class chosen; the action chart under the world view plots it over the last 10 s");
        if let Some(activity) = live.activity {
            ui.label(RichText::new(activity).color(Color32::from_rgb(230, 200, 80)));
        }
        action_bars(ui, live.action);
        if live.intervention {
            ui.label(RichText::new("the person is driving (intervention frames)").color(RECORDING));
        }
        if let Some(line) = hand_back_line(live) {
            ui.label(line);
        }
        if let Some(seconds) = view.stuck {
            ui.label(RichText::new(format!("stuck: no new tile for {seconds:.1} s")).color(RECORDING).strong());
            ui.horizontal(|ui| {
                if ui.button("take the wheel").on_hover_text("Manual mode: the person drives on from here").clicked() {
                    action = Some(UiAction::SetMode(Mode::Manual));
                }
                if ui.button("new episode").on_hover_text("N").clicked() {
                    action = Some(UiAction::NewEpisode(None));
                }
            });
        }
        ui.label(format!("{} frames taken over this episode", live.interventions));
        action
    }
}

/// `.safetensors` files in the bundled models' folder and up to three levels into `recordings`
/// (where `pitlane train` and `pitlane dagger` write them), sorted.
pub fn find_checkpoints(recordings: &Path) -> Vec<PathBuf> {
    fn walk(dir: &Path, depth: usize, found: &mut Vec<PathBuf>) {
        let Ok(entries) = std::fs::read_dir(dir) else { return };
        for entry in entries.flatten() {
            let path = entry.path();
            if path.is_dir() && depth > 0 {
                walk(&path, depth - 1, found);
            } else if path.extension().is_some_and(|e| e == "safetensors") {
                found.push(path);
            }
        }
    }
    let mut found = Vec::new();
    if let Some(models) = crate::learn::policy::bundled_model().parent() {
        walk(models, 0, &mut found);
    }
    walk(recordings, 3, &mut found);
    found.sort();
    found
}

/// Steer, gas and brake as bars.
fn action_bars(ui: &mut Ui, action: [f64; 3]) {
    ui.horizontal(|ui| {
        ui.label("steer");
        let steer = action[0] as f32;
        ui.add(egui::ProgressBar::new((steer + 1.0) / 2.0).desired_width(120.0).text(format!("{steer:+.2}")));
    });
    for (name, value) in [("gas", action[1]), ("brake", action[2])] {
        ui.horizontal(|ui| {
            ui.label(name);
            ui.add(egui::ProgressBar::new(value as f32).desired_width(120.0).text(format!("{value:.2}")));
        });
    }
}

/// Where the session streams to Rerun.
#[derive(Clone, Debug, PartialEq)]
pub struct RerunPanel {
    pub target: RerunChoice,
    pub url: String,
    pub file: String,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RerunChoice {
    Spawn,
    Connect,
    Save,
}

impl RerunPanel {
    /// Spawning a viewer; the `.rrd` file named after the dataset recorded into.
    pub fn new(recordings: &Path, dataset: &str) -> RerunPanel {
        RerunPanel { target: RerunChoice::Spawn, url: re_sdk::DEFAULT_CONNECT_URL.to_string(), file: Self::file_for(recordings, dataset) }
    }

    /// `recordings/<dataset>.rrd`.
    pub fn file_for(recordings: &Path, dataset: &str) -> String {
        recordings.join(format!("{dataset}.rrd")).display().to_string()
    }

    fn target(&self) -> RerunTarget {
        match self.target {
            RerunChoice::Spawn => RerunTarget::Spawn,
            RerunChoice::Connect => RerunTarget::Connect(self.url.trim().to_string()),
            RerunChoice::Save => RerunTarget::Save(self.file.trim().into()),
        }
    }
}

impl RerunPanel {
    fn ui(&mut self, ui: &mut Ui, streaming: bool) -> Option<UiAction> {
        ui.heading("Rerun");
        ui.add_enabled_ui(!streaming, |ui| {
            ui.radio_value(&mut self.target, RerunChoice::Spawn, "spawn a viewer");
            // Each field on its own line, the panel's width, the whole text in its tooltip.
            let radio = ui.radio_value(&mut self.target, RerunChoice::Connect, "connect");
            let url = self.url.clone();
            ui.add(egui::TextEdit::singleline(&mut self.url).desired_width(ui.available_width())).labelled_by(radio.id).on_hover_text(url);
            let radio = ui.radio_value(&mut self.target, RerunChoice::Save, "save .rrd");
            let file = self.file.clone();
            ui.add(egui::TextEdit::singleline(&mut self.file).desired_width(ui.available_width())).labelled_by(radio.id).on_hover_text(file);
        });
        if streaming {
            ui.button("stop streaming").clicked().then_some(UiAction::StopRerun)
        } else {
            ui.button("stream the session").clicked().then(|| UiAction::StartRerun(self.target()))
        }
    }
}

/// One `name  value` row of a two-column grid.
pub fn grid_row(ui: &mut Ui, name: &str, value: String) {
    ui.label(name);
    ui.monospace(value);
    ui.end_row();
}

/// The seven sensors as rows of a grid.
pub fn sensor_rows(ui: &mut Ui, sensors: &crate::sim::Sensors) {
    let crate::sim::Sensors { speed, wheel_omega: [fl, fr, rl, rr], steering, gyro } = *sensors;
    // World units per second, as Gymnasium's indicator bar ("true speed"): the car is 5 units
    // long, and Box2D's motion cap of 2 units a step makes 100 units/s the top speed.
    grid_row(ui, "speed", format!("{speed:6.1} units/s"));
    grid_row(ui, "ABS front", format!("{fl:6.1} {fr:6.1} rad/s"));
    grid_row(ui, "ABS rear", format!("{rl:6.1} {rr:6.1} rad/s"));
    // The front wheels' angle, positive turned left: said in words, as the chart's steer of −1 is
    // full left.
    let side = if steering > 1e-3 {
        "left"
    } else if steering < -1e-3 {
        "right"
    } else {
        ""
    };
    grid_row(ui, "steering", format!("{:5.1}° {side}", steering.abs().to_degrees()));
    grid_row(ui, "gyro", format!("{gyro:+6.2} rad/s"));
}

/// What the driving view shows.
pub struct DriveInfo<'a> {
    pub world: &'a crate::sim::World,
    pub step: &'a crate::sim::Step,
    pub live: &'a Live,
    /// The autopilot sees luma: show the observation that way.
    pub gray: bool,
    pub score: f64,
    /// The reward of the frames recorded, while recording (less than `score` after erasing).
    pub recorded_score: Option<f64>,
    pub seed: u64,
    pub paused: bool,
    /// Held at the start line until the person's first input.
    pub waiting: bool,
    /// Seconds the autopilot has gone without reaching a new tile, when it is stuck.
    pub stuck: Option<f64>,
}

/// The driving view: the world, and beside it the observation, the HUD and the minimap.
pub struct DrivingView {
    pub world_view: WorldView,
    obs_texture: Option<egui::TextureHandle>,
    /// Where the observation was drawn last (the layout tests compare it with the world view).
    pub obs_rect: egui::Rect,
}

impl Default for DrivingView {
    fn default() -> Self {
        DrivingView { world_view: WorldView::default(), obs_texture: None, obs_rect: egui::Rect::NOTHING }
    }
}

impl DrivingView {
    /// Returns the world view's rectangle.
    pub fn ui(&mut self, ui: &mut Ui, info: &DriveInfo) -> egui::Rect {
        let DriveInfo { world, step, live, gray, .. } = *info;
        let image = if gray {
            let mut luma = Vec::new();
            crate::data::pipeline::planes(&step.obs, true, &mut luma);
            let grey: Vec<u8> = luma.iter().map(|&v| (v * 255.0).round().clamp(0.0, 255.0) as u8).collect();
            egui::ColorImage::from_gray([STATE_W, STATE_H], &grey)
        } else {
            egui::ColorImage::from_rgb([STATE_W, STATE_H], &step.obs)
        };
        let texture = match &mut self.obs_texture {
            Some(texture) => {
                texture.set(image, egui::TextureOptions::NEAREST);
                texture.clone()
            }
            None => self.obs_texture.insert(ui.ctx().load_texture("obs", image, egui::TextureOptions::NEAREST)).clone(),
        };
        // The world view is the largest element: the column beside it takes a share of the
        // width, between what its grid needs and 300 points.
        let side = (ui.available_width() * 0.28).clamp(210.0, 300.0);
        let mut view = egui::Rect::NOTHING;
        ui.horizontal_top(|ui| {
            ui.vertical(|ui| {
                self.world_view.controls(ui);
                let size = ui.available_size() - egui::vec2(side + 12.0, 190.0);
                view = self.world_view.show(ui, world, size.max(egui::vec2(200.0, 160.0)));
                if info.waiting {
                    banner(ui, view, "Waiting for you: drive (arrows / WASD) or press Space to start", Color32::from_black_alpha(190));
                } else if let Some(text) = autopilot_warning(live, info.stuck) {
                    banner(ui, view, &text, Color32::from_rgba_unmultiplied(150, 20, 20, 210));
                }
                action_history(ui, live, ui.available_width() - side - 12.0);
            });
            ui.vertical(|ui| {
                ui.set_width(side);
                ui.label(if gray { "observation (96x96, as the grayscale model sees it)" } else { "observation (96x96, what the model sees)" });
                let image = ui.add(egui::Image::new((texture.id(), egui::Vec2::splat((side - 12.0).min(288.0)))));
                self.obs_rect = image.rect;
                egui::Grid::new("hud").num_columns(2).show(ui, |ui| {
                    sensor_rows(ui, &step.sensors);
                    grid_row(ui, "reward", format!("{:7.1}", info.score));
                    if let Some(recorded) = info.recorded_score {
                        grid_row(ui, "recorded", format!("{recorded:7.1}"));
                    }
                    grid_row(ui, "tiles", format!("{} / {}", step.info.tiles_visited, world.tiles.len()));
                    grid_row(ui, "lap time", format!("{:6.2} s", f64::from(live.frames) * crate::sim::consts::DT));
                    if let Some(limit) = world.config.max_episode_steps {
                        // The env truncates the episode at its limit (Gymnasium's TimeLimit).
                        let left = limit.saturating_sub(world.elapsed_steps);
                        ui.label("steps left");
                        let seconds = f64::from(left) * crate::sim::consts::DT;
                        let text = RichText::new(format!("{left:4} of {limit}")).monospace();
                        ui.label(if seconds < 5.0 { text.color(RECORDING) } else { text }).on_hover_text(format!(
                            "{seconds:.1} s left: the episode is cut (truncated) when no steps are left, as Gymnasium's CarRacing-v3 is"
                        ));
                        ui.end_row();
                    }
                    grid_row(ui, "seed", info.seed.to_string());
                    let state = if info.waiting {
                        " (waiting for you to start)"
                    } else if info.paused {
                        " (paused)"
                    } else {
                        ""
                    };
                    grid_row(ui, "driver", format!("{}{state}", live.source.map_or("-", |s| s.name())));
                });
                world_view::minimap(ui, world, &live.trail, side.min(ui.available_height()).max(80.0));
            });
        });
        view
    }
}

/// Below this the autopilot panel calls the policy unsure.
const LOW_CONFIDENCE: f32 = 0.5;

/// What the world view warns of while the autopilot drives: a car that turned round after a
/// hand-back, a failed recovery, a stuck autopilot.
fn autopilot_warning(live: &Live, stuck: Option<f64>) -> Option<String> {
    let recovery = &live.recovery;
    let autopilot = live.source == Some(crate::drive::Source::Autopilot);
    if autopilot && recovery.wrong_way() {
        return Some("The autopilot is driving the wrong way since you handed back".to_string());
    }
    let seconds = stuck?;
    Some(if recovery.recovering() {
        format!("Recovery failed: no new tile for {seconds:.1} s since you handed back")
    } else {
        format!("The autopilot is stuck: no new tile for {seconds:.1} s")
    })
}

/// The autopilot panel's line on the last hand-back: recovering, back on the road, the wrong way.
fn hand_back_line(live: &Live) -> Option<RichText> {
    let recovery = &live.recovery;
    let since = f64::from(live.frames.saturating_sub(recovery.handed_back_at()?)) * crate::sim::consts::DT;
    Some(if recovery.wrong_way() {
        RichText::new("handed back: driving the wrong way").color(RECORDING).strong()
    } else if let Some(after) = recovery.back_after() {
        RichText::new(format!("handed back: on the road again after {after:.1} s"))
    } else {
        RichText::new(format!("handed back {since:.1} s ago: recovering")).color(Color32::from_rgb(230, 200, 80))
    })
}

/// A message over the world view (waiting at the start line, a stuck autopilot).
fn banner(ui: &Ui, view: egui::Rect, text: &str, fill: Color32) {
    let painter = ui.painter_at(view);
    let at = view.center_top() + egui::vec2(0.0, view.height() * 0.2);
    let galley = painter.layout(text.to_string(), egui::FontId::proportional(20.0), Color32::WHITE, view.width() - 40.0);
    let rect = egui::Align2::CENTER_CENTER.anchor_size(at, galley.size()).expand(10.0);
    painter.rect_filled(rect, 6.0, fill);
    painter.galley(rect.min + egui::vec2(10.0, 10.0), galley, Color32::WHITE);
}

/// The panel's background as up to four rectangles of `outer` around `hole` (the world view,
/// which paints every pixel of its own): on a software renderer every pixel painted twice costs.
pub fn background_around(outer: egui::Rect, hole: egui::Rect, fill: Color32) -> egui::Shape {
    let hole = hole.intersect(outer);
    if !hole.is_positive() {
        return egui::Shape::rect_filled(outer, 0.0, fill);
    }
    let rects = [
        egui::Rect::from_x_y_ranges(outer.x_range(), outer.top()..=hole.top()),
        egui::Rect::from_x_y_ranges(outer.x_range(), hole.bottom()..=outer.bottom()),
        egui::Rect::from_x_y_ranges(outer.left()..=hole.left(), hole.y_range()),
        egui::Rect::from_x_y_ranges(hole.right()..=outer.right(), hole.y_range()),
    ];
    egui::Shape::Vec(rects.into_iter().filter(|r| r.is_positive()).map(|r| egui::Shape::rect_filled(r, 0.0, fill)).collect())
}

/// Steer, gas and brake over the last ten seconds.
fn action_history(ui: &mut Ui, live: &Live, width: f32) {
    let first = (live.frames as usize).saturating_sub(live.history.len());
    let series = |k: usize| -> Vec<[f64; 2]> { live.history.iter().enumerate().map(|(i, a)| [(first + i) as f64 * crate::sim::consts::DT, a[k]]).collect() };
    // The legend above the plot, not over the newest data.
    let colours = [("steer", Color32::from_rgb(230, 90, 80)), ("gas", Color32::from_rgb(90, 170, 240)), ("brake", Color32::from_rgb(230, 200, 80))];
    // The policy's confidence on every step it decided (it still decides while a person drives).
    let confidence_colour = Color32::from_rgb(190, 120, 230);
    let confidence: Vec<[f64; 2]> =
        live.confidence.iter().enumerate().filter(|(_, c)| c.is_finite()).map(|(i, &c)| [(first + i) as f64 * crate::sim::consts::DT, c]).collect();
    ui.horizontal(|ui| {
        ui.label("last 10 s:");
        for (name, colour) in colours {
            ui.label(RichText::new(name).color(colour).strong());
        }
        if !confidence.is_empty() {
            ui.label(RichText::new("confidence").color(confidence_colour).strong());
        }
        ui.label("(steer -1 is full left)");
    });
    egui_plot::Plot::new("action_history")
        .height(150.0)
        .width(width.max(200.0))
        .y_axis_min_width(28.0)
        .include_y(-1.0)
        .include_y(1.0)
        .allow_drag(false)
        .allow_zoom(false)
        .allow_scroll(false)
        .x_axis_label("s")
        .show(ui, |plot| {
            for (k, (name, colour)) in colours.into_iter().enumerate() {
                plot.line(egui_plot::Line::new(name, series(k)).color(colour));
            }
            if !confidence.is_empty() {
                plot.points(egui_plot::Points::new("confidence", confidence).color(confidence_colour).radius(1.2));
            }
        });
}

/// The overlay listing every key and pad button.
#[derive(Default)]
pub struct Help {
    pub open: bool,
}

impl Help {
    pub fn ui(&mut self, ctx: &egui::Context) {
        if !self.open {
            return;
        }
        egui::Window::new("Keys and buttons").open(&mut self.open).collapsible(false).resizable(false).anchor(egui::Align2::CENTER_CENTER, [0.0, 0.0]).show(
            ctx,
            |ui| {
                egui::Grid::new("help").num_columns(3).striped(true).show(ui, |ui| {
                    let bound = crate::drive::teleop::BINDINGS.iter().map(|b| (b.what.to_string(), b.keyboard.join(" / "), b.pad.to_string()));
                    // The window's own keys, which drive nothing.
                    let window = [
                        ("start at the line (the window waits for it)", "a driving key / Space", "Start"),
                        ("one step while paused", ".", ""),
                        ("new seed", "N", ""),
                        ("review: frame, second, ends", "Left Right, PgUp PgDn, Home End", ""),
                        ("this help", "F1 / H", ""),
                        ("quit (saves an open recording)", "Ctrl+Q", ""),
                    ]
                    .map(|(what, key, pad)| (what.to_string(), key.to_string(), pad.to_string()));
                    for (what, key, pad) in bound.chain(window) {
                        ui.label(what);
                        ui.monospace(key);
                        ui.label(pad);
                        ui.end_row();
                    }
                });
                ui.label("In Autopilot mode any driving input takes over; the frames are recorded as interventions.");
            },
        );
    }
}
