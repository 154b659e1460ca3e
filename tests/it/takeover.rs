//! Take-overs: the scripted person of each scenario, the judge of a hand-back, `pitlane eval
//! --takeover`, DAgger's labels under a take-over, and the recoveries of the class expert and
//! the bundled autopilot.

use crate::{fails, ok, shipped};
use pitlane::data::codec::ActionClass;
use pitlane::drive::autopilot::Autopilot;
use pitlane::drive::dagger::DaggerDriver;
use pitlane::drive::eval::{self, TakeoverEpisode};
use pitlane::drive::expert::{ClassExpert, Expert, ExpertConfig, Locator, car_heading, road_direction, wrap};
use pitlane::drive::rejoin::{Facing, Mode, Odometry, Rejoin, facing_along_road, road_to_steer_by, road_under_car};
use pitlane::drive::session::{EpisodeEnd, EpisodeStart, Frame, Sink};
use pitlane::drive::takeover::Scenario;
use pitlane::drive::{Driver, Source, View};
use pitlane::learn::policy::{Policy, bundled_model, bundled_recovery_model, previous_bundled_model};
use pitlane::render::ObsMode;
use pitlane::sim::Sensors;
use pitlane::sim::consts::DT;
use pitlane::sim::consts::TRACK_WIDTH;
use pitlane::sim::env::World;
use std::sync::{Arc, Mutex};

fn policy() -> Arc<Policy> {
    shipped(&bundled_model())
}

/// What a frame showed of the car and who drove it.
#[derive(Clone, Debug)]
struct Seen {
    intervention: bool,
    source: Source,
    action: [f64; 3],
    class: ActionClass,
    speed: f64,
    on_road: bool,
    /// Distance from the centre line (units), the point followed from step to step.
    offset: f64,
    /// The car's heading against the road's direction, radians.
    heading_error: f64,
}

struct Watch {
    frames: Arc<Mutex<Vec<Seen>>>,
    position: Locator,
}

impl Sink for Watch {
    fn episode_start(&mut self, _: &EpisodeStart) -> anyhow::Result<()> {
        Ok(())
    }
    fn frame(&mut self, f: &Frame<'_>) -> anyhow::Result<()> {
        let w = f.world;
        let pose = w.car.hull_pose();
        let i = self.position.locate(&w.track.points, pose.x, pose.y);
        let [vx, vy] = w.car.hull_linvel();
        self.frames.lock().unwrap().push(Seen {
            intervention: f.intervention,
            source: f.source,
            action: f.action,
            class: f.class,
            speed: vx.hypot(vy),
            on_road: w.car.on_road(),
            offset: (w.track.points[i].x - pose.x).hypot(w.track.points[i].y - pose.y),
            heading_error: wrap(car_heading(w) - road_direction(&w.track.points, i)),
        });
        Ok(())
    }
    fn episode_end(&mut self, _: &EpisodeEnd) -> anyhow::Result<()> {
        Ok(())
    }
}

fn class_expert() -> Box<dyn Driver> {
    Box::new(ClassExpert(Expert::new(ExpertConfig::default())))
}

/// One take-over episode of `driver`, every frame watched.
fn watched(driver: Box<dyn Driver>, scenario: Scenario, seed: u64, obs: ObsMode) -> (Vec<Seen>, TakeoverEpisode) {
    let frames = Arc::new(Mutex::new(Vec::new()));
    let watch = Watch { frames: frames.clone(), position: Locator::new(3, 5) };
    let episode = eval::takeover_episode_with(driver, scenario, seed, eval::TAKEOVER_STEPS, obs, vec![Box::new(watch)]).unwrap();
    let frames = frames.lock().unwrap().clone();
    (frames, episode)
}

/// The frames the person drove: one run, from its first to its last frame.
fn person(frames: &[Seen]) -> std::ops::Range<usize> {
    let first = frames.iter().position(|f| f.intervention).expect("the person took over");
    let end = first + frames[first..].iter().position(|f| !f.intervention).expect("the person let go");
    assert!(frames[end..].iter().all(|f| !f.intervention), "the person took over once");
    first..end
}

#[test]
fn each_person_does_what_its_scenario_says_and_the_expert_labels_their_frames() {
    let mut parked_on_grass = 0;
    for seed in 0..3 {
        for scenario in Scenario::ALL {
            let (frames, episode) = watched(class_expert(), scenario, seed, ObsMode::Off);
            let run = person(&frames);
            let taken = &frames[run.clone()];
            let at_hand_back = &frames[run.end - 1];
            let what = format!("{} on seed {seed}", scenario.name());
            assert_eq!(episode.outcome.handed_back_at, Some(run.end as u32), "{what}: the judge saw the hand-back");
            assert!(taken.iter().all(|f| f.source == Source::Human), "{what}: the person's frames are the human's");
            assert!(run.start >= 120, "{what}: not before the plan's earliest step");
            let held = run.len() as f64 / 50.0;
            match scenario {
                Scenario::BrakeToStop => {
                    assert!(taken.iter().all(|f| f.action[2] > 0.9), "{what}: braking throughout");
                    let still = taken.iter().rev().take_while(|f| f.speed < 1.0).count() as f64 / 50.0;
                    assert!((0.98..=3.04).contains(&still), "{what}: held {still} s at a standstill");
                }
                Scenario::Swerve => {
                    assert!(taken[0].speed >= 40.0, "{what}: at speed");
                    assert!((0.3..=1.0).contains(&held), "{what}: lock held {held} s");
                    assert!(taken.iter().all(|f| f.action[0].abs() > 0.0 && f.action[1] == 0.0), "{what}: steering, no gas");
                }
                Scenario::ParkOffroad => {
                    // Off the part of the road it left (rarely, where two stretches run side by
                    // side, it slides onto the other one).
                    assert!(at_hand_back.offset > TRACK_WIDTH + 2.0 && at_hand_back.speed < 1.0, "{what}: left standing off the road: {at_hand_back:?}");
                    parked_on_grass += usize::from(!at_hand_back.on_road);
                }
                Scenario::Spin => {
                    assert!(taken[0].speed >= 40.0, "{what}: at speed");
                    assert!(
                        at_hand_back.heading_error.abs() >= 90f64.to_radians(),
                        "{what}: handed back pointing {:.0}° off the road",
                        at_hand_back.heading_error.to_degrees()
                    );
                    assert!(at_hand_back.speed < 1.0, "{what}: stopped");
                }
                Scenario::LateBrake => {
                    assert!(taken[0].speed >= 40.0, "{what}: at speed");
                    assert!((0.5..=1.5).contains(&held), "{what}: braked {held} s");
                    assert!(taken.iter().all(|f| f.action[2] >= 0.9), "{what}: locked wheels");
                }
            }
            // The expert labels the person's frames with what it would have done.
            assert!(taken.iter().any(|f| f.class != ActionClass::of(f.action)), "{what}: the expert's labels, not the person's");
            // The expert recovers: the ceiling of a clone.
            assert!(episode.outcome.recovered, "{what}: the class expert recovers ({:?})", episode.outcome);
        }
    }
    assert!(parked_on_grass >= 2, "park-offroad left the car on the grass {parked_on_grass} times of 3");
}

#[test]
fn the_plan_is_drawn_from_the_episode_seed() {
    let hand_back = |seed| watched(class_expert(), Scenario::BrakeToStop, seed, ObsMode::Off).1.outcome.handed_back_at;
    assert_eq!(hand_back(5), hand_back(5), "the same seed, the same take-over");
    let steps: std::collections::BTreeSet<_> = (0..6).map(hand_back).collect();
    assert!(steps.len() >= 4, "the seeds draw different moments: {steps:?}");
}

/// Pure pursuit towards a point of the centre line behind the car: it drives the lap backwards.
struct Backwards(Locator);

impl Driver for Backwards {
    fn source(&self) -> Source {
        Source::Expert
    }
    fn privileged(&self) -> bool {
        true
    }
    fn act(&mut self, view: &View<'_>, _dt: f64) -> anyhow::Result<[f64; 3]> {
        let w: &World = view.privileged_world()?;
        let points = &w.track.points;
        let pose = w.car.hull_pose();
        let i = self.0.locate(points, pose.x, pose.y);
        let target = points[(i + points.len() - 5) % points.len()];
        let error = wrap((target.y - pose.y).atan2(target.x - pose.x) - car_heading(w));
        let [vx, vy] = w.car.hull_linvel();
        let gas = if vx.hypot(vy) < 25.0 { 0.5 } else { 0.0 };
        Ok([(-1.5 * error).clamp(-1.0, 1.0), gas, 0.0])
    }
}

#[test]
fn a_car_that_turns_round_and_drives_the_lap_backwards_is_not_recovered() {
    let (_, episode) = watched(Box::new(Backwards(Locator::new(3, 5))), Scenario::BrakeToStop, 4, ObsMode::Off);
    let o = &episode.outcome;
    assert!(o.handed_back_at.is_some());
    assert!(o.wrong_way, "{o:?}");
    assert!(!o.recovered, "{o:?}");
    assert!(episode.score.tiles > 50, "it drove along the road, the wrong way: {o:?}");
}

#[test]
fn dagger_under_a_takeover_labels_the_persons_frames_with_the_expert() {
    let driver = Box::new(DaggerDriver::new(policy(), Expert::new(ExpertConfig::default()), 0.0, 1));
    let (frames, episode) = watched(driver, Scenario::BrakeToStop, 11, ObsMode::Fast);
    let run = person(&frames);
    // The person brakes the car to a stop; standing there, the expert would accelerate.
    let still = &frames[run.end - 10..run.end];
    assert!(still.iter().all(|f| f.speed < 1.0 && f.action[2] > 0.9));
    // (At a crawl the expert turns every other step at most: turns carry no gas.)
    let labels: Vec<ActionClass> = still.iter().map(|f| f.class).collect();
    assert!(labels.iter().all(|c| matches!(c, ActionClass::Accelerate | ActionClass::Left | ActionClass::Right)), "{labels:?}");
    assert!(labels.iter().filter(|&&c| c == ActionClass::Accelerate).count() >= 5, "{labels:?}");
    assert!(frames[run.end..].iter().all(|f| f.source == Source::Autopilot && !f.intervention));
    assert!(episode.outcome.handed_back_at.is_some());
}

#[test]
fn pitlane_eval_takeover_reports_every_scenario() {
    let out = ok(&["eval", "--driver", "expert-classes", "--takeover", "all", "--episodes", "2", "--json"]);
    let report: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(report["steps"], 1500);
    let scenarios = report["scenarios"].as_array().unwrap();
    let names: Vec<&str> = scenarios.iter().map(|s| s["scenario"].as_str().unwrap()).collect();
    assert_eq!(names, ["brake-to-stop", "swerve", "park-offroad", "spin", "late-brake"]);
    for s in scenarios {
        let episodes = s["episodes"].as_array().unwrap();
        assert_eq!(episodes.len(), 2);
        let recovered = episodes.iter().filter(|e| e["recovered"] == true).count();
        assert_eq!(s["recovered"], recovered);
        assert_eq!(s["recovery_rate"].as_f64().unwrap(), recovered as f64 / 2.0);
        for e in episodes {
            assert!(e["handed_back_at"].as_u64().is_some(), "{e}");
            assert!(e["tiles_left"].as_u64().unwrap() >= e["tiles_after"].as_u64().unwrap() || e["lap_finished"] == true);
        }
    }
    let table = ok(&["eval", "--driver", "expert-classes", "--takeover", "swerve,spin", "--episodes", "1"]);
    assert!(table.contains("scenario") && table.contains("swerve") && table.contains("spin") && !table.contains("late-brake"), "{table}");

    let err = fails(&["eval", "--takeover", "sideways"]);
    assert!(err.contains("unknown take-over scenario \"sideways\"") && err.contains("brake-to-stop"), "{err}");
    let err = fails(&["eval", "--takeover", "all", "--protocol", "paper"]);
    assert!(err.contains("--protocol paper"), "{err}");
    let err = fails(&["eval", "--driver", "expert", "--recovery-model", "none"]);
    assert!(err.contains("--recovery-model is for --driver autopilot"), "{err}");
    let err = fails(&["eval", "--takeover", "spin", "--episodes", "1", "--recovery-model", "no/such.safetensors"]);
    assert!(err.contains("cannot use no/such.safetensors as the recovery model") && err.contains("or none"), "{err}");
    // The bundled autopilot's recovery model is named in the report, and `none` leaves it out.
    let with = ok(&["eval", "--takeover", "late-brake", "--episodes", "1", "--steps", "200", "--json"]);
    assert!(serde_json::from_str::<serde_json::Value>(&with).unwrap()["driver"].as_str().unwrap().contains("mynet-recovery.safetensors"), "{with}");
    let without = ok(&["eval", "--takeover", "late-brake", "--episodes", "1", "--steps", "200", "--recovery-model", "none", "--json"]);
    assert!(!serde_json::from_str::<serde_json::Value>(&without).unwrap()["driver"].as_str().unwrap().contains("recovery"), "{without}");
}

/// The lap model bundled before (`mynet`), kept for comparison.
fn previous_policy() -> Arc<Policy> {
    shipped(&previous_bundled_model())
}

/// The recovery model shipped beside the bundled autopilot (`pitlane dagger --takeover`).
fn recovery_model() -> Arc<Policy> {
    shipped(&bundled_recovery_model())
}

/// Seeds the bundled autopilot recovers from, four per scenario.
const FIXED_SEEDS: [(Scenario, [u64; 4]); 5] = [
    (Scenario::BrakeToStop, [0, 1, 3, 4]),
    (Scenario::Swerve, [0, 3, 4, 6]),
    (Scenario::ParkOffroad, [0, 1, 3, 4]),
    (Scenario::Spin, [1, 2, 3, 4]),
    (Scenario::LateBrake, [0, 1, 2, 3]),
];

/// Take-overs after which the recovery model alone drives the lap backwards.
const TURNED_ROUND_SEEDS: [(Scenario, u64); 3] = [(Scenario::Spin, 0), (Scenario::Spin, 6), (Scenario::Swerve, 15)];

/// Who drives after a hand-back.
#[derive(Clone, Copy, Debug)]
enum Pilot {
    /// The bundled lap model alone.
    Lap,
    /// The lap model bundled before it (`mynet`), alone: trained on clean laps only, it mostly
    /// stays where it is handed back.
    PreviousLap,
    /// The recovery model alone.
    RecoveryModel,
    /// The bundled autopilot: the lap model, the recovery model after a hand-back, its course.
    Autopilot,
}

impl Pilot {
    fn driver(self) -> Box<dyn Driver> {
        Box::new(match self {
            Pilot::Lap => Autopilot::new(policy()),
            Pilot::PreviousLap => Autopilot::new(previous_policy()),
            Pilot::RecoveryModel => Autopilot::new(recovery_model()),
            Pilot::Autopilot => Autopilot::new(policy()).with_recovery(Some(recovery_model())),
        })
    }
}

fn recovered(pilot: Pilot, scenario: Scenario, seeds: &[u64]) -> usize {
    let report = eval::evaluate_takeover(scenario, seeds, eval::TAKEOVER_STEPS, ObsMode::Fast, || pilot.driver(), &|| {}).unwrap();
    report.recovered
}

#[test]
fn the_autopilot_drives_on_after_a_stop_where_the_lap_model_bundled_before_stands_still() {
    // Handed back a car braked to a standstill, or braked hard in a corner, the lap model bundled
    // before (trained on clean laps only) mostly stays put; the autopilot's recovery model drives
    // on, and pulls away where it would not.
    let seeds: Vec<u64> = (0..10).collect();
    for scenario in [Scenario::BrakeToStop, Scenario::LateBrake] {
        let (old, new) = (recovered(Pilot::PreviousLap, scenario, &seeds), recovered(Pilot::Autopilot, scenario, &seeds));
        assert!(new >= 9, "{}: the autopilot recovered {new}/10", scenario.name());
        assert!(old + 3 <= new, "{}: the lap model bundled before recovered {old}/10, the autopilot {new}/10", scenario.name());
    }
}

#[test]
fn the_autopilot_recovers_on_fixed_seeds_of_every_scenario() {
    // Seeds it recovers from today (`pitlane eval --takeover all --seeds 0..12 --json`): a
    // retrained model must keep these. One of four may go on another CPU, whose matrix kernels
    // round differently.
    for (scenario, seeds) in FIXED_SEEDS {
        let n = recovered(Pilot::Autopilot, scenario, &seeds);
        assert!(n >= 3, "{}: the autopilot recovered {n} of seeds {seeds:?}", scenario.name());
    }
}

#[test]
fn a_car_handed_back_facing_the_way_it_came_is_turned_round() {
    // After a spin or a swerve the recovery model alone drives these seeds' laps backwards; the
    // autopilot's course, from the car's travel, says the car points back the way it came.
    let frames = Arc::new(Mutex::new(Vec::new()));
    for (scenario, seed) in TURNED_ROUND_SEEDS {
        let alone = eval::takeover_episode(Pilot::RecoveryModel.driver(), scenario, seed, eval::TAKEOVER_STEPS, ObsMode::Fast).unwrap();
        assert!(alone.outcome.wrong_way, "{} seed {seed}: the recovery model alone did not turn round", scenario.name());
        frames.lock().unwrap().clear();
        let sink = Activities(frames.clone());
        let episode =
            eval::takeover_episode_with(Pilot::Autopilot.driver(), scenario, seed, eval::TAKEOVER_STEPS, ObsMode::Fast, vec![Box::new(sink)]).unwrap();
        assert!(episode.outcome.recovered && !episode.outcome.wrong_way, "{} seed {seed}: {:?}", scenario.name(), episode.outcome);
        let seen = frames.lock().unwrap();
        assert!(seen.iter().any(|(a, _)| a.is_some_and(|a| a.starts_with("turning round"))), "{} seed {seed}: no turn round", scenario.name());
    }
}

#[test]
fn without_a_take_over_the_autopilot_drives_its_lap_model_s_lap() {
    // The recovery model drives only after a hand-back: a clean lap is the lap model's, step
    // for step (so the Gymnasium protocol's 924.2 ± 6.4 holds).
    for seed in [3, 11] {
        let driven = |pilot: Pilot| {
            let frames = Arc::new(Mutex::new(Vec::new()));
            let score = eval::episode_with(pilot.driver(), seed, 1000, ObsMode::Fast, vec![Box::new(Activities(frames.clone()))]).unwrap();
            let frames = frames.lock().unwrap().clone();
            (score, frames)
        };
        let (alone, alone_frames) = driven(Pilot::Lap);
        let (both, both_frames) = driven(Pilot::Autopilot);
        assert_eq!((alone.score, alone.steps, alone.tiles), (both.score, both.steps, both.tiles), "seed {seed}");
        assert!(both.lap_finished, "seed {seed}");
        assert_eq!(alone_frames, both_frames, "seed {seed}: the actions differ");
        assert!(both_frames.iter().all(|(activity, _)| activity.is_none()), "seed {seed}");
    }
}

/// A frame's `activity` and action.
type Driven = (Option<&'static str>, [f64; 3]);

/// Every frame's `activity` and action.
struct Activities(Arc<Mutex<Vec<Driven>>>);

impl Sink for Activities {
    fn frame(&mut self, f: &Frame<'_>) -> anyhow::Result<()> {
        self.0.lock().unwrap().push((f.activity, f.action));
        Ok(())
    }
}

#[test]
fn the_autopilot_sees_road_under_the_car_where_the_world_has_it() {
    // `road_under_car` reads the observation only; hold it to the world's tiles over episodes
    // in which the car leaves the road, parks on the grass and comes back.
    struct Both(Arc<Mutex<Vec<(bool, f64, bool)>>>, Locator);
    impl Sink for Both {
        fn frame(&mut self, f: &Frame<'_>) -> anyhow::Result<()> {
            let w = f.world;
            let pose = w.car.hull_pose();
            let i = self.1.locate(&w.track.points, pose.x, pose.y);
            let offset = (w.track.points[i].x - pose.x).hypot(w.track.points[i].y - pose.y);
            // The observation is the one after this step, as the world is.
            self.0.lock().unwrap().push((w.car.on_road(), offset, road_under_car(f.obs)));
            Ok(())
        }
    }
    let (mut on, mut off) = ((0, 0), (0, 0));
    for seed in [0, 1, 2] {
        let seen = Arc::new(Mutex::new(Vec::new()));
        let sink = Both(seen.clone(), Locator::new(3, 5));
        eval::takeover_episode_with(class_expert(), Scenario::ParkOffroad, seed, 900, ObsMode::Fast, vec![Box::new(sink)]).unwrap();
        // Past the opening zoom, well inside the road or well out on the grass.
        for &(world_on_road, offset, seen_road) in &seen.lock().unwrap()[60..] {
            if world_on_road && offset < TRACK_WIDTH - 2.0 {
                on = (on.0 + usize::from(seen_road), on.1 + 1);
            } else if !world_on_road && offset > TRACK_WIDTH + 4.0 {
                off = (off.0 + usize::from(!seen_road), off.1 + 1);
            }
        }
    }
    assert!(off.1 >= 50, "only {} frames well off the road", off.1);
    assert!(on.0 * 100 >= on.1 * 98, "road seen under the car on {}/{} frames on the road", on.0, on.1);
    assert!(off.0 * 100 >= off.1 * 95, "no road seen on {}/{} frames on the grass", off.0, off.1);
}

#[test]
fn the_road_s_shades_say_which_way_along_the_road_the_car_points() {
    // `facing_along_road` reads the observation only; hold its verdicts to the world: the car's
    // heading against the direction of the road under it. The expert drives the lap's way
    // through spins and swerves; the lap model bundled before, alone, after these swerves,
    // joins stretches of road the wrong way and drives them.
    /// Per frame: the cosine between the car's heading and the road under it, and the verdict.
    type Verdicts = Vec<(Option<f64>, Option<Facing>)>;
    struct Both(Arc<Mutex<Verdicts>>);
    impl Sink for Both {
        fn frame(&mut self, f: &Frame<'_>) -> anyhow::Result<()> {
            let w = f.world;
            let n = w.track.points.len();
            // (Tile t runs from point t − 1 to point t.)
            let along = w.car.wheels.iter().find_map(|wh| wh.tiles.first()).map(|&t| (car_heading(w) - road_direction(&w.track.points, (t + n - 1) % n)).cos());
            self.0.lock().unwrap().push((along, facing_along_road(f.obs)));
            Ok(())
        }
    }
    let mut episodes: Vec<(Box<dyn Driver>, Scenario, u64)> = vec![(class_expert(), Scenario::Spin, 11), (class_expert(), Scenario::Swerve, 3)];
    episodes.extend([0, 2, 3, 9].map(|seed| (Box::new(Autopilot::new(previous_policy())) as Box<dyn Driver>, Scenario::Swerve, seed)));
    let (mut right, mut wrong, mut backwards) = (0, 0, 0);
    for (driver, scenario, seed) in episodes {
        let seen = Arc::new(Mutex::new(Vec::new()));
        eval::takeover_episode_with(driver, scenario, seed, 1000, ObsMode::Fast, vec![Box::new(Both(seen.clone()))]).unwrap();
        for &(along, facing) in &seen.lock().unwrap()[60..] {
            // On the road, within 45° of its direction or of the opposite one.
            let (Some(along), Some(facing)) = (along, facing) else { continue };
            if along.abs() < 0.7 {
                continue;
            }
            if (facing == Facing::Forward) == (along > 0.0) {
                right += 1;
                backwards += usize::from(facing == Facing::Backward);
            } else {
                wrong += 1;
            }
        }
    }
    assert!(right >= 2000, "only {right} right verdicts");
    assert!(backwards >= 300, "only {backwards} frames rightly said to face backwards");
    assert!(wrong * 500 <= right, "{wrong} wrong verdicts beside {right} right ones");
}

#[test]
fn the_course_turns_a_car_left_facing_back_the_way_it_came_towards_it() {
    // The memory alone, on a road that fills the picture: a car driving straight, spun at a
    // standstill by a person, then handed back.
    let road = vec![105u8; 96 * 96 * 3];
    let still = STILL;
    for (spin, steer) in [(120f64, 1.0), (-120.0, -1.0)] {
        let mut rejoin = Rejoin::new(recovery_model());
        let mut step = |sensors: Sensors, held: bool| rejoin.mode(&View { obs: &road, sensors: &sensors, world: None }, DT, held);
        for _ in 0..50 {
            assert_eq!(step(Sensors { speed: 30.0, ..still }, false), Mode::Lap);
        }
        // One second at this rate: the car points `spin` degrees off the way it was going
        // (positive: to the left, counter-clockwise).
        for _ in 0..50 {
            assert_eq!(step(Sensors { gyro: spin.to_radians(), ..still }, true), Mode::Lap);
        }
        // Turned left of the course it steers right (+1), and the other way round, with gas.
        match step(still, false) {
            Mode::TurnRound([s, gas, 0.0]) => assert!(s == steer && gas > 0.0, "spun {spin}°: steer {s}, gas {gas}"),
            other => panic!("spun {spin}°: {other:?}"),
        }
        // Turning back towards the course, it goes on until within 45° of it, then hands over.
        let back = Sensors { gyro: -spin.signum() * 2.0, speed: 8.0, ..still };
        let modes: Vec<Mode> = (0..60).map(|_| step(back, false)).collect();
        let turned = modes.iter().take_while(|m| matches!(m, Mode::TurnRound(_))).count();
        // 120° − 45° at 2 rad/s is 0.65 s, 33 steps; a few less, since the course follows the
        // heading once the car rolls along the road within 90° of it.
        assert!((26..=34).contains(&turned), "spun {spin}°: turned for {turned} steps");
        assert!(!matches!(modes[turned], Mode::TurnRound(_)), "spun {spin}°");
    }
    // Handed back while still sliding fast, it brakes with straight wheels before choosing a side.
    let mut rejoin = Rejoin::new(recovery_model());
    let mut step = |sensors: Sensors, held: bool| rejoin.mode(&View { obs: &road, sensors: &sensors, world: None }, DT, held);
    for _ in 0..50 {
        step(Sensors { gyro: 150f64.to_radians(), ..still }, true);
    }
    match step(Sensors { speed: 40.0, gyro: 3.0, ..still }, false) {
        Mode::TurnRound([s, gas, brake]) => assert!(s == 0.0 && gas == 0.0 && brake > 0.0, "{s} {gas} {brake}"),
        other => panic!("{other:?}"),
    }
}

/// How far the odometry is from the car the world has, each frame of an episode, and whether a
/// person drove it.
struct OdometryError {
    odometry: Odometry,
    /// The same sensors integrated along the heading alone, as if the car went where it points.
    along_heading: [f64; 2],
    /// The world's pose of the odometry's origin: position and the heading 0 points along.
    origin: Option<(f64, f64, f64)>,
    /// Per frame: the odometry's error, the heading alone's, and whether a person drove.
    errors: Arc<Mutex<Vec<(f64, f64, bool)>>>,
}

impl Sink for OdometryError {
    fn frame(&mut self, f: &Frame<'_>) -> anyhow::Result<()> {
        let pose = f.world.car.hull_pose();
        // The odometry's frame is the car's at the start: heading 0 is the way it points,
        // (−sin, cos) of the hull's angle.
        let (x0, y0, a0) = *self.origin.get_or_insert((pose.x, pose.y, pose.angle + std::f64::consts::FRAC_PI_2));
        self.odometry.advance(&f.sensors, DT, road_under_car(f.obs));
        let step = f.sensors.speed * DT;
        self.along_heading[0] += step * self.odometry.heading.cos();
        self.along_heading[1] += step * self.odometry.heading.sin();
        let error = |[px, py]: [f64; 2]| {
            let (x, y) = (x0 + px * a0.cos() - py * a0.sin(), y0 + px * a0.sin() + py * a0.cos());
            (x - pose.x).hypot(y - pose.y)
        };
        self.errors.lock().unwrap().push((error(self.odometry.position), error(self.along_heading), f.intervention));
        Ok(())
    }
}

/// The odometry's error over each frame of `driver`'s episode, with the person of `scenario`.
fn odometry_errors(driver: Box<dyn Driver>, scenario: Option<Scenario>, seed: u64, steps: u32) -> Vec<(f64, f64, bool)> {
    let errors = Arc::new(Mutex::new(Vec::new()));
    let sink = Box::new(OdometryError { odometry: Odometry::default(), along_heading: [0.0; 2], origin: None, errors: errors.clone() });
    match scenario {
        Some(scenario) => drop(eval::takeover_episode_with(driver, scenario, seed, steps, ObsMode::Fast, vec![sink]).unwrap()),
        None => assert!(eval::episode_with(driver, seed, steps, ObsMode::Fast, vec![sink]).unwrap().tiles > 200, "seed {seed}"),
    }
    std::mem::take(&mut *errors.lock().unwrap())
}

#[test]
fn the_odometry_follows_the_car_along_the_road_and_through_a_spin() {
    // The gyro, the speed and the road under the car in the observation, held to where the
    // world has the car. Along the road the car moves where it points, so the position stays
    // within a few units over a lap. The class expert strays 3.8 units at worst without its gas
    // hold and 4.7 with it (seed 2; following the heading alone, 3.7 and 6.9: the hold brings it
    // to faster bends, where it slides a little).
    for (hold, bound) in [(0.0, 5.0), (ExpertConfig::default().class_gas_hold, 6.0)] {
        for seed in [0, 1, 2] {
            let driver = Box::new(ClassExpert(Expert::new(ExpertConfig { class_gas_hold: hold, ..ExpertConfig::default() })));
            let worst = odometry_errors(driver, None, seed, 1000).iter().map(|e| e.0).fold(0.0, f64::max);
            assert!(worst < bound, "hold {hold}, seed {seed}: the odometry strayed {worst:.1} units from the car");
        }
    }
    // Spun or swerved by a person, the car slides: its heading turns faster than its travel can,
    // and the odometry follows the travel as far as the tyres' grip allows. From the take-over
    // to a second after the hand-back it strays a few units further; integrated along the
    // heading alone, the same sensors stray 20 units or more in half the spins.
    let mut along_heading_spins = Vec::new();
    for scenario in [Scenario::Spin, Scenario::Swerve] {
        for seed in [0, 1, 2, 3] {
            let errors = odometry_errors(class_expert(), Some(scenario), seed, 1000);
            let taken = errors.iter().position(|e| e.2).expect("the person took over");
            let handed_back = errors.iter().rposition(|e| e.2).unwrap();
            let over = &errors[taken..(handed_back + 50).min(errors.len())];
            let strayed = over.iter().map(|e| e.0).fold(0.0, f64::max) - errors[taken].0;
            let along_heading = over.iter().map(|e| e.1).fold(0.0, f64::max) - errors[taken].1;
            assert!(strayed < 6.0, "{scenario:?}, seed {seed}: the odometry strayed {strayed:.1} units further over the take-over");
            if scenario == Scenario::Spin {
                along_heading_spins.push(along_heading);
            }
        }
    }
    let far = along_heading_spins.iter().filter(|&&d| d > 20.0).count();
    assert!(far >= 2, "along the heading alone the spins strayed only {along_heading_spins:.1?} units");
}

#[test]
fn with_too_little_road_in_sight_the_car_heads_back_to_the_road_it_drove() {
    // The memory alone: a car that drove 30 units east along the road, was taken 60 units north
    // across the grass by a person and left standing facing north-east, is steered right,
    // towards where the road was (with a little gas to turn at a crawl), and given gas once that
    // lies ahead.
    let (road, grass) = (plain(ROAD), plain(GRASS));
    // A sliver of road at the picture's edge is too little to steer by.
    let sliver: Vec<u8> = grass.chunks(3).enumerate().flat_map(|(i, p)| if i % 96 < 8 { &road[..3] } else { p }).copied().collect();
    assert!(road_to_steer_by(&road) && !road_to_steer_by(&grass) && !road_to_steer_by(&sliver));
    let still = STILL;
    let quarter = std::f64::consts::FRAC_PI_2;
    let mut rejoin = Rejoin::new(recovery_model());
    let mut step = |obs: &[u8], sensors: Sensors, held: bool| rejoin.mode(&View { obs, sensors: &sensors, world: None }, DT, held);
    for _ in 0..50 {
        assert_eq!(step(&road, Sensors { speed: 30.0, ..still }, false), Mode::Lap);
    }
    for (sensors, steps) in [(Sensors { gyro: quarter, ..still }, 50), (Sensors { speed: 40.0, ..still }, 75), (Sensors { gyro: -quarter, ..still }, 30)] {
        for _ in 0..steps {
            step(&grass, sensors, true);
        }
    }
    assert_eq!(step(&grass, still, false), Mode::Homing([1.0, 0.3, 0.0]));
    // With only a sliver of road at the edge of the picture, too.
    assert_eq!(step(&sliver, still, false), Mode::Homing([1.0, 0.3, 0.0]));
    // Rolling fast with the road behind: steering only.
    assert_eq!(step(&grass, Sensors { speed: 20.0, ..still }, false), Mode::Homing([1.0, 0.0, 0.0]));
    // Turned right by the 126° to due south, the road lies ahead, and the car drives at it.
    let modes: Vec<Mode> = (0..70).map(|_| step(&grass, Sensors { gyro: -quarter, speed: 2.0, ..still }, false)).collect();
    let Some(Mode::Homing([steer, gas, 0.0])) = modes.last().copied() else { panic!("{modes:?}") };
    assert!(steer.abs() < 0.3 && gas > 0.0, "steer {steer}, gas {gas}");
    // Road in sight, the recovery model drives again.
    assert_eq!(step(&[&road[..96 * 40 * 3], &grass[96 * 40 * 3..]].concat(), still, false), Mode::Recover);
    // Within 15 units of where road was, with none in sight, the odometry is out: the models
    // search (45 units south at 30 units/s: 1.5 s).
    let modes: Vec<Mode> = (0..75).map(|_| step(&grass, Sensors { speed: 30.0, ..still }, false)).collect();
    assert!(matches!(modes[0], Mode::Homing(_)) && modes[74] == Mode::Recover, "{modes:?}");
    // A reset forgets the road: the next episode's track is another.
    rejoin.reset();
    rejoin.mode(&View { obs: &grass, sensors: &still, world: None }, DT, true);
    assert_eq!(rejoin.mode(&View { obs: &grass, sensors: &still, world: None }, DT, false), Mode::Recover);
    // Never having driven a road, there is nowhere to head for.
    let mut fresh = Rejoin::new(recovery_model());
    fresh.mode(&View { obs: &grass, sensors: &still, world: None }, DT, true);
    assert_eq!(fresh.mode(&View { obs: &grass, sensors: &still, world: None }, DT, false), Mode::Recover);
}

/// Take-overs after which the recovery model alone never gets back to the road: it drives off
/// across the grass (`pitlane eval --model …mynet-recovery… --recovery-model none`).
const OUT_OF_SIGHT_SEEDS: [(Scenario, u64); 3] = [(Scenario::ParkOffroad, 29), (Scenario::ParkOffroad, 33), (Scenario::Spin, 33)];

#[test]
fn a_car_left_with_no_road_in_sight_is_driven_back_to_it() {
    // The recovery model alone drives off across the grass on these seeds; the autopilot heads
    // back and stays near the road (held to the world's track: the farthest the car gets from
    // its centre line).
    let farthest = |pilot: Pilot, scenario: Scenario, seed: u64| {
        let frames = Arc::new(Mutex::new(Vec::new()));
        let episode =
            eval::takeover_episode_with(pilot.driver(), scenario, seed, eval::TAKEOVER_STEPS, ObsMode::Fast, vec![Box::new(Distances(frames.clone()))])
                .unwrap();
        let frames = frames.lock().unwrap().clone();
        let far = frames.iter().map(|&(_, d)| d).fold(0.0, f64::max);
        (episode, far, frames.iter().any(|(a, _)| a.is_some_and(|a| a.starts_with("heading back"))))
    };
    for (scenario, seed) in OUT_OF_SIGHT_SEEDS {
        let (alone, alone_far, _) = farthest(Pilot::RecoveryModel, scenario, seed);
        assert!(alone.outcome.recover_seconds.is_none(), "{} seed {seed}: the recovery model alone got back: {:?}", scenario.name(), alone.outcome);
        let (episode, far, headed_back) = farthest(Pilot::Autopilot, scenario, seed);
        assert!(episode.outcome.recovered, "{} seed {seed}: {:?}", scenario.name(), episode.outcome);
        assert!(headed_back, "{} seed {seed}: never headed back", scenario.name());
        assert!(
            far * 2.0 < alone_far,
            "{} seed {seed}: {far:.0} units from the road at the farthest, the recovery model alone {alone_far:.0}",
            scenario.name()
        );
    }
}

/// A frame's `activity` and the car's distance from the track's centre line (units).
type Distance = (Option<&'static str>, f64);

/// Every frame's [`Distance`].
struct Distances(Arc<Mutex<Vec<Distance>>>);

impl Sink for Distances {
    fn frame(&mut self, f: &Frame<'_>) -> anyhow::Result<()> {
        let pose = f.world.car.hull_pose();
        let distance = f.world.track.points.iter().map(|p| (p.x - pose.x).hypot(p.y - pose.y)).fold(f64::INFINITY, f64::min);
        self.0.lock().unwrap().push((f.activity, distance));
        Ok(())
    }
}

/// The colours of synthetic observations: road grey and grass.
const ROAD: [u8; 3] = [105, 105, 105];
const GRASS: [u8; 3] = [102, 204, 102];

/// The sensors of synthetic steps: standing still, and rolling straight at 30 units/s.
const STILL: Sensors = Sensors { speed: 0.0, wheel_omega: [0.0; 4], steering: 0.0, gyro: 0.0 };
const ROLLING: Sensors = Sensors { speed: 30.0, ..STILL };

/// A 96x96 observation all one colour.
fn plain(rgb: [u8; 3]) -> Vec<u8> {
    rgb.repeat(96 * 96)
}

/// A 96x96 observation of grey road whose tiles ahead of the car take `shades` in turn, from
/// the car upwards, 8 rows each.
fn shaded_road(shades: [u8; 3]) -> Vec<u8> {
    let mut obs = plain(ROAD);
    for y in 8..64 {
        for x in 42..55 {
            obs[(y * 96 + x) * 3..][..3].fill(shades[(63 - y) / 8 % 3]);
        }
    }
    obs
}

/// Two memories that rolled 50 steps along plain road at 30 units/s: `clean` never taken over,
/// `watched` then held by a person for a moment and, handed back, rolled on in line for the half
/// second that hands it to the lap model.
fn clean_and_handed_back() -> (Rejoin, Rejoin) {
    let road = plain(ROAD);
    let (mut clean, mut watched) = (Rejoin::new(recovery_model()), Rejoin::new(recovery_model()));
    for rejoin in [&mut clean, &mut watched] {
        for _ in 0..50 {
            rejoin.mode(&View { obs: &road, sensors: &ROLLING, world: None }, DT, false);
        }
    }
    for held in [true; 10].into_iter().chain([false; 30]) {
        watched.mode(&View { obs: &road, sensors: &ROLLING, world: None }, DT, held);
    }
    (clean, watched)
}

#[test]
fn back_on_the_road_after_a_hand_back_shades_that_say_backwards_turn_the_car_round() {
    // The memory alone. Ahead of the car the road's shades step down (107, 104, 102, 107, …
    // from the car upwards): it drives the lap backwards. Three such frames in a row after a
    // hand-back, once the lap model drives again, turn it round; without a hand-back the lap
    // model's lap is its own.
    let backwards = shaded_road([107, 104, 102]);
    assert_eq!(facing_along_road(&backwards), Some(Facing::Backward));
    let rolling = ROLLING;
    let (mut clean, mut watched) = clean_and_handed_back();
    let modes =
        |rejoin: &mut Rejoin| -> Vec<Mode> { (0..3).map(|_| rejoin.mode(&View { obs: &backwards, sensors: &rolling, world: None }, DT, false)).collect() };
    assert_eq!(modes(&mut clean), [Mode::Lap; 3]);
    let seen = modes(&mut watched);
    assert_eq!(seen[..2], [Mode::Lap; 2], "{seen:?}");
    // Still rolling at 30 units/s: it brakes with straight wheels first.
    assert!(matches!(seen[2], Mode::TurnRound([0.0, 0.0, brake]) if brake > 0.0), "{seen:?}");
}

#[test]
fn back_on_road_it_drove_before_the_car_driving_it_the_other_way_turns_round() {
    // The memory alone. The lap model drove 60 units east; a person spun the car round on the
    // spot; handed back, it is taken for driving the right way west (here shades that say so,
    // as a stretch seen past a bend might) until the lap model drives again. On plain road,
    // where the shades say nothing, the path it drove says east: ten steps against it, and it
    // turns round.
    let road = plain(ROAD);
    let forwards = shaded_road([102, 104, 107]);
    assert_eq!(facing_along_road(&forwards), Some(Facing::Forward));
    let rolling = ROLLING;
    let spinning = Sensors { speed: 0.0, gyro: std::f64::consts::PI, ..rolling };
    let mut rejoin = Rejoin::new(recovery_model());
    let mut step = |obs: &[u8], sensors: Sensors, held: bool| rejoin.mode(&View { obs, sensors: &sensors, world: None }, DT, held);
    for _ in 0..100 {
        assert_eq!(step(&road, rolling, false), Mode::Lap);
    }
    for _ in 0..50 {
        step(&road, spinning, true);
    }
    let back: Vec<Mode> = (0..30).map(|_| step(&forwards, rolling, false)).collect();
    assert!(back.iter().all(|m| *m == Mode::Lap), "{back:?}");
    let modes: Vec<Mode> = (0..10).map(|_| step(&road, rolling, false)).collect();
    assert_eq!(modes[..9], [Mode::Lap; 9], "{modes:?}");
    assert!(matches!(modes[9], Mode::TurnRound([0.0, 0.0, brake]) if brake > 0.0), "{modes:?}");
}

#[test]
fn after_a_hand_back_a_lap_model_that_leaves_the_road_hands_back_to_the_recovery() {
    // The memory alone: once the lap model drives again after a hand-back, half a second off
    // the road (grass beside and ahead of the car) hands the car to the recovery again; without
    // a hand-back the lap model's lap is its own, on the grass too.
    let grass = plain(GRASS);
    let rolling = ROLLING;
    let (mut clean, mut watched) = clean_and_handed_back();
    let step = |rejoin: &mut Rejoin, obs: &[u8], held: bool| rejoin.mode(&View { obs, sensors: &rolling, world: None }, DT, held);
    let clean_modes: Vec<Mode> = (0..25).map(|_| step(&mut clean, &grass, false)).collect();
    assert!(clean_modes.iter().all(|m| *m == Mode::Lap), "{clean_modes:?}");
    let modes: Vec<Mode> = (0..25).map(|_| step(&mut watched, &grass, false)).collect();
    assert_eq!(modes[..24], [Mode::Lap; 24], "{modes:?}");
    // 39 units past the end of the road it remembers (after a hand-back the path grows only
    // once the shades say the car drives the lap's way), with no road in sight: it heads back,
    // the road behind it, at full lock with no gas at 30 units/s.
    assert!(matches!(modes[24], Mode::Homing([s, 0.0, 0.0]) if s.abs() == 1.0), "{modes:?}");
}
