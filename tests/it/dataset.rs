//! The LeRobot v3.0 writer/reader, the journal and the dataset checker (library level).

use pitlane::data::journal::{self, Journal};
use pitlane::data::lerobot::{self, Dataset, EpisodeMeta, FrameRecord, Recovery, Unfinished, Writer, recover_journal};
use std::path::PathBuf;

/// An empty directory under cargo's target/tmp for one test.
pub fn scratch(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("it-{name}"));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

pub fn frame(i: usize) -> FrameRecord {
    let rgb: Vec<u8> = (0..96 * 96 * 3).map(|p| ((p * 7 + i * 13) % 256) as u8).collect();
    FrameRecord {
        image_png: lerobot::encode_png(&rgb).unwrap(),
        state: [i as f32, 1.0, 2.0, 3.0, 4.0, -0.1, 0.5],
        action: [-0.5, 0.0, (i % 2) as f32],
        class: (i % 7) as i64,
        reward: 3.5 - 0.1,
        done: false,
        source: 1,
        intervention: i == 3,
    }
}

pub fn meta(seed: u64) -> EpisodeMeta {
    EpisodeMeta {
        seed,
        env: lerobot::ENV_NAME.into(),
        driver: "expert".into(),
        settings: "{}".into(),
        score: 12.5,
        ending: "saved".into(),
        ..EpisodeMeta::default()
    }
}

pub fn copy_dir(from: &std::path::Path, to: &std::path::Path) {
    for entry in std::fs::read_dir(from).unwrap() {
        let entry = entry.unwrap();
        let target = to.join(entry.file_name());
        if entry.file_type().unwrap().is_dir() {
            std::fs::create_dir_all(&target).unwrap();
            copy_dir(&entry.path(), &target);
        } else {
            std::fs::copy(entry.path(), target).unwrap();
        }
    }
}

/// A two-episode dataset (12 and 8 frames, seeds 4 and 5).
pub fn written(name: &str) -> PathBuf {
    let root = scratch(name).join("ds");
    let (mut w, _) = Writer::open(&root).unwrap();
    w.append(meta(4), &(0..12).map(frame).collect::<Vec<_>>()).unwrap();
    w.append(meta(5), &(0..8).map(frame).collect::<Vec<_>>()).unwrap();
    root
}

#[test]
fn the_reader_reads_the_reference_template() {
    let root = crate::reference("lerobot-v3-template/minimal");
    let ds = Dataset::open(&root).unwrap();
    assert_eq!(ds.episodes.iter().map(|e| e.length).collect::<Vec<_>>(), vec![30, 20]);
    assert_eq!(ds.total_frames(), 50);
    assert!(ds.episodes[0].meta.is_none(), "not written by Pitlane");
    let frames = ds.read_episode(&ds.episodes[1]).unwrap();
    assert_eq!(frames.len(), 20);
    assert_eq!(lerobot::decode_png(&frames[0].image_png).unwrap().len(), 96 * 96 * 3);
    let report = lerobot::check(&root);
    assert!(report.errors.is_empty(), "{:?}", report.errors);
    assert_eq!(ds.class_histogram().unwrap().iter().sum::<u64>(), 50);
    // Stats of a foreign dataset are computed by decoding its images.
    let stats = ds.compute_stats().unwrap();
    assert_eq!(stats["observation.image"]["mean"].as_array().unwrap().len(), 3);
}

#[test]
fn written_episodes_read_back_identically_with_global_indices() {
    let root = written("roundtrip");
    let ds = Dataset::open(&root).unwrap();
    assert_eq!(ds.episodes.len(), 2);
    assert_eq!((ds.episodes[1].from, ds.episodes[1].to, ds.episodes[1].file), (12, 20, 1));
    assert_eq!(ds.episodes[1].meta.as_ref().unwrap().seed, 5);
    assert_eq!(ds.read_episode(&ds.episodes[0]).unwrap(), (0..12).map(frame).collect::<Vec<_>>());
    assert_eq!(ds.read_episode(&ds.episodes[1]).unwrap(), (0..8).map(frame).collect::<Vec<_>>());
    let report = lerobot::check(&root);
    assert!(report.errors.is_empty() && report.warnings.is_empty(), "{report:?}");

    let info: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(root.join("meta/info.json")).unwrap()).unwrap();
    assert_eq!((info["total_frames"].as_i64(), info["total_episodes"].as_i64()), (Some(20), Some(2)));
    let stats: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(root.join("meta/stats.json")).unwrap()).unwrap();
    for feature in ["observation.image", "observation.state", "action", "action.class", "next.reward", "index", "timestamp"] {
        for key in ["min", "max", "mean", "std", "count", "q01", "q10", "q50", "q90", "q99"] {
            assert!(stats[feature][key].is_array(), "{feature}.{key}");
        }
    }
    assert_eq!(stats["observation.state"]["max"][0], 11.0);
    assert_eq!(stats["index"]["max"][0], 19.0);
    assert_eq!(stats["action.class"]["count"][0], 20);
    assert_eq!(stats["observation.image"]["count"][0], 20);
    let image_max = &stats["observation.image"]["max"];
    assert_eq!(image_max.as_array().unwrap().len(), 3);
    assert!(image_max[0][0][0].as_f64().unwrap() <= 1.0, "images on the 0..1 scale");
}

#[test]
fn a_new_dataset_refuses_a_non_empty_directory() {
    let dir = scratch("nonempty");
    std::fs::write(dir.join("notes.txt"), "mine").unwrap();
    let err = Writer::open(&dir).unwrap_err().to_string();
    assert!(err.contains("not empty"), "{err}");
    assert_eq!(std::fs::read_to_string(dir.join("notes.txt")).unwrap(), "mine");
}

#[test]
fn the_checker_reports_broken_files_without_panicking() {
    let good = written("check-good");
    let case = |name: &str, damage: &dyn Fn(&std::path::Path)| -> Vec<String> {
        let root = scratch(&format!("check-{name}"));
        copy_dir(&good, &root);
        damage(&root);
        let report = lerobot::check(&root);
        assert!(!report.errors.is_empty(), "{name}: no error reported");
        report.errors
    };
    let data = "data/chunk-000/file-001.parquet";
    let errors = case("truncated", &|r| {
        let bytes = std::fs::read(r.join(data)).unwrap();
        std::fs::write(r.join(data), &bytes[..bytes.len() / 2]).unwrap();
    });
    assert!(errors[0].contains("file-001.parquet") && errors[0].contains("truncated"), "{errors:?}");
    let errors = case("frames", &|r| {
        let path = r.join("meta/info.json");
        let text = std::fs::read_to_string(&path).unwrap().replace("\"total_frames\": 20", "\"total_frames\": 25");
        std::fs::write(path, text).unwrap();
    });
    assert!(errors.iter().any(|e| e.contains("total_frames is 25")), "{errors:?}");
    let errors = case("json", &|r| std::fs::write(r.join("meta/info.json"), "{ \"codebase_version\": ").unwrap());
    assert!(errors[0].contains("not valid JSON"), "{errors:?}");
    let errors = case("version", &|r| {
        let path = r.join("meta/info.json");
        std::fs::write(&path, std::fs::read_to_string(&path).unwrap().replace("v3.0", "v2.1")).unwrap();
    });
    assert!(errors[0].contains("v2.1"), "{errors:?}");
    let errors = case("episodes", &|r| std::fs::remove_file(r.join("meta/episodes/chunk-000/file-000.parquet")).unwrap());
    assert!(errors[0].contains("episode index"), "{errors:?}");
    let errors = case("tasks", &|r| std::fs::remove_file(r.join("meta/tasks.parquet")).unwrap());
    assert!(errors.iter().any(|e| e.contains("tasks.parquet")), "{errors:?}");
    let errors = case("garbage", &|r| std::fs::write(r.join(data), b"PAR1 not really").unwrap());
    assert!(errors.iter().any(|e| e.contains("file-001.parquet")), "{errors:?}");
}

#[test]
fn a_torn_journal_gives_back_every_whole_frame() {
    let root = scratch("journal").join("ds");
    let (mut ds, _) = Writer::open(&root).unwrap();
    let mut journal = Journal::create(&root, &meta(9)).unwrap();
    for i in 0..10 {
        journal.frame(&frame(i)).unwrap();
    }
    journal.erase(2).unwrap();
    journal.frame(&frame(10)).unwrap();
    drop(journal);
    // The process died in the middle of writing a record.
    let path = journal::journal_path(&root);
    let mut bytes = std::fs::read(&path).unwrap();
    bytes.extend_from_slice(&[1, 200, 0, 0, 0, 9, 9]);
    std::fs::write(&path, bytes).unwrap();

    let found = journal::read(&root).unwrap().unwrap();
    assert_eq!(found.meta.seed, 9);
    assert_eq!((found.dropped_bytes, found.damaged), (7, false));
    let want: Vec<FrameRecord> = (0..8).chain([10]).map(frame).collect();
    assert_eq!(found.frames, want, "8 frames, 2 erased, then frame 10");
    assert!(Journal::create(&root, &meta(10)).is_err(), "one journal at a time");

    assert_eq!(recover_journal(&mut ds, Unfinished::Keep).unwrap(), Some(Recovery::Kept { index: 0, frames: 9, seed: 9, dropped_bytes: 7 }));
    assert!(!path.exists());
    let read = Dataset::open(&root).unwrap();
    let m = read.episodes[0].meta.as_ref().unwrap();
    assert!(m.recovered && m.ending == "interrupted");
    assert_eq!(read.read_episode(&read.episodes[0]).unwrap(), want);
    assert_eq!(recover_journal(&mut ds, Unfinished::Keep).unwrap(), None, "recovery is idempotent");
}

#[test]
fn discarding_a_journal_keeps_the_dataset_as_it_was() {
    let root = written("discard");
    let (mut ds, _) = Writer::open(&root).unwrap();
    let mut journal = Journal::create(&root, &meta(11)).unwrap();
    journal.frame(&frame(0)).unwrap();
    drop(journal);
    assert!(lerobot::check(&root).warnings.iter().any(|w| w.contains("unfinished")));
    assert_eq!(recover_journal(&mut ds, Unfinished::Discard).unwrap(), Some(Recovery::Discarded { frames: 1, seed: 11 }));
    assert_eq!(Dataset::open(&root).unwrap().total_frames(), 20);
}
