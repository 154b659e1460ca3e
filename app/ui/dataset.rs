//! The dataset being recorded into: its 7-class histogram raw and after the paper's balancing,
//! side by side, and its episodes. Both update as the recorder's thread reports saved episodes.

use super::Notice;
use super::action::UiAction;
use crate::data::codec::{ActionClass, ClassHistogram};
use crate::data::lerobot::{Recovery, Unfinished, Writer, recover_journal};
use crate::data::stats;
use crate::drive::record::{BackgroundRecorder, Recorder, Report};
use egui::Ui;
use egui_plot::{Bar, BarChart, Plot};
use std::path::{Path, PathBuf};
use std::sync::mpsc::Receiver;

/// One row of the episode list.
#[derive(Clone, Debug, PartialEq)]
pub struct EpisodeSummary {
    pub index: i64,
    pub seed: u64,
    pub frames: i64,
    pub score: f64,
    pub ending: String,
    /// The driver the episode started with (as its metadata says).
    pub driver: String,
    /// Frames driven by each source (human, expert, autopilot): an episode goes on across a mode
    /// switch, and every frame says who drove it.
    pub sources: [usize; 3],
}

impl EpisodeSummary {
    /// Who drove: `human`, or the mix, largest share first (`autopilot 70% · human 30%`).
    pub fn drivers(&self) -> String {
        let total: usize = self.sources.iter().sum();
        if total == 0 {
            return self.driver.clone();
        }
        let mut shares: Vec<(usize, &str)> =
            self.sources.iter().zip(crate::drive::Source::NAMES).filter(|(n, _)| **n > 0).map(|(n, name)| (*n, name)).collect();
        shares.sort_by_key(|s| std::cmp::Reverse(s.0));
        if shares.len() == 1 {
            return shares[0].1.to_string();
        }
        shares.iter().map(|(n, name)| format!("{name} {:.0}%", 100.0 * *n as f64 / total as f64)).collect::<Vec<_>>().join(" · ")
    }
}

pub struct DatasetPanel {
    pub recordings: PathBuf,
    pub root: PathBuf,
    /// The name typed into the dataset field.
    pub name: String,
    pub episodes: Vec<EpisodeSummary>,
    /// Frames per class over the saved episodes.
    pub raw: ClassHistogram,
    reports: Option<Receiver<Report>>,
    /// The episode whose delete button was pressed, waiting for "yes".
    pub confirm_delete: Option<i64>,
}

impl DatasetPanel {
    /// Opens `recordings/name` (created when the first episode is saved), recovering an episode
    /// an earlier run left unfinished.
    pub fn open(recordings: &Path, name: &str, notices: &mut Vec<Notice>) -> anyhow::Result<DatasetPanel> {
        let name = name.trim();
        if name.is_empty() || name.contains(['/', '\\']) || name == "." || name == ".." {
            anyhow::bail!("{name:?} is not a dataset name: use a plain folder name inside {}", recordings.display());
        }
        let root = recordings.join(name);
        let mut panel = DatasetPanel {
            recordings: recordings.to_path_buf(),
            root: root.clone(),
            name: name.to_string(),
            episodes: Vec::new(),
            raw: [0; ActionClass::COUNT],
            reports: None,
            confirm_delete: None,
        };
        if !crate::data::lerobot::written_by_pitlane(&root) {
            return Ok(panel);
        }
        // (A first episode cut short leaves a journal before there is a dataset.) The writer is
        // held only while recovering: recording takes it again.
        let writer = match Writer::open(&root) {
            Ok((mut writer, repair)) => {
                if !repair.is_empty() {
                    notices.push(Notice { text: format!("{}: {repair}", root.display()), error: false });
                }
                // (An empty journal is removed without a word, as before any frame was driven.)
                if let Some(recovery @ (Recovery::Kept { .. } | Recovery::AlreadySaved { .. })) = recover_journal(&mut writer, Unfinished::Keep)? {
                    notices.push(Notice { text: recovery.to_string(), error: false });
                }
                Some(writer)
            }
            // Another process records into it: show what it holds; recording here waits for it.
            Err(err @ crate::data::lerobot::DatasetError::Locked { .. }) => {
                notices.push(Notice { text: format!("{err}: recording into {name} is not possible until it stops"), error: true });
                None
            }
            Err(err) => return Err(err.into()),
        };
        let read;
        let dataset = match &writer {
            Some(w) => w.dataset(),
            None if root.join("meta/info.json").exists() => {
                read = crate::data::lerobot::Dataset::open(&root)?;
                &read
            }
            None => return Ok(panel),
        };
        panel.raw = dataset.class_histogram()?;
        let sources = dataset.whole_numbers_per_episode("source")?;
        panel.episodes = dataset
            .episodes
            .iter()
            .zip(sources)
            .map(|(row, frames)| {
                let meta = row.meta.clone().unwrap_or_default();
                let mut sources = [0; 3];
                for source in frames {
                    if let Some(n) = usize::try_from(source).ok().and_then(|s| sources.get_mut(s)) {
                        *n += 1;
                    }
                }
                EpisodeSummary { index: row.index, seed: meta.seed, frames: row.length, score: meta.score, ending: meta.ending, driver: meta.driver, sources }
            })
            .collect();
        Ok(panel)
    }

    /// A recorder for this dataset on its own thread (its reports come back through
    /// [`DatasetPanel::drain`]).
    pub fn recorder(&mut self) -> anyhow::Result<BackgroundRecorder> {
        let (writer, _) = Writer::open(&self.root)?;
        let (recorder, reports) = BackgroundRecorder::spawn(Recorder::new(writer, None, 0.0)?)?;
        self.reports = Some(reports);
        Ok(recorder)
    }

    pub fn drain(&mut self, notices: &mut Vec<Notice>) {
        let Some(reports) = &self.reports else { return };
        for report in reports.try_iter() {
            match report {
                Report::Saved(saved) => {
                    for (total, n) in self.raw.iter_mut().zip(saved.classes) {
                        *total += n;
                    }
                    notices.push(Notice {
                        text: format!(
                            "saved episode {} of {} (seed {}, {} frames, score {:.1})",
                            saved.index, self.name, saved.seed, saved.frames, saved.score
                        ),
                        error: false,
                    });
                    self.episodes.push(EpisodeSummary {
                        index: saved.index,
                        seed: saved.seed,
                        frames: saved.frames as i64,
                        score: saved.score,
                        ending: saved.ending,
                        driver: saved.driver,
                        sources: saved.sources,
                    });
                }
                Report::Failed(why) => notices.push(Notice {
                    text: format!("recording failed: {why}; run `pitlane dataset recover {}` to keep what was journaled", self.root.display()),
                    error: true,
                }),
            }
        }
    }

    /// The name of the folder recorded into (the name field may hold an edit not yet opened).
    pub fn root_name(&self) -> String {
        self.root.file_name().map_or_else(|| self.name.clone(), |n| n.to_string_lossy().into_owned())
    }

    pub fn balanced(&self) -> ClassHistogram {
        stats::balanced(&self.raw, stats::PAPER_ACCELERATE_DROP)
    }
}

/// One bar per action class, short class names under the bars.
pub fn class_chart(
    ui: &mut Ui,
    id: &str,
    title: &str,
    values: [f64; ActionClass::COUNT],
    color: impl Fn(ActionClass) -> egui::Color32,
    height: f32,
    y_max: f64,
) {
    let bars = ActionClass::ALL.iter().map(|&c| Bar::new(c.index() as f64, values[c.index()]).name(c.name()).fill(color(c)).width(0.7)).collect();
    Plot::new(id)
        .height(height)
        .width(ui.available_width().min(280.0))
        .allow_drag(false)
        .allow_zoom(false)
        .allow_scroll(false)
        .allow_boxed_zoom(false)
        // Room for the counts' digits, and labels allowed closer than egui_plot's default, so a
        // short chart keeps the numbers of its y axis.
        .custom_y_axes(vec![egui_plot::AxisHints::new_y().min_thickness(34.0).label_spacing(12.0..=40.0)])
        .show_grid([false, true])
        .include_y(0.0)
        .include_y(y_max)
        .include_x(-0.5)
        .include_x(ActionClass::COUNT as f64 - 0.5)
        .x_grid_spacer(egui_plot::uniform_grid_spacer(|_| [1.0, 1.0, 1.0]))
        // Seven labels in under 300 points: closer together than egui_plot's default allows.
        .custom_x_axes(vec![egui_plot::AxisHints::new_x().label_spacing(20.0..=30.0).formatter(|mark, _| {
            let i = mark.value.round();
            ActionClass::from_index(i as i64).filter(|_| (mark.value - i).abs() < 1e-6).map_or(String::new(), |c| short(c).to_string())
        })])
        .show(ui, |plot| plot.bar_chart(BarChart::new(title, bars)));
}

/// A class histogram with its total above it.
fn histogram_plot(ui: &mut Ui, id: &str, title: &str, histogram: &ClassHistogram, color: egui::Color32, height: f32) {
    ui.label(format!("{title}: {} frames", histogram.iter().sum::<u64>()));
    class_chart(ui, id, title, histogram.map(|n| n as f64), |_| color, height, 1.0);
}

/// A class name short enough to sit under its bar.
fn short(class: ActionClass) -> &'static str {
    match class {
        ActionClass::Left => "L",
        ActionClass::LeftBrake => "L+B",
        ActionClass::Right => "R",
        ActionClass::RightBrake => "R+B",
        ActionClass::Keep => "keep",
        ActionClass::Accelerate => "gas",
        ActionClass::Brake => "brk",
    }
}

impl DatasetPanel {
    /// The right-hand panel: the dataset's name, balance charts and the episode list.
    /// `crashes`: the setting for recorded episodes that leave the playfield, shown here.
    pub fn ui(&mut self, ui: &mut Ui, crashes: crate::drive::session::Crashes) -> Option<UiAction> {
        let mut action = None;
        egui::Panel::right("dataset").resizable(true).default_size(270.0).min_size(220.0).show(ui, |ui| {
            ui.heading("Dataset");
            ui.horizontal(|ui| {
                let label = ui.label("recordings/");
                let field = ui.add(egui::TextEdit::singleline(&mut self.name).desired_width(130.0)).labelled_by(label.id);
                let enter = field.lost_focus() && ui.input(|i| i.key_pressed(egui::Key::Enter));
                if ui.button("open").clicked() || enter {
                    action = Some(UiAction::OpenDataset(self.name.clone()));
                }
            });
            let n = self.episodes.len();
            ui.add(egui::Label::new(format!("{n} episode{} in {}", if n == 1 { "" } else { "s" }, self.root.display())).wrap());
            action = super::panels::crashes_ui(ui, crashes).or(action.take());
            ui.separator();
            ui.label("Action classes (Table 1 of the paper)");
            histogram_plot(ui, "balance_raw", "raw", &self.raw, egui::Color32::from_rgb(90, 140, 220), 120.0);
            histogram_plot(ui, "balance_balanced", "balanced (½ of Accelerate dropped)", &self.balanced(), egui::Color32::from_rgb(60, 170, 90), 120.0);
            ui.separator();
            ui.label("Episodes");
            if let Some(e) = self.confirm_delete.and_then(|k| self.episodes.iter().find(|e| e.index == k)) {
                let (index, question) = (e.index, format!("delete #{} (seed {}, {} frames)?", e.index, e.seed, e.frames));
                ui.horizontal_wrapped(|ui| {
                    ui.label(egui::RichText::new(question).strong());
                    if ui.button("yes, delete").clicked() {
                        action = Some(UiAction::DeleteEpisode(index));
                    }
                    if ui.button("no").clicked() {
                        self.confirm_delete = None;
                    }
                });
            }
            // One entry per episode, newest first, on two lines (the numbers, then who drove), so
            // a wide driver mix never widens the panel.
            egui::ScrollArea::vertical().id_salt("episodes").show(ui, |ui| {
                for e in self.episodes.iter().rev() {
                    ui.horizontal(|ui| {
                        if ui.small_button("review").clicked() {
                            action = Some(UiAction::Review(e.index));
                        }
                        if ui.small_button("delete").on_hover_text("remove this episode from the dataset (the later ones are renumbered)").clicked() {
                            self.confirm_delete = Some(e.index);
                        }
                        ui.label(egui::RichText::new(format!("#{} seed {}", e.index, e.seed)).strong());
                        ui.label(format!("{} frames, score {:.1}", e.frames, e.score)).on_hover_text(&e.ending);
                    });
                    ui.add(egui::Label::new(egui::RichText::new(e.drivers()).small()).wrap());
                    ui.separator();
                }
            });
        });
        action
    }
}
