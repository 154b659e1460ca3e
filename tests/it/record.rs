//! `pitlane record`, `eval` and `dataset` as a user runs them, including a SIGKILL mid-episode.

use crate::dataset::scratch;
use crate::{fails, ok, pitlane};
use pitlane::data::journal;
use pitlane::data::lerobot::{self, Dataset};
use std::path::Path;
use std::process::Command;

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn expert_recordings_append_with_contiguous_indices() {
    let out = scratch("record-append").join("demo");
    ok(&["record", "--driver", "expert", "--episodes", "2", "--seed", "3", "--max-steps", "40", "--out", s(&out)]);
    ok(&["record", "--driver", "expert", "--episodes", "1", "--seed", "10", "--max-steps", "30", "--out", s(&out)]);
    let ds = Dataset::open(&out).unwrap();
    let rows: Vec<(i64, i64, i64)> = ds.episodes.iter().map(|e| (e.index, e.from, e.to)).collect();
    assert_eq!(rows, vec![(0, 0, 40), (1, 40, 80), (2, 80, 110)]);
    let seeds: Vec<u64> = ds.episodes.iter().map(|e| e.meta.as_ref().unwrap().seed).collect();
    assert_eq!(seeds, vec![3, 4, 10]);
    let m = ds.episodes[0].meta.as_ref().unwrap();
    assert_eq!(m.driver, "expert");
    assert!(m.env.starts_with("CarRacing-v3"));
    assert!(m.settings.contains("lookahead_base"), "the expert's tuning is in the metadata: {}", m.settings);
    let frames = ds.read_episode(&ds.episodes[2]).unwrap();
    assert!(frames.iter().all(|f| f.source == 1 && !f.intervention));
    assert!(frames.last().unwrap().done && !frames[0].done);
    assert_eq!(lerobot::decode_png(&frames[20].image_png).unwrap().len(), 96 * 96 * 3);
    let report = lerobot::check(&out);
    assert!(report.errors.is_empty(), "{:?}", report.errors);

    let info: serde_json::Value = serde_json::from_str(&ok(&["dataset", "info", s(&out), "--json"])).unwrap();
    assert_eq!(info["episodes"], 3);
    assert_eq!(info["frames"], 110);
    assert_eq!(info["class_histogram"].as_object().unwrap().values().map(|v| v.as_u64().unwrap()).sum::<u64>(), 110);
    assert_eq!(info["scores"].as_array().unwrap().len(), 3);
    assert!(ok(&["dataset", "check", s(&out)]).starts_with("ok:"));
}

#[test]
fn erase_last_drops_the_end_of_each_episode() {
    let out = scratch("record-erase").join("ds");
    ok(&["record", "--episodes", "1", "--seed", "1", "--max-steps", "100", "--erase-last", "1.5", "--render", "off", "--out", s(&out)]);
    let ds = Dataset::open(&out).unwrap();
    assert_eq!(ds.episodes[0].length, 25);
    assert_eq!(ds.episodes[0].meta.as_ref().unwrap().erased_frames, 75);
}

#[test]
fn keyboard_scripts_drive_through_the_assists() {
    let dir = scratch("record-keys");
    let keys = dir.join("keys.txt");
    std::fs::write(&keys, "0 +up\n30 +left\n40 -left\n60 -up\n60 +down\n").unwrap();
    let config = dir.join("pitlane.toml");
    std::fs::write(&config, "[assists.throttle]\nrate = 5.0\n[assists.gas_cut]\nsteer_threshold = 0.3\n").unwrap();
    let out = dir.join("ds");
    ok(&[
        "record",
        "--driver",
        "keyboard",
        "--keys",
        s(&keys),
        "--config",
        s(&config),
        "--no-realtime",
        "--episodes",
        "1",
        "--seed",
        "2",
        "--max-steps",
        "70",
        "--out",
        s(&out),
    ]);
    let ds = Dataset::open(&out).unwrap();
    let frames = ds.read_episode(&ds.episodes[0]).unwrap();
    assert!(frames.iter().all(|f| f.source == 0), "a person drove");
    let gas: Vec<f32> = frames.iter().map(|f| f.action[1]).collect();
    assert!((gas[0] - 0.1).abs() < 1e-6 && (gas[4] - 0.5).abs() < 1e-6 && gas[12] == 1.0, "throttle ramps at 5/s: {:?}", &gas[..12]);
    let steer: Vec<f32> = frames.iter().map(|f| f.action[0]).collect();
    assert!(steer[30] < 0.0 && steer[39] < steer[31], "steering ramps left: {:?}", &steer[28..42]);
    assert!(frames[39].action[1] == 0.0 && steer[39] < -0.3, "gas cut while turning");
    assert!((frames[65].action[2] - 1.0).abs() < 1e-6, "brake boosted to 1.0");
    assert_eq!(frames[65].class, pitlane::data::codec::ActionClass::Brake as i64);
    let settings: serde_json::Value = serde_json::from_str(&ds.episodes[0].meta.as_ref().unwrap().settings).unwrap();
    assert_eq!(settings["assists"]["gas_cut"]["steer_threshold"], 0.3);
    assert_eq!(ds.episodes[0].meta.as_ref().unwrap().driver, "keyboard");
}

#[test]
fn bad_input_gets_clear_errors() {
    let dir = scratch("record-errors");
    let out = dir.join("ds");
    let err = fails(&["record", "--driver", "keyboard", "--out", s(&out)]);
    assert!(err.contains("--keys"), "{err}");
    let bad = dir.join("bad.toml");
    std::fs::write(&bad, "[assists]\nturbo = true\n").unwrap();
    let err = fails(&["record", "--config", s(&bad), "--out", s(&out)]);
    assert!(err.contains("bad.toml") && err.contains("turbo"), "{err}");
    let err = fails(&["record", "--episodes", "0", "--out", s(&out)]);
    assert!(err.contains("--episodes"), "{err}");
    let err = fails(&["eval", "--seeds", "9..3"]);
    assert!(err.contains("empty"), "{err}");
    let err = fails(&["eval", "--episodes", "5", "--seeds", "0..2"]);
    assert!(err.contains("needs 5 seeds"), "{err}");
    let err = fails(&["dataset", "info", s(&dir)]);
    assert!(err.contains("not a LeRobot dataset"), "{err}");
    assert!(!out.join("meta/info.json").exists(), "nothing was recorded by failed runs");
}

#[test]
fn eval_prints_the_protocol_json() {
    let r: serde_json::Value = serde_json::from_str(&ok(&["eval", "--driver", "expert", "--episodes", "2", "--seeds", "20..30", "--json"])).unwrap();
    let episodes = r["episodes"].as_array().unwrap();
    assert_eq!(episodes.iter().map(|e| e["seed"].as_u64().unwrap()).collect::<Vec<_>>(), vec![20, 21]);
    for key in ["seed", "score", "steps", "tiles", "lap_finished"] {
        assert!(!episodes[0][key].is_null(), "{key}");
    }
    let mean = (episodes[0]["score"].as_f64().unwrap() + episodes[1]["score"].as_f64().unwrap()) / 2.0;
    assert!((r["mean"].as_f64().unwrap() - mean).abs() < 1e-9);
    assert!(r["std"].as_f64().unwrap() >= 0.0);
}

/// Frames in the journal of `root` right now.
fn journaled(root: &Path) -> usize {
    journal::read(root).ok().flatten().map_or(0, |r| r.frames.len())
}

#[test]
fn a_killed_recording_loses_at_most_the_last_second() {
    // Kept under target/tmp so CI can run lerobot's loader on it afterwards.
    let out = scratch("killed").join("ds");
    let mut child = Command::new(env!("CARGO_BIN_EXE_pitlane"))
        .args(["record", "--driver", "expert", "--realtime", "--episodes", "3", "--seed", "0", "--max-steps", "60", "--out", s(&out)])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    // Wait until the first episode is saved and the second has been driven for 2 s.
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(60);
    let mut before = 0;
    while std::time::Instant::now() < deadline {
        if Dataset::open(&out).is_ok_and(|d| d.episodes.len() == 1) {
            before = journaled(&out);
            if (40..55).contains(&before) {
                break;
            }
        }
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    assert!(before >= 40, "the recording never got far enough ({before} frames)");
    child.kill().unwrap(); // SIGKILL: no destructor, no flush runs
    child.wait().unwrap();

    // A journal is waiting; the next record refuses to start over it without a decision.
    assert!(lerobot::check(&out).warnings.iter().any(|w| w.contains("unfinished")));
    let after = journaled(&out);
    // Everything journaled before the kill survived; the process drove at most a few more
    // frames in the milliseconds between reading the journal and the kill.
    assert!(after >= before, "journaled {before} frames, {after} survived");
    ok(&["dataset", "recover", s(&out), "--keep"]);
    let ds = Dataset::open(&out).unwrap();
    assert_eq!(ds.episodes.len(), 2);
    assert_eq!(ds.episodes[0].length, 60, "the saved episode is intact");
    assert_eq!(ds.episodes[1].length as usize, after);
    let m = ds.episodes[1].meta.as_ref().unwrap();
    assert!(m.recovered && m.seed == 1);
    let report = lerobot::check(&out);
    assert!(report.errors.is_empty() && report.warnings.is_empty(), "{report:?}");
    // Recording goes on: indices stay contiguous after the recovered episode.
    ok(&["record", "--episodes", "1", "--seed", "5", "--max-steps", "35", "--out", s(&out)]);
    let ds = Dataset::open(&out).unwrap();
    assert_eq!((ds.episodes[2].from, ds.episodes[2].to), (60 + after as i64, 95 + after as i64));
}

#[test]
fn record_recovers_an_unfinished_episode_itself() {
    let out = scratch("record-resume").join("ds");
    ok(&["record", "--episodes", "1", "--seed", "0", "--max-steps", "20", "--out", s(&out)]);
    let mut j = journal::Journal::create(&out, &pitlane::data::lerobot::EpisodeMeta { seed: 77, ..Default::default() }).unwrap();
    let frames = Dataset::open(&out).unwrap();
    let one = frames.read_episode(&frames.episodes[0]).unwrap();
    for f in &one[..5] {
        j.frame(f).unwrap();
    }
    drop(j);
    let run = pitlane(&["record", "--episodes", "1", "--seed", "1", "--max-steps", "20", "--out", s(&out)]);
    assert!(run.status.success());
    assert!(String::from_utf8_lossy(&run.stderr).contains("recovered the unfinished episode"), "the user is told");
    let ds = Dataset::open(&out).unwrap();
    assert_eq!(ds.episodes.iter().map(|e| e.length).collect::<Vec<_>>(), vec![20, 5, 20]);
    let mut j = journal::Journal::create(&out, &pitlane::data::lerobot::EpisodeMeta { seed: 78, ..Default::default() }).unwrap();
    j.frame(&one[0]).unwrap();
    drop(j);
    let run = pitlane(&["record", "--episodes", "1", "--seed", "2", "--max-steps", "20", "--discard-unfinished", "--out", s(&out)]);
    assert!(String::from_utf8_lossy(&run.stderr).contains("discarded"));
    assert_eq!(Dataset::open(&out).unwrap().episodes.len(), 4);
}
