//! `pitlane dataset info | check | recover`.

use crate::data::codec::ActionClass;
use crate::data::journal;
use crate::data::lerobot::{self, Dataset};
use std::path::Path;

pub fn info(root: &Path, json: bool) -> anyhow::Result<()> {
    let dataset = Dataset::open(root).map_err(|err| {
        if journal::journal_path(root).exists() {
            anyhow::anyhow!("{err}\nan unfinished episode waits in its journal: `pitlane dataset recover {} --keep` saves it", root.display())
        } else if root.join(".pitlane").is_dir() {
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
    let ours = root.join("meta/info.json").exists() || root.join(".pitlane").is_dir() || root.join("meta/episodes").is_dir();
    if !ours {
        anyhow::bail!("{} is not a dataset Pitlane has written to (no meta/info.json, no .pitlane/): check the path", root.display());
    }
    let (mut writer, repair) = lerobot::Writer::open(root)?;
    if !repair.is_empty() {
        println!("{}: {repair}", root.display());
    }
    match lerobot::recover_journal(&mut writer, keep)? {
        Some(recovery) => println!("{recovery}"),
        None if repair.is_empty() => println!("{} has no unfinished episode; nothing to do", root.display()),
        None => {}
    }
    Ok(())
}

/// `pitlane bench save`: how long a save takes as the dataset grows.
pub fn bench_save(episodes: usize, frames: usize, out: &Path, keep: bool) -> anyhow::Result<()> {
    use crate::data::lerobot::{EpisodeMeta, FrameRecord};
    use std::time::Instant;
    if episodes == 0 || frames == 0 || frames > 100_000 {
        anyhow::bail!("--episodes must be at least 1 and --frames within 1..=100000");
    }
    if out.exists() {
        anyhow::bail!("{} exists: the benchmark builds its dataset in a new folder", out.display());
    }
    // One episode of real observations (random driving), saved again and again.
    let mut env = crate::render::new_env(crate::sim::EnvConfig::default(), crate::render::ObsMode::Fast);
    let mut rng = crate::sim::rng::Pcg64::from_seed(7);
    env.reset(Some(7));
    let mut records = Vec::with_capacity(frames);
    for _ in 0..frames {
        let action = [rng.uniform(-1.0, 1.0), rng.uniform(0.0, 1.0), 0.0];
        let step = env.step(crate::sim::env::Action::Continuous(action))?;
        let class = crate::data::codec::ActionClass::of(action);
        records.push(FrameRecord {
            image_png: lerobot::encode_png(&step.obs).map_err(anyhow::Error::msg)?,
            state: step.sensors.map(|v| v as f32),
            action: action.map(|v| v as f32),
            class: class.index() as i64,
            reward: step.reward as f32,
            done: false,
            source: 1,
            intervention: false,
        });
    }
    let (mut writer, _) = lerobot::Writer::open(out)?;
    let bar = indicatif::ProgressBar::new(episodes as u64);
    let mut times = Vec::with_capacity(episodes);
    for i in 0..episodes {
        let started = Instant::now();
        writer.append(EpisodeMeta { seed: i as u64, driver: "bench".into(), ..EpisodeMeta::default() }, &records)?;
        times.push(started.elapsed().as_secs_f64() * 1e3);
        bar.inc(1);
    }
    bar.finish_and_clear();
    let started = Instant::now();
    writer.dataset().compute_stats_from_frames()?;
    let reread = started.elapsed().as_secs_f64() * 1e3;
    let bytes: u64 = walk_size(out);
    println!("saving {episodes} episodes of {frames} frames ({:.0} MB in all):", bytes as f64 / 1e6);
    for k in [1, 2, 10, 100, 250, 500, 1000, episodes].into_iter().filter(|&k| k <= episodes).collect::<std::collections::BTreeSet<_>>() {
        let around = &times[k.saturating_sub(3).max(1) - 1..(k + 2).min(episodes)];
        let mut sorted = around.to_vec();
        sorted.sort_by(f64::total_cmp);
        println!("  save #{k:<5} {:7.1} ms (median of saves {}..={})", sorted[sorted.len() / 2], k.saturating_sub(3).max(1), (k + 2).min(episodes));
    }
    println!("re-reading every data file for stats.json at episode {episodes} (each save before statistics were kept per episode): {reread:.1} ms");
    if !keep {
        drop(writer);
        std::fs::remove_dir_all(out)?;
    }
    Ok(())
}

fn walk_size(dir: &Path) -> u64 {
    std::fs::read_dir(dir)
        .into_iter()
        .flatten()
        .flatten()
        .map(|e| if e.path().is_dir() { walk_size(&e.path()) } else { e.metadata().map_or(0, |m| m.len()) })
        .sum()
}
