//! The window's frame time, measured offscreen: the real [`App`] under `egui_kittest`, each
//! frame's UI pass (input, the 50 Hz step, layout and the world's shapes) and its render
//! (tessellation, egui-wgpu on the adapter wgpu finds — lavapipe where there is no GPU — and
//! the read-back a window's present stands in for) timed apart.

use super::{App, Mode, Options, harness};
use std::time::Instant;

/// Frames run before timing starts (textures uploaded, caches filled, the car rolling).
const WARM_UP: usize = 20;

#[derive(Clone, Debug, serde::Serialize)]
pub struct FrameTimes {
    pub size: [f32; 2],
    pub mode: String,
    pub frames: usize,
    /// Milliseconds: the UI pass, the render, and the two together, per frame.
    pub ui_ms: Summary,
    pub render_ms: Summary,
    pub frame_ms: Summary,
}

#[derive(Clone, Copy, Debug, serde::Serialize)]
pub struct Summary {
    pub median: f64,
    pub p95: f64,
    pub max: f64,
}

impl Summary {
    fn of(mut values: Vec<f64>) -> Summary {
        values.sort_by(f64::total_cmp);
        let at = |q: f64| values.get(((values.len() as f64 - 1.0) * q).round() as usize).copied().unwrap_or(f64::NAN);
        Summary { median: at(0.5), p95: at(0.95), max: at(1.0) }
    }
}

impl FrameTimes {
    /// One line of the benchmark's table.
    pub fn line(&self) -> String {
        let [w, h] = self.size;
        let f = |s: &Summary| format!("{:6.2} / {:6.2}", s.median, s.p95);
        format!(
            "{w:>4}x{h:<4} {:<9}  frame {} ms (median / p95; {:.0} fps at the median)   ui {}   render {}",
            self.mode,
            f(&self.frame_ms),
            1e3 / self.frame_ms.median,
            f(&self.ui_ms),
            f(&self.render_ms)
        )
    }
}

/// Runs the window at `size` for `frames` timed frames, one 50 Hz step each, driving in
/// `options.mode` (manual: the gas held down, so the car moves and the trail grows).
pub fn frame_times(mut options: Options, size: [f32; 2], frames: usize) -> anyhow::Result<FrameTimes> {
    options.clock = super::Clock::Fixed(1);
    let mode = options.mode;
    let mut harness = harness(App::new(options)?, size);
    if mode == Mode::Manual {
        harness.key_down(egui::Key::ArrowUp);
    }
    let (mut ui_ms, mut render_ms, mut frame_ms) = (Vec::new(), Vec::new(), Vec::new());
    for frame in 0..WARM_UP + frames {
        let started = Instant::now();
        harness.step();
        let stepped = Instant::now();
        harness
            .render()
            .map_err(|err| anyhow::anyhow!("cannot render the window offscreen: {err} (a Vulkan driver is needed; on Debian install mesa-vulkan-drivers)"))?;
        let rendered = Instant::now();
        if frame >= WARM_UP {
            ui_ms.push((stepped - started).as_secs_f64() * 1e3);
            render_ms.push((rendered - stepped).as_secs_f64() * 1e3);
            frame_ms.push((rendered - started).as_secs_f64() * 1e3);
        }
    }
    harness.state_mut().close();
    Ok(FrameTimes {
        size,
        mode: mode.name().to_string(),
        frames,
        ui_ms: Summary::of(ui_ms),
        render_ms: Summary::of(render_ms),
        frame_ms: Summary::of(frame_ms),
    })
}

/// What the renderer costs at `size` whatever the window draws: a frame with nothing in it, and
/// one with a single rectangle over the whole window (each pixel shaded once) — the floor under
/// [`frame_times`] on this adapter.
pub fn renderer_floor(size: [f32; 2], frames: usize) -> anyhow::Result<[Summary; 2]> {
    let mut floor = [Summary { median: 0.0, p95: 0.0, max: 0.0 }; 2];
    for (layers, summary) in floor.iter_mut().enumerate() {
        let mut harness = egui_kittest::Harness::builder().with_size(size).wgpu().build_ui(move |ui| {
            let rect = ui.ctx().content_rect();
            for _ in 0..layers {
                ui.painter().rect_filled(rect, 0.0, egui::Color32::from_gray(27));
            }
        });
        let mut times = Vec::new();
        for frame in 0..WARM_UP + frames {
            let started = Instant::now();
            harness.step();
            harness.render().map_err(|err| anyhow::anyhow!("cannot render offscreen: {err}"))?;
            if frame >= WARM_UP {
                times.push(started.elapsed().as_secs_f64() * 1e3);
            }
        }
        *summary = Summary::of(times);
    }
    Ok(floor)
}
