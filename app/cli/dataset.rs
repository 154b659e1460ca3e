//! `pitlane dataset info | check | recover | delete`.

use crate::data::codec::ActionClass;
use crate::data::journal;
use crate::data::lerobot::{self, Dataset};
use std::path::{Path, PathBuf};

pub fn info(root: &Path, json: bool) -> anyhow::Result<()> {
    let dataset = Dataset::open(root).map_err(|err| {
        if journal::journal_path(root).exists() {
            anyhow::anyhow!("{err}\nan unfinished episode waits in its journal: `pitlane dataset recover {} --keep` saves it", root.display())
        } else if root.join(lerobot::PITLANE_DIR).is_dir() {
            anyhow::anyhow!("{err}\na save into it was interrupted: `pitlane dataset recover {}` completes it", root.display())
        } else {
            err.into()
        }
    })?;
    let histogram = dataset.class_histogram()?;
    let scores: Vec<Option<f64>> = dataset.episodes.iter().map(|e| e.meta.as_ref().map(|m| m.score)).collect();
    let unfinished = journal::read(root).ok().flatten().map(|r| r.frames.len());
    if json {
        let classes: serde_json::Map<String, serde_json::Value> =
            ActionClass::ALL.iter().map(|c| (c.name().to_string(), histogram[c.index()].into())).collect();
        let out = serde_json::json!({
            "episodes": dataset.episodes.len(),
            "frames": dataset.total_frames(),
            "class_histogram": classes,
            "scores": scores,
            "episode_list": dataset.episodes.iter().map(|e| serde_json::json!({
                "episode_index": e.index, "length": e.length, "seed": e.meta.as_ref().map(|m| m.seed),
                "driver": e.meta.as_ref().map(|m| m.driver.clone()), "score": e.meta.as_ref().map(|m| m.score),
                "ending": e.meta.as_ref().map(|m| m.ending.clone()), "recovered": e.meta.as_ref().map(|m| m.recovered),
            })).collect::<Vec<_>>(),
            "unfinished_episode_frames": unfinished,
        });
        println!("{out}");
        return Ok(());
    }
    println!(
        "{}: {} episodes, {} frames ({:.1} s at {} fps)",
        root.display(),
        dataset.episodes.len(),
        dataset.total_frames(),
        dataset.total_frames() as f64 / f64::from(lerobot::FPS),
        lerobot::FPS
    );
    println!("\n{:>7} {:>6} {:>10} {:>9} {:>8} {:<14}", "episode", "frames", "seed", "driver", "score", "ending");
    for e in &dataset.episodes {
        match &e.meta {
            Some(m) => println!(
                "{:>7} {:>6} {:>10} {:>9} {:>8.1} {:<14}{}",
                e.index,
                e.length,
                m.seed,
                m.driver,
                m.score,
                m.ending,
                if m.recovered { " (recovered)" } else { "" }
            ),
            None => println!("{:>7} {:>6} {:>10} {:>9} {:>8} {:<14}", e.index, e.length, "-", "-", "-", "-"),
        }
    }
    let total: u64 = histogram.iter().sum();
    println!("\naction classes:");
    for class in ActionClass::ALL {
        let n = histogram[class.index()];
        let share = if total > 0 { n as f64 / total as f64 } else { 0.0 };
        println!("  {:<12} {:>7} {:>5.1}% {}", class.name(), n, 100.0 * share, "#".repeat((share * 50.0).round() as usize));
    }
    if let Some(frames) = unfinished {
        println!("\nan unfinished episode ({frames} frames) waits in the journal: `pitlane dataset recover {} --keep` or `--discard`", root.display());
    }
    Ok(())
}

/// Validates a dataset; prints every problem found. Errors make it fail; warnings do not.
pub fn check(root: &Path, json: bool) -> anyhow::Result<bool> {
    let report = lerobot::check(root);
    if json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        for w in &report.warnings {
            println!("warning: {w}");
        }
        for e in &report.errors {
            println!("error: {e}");
        }
        if report.errors.is_empty() {
            println!("ok: {} is a valid LeRobot v3.0 dataset ({} episodes, {} frames)", root.display(), report.episodes, report.frames);
        } else {
            println!("{} problem(s) found in {}", report.errors.len(), root.display());
        }
    }
    Ok(report.errors.is_empty())
}

/// Completes an interrupted save and keeps (or discards) the unfinished episode. Never creates
/// a dataset where there is none.
pub fn recover(root: &Path, keep: bool) -> anyhow::Result<()> {
    if !lerobot::written_by_pitlane(root) {
        anyhow::bail!("{} is not a dataset Pitlane has written to (no meta/info.json, no .pitlane/): check the path", root.display());
    }
    let (mut writer, repair) = lerobot::Writer::open(root)?;
    if !repair.is_empty() {
        println!("{}: {repair}", root.display());
    }
    match lerobot::recover_journal(&mut writer, if keep { lerobot::Unfinished::Keep } else { lerobot::Unfinished::Discard })? {
        Some(recovery) => println!("{recovery}"),
        None if repair.is_empty() => println!("{} has no unfinished episode; nothing to do", root.display()),
        None => {}
    }
    Ok(())
}

/// `pitlane dataset …`.
#[derive(clap::Subcommand)]
pub enum DatasetCommand {
    /// Episodes, frames, action-class histogram and score per episode.
    Info(InfoArgs),
    /// Validate a dataset written by anyone against what lerobot 0.6.1 and Rerun need; exits 1 if it has errors.
    Check(CheckArgs),
    /// Complete an interrupted save, then keep (--keep) or delete (--discard) the unfinished episode of a crashed recording.
    Recover(RecoverArgs),
    /// Delete episodes; the others are renumbered from 0 and the statistics updated, as
    /// lerobot-edit-dataset's delete_episodes does (but in place, in one commit).
    Delete(DeleteArgs),
}

#[derive(clap::Args)]
pub struct DeleteArgs {
    pub dir: PathBuf,
    /// The episode to delete (its episode_index, as `dataset info` lists it); repeat for more.
    #[arg(long = "episode", required = true)]
    pub episodes: Vec<i64>,
}

#[derive(clap::Args)]
pub struct InfoArgs {
    pub dir: PathBuf,
    /// Keys `episodes`, `frames`, `class_histogram`, `scores`, `episode_list`.
    #[arg(long)]
    pub json: bool,
}

#[derive(clap::Args)]
pub struct CheckArgs {
    pub dir: PathBuf,
    #[arg(long)]
    pub json: bool,
}

#[derive(clap::Args)]
pub struct RecoverArgs {
    pub dir: PathBuf,
    #[arg(long, conflicts_with = "discard", required_unless_present = "discard")]
    pub keep: bool,
    #[arg(long)]
    pub discard: bool,
}

pub fn run(command: DatasetCommand) -> anyhow::Result<()> {
    match command {
        DatasetCommand::Info(a) => info(&a.dir, a.json),
        DatasetCommand::Check(a) => {
            if check(&a.dir, a.json)? {
                Ok(())
            } else {
                anyhow::bail!("{} is not a valid dataset (problems listed above)", a.dir.display())
            }
        }
        DatasetCommand::Recover(a) => recover(&a.dir, a.keep),
        DatasetCommand::Delete(a) => delete(&a.dir, &a.episodes),
    }
}

/// `pitlane dataset delete DIR --episode K …`.
pub fn delete(root: &Path, episodes: &[i64]) -> anyhow::Result<()> {
    if !root.join("meta/info.json").exists() {
        anyhow::bail!("{} is not a dataset (no meta/info.json): check the path", root.display());
    }
    let (mut writer, repair) = lerobot::Writer::open(root)?;
    if !repair.is_empty() {
        println!("{}: {repair}", root.display());
    }
    // The episodes after the first deleted one are written again, renumbered: a bar when many.
    let bar = indicatif::ProgressBar::hidden();
    bar.set_style(
        indicatif::ProgressStyle::with_template("renumbering the episodes after it [{bar:30}] {pos}/{len}")
            .map_or_else(|_| indicatif::ProgressStyle::default_bar(), |s| s.progress_chars("=> ")),
    );
    let deleted = writer.delete_episodes(episodes, |done, total| {
        if bar.is_hidden() && total > 20 {
            bar.set_draw_target(indicatif::ProgressDrawTarget::stderr());
            bar.set_length(total as u64);
        }
        bar.set_position(done as u64);
    })?;
    bar.finish_and_clear();
    let frames: i64 = deleted.iter().map(|e| e.length).sum();
    let list: Vec<String> = deleted.iter().map(|e| e.index.to_string()).collect();
    let dataset = writer.dataset();
    println!(
        "deleted episode{} {} ({frames} frames) from {}: {} episodes, {} frames left",
        if deleted.len() == 1 { "" } else { "s" },
        list.join(", "),
        root.display(),
        dataset.episodes.len(),
        dataset.total_frames()
    );
    Ok(())
}
