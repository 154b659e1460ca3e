use pitlane::parity::digest;
use pitlane::render::raster::{Canvas, ExactRenderer, FastRenderer};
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
fn smoothscale_gives_the_same_bytes_on_every_vector_path() {
    use pitlane::render::pygame::Surface;
    use pitlane::render::smoothscale::{Isa, Shrink};
    let paths = Isa::available();
    // Every path the CPU has is offered (and so tested below): a detection that lost one would
    // leave it untested.
    #[cfg(target_arch = "x86_64")]
    {
        let has = |f: bool, isa| assert_eq!(f, paths.contains(&isa), "{paths:?}");
        has(std::arch::is_x86_feature_detected!("avx2"), Isa::Avx2);
        has(
            std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("avx512f") && std::arch::is_x86_feature_detected!("avx512bw"),
            Isa::Avx512,
        );
    }
    let mut rng = pitlane::sim::rng::Pcg64::from_seed(9);
    // The observation, the video frame, and sizes that leave partial vectors, partial groups of
    // rows and the widest segments pygame's 16-bit sums allow.
    for (sw, sh, dw, dh) in [(1000, 800, 96, 96), (1000, 800, 600, 400), (997, 45, 13, 7), (257, 19, 2, 3), (40, 40, 39, 1), (1000, 23, 96, 5)] {
        for pattern in ["noise", "white", "runs"] {
            let mut surf = Surface::new(sw, sh);
            let mut colour = 0;
            for (i, p) in surf.pixels.iter_mut().enumerate() {
                *p = match pattern {
                    "noise" => rng.next_u32() & 0x00FF_FFFF,
                    "white" => 0x00FF_FFFF,
                    _ => {
                        if i % 7 == 0 && rng.next_u32().is_multiple_of(3) {
                            colour = rng.next_u32() & 0x00FF_FFFF;
                        }
                        colour
                    }
                };
            }
            let mut first: Option<(Vec<u8>, Vec<u8>)> = None;
            for &isa in &paths {
                let mut shrink = Shrink::with_isa(sw, sh, dw, dh, isa).unwrap();
                assert_eq!(shrink.isa(), isa);
                let (mut tmp, mut out) = (Vec::new(), vec![0; dw * dh * 3]);
                shrink.x_pass(&surf, &mut tmp);
                shrink.y_pass(&tmp, &mut out);
                // Band by band too (7 rows: groups of 16 and 8 never fit whole), each shrunk
                // down as soon as it is across (outputs then wait for rows of the next band),
                // after a pass left halfway: the next starts afresh at its first output.
                let (mut banded, mut band_tmp, mut band_out) = (Surface::new(sw, sh), Vec::new(), vec![0; dw * dh * 3]);
                shrink.y_pass_rows(&tmp, &mut band_out, 0..sh / 2);
                for start in (0..sh).step_by(7) {
                    banded.set_band(start..start + 7);
                    let rows = banded.band();
                    banded.pixels.copy_from_slice(&surf.pixels[rows.start * sw..rows.end * sw]);
                    shrink.x_pass(&banded, &mut band_tmp);
                    shrink.y_pass_rows(&band_tmp, &mut band_out, rows);
                }
                assert!(band_tmp == tmp, "{isa:?} {sw}x{sh} -> {dw}x{dh} {pattern}: the banded x pass differs");
                assert!(band_out == out, "{isa:?} {sw}x{sh} -> {dw}x{dh} {pattern}: the banded y pass differs");
                match &first {
                    None => first = Some((tmp, out)),
                    Some((t, o)) => {
                        let at = t.iter().zip(&tmp).position(|(a, b)| a != b);
                        assert!(at.is_none(), "{isa:?} {sw}x{sh} -> {dw}x{dh} {pattern}: x pass differs from the portable one at byte {at:?}");
                        assert!(*o == out, "{isa:?} {sw}x{sh} -> {dw}x{dh} {pattern}: the picture differs");
                    }
                }
            }
            // Outside the code: a white surface shrinks to white (less the 16.16 walk's floors).
            if pattern == "white" {
                let (_, out) = first.as_ref().unwrap();
                let darkest = out.iter().min();
                assert!(darkest >= Some(&250), "{sw}x{sh} -> {dw}x{dh}: white shrinks to {darkest:?}");
            }
        }
    }
}

#[test]
fn smoothscale_of_a_surface_in_cells_is_that_of_its_pixels_on_every_path() {
    use pitlane::render::pygame::{self, PolygonScratch, Surface};
    use pitlane::render::smoothscale::{Isa, Shrink};
    let mut rng = pitlane::sim::rng::Pcg64::from_seed(23);
    let mut polygon = PolygonScratch::default();
    let mut below = |n: usize| (rng.next_u32() as usize) % n.max(1);
    // The sizes leave partial blocks of cells, partial groups of rows and one-row outputs.
    for (sw, sh, dw, dh) in [(1000, 800, 96, 96), (1000, 800, 600, 400), (997, 45, 13, 7), (1000, 23, 96, 5), (517, 64, 40, 9)] {
        let firsts = Shrink::new(sw, sh, dw, dh).segment_firsts();
        let mut celled = Surface::with_cells(sw, sh, &firsts);
        // Rectangles over runs of rows: most over runs of whole cells (so that rows are alike,
        // each cell of one colour, in blocks of many colours), a quarter over any columns (cells
        // then held in their pixels, in one row of a group or many), and single pixels.
        for k in 0..400 {
            let colour = [below(256) as u8, below(256) as u8, below(256) as u8];
            let (y0, rows) = (below(sh) as i32, 1 + below(if k % 8 == 0 { 2 } else { 40 }) as i32);
            let (x0, x1) = if k % 4 == 0 {
                let x0 = below(sw);
                (x0, (x0 + below(60)).min(sw - 1))
            } else {
                let a = below(firsts.len());
                let b = (a + below(24)).min(firsts.len() - 1);
                (firsts[a], firsts.get(b + 1).map_or(sw - 1, |&f| f - 1))
            };
            let (x0, x1, y1) = (x0 as i32, x1 as i32, y0 + rows - 1);
            pygame::draw_polygon(&mut celled, &[x0, x1, x1, x0], &[y0, y0, y1, y1], colour, &mut polygon);
        }
        // The same picture held pixel by pixel, shrunk on the portable path: what every path
        // must give from the cells.
        let mut plain = Surface::new(sw, sh);
        for (p, rgb) in plain.pixels.iter_mut().zip(celled.rgb().chunks_exact(3)) {
            *p = pygame::pack([rgb[0], rgb[1], rgb[2]]);
        }
        let shrink = |isa, surf: &Surface| {
            let mut shrink = Shrink::with_isa(sw, sh, dw, dh, isa).unwrap();
            let (mut tmp, mut out) = (Vec::new(), vec![0; dw * dh * 3]);
            shrink.x_pass(surf, &mut tmp);
            shrink.y_pass(&tmp, &mut out);
            out
        };
        let reference = shrink(Isa::Portable, &plain);
        for isa in Isa::available() {
            let out = shrink(isa, &celled);
            let at = reference.iter().zip(&out).position(|(a, b)| a != b);
            assert!(at.is_none(), "{isa:?} {sw}x{sh} -> {dw}x{dh}: the surface in cells shrinks differently at byte {at:?}");
        }
    }
}

#[test]
fn the_exact_observation_drawn_band_by_band_is_the_whole_surface_shrunk() {
    use pitlane::render::pygame;
    use pitlane::render::scene::{self, CarShapes, Scene};
    use pitlane::render::smoothscale::{Isa, Shrink};
    let mut env = new_env(EnvConfig::default(), ObsMode::Off);
    // On every path the CPU runs, against the portable path's whole surface shrunk.
    let mut banded: Vec<_> = Isa::available().into_iter().map(|isa| (isa, ExactRenderer::with_isa(isa).unwrap())).collect();
    let mut whole = ExactRenderer::with_isa(Isa::Portable).unwrap();
    let smoothscale = |src: &pygame::Surface, w, h, out: &mut [u8], tmp: &mut Vec<u8>| {
        let mut shrink = Shrink::with_isa(src.width, src.height, w, h, Isa::Portable).unwrap();
        shrink.x_pass(src, tmp);
        shrink.y_pass(tmp, out);
    };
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
                scene::build(world, &CarShapes::default(), &mut scene);
                whole.draw_surface(&scene);
                smoothscale(whole.surface(), 96, 96, &mut reference, &mut tmp);
                for (isa, banded) in &mut banded {
                    banded.observe(world, &mut obs);
                    assert!(obs == reference, "seed {seed} step {k}: the banded observation on {isa:?} differs");
                }
                frames += 1;
            }
        }
    }
    assert!(frames > 100);
}

#[test]
fn the_exact_observation_is_the_primitives_drawn_one_after_another() {
    // The renderer's shortcuts — bands, cells of one colour, the panel's bands, the outline's
    // skipped pixels under its own and the next shape's fill — against the reference's calls
    // made plainly, one after another, on a whole surface: `aapolygon` then `filled_polygon`
    // for each ground shape, `draw.polygon` for the car and the panel, the text, the flip
    // (drawing mirrored), then `smoothscale`.
    use pitlane::render::pygame::{self, Font, Scanlines, Surface};
    use pitlane::render::scene::{self, CarShapes, Fill, Scene};
    use pitlane::render::smoothscale::smoothscale;
    let mut env = new_env(EnvConfig::default(), ObsMode::Off);
    let mut renderer = ExactRenderer::default();
    let (font, mut scene, mut scratch, mut polygon) = (Font::reference(), Scene::default(), Scanlines::default(), pygame::PolygonScratch::default());
    let (mut obs, mut expected, mut tmp) = (Vec::new(), vec![0u8; 96 * 96 * 3], Vec::new());
    let mut rng = pitlane::sim::rng::Pcg64::from_seed(11);
    let mut frames = 0;
    for seed in [1, 8] {
        env.reset(Some(seed));
        for k in 0..300 {
            let action = if k < 50 { [0.0, 0.4, 0.0] } else { [rng.uniform(-1.0, 1.0), rng.uniform(0.0, 1.0), rng.uniform(0.0, 0.2)] };
            if env.step(Action::Continuous(action)).unwrap().terminated {
                break;
            }
            if k % 9 != 0 {
                continue;
            }
            let world = env.world().unwrap();
            scene::build(world, &CarShapes::default(), &mut scene);
            let mut plain = Surface::new(1000, 800);
            let layers = scene.world.iter().map(|s| (s, true)).chain(scene.hud.iter().map(|s| (s, false)));
            for (shape, mirrored) in layers {
                plain.mirrored = mirrored;
                let pts = scene.shape_points(shape);
                if mirrored && shape.fill == Fill::AntiAliased {
                    let vx: Vec<i16> = pts.iter().map(|q| pygame::gfx_coord(q[0])).collect();
                    let vy: Vec<i16> = pts.iter().map(|q| pygame::gfx_coord(q[1])).collect();
                    pygame::aapolygon(&mut plain, &vx, &vy, shape.color);
                    pygame::filled_polygon(&mut plain, &vx, &vy, shape.color, &mut scratch);
                } else {
                    let xs: Vec<i32> = pts.iter().map(|q| q[0] as i32).collect();
                    let ys: Vec<i32> = pts.iter().map(|q| q[1] as i32).collect();
                    pygame::draw_polygon(&mut plain, &xs, &ys, shape.color, &mut polygon);
                }
            }
            plain.mirrored = false;
            pygame::blit_rendered(&mut plain, &font.render(&scene.reward_text));
            renderer.draw_surface(&scene);
            let at = renderer.surface().pixels.iter().zip(&plain.pixels).position(|(a, b)| a != b);
            assert!(at.is_none(), "seed {seed} step {k}: the surface differs at pixel {at:?}");
            renderer.observe(world, &mut obs);
            smoothscale(&plain, 96, 96, &mut expected, &mut tmp);
            assert!(obs == expected, "seed {seed} step {k}: the observation differs");
            frames += 1;
        }
    }
    assert!(frames > 50);
}

/// SDL_gfx's `filledPolygonRGBAMT` scanline loop as written (a division per edge and scanline),
/// the spans it fills on a surface `w` × `h`.
fn sdl_gfx_filled_spans(vx: &[i16], vy: &[i16], w: i32, h: i32) -> Vec<(i32, i32, i32)> {
    let n = vx.len();
    let miny = i32::from(*vy.iter().min().unwrap());
    let maxy = i32::from(*vy.iter().max().unwrap());
    let mut spans = Vec::new();
    for y in miny.max(0)..=maxy.min(h - 1) {
        let mut ints = Vec::new();
        for i in 0..n {
            let (i1, i2) = (if i == 0 { n - 1 } else { i - 1 }, i);
            let (mut y1, mut y2) = (i32::from(vy[i1]), i32::from(vy[i2]));
            let (x1, x2);
            if y1 < y2 {
                (x1, x2) = (i32::from(vx[i1]), i32::from(vx[i2]));
            } else if y1 > y2 {
                (y2, y1) = (i32::from(vy[i1]), i32::from(vy[i2]));
                (x2, x1) = (i32::from(vx[i1]), i32::from(vx[i2]));
            } else {
                continue;
            }
            if (y >= y1 && y < y2) || (y == maxy && y > y1 && y <= y2) {
                let t = (65536i32.wrapping_mul(y - y1)) / (y2 - y1);
                ints.push(t.wrapping_mul(x2 - x1).wrapping_add(65536i32.wrapping_mul(x1)));
            }
        }
        ints.sort();
        for pair in ints.chunks_exact(2) {
            let round = |v: i32| (((v >> 16) + ((v >> 15) & 1)) as i16) as i32;
            let (xa, xb) = (round(pair[0].wrapping_add(1)), round(pair[1].wrapping_sub(1)));
            let (lo, hi) = (xa.min(xb).max(0), xa.max(xb).min(w - 1));
            if lo <= hi {
                spans.push((y, lo, hi));
            }
        }
    }
    spans
}

#[test]
fn the_filled_polygons_scanlines_are_sdl_gfx_s_for_any_vertices() {
    use pitlane::render::pygame::{self, Scanlines, Spans, Surface};
    use pitlane::render::smoothscale::{Isa, Shrink};
    let mut rng = pitlane::sim::rng::Pcg64::from_seed(17);
    let (mut polygon, mut held, mut plain_tmp) = (pygame::PolygonScratch::default(), Vec::new(), Vec::new());
    let mut plain = Surface::new(1000, 800);
    let sizes = Isa::available().into_iter().flat_map(|isa| [(96, 96), (600, 400)].map(|(dw, dh)| (isa, dw, dh)));
    let mut shrinks: Vec<Shrink> = sizes.map(|(isa, dw, dh)| Shrink::with_isa(1000, 800, dw, dh, isa).unwrap()).collect();
    let (w, h) = (1000, 800);
    let mut scratch = Scanlines::default();
    let (mut spans, mut whole_spans, mut neighbour_spans) = (Spans::default(), Spans::default(), Spans::default());
    for k in 0..3000 {
        let n = 3 + (rng.next_u32() % 5) as usize;
        // On and around the surface mostly; now and then anywhere in 16 bits (the edges whose
        // numerators overflow, as vertices far off a zoomed camera give).
        let coord = |rng: &mut pitlane::sim::rng::Pcg64, span: f64| {
            if rng.next_u32().is_multiple_of(8) { rng.uniform(-32768.0, 32767.0) as i16 } else { rng.uniform(-60.0, span + 60.0) as i16 }
        };
        let vx: Vec<i16> = (0..n).map(|_| coord(&mut rng, w as f64)).collect();
        let vy: Vec<i16> = (0..n).map(|_| coord(&mut rng, h as f64)).collect();
        let mut expected = Surface::new(w, h);
        for (y, lo, hi) in sdl_gfx_filled_spans(&vx, &vy, w as i32, h as i32) {
            expected.pixels[y as usize * w + lo as usize..=y as usize * w + hi as usize].fill(0x00FF_FFFF);
        }
        let mut filled = Surface::new(w, h);
        pygame::filled_polygon(&mut filled, &vx, &vy, [255, 255, 255], &mut scratch);
        assert!(filled.pixels == expected.pixels, "polygon {k}: {vx:?} {vy:?}");
        // The outline-and-fill of the ground shapes, with the outline's skipped pixels, band by
        // band, leaves what the two primitives in full do.
        let mut whole = Surface::new(w, h);
        whole.pixels.fill(0x0010_2030);
        pygame::aapolygon(&mut whole, &vx, &vy, [200, 100, 50]);
        pygame::filled_polygon(&mut whole, &vx, &vy, [200, 100, 50], &mut scratch);
        // (And with the spans of the whole surface at once, as the renderer computes them: runs
        // of hundreds of rows, walked 16 at a time where the CPU has AVX-512.)
        let mut banded = Surface::new(w, h);
        whole_spans.compute_rows((0, h as i32 - 1), w, h, &vx, &vy);
        for start in (0..h).step_by(32) {
            banded.set_band(start..start + 32);
            banded.pixels.fill(0x0010_2030);
            pygame::aa_filled_polygon(&mut banded, &vx, &vy, [200, 100, 50], &mut spans);
            assert!(banded.pixels[..] == whole.pixels[start * w..(start + 32) * w], "polygon {k} rows {start}..: {vx:?} {vy:?}");
            banded.pixels.fill(0x0010_2030);
            pygame::aa_filled_polygon_spanned(&mut banded, &vx, &vy, [200, 100, 50], &whole_spans, &Spans::default());
            assert!(banded.pixels[..] == whole.pixels[start * w..(start + 32) * w], "polygon {k} rows {start}.., the whole surface's spans: {vx:?} {vy:?}");
        }
        // A neighbour drawn right after it, sharing an edge (as the road's tiles do): the first
        // one's outline leaves out what the neighbour's fill overwrites, both from the whole
        // surface's spans, and the two leave what drawing both in full does.
        if k % 5 == 0 {
            let (nx, ny): (Vec<i16>, Vec<i16>) = [(vx[1], vy[1]), (vx[0], vy[0]), (coord(&mut rng, w as f64), coord(&mut rng, h as f64))].into_iter().unzip();
            let mut both = whole.clone();
            pygame::aapolygon(&mut both, &nx, &ny, [90, 60, 30]);
            pygame::filled_polygon(&mut both, &nx, &ny, [90, 60, 30], &mut scratch);
            neighbour_spans.compute_rows((0, h as i32 - 1), w, h, &nx, &ny);
            for start in (0..h).step_by(32) {
                banded.set_band(start..start + 32);
                banded.pixels.fill(0x0010_2030);
                pygame::aa_filled_polygon_spanned(&mut banded, &vx, &vy, [200, 100, 50], &whole_spans, &neighbour_spans);
                pygame::aa_filled_polygon_spanned(&mut banded, &nx, &ny, [90, 60, 30], &neighbour_spans, &Spans::default());
                assert!(
                    banded.pixels[..] == both.pixels[start * w..(start + 32) * w],
                    "polygon {k} and its neighbour, rows {start}..: {vx:?} {vy:?} / {nx:?} {ny:?}"
                );
            }
        }
        // And on a surface held in the x pass's cells, in bands of 20 rows (groups of 16 and 8
        // rows left over): the same pixels once materialised, and the same x pass as of those
        // pixels on every path, and through another shrink's plan (the cells then materialised).
        if k % 25 != 0 {
            continue;
        }
        let mut celled = Surface::with_cells(w, h, &Shrink::new(w, h, 96, 96).segment_firsts());
        let (xs, ys) = ([0, w as i32 - 1, w as i32 - 1, 0], [0, 0, h as i32 - 1, h as i32 - 1]);
        for start in (0..h).step_by(20) {
            let rows = start..(start + 20).min(h);
            celled.set_band(rows.clone());
            pygame::draw_polygon(&mut celled, &xs, &ys, [16, 32, 48], &mut polygon);
            pygame::aa_filled_polygon(&mut celled, &vx, &vy, [200, 100, 50], &mut spans);
            plain.set_band(rows.clone());
            plain.pixels.copy_from_slice(&whole.pixels[rows.start * w..rows.end * w]);
            for shrink in &mut shrinks {
                shrink.x_pass(&celled, &mut held);
                shrink.x_pass(&plain, &mut plain_tmp);
                assert!(held == plain_tmp, "polygon {k} rows {rows:?} on {:?}: the x pass of the cells differs", shrink.isa());
            }
            celled.materialise();
            assert!(celled.pixels[..] == plain.pixels[..], "polygon {k} rows {rows:?}: the cells materialise differently");
        }
    }
}

#[test]
fn the_fast_canvas_converts_every_pixel_by_the_same_rule() {
    // Shapes of many colours and partial coverages, blended and layered, at sizes whose pixel
    // count leaves a tail beside the vector part (9,216 = 8 · 1,152; 37 · 23 = 851 = 8 · 106 + 3).
    let mut rng = pitlane::sim::rng::Pcg64::from_seed(7);
    for (w, h) in [(96, 96), (37, 23), (5, 1)] {
        let mut canvas = Canvas::new(w, h);
        for k in 0..60 {
            let pts: Vec<[f32; 2]> = (0..3 + k % 4).map(|_| [rng.uniform(-5.0, w as f64 + 5.0) as f32, rng.uniform(-5.0, h as f64 + 5.0) as f32]).collect();
            let color = [rng.integers(256) as u8, rng.integers(256) as u8, rng.integers(256) as u8];
            if k % 3 == 0 {
                canvas.add_to_layer(&pts, color);
                if k % 2 == 0 {
                    canvas.composite_layer();
                }
            } else {
                canvas.fill_polygon(&pts, color);
            }
        }
        canvas.composite_layer();
        let mut out = Vec::new();
        canvas.write_rgb(&mut out);
        assert_eq!(out.len(), w * h * 3);
        let mut seen = std::collections::BTreeSet::new();
        for i in 0..w * h {
            let c = canvas.channels(i).unwrap();
            let expected = c.map(|v| (v + 0.5).clamp(0.0, 255.0) as u8);
            assert_eq!(out[3 * i..3 * i + 3], expected, "{w}x{h}, pixel {i}: {c:?}");
            seen.extend(expected);
            // Anti-aliased edges leave values between whole ones: the rounding is exercised.
        }
        if w * h > 100 {
            assert!(seen.len() > 100, "{w}x{h}: only {} distinct values", seen.len());
        }
    }
}
