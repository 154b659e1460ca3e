//! CPU renderers of the observation. `Exact` is the reference's pipeline — draw at
//! 1000x800 with the pygame ports, flip, indicators, text, smoothscale — and reproduces
//! Gymnasium's bytes. `Fast` draws the same draw list straight into the target size with
//! exact-area anti-aliasing, about the picture the reference's downscale gives.

use super::pygame::{self, Font, Surface};
use super::scene::{self, CarShapes, Fill, Scene};
use super::smoothscale::{self, Isa, Shrink};
use crate::sim::World;
use crate::sim::consts::{STATE_H, STATE_W, VIDEO_H, VIDEO_W, WINDOW_H, WINDOW_W};
use crate::sim::env::Observer;
use std::collections::HashMap;

/// The reference pipeline, bit for bit.
pub struct ExactRenderer {
    scene: Scene,
    shapes: CarShapes,
    font: Font,
    surface: Surface,
    shrink: Shrink,
    tmp: Vec<u8>,
    polygon: pygame::PolygonScratch,
    /// The frame's shapes, ready to draw band after band.
    prepared: Prepared,
}

/// A frame's shapes in the integer coordinates their primitives draw with (computed once, used
/// by every band), each with the drawing rows it can touch.
#[derive(Default)]
struct Prepared {
    shapes: Vec<PreparedShape>,
    /// gfxdraw's 16-bit vertices of the anti-aliased shapes.
    vx: Vec<i16>,
    vy: Vec<i16>,
    /// `pygame.draw.polygon`'s vertices of the solid shapes.
    ix: Vec<i32>,
    iy: Vec<i32>,
    /// The background covers the surface (it is not cleared first).
    covered: bool,
    /// A solid rectangle across the whole surface (the indicator panel): its index and the
    /// stored rows it paints over, where nothing drawn before it shows.
    panel: Option<(usize, std::ops::RangeInclusive<usize>)>,
    /// The reward text, and what it reads.
    text: (String, pygame::Text),
    /// Each anti-aliased shape's fill spans over the whole surface, computed once a frame and
    /// drawn band by band (the entries of the other shapes are stale and never read).
    spans: Vec<pygame::Spans>,
}

struct PreparedShape {
    /// Drawn anti-aliased (gfxdraw) rather than solid; world shapes are drawn mirrored.
    anti_aliased: bool,
    mirrored: bool,
    color: [u8; 3],
    vertices: std::ops::Range<usize>,
    /// The drawing rows its pixels can fall on: its vertices' (the outline blends one row
    /// below its lowest vertex,
    rows: (i32, i32),
}

impl Default for ExactRenderer {
    fn default() -> Self {
        let shrink = Shrink::new(WINDOW_W, WINDOW_H, STATE_W, STATE_H);
        ExactRenderer {
            scene: Scene::default(),
            shapes: CarShapes::default(),
            font: Font::reference(),
            // Held in the x pass's segments: most of a frame is whole segments of one colour
            // (even zoomed out at an episode's start, where hundreds of shapes a few pixels
            // across split cells: the background's fills and shrink then cost words, not pixels).
            surface: Surface::with_cells(WINDOW_W, WINDOW_H, &shrink.segment_firsts()),
            shrink,
            tmp: Vec::new(),
            polygon: pygame::PolygonScratch::default(),
            prepared: Prepared::default(),
        }
    }
}

/// Rows of the surface drawn and shrunk at a time by [`ExactRenderer::observe`]: 80 rows of
/// 1000 pixels (320 kB, most of it never touched: cells of one colour are a word each) stay in
/// the cache from the first shape drawn over them to both passes of `smoothscale`, where the
/// whole 3.2 MB surface would go out to memory and back several times. 80 is whole groups of
/// the x pass's 16 or 8 rows and divides the 800 rows: every band is as long, so the surface's
/// rows are never grown back (and zeroed) after a shorter last band, as 64 rows' were. (32 rows
/// were 8% slower once the shapes' spans were computed once a frame: each band still sets up
/// every outline that crosses it; 96 to 160 rows, no faster.)
const BAND_ROWS: usize = 80;

impl ExactRenderer {
    /// A renderer whose `smoothscale` x pass runs on `isa`, if this CPU runs it (the default is
    /// the fastest it does: [`Isa::detected`]).
    pub fn with_isa(isa: Isa) -> Option<ExactRenderer> {
        Some(ExactRenderer { shrink: Shrink::with_isa(WINDOW_W, WINDOW_H, STATE_W, STATE_H, isa)?, ..ExactRenderer::default() })
    }

    /// Draws `scene` onto the 1000x800 surface exactly as Gymnasium does (flip included).
    pub fn draw_surface(&mut self, scene: &Scene) {
        self.prepare(scene);
        self.surface.set_band(0..WINDOW_H);
        self.draw_band();
        self.surface.materialise();
    }

    /// The full-size surface of the last [`ExactRenderer::draw_surface`] (after the flip), as
    /// pygame holds it (an observation drawn since leaves only its last band there, in cells).
    pub fn surface(&self) -> &Surface {
        &self.surface
    }

    fn prepare(&mut self, scene: &Scene) {
        let p = &mut self.prepared;
        let (w, h) = (WINDOW_W as f64, WINDOW_H as f64);
        // The background covers the whole surface but while the camera zooms in: then the
        // surface needs clearing first. (A pixel off by one either way is still covered.)
        p.covered = scene.world.first().is_some_and(|bg| covers_rect(scene.shape_points(bg).iter().copied(), [-2.0, -2.0], [w + 2.0, h + 2.0]));
        p.shapes.clear();
        p.panel = None;
        p.vx.clear();
        p.vy.clear();
        p.ix.clear();
        p.iy.clear();
        let rows = |ys: &mut dyn Iterator<Item = i32>| ys.fold((i32::MAX, i32::MIN), |(lo, hi), y| (lo.min(y), hi.max(y)));
        // The world is drawn mirrored, so that the reference's flip costs nothing.
        for (shape, mirrored) in scene.world.iter().map(|s| (s, true)).chain(scene.hud.iter().map(|s| (s, false))) {
            let pts = scene.shape_points(shape);
            let anti_aliased = mirrored && shape.fill == Fill::AntiAliased;
            let (vertices, rows) = if anti_aliased {
                let start = p.vx.len();
                p.vx.extend(pts.iter().map(|q| pygame::gfx_coord(q[0])));
                p.vy.extend(pts.iter().map(|q| pygame::gfx_coord(q[1])));
                let (lo, hi) = rows(&mut p.vy[start..].iter().map(|&y| i32::from(y)));
                // (and the clipped outline's float32 slope may land a row past a vertex).
                (start..p.vx.len(), (lo.saturating_sub(2), hi.saturating_add(2)))
            } else {
                let start = p.ix.len();
                p.ix.extend(pts.iter().map(|q| q[0] as i32));
                p.iy.extend(pts.iter().map(|q| q[1] as i32));
                (start..p.ix.len(), rows(&mut p.iy[start..].iter().copied()))
            };
            if !mirrored && !anti_aliased && p.panel.is_none() {
                p.panel = across_surface(&p.ix[vertices.clone()], &p.iy[vertices.clone()]).map(|rows| (p.shapes.len(), rows));
            }
            p.shapes.push(PreparedShape { anti_aliased, mirrored, color: shape.color, vertices, rows });
        }
        // Each ground shape's spans, once for every band.
        if p.spans.len() < p.shapes.len() {
            p.spans.resize_with(p.shapes.len(), Default::default);
        }
        let (width, height) = (self.surface.width, self.surface.height);
        for (shape, spans) in p.shapes.iter().zip(&mut p.spans).filter(|(s, _)| s.anti_aliased) {
            let v = shape.vertices.clone();
            spans.compute_rows((0, height as i32 - 1), width, height, &p.vx[v.clone()], &p.vy[v]);
        }
        // (The text changes only when the rounded reward does.)
        if p.text.0 != scene.reward_text {
            p.text = (scene.reward_text.clone(), pygame::Text::new(&self.font.render(&scene.reward_text)));
        }
    }

    /// Draws the prepared frame onto the rows the surface holds; shapes that miss them are
    /// skipped, the rest clipped to them by the primitives.
    fn draw_band(&mut self) {
        let (surf, p) = (&mut self.surface, &self.prepared);
        // A band under the indicator panel shows nothing of the world: start at the panel.
        let band = surf.band();
        let first = match &p.panel {
            Some((i, rows)) if rows.contains(&band.start) && rows.contains(&(band.end - 1)) => *i,
            _ => 0,
        };
        if !p.covered && first == 0 {
            surf.clear();
        }
        // Each anti-aliased shape's outline leaves out what its own fill and the next shape's
        // overwrite.
        let none = &pygame::Spans::default();
        for (i, shape) in p.shapes.iter().enumerate().skip(first) {
            surf.mirrored = shape.mirrored;
            if !surf.touches(shape.rows.0, shape.rows.1) {
                continue;
            }
            let v = shape.vertices.clone();
            if !shape.anti_aliased {
                pygame::draw_polygon(surf, &p.ix[v.clone()], &p.iy[v], shape.color, &mut self.polygon);
                continue;
            }
            let next = match p.shapes.get(i + 1) {
                Some(n) if n.anti_aliased && n.mirrored == shape.mirrored => &p.spans[i + 1],
                _ => none,
            };
            pygame::aa_filled_polygon_spanned(surf, &p.vx[v.clone()], &p.vy[v], shape.color, &p.spans[i], next);
        }
        surf.mirrored = false;
        pygame::blit_text(surf, &p.text.1);
    }

    /// Gymnasium's `render()` in `rgb_array` mode: the same 1000x800 surface as the observation,
    /// smoothscaled to 600x400 (`VIDEO_W` × `VIDEO_H`, RGB, row 0 at the top) — what video
    /// recorders and `lerobot-eval` save.
    pub fn video_frame(&mut self, world: &World) -> Vec<u8> {
        let mut scene = std::mem::take(&mut self.scene);
        scene::build(world, &self.shapes, &mut scene);
        self.draw_surface(&scene);
        self.scene = scene;
        let mut frame = vec![0; VIDEO_W * VIDEO_H * 3];
        let mut tmp = Vec::new();
        smoothscale::smoothscale(&self.surface, VIDEO_W, VIDEO_H, &mut frame, &mut tmp);
        frame
    }
}

impl Observer for ExactRenderer {
    fn observe(&mut self, world: &World, obs: &mut Vec<u8>) {
        let mut scene = std::mem::take(&mut self.scene);
        scene::build(world, &self.shapes, &mut scene);
        self.prepare(&scene);
        self.scene = scene;
        obs.clear();
        obs.resize(STATE_W * STATE_H * 3, 0);
        // Band by band: drawn, then shrunk across and down while still in the cache.
        for start in (0..WINDOW_H).step_by(BAND_ROWS) {
            let rows = start..(start + BAND_ROWS).min(WINDOW_H);
            self.surface.set_band(rows.clone());
            self.draw_band();
            self.shrink.x_pass(&self.surface, &mut self.tmp);
            self.shrink.y_pass_rows(&self.tmp, obs, rows);
        }
    }
}

/// An RGB image with float channels, for compositing anti-aliased shapes.
pub struct Canvas {
    pub width: usize,
    pub height: usize,
    /// Red, green, blue and an unused 0: a pixel is one 16-byte vector.
    pixels: Vec<[f32; 4]>,
    cover: Vec<f32>,
    /// Σ colour·coverage and Σ coverage of the open layer.
    layer: Vec<[f32; 4]>,
    /// The rows and columns the open layer's shapes reach (`x0, y0, x1, y1`; empty when
    /// `x0 ≥ x1`): compositing touches only those.
    layer_box: [usize; 4],
}

impl Canvas {
    pub fn new(width: usize, height: usize) -> Canvas {
        Canvas { width, height, pixels: vec![[0.0; 4]; width * height], cover: Vec::new(), layer: Vec::new(), layer_box: [usize::MAX, usize::MAX, 0, 0] }
    }

    pub fn clear(&mut self) {
        self.fill([0.0; 3]);
    }

    /// Every pixel `color`: one 16-byte store a pixel on x86_64 (a plain fill of `[f32; 4]`
    /// stores it in three pieces).
    fn fill(&mut self, [r, g, b]: [f32; 3]) {
        #[cfg(target_arch = "x86_64")]
        {
            use std::arch::x86_64::{_mm_setr_ps, _mm_storeu_ps};
            // SAFETY: SSE is part of x86_64; each store writes one pixel's four floats.
            unsafe {
                let v = _mm_setr_ps(r, g, b, 0.0);
                for p in &mut self.pixels {
                    _mm_storeu_ps(p.as_mut_ptr(), v);
                }
            }
        }
        #[cfg(not(target_arch = "x86_64"))]
        self.pixels.fill([r, g, b, 0.0]);
    }

    /// Fills a polygon (non-zero winding) with exact-area anti-aliasing, composited over
    /// what is there.
    pub fn fill_polygon(&mut self, pts: &[[f32; 2]], color: [u8; 3]) {
        // The background always covers the whole picture: no coverage to compute.
        if self.covers(pts) {
            self.fill(color.map(f32::from));
            return;
        }
        let Some(bbox) = self.rasterize(pts) else { return };
        let color = color.map(f32::from);
        let Canvas { pixels, cover, width, .. } = self;
        // Each channel `px += (colour − px) · coverage`.
        #[cfg(target_arch = "x86_64")]
        {
            use std::arch::x86_64::*;
            // SAFETY: SSE2 is part of x86_64. (The fourth lane's colour is 0, so it stays 0.)
            let c = unsafe { _mm_setr_ps(color[0], color[1], color[2], 0.0) };
            for_each_coverage(cover, *width, bbox, |i, w| {
                // SAFETY: i < width · height, a pixel of the box: its four floats.
                unsafe {
                    let p = pixels.as_mut_ptr().add(i).cast::<f32>();
                    let pv = _mm_loadu_ps(p);
                    _mm_storeu_ps(p, _mm_add_ps(pv, _mm_mul_ps(_mm_sub_ps(c, pv), _mm_set1_ps(w))));
                }
            });
        }
        #[cfg(not(target_arch = "x86_64"))]
        for_each_coverage(cover, *width, bbox, |i, w| {
            for (p, c) in pixels[i].iter_mut().zip(color) {
                *p += (c - *p) * w;
            }
        });
    }

    /// Adds a polygon to the open layer: shapes that tile a region (the road's tiles and
    /// kerbs) are summed first and composited once, so their shared edges show no seams.
    pub fn add_to_layer(&mut self, pts: &[[f32; 2]], color: [u8; 3]) {
        if self.layer.len() != self.pixels.len() {
            self.layer = vec![[0.0; 4]; self.pixels.len()];
        }
        let Some(bbox) = self.rasterize(pts) else { return };
        let b = &mut self.layer_box;
        *b = [b[0].min(bbox[0]), b[1].min(bbox[1]), b[2].max(bbox[2]), b[3].max(bbox[3])];
        // Σ colour·coverage and Σ coverage: the fourth "colour" is 1.
        let [r, g, b] = color.map(f32::from);
        let Canvas { layer, cover, width, .. } = self;
        #[cfg(target_arch = "x86_64")]
        {
            use std::arch::x86_64::*;
            // SAFETY: SSE2 is part of x86_64.
            let c = unsafe { _mm_setr_ps(r, g, b, 1.0) };
            for_each_coverage(cover, *width, bbox, |i, w| {
                // SAFETY: i < width · height, a pixel of the layer: its four floats.
                unsafe {
                    let l = layer.as_mut_ptr().add(i).cast::<f32>();
                    _mm_storeu_ps(l, _mm_add_ps(_mm_loadu_ps(l), _mm_mul_ps(c, _mm_set1_ps(w))));
                }
            });
        }
        #[cfg(not(target_arch = "x86_64"))]
        for_each_coverage(cover, *width, bbox, |i, w| {
            for (l, c) in layer[i].iter_mut().zip([r, g, b, 1.0]) {
                *l += c * w;
            }
        });
    }

    /// Composites the layer over the canvas and empties it.
    pub fn composite_layer(&mut self) {
        let [x0, y0, x1, y1] = std::mem::replace(&mut self.layer_box, [usize::MAX, usize::MAX, 0, 0]);
        let (x0, x1) = (x0.min(self.width), x1.min(self.width));
        for y in y0..y1.min(self.height) {
            let row = y * self.width;
            #[cfg(target_arch = "x86_64")]
            for i in row + x0..row + x1 {
                use std::arch::x86_64::*;
                // Where nothing covers (Σ coverage 0, and then every Σ colour·coverage 0 too),
                // the pixel stays as it is.
                if self.layer[i][3] > 0.0 {
                    // SAFETY: SSE2 is part of x86_64; i < width · height: pixel i's four floats
                    // in the layer and in the canvas.
                    unsafe {
                        let one = _mm_set1_ps(1.0);
                        let (l, p) = (self.layer.as_mut_ptr().add(i).cast::<f32>(), self.pixels.as_mut_ptr().add(i).cast::<f32>());
                        let (lv, pv) = (_mm_loadu_ps(l), _mm_loadu_ps(p));
                        let a = _mm_shuffle_ps::<0xFF>(lv, lv);
                        let cov = _mm_min_ps(a, one);
                        let blended = _mm_add_ps(_mm_mul_ps(pv, _mm_sub_ps(one, cov)), _mm_mul_ps(lv, _mm_div_ps(cov, a)));
                        // (The fourth lane, `cov` by now, back to 0.)
                        let rgb = _mm_castsi128_ps(_mm_setr_epi32(-1, -1, -1, 0));
                        _mm_storeu_ps(p, _mm_and_ps(rgb, blended));
                        _mm_storeu_ps(l, _mm_setzero_ps());
                    }
                }
            }
            #[cfg(not(target_arch = "x86_64"))]
            for (px, l) in self.pixels[row + x0..row + x1].iter_mut().zip(&mut self.layer[row + x0..row + x1]) {
                if l[3] > 0.0 {
                    let cov = l[3].min(1.0);
                    let norm = cov / l[3];
                    for k in 0..3 {
                        px[k] = px[k] * (1.0 - cov) + l[k] * norm;
                    }
                    *l = [0.0; 4];
                }
            }
        }
    }

    /// Accumulates the polygon's signed area into `cover`; returns its clipped bounding box.
    fn rasterize(&mut self, pts: &[[f32; 2]]) -> Option<[usize; 4]> {
        let (mut minx, mut miny, mut maxx, mut maxy) = (f32::MAX, f32::MAX, f32::MIN, f32::MIN);
        for p in pts {
            minx = minx.min(p[0]);
            maxx = maxx.max(p[0]);
            miny = miny.min(p[1]);
            maxy = maxy.max(p[1]);
        }
        // Clamped first, so the cheap non-negative rounding applies (same values as floor/ceil).
        let x0 = minx.max(0.0) as usize;
        let y0 = miny.max(0.0) as usize;
        let x1 = (ceil_non_negative(maxx.max(0.0)) as usize).min(self.width);
        let y1 = (ceil_non_negative(maxy.max(0.0)) as usize).min(self.height);
        if x0 >= x1 || y0 >= y1 {
            return None;
        }
        let (bw, bh) = (x1 - x0, y1 - y0);
        let stride = bw + 2;
        // `cover` is all zeros between shapes (`for_each_coverage_row` leaves it so): it only grows.
        if self.cover.len() < stride * bh {
            self.cover.resize(stride * bh, 0.0);
        }
        let n = pts.len();
        for i in 0..n {
            let a = pts[i];
            let b = pts[(i + 1) % n];
            let a = [a[0] - x0 as f32, a[1] - y0 as f32];
            let b = [b[0] - x0 as f32, b[1] - y0 as f32];
            clipped_edge(&mut self.cover, stride, bw as f32, bh, a, b);
        }
        Some([x0, y0, x1, y1])
    }

    /// Composites a prepared opaque patch (see [`area_patch`]).
    pub fn blit_patch(&mut self, patch: &[(usize, f32, f32)]) {
        for &(i, vf, f) in patch {
            for channel in &mut self.pixels[i][..3] {
                *channel = *channel * (1.0 - f) + vf;
            }
        }
    }

    /// Pixel `i`'s red, green and blue (row after row), as floats.
    pub fn channels(&self, i: usize) -> Option<[f32; 3]> {
        self.pixels.get(i).map(|&[r, g, b, _]| [r, g, b])
    }

    pub fn write_rgb(&self, out: &mut Vec<u8>) {
        to_rgb(&self.pixels, out);
    }

    /// Whether the polygon `pts` covers the whole canvas.
    fn covers(&self, pts: &[[f32; 2]]) -> bool {
        // (Most shapes are small: a corner of the canvas beyond every point on one side says so
        // at once.)
        let (w, h) = (self.width as f32, self.height as f32);
        if !(pts.iter().any(|p| p[0] < 0.0) && pts.iter().any(|p| p[0] > w) && pts.iter().any(|p| p[1] < 0.0) && pts.iter().any(|p| p[1] > h)) {
            return false;
        }
        let pts = pts.iter().map(|p| [f64::from(p[0]), f64::from(p[1])]);
        covers_rect(pts, [0.0, 0.0], [self.width as f64, self.height as f64])
    }
}

/// The rows `pygame::draw_polygon` paints whole with the polygon `xs`, `ys` (unmirrored), if it
/// is an axis-aligned rectangle across the surface's full width: every scanline from its top
/// to its bottom crosses its two sides at or beyond the surface's edges.
fn across_surface(xs: &[i32], ys: &[i32]) -> Option<std::ops::RangeInclusive<usize>> {
    if xs.len() != 4 || ys.len() != 4 {
        return None;
    }
    let distinct = |v: &[i32]| {
        let (lo, hi) = (v.iter().min()?, v.iter().max()?);
        v.iter().all(|x| x == lo || x == hi).then_some((*lo, *hi))
    };
    let ((x0, x1), (y0, y1)) = (distinct(xs)?, distinct(ys)?);
    // Each side along one axis (a bow tie has the same corners).
    let sides = (0..4).all(|i| {
        let j = (i + 1) % 4;
        (xs[i] == xs[j]) != (ys[i] == ys[j])
    })
        // (and opposite corners apart: A, B, A, D walks those sides too)
        && xs[0] != xs[2]
        && ys[0] != ys[2];
    let rows = y0.max(0)..=y1.min(WINDOW_H as i32 - 1);
    (sides && x0 <= 0 && x1 >= WINDOW_W as i32 - 1 && y0 < y1 && !rows.is_empty()).then(|| *rows.start() as usize..=*rows.end() as usize)
}

/// Whether the polygon `pts` (at most 8 points) is convex and holds the rectangle `lo`..`hi`:
/// every corner strictly on the same side of every edge.
fn covers_rect(pts: impl Iterator<Item = [f64; 2]>, lo: [f64; 2], hi: [f64; 2]) -> bool {
    let mut ring = [[0.0; 2]; 8];
    let mut n = 0;
    for p in pts {
        if n == ring.len() {
            return false;
        }
        ring[n] = p;
        n += 1;
    }
    let mut sign = 0.0f64;
    for i in 0..n {
        let (a, b) = (ring[i], ring[(i + 1) % n]);
        for corner in [lo, [hi[0], lo[1]], [lo[0], hi[1]], hi] {
            let s = (b[0] - a[0]) * (corner[1] - a[1]) - (b[1] - a[1]) * (corner[0] - a[0]);
            if s == 0.0 || s * sign < 0.0 {
                return false;
            }
            sign = s;
        }
    }
    n >= 3
}

/// The pixels' red, green and blue as bytes, each `(channel + 0.5).clamp(0, 255)` truncated.
/// Rust's saturating float → int casts stay scalar (a NaN and range check per value: a fifth of
/// a fast-mode step), so with AVX2 the conversion runs 8 pixels at a time, which gives the same
/// bytes.
fn to_rgb(pixels: &[[f32; 4]], out: &mut Vec<u8>) {
    // Appended in blocks rather than written over zeros: filling a fresh observation with zeros
    // first cost as much as converting it.
    out.clear();
    out.reserve(pixels.len() * 3);
    #[cfg(not(target_arch = "x86_64"))]
    let done = 0;
    #[cfg(target_arch = "x86_64")]
    let done = if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2, checked just above.
        unsafe { to_rgb_avx2(pixels, out) }
    } else {
        0
    };
    let byte = |c: f32| (c + 0.5).clamp(0.0, 255.0) as u8;
    for p in &pixels[done..] {
        out.extend_from_slice(&[byte(p[0]), byte(p[1]), byte(p[2])]);
    }
}

/// [`to_rgb`]'s vector part: 8 pixels (32 floats) converted in 256-bit registers, their fourth
/// bytes squeezed out; appends whole blocks of 8 to `out` (empty, with room for 3 bytes a pixel)
/// and returns how many pixels it converted.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn to_rgb_avx2(pixels: &[[f32; 4]], out: &mut Vec<u8>) -> usize {
    use std::arch::x86_64::*;
    let (half, top) = (_mm256_set1_ps(0.5), _mm256_set1_ps(255.0));
    // The packs work within 128-bit halves: this puts the four groups of 4 bytes back in order.
    let order = _mm256_setr_epi32(0, 4, 1, 5, 2, 6, 3, 7);
    // Then each half's four pixels to 12 bytes, and the halves' 12 together.
    let squeeze = _mm256_setr_epi8(0, 1, 2, 4, 5, 6, 8, 9, 10, 12, 13, 14, -1, -1, -1, -1, 0, 1, 2, 4, 5, 6, 8, 9, 10, 12, 13, 14, -1, -1, -1, -1);
    let join = _mm256_setr_epi32(0, 1, 2, 4, 5, 6, 3, 7);
    let blocks = pixels.as_flattened().chunks_exact(32);
    let done = blocks.len() * 8;
    if out.capacity() < done * 3 {
        return 0;
    }
    // SAFETY (the closure): the loads read 4 × 8 floats of `src`, exactly 32 long.
    let convert = |src: &[f32]| unsafe {
        // min(255, NaN) is NaN (`minps` gives its second operand), which converts to i32::MIN;
        // the packs saturate that and every negative value to 0, as the scalar cast gives.
        let oct = |k: usize| _mm256_cvttps_epi32(_mm256_min_ps(top, _mm256_add_ps(_mm256_loadu_ps(src.as_ptr().add(k)), half)));
        let low = _mm256_packs_epi32(oct(0), oct(8));
        let high = _mm256_packs_epi32(oct(16), oct(24));
        let rgbx = _mm256_permutevar8x32_epi32(_mm256_packus_epi16(low, high), order);
        _mm256_permutevar8x32_epi32(_mm256_shuffle_epi8(rgbx, squeeze), join)
    };
    let dst = out.as_mut_ptr();
    let mut blocks = blocks.enumerate();
    let last = blocks.next_back();
    for (b, src) in blocks {
        // SAFETY: the store writes 32 bytes from 24·b, and 24·b + 32 ≤ 24·(blocks − 1) + 8 is
        // within the capacity (24·blocks, checked above).
        unsafe { _mm256_storeu_si256(dst.add(24 * b).cast(), convert(src)) };
    }
    if let Some((b, src)) = last {
        // The last block's 24 bytes through a copy: its 32-byte store would run past the end.
        let mut rgb = [0u8; 32];
        // SAFETY: the store writes the 32 bytes of `rgb`; the copy, 24 bytes from 24·b, the
        // last within the capacity.
        unsafe {
            _mm256_storeu_si256(rgb.as_mut_ptr().cast(), convert(src));
            std::ptr::copy_nonoverlapping(rgb.as_ptr(), dst.add(24 * b), 24);
        }
    }
    // SAFETY: the first 3·done bytes are written (each block's first 24 bytes), and u8 needs
    // nothing else to be valid.
    unsafe { out.set_len(done * 3) };
    done
}

/// For each pixel of the box `Canvas::rasterize` left in `cover` (a canvas `width` pixels wide):
/// `f(its index, its coverage)`, 0 where nothing covers — blending by 0 leaves a channel exactly
/// as it was. Zeroes what it read of `cover` for the next shape.
#[inline(always)]
fn for_each_coverage(cover: &mut [f32], width: usize, [x0, y0, x1, y1]: [usize; 4], mut f: impl FnMut(usize, f32)) {
    let (bw, stride) = (x1 - x0, x1 - x0 + 2);
    for (r, line) in cover.chunks_exact_mut(stride).take(y1 - y0).enumerate() {
        let start = (y0 + r) * width + x0;
        let mut acc = 0.0f32;
        let (row, past) = line.split_at_mut(bw);
        for (x, c) in row.iter_mut().enumerate() {
            acc += std::mem::take(c);
            f(start + x, acc.abs().min(1.0));
        }
        // (The edges' last cells, past the box.)
        past[0] = 0.0;
        past[1] = 0.0;
    }
}

/// An opaque grey image given on a finer grid (`scale` target pixels per source pixel)
/// with its top-left corner at target position `origin`, reduced to what each target pixel
/// receives: (pixel index, Σ value·fraction, Σ fraction), the area-weighted mean of what
/// covers it.
pub fn area_patch(grey: &[u8], w: usize, h: usize, origin: [f32; 2], scale: [f32; 2], (tw, th): (usize, usize)) -> Vec<(usize, f32, f32)> {
    let spans = |start: f32, step: f32, idx: usize| {
        let lo = start + idx as f32 * step;
        let hi = lo + step;
        let first = lo.floor();
        let split = (first + 1.0).min(hi);
        [(first as isize, split - lo), (first as isize + 1, hi - split)]
    };
    // Σ value·fraction and Σ fraction per target pixel, densely over the patch's box.
    let x_lo = origin[0].floor() as isize;
    let y_lo = origin[1].floor() as isize;
    let bw = (w as f32 * scale[0]).ceil() as usize + 2;
    let bh = (h as f32 * scale[1]).ceil() as usize + 2;
    let mut sums = vec![(0.0f32, 0.0f32); bw * bh];
    // A column's spans are the same on every row: computed once.
    let columns: Vec<_> = (0..w).map(|c| spans(origin[0], scale[0], c)).collect();
    for r in 0..h {
        let ys = spans(origin[1], scale[1], r);
        for (c, xs) in columns.iter().enumerate() {
            let v = f32::from(grey[r * w + c]);
            for &(ty, wy) in &ys {
                for &(tx, wx) in xs {
                    let f = wx * wy;
                    let (bx, by) = (tx - x_lo, ty - y_lo);
                    if f > 0.0 && bx >= 0 && by >= 0 && (bx as usize) < bw && (by as usize) < bh {
                        let e = &mut sums[by as usize * bw + bx as usize];
                        e.0 += v * f;
                        e.1 += f;
                    }
                }
            }
        }
    }
    let mut patch = Vec::new();
    for (k, &(vf, f)) in sums.iter().enumerate() {
        let (tx, ty) = (x_lo + (k % bw) as isize, y_lo + (k / bw) as isize);
        if f > 0.0 && tx >= 0 && ty >= 0 && (tx as usize) < tw && (ty as usize) < th {
            patch.push((ty as usize * tw + tx as usize, vf, f.min(1.0)));
        }
    }
    patch
}

/// Splits an edge at the bounding box's left and right sides and clamps the outer parts onto
/// them, which keeps the winding of every pixel inside.
fn clipped_edge(cover: &mut [f32], stride: usize, bw: f32, bh: usize, a: [f32; 2], b: [f32; 2]) {
    let mut ts = [0.0f32, 1.0, 1.0, 1.0];
    let mut k = 1;
    for edge in [0.0, bw] {
        if (a[0] - edge) * (b[0] - edge) < 0.0 {
            ts[k] = (edge - a[0]) / (b[0] - a[0]);
            k += 1;
        }
    }
    ts[k] = 1.0;
    ts[1..k].sort_by(f32::total_cmp);
    let at = |t: f32| [(a[0] + (b[0] - a[0]) * t).clamp(0.0, bw), a[1] + (b[1] - a[1]) * t];
    for i in 0..k {
        accumulate_line(cover, stride, bh, at(ts[i]), at(ts[i + 1]));
    }
}

/// `x.ceil()` for `-1 < x < 2³¹` (as a value: −0 comes out as 0), without the libm call that
/// `ceil` is on baseline x86_64; at and past 2³¹ at least 2³¹, which every caller then clamps to
/// a picture's size. (Through i32: SSE2 converts to and from it in one instruction each, where
/// u32 takes several.)
fn ceil_non_negative(x: f32) -> f32 {
    ceil_parts(x).0
}

/// [`ceil_non_negative`] as a float and as an integer, both from the one conversion.
fn ceil_parts(x: f32) -> (f32, i32) {
    let t = x as i32;
    if (t as f32) < x { (t as f32 + 1.0, t.saturating_add(1)) } else { (t as f32, t) }
}

/// Adds the signed area a line contributes to each cell (font-rs's `draw_line`).
fn accumulate_line(cover: &mut [f32], stride: usize, bh: usize, p0: [f32; 2], p1: [f32; 2]) {
    if (p0[1] - p1[1]).abs() <= f32::EPSILON {
        return;
    }
    let (dir, p0, p1) = if p0[1] < p1[1] { (1.0, p0, p1) } else { (-1.0, p1, p0) };
    let dxdy = (p1[0] - p0[0]) / (p1[1] - p0[1]);
    let mut x = p0[0];
    if p0[1] < 0.0 {
        x -= p0[1] * dxdy;
    }
    let y_start = p0[1].max(0.0) as usize;
    let y_end = (ceil_non_negative(p1[1].max(0.0)) as usize).min(bh);
    for y in y_start..y_end {
        let line = y * stride;
        let dy = ((y + 1) as f32).min(p1[1]) - (y as f32).max(p0[1]);
        let xnext = x + dxdy * dy;
        let d = dy * dir;
        let (xa, xb) = if x < xnext { (x, xnext) } else { (xnext, x) };
        // The edge was clipped to [0, bw], so a cast floors xa (bar a rounding error below 0),
        // and the cells' columns come with the floor and ceiling, not from them.
        let (xa_floor, xai) = if xa >= 0.0 {
            let i = xa as i32;
            (i as f32, i as usize)
        } else {
            (xa.floor(), 0)
        };
        let (xb_ceil, xbi) = ceil_parts(xb);
        let xbi = xbi.max(0) as usize;
        if xbi <= xai + 1 {
            let xmf = 0.5 * (x + xnext) - xa_floor;
            cover[line + xai] += d - d * xmf;
            cover[line + xai + 1] += d * xmf;
        } else {
            let s = (xb - xa).recip();
            let xaf = xa - xa_floor;
            let a0 = 0.5 * s * (1.0 - xaf) * (1.0 - xaf);
            let xbf = xb - xb_ceil + 1.0;
            let am = 0.5 * s * xbf * xbf;
            cover[line + xai] += d * a0;
            if xbi == xai + 2 {
                cover[line + xai + 1] += d * (1.0 - a0 - am);
            } else {
                let a1 = s * (1.5 - xaf);
                cover[line + xai + 1] += d * (a1 - a0);
                for xi in xai + 2..xbi - 1 {
                    cover[line + xi] += d * s;
                }
                let a2 = a1 + (xbi - xai - 3) as f32 * s;
                cover[line + xbi - 1] += d * (1.0 - a2 - am);
            }
            cover[line + xbi] += d * am;
        }
        x = xnext;
    }
}

/// How many patch entries (pixels) of reward texts [`FastRenderer`] keeps, about 12 MB: some
/// 2,000 texts at 96x96, a few dozen at window size.
const MAX_TEXT_PIXELS: usize = 1 << 20;

/// Draws the draw list directly at any size with anti-aliasing.
pub struct FastRenderer {
    scene: Scene,
    shapes: CarShapes,
    font: Font,
    canvas: Canvas,
    pts: Vec<[f32; 2]>,
    /// The reward texts drawn so far and their prepared patches (most episodes show the same
    /// few hundred numbers; a text costs as much to prepare as a dozen steps to draw).
    texts: HashMap<String, Vec<(usize, f32, f32)>>,
}

impl FastRenderer {
    pub fn new(width: usize, height: usize) -> FastRenderer {
        FastRenderer {
            scene: Scene::default(),
            shapes: CarShapes::default(),
            font: Font::reference(),
            canvas: Canvas::new(width, height),
            pts: Vec::new(),
            texts: HashMap::new(),
        }
    }

    /// Renders `scene` into the canvas.
    pub fn draw(&mut self, scene: &Scene) {
        let c = &mut self.canvas;
        let sx = c.width as f32 / WINDOW_W as f32;
        let sy = c.height as f32 / WINDOW_H as f32;
        let h = WINDOW_H as f64;
        if scene.world.is_empty() {
            c.clear();
        }
        for (i, shape) in scene.world.iter().enumerate() {
            self.pts.clear();
            // World shapes are given before the flip: y ↦ H − y.
            self.pts.extend(scene.shape_points(shape).iter().map(|p| [p[0] as f32 * sx, (h - p[1]) as f32 * sy]));
            // The background covers the picture but while the camera zooms in: only then is
            // there anything to clear (and when the first shape goes to the road layer, which
            // paints nothing by itself).
            if i == 0 && (scene.road.contains(&0) || !c.covers(&self.pts)) {
                c.clear();
            }
            if scene.road.contains(&i) {
                c.add_to_layer(&self.pts, shape.color);
                if i + 1 == scene.road.end {
                    c.composite_layer();
                }
            } else {
                c.fill_polygon(&self.pts, shape.color);
            }
        }
        for shape in &scene.hud {
            // pygame fills the pixels at the right and bottom bounds too: the bars (axis-aligned,
            // on whole pixels) reach one pixel further there.
            let pts = scene.shape_points(shape);
            let max_x = pts.iter().map(|p| p[0].trunc()).fold(f64::MIN, f64::max);
            let max_y = pts.iter().map(|p| p[1].trunc()).fold(f64::MIN, f64::max);
            let grow = |v: f64, max: f64| if v.trunc() == max { v.trunc() + 1.0 } else { v.trunc() };
            self.pts.clear();
            self.pts.extend(pts.iter().map(|p| [grow(p[0], max_x) as f32 * sx, grow(p[1], max_y) as f32 * sy]));
            c.fill_polygon(&self.pts, shape.color);
        }
        if !self.texts.contains_key(&scene.reward_text) {
            let (w, th, grey) = self.font.render(&scene.reward_text);
            let (x0, y0) = super::pygame::reward_text_origin(w, th);
            let origin = [x0 as f32 * sx, y0 as f32 * sy];
            let patch = area_patch(&grey, w, th, origin, [sx, sy], (c.width, c.height));
            // (Bounded: a cache, not a record of every reward.)
            if self.texts.values().map(Vec::len).sum::<usize>() + patch.len() > MAX_TEXT_PIXELS {
                self.texts.clear();
            }
            self.texts.insert(scene.reward_text.clone(), patch);
        }
        if let Some(patch) = self.texts.get(&scene.reward_text) {
            c.blit_patch(patch);
        }
    }

    pub fn canvas(&self) -> &Canvas {
        &self.canvas
    }

    /// Renders `world` with the reference camera into an RGB buffer of the canvas size.
    pub fn render(&mut self, world: &World, out: &mut Vec<u8>) {
        let mut scene = std::mem::take(&mut self.scene);
        scene::build(world, &self.shapes, &mut scene);
        self.draw(&scene);
        self.scene = scene;
        self.canvas.write_rgb(out);
    }
}

impl Observer for FastRenderer {
    fn observe(&mut self, world: &World, obs: &mut Vec<u8>) {
        self.render(world, obs);
    }
}
