//! The window's panels: the top bar (mode, pause/step/reset, recording), the left panel (assists,
//! autopilot, Rerun, gamepad), the driving view (world, observation, HUD, minimap), the
//! notices and the help overlay. Each is a function of the [`App`]'s plain state.

use super::app::{App, Mode};
use super::world_view;
use crate::data::codec::ActionClass;
use crate::drive::Control;
use crate::drive::autopilot::Split;
use crate::sim::consts::{STATE_H, STATE_W};
use crate::telemetry::RerunTarget;
use crate::telemetry::sink::Telemetry;
use egui::{Color32, RichText, Ui};

const RECORDING: Color32 = Color32::from_rgb(220, 50, 50);

pub fn top_bar(app: &mut App, ui: &mut Ui) {
    egui::Panel::top("top").show(ui, |ui| {
        ui.horizontal_wrapped(|ui| {
            for mode in Mode::ALL {
                if ui.selectable_label(app.mode == mode, mode.name()).clicked() && app.mode != mode {
                    app.set_mode(mode);
                }
            }
            ui.separator();
            let paused = app.session.paused;
            if ui.button(if paused { "resume" } else { "pause" }).on_hover_text("Space").clicked() {
                app.session.paused = !paused;
            }
            if ui.add_enabled(paused, egui::Button::new("step")).on_hover_text(". (while paused)").clicked() {
                app.step_once = true;
            }
            if ui.button("new seed").on_hover_text("N").clicked() {
                app.new_episode(None);
            }
            ui.add(egui::TextEdit::singleline(&mut app.seed_text).desired_width(90.0).hint_text("seed"));
            if ui.button("go").clicked() {
                match app.seed_text.trim().parse::<u64>() {
                    Ok(seed) => app.new_episode(Some(seed)),
                    Err(_) => app.error(format!("{:?} is not a seed: type a whole number", app.seed_text)),
                }
            }
            ui.separator();
            recording_controls(app, ui);
            ui.separator();
            if ui.button("help").on_hover_text("F1").clicked() {
                app.show_help = !app.show_help;
            }
        });
    });
}

fn push(app: &App, control: Control) {
    app.cockpit.borrow_mut().keyboard.push(control);
}

fn recording_controls(app: &mut App, ui: &mut Ui) {
    let (armed, recording) = {
        let board = app.board.borrow();
        (board.armed, board.recording())
    };
    let label = if armed { RichText::new("stop recording").color(RECORDING) } else { RichText::new("record") };
    if ui.button(label).on_hover_text("C / pad RB: record into the dataset from the start line").clicked() {
        app.toggle_recording();
    }
    let driving = app.mode != Mode::Review;
    ui.add_enabled_ui(driving, |ui| {
        if ui.button("save").on_hover_text("Enter / pad A").clicked() {
            push(app, Control::Save);
        }
        if ui.button("discard").on_hover_text("Backspace / pad B").clicked() {
            push(app, Control::Discard);
        }
        if ui.button("re-record").on_hover_text("R / pad Y: the same seed again").clicked() {
            push(app, Control::ReRecord);
        }
        let seconds = app.config.record.erase_seconds;
        if ui.button("erase last").on_hover_text("E / pad X: drop the last seconds from the recording").clicked() {
            push(app, Control::EraseLast(seconds));
        }
        let mut seconds = seconds;
        if ui.add(egui::DragValue::new(&mut seconds).range(0.5..=30.0).speed(0.1).suffix(" s")).on_hover_text("seconds the erase key drops").changed() {
            app.config.record.erase_seconds = seconds;
            app.cockpit.borrow_mut().set_erase_seconds(seconds);
        }
    });
    if recording {
        let frames = app.session.open_episode().map_or(0, |(_, f)| f);
        ui.label(RichText::new(format!("REC {:.1} s", f64::from(frames) * crate::sim::consts::DT)).color(RECORDING).strong());
    }
}

pub fn notices(app: &mut App, ui: &mut Ui) {
    egui::Panel::bottom("notices").show(ui, |ui| {
        let shown = app.notices.len().saturating_sub(3);
        for notice in &app.notices[shown..] {
            let text = RichText::new(&notice.text);
            ui.label(if notice.error { text.color(Color32::from_rgb(240, 90, 90)) } else { text });
        }
        if app.notices.is_empty() {
            ui.label("Drive with the arrows or WASD; C records, M switches mode, F1 lists every key.");
        }
    });
}

pub fn left(app: &mut App, ui: &mut Ui) {
    egui::Panel::left("controls").resizable(true).default_size(290.0).show(ui, |ui| {
        egui::ScrollArea::vertical().show(ui, |ui| {
            if app.mode == Mode::Autopilot {
                autopilot(app, ui);
                ui.separator();
            }
            assists(app, ui);
            ui.separator();
            ui.heading("Gamepad");
            ui.label(app.cockpit.borrow().gamepad_status());
            ui.separator();
            rerun(app, ui);
        });
    });
}

fn assists(app: &mut App, ui: &mut Ui) {
    ui.heading("Assists");
    ui.label("for the person at the wheel; they act at once");
    let a = &mut app.config.assists;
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

fn autopilot(app: &mut App, ui: &mut Ui) {
    ui.heading("Autopilot");
    ui.horizontal(|ui| {
        ui.add(egui::TextEdit::singleline(&mut app.model_path).desired_width(150.0).hint_text("checkpoint .safetensors"));
        if ui.button("load").clicked() {
            app.load_model();
        }
    });
    let mut picked = None;
    egui::ComboBox::from_label("checkpoints").selected_text(format!("{} found", app.checkpoints.len())).show_ui(ui, |ui| {
        for path in &app.checkpoints {
            if ui.selectable_label(path.display().to_string() == app.model_path, path.display().to_string()).clicked() {
                picked = Some(path.display().to_string());
            }
        }
    });
    if ui.small_button("rescan").on_hover_text("look for .safetensors in assets/models and the recordings folder").clicked() {
        app.checkpoints = super::app::find_checkpoints(&app.dataset.recordings);
    }
    if let Some(path) = picked {
        app.model_path = path;
        app.load_model();
    }
    let before = app.split;
    ui.radio_value(&mut app.split, Split::Full, "model drives (any input takes over)");
    ui.radio_value(&mut app.split, Split::SteerOnly, "model steers, person works gas/brake");
    if app.split != before {
        app.rebuild_autopilot();
    }
    let board = app.board.borrow();
    let live = &board.live;
    let Some(decision) = live.decision else {
        ui.label("waiting for the first step");
        return;
    };
    let chosen = decision.class;
    let colour = |c: ActionClass| if c == chosen { Color32::from_rgb(240, 160, 40) } else { Color32::from_rgb(90, 140, 220) };
    super::dataset::class_chart(ui, "policy_probs", "class probabilities", decision.probs.map(f64::from), colour, 130.0, 1.0);
    ui.label(RichText::new(format!("chose {} ({:.0}%)", decision.class, 100.0 * decision.probs[decision.class.index()])).strong());
    action_bars(ui, live.action);
    if live.intervention {
        ui.label(RichText::new("the person is driving (intervention frames)").color(RECORDING));
    }
    ui.label(format!("{} frames taken over this episode", live.interventions));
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

impl Default for RerunPanel {
    fn default() -> Self {
        RerunPanel { target: RerunChoice::Spawn, url: re_sdk::DEFAULT_CONNECT_URL.to_string(), file: "recordings/window.rrd".into() }
    }
}

impl RerunPanel {
    fn target(&self) -> RerunTarget {
        match self.target {
            RerunChoice::Spawn => RerunTarget::Spawn,
            RerunChoice::Connect => RerunTarget::Connect(self.url.trim().to_string()),
            RerunChoice::Save => RerunTarget::Save(self.file.trim().into()),
        }
    }
}

/// Starts streaming the session to Rerun (from the open episode on).
pub fn start_rerun(app: &mut App) {
    let target = app.rerun.target();
    let opened = crate::telemetry::Streams::open(std::slice::from_ref(&target));
    match opened {
        Ok(streams) => {
            let telemetry = Telemetry::new(streams, &app.dataset.name, app.dataset.episodes.len() as u64, app.dataset.raw, 0);
            app.board.borrow_mut().plug_rerun(telemetry);
            app.notice(format!("streaming to Rerun ({target:?})"));
        }
        Err(err) => app.error(format!("{err:#}")),
    }
}

pub fn stop_rerun(app: &mut App) {
    let finished = app.board.borrow_mut().unplug_rerun();
    match finished {
        Ok(Some(rrd)) => app.notice(format!("wrote {} (open it with `rerun {}`)", rrd.display(), rrd.display())),
        Ok(None) => app.notice("Rerun stream stopped"),
        Err(err) => app.error(format!("{err:#}")),
    }
}

fn rerun(app: &mut App, ui: &mut Ui) {
    ui.heading("Rerun");
    let streaming = app.board.borrow().streaming();
    ui.add_enabled_ui(!streaming, |ui| {
        ui.radio_value(&mut app.rerun.target, RerunChoice::Spawn, "spawn a viewer");
        ui.horizontal(|ui| {
            let radio = ui.radio_value(&mut app.rerun.target, RerunChoice::Connect, "connect");
            ui.add(egui::TextEdit::singleline(&mut app.rerun.url).desired_width(140.0)).labelled_by(radio.id);
        });
        ui.horizontal(|ui| {
            let radio = ui.radio_value(&mut app.rerun.target, RerunChoice::Save, "save .rrd");
            ui.add(egui::TextEdit::singleline(&mut app.rerun.file).desired_width(140.0)).labelled_by(radio.id);
        });
    });
    if streaming {
        if ui.button("stop streaming").clicked() {
            stop_rerun(app);
        }
    } else if ui.button("stream the session").clicked() {
        start_rerun(app);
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
    grid_row(ui, "speed", format!("{speed:6.1} m/s"));
    grid_row(ui, "ABS front", format!("{fl:6.1} {fr:6.1} rad/s"));
    grid_row(ui, "ABS rear", format!("{rl:6.1} {rr:6.1} rad/s"));
    grid_row(ui, "steering", format!("{:+6.1}°", steering.to_degrees()));
    grid_row(ui, "gyro", format!("{gyro:+6.2} rad/s"));
}

/// The driving view: the world, and beside it the observation, the HUD and the minimap.
pub fn central(app: &mut App, ui: &mut Ui) {
    let ctx = ui.ctx().clone();
    let Some(world) = app.session.world() else {
        ui.label("starting");
        return;
    };
    let Some(step) = app.session.last_step() else { return };
    // A grayscale autopilot sees the observation as luma: show it that way.
    let gray_model = app.mode == Mode::Autopilot && app.policy.as_ref().is_some_and(|p| p.meta.spec.input == crate::learn::nets::InputMode::Gray);
    let image = if gray_model {
        let mut luma = Vec::new();
        crate::data::pipeline::planes(&step.obs, true, &mut luma);
        let grey: Vec<u8> = luma.iter().map(|&v| (v * 255.0).round().clamp(0.0, 255.0) as u8).collect();
        egui::ColorImage::from_gray([STATE_W, STATE_H], &grey)
    } else {
        egui::ColorImage::from_rgb([STATE_W, STATE_H], &step.obs)
    };
    match &mut app.obs_texture {
        Some(texture) => texture.set(image, egui::TextureOptions::NEAREST),
        None => app.obs_texture = Some(ctx.load_texture("obs", image, egui::TextureOptions::NEAREST)),
    }
    let board = app.board.borrow();
    let live = &board.live;
    let side = 300.0;
    ui.horizontal_top(|ui| {
        ui.vertical(|ui| {
            app.world_view.controls(ui);
            let size = ui.available_size() - egui::vec2(side + 12.0, 170.0);
            app.world_view.show(ui, world, size.max(egui::vec2(200.0, 160.0)));
            action_history(ui, live, ui.available_width() - side - 12.0);
        });
        ui.vertical(|ui| {
            ui.set_width(side);
            ui.label(if gray_model { "observation (96x96, as the grayscale model sees it)" } else { "observation (96x96, what the model sees)" });
            if let Some(texture) = &app.obs_texture {
                ui.add(egui::Image::new((texture.id(), egui::vec2(288.0, 288.0))));
            }
            egui::Grid::new("hud").num_columns(2).show(ui, |ui| {
                sensor_rows(ui, &step.sensors);
                let tiles = (step.info.tiles_visited, world.tiles.len());
                let score = app.session.score().unwrap_or(0.0);
                grid_row(ui, "reward", format!("{score:7.1}"));
                grid_row(ui, "tiles", format!("{} / {}", tiles.0, tiles.1));
                grid_row(ui, "lap time", format!("{:6.2} s", f64::from(live.frames) * crate::sim::consts::DT));
                let seed = app.session.open_episode().map_or(0, |(s, _)| s);
                grid_row(ui, "seed", seed.to_string());
                grid_row(ui, "driver", format!("{}{}", live.source.map_or("-", |s| s.name()), if app.session.paused { " (paused)" } else { "" }));
            });
            world_view::minimap(ui, world, &live.trail, side.min(ui.available_height()).max(80.0));
        });
    });
}

/// Steer, gas and brake over the last ten seconds.
fn action_history(ui: &mut Ui, live: &super::plugboard::Live, width: f32) {
    let first = (live.frames as usize).saturating_sub(live.history.len());
    let series = |k: usize| -> Vec<[f64; 2]> { live.history.iter().enumerate().map(|(i, a)| [(first + i) as f64 * crate::sim::consts::DT, a[k]]).collect() };
    egui_plot::Plot::new("action_history")
        .height(150.0)
        .width(width.max(200.0))
        .legend(egui_plot::Legend::default())
        .include_y(-1.0)
        .include_y(1.0)
        .allow_drag(false)
        .allow_zoom(false)
        .allow_scroll(false)
        .x_axis_label("s")
        .show(ui, |plot| {
            plot.line(egui_plot::Line::new("steer", series(0)));
            plot.line(egui_plot::Line::new("gas", series(1)));
            plot.line(egui_plot::Line::new("brake", series(2)));
        });
}

pub fn help(app: &mut App, ctx: &egui::Context) {
    let mut open = app.show_help;
    egui::Window::new("Keys and buttons").open(&mut open).collapsible(false).resizable(false).anchor(egui::Align2::CENTER_CENTER, [0.0, 0.0]).show(ctx, |ui| {
        egui::Grid::new("help").num_columns(3).striped(true).show(ui, |ui| {
            let bound = crate::drive::teleop::BINDINGS.iter().map(|b| (b.what.to_string(), b.keyboard.join(" / "), b.pad.to_string()));
            // The window's own keys, which drive nothing.
            let window = [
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
    });
    app.show_help = open;
}
