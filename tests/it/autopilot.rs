//! The autopilot: the bundled model, take-over, DAgger's labels and `pitlane eval`.

use crate::dataset::scratch;
use crate::{fails, ok, shipped};
use pitlane::cli::eval::{PAPER_SEEDS, PAPER_STEPS, Protocol, eval_plan};
use pitlane::data::codec::ActionClass;
use pitlane::data::lerobot::Dataset;
use pitlane::drive::autopilot::Autopilot;
use pitlane::drive::dagger::DaggerDriver;
use pitlane::drive::eval;
use pitlane::drive::expert::{Expert, ExpertConfig};
use pitlane::drive::session::{EpisodeEnd, EpisodeStart, Frame, Pacing, Seeds, Session, Sink};
use pitlane::drive::{Decision, Driver};
use pitlane::learn::nets::{Arch, InputMode, NetSpec};
use pitlane::learn::policy::Policy;
use pitlane::learn::policy::{bundled_model, previous_bundled_model};
use pitlane::render::{ObsMode, new_env};
use pitlane::sim::EnvConfig;
use std::sync::{Arc, Mutex};

fn policy() -> Arc<Policy> {
    shipped(&bundled_model())
}

#[test]
fn the_bundled_model_is_mynet_rgb_with_sensors_and_the_codecs_classes() {
    let p = policy();
    assert_eq!(p.meta.spec, NetSpec { arch: Arch::Mynet, input: InputMode::Rgb, sensors: true });
    let names: Vec<String> = ActionClass::ALL.iter().map(|c| c.name().to_string()).collect();
    assert_eq!(p.meta.classes, names);
    assert_eq!(p.meta.pipeline.skip_first, 0, "it was trained on the zoom-in too, which it has to drive");
    assert!(p.meta.normalisation.std.iter().all(|s| *s > 0.0), "sensor normalisation is stored");
    assert!(std::fs::metadata(bundled_model()).unwrap().len() < 4 << 20, "small enough to ship");
    // The probabilities are a distribution and the class is the most probable one.
    let obs = vec![100u8; 96 * 96 * 3];
    let d = p.decide(&obs, &pitlane::sim::Sensors { speed: 10.0, wheel_omega: [20.0; 4], steering: 0.0, gyro: 0.0 }).unwrap();
    assert!((d.probs.iter().sum::<f32>() - 1.0).abs() < 1e-4);
    assert!(d.probs.iter().all(|x| d.probs[d.class as usize] >= *x));
    assert!(p.decide(&obs[..100], &pitlane::sim::Sensors::default()).is_err(), "a cut observation is refused, not a panic");
}

#[test]
fn the_bundled_autopilot_finishes_a_lap_on_an_unseen_seed() {
    // Deterministic: the same model on the same seed drives the same episode.
    let p = policy();
    let report = eval::evaluate(&[7, 7], 1000, ObsMode::Fast, || Box::new(Autopilot::new(p.clone())), &|| {}).unwrap();
    let (a, b) = (&report.episodes[0], &report.episodes[1]);
    assert!(a.lap_finished, "{a:?}");
    assert!(a.score > 900.0, "{a:?}");
    assert_eq!((a.score, a.steps, a.tiles), (b.score, b.steps, b.tiles), "deterministic");
}

#[test]
fn the_bundled_model_gets_further_round_in_the_papers_600_steps_than_the_one_before() {
    // mynet-fast, cloned from the class expert with its gas hold: on three of the paper's seeds
    // it visits more tiles in 600 steps than mynet, bundled before it (9–24 more), and the
    // paper protocol's mean over them is over 750.
    let before = shipped(&previous_bundled_model());
    assert_eq!(before.meta.spec, policy().meta.spec, "the same net and inputs as the bundled model");
    let seeds = &PAPER_SEEDS[..3];
    let bundled = eval::evaluate(seeds, PAPER_STEPS, ObsMode::Fast, || Box::new(Autopilot::new(policy())), &|| {}).unwrap();
    let slower = eval::evaluate(seeds, PAPER_STEPS, ObsMode::Fast, || Box::new(Autopilot::new(before.clone())), &|| {}).unwrap();
    for (b, s) in bundled.episodes.iter().zip(&slower.episodes) {
        assert!(b.tiles >= s.tiles + 5, "seed {}: {} tiles against the model before's {}", b.seed, b.tiles, s.tiles);
    }
    assert!(bundled.mean >= 750.0, "{bundled:?}");
}

#[test]
fn evaluation_in_parallel_is_what_each_episode_gives_alone() {
    let p = policy();
    let seeds = [11, 12, 13];
    let together = eval::evaluate(&seeds, 150, ObsMode::Fast, || Box::new(Autopilot::new(p.clone())), &|| {}).unwrap();
    for (e, &seed) in together.episodes.iter().zip(&seeds) {
        let alone = eval::episode(Box::new(Autopilot::new(p.clone())), seed, 150, ObsMode::Fast).unwrap();
        assert_eq!(e.seed, seed, "the report keeps the seeds' order");
        assert_eq!((e.score, e.steps), (alone.score, alone.steps));
        assert_eq!(e.steps, 150);
    }
}

#[test]
fn the_paper_protocol_is_ten_fixed_seeds_of_600_steps() {
    let (seeds, steps) = eval_plan(Protocol::Paper, None, None, None).unwrap();
    assert_eq!(seeds, PAPER_SEEDS.to_vec());
    assert_eq!(seeds[0], 22597174);
    assert_eq!(steps, PAPER_STEPS);
    assert_eq!(eval_plan(Protocol::Paper, Some(3), None, None).unwrap().0.len(), 3);
    assert!(eval_plan(Protocol::Paper, None, Some("0..10"), None).is_err());
    let (seeds, steps) = eval_plan(Protocol::Gymnasium, None, None, None).unwrap();
    assert_eq!((seeds.len(), seeds[99], steps), (100, 99, 1000));
}

#[test]
fn eval_of_a_corrupt_or_missing_model_fails_clearly() {
    let dir = scratch("autopilot-corrupt");
    let bad = dir.join("model.safetensors");
    std::fs::write(&bad, b"not a checkpoint at all").unwrap();
    let err = fails(&["eval", "--model", bad.to_str().unwrap(), "--episodes", "1"]);
    assert!(err.contains("model.safetensors") && err.contains("pitlane train"), "{err}");
    let err = fails(&["eval", "--model", dir.join("absent.safetensors").to_str().unwrap()]);
    assert!(err.contains("absent.safetensors"), "{err}");
    // Half a real checkpoint.
    let bytes = std::fs::read(bundled_model()).unwrap();
    std::fs::write(&bad, &bytes[..bytes.len() / 2]).unwrap();
    let err = fails(&["eval", "--model", bad.to_str().unwrap(), "--episodes", "1"]);
    assert!(err.contains("model.safetensors"), "{err}");
    let err = fails(&["eval", "--driver", "expert", "--model", bad.to_str().unwrap()]);
    assert!(err.contains("--model"), "{err}");
}

#[test]
fn eval_json_of_the_autopilot_and_its_policy_in_rerun() {
    let dir = scratch("autopilot-eval");
    let rrd = dir.join("eval.rrd");
    let save = format!("save={}", rrd.display());
    let out = ok(&["eval", "--episodes", "2", "--seeds", "40..42", "--steps", "60", "--json", "--rerun", &save]);
    let r: serde_json::Value = serde_json::from_str(&out).unwrap();
    let episodes = r["episodes"].as_array().unwrap();
    assert_eq!(episodes.len(), 2);
    assert!(episodes.iter().all(|e| e["steps"] == 60));
    let read = crate::telemetry::read_rrd(&rrd);
    assert_eq!(read.recordings.len(), 2, "one recording per episode");
    for entities in read.recordings.values() {
        let (archetypes, rows, _) = &entities["policy/probs"];
        assert!(archetypes.contains("BarChart"));
        assert_eq!(*rows, 60, "the class probabilities of every step");
    }
}

/// A 60-step recording of the bundled autopilot with the key script `keys` as the person beside
/// it; the dataset and its one episode's frames.
fn autopilot_with_keys(name: &str, keys: &str, extra: &[&str]) -> (Dataset, Vec<pitlane::data::lerobot::FrameRecord>) {
    let dir = scratch(name);
    let script = dir.join("keys.txt");
    std::fs::write(&script, keys).unwrap();
    let out = dir.join("ds");
    let mut args =
        vec!["record", "--driver", "autopilot", "--keys", script.to_str().unwrap(), "--max-steps", "60", "--no-realtime", "--out", out.to_str().unwrap()];
    args.extend_from_slice(extra);
    ok(&args);
    let ds = Dataset::open(&out).unwrap();
    let frames = ds.read_episode(&ds.episodes[0]).unwrap();
    (ds, frames)
}

#[test]
fn a_person_takes_over_and_those_frames_are_interventions() {
    // Hold left from step 20 to step 35, then let go: the autopilot drives again.
    let (ds, frames) = autopilot_with_keys("autopilot-takeover", "20 +left\n35 -left\n", &[]);
    assert_eq!(frames.len(), 60);
    for (i, f) in frames.iter().enumerate() {
        let person = (20..35).contains(&i);
        assert_eq!(f.intervention, person, "frame {i}");
        assert_eq!(f.source, if person { 0 } else { 2 }, "frame {i}: human while intervening, autopilot otherwise");
        if person {
            assert!(f.action[0] < 0.0, "frame {i}: the person steers left");
        } else {
            let class = ActionClass::from_index(f.class).unwrap();
            assert_eq!(f.action.map(f64::from), class.action().map(|v| v as f32 as f64), "frame {i}: a class action");
        }
    }
    assert_eq!(ds.episodes[0].meta.as_ref().unwrap().driver, "autopilot");
}

/// Every frame: the action sent, its label and the learner's decision.
type Logged = ([f64; 3], ActionClass, Option<Decision>);
struct Log(Arc<Mutex<Vec<Logged>>>);

impl Sink for Log {
    fn episode_start(&mut self, _: &EpisodeStart) -> anyhow::Result<()> {
        Ok(())
    }
    fn frame(&mut self, f: &Frame<'_>) -> anyhow::Result<()> {
        self.0.lock().unwrap().push((f.action, f.class, f.decision));
        Ok(())
    }
    fn episode_end(&mut self, _: &EpisodeEnd) -> anyhow::Result<()> {
        Ok(())
    }
}

/// As the drive loop sends actions: rounded to the f32 datasets store.
fn rounded(a: [f64; 3]) -> [f64; 3] {
    a.map(|v| v as f32 as f64)
}

fn dagger_frames(beta: f64) -> Vec<([f64; 3], ActionClass, Option<Decision>)> {
    let log = Arc::new(Mutex::new(Vec::new()));
    let driver: Box<dyn Driver> = Box::new(DaggerDriver::new(policy(), Expert::new(ExpertConfig::default()), beta, 1));
    let mut s = Session::new(new_env(EnvConfig::default(), ObsMode::Fast), driver, vec![Box::new(Log(log.clone()))], Pacing::AsFastAsPossible, Seeds::From(9));
    s.max_steps = 200;
    s.run(1, |_, _| {}).unwrap();

    log.lock().unwrap().clone()
}

#[test]
fn dagger_drives_with_the_learner_and_labels_with_the_expert() {
    // beta = 0: the learner drives every step; the labels are the expert's own choice.
    let learner = dagger_frames(0.0);
    assert_eq!(learner.len(), 200);
    for (action, _, decision) in &learner {
        assert_eq!(*action, rounded(decision.unwrap().class.action()), "the learner's class is driven");
    }
    // The expert labels, and does not always agree with the learner.
    assert!(learner.iter().any(|(a, label, _)| ActionClass::of(*a) != *label));
    // beta = 1: the expert drives, so each action is its label.
    let expert = dagger_frames(1.0);
    assert!(expert.iter().all(|(a, label, _)| *a == rounded(label.action())));
}

#[test]
fn in_steer_only_mode_the_model_steers_and_the_person_works_the_pedals() {
    // No gas from the person for the first 30 steps, then full gas.
    let (_, frames) = autopilot_with_keys("autopilot-split", "30 +up\n", &["--split", "steer-only"]);
    assert!(frames.iter().all(|f| !f.intervention && f.source == 2), "pedals alone are not a take-over");
    assert!(frames[..30].iter().all(|f| f.action[1] == 0.0), "no gas before the person gives it");
    assert!(frames[31..].iter().all(|f| f.action[1] > 0.0), "the person's gas after");
    assert!(frames.iter().all(|f| [-1.0, 0.0, 1.0].contains(&f.action[0])), "the model's steering: full lock or none");
}

#[test]
fn dagger_aggregates_expert_labelled_rollouts_and_reports_each_iteration() {
    let dir = scratch("dagger");
    let out = dir.join("run");
    let stdout = ok(&[
        "dagger",
        "--iterations",
        "1",
        "--initial-episodes",
        "2",
        "--episodes",
        "1",
        "--epochs",
        "1",
        "--iteration-epochs",
        "1",
        "--augment",
        "1",
        "--lr",
        "1e-3",
        "--eval-seeds",
        "0..2",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(stdout.contains("iteration 0:") && stdout.contains("iteration 1:"), "{stdout}");
    let report: serde_json::Value = serde_json::from_slice(&std::fs::read(out.join("dagger.json")).unwrap()).unwrap();
    let iterations = report.as_array().unwrap();
    assert_eq!(iterations.len(), 2);
    assert_eq!(iterations[1]["beta"], 0.5, "the expert drives half of iteration 1");
    assert_eq!(iterations[1]["eval"]["episodes"], 2);
    assert!(iterations[1]["frames_total"].as_u64() > iterations[0]["frames_total"].as_u64(), "data is aggregated");
    assert!(std::fs::read_to_string(out.join("dagger.md")).unwrap().contains("| 1 | 0.50 |"));
    // The rollouts: the learner's episodes, labelled by the expert.
    let rollouts = Dataset::open(&out.join("data")).unwrap();
    assert_eq!(rollouts.episodes.len(), 1);
    assert_eq!(rollouts.episodes[0].meta.as_ref().unwrap().driver, "dagger-1");
    let expert = Dataset::open(&out.join("expert")).unwrap();
    assert_eq!(expert.episodes[0].meta.as_ref().unwrap().driver, "expert-classes");
    Policy::load(&out.join("best.safetensors")).expect("the best learner is a usable checkpoint");
}

#[test]
fn table3_trains_evaluates_and_writes_the_table_beside_the_papers() {
    let dir = scratch("table3");
    let data = crate::pipeline::dataset();
    ok(&["table3", "--data", data.to_str().unwrap(), "--arch", "mynet", "--epochs", "1", "--lr", "1e-3", "--minutes", "1", "--out", dir.to_str().unwrap()]);
    let table: serde_json::Value = serde_json::from_slice(&std::fs::read(dir.join("table3.json")).unwrap()).unwrap();
    let rows = table["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 2, "MyNet on RGB and on gray");
    assert_eq!((rows[0]["input"].as_str(), rows[0]["paper"].as_f64()), (Some("rgb"), Some(594.9)));
    assert_eq!((rows[1]["input"].as_str(), rows[1]["paper"].as_f64()), (Some("gray"), Some(558.3)));
    assert!(rows.iter().all(|r| r["epochs_run"] == 1 && r["samples_seen"].as_u64() > Some(0)));
    assert!(table["protocol"].as_str().unwrap().contains("10 seeds, 600 steps"));
    let md = std::fs::read_to_string(dir.join("table3.md")).unwrap();
    assert!(md.contains("Budget: at most 1 epochs or 1 min") && md.contains("| MyNet | gray |"), "{md}");
    assert!(dir.join("mynet-gray.safetensors").exists());
}
