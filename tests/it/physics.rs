//! Trajectories of the reference's open-loop scripts, within the tolerances reached.

use pitlane::cli::parity_report;
use pitlane::render::ObsMode;

#[test]
fn open_loop_scripts_end_where_gymnasium_does() {
    let dev = parity_report(&crate::reference_file("reference-dev.json"), ObsMode::Off).unwrap();
    // Reached with rapier2d (see docs/simulator.md, "Parity"): step 100 median 0.0012 m, max 0.668 m.
    assert!(dev.pos_error_100_median <= 0.002, "median error at step 100: {}", dev.pos_error_100_median);
    assert!(dev.pos_error_100_max <= 0.7, "max error at step 100: {}", dev.pos_error_100_max);
    assert!(dev.pos_error_50_median <= 0.0005, "median error at step 50: {}", dev.pos_error_50_median);
    assert!(dev.pos_error_50_max <= 0.05, "max error at step 50: {}", dev.pos_error_50_max);
    // Every script ends on the reference's step (the off-track one leaves the playfield then).
    for s in &dev.seeds {
        for p in &s.scripts {
            assert_eq!(p.n_steps, p.ref_n_steps, "seed {} {}", s.seed, p.script);
        }
    }
    // Rewards: only a few steps in 10,000 see a tile one step early or late.
    assert!(dev.reward_mismatches <= 7, "reward mismatches {}", dev.reward_mismatches);

    let retries = parity_report(&crate::reference_file("reference-dev-retries.json"), ObsMode::Off).unwrap();
    assert!(retries.pos_error_100_max <= 0.2, "retries max error {}", retries.pos_error_100_max);
    assert_eq!(retries.reward_mismatches, 0);
}

#[test]
fn car_masses_are_box2d_s() {
    let mut env = pitlane::render::new_env(Default::default(), ObsMode::Off);
    env.reset(Some(0));
    let (hull, wheel) = env.world().unwrap().car.masses();
    // The values Box2D gives (fact sheet §5).
    assert_eq!(hull.mass, 7.06);
    assert!((hull.local_center[1] + 0.0825309).abs() < 1e-6, "{:?}", hull.local_center);
    let inertia_at_origin = hull.inertia + hull.mass * hull.local_center[1] * hull.local_center[1];
    assert!((inertia_at_origin - 18.260364).abs() < 1e-4, "{inertia_at_origin}");
    assert!((wheel.mass - 0.06048).abs() < 1e-7 && (wheel.inertia - 0.0074592).abs() < 1e-8);
}
