//! Track generation exactly as Gymnasium's `CarRacing._create_track` (fact sheet §4):
//! checkpoints, the tracing loop, lap extraction with the closure test, kerbs, tiles.

use super::consts::*;
use super::rng::Pcg64;
use super::sign;
use std::f64::consts::PI;

/// One traced point, `(alpha, beta, x, y)` as in `env.unwrapped.track`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TrackPoint {
    /// Polar angle of the point around the origin (possibly unwrapped by −2π).
    pub alpha: f64,
    /// Heading of the road at this point.
    pub beta: f64,
    pub x: f64,
    pub y: f64,
}

/// A quad of the road (a tile) or of a kerb, with its colour as generated.
#[derive(Clone, Debug, PartialEq)]
pub struct RoadPoly {
    pub quad: [[f64; 2]; 4],
    /// Float colour as the reference stores it (tiles 102 / 104.55 / 107.1).
    pub color: [f64; 3],
    /// The tile this quad belongs to, if it is a tile (kerbs have no body).
    pub tile: Option<usize>,
}

/// Colours of one episode (randomised with `domain_randomize`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Palette {
    pub road: [f64; 3],
    pub bg: [f64; 3],
    pub grass: [f64; 3],
}

impl Default for Palette {
    fn default() -> Self {
        Palette { road: ROAD_COLOR, bg: BG_COLOR, grass: GRASS_COLOR }
    }
}

impl Palette {
    /// The draws of `_reinit_colors(randomize=True)`: 3 + 3 uniforms, then `integers(3)`.
    pub fn randomized(rng: &mut Pcg64) -> Self {
        let road = [0; 3].map(|_| rng.uniform(0.0, 210.0));
        let bg = [0; 3].map(|_| rng.uniform(0.0, 210.0));
        let mut grass = bg;
        grass[rng.integers(3) as usize] += 20.0;
        Palette { road, bg, grass }
    }
}

/// A generated track: the traced lap and the polygons drawn for it.
#[derive(Clone, Debug)]
pub struct Track {
    pub points: Vec<TrackPoint>,
    /// Tiles and kerbs interleaved in the reference's order (tile i, [kerb i], tile i+1 …).
    pub road_polys: Vec<RoadPoly>,
    /// `road_polys` index of each tile's quad.
    pub tile_poly: Vec<usize>,
    pub border: Vec<bool>,
    /// Attempts thrown away by the closure test before this one succeeded.
    pub failed_attempts: u32,
    /// The furthest any corner of a road polygon lies from its first corner: a polygon whose
    /// first corner is further than this beyond a distance has every corner beyond it (the
    /// renderers leave out what is far from the camera without looking at every corner).
    pub poly_reach: f64,
}

impl Track {
    pub fn n_tiles(&self) -> usize {
        self.points.len()
    }

    pub fn n_border_polys(&self) -> usize {
        self.road_polys.len() - self.points.len()
    }

    /// Generates the track from the env stream; retries (consuming further draws) until
    /// an attempt passes the closure test, as the reference does.
    pub fn generate(rng: &mut Pcg64, road_color: [f64; 3]) -> Track {
        let mut failed_attempts = 0;
        loop {
            if let Some(points) = attempt(rng) {
                return Track::from_points(points, road_color, failed_attempts);
            }
            failed_attempts += 1;
        }
    }

    fn from_points(points: Vec<TrackPoint>, road_color: [f64; 3], failed_attempts: u32) -> Track {
        let n = points.len();
        let border = kerbs(&points);
        let mut road_polys = Vec::with_capacity(n * 2);
        let mut tile_poly = Vec::with_capacity(n);
        let w = TRACK_WIDTH;
        for i in 0..n {
            let p1 = points[i];
            let p2 = points[(i + n - 1) % n];
            let (c1, s1) = (p1.beta.cos(), p1.beta.sin());
            let (c2, s2) = (p2.beta.cos(), p2.beta.sin());
            let quad = [[p1.x - w * c1, p1.y - w * s1], [p1.x + w * c1, p1.y + w * s1], [p2.x + w * c2, p2.y + w * s2], [p2.x - w * c2, p2.y - w * s2]];
            let shade = 0.01 * (i % 3) as f64 * 255.0;
            tile_poly.push(road_polys.len());
            road_polys.push(RoadPoly { quad, color: road_color.map(|c| c + shade), tile: Some(i) });
            if border[i] {
                let side = sign(p2.beta - p1.beta);
                let (a, b) = (side * w, side * (w + BORDER));
                let quad = [[p1.x + a * c1, p1.y + a * s1], [p1.x + b * c1, p1.y + b * s1], [p2.x + b * c2, p2.y + b * s2], [p2.x + a * c2, p2.y + a * s2]];
                let color = if i % 2 == 0 { KERB_WHITE } else { KERB_RED };
                road_polys.push(RoadPoly { quad, color, tile: None });
            }
        }
        let poly_reach = road_polys.iter().flat_map(|p| p.quad.iter().map(|c| (c[0] - p.quad[0][0]).hypot(c[1] - p.quad[0][1]))).fold(0.0, f64::max);
        Track { points, road_polys, tile_poly, border, failed_attempts, poly_reach }
    }
}

/// One attempt: 24 draws, the tracing loop, lap extraction and the closure test.
fn attempt(rng: &mut Pcg64) -> Option<Vec<TrackPoint>> {
    let n_ck = CHECKPOINTS;
    let mut checkpoints = Vec::with_capacity(n_ck);
    for c in 0..n_ck {
        let jitter = rng.uniform(0.0, 2.0 * PI * 1.0 / n_ck as f64);
        let mut rad = rng.uniform(TRACK_RAD / 3.0, TRACK_RAD);
        let mut alpha = 2.0 * PI * c as f64 / n_ck as f64 + jitter;
        if c == 0 {
            alpha = 0.0;
            rad = 1.5 * TRACK_RAD;
        }
        if c == n_ck - 1 {
            alpha = 2.0 * PI * c as f64 / n_ck as f64;
            rad = 1.5 * TRACK_RAD;
        }
        checkpoints.push((alpha, rad * alpha.cos(), rad * alpha.sin()));
    }
    let start_alpha = 2.0 * PI * (-0.5) / n_ck as f64;

    let (mut x, mut y, mut beta) = (1.5 * TRACK_RAD, 0.0_f64, 0.0_f64);
    let mut dest_i = 0usize;
    let mut laps = 0;
    let mut below_x_axis = false;
    let mut traced: Vec<TrackPoint> = Vec::with_capacity(2500);
    for _ in 0..2500 {
        let mut alpha = y.atan2(x);
        if below_x_axis && alpha > 0.0 {
            laps += 1;
            below_x_axis = false;
        }
        if alpha < 0.0 {
            below_x_axis = true;
            alpha += 2.0 * PI;
        }
        let (dest_x, dest_y) = loop {
            let mut found = None;
            loop {
                let (ca, cx, cy) = checkpoints[dest_i % n_ck];
                if alpha <= ca {
                    found = Some((cx, cy));
                    break;
                }
                dest_i += 1;
                if dest_i.is_multiple_of(n_ck) {
                    break;
                }
            }
            match found {
                Some(dest) => break dest,
                None => alpha -= 2.0 * PI,
            }
        };
        let (r1x, r1y) = (beta.cos(), beta.sin());
        let (p1x, p1y) = (-r1y, r1x);
        let mut proj = r1x * (dest_x - x) + r1y * (dest_y - y);
        while beta - alpha > 1.5 * PI {
            beta -= 2.0 * PI;
        }
        while beta - alpha < -1.5 * PI {
            beta += 2.0 * PI;
        }
        let prev_beta = beta;
        proj *= SCALE;
        if proj > 0.3 {
            beta -= TRACK_TURN_RATE.min((0.001 * proj).abs());
        }
        if proj < -0.3 {
            beta += TRACK_TURN_RATE.min((0.001 * proj).abs());
        }
        x += p1x * TRACK_DETAIL_STEP;
        y += p1y * TRACK_DETAIL_STEP;
        traced.push(TrackPoint { alpha, beta: prev_beta * 0.5 + beta * 0.5, x, y });
        if laps > 4 {
            break;
        }
    }

    // The last two upward crossings of the start angle, scanning backwards.
    let mut crossings = Vec::with_capacity(2);
    let mut i = traced.len().checked_sub(1)?;
    while crossings.len() < 2 {
        if i == 0 {
            return None;
        }
        if traced[i].alpha > start_alpha && traced[i - 1].alpha <= start_alpha {
            crossings.push(i);
        }
        i -= 1;
    }
    let (i2, i1) = (crossings[0], crossings[1]);
    let track: Vec<TrackPoint> = traced[i1..i2 - 1].to_vec();
    let (first, last) = (track.first()?, track.last()?);
    let first_beta = first.beta;
    let well_glued = ((first_beta.cos() * (first.x - last.x)).powi(2) + (first_beta.sin() * (first.y - last.y)).powi(2)).sqrt();
    if well_glued > TRACK_DETAIL_STEP {
        return None;
    }
    Some(track)
}

/// Kerb flags: sharp, same-direction turns over 4 tiles, then the reference's in-place,
/// wrapping dilation (its order matters: flags spread further across the seam).
fn kerbs(track: &[TrackPoint]) -> Vec<bool> {
    let n = track.len() as isize;
    let at = |i: isize| track[i.rem_euclid(n) as usize].beta;
    let mut border = vec![false; n as usize];
    for i in 0..n {
        let mut good = true;
        let mut oneside = 0.0;
        for neg in 0..BORDER_MIN_COUNT as isize {
            let beta1 = at(i - neg);
            let beta2 = at(i - neg - 1);
            good &= (beta1 - beta2).abs() > TRACK_TURN_RATE * 0.2;
            oneside += sign(beta1 - beta2);
        }
        border[i as usize] = good && oneside.abs() == BORDER_MIN_COUNT as f64;
    }
    for i in 0..n {
        for neg in 0..BORDER_MIN_COUNT as isize {
            let j = (i - neg).rem_euclid(n) as usize;
            border[j] |= border[i as usize];
        }
    }
    border
}
