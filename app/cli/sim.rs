//! The simulator commands: track, rollout, parity, render, bench env.

use crate::parity::{self, CarCreate, ReferenceFile, Rollout, Script};
use crate::render::raster::{ExactRenderer, FastRenderer};
use crate::render::scene::{self, CarShapes, Scene};
use crate::render::{ObsMode, new_env};
use crate::sim::env::NoObservation;
use crate::sim::rng::Pcg64;
use crate::sim::track::{Palette, Track};
use crate::sim::{Action, Env, EnvConfig};
use anyhow::{Context, bail};
use rayon::prelude::*;
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Parses `[[repeat, [steer, gas, brake]], …]`.
pub fn parse_script(text: &str) -> anyhow::Result<Script> {
    let script: Script = serde_json::from_str(text)
        .with_context(|| format!("--actions {text:?} is not a JSON list of [repeat, [steer, gas, brake]], e.g. '[[100,[0,1,0]],[50,[-0.5,1,0]]]'"))?;
    for (i, (_, a)) in script.iter().enumerate() {
        if a.iter().any(|v| !v.is_finite()) {
            bail!("--actions: entry {i} has a non-finite number; actions must be finite");
        }
    }
    Ok(script)
}

/// The per-seed object of `reference-dev.json`, for `pitlane track --json`.
#[derive(Serialize)]
pub struct TrackReport {
    pub seed: u64,
    pub n_tiles: usize,
    pub failed_attempts: u32,
    pub track: Vec<[f64; 4]>,
    pub road_poly_xy: Vec<[f64; 8]>,
    pub road_poly_rgb: Vec<[f64; 3]>,
    pub n_border_polys: usize,
    pub car_create: CarCreate,
}

pub fn track_report(seed: u64, domain_randomize: bool) -> TrackReport {
    let mut rng = Pcg64::from_seed(seed);
    let palette = if domain_randomize { Palette::randomized(&mut rng) } else { Palette::default() };
    let track = Track::generate(&mut rng, palette.road);
    let start = track.points[0];
    TrackReport {
        seed,
        n_tiles: track.n_tiles(),
        failed_attempts: track.failed_attempts,
        track: track.points.iter().map(|p| [p.alpha, p.beta, p.x, p.y]).collect(),
        road_poly_xy: track
            .road_polys
            .iter()
            .map(|p| {
                let q = p.quad;
                [q[0][0], q[0][1], q[1][0], q[1][1], q[2][0], q[2][1], q[3][0], q[3][1]]
            })
            .collect(),
        road_poly_rgb: track.road_polys.iter().map(|p| p.color).collect(),
        n_border_polys: track.n_border_polys(),
        car_create: CarCreate { angle: start.beta, x: start.x, y: start.y },
    }
}

pub fn track(TrackArgs { seed, json, domain_randomize }: TrackArgs) -> anyhow::Result<()> {
    let report = track_report(seed, domain_randomize);
    if json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        let length: f64 = (0..report.track.len())
            .map(|i| {
                let (a, b) = (report.track[i], report.track[(i + 1) % report.track.len()]);
                ((a[2] - b[2]).powi(2) + (a[3] - b[3]).powi(2)).sqrt()
            })
            .sum();
        println!("seed {seed}: {} tiles, {} kerb polygons, {:.0} m long", report.n_tiles, report.n_border_polys, length);
        println!("attempts thrown away by the closure test: {}", report.failed_attempts);
        let c = report.car_create;
        println!("car starts at ({:.3}, {:.3}) heading {:.4} rad", c.x, c.y, c.angle);
    }
    Ok(())
}

pub fn rollout(RolloutArgs { seed, actions, render: mode, json }: RolloutArgs) -> anyhow::Result<()> {
    let script = parse_script(&actions)?;
    let r = parity::rollout(seed, &script, mode, EnvConfig::default())?;
    if json {
        println!("{}", serde_json::to_string(&r)?);
    } else {
        println!("seed {seed}: {} steps, return {:.4}", r.n_steps, r.total);
        if let (Some(x), Some(y)) = (r.steps.x.last(), r.steps.y.last()) {
            println!("hull ends at ({x:.3}, {y:.3}), {} tiles visited", r.steps.tiles_visited.last().unwrap_or(&0));
        }
        for (k, d) in &r.obs {
            println!("obs after step {k}: sha256 {}", d.sha256);
        }
    }
    Ok(())
}

/// Rounds like the reference's 6-significant-digit floats.
fn round6(v: f64) -> f64 {
    format!("{v:.5e}").parse().unwrap_or(v)
}

/// One script of one seed compared with the reference.
#[derive(Debug, Serialize, Clone)]
pub struct ScriptParity {
    pub seed: u64,
    pub script: String,
    pub n_steps: usize,
    pub ref_n_steps: usize,
    /// Steps whose reward differs from the reference's (beyond its 6-digit rounding).
    pub reward_mismatches: usize,
    pub return_error: f64,
    /// Hull position error (m) after steps 50 and 100, where both runs got that far.
    pub pos_error_50: Option<f64>,
    pub pos_error_100: Option<f64>,
    pub obs_equal: usize,
    pub obs_compared: usize,
}

#[derive(Debug, Serialize, Clone)]
pub struct SeedParity {
    pub seed: u64,
    pub track_exact: bool,
    pub polygons_exact: bool,
    pub scripts: Vec<ScriptParity>,
}

#[derive(Debug, Serialize)]
pub struct ParityReport {
    pub render: ObsMode,
    pub seeds: Vec<SeedParity>,
    pub tracks_exact: usize,
    pub reward_mismatches: usize,
    pub pos_error_100_median: f64,
    pub pos_error_100_max: f64,
    pub pos_error_50_median: f64,
    pub pos_error_50_max: f64,
    pub obs_equal: usize,
    pub obs_compared: usize,
}

pub fn parity_report(reference: &ReferenceFile, mode: ObsMode) -> anyhow::Result<ParityReport> {
    let seeds: Vec<SeedParity> = reference.seeds.par_iter().map(|s| seed_parity(s, mode)).collect::<anyhow::Result<_>>()?;
    let scripts: Vec<&ScriptParity> = seeds.iter().flat_map(|s| &s.scripts).collect();
    let stats = |pick: fn(&ScriptParity) -> Option<f64>| {
        let mut v: Vec<f64> = scripts.iter().filter_map(|s| pick(s)).collect();
        v.sort_by(f64::total_cmp);
        let median = if v.is_empty() { f64::NAN } else { v[v.len() / 2] };
        (median, v.last().copied().unwrap_or(f64::NAN))
    };
    let (m100, x100) = stats(|s| s.pos_error_100);
    let (m50, x50) = stats(|s| s.pos_error_50);
    Ok(ParityReport {
        render: mode,
        tracks_exact: seeds.iter().filter(|s| s.track_exact && s.polygons_exact).count(),
        reward_mismatches: scripts.iter().map(|s| s.reward_mismatches).sum(),
        pos_error_100_median: m100,
        pos_error_100_max: x100,
        pos_error_50_median: m50,
        pos_error_50_max: x50,
        obs_equal: scripts.iter().map(|s| s.obs_equal).sum(),
        obs_compared: scripts.iter().map(|s| s.obs_compared).sum(),
        seeds,
    })
}

fn seed_parity(s: &parity::SeedReference, mode: ObsMode) -> anyhow::Result<SeedParity> {
    let mine = track_report(s.seed, false);
    let track_exact = mine.n_tiles == s.n_tiles
        && mine.failed_attempts == s.failed_attempts
        && mine.track.len() == s.track.len()
        && mine.track.iter().zip(&s.track).all(|(a, b)| a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits()))
        && mine.car_create == s.car_create;
    let polygons_exact = mine.n_border_polys == s.n_border_polys
        && mine.road_poly_xy.len() == s.road_poly_xy.len()
        && mine.road_poly_xy.iter().zip(&s.road_poly_xy).all(|(a, b)| a.iter().zip(b).all(|(x, y)| round6(*x) == *y))
        && mine.road_poly_rgb.iter().zip(&s.road_poly_rgb).all(|(a, b)| a.iter().zip(b).all(|(x, y)| round6(*x) == *y));
    let mut scripts = Vec::new();
    for (name, r) in &s.scripts {
        let mine = parity::rollout(s.seed, &r.actions, mode, EnvConfig::default())?;
        scripts.push(compare_script(s.seed, name, &mine, r, mode));
    }
    Ok(SeedParity { seed: s.seed, track_exact, polygons_exact, scripts })
}

fn compare_script(seed: u64, name: &str, mine: &Rollout, r: &parity::ScriptReference, mode: ObsMode) -> ScriptParity {
    let n = mine.n_steps.min(r.n_steps);
    let reward_mismatches =
        (0..n).filter(|&k| (mine.steps.reward[k] - r.steps.reward[k]).abs() > 1e-4 + 1e-5 * r.steps.reward[k].abs()).count() + mine.n_steps.abs_diff(r.n_steps);
    let pos_error =
        |k: usize| (k <= n && k > 0).then(|| ((mine.steps.x[k - 1] - r.steps.x[k - 1]).powi(2) + (mine.steps.y[k - 1] - r.steps.y[k - 1]).powi(2)).sqrt());
    let (mut obs_equal, mut obs_compared) = (0, 0);
    if mode == ObsMode::Exact {
        for (k, d) in &r.obs {
            if let Some(m) = mine.obs.get(k) {
                obs_compared += 1;
                obs_equal += usize::from(m.sha256 == d.sha256);
            }
        }
    }
    ScriptParity {
        seed,
        script: name.to_string(),
        n_steps: mine.n_steps,
        ref_n_steps: r.n_steps,
        reward_mismatches,
        return_error: mine.total - r.total,
        pos_error_50: pos_error(50),
        pos_error_100: pos_error(100),
        obs_equal,
        obs_compared,
    }
}

pub fn parity(ParityArgs { reference, render: mode, json }: ParityArgs) -> anyhow::Result<()> {
    let path = reference.as_path();
    let reference = parity::load_reference(path)?;
    let report = parity_report(&reference, mode)?;
    if json {
        println!("{}", serde_json::to_string_pretty(&report)?);
        return Ok(());
    }
    let fmt = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.4}"));
    println!("{:>6} {:<22} {:>6} {:>7} {:>7} {:>9} {:>9} {:>9} {:>6}", "seed", "script", "track", "steps", "ref", "rew.miss", "err@50 m", "err@100 m", "obs=");
    for s in &report.seeds {
        for p in &s.scripts {
            println!(
                "{:>6} {:<22} {:>6} {:>7} {:>7} {:>9} {:>9} {:>9} {:>6}",
                s.seed,
                p.script,
                if s.track_exact && s.polygons_exact { "exact" } else { "DIFF" },
                p.n_steps,
                p.ref_n_steps,
                p.reward_mismatches,
                fmt(p.pos_error_50),
                fmt(p.pos_error_100),
                if p.obs_compared > 0 { format!("{}/{}", p.obs_equal, p.obs_compared) } else { "-".into() },
            );
        }
    }
    println!();
    println!("tracks and polygons exact: {}/{}", report.tracks_exact, report.seeds.len());
    println!("reward mismatches: {}", report.reward_mismatches);
    println!(
        "hull position error: step 50 median {:.4} m, max {:.4} m; step 100 median {:.4} m, max {:.4} m",
        report.pos_error_50_median, report.pos_error_50_max, report.pos_error_100_median, report.pos_error_100_max
    );
    if mode == ObsMode::Exact {
        println!("observations byte-identical: {}/{}", report.obs_equal, report.obs_compared);
    }
    Ok(())
}

/// Plays `steps` steps of `script` (its last action repeats past its end).
fn play(env: &mut Env, seed: u64, script: &Script, steps: u32) -> anyhow::Result<()> {
    env.reset(Some(seed));
    let mut actions = script.iter().flat_map(|&(n, a)| std::iter::repeat_n(a, n as usize));
    let mut last = [0.0; 3];
    for _ in 0..steps {
        if let Some(a) = actions.next() {
            last = a;
        }
        env.step(Action::Continuous(last))?;
    }
    Ok(())
}

pub fn render(RenderArgs { seed, actions, steps, out, size, render: mode }: RenderArgs) -> anyhow::Result<()> {
    let script = &parse_script(&actions)?;
    let (w, h) = super::parse_size(&size)?;
    let out = out.as_path();
    let mut env = Env::new(EnvConfig::default(), Box::new(NoObservation));
    play(&mut env, seed, script, steps)?;
    let world = env.world().context("the env has a world after reset")?;
    let mut scene = Scene::default();
    scene::build(world, &CarShapes::default(), &mut scene);
    let rgb: Vec<u8> = match (mode, w, h) {
        (ObsMode::Exact, crate::sim::consts::STATE_W, crate::sim::consts::STATE_H) => {
            let mut r = ExactRenderer::default();
            let mut obs = Vec::new();
            crate::sim::env::Observer::observe(&mut r, world, &mut obs);
            obs
        }
        (ObsMode::Exact, crate::sim::consts::WINDOW_W, crate::sim::consts::WINDOW_H) => {
            let mut r = ExactRenderer::default();
            r.draw_surface(&scene);
            r.surface().rgb()
        }
        (ObsMode::Exact, _, _) => bail!("--render exact draws 96x96 (the observation) or 1000x800 (the drawing surface); use --render fast for {w}x{h}"),
        (ObsMode::Fast, _, _) => {
            let mut r = FastRenderer::new(w, h);
            let mut rgb = Vec::new();
            r.render(world, &mut rgb);
            rgb
        }
        (ObsMode::Off, _, _) => bail!("--render off draws nothing; choose exact or fast"),
    };
    write_png(out, w, h, &rgb)?;
    println!("wrote {} ({w}x{h}, seed {seed}, after {steps} steps)", out.display());
    Ok(())
}

pub fn write_png(path: &Path, w: usize, h: usize, rgb: &[u8]) -> anyhow::Result<()> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create the folder {}", dir.display()))?;
    }
    image::save_buffer(path, rgb, w as u32, h as u32, image::ExtendedColorType::Rgb8).with_context(|| format!("cannot write the PNG {}", path.display()))
}

#[derive(Debug, Serialize)]
pub struct EnvBench {
    pub render: ObsMode,
    /// The vector path exact mode's `smoothscale` ran on (`render::smoothscale::Isa`).
    pub simd: &'static str,
    pub steps: u32,
    pub steps_per_s: f64,
    pub episodes: u32,
    pub resets: u32,
    pub reset_ms_median: f64,
    pub reset_ms_mean: f64,
    pub reset_ms_max: f64,
    pub resets_per_s: f64,
}

/// Random actions (seeded), resetting at episode end, as `bench_gym.py` measures Gymnasium.
pub fn bench_env_run(steps: u32, resets: u32, mode: ObsMode) -> anyhow::Result<EnvBench> {
    let mut env = new_env(EnvConfig::default(), mode);
    let mut rng = Pcg64::from_seed(12345);
    env.reset(Some(0));
    let mut episodes = 1;
    let start = Instant::now();
    for _ in 0..steps {
        let a = [rng.uniform(-1.0, 1.0), rng.uniform(0.0, 1.0), rng.uniform(0.0, 1.0)];
        let s = env.step(Action::Continuous(a))?;
        if s.terminated || s.truncated {
            env.reset(None);
            episodes += 1;
        }
    }
    let steps_per_s = f64::from(steps) / start.elapsed().as_secs_f64();
    let mut times = Vec::with_capacity(resets as usize);
    for seed in 0..resets {
        let t = Instant::now();
        env.reset(Some(u64::from(seed)));
        times.push(t.elapsed().as_secs_f64() * 1e3);
    }
    times.sort_by(f64::total_cmp);
    let mean = times.iter().sum::<f64>() / times.len().max(1) as f64;
    Ok(EnvBench {
        render: mode,
        simd: crate::render::smoothscale::Isa::detected().name(),
        steps,
        steps_per_s,
        episodes,
        resets,
        reset_ms_median: times.get(times.len() / 2).copied().unwrap_or(f64::NAN),
        reset_ms_mean: mean,
        reset_ms_max: times.last().copied().unwrap_or(f64::NAN),
        resets_per_s: 1e3 / mean,
    })
}

pub fn bench_env(BenchEnvArgs { steps, render: mode, resets, json }: BenchEnvArgs) -> anyhow::Result<()> {
    if steps == 0 {
        bail!("--steps must be at least 1");
    }
    let b = bench_env_run(steps, resets, mode)?;
    if json {
        println!("{}", serde_json::to_string(&b)?);
    } else {
        println!("render {}: {:.0} steps/s over {} steps ({} episodes; vector path {})", b.render.name(), b.steps_per_s, b.steps, b.episodes, b.simd);
        if b.resets > 0 {
            println!(
                "reset: median {:.3} ms, mean {:.3} ms, max {:.3} ms ({:.0} resets/s)",
                b.reset_ms_median, b.reset_ms_mean, b.reset_ms_max, b.resets_per_s
            );
        }
    }
    Ok(())
}

// The arguments of `pitlane track`.
#[derive(clap::Args)]
pub struct TrackArgs {
    #[arg(long)]
    pub seed: u64,
    /// Print one JSON object with the keys of a per-seed object of reference-dev.json.
    #[arg(long)]
    pub json: bool,
    /// Draw the colours as CarRacing(domain_randomize=True) does.
    #[arg(long)]
    pub domain_randomize: bool,
}

// The arguments of `pitlane rollout`.
#[derive(clap::Args)]
pub struct RolloutArgs {
    #[arg(long)]
    pub seed: u64,
    /// JSON list of [repeat, [steer, gas, brake]], e.g. '[[100,[0,1,0]],[50,[-0.5,1,0]]]'.
    #[arg(long)]
    pub actions: String,
    #[arg(long, value_parser = crate::cli::values::obs_mode(), default_value = "exact")]
    pub render: crate::render::ObsMode,
    /// Print the result as JSON (keys of `scripts.NAME` in the reference files).
    #[arg(long)]
    pub json: bool,
}

// The arguments of `pitlane parity`.
#[derive(clap::Args)]
pub struct ParityArgs {
    /// A file written by shared/tools/gymnasium/dump_reference.py.
    #[arg(long)]
    pub reference: PathBuf,
    #[arg(long, value_parser = crate::cli::values::obs_mode(), default_value = "exact")]
    pub render: crate::render::ObsMode,
    /// Print the report as JSON instead of a table.
    #[arg(long)]
    pub json: bool,
}

// The arguments of `pitlane render`.
#[derive(clap::Args)]
pub struct RenderArgs {
    #[arg(long)]
    pub seed: u64,
    /// JSON list of [repeat, [steer, gas, brake]]; the last action repeats if K is larger.
    #[arg(long, default_value = "[[1,[0,0,0]]]")]
    pub actions: String,
    /// Steps to play before taking the picture (0 = the observation returned by reset).
    #[arg(long, default_value_t = 0)]
    pub steps: u32,
    #[arg(long)]
    pub out: PathBuf,
    /// Picture size WxH. 96x96 is the observation; `exact` also renders 1000x800 (the
    /// reference's drawing surface); `fast` renders any size.
    #[arg(long, default_value = "96x96")]
    pub size: String,
    #[arg(long, value_parser = crate::cli::values::obs_mode(), default_value = "exact")]
    pub render: crate::render::ObsMode,
}

// The arguments of `pitlane bench env`.
#[derive(clap::Args)]
pub struct BenchEnvArgs {
    #[arg(long, default_value_t = 20_000)]
    pub steps: u32,
    #[arg(long, value_parser = crate::cli::values::obs_mode(), default_value = "fast")]
    pub render: crate::render::ObsMode,
    #[arg(long, default_value_t = 50)]
    pub resets: u32,
    #[arg(long)]
    pub json: bool,
}
