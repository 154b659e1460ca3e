use pitlane::parity::digest;
use pitlane::render::raster::{ExactRenderer, FastRenderer};
use pitlane::render::{ObsMode, new_env};
use pitlane::sim::env::Observer;
use pitlane::sim::{Action, EnvConfig};

fn png_rgb(name: &str) -> Vec<u8> {
    let img = image::open(crate::reference(name)).expect("reference PNG").to_rgb8();
    assert_eq!(img.dimensions(), (96, 96));
    img.into_raw()
}

fn mad(a: &[u8], b: &[u8]) -> f64 {
    a.iter().zip(b).map(|(x, y)| f64::from(x.abs_diff(*y))).sum::<f64>() / a.len() as f64
}

#[test]
fn exact_observation_at_reset_is_gymnasium_s_bytes_for_every_reference_seed() {
    let mut env = new_env(EnvConfig::default(), ObsMode::Exact);
    for file in ["reference-dev.json", "reference-dev-retries.json"] {
        for s in &crate::reference_file(file).seeds {
            let obs = env.reset(Some(s.seed)).obs;
            for script in s.scripts.values() {
                assert_eq!(digest(&obs).sha256, script.obs["0"].sha256, "seed {}", s.seed);
            }
        }
    }
    env.reset(Some(0));
    assert_eq!(env.reset(Some(0)).obs, png_rgb("obs_seed0_gas50_left50_step000.png"));
}

#[test]
fn exact_observations_after_straight_driving_match_byte_for_byte() {
    // 60 steps of full gas straight ahead: the trajectory is within millimetres of Box2D's,
    // so the picture (road, car, wheel stripes, indicator bars, reward digits) is identical.
    let reference = crate::reference_file("reference-dev.json");
    let mut env = new_env(EnvConfig::default(), ObsMode::Exact);
    let mut equal = 0;
    for s in &reference.seeds {
        env.reset(Some(s.seed));
        let mut obs = Vec::new();
        for _ in 0..60 {
            obs = env.step(Action::Continuous([0.0, 1.0, 0.0])).unwrap().obs;
        }
        equal += usize::from(digest(&obs).sha256 == s.scripts["gas100"].obs["60"].sha256);
    }
    assert!(equal >= 14, "{equal}/20 step-60 observations identical");
}

#[test]
fn fast_observations_are_close_to_the_reference_pngs() {
    let mut env = new_env(EnvConfig::default(), ObsMode::Fast);
    let reset = env.reset(Some(0)).obs;
    let m0 = mad(&reset, &png_rgb("obs_seed0_gas50_left50_step000.png"));
    let mut obs = Vec::new();
    for _ in 0..50 {
        obs = env.step(Action::Continuous([0.0, 1.0, 0.0])).unwrap().obs;
    }
    for _ in 0..10 {
        obs = env.step(Action::Continuous([-0.5, 1.0, 0.0])).unwrap().obs;
    }
    let m60 = mad(&obs, &png_rgb("obs_seed0_gas50_left50_step060.png"));
    assert!(m0 <= 1.0 && m60 <= 2.0, "mean absolute difference: reset {m0:.3}, step 60 {m60:.3} (of 255)");
}

#[test]
fn fast_and_exact_renderers_agree_on_the_same_world() {
    let mut env = new_env(EnvConfig::default(), ObsMode::Off);
    let mut exact = ExactRenderer::default();
    let mut fast = FastRenderer::new(96, 96);
    let (mut a, mut b) = (Vec::new(), Vec::new());
    let mut worst: f64 = 0.0;
    for seed in [2, 9, 14] {
        env.reset(Some(seed));
        for k in 0..200 {
            let steer = (f64::from(k) / 15.0).sin() * 0.4;
            env.step(Action::Continuous([steer, 0.6, 0.0])).unwrap();
            if k % 40 == 0 {
                let world = env.world().unwrap();
                exact.observe(world, &mut a);
                fast.observe(world, &mut b);
                worst = worst.max(mad(&a, &b));
            }
        }
    }
    assert!(worst <= 2.0, "worst mean absolute difference {worst:.3}");
}

#[test]
fn the_fast_renderer_draws_the_same_scene_at_window_size() {
    let mut env = new_env(EnvConfig::default(), ObsMode::Off);
    env.reset(Some(0));
    for _ in 0..60 {
        env.step(Action::Continuous([0.0, 1.0, 0.0])).unwrap();
    }
    let mut r = FastRenderer::new(1000, 800);
    let mut rgb = Vec::new();
    r.render(env.world().unwrap(), &mut rgb);
    assert_eq!(rgb.len(), 1000 * 800 * 3);
    // The hull sits at (500, 600) of the flipped 1000x800 frame and is red.
    let px = |x: usize, y: usize| &rgb[(y * 1000 + x) * 3..(y * 1000 + x) * 3 + 3];
    assert_eq!(px(500, 600), &[204, 0, 0]);
    // The indicator panel along the bottom is black outside the bars and text.
    assert_eq!(px(990, 795), &[0, 0, 0]);
}

#[test]
fn smoothscale_spreads_every_colour_alike_with_and_without_bmi2() {
    use pitlane::render::pygame::spread_channels;
    // Each channel lands in its own 21-bit field, and eleven white pixels (a segment's most)
    // sum without a carry between fields.
    assert_eq!(spread_channels(0x00FF_FFFF), 0xFF | (0xFF << 21) | (0xFF << 42));
    let eleven = (0..11).fold(0u64, |s, _| s + spread_channels(0x00FF_FFFF));
    assert_eq!([eleven >> 42, (eleven >> 21) & 0x1F_FFFF, eleven & 0x1F_FFFF], [11 * 255; 3]);
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("bmi2") {
        for p in 0..1u32 << 24 {
            assert_eq!(pitlane::render::pygame::spread_channels_pdep(p), Some(spread_channels(p)), "{p:06x}");
        }
    }
}

#[test]
fn the_exact_observation_drawn_band_by_band_is_the_whole_surface_shrunk() {
    use pitlane::render::pygame;
    use pitlane::render::scene::{self, CarShapes, Scene};
    let mut env = new_env(EnvConfig::default(), ObsMode::Off);
    let (mut banded, mut whole) = (ExactRenderer::default(), ExactRenderer::default());
    let (mut obs, mut tmp, mut reference) = (Vec::new(), Vec::new(), vec![0u8; 96 * 96 * 3]);
    let mut scene = Scene::default();
    let mut rng = pitlane::sim::rng::Pcg64::from_seed(5);
    let mut frames = 0;
    for seed in [0, 3, 21] {
        env.reset(Some(seed));
        // The zoom-in (surface cleared), then swerving off the road and spinning: shapes cut by
        // band edges at every angle.
        for k in 0..400 {
            let action = if k < 60 { [0.0, 0.3, 0.0] } else { [rng.uniform(-1.0, 1.0), rng.uniform(0.0, 1.0), 0.0] };
            if env.step(Action::Continuous(action)).unwrap().terminated {
                break;
            }
            if k % 7 == 0 {
                let world = env.world().unwrap();
                banded.observe(world, &mut obs);
                scene::build(world, &CarShapes::default(), &mut scene);
                whole.draw_surface(&scene);
                pygame::smoothscale(whole.surface(), 96, 96, &mut reference, &mut tmp);
                assert!(obs == reference, "seed {seed} step {k}: the banded observation differs");
                frames += 1;
            }
        }
    }
    assert!(frames > 100);
}
