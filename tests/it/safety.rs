//! Recorded data is never duplicated, lost or silently wrong: a save interrupted at every
//! filesystem operation in turn (an injected full disk, an injected kill, a real abort of the
//! binary), one writer per dataset, statistics kept per episode.

use crate::dataset::{copy_dir, frame, meta, scratch, written};
use crate::{fails, ok};
use pitlane::data::files::{self, Fault, FaultKind};
use pitlane::data::journal;
use pitlane::data::lerobot::{self, Dataset, DatasetError, FrameRecord, Recovery, Unfinished, Writer, recover_journal};
use pitlane::drive::Source;
use pitlane::drive::record::Recorder;
use pitlane::drive::session::{Ending, EpisodeEnd, EpisodeStart, Sink};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Every file of a dataset but Pitlane's own (`.pitlane/`), with its bytes.
fn snapshot(root: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    let mut out = BTreeMap::new();
    let mut stack = vec![root.to_path_buf()];
    while let Some(dir) = stack.pop() {
        for entry in std::fs::read_dir(&dir).into_iter().flatten().flatten() {
            let path = entry.path();
            if path.file_name().is_some_and(|n| n == lerobot::PITLANE_DIR) {
                continue;
            }
            if path.is_dir() {
                stack.push(path);
            } else {
                out.insert(path.strip_prefix(root).unwrap().to_path_buf(), std::fs::read(&path).unwrap());
            }
        }
    }
    out
}

fn driven(n: usize) -> Vec<FrameRecord> {
    (0..n).map(|i| frame(i + 100)).collect()
}

/// Records one episode of `frames` through the recorder, as `pitlane record` does, with `fault`
/// planned for its save (the operations of `episode_end`); what `episode_end` returned, and how
/// many operations it ran.
fn record_with_fault(root: &Path, seed: u64, frames: &[FrameRecord], fault: Option<Fault>) -> (anyhow::Result<()>, u64) {
    let (writer, repair) = Writer::open(root).unwrap();
    assert!(repair.is_empty(), "a clean dataset needs no repair: {repair}");
    let mut recorder = Recorder::new(writer, Some("expert"), 0.0).unwrap();
    recorder.episode_start(&EpisodeStart { seed, source: Source::Expert, driver_settings: serde_json::json!({}) }).unwrap();
    for f in frames {
        recorder.push(f.clone()).unwrap();
    }
    let end = EpisodeEnd {
        seed,
        ending: Ending::Saved,
        frames: frames.len() as u32,
        score: 1.0,
        tiles: 3,
        tiles_total: 300,
        driver_settings: serde_json::Value::Null,
    };
    files::inject(fault);
    let saved = recorder.episode_end(&end);
    let operations = files::operations();
    files::inject(None);
    // The process ends here (or was killed): its lock goes with it.
    drop(recorder);
    (saved, operations)
}

/// The next run: open (repairing), recover the journal if one is left, as `record` does first.
fn next_run(root: &Path) -> (Option<Recovery>, lerobot::Repair) {
    let (mut writer, repair) = Writer::open(root).unwrap();
    (recover_journal(&mut writer, Unfinished::Keep).unwrap(), repair)
}

fn assert_exactly_once(root: &Path, before: usize, seed: u64, frames: &[FrameRecord], what: &str) {
    let ds = Dataset::open(root).unwrap();
    assert_eq!(ds.episodes.len(), before + 1, "{what}: the episode is stored exactly once");
    let last = ds.episodes.last().unwrap();
    assert_eq!(last.meta.as_ref().unwrap().seed, seed, "{what}");
    assert_eq!(&ds.read_episode(last).unwrap(), frames, "{what}: the frames are the ones driven");
    let report = lerobot::check(root);
    assert!(report.errors.is_empty() && report.warnings.is_empty(), "{what}: {report:?}");
    assert!(!journal::journal_path(root).exists(), "{what}: no journal is left");
    let stored: serde_json::Value = serde_json::from_slice(&std::fs::read(root.join("meta/stats.json")).unwrap()).unwrap();
    assert_eq!(stored, ds.compute_stats().unwrap(), "{what}: stats.json is the episodes' statistics");
}

/// How many filesystem operations a clean save of `frames` into a copy of `base` has.
fn operations_of_a_save(base: Option<&Path>, name: &str, frames: &[FrameRecord]) -> u64 {
    let root = scratch(name).join("ds");
    if let Some(base) = base {
        copy_dir(base, &root);
    }
    let (saved, operations) = record_with_fault(&root, 1, frames, None);
    saved.unwrap();
    operations
}

#[test]
fn a_save_interrupted_at_any_operation_stores_the_episode_exactly_once() {
    let base = written("fault-base");
    // 12 frames: the appended dataset (32 frames) is one lerobot's loadcheck reads in compat.sh.
    let frames = driven(12);
    let mut points = 0;
    // The first episode of a new dataset, and an episode appended to one.
    for (case, base) in [("first", None), ("append", Some(base.as_path()))] {
        let n = operations_of_a_save(base, &format!("fault-{case}-count"), &frames);
        assert!(n >= 15, "{case}: a save has {n} operations");
        eprintln!("fault injection, {case}: a save has {n} filesystem operations");
        for kind in [FaultKind::NoSpace, FaultKind::Kill] {
            for at in 0..n {
                let what = format!("{case}, {kind:?} at operation {at} of {n}");
                let root = scratch(&format!("fault-{case}-{kind:?}-{at}")).join("ds");
                if let Some(base) = base {
                    copy_dir(base, &root);
                }
                let before = snapshot(&root);
                let episodes_before = if base.is_some() { 2 } else { 0 };
                let (saved, _) = record_with_fault(&root, 42, &frames, Some(Fault { kind, at }));
                // A full disk at a directory sync after the commit leaves a save that holds.
                let not_saved = saved.as_ref().err().and_then(|e| e.downcast_ref::<DatasetError>()).is_some_and(|e| matches!(e, DatasetError::NotSaved { .. }));
                match (&saved, kind) {
                    (Ok(()), FaultKind::Kill) => panic!("{what}: a killed save cannot report success"),
                    (Ok(()), _) => {}
                    (Err(err), _) if kind == FaultKind::NoSpace => {
                        assert!(format!("{err:#}").contains("disk is full"), "{what}: the message says what to free: {err:#}")
                    }
                    (Err(_), _) => {}
                }
                if not_saved && kind == FaultKind::NoSpace {
                    // Nothing of the failed save is left, and the episode waits in the journal.
                    assert_eq!(snapshot(&root), before, "{what}: the dataset is as it was");
                }
                if not_saved {
                    assert!(journal::journal_path(&root).exists(), "{what}: the journal keeps the episode");
                }
                let (recovery, _) = next_run(&root);
                match recovery {
                    Some(Recovery::Kept { frames: n, .. }) => assert_eq!(n, frames.len(), "{what}"),
                    // (A killed process reports nothing: only a live one's "not saved" must hold.)
                    Some(Recovery::AlreadySaved { .. }) | None => {
                        assert!(!(not_saved && kind == FaultKind::NoSpace), "{what}: a save that says it failed did not commit")
                    }
                    other => panic!("{what}: the journal was {other:?}"),
                }
                assert_exactly_once(&root, episodes_before, 42, &frames, &what);
                // And recovering again changes nothing.
                let again = snapshot(&root);
                assert_eq!(next_run(&root).0, None, "{what}");
                assert_eq!(snapshot(&root), again, "{what}: recovery is idempotent");
                points += 1;
            }
        }
    }
    eprintln!("fault injection: {points} interrupted saves, each recovered to exactly one episode");
}

#[test]
fn a_binary_aborted_at_any_save_operation_recovers_exactly_once() {
    // The real process dies (`abort`: no destructor, no clean-up) at the k-th filesystem
    // operation of its run, for every k until a run gets through.
    let base = scratch("abort-base").join("ds");
    ok(&["record", "--episodes", "1", "--seed", "3", "--max-steps", "12", "--render", "fast", "--out", base.to_str().unwrap()]);
    let mut k = 0;
    loop {
        let root = scratch(&format!("abort-{k}")).join("ds");
        copy_dir(&base, &root);
        let run = std::process::Command::new(env!("CARGO_BIN_EXE_pitlane"))
            .args(["record", "--episodes", "1", "--seed", "9", "--max-steps", "15", "--render", "fast", "--out", root.to_str().unwrap()])
            .env("PITLANE_FAULT", format!("abort:{k}"))
            .output()
            .unwrap();
        let r = root.to_str().unwrap();
        if run.status.success() {
            assert!(k > 10, "the run has {k} operations");
            eprintln!("abort injection: a record run has {k} filesystem operations; aborted at each, every one recovered");
            break;
        }
        assert!(!String::from_utf8_lossy(&run.stderr).contains("panicked"), "abort at {k}: {}", String::from_utf8_lossy(&run.stderr));
        ok(&["dataset", "recover", r, "--keep"]);
        let ds = Dataset::open(&root).unwrap();
        // Killed before the episode's journal had a frame, there is nothing to keep.
        let lengths: Vec<i64> = ds.episodes.iter().map(|e| e.length).collect();
        assert!(lengths == [12, 15] || lengths == [12], "abort at {k}: episodes {lengths:?}");
        assert!(ok(&["dataset", "check", r]).starts_with("ok:"), "abort at {k}");
        if k == 0 {
            assert_eq!(lengths, [12]);
        }
        k += 1;
        assert!(k < 200, "the run never got through");
    }
}

#[test]
fn one_writer_at_a_time_and_a_dead_writers_lock_is_taken_over() {
    let root = written("lock");
    let (first, _) = Writer::open(&root).unwrap();
    let err = Writer::open(&root).unwrap_err();
    assert!(matches!(err, DatasetError::Locked { .. }), "{err}");
    let text = err.to_string();
    assert!(text.contains("another process is writing") && text.contains("pid"), "the holder is named: {text}");
    // The command line refuses too, and touches nothing.
    let before = snapshot(&root);
    let stderr = fails(&["record", "--episodes", "1", "--max-steps", "5", "--out", root.to_str().unwrap()]);
    assert!(stderr.contains("another process is writing"), "{stderr}");
    assert_eq!(snapshot(&root), before);
    drop(first);
    // A lock file left by a process that died (it names a pid; no one holds the lock).
    std::fs::write(root.join(".pitlane/lock"), "`pitlane record` (pid 999999999)").unwrap();
    let (mut w, _) = Writer::open(&root).unwrap();
    w.append(meta(6), &driven(3)).unwrap();
    assert_eq!(Dataset::open(&root).unwrap().episodes.len(), 3);
}

#[test]
fn an_episode_already_in_the_index_is_never_stored_again() {
    let root = written("idempotent");
    let (mut w, _) = Writer::open(&root).unwrap();
    let mut m = meta(8);
    m.id = "0123456789abcdef0123456789abcdef".into();
    let first = w.append(m.clone(), &driven(4)).unwrap();
    let again = w.append(m, &driven(4)).unwrap();
    assert_eq!(first, again);
    assert_eq!(Dataset::open(&root).unwrap().episodes.len(), 3);
}

#[test]
fn a_data_file_in_the_way_is_never_written_over() {
    let root = written("in-the-way");
    let (mut w, _) = Writer::open(&root).unwrap();
    // Someone puts a file where the next episode's would go while the writer is open.
    let next = root.join("data/chunk-000/file-002.parquet");
    std::fs::write(&next, b"theirs").unwrap();
    let err = w.append(meta(9), &driven(3)).unwrap_err();
    assert!(matches!(err, DatasetError::NotSaved { .. }) && err.to_string().contains("never written over"), "{err}");
    assert_eq!(std::fs::read(&next).unwrap(), b"theirs");
    assert_eq!(Dataset::open(&root).unwrap().episodes.len(), 2);
}

#[test]
fn a_first_save_cut_short_is_recoverable_from_the_command_line() {
    // Killed after the first episode's index was committed but before info.json was written:
    // the folder holds no info.json, which used to make every command refuse it.
    let root = scratch("first-cut").join("ds");
    let frames = driven(5);
    let n = operations_of_a_save(None, "first-cut-count", &frames);
    for at in 0..n {
        let _ = std::fs::remove_dir_all(&root);
        let _ = record_with_fault(&root, 5, &frames, Some(Fault { kind: FaultKind::Kill, at }));
        if root.join("meta/info.json").exists() {
            continue;
        }
        let r = root.to_str().unwrap();
        let info = fails(&["dataset", "info", r]);
        assert!(info.contains("pitlane dataset recover"), "dataset info says what to do: {info}");
        ok(&["dataset", "recover", r, "--keep"]);
        assert_exactly_once(&root, 0, 5, &frames, &format!("kill at {at}"));
    }
}

#[test]
fn recover_does_not_create_a_folder_for_a_typo() {
    let dir = scratch("recover-typo");
    let typo = dir.join("no-such-dataset");
    let err = fails(&["dataset", "recover", typo.to_str().unwrap(), "--keep"]);
    assert!(err.contains("not a dataset"), "{err}");
    assert!(!typo.exists());
}

#[test]
fn statistics_are_kept_per_episode_and_aggregate_exactly() {
    let root = written("stats");
    let ds = Dataset::open(&root).unwrap();
    assert!(ds.episodes.iter().all(|e| e.stats.is_some() && e.image_histogram.is_some()));
    let stats = ds.compute_stats().unwrap();
    // Against the statistics of all 20 frames computed directly.
    let all: Vec<FrameRecord> = ds.episodes.iter().flat_map(|e| ds.read_episode(e).unwrap()).collect();
    for d in 0..7 {
        let v: Vec<f64> = all.iter().map(|f| f64::from(f.state[d])).collect();
        let mean = v.iter().sum::<f64>() / v.len() as f64;
        let std = (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / v.len() as f64).sqrt();
        let got = |k: &str| stats["observation.state"][k][d].as_f64().unwrap();
        assert!((got("mean") - mean).abs() < 1e-9 && (got("std") - std).abs() < 1e-9, "dim {d}: {} {}", got("mean"), got("std"));
        assert_eq!(got("min"), v.iter().copied().fold(f64::MAX, f64::min));
        assert_eq!(got("max"), v.iter().copied().fold(f64::MIN, f64::max));
    }
    assert_eq!(stats["index"]["count"][0], 20);
    assert_eq!(stats["task_index"]["max"][0], 0.0);
    // The stored file is that aggregate; a stale one is reported and rewritten.
    let stored = || -> serde_json::Value { serde_json::from_slice(&std::fs::read(root.join("meta/stats.json")).unwrap()).unwrap() };
    assert_eq!(stored(), stats);
    std::fs::write(root.join("meta/stats.json"), "{}").unwrap();
    let report = lerobot::check(&root);
    assert!(report.warnings.iter().any(|w| w.contains("stats.json") && w.contains("pitlane dataset recover")), "{report:?}");
    let (_w, repair) = Writer::open(&root).unwrap();
    assert!(repair.rewrote_meta);
    assert_eq!(stored(), stats);
}

#[test]
fn seeds_are_any_u64_and_read_back_equal() {
    let root = scratch("seeds").join("ds");
    let (mut w, _) = Writer::open(&root).unwrap();
    for seed in [u64::MAX, 1 << 63, 0] {
        w.append(meta(seed), &driven(2)).unwrap();
    }
    let seeds: Vec<u64> = Dataset::open(&root).unwrap().episodes.iter().map(|e| e.meta.as_ref().unwrap().seed).collect();
    assert_eq!(seeds, [u64::MAX, 1 << 63, 0]);
}

#[test]
fn appends_keep_the_info_fields_they_do_not_own() {
    let root = written("info-keep");
    let path = root.join("meta/info.json");
    let mut info: serde_json::Value = serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
    info["license"] = "CC-BY-4.0".into();
    info["robot_type"] = "my_car".into();
    std::fs::write(&path, serde_json::to_vec_pretty(&info).unwrap()).unwrap();
    let (mut w, _) = Writer::open(&root).unwrap();
    w.append(meta(7), &driven(2)).unwrap();
    let info: serde_json::Value = serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
    assert_eq!((info["license"].as_str(), info["robot_type"].as_str(), info["total_episodes"].as_i64()), (Some("CC-BY-4.0"), Some("my_car"), Some(3)));
}

// Inputs checked at the door.

#[test]
fn a_damaged_journal_record_is_reported_with_the_frames_kept() {
    let root = scratch("journal-damaged").join("ds");
    let (mut w, _) = Writer::open(&root).unwrap();
    let mut j = pitlane::data::journal::Journal::create(&root, &meta(4)).unwrap();
    for i in 0..6 {
        j.frame(&frame(i)).unwrap();
    }
    drop(j);
    // A flipped byte inside the fourth frame's record.
    let path = journal::journal_path(&root);
    let mut bytes = std::fs::read(&path).unwrap();
    let record = (bytes.len() - 200) / 6;
    let at = bytes.len() - 2 * record - record / 2;
    bytes[at] ^= 0x10;
    std::fs::write(&path, &bytes).unwrap();
    let found = journal::read(&root).unwrap().unwrap();
    assert!(found.damaged && found.dropped_bytes > 0 && found.frames.len() < 6, "{} frames, {} bytes dropped", found.frames.len(), found.dropped_bytes);
    let kept = found.frames.len();
    let recovery = recover_journal(&mut w, Unfinished::Keep).unwrap().unwrap();
    let text = recovery.to_string();
    assert!(text.contains(&format!("{kept} frames")) && text.contains("bytes of its journal"), "{text}");
}

#[test]
fn a_closed_stdout_ends_the_command_quietly() {
    let root = written("broken-pipe");
    let out = std::process::Command::new("sh")
        .arg("-c")
        .arg(format!("'{}' dataset info '{}' | head -c 1 >/dev/null", env!("CARGO_BIN_EXE_pitlane"), root.display()))
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!stderr.contains("panicked") && !stderr.contains("Broken pipe"), "{stderr}");
}

#[test]
fn seeds_near_u64_max_drive_and_evaluate() {
    let out = scratch("seed-max").join("ds");
    let max = u64::MAX.to_string();
    ok(&["record", "--episodes", "2", "--seed", &max, "--max-steps", "5", "--render", "off", "--out", out.to_str().unwrap()]);
    let seeds: Vec<u64> = Dataset::open(&out).unwrap().episodes.iter().map(|e| e.meta.as_ref().unwrap().seed).collect();
    assert_eq!(seeds, [u64::MAX, 0], "the seed plan wraps round");
    let r: serde_json::Value = serde_json::from_str(&ok(&["eval", "--driver", "expert", "--seeds", &max, "--steps", "5", "--json"])).unwrap();
    assert_eq!(r["episodes"][0]["seed"].as_u64(), Some(u64::MAX));
    let r: serde_json::Value =
        serde_json::from_str(&ok(&["eval", "--driver", "expert", "--seeds", &format!("18446744073709551614..{max}"), "--steps", "5", "--json"])).unwrap();
    assert_eq!(r["episodes"].as_array().unwrap().len(), 1);
    let err = fails(&["eval", "--driver", "expert", "--seeds", "0..18446744073709551615", "--steps", "5"]);
    assert!(err.contains("--episodes"), "a range too large to list says how to pick from it: {err}");
}

#[test]
fn settings_from_the_file_and_the_flags_are_checked_alike() {
    let dir = scratch("settings");
    let out = dir.join("ds");
    for (toml, key) in [
        ("[expert]\nlateral_accel = nan\n", "expert.lateral_accel"),
        ("[expert]\nmax_speed = -3.0\n", "expert.max_speed"),
        ("[expert]\nclass_gas_hold = -0.1\n", "expert.class_gas_hold"),
        ("[expert]\nclass_gas_hold = 1.5\n", "expert.class_gas_hold"),
        ("[assists.steering]\nrate = 0.0\n", "assists.steering.rate"),
        ("[gamepad]\ndeadzone = inf\n", "gamepad.deadzone"),
        ("[record]\nerase_seconds = -1\n", "record.erase_seconds"),
    ] {
        let config = dir.join("pitlane.toml");
        std::fs::write(&config, toml).unwrap();
        let err = fails(&["record", "--config", config.to_str().unwrap(), "--episodes", "1", "--max-steps", "5", "--out", out.to_str().unwrap()]);
        assert!(err.contains(key) && err.contains("pitlane.toml"), "{toml}: {err}");
        let err = fails(&["eval", "--driver", "expert", "--config", config.to_str().unwrap(), "--episodes", "1", "--steps", "5"]);
        assert!(err.contains(key), "{toml}: {err}");
    }
    let err = fails(&["record", "--steer-rate", "0", "--episodes", "1", "--max-steps", "5", "--out", out.to_str().unwrap()]);
    assert!(err.contains("--steer-rate") && err.contains("assists.steering.rate"), "the flag is held to the key's range: {err}");
    assert!(!out.join("meta/info.json").exists());
}

#[test]
fn checkpoints_that_cannot_drive_are_refused_on_load() {
    use pitlane::learn::checkpoint;
    let dir = scratch("checkpoint-validate");
    let bundled = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("assets/models/mynet.safetensors");
    let (_, vars, meta) = checkpoint::load(&bundled, None).unwrap();
    let refused = |name: &str, meta: &checkpoint::CheckpointMeta, vars: &candle_nn::VarMap, what: &str| {
        let path = dir.join(name);
        checkpoint::save(&path, vars, meta).unwrap();
        let err = checkpoint::load(&path, None).err().unwrap_or_else(|| panic!("{name} was accepted")).to_string();
        assert!(err.contains(what), "{name}: {err}");
        let err = fails(&["eval", "--model", path.to_str().unwrap(), "--episodes", "1", "--steps", "5"]);
        assert!(err.contains(what), "{name}: {err}");
    };
    let mut reordered = meta.clone();
    reordered.classes.swap(0, 1);
    refused("classes.safetensors", &reordered, &vars, "classes");
    let mut negative = meta.clone();
    negative.normalisation.std[2] = -1.0;
    refused("std.safetensors", &negative, &vars, "normalisation");
    {
        let data = vars.data().lock().unwrap();
        let (_, var) = data.iter().next().unwrap();
        let nan = candle_core::Tensor::full(f32::NAN, var.shape(), &candle_core::Device::Cpu).unwrap();
        var.set(&nan).unwrap();
    }
    refused("nan.safetensors", &meta, &vars, "NaN");
}

#[test]
fn training_refuses_what_would_make_a_silently_wrong_model() {
    let dir = scratch("train-door");
    let data = crate::pipeline::dataset().clone();
    let d = data.to_str().unwrap();
    let out = dir.join("m.safetensors");
    let o = out.to_str().unwrap();
    let train = |extra: &[&str]| {
        let mut args = vec!["train", "--data", d, "--arch", "mynet", "--input", "gray", "--epochs", "1", "--batch", "64", "--augment", "1"];
        args.extend_from_slice(extra);
        fails(&args)
    };
    let err = train(&["--lr", "1e30", "--out", o]);
    assert!(err.contains("diverged") && err.contains("--lr"), "{err}");
    assert!(!out.exists(), "no non-finite checkpoint is written");
    let err = fails(&["train", "--data", d, "--augment", "100000000", "--out", o]);
    assert!(err.contains("--augment") || err.contains("augment_copies"), "{err}");
    let err = train(&["--out", dir.join("no/such/dir/m.safetensors").to_str().unwrap()]);
    assert!(err.contains("does not exist"), "--out is checked before training: {err}");
    let err = fails(&["train", "--data", d, "--data", d, "--out", o]);
    assert!(err.contains("given twice"), "{err}");
    // A dataset whose sensors hold a NaN.
    let nan = dir.join("nan");
    let (mut w, _) = Writer::open(&nan).unwrap();
    let mut frames = driven(30);
    frames[4].state[3] = f32::NAN;
    w.append(meta(1), &frames).unwrap();
    drop(w);
    let err = fails(&["train", "--data", nan.to_str().unwrap(), "--out", o]);
    assert!(err.contains("non-finite"), "{err}");
}

#[test]
fn a_journal_without_its_header_can_still_be_discarded() {
    let root = written("journal-no-header");
    std::fs::create_dir_all(root.join(".pitlane")).unwrap();
    std::fs::write(journal::journal_path(&root), b"\x01garbage that is no record").unwrap();
    let r = root.to_str().unwrap();
    let err = fails(&["dataset", "recover", r, "--keep"]);
    assert!(err.contains("no readable header") && err.contains("--discard"), "{err}");
    let err = fails(&["record", "--episodes", "1", "--max-steps", "5", "--out", r]);
    assert!(err.contains("--discard"), "record says how to get past it: {err}");
    ok(&["dataset", "recover", r, "--discard"]);
    assert!(!journal::journal_path(&root).exists());
    ok(&["record", "--episodes", "1", "--max-steps", "5", "--out", r]);
    assert_eq!(Dataset::open(&root).unwrap().episodes.len(), 3);
}

#[test]
fn episodes_stored_without_statistics_get_them_at_the_next_save() {
    // A dataset of an older Pitlane: its index has no per-episode statistics or histograms.
    let root = written("legacy-stats");
    let index = root.join("meta/episodes/chunk-000/file-000.parquet");
    let columns: Vec<String> = crate::corpus::read_batch(&index).schema().fields().iter().map(|f| f.name().clone()).collect();
    for name in columns.iter().filter(|n| n.starts_with("stats/") || *n == "pitlane/image_histogram") {
        crate::corpus::set_column(&index, name, None);
    }
    let ds = Dataset::open(&root).unwrap();
    assert!(ds.episodes.iter().all(|e| e.stats.is_none() && e.image_histogram.is_none()));
    let from_frames = ds.compute_stats().unwrap();
    let (mut w, _) = Writer::open(&root).unwrap();
    w.append(meta(6), &driven(3)).unwrap();
    drop(w);
    let ds = Dataset::open(&root).unwrap();
    assert!(ds.episodes.iter().all(|e| e.stats.is_some() && e.image_histogram.is_some()), "the save stored them for every episode");
    let stored: serde_json::Value = serde_json::from_slice(&std::fs::read(root.join("meta/stats.json")).unwrap()).unwrap();
    assert_eq!(stored, ds.compute_stats_from_frames().unwrap(), "stats.json is the frames' statistics");
    assert_ne!(stored, from_frames, "and includes the new episode");
}

/// Three episodes of 12, 8 and 5 frames (seeds 4, 5, 6).
fn three_episodes(name: &str) -> PathBuf {
    let root = written(name);
    let (mut w, _) = Writer::open(&root).unwrap();
    w.append(meta(6), &(0..5).map(|i| frame(i + 50)).collect::<Vec<_>>()).unwrap();
    root
}

/// Each episode's seed and frames, in order.
fn episodes_of(root: &Path) -> Vec<(u64, Vec<FrameRecord>)> {
    let ds = Dataset::open(root).unwrap();
    ds.episodes.iter().map(|e| (e.meta.as_ref().unwrap().seed, ds.read_episode(e).unwrap())).collect()
}

#[test]
fn deleting_an_episode_renumbers_the_rest_and_is_all_or_nothing_at_every_operation() {
    let base = three_episodes("delete-base");
    let before = episodes_of(&base);
    let clean = scratch("delete-clean").join("ds");
    copy_dir(&base, &clean);
    files::inject(None);
    let (mut w, _) = Writer::open(&clean).unwrap();
    let deleted = w.delete_episodes(&[0], |_, _| {}).unwrap();
    let operations = files::operations();
    drop(w);
    assert_eq!(deleted.iter().map(|e| (e.index, e.length)).collect::<Vec<_>>(), vec![(0, 12)]);
    let after = episodes_of(&clean);
    assert_eq!(after, before[1..].to_vec(), "the other episodes, frame for frame, in order");
    let ds = Dataset::open(&clean).unwrap();
    assert_eq!(ds.episodes.iter().map(|e| (e.index, e.from, e.to)).collect::<Vec<_>>(), vec![(0, 0, 8), (1, 8, 13)], "renumbered from 0, contiguous");
    assert_eq!(ds.info["total_episodes"], 2);
    assert_eq!(ds.info["total_frames"], 13);
    let stored: serde_json::Value = serde_json::from_slice(&std::fs::read(clean.join("meta/stats.json")).unwrap()).unwrap();
    assert_eq!(stored, ds.compute_stats_from_frames().unwrap(), "stats.json describes what is left, as its frames say");
    assert_eq!(stored["index"]["max"][0], 12.0);
    let report = lerobot::check(&clean);
    assert!(report.errors.is_empty() && report.warnings.is_empty(), "{report:?}");
    // The files the delete replaced are gone: one data file per episode.
    let data_files = walk_files(&clean.join("data")).len();
    assert_eq!(data_files, 2);

    // Interrupted at each of its operations (full disk, kill): the next open finds the
    // dataset either as it was or with the episode deleted, never anything between, and
    // nothing left over.
    eprintln!("fault injection: a delete has {operations} filesystem operations");
    for kind in [FaultKind::NoSpace, FaultKind::Kill] {
        for at in 0..operations {
            let root = scratch("delete-fault").join("ds");
            copy_dir(&base, &root);
            let (mut w, _) = Writer::open(&root).unwrap();
            files::inject(Some(Fault { kind, at }));
            let result = w.delete_episodes(&[0], |_, _| {});
            files::inject(None);
            drop(w);
            let what = format!("{kind:?} at operation {at}");
            let (_w, _repair) = Writer::open(&root).unwrap();
            let now = episodes_of(&root);
            assert!(now == before || now == after[..], "{what}: {} episodes", now.len());
            if result.is_err() && kind == FaultKind::NoSpace && now == before {
                assert_eq!(snapshot(&root), snapshot(&base), "{what}: a delete that failed leaves the dataset as it was");
            }
            let report = lerobot::check(&root);
            assert!(report.errors.is_empty(), "{what}: {report:?}");
            assert_eq!(walk_files(&root.join("data")).len(), now.len(), "{what}: no data file is left over");
        }
    }
    // What cannot be deleted is refused, with the dataset untouched.
    let (mut w, _) = Writer::open(&clean).unwrap();
    let err = w.delete_episodes(&[2], |_, _| {}).unwrap_err().to_string();
    assert!(err.contains("has no episode 2 (its episodes are 0 to 1)"), "{err}");
    let err = w.delete_episodes(&[0, 1], |_, _| {}).unwrap_err().to_string();
    assert!(err.contains("remove the folder instead"), "{err}");
    drop(w);
    assert_eq!(episodes_of(&clean), after);
}

#[test]
fn pitlane_dataset_delete_removes_an_episode_from_the_command_line() {
    let root = three_episodes("delete-cli");
    let out = ok(&["dataset", "delete", root.to_str().unwrap(), "--episode", "1"]);
    assert!(out.contains("deleted episode 1 (8 frames)") && out.contains("2 episodes, 17 frames left"), "{out}");
    assert_eq!(episodes_of(&root).iter().map(|(seed, _)| *seed).collect::<Vec<_>>(), vec![4, 6]);
    let err = fails(&["dataset", "delete", root.to_str().unwrap(), "--episode", "7"]);
    assert!(err.contains("has no episode 7"), "{err}");
}

fn walk_files(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for entry in std::fs::read_dir(dir).into_iter().flatten().flatten() {
        let path = entry.path();
        if path.is_dir() {
            out.extend(walk_files(&path));
        } else {
            out.push(path);
        }
    }
    out
}
