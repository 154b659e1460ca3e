//! Review mode: a recorded episode frame by frame — the observation as stored, the action, its
//! class and the sensors — scrubbed with the keyboard (←/→ one frame, PgUp/PgDn one second,
//! Home/End) or the slider, with the episode's actions plotted around the cursor.

use crate::data::codec::ActionClass;
use crate::data::lerobot::{self, Dataset, FrameRecord};
use crate::drive::Source;
use egui::Ui;
use egui_plot::{Legend, Line, Plot, VLine};
use std::path::Path;

pub struct Review {
    pub episode: i64,
    pub seed: u64,
    pub frames: Vec<FrameRecord>,
    pub cursor: usize,
    texture: Option<(usize, egui::TextureHandle)>,
}

impl Review {
    pub fn open(root: &Path, episode: i64) -> anyhow::Result<Review> {
        let dataset = Dataset::open(root)?;
        let row = dataset.episodes.iter().find(|e| e.index == episode).ok_or_else(|| anyhow::anyhow!("{} has no episode {episode}", root.display()))?;
        let frames = dataset.read_episode(row)?;
        let seed = row.meta.as_ref().map_or(0, |m| m.seed);
        Ok(Review { episode, seed, frames, cursor: 0, texture: None })
    }

    pub fn key(&mut self, key: egui::Key) {
        let last = self.frames.len().saturating_sub(1);
        let second = (1.0 / crate::sim::consts::DT) as usize;
        self.cursor = match key {
            egui::Key::ArrowRight | egui::Key::D => self.cursor + 1,
            egui::Key::ArrowLeft | egui::Key::A => self.cursor.saturating_sub(1),
            egui::Key::PageDown | egui::Key::ArrowDown => self.cursor + second,
            egui::Key::PageUp | egui::Key::ArrowUp => self.cursor.saturating_sub(second),
            egui::Key::Home => 0,
            egui::Key::End => last,
            _ => self.cursor,
        }
        .min(last);
    }

    fn texture(&mut self, ctx: &egui::Context) -> Option<egui::TextureHandle> {
        if let Some((shown, texture)) = &self.texture
            && *shown == self.cursor
        {
            return Some(texture.clone());
        }
        let rgb = lerobot::decode_png(&self.frames.get(self.cursor)?.image_png).ok()?;
        let image = egui::ColorImage::from_rgb([crate::sim::consts::STATE_W, crate::sim::consts::STATE_H], &rgb);
        let texture = match self.texture.take() {
            Some((_, mut texture)) => {
                texture.set(image, egui::TextureOptions::NEAREST);
                texture
            }
            None => ctx.load_texture("review_obs", image, egui::TextureOptions::NEAREST),
        };
        self.texture = Some((self.cursor, texture.clone()));
        Some(texture)
    }
}

/// What review mode shows before there is an episode to review.
pub fn placeholder(ui: &mut Ui) {
    ui.heading("Review");
    ui.label("No episode to review yet: record one (C starts recording, Enter saves), or pick one in the episode list.");
}

impl Review {
    pub fn ui(&mut self, ui: &mut Ui) {
        let review = self;
        let ctx = ui.ctx().clone();
        ui.heading(format!("Review: episode {} (seed {}), {} frames", review.episode, review.seed, review.frames.len()));
        let last = review.frames.len().saturating_sub(1);
        ui.add(egui::Slider::new(&mut review.cursor, 0..=last).text("frame"));
        ui.label("Left/Right: one frame, PgUp/PgDn: one second, Home/End, M: back to driving");
        let texture = review.texture(&ctx);
        let Some(frame) = review.frames.get(review.cursor) else { return };
        ui.horizontal(|ui| {
            if let Some(texture) = texture {
                ui.add(egui::Image::new((texture.id(), egui::vec2(384.0, 384.0))));
            }
            ui.vertical(|ui| {
                let class = ActionClass::from_index(frame.class).map_or("?", ActionClass::name);
                let source = usize::try_from(frame.source).ok().and_then(|s| Source::NAMES.get(s)).copied().unwrap_or("?");
                egui::Grid::new("review_frame").num_columns(2).show(ui, |ui| {
                    use super::panels::grid_row as row;
                    row(ui, "frame", format!("{} / {}  (t = {:.2} s)", review.cursor, last, review.cursor as f64 * crate::sim::consts::DT));
                    row(ui, "action", format!("steer {:+.2}  gas {:.2}  brake {:.2}", frame.action[0], frame.action[1], frame.action[2]));
                    row(ui, "class", class.to_string());
                    row(ui, "source", format!("{source}{}", if frame.intervention { " (took over from the autopilot)" } else { "" }));
                    row(ui, "reward", format!("{:+.2}", frame.reward));
                    super::panels::sensor_rows(ui, &crate::sim::Sensors::from_array(frame.state.map(f64::from)));
                });
            });
        });
        let series = |k: usize| -> Vec<[f64; 2]> { review.frames.iter().enumerate().map(|(i, f)| [i as f64, f64::from(f.action[k])]).collect() };
        Plot::new("review_actions").height(160.0).legend(Legend::default()).include_y(-1.0).include_y(1.0).show(ui, |plot| {
            plot.line(Line::new("steer", series(0)));
            plot.line(Line::new("gas", series(1)));
            plot.line(Line::new("brake", series(2)));
            plot.vline(VLine::new("frame", review.cursor as f64));
        });
    }
}
