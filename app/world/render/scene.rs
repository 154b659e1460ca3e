//! What is drawn, where: the reference camera (zoom-in, follow, rotate to the hull) and one
//! draw list shared by every renderer (fact sheet §8.1–§8.3).
//!
//! Coordinates are pixels of the reference's 1000x800 drawing surface. World shapes are in
//! the surface's own frame *before* the vertical flip (as pygame draws them); the indicator
//! bar is in the flipped frame (as it is drawn after the flip). Renderers of other sizes
//! scale these coordinates.

use crate::sim::World;
use crate::sim::box2d::box2d_hull_order;
use crate::sim::car::{hull_polys, wheel_poly};
use crate::sim::consts::*;
use crate::sim::sign;

/// How a polygon is filled in the reference.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Fill {
    /// `gfxdraw.aapolygon` followed by `gfxdraw.filled_polygon` (background, grass, road).
    AntiAliased,
    /// `pygame.draw.polygon` (car, indicator bars).
    Solid,
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Shape {
    /// Range into `Scene::points`.
    pub start: u32,
    pub len: u32,
    pub color: [u8; 3],
    pub fill: Fill,
}

/// One frame's draw list.
#[derive(Clone, Debug, Default)]
pub struct Scene {
    pub points: Vec<[f64; 2]>,
    /// Background, grass, road and car, before the flip, in drawing order.
    pub world: Vec<Shape>,
    /// The `world` shapes that are road tiles and kerbs (they tile the road together).
    pub road: std::ops::Range<usize>,
    /// Indicator panel and bars, after the flip, in drawing order.
    pub hud: Vec<Shape>,
    /// The running reward as the indicator text shows it (`"%04.0f"`).
    pub reward_text: String,
}

impl Scene {
    pub fn shape_points(&self, shape: &Shape) -> &[[f64; 2]] {
        &self.points[shape.start as usize..(shape.start + shape.len) as usize]
    }

    fn push(&mut self, layer: Layer, points: impl IntoIterator<Item = [f64; 2]>, color: [u8; 3], fill: Fill) {
        let start = self.points.len() as u32;
        self.points.extend(points);
        let shape = Shape { start, len: self.points.len() as u32 - start, color, fill };
        match layer {
            Layer::World => self.world.push(shape),
            Layer::Hud => self.hud.push(shape),
        }
    }

    fn clear(&mut self) {
        self.points.clear();
        self.world.clear();
        self.hud.clear();
        self.reward_text.clear();
    }
}

enum Layer {
    World,
    Hud,
}

/// The reference camera at simulated time `t`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera {
    pub zoom: f64,
    /// Rotation applied to world points (`-hull.angle`).
    pub angle: f64,
    pub translation: [f64; 2],
    rotation: Rotation,
}

impl Camera {
    /// Zooms in from 0.6 to 16.2 px/m during the first second, centred on the hull.
    pub fn follow(hull_x: f64, hull_y: f64, hull_angle: f64, t: f64) -> Camera {
        let zoom = 0.1 * SCALE * (1.0 - t).max(0.0) + ZOOM * SCALE * t.min(1.0);
        let angle = -hull_angle;
        let rotation = Rotation::new(angle);
        let scroll = rotation.apply([-hull_x * zoom, -hull_y * zoom]);
        let translation = [WINDOW_W as f64 / 2.0 + scroll[0], WINDOW_H as f64 / 4.0 + scroll[1]];
        Camera { zoom, angle, translation, rotation }
    }

    /// The reference camera for `world` now.
    pub fn reference(world: &World) -> Camera {
        let hull = world.car.hull_pose();
        Camera::follow(hull.x, hull.y, hull.angle, world.t)
    }

    /// North up, `center` (metres) in the middle of the surface, `zoom` pixels per metre: the
    /// window's follow and free views.
    pub fn overhead(center: [f64; 2], zoom: f64) -> Camera {
        let translation = [WINDOW_W as f64 / 2.0 - center[0] * zoom, WINDOW_H as f64 / 2.0 - center[1] * zoom];
        Camera { zoom, angle: 0.0, translation, rotation: Rotation::Quarter(0) }
    }

    /// The world point at the surface's centre and the world distance from it beyond which a
    /// point projects outside the culling margin around the surface (every way round).
    fn reach(&self) -> ([f64; 2], f64) {
        let (w, h) = (WINDOW_W as f64, WINDOW_H as f64);
        let offset = [(w / 2.0 - self.translation[0]) / self.zoom, (h / 2.0 - self.translation[1]) / self.zoom];
        let radius = (w / 2.0 + MAX_SHAPE_DIM).hypot(h / 2.0 + MAX_SHAPE_DIM) / self.zoom;
        (self.rotation.apply_inverse(offset), radius)
    }

    pub fn project(&self, p: [f64; 2]) -> [f64; 2] {
        let r = self.rotation.apply(p);
        [r[0] * self.zoom + self.translation[0], r[1] * self.zoom + self.translation[1]]
    }
}

/// pygame's `Vector2.rotate_rad` for one angle, with its sine and cosine computed once
/// (pygame recomputes the same values for every point).
#[derive(Clone, Copy, Debug, PartialEq)]
enum Rotation {
    /// Exact quarter turns: pygame special-cases angles within 1e-6 of a multiple of π/2.
    Quarter(i32),
    General {
        sin: f64,
        cos: f64,
    },
}

impl Rotation {
    fn new(angle: f64) -> Rotation {
        const EPSILON: f64 = 1e-6;
        use std::f64::consts::{FRAC_PI_2, TAU};
        let mut angle = angle % TAU;
        if angle < 0.0 {
            angle += TAU;
        }
        if (angle + EPSILON) % FRAC_PI_2 < 2.0 * EPSILON {
            Rotation::Quarter(((angle + EPSILON) / FRAC_PI_2) as i32)
        } else {
            let (sin, cos) = angle.sin_cos();
            Rotation::General { sin, cos }
        }
    }

    fn apply(self, p: [f64; 2]) -> [f64; 2] {
        match self {
            Rotation::Quarter(1) => [-p[1], p[0]],
            Rotation::Quarter(2) => [-p[0], -p[1]],
            Rotation::Quarter(3) => [p[1], -p[0]],
            Rotation::Quarter(_) => p,
            Rotation::General { sin, cos } => [cos * p[0] - sin * p[1], sin * p[0] + cos * p[1]],
        }
    }

    fn apply_inverse(self, p: [f64; 2]) -> [f64; 2] {
        match self {
            Rotation::Quarter(k) => Rotation::Quarter((4 - k.rem_euclid(4)) % 4).apply(p),
            Rotation::General { sin, cos } => [cos * p[0] + sin * p[1], -sin * p[0] + cos * p[1]],
        }
    }
}

fn visible(points: &[[f64; 2]]) -> bool {
    let (w, h) = (WINDOW_W as f64, WINDOW_H as f64);
    points.iter().any(|p| (-MAX_SHAPE_DIM..=w + MAX_SHAPE_DIM).contains(&p[0]) && (-MAX_SHAPE_DIM..=h + MAX_SHAPE_DIM).contains(&p[1]))
}

fn color_u8(c: [f64; 3]) -> [u8; 3] {
    c.map(|v| v as u8)
}

/// Box2D's float32 `b2Mul(transform, v)`.
fn body_point(v: [f32; 2], pos: [f32; 2], cos: f32, sin: f32) -> [f64; 2] {
    [f64::from((cos * v[0] - sin * v[1]) + pos[0]), f64::from((sin * v[0] + cos * v[1]) + pos[1])]
}

/// Car part outlines in Box2D's stored (float32, hull-ordered) form, computed once.
pub struct CarShapes {
    hull: Vec<Vec<[f32; 2]>>,
    wheel: Vec<[f32; 2]>,
}

impl Default for CarShapes {
    fn default() -> Self {
        let to_f32 = |poly: &[[f64; 2]]| poly.iter().map(|p| [p[0] as f32, p[1] as f32]).collect::<Vec<_>>();
        CarShapes { hull: hull_polys().iter().map(|p| box2d_hull_order(&to_f32(p))).collect(), wheel: box2d_hull_order(&to_f32(&wheel_poly())) }
    }
}

/// Builds the reference's draw list for `world` into `scene`.
pub fn build(world: &World, shapes: &CarShapes, scene: &mut Scene) {
    build_with(world, shapes, &Camera::reference(world), scene);
}

/// The draw list for `world` seen through `cam` (shapes off the surface are left out).
pub fn build_with(world: &World, shapes: &CarShapes, cam: &Camera, scene: &mut Scene) {
    scene.clear();
    push_ground(world, scene, |p| cam.project(p), Some(cam.reach()));
    push_car(world, shapes, cam, scene);
}

/// The ground alone — playfield, grass and road, in drawing order — in world metres, none left
/// out: what does not move, for a view that draws it once and moves it with the camera.
pub fn build_ground(world: &World, scene: &mut Scene) {
    scene.clear();
    push_ground(world, scene, |p| p, None);
}

/// The car, the indicator panel and the reward text through `cam` (what [`build_ground`] leaves
/// out).
pub fn build_car(world: &World, shapes: &CarShapes, cam: &Camera, scene: &mut Scene) {
    scene.clear();
    push_car(world, shapes, cam, scene);
}

/// Background, grass squares and road tiles, each point through `project`; with `cull` (the
/// camera's [`Camera::reach`]), the shapes `project` puts off the surface are left out.
fn push_ground(world: &World, scene: &mut Scene, project: impl Fn([f64; 2]) -> [f64; 2], cull: Option<([f64; 2], f64)>) {
    let palette = &world.palette;
    let b = PLAYFIELD;
    let field = [[b, b], [b, -b], [-b, -b], [-b, b]].map(&project);
    scene.push(Layer::World, field, color_u8(palette.bg), Fill::AntiAliased);

    let g = GRASS_DIM;
    let grass = color_u8(palette.grass);
    // Most of the 400 squares are far from the surface: their centres say so before their
    // corners are projected (no corner of one further than `far` is within the margin; a unit
    // spare for rounding).
    let far = cull.map(|(centre, radius)| (centre, (radius + g * std::f64::consts::FRAC_1_SQRT_2 + 1.0).powi(2)));
    for x in (-20..20).step_by(2) {
        for y in (-20..20).step_by(2) {
            let (x, y) = (f64::from(x), f64::from(y));
            if let Some((centre, far2)) = far {
                let (dx, dy) = (g * x + g / 2.0 - centre[0], g * y + g / 2.0 - centre[1]);
                if dx * dx + dy * dy > far2 {
                    continue;
                }
            }
            let quad = [[g * x + g, g * y], [g * x, g * y], [g * x, g * y + g], [g * x + g, g * y + g]].map(&project);
            if cull.is_none() || visible(&quad) {
                scene.push(Layer::World, quad, grass, Fill::AntiAliased);
            }
        }
    }

    // Most of the road is far from the surface too: no corner of such a quad is within the
    // camera's reach (with the spare unit), so none projects within the margin — which its
    // first corner says, being further than that and the track's `poly_reach`.
    let far = cull.map(|(centre, radius)| (centre, (radius + 1.0 + world.track.poly_reach).powi(2)));
    let road_start = scene.world.len();
    for poly in &world.track.road_polys {
        if let Some((centre, far2)) = far {
            let [x, y] = poly.quad[0];
            if (x - centre[0]).powi(2) + (y - centre[1]).powi(2) > far2 {
                continue;
            }
        }
        let quad = poly.quad.map(&project);
        if cull.is_none() || visible(&quad) {
            let color = match poly.tile {
                Some(t) => world.tiles[t].color,
                None => poly.color,
            };
            scene.push(Layer::World, quad, color_u8(color), Fill::AntiAliased);
        }
    }
    scene.road = road_start..scene.world.len();
}

/// The wheels (with their turning stripes), the hull, then the indicators and reward text.
fn push_car(world: &World, shapes: &CarShapes, cam: &Camera, scene: &mut Scene) {
    let car = &world.car;
    for wi in 0..4 {
        let (pos, rot) = car.wheel_transform(wi);
        let (cos, sin) = rot;
        let project = |v: [f32; 2]| cam.project(body_point(v, pos, cos, sin));
        scene.push(Layer::World, shapes.wheel.iter().map(|&v| project(v)), WHEEL_COLOR, Fill::Solid);
        let phase = car.wheels[wi].phase;
        let (a1, a2) = (phase, phase + 1.2);
        let (s1, s2) = (a1.sin(), a2.sin());
        let (mut c1, mut c2) = (a1.cos(), a2.cos());
        if s1 > 0.0 && s2 > 0.0 {
            continue;
        }
        if s1 > 0.0 {
            c1 = sign(c1);
        }
        if s2 > 0.0 {
            c2 = sign(c2);
        }
        let (hw, r) = (WHEEL_W * SIZE, WHEEL_R);
        let stripe = [[-hw, r * c1 * SIZE], [hw, r * c1 * SIZE], [hw, r * c2 * SIZE], [-hw, r * c2 * SIZE]];
        scene.push(Layer::World, stripe.map(|[x, y]| project([x as f32, y as f32])), WHEEL_WHITE, Fill::Solid);
    }
    let (pos, (cos, sin)) = car.hull_transform();
    for part in &shapes.hull {
        let points = part.iter().map(|&v| cam.project(body_point(v, pos, cos, sin)));
        scene.push(Layer::World, points, HULL_COLOR, Fill::Solid);
    }

    push_indicators(world, scene);
    use std::fmt::Write;
    let _ = write!(scene.reward_text, "{:04.0}", world.reward);
}

/// The black panel and the bars of `_render_indicators`.
fn push_indicators(world: &World, scene: &mut Scene) {
    let (w, h) = (WINDOW_W as f64, WINDOW_H as f64);
    let s = w / 40.0;
    let hh = h / 40.0;
    scene.push(Layer::Hud, [[w, h], [w, h - 5.0 * hh], [0.0, h - 5.0 * hh], [0.0, h]], [0, 0, 0], Fill::Solid);
    let vertical = |place: f64, val: f64| {
        [[place * s, h - (hh + hh * val)], [(place + 1.0) * s, h - (hh + hh * val)], [(place + 1.0) * s, h - hh], [(place + 0.0) * s, h - hh]]
    };
    let horizontal = |place: f64, val: f64| {
        [[(place + 0.0) * s, h - 4.0 * hh], [(place + val) * s, h - 4.0 * hh], [(place + val) * s, h - 2.0 * hh], [(place + 0.0) * s, h - 2.0 * hh]]
    };
    let car = &world.car;
    let [vx, vy] = car.hull_linvel();
    let true_speed = (vx * vx + vy * vy).sqrt();
    let omega = |i: usize| car.wheels[i].omega;
    let joint = car.joint_angle(0);
    let angvel = car.hull_angvel();
    let bars = [
        (true_speed, vertical(5.0, 0.02 * true_speed), [255, 255, 255]),
        (omega(0), vertical(7.0, 0.01 * omega(0)), [0, 0, 255]),
        (omega(1), vertical(8.0, 0.01 * omega(1)), [0, 0, 255]),
        (omega(2), vertical(9.0, 0.01 * omega(2)), [51, 0, 255]),
        (omega(3), vertical(10.0, 0.01 * omega(3)), [51, 0, 255]),
        (joint, horizontal(20.0, -10.0 * joint), [0, 255, 0]),
        (angvel, horizontal(30.0, -0.8 * angvel), [255, 0, 0]),
    ];
    for (value, points, color) in bars {
        if value.abs() > 1e-4 {
            scene.push(Layer::Hud, points, color, Fill::Solid);
        }
    }
}
