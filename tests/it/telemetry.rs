//! Rerun: what `record --rerun` and `view` write, read back with Rerun's own decoder.

use crate::dataset::scratch;
use crate::pitlane;
use pitlane::data::lerobot::Dataset;
use re_sdk::log::{Chunk, LogMsg};
use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;
use std::process::Command;

fn ok(args: &[&str]) -> String {
    let out = pitlane(args);
    assert!(out.status.success(), "pitlane {args:?} failed: {}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8_lossy(&out.stdout).into_owned() + &String::from_utf8_lossy(&out.stderr)
}

/// An entity's archetypes, rows logged on the `step` timeline, and static rows.
type EntityRows = (BTreeSet<String>, usize, usize);

/// Per recording id: entity path → its [`EntityRows`]. Plus the number of blueprint stores.

#[derive(Default, Debug)]
pub struct Rrd {
    pub recordings: BTreeMap<String, BTreeMap<String, EntityRows>>,
    blueprints: usize,
}

pub fn read_rrd(path: &Path) -> Rrd {
    let file = std::io::BufReader::new(std::fs::File::open(path).unwrap());
    let mut rrd = Rrd::default();
    let mut blueprint_ids = BTreeSet::new();
    for msg in re_log_encoding::DecoderApp::decode_lazy(file) {
        let LogMsg::ArrowMsg(store, arrow) = msg.expect("a well-formed .rrd") else { continue };
        if store.kind() == re_sdk::StoreKind::Blueprint {
            blueprint_ids.insert(store.recording_id().to_string());
            continue;
        }
        let chunk = Chunk::from_arrow_msg(&arrow).unwrap();
        let entities = rrd.recordings.entry(store.recording_id().to_string()).or_default();
        let entry = entities.entry(chunk.entity_path().to_string().trim_start_matches('/').to_string()).or_default();
        for desc in chunk.component_descriptors() {
            if let Some(archetype) = desc.archetype {
                entry.0.insert(archetype.short_name().to_string());
            }
        }
        if chunk.is_static() {
            entry.2 += chunk.num_rows();
        } else if chunk.timelines().keys().any(|t| ["step", "batch", "epoch"].contains(&t.as_str())) {
            entry.1 += chunk.num_rows();
        }
    }
    rrd.blueprints = blueprint_ids.len();
    rrd
}

#[test]
fn a_recorded_episode_streams_every_entity_of_the_map() {
    let dir = scratch("rerun-record");
    let rrd_path = dir.join("demo.rrd");
    let out = dir.join("demo");
    let log = ok(&[
        "record",
        "--episodes",
        "2",
        "--seed",
        "4",
        "--max-steps",
        "60",
        "--out",
        out.to_str().unwrap(),
        "--rerun",
        &format!("save={}", rrd_path.display()),
    ]);
    assert!(log.contains("demo.rrd"), "{log}");
    let rrd = read_rrd(&rrd_path);
    assert_eq!(rrd.recordings.keys().collect::<Vec<_>>(), vec!["demo/episode_0", "demo/episode_1"], "one recording per episode");
    assert!(rrd.blueprints >= 1, "a blueprint travels with the recording");
    let e = &rrd.recordings["demo/episode_0"];
    let has = |path: &str, archetype: &str| e.get(path).is_some_and(|(a, _, _)| a.contains(archetype));
    assert!(has("camera/obs", "Image"), "{e:?}");
    assert_eq!(e["camera/obs"].1, 60, "one observation per step");
    for path in [
        "sensors/speed",
        "sensors/abs/0",
        "sensors/abs/3",
        "sensors/steering",
        "sensors/gyro",
        "action/steer",
        "action/gas",
        "action/brake",
        "action/class",
        "reward/step",
        "reward/total",
    ] {
        assert!(has(path, "Scalars"), "{path}");
        assert_eq!(e[path].1, 60, "{path}");
        assert!(has(path, "SeriesLines") && e[path].2 >= 1, "{path} is named");
    }
    for path in ["world/track/tiles", "world/track/road", "world/track/kerbs"] {
        assert!(has(path, "LineStrips2D") && e[path].2 >= 1 && e[path].1 == 0, "{path} is static");
    }
    assert!(has("world/car", "Transform3D") && e["world/car"].1 == 60);
    assert!(has("world/car/hull", "Boxes2D"));
    assert!(has("world/car/wheel/2", "Boxes2D") && has("world/car/wheel/2", "Transform3D"));
    assert!(has("world/trail", "LineStrips2D"));
    assert!(has("events", "TextLog"));
    assert!(has("dataset/balance/raw", "BarChart") && has("dataset/balance/balanced", "BarChart"));
    // Episode 1 starts with episode 0's 60 frames in the balance and ends with 120.
    assert_eq!(rrd.recordings["demo/episode_1"]["dataset/balance/raw"].1, 2);
}

#[test]
fn a_viewer_that_is_not_there_does_not_stop_recording() {
    let out = scratch("rerun-closed").join("ds");
    // Port 9 (discard) on loopback: nothing listens there. Enough frames to fill every queue
    // between the drive loop and the (never answering) viewer.
    let mut child = Command::new(env!("CARGO_BIN_EXE_pitlane"))
        .args([
            "record",
            "--episodes",
            "3",
            "--seed",
            "1",
            "--max-steps",
            "300",
            "--out",
            out.to_str().unwrap(),
            "--rerun",
            "connect=rerun+http://127.0.0.1:9/proxy",
        ])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(120);
    let status = loop {
        if let Some(status) = child.try_wait().unwrap() {
            break status;
        }
        if std::time::Instant::now() > deadline {
            child.kill().unwrap();
            panic!("record hung on a viewer that is not there");
        }
        std::thread::sleep(std::time::Duration::from_millis(50));
    };
    let mut err = String::new();
    std::io::Read::read_to_string(&mut child.stderr.take().unwrap(), &mut err).unwrap();
    assert!(status.success(), "{err}");
    assert_eq!(Dataset::open(&out).unwrap().total_frames(), 900);
    assert_eq!(err.matches("rerun:").count(), 1, "said once: {err}");
}

#[test]
fn spawn_without_a_viewer_says_how_to_get_one() {
    let out = scratch("rerun-spawn").join("ds");
    let run = Command::new(env!("CARGO_BIN_EXE_pitlane"))
        .args(["record", "--episodes", "1", "--max-steps", "5", "--out", out.to_str().unwrap(), "--rerun", "spawn"])
        .env("PATH", "/nonexistent")
        .output()
        .unwrap();
    assert!(!run.status.success());
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(err.contains("pip install rerun-sdk==0.36.3"), "{err}");
    let bad = pitlane(&["record", "--out", out.to_str().unwrap(), "--rerun", "sav=x.rrd"]);
    assert!(String::from_utf8_lossy(&bad.stderr).contains("save=FILE.rrd"));
}

#[test]
fn a_dataset_on_disk_looks_like_live_driving() {
    let dir = scratch("rerun-view");
    let out = dir.join("ds");
    ok(&["record", "--episodes", "2", "--seed", "8", "--max-steps", "50", "--out", out.to_str().unwrap()]);
    let rrd_path = dir.join("view.rrd");
    let printed = ok(&["view", out.to_str().unwrap(), "--save", rrd_path.to_str().unwrap()]);
    assert!(printed.contains("episode 1: 50 frames, world replayed for 50"), "every frame replays bit for bit: {printed}");
    let rrd = read_rrd(&rrd_path);
    assert_eq!(rrd.recordings.len(), 2);
    let e = &rrd.recordings["ds/episode_1"];
    assert!(e["camera/obs"].0.contains("EncodedImage"), "the stored PNGs are shown as they are");
    assert_eq!(e["camera/obs"].1, 50);
    assert_eq!(e["world/car"].1, 50);
    assert_eq!(e["sensors/speed"].1, 50);
    assert!(e.contains_key("world/track/kerbs"));

    // One episode only, and a dataset written elsewhere: frames but no world.
    let one = dir.join("one.rrd");
    ok(&["view", out.to_str().unwrap(), "--episode", "0", "--save", one.to_str().unwrap()]);
    assert_eq!(read_rrd(&one).recordings.len(), 1);
    let template = crate::reference("lerobot-v3-template/minimal");
    let foreign = dir.join("template.rrd");
    let printed = ok(&["view", template.to_str().unwrap(), "--save", foreign.to_str().unwrap()]);
    assert!(printed.contains("episode 0: 30 frames, world replayed for 0"), "{printed}");
    assert!(pitlane(&["view", out.to_str().unwrap(), "--episode", "7", "--save", one.to_str().unwrap()]).status.code() == Some(1));
}
