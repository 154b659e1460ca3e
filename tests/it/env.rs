use pitlane::render::{ObsMode, new_env};
use pitlane::sim::env::{ActionError, OBS_LEN, StepError};
use pitlane::sim::rng::Pcg64;
use pitlane::sim::{Action, EnvConfig};

fn env(mode: ObsMode) -> pitlane::sim::Env {
    new_env(EnvConfig::default(), mode)
}

#[test]
fn first_reward_includes_the_two_tiles_touched_during_reset() {
    let mut e = env(ObsMode::Off);
    for seed in 0..30 {
        let reset = e.reset(Some(seed));
        assert_eq!(reset.reward, 0.0);
        assert_eq!(reset.info.tiles_visited, 2, "seed {seed}");
        let n = e.world().unwrap().tiles.len() as f64;
        let step = e.step(Action::Continuous([0.0, 0.0, 0.0])).unwrap();
        assert!((step.reward - (2000.0 / n - 0.1)).abs() < 1e-9, "seed {seed}: {}", step.reward);
        let step = e.step(Action::Continuous([0.0, 0.0, 0.0])).unwrap();
        assert!((step.reward + 0.1).abs() < 1e-9);
    }
}

#[test]
fn leaving_the_playfield_terminates_with_minus_100() {
    let mut e = env(ObsMode::Off);
    e.reset(Some(0));
    let mut last = None;
    for _ in 0..400 {
        let s = e.step(Action::Continuous([0.0, 0.5, 0.0])).unwrap();
        if s.terminated {
            last = Some(s);
            break;
        }
    }
    let s = last.expect("half gas straight ahead leaves the playfield");
    assert_eq!(s.reward, -100.0);
    assert_eq!(s.info.lap_finished, Some(false));
    let hull = e.world().unwrap().car.hull_pose();
    assert!(hull.x.abs().max(hull.y.abs()) > pitlane::sim::consts::PLAYFIELD);
}

#[test]
fn every_step_reward_is_tiles_minus_time() {
    let mut e = env(ObsMode::Off);
    e.reset(Some(4));
    let n = e.world().unwrap().tiles.len() as f64;
    // The first step's reward also counts the two tiles touched during reset.
    let mut tiles = 0;
    for k in 0..300 {
        let steer = if k % 60 < 30 { 0.3 } else { -0.3 };
        let s = e.step(Action::Continuous([steer, 0.4, 0.0])).unwrap();
        let new_tiles = s.info.tiles_visited - tiles;
        let expected = new_tiles as f64 * 1000.0 / n - 0.1;
        if !s.terminated {
            assert!((s.reward - expected).abs() < 1e-9, "step {k}: {} vs {expected}", s.reward);
        }
        tiles = s.info.tiles_visited;
    }
}

#[test]
fn the_time_limit_truncates_at_1000_steps() {
    let mut e = env(ObsMode::Off);
    e.reset(Some(1));
    for k in 1..=1000 {
        let s = e.step(Action::Continuous([0.0, 0.0, 0.0])).unwrap();
        assert_eq!(s.truncated, k == 1000, "step {k}");
        assert!(!s.terminated);
    }
}

#[test]
fn same_seed_and_actions_give_identical_episodes_fresh_or_reused() {
    let play = |e: &mut pitlane::sim::Env| {
        e.reset(Some(7));
        let mut rng = Pcg64::from_seed(99);
        let mut out = Vec::new();
        for _ in 0..1000 {
            let a = [rng.uniform(-1.0, 1.0), rng.uniform(0.0, 1.0), rng.uniform(0.0, 0.3)];
            let s = e.step(Action::Continuous(a)).unwrap();
            out.push((s.obs, s.reward.to_bits(), s.sensors.to_array().map(f64::to_bits)));
        }
        out
    };
    let mut reused = env(ObsMode::Fast);
    reused.reset(Some(3));
    for _ in 0..50 {
        reused.step(Action::Continuous([0.5, 1.0, 0.0])).unwrap();
    }
    let a = play(&mut env(ObsMode::Fast));
    let b = play(&mut reused);
    assert!(a == b, "a reused env must replay a seed exactly");
}

#[test]
fn an_unseeded_reset_continues_the_stream() {
    let mut a = env(ObsMode::Off);
    let mut b = env(ObsMode::Off);
    a.reset(Some(5));
    b.reset(Some(5));
    a.reset(None);
    b.reset(None);
    let ta = &a.world().unwrap().track.points;
    assert_eq!(ta, &b.world().unwrap().track.points);
    let mut c = env(ObsMode::Off);
    c.reset(Some(5));
    assert_ne!(ta, &c.world().unwrap().track.points);
}

#[test]
fn bad_actions_are_rejected_with_a_clear_error() {
    let mut e = env(ObsMode::Off);
    let err = e.step(Action::Continuous([0.0, 0.0, 0.0])).unwrap_err();
    assert!(err.to_string().contains("reset"), "{err}");
    e.reset(Some(0));
    let err = e.step(Action::Continuous([0.0, f64::NAN, 0.0])).unwrap_err();
    assert!(matches!(err, StepError::Action(ActionError::NonFinite { index: 1, .. })));
    assert!(err.to_string().contains("gas"), "{err}");
    assert!(matches!(e.step(Action::Discrete(1)).unwrap_err(), StepError::Action(ActionError::WrongKind { .. })));
    // Out-of-range numbers behave as in the reference: gas is clipped, steer is bounded by
    // the joint limits, nothing fails.
    let s = e.step(Action::Continuous([5.0, 3.0, -1.0])).unwrap();
    assert!(s.sensors.to_array().iter().all(|v| v.is_finite()));
}

#[test]
fn discrete_actions_follow_the_reference_table() {
    let mut e = new_env(EnvConfig { continuous: false, ..EnvConfig::default() }, ObsMode::Off);
    e.reset(Some(0));
    assert!(matches!(e.step(Action::Discrete(5)).unwrap_err(), StepError::Action(ActionError::InvalidDiscrete(5))));
    for _ in 0..10 {
        e.step(Action::Discrete(1)).unwrap();
    }
    // Action 1 hands the car −0.6: the front wheels turn right (negative joint angle).
    assert!(e.world().unwrap().car.joint_angle(0) < -0.3);
    for _ in 0..20 {
        e.step(Action::Discrete(3)).unwrap();
    }
    let gas = e.world().unwrap().car.wheels[2].gas;
    assert!((gas - 0.2).abs() < 1e-9, "discrete gas is 0.2, got {gas}");
}

#[test]
fn random_driving_never_produces_nan_or_panics() {
    let mut e = env(ObsMode::Fast);
    let mut rng = Pcg64::from_seed(2024);
    let mut episodes = 0;
    e.reset(Some(11));
    for _ in 0..6000 {
        let a = [rng.uniform(-1.5, 1.5), rng.uniform(-0.5, 1.5), rng.uniform(-0.5, 1.5)];
        let s = e.step(Action::Continuous(a)).unwrap();
        assert_eq!(s.obs.len(), OBS_LEN);
        assert!(s.sensors.to_array().iter().all(|v| v.is_finite()), "{:?}", s.sensors);
        assert!(s.reward.is_finite());
        if s.terminated || s.truncated {
            e.reset(None);
            episodes += 1;
        }
    }
    assert!(episodes >= 5, "random driving ends episodes ({episodes})");
}

#[test]
fn the_tile_grid_finds_every_tile_a_car_part_touches_in_the_order_of_a_scan() {
    use pitlane::sim::contact::{Convex, Grid, touching};
    let mut rng = pitlane::sim::rng::Pcg64::from_seed(3);
    let mut checked = 0;
    for seed in 0..12 {
        let mut env = pitlane::render::new_env(pitlane::sim::EnvConfig::default(), pitlane::render::ObsMode::Off);
        env.reset(Some(seed));
        let world = env.world().unwrap();
        let shapes: Vec<&Convex> = world.tiles.iter().map(|t| &t.shape).collect();
        let grid = Grid::new(shapes.iter().copied(), 8.0);
        for _ in 0..400 {
            // A car-sized box somewhere near a random tile (or far off the track), at any angle.
            let near = &shapes[(rng.uniform(0.0, shapes.len() as f64) as usize).min(shapes.len() - 1)];
            let (cx, cy) = if rng.uniform(0.0, 1.0) < 0.9 {
                (near.center[0] + rng.uniform(-12.0, 12.0), near.center[1] + rng.uniform(-12.0, 12.0))
            } else {
                (rng.uniform(-400.0, 400.0), rng.uniform(-400.0, 400.0))
            };
            let (w, h, a) = (rng.uniform(0.2, 2.0), rng.uniform(0.2, 3.0), rng.uniform(0.0, 6.3));
            let corners = [[-w, -h], [w, -h], [w, h], [-w, h]].map(|[x, y]| [cx + x * a.cos() - y * a.sin(), cy + x * a.sin() + y * a.cos()]);
            let part = Convex::new(corners.to_vec());
            let scan: Vec<usize> = (0..shapes.len()).filter(|&t| touching(&part, shapes[t])).collect();
            let mut near = Vec::new();
            grid.candidates(&part, &mut near);
            let found: Vec<usize> = near.into_iter().filter(|&t| touching(&part, shapes[t])).collect();
            assert_eq!(found, scan, "seed {seed}, a part at ({cx:.1}, {cy:.1})");
            checked += usize::from(!scan.is_empty());
        }
    }
    assert!(checked > 1000, "only {checked} of the parts touched a tile");
}
