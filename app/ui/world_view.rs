//! The world at window resolution, drawn from the same draw list as the observation
//! (`render::scene`), and the full-track minimap.
//!
//! Shapes are filled as the reference fills them: the road, grass and background get an
//! anti-aliased outline in their own colour (pygame's `aapolygon` + `filled_polygon`, which also
//! closes the seams between neighbouring tiles), the car and the indicator bars are plain fills.
//!
//! What does not move is tessellated once: the ground (playfield, grass, road) becomes one mesh
//! per track and scale, and each frame only moves its vertices with the camera (one affine
//! transform) and recolours the tiles the car touched. The car and the indicators, which move,
//! are tessellated each frame. egui-wgpu draws both, in the window and offscreen alike.

use crate::render::scene::{self, Camera, CarShapes, Fill, Scene};
use crate::sim::World;
use crate::sim::consts::{SCALE, WINDOW_H, WINDOW_W, ZOOM};
use egui::{Color32, Pos2, Sense, Shape, Stroke, Ui, Vec2};
use std::sync::Arc;

/// How the world view follows the car.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CameraMode {
    /// The reference camera: the car's heading up, zoomed as the observation is.
    Reference,
    /// North up, centred on the car, at the chosen zoom.
    Follow,
    /// North up, dragged with the mouse, zoomed with the wheel.
    Free,
}

impl CameraMode {
    pub const ALL: [CameraMode; 3] = [CameraMode::Reference, CameraMode::Follow, CameraMode::Free];

    pub fn name(self) -> &'static str {
        match self {
            CameraMode::Reference => "reference (as the model sees it)",
            CameraMode::Follow => "follow, north up",
            CameraMode::Free => "free (drag, scroll)",
        }
    }
}

pub struct WorldView {
    pub camera: CameraMode,
    /// Pixels per metre on the reference's 1000x800 surface (follow and free views).
    pub zoom: f64,
    /// The free view's centre, metres.
    pub center: [f64; 2],
    scene: Scene,
    shapes: CarShapes,
    ground: Option<Ground>,
    /// Where the view was drawn last.
    pub last_rect: egui::Rect,
}

impl Default for WorldView {
    fn default() -> Self {
        WorldView {
            camera: CameraMode::Reference,
            zoom: ZOOM * SCALE / 2.0,
            center: [0.0, 0.0],
            scene: Scene::default(),
            shapes: CarShapes::default(),
            ground: None,
            last_rect: egui::Rect::NOTHING,
        }
    }
}

/// The ground tessellated once, at one scale, in a frame that is the world's turned into screen
/// orientation (y down) and scaled to screen pixels: every camera of the view is that frame
/// rotated and moved, so drawing it is one affine transform of its vertices.
struct Ground {
    track: TrackId,
    /// Screen pixels per metre it was tessellated at (feathering is one pixel wide).
    scale: f64,
    /// Vertex positions in the tessellation frame.
    local: Vec<Pos2>,
    /// The mesh drawn: `local` moved by the camera each frame.
    mesh: Arc<egui::Mesh>,
    /// The road tiles' vertices (their colour changes when the car touches them).
    tiles: Vec<(std::ops::Range<usize>, usize)>,
}

/// Which track a [`Ground`] was built from (a new episode brings a new one).
#[derive(Clone, Copy, PartialEq, Eq)]
struct TrackId {
    polys: usize,
    first: [u64; 2],
    bg: [u8; 3],
}

impl TrackId {
    fn of(world: &World) -> TrackId {
        let first = world.track.road_polys.first().map_or([0, 0], |p| p.quad[0].map(f64::to_bits));
        TrackId { polys: world.track.road_polys.len(), first, bg: world.palette.bg.map(|v| v as u8) }
    }
}

impl Ground {
    fn build(ctx: &egui::Context, world: &World, scale: f64, scene: &mut Scene) -> Ground {
        scene::build_ground(world, scene);
        let options = ctx.tessellation_options(|o| *o);
        let mut tessellator = egui::epaint::Tessellator::new(ctx.pixels_per_point(), options, ctx.fonts(|f| f.font_image_size()), Vec::new());
        let mut mesh = egui::Mesh::default();
        let mut tiles = Vec::new();
        let polys = &world.track.road_polys;
        for (i, shape) in scene.world.iter().enumerate() {
            let points = scene.shape_points(shape).iter().map(|p| Pos2::new((p[0] * scale) as f32, (-p[1] * scale) as f32)).collect();
            let fill = color(shape.color);
            let first = mesh.vertices.len();
            tessellator.tessellate_shape(Shape::convex_polygon(points, fill, Stroke::new(1.0, fill)), &mut mesh);
            if let Some(tile) = scene.road.contains(&i).then(|| polys.get(i - scene.road.start).and_then(|p| p.tile)).flatten() {
                tiles.push((first..mesh.vertices.len(), tile));
            }
        }
        Ground { track: TrackId::of(world), scale, local: mesh.vertices.iter().map(|v| v.pos).collect(), mesh: Arc::new(mesh), tiles }
    }

    /// The mesh moved by `to_screen` (a point of the tessellation frame → screen), the tiles in
    /// their colours now.
    fn place(&mut self, world: &World, to_screen: impl Fn(Pos2) -> Pos2) -> Shape {
        let mesh = Arc::make_mut(&mut self.mesh);
        for (vertex, &local) in mesh.vertices.iter_mut().zip(&self.local) {
            vertex.pos = to_screen(local);
        }
        for (range, tile) in &self.tiles {
            let Some(now) = world.tiles.get(*tile).map(|t| color(t.color.map(|v| v as u8))) else { continue };
            for vertex in &mut mesh.vertices[range.clone()] {
                // Only the opaque vertices: the feathering's outer edge stays transparent.
                if vertex.color.a() == 255 {
                    vertex.color = now;
                }
            }
        }
        Shape::Mesh(self.mesh.clone())
    }
}

fn color([r, g, b]: [u8; 3]) -> Color32 {
    Color32::from_rgb(r, g, b)
}

impl WorldView {
    pub fn controls(&mut self, ui: &mut Ui) {
        ui.horizontal(|ui| {
            egui::ComboBox::from_label("camera").selected_text(self.camera.name()).show_ui(ui, |ui| {
                for mode in CameraMode::ALL {
                    ui.selectable_value(&mut self.camera, mode, mode.name());
                }
            });
            if self.camera != CameraMode::Reference {
                ui.add(egui::Slider::new(&mut self.zoom, 0.5..=40.0).logarithmic(true).text("px/m"));
            }
        });
    }

    /// Draws `world` into the largest 5:4 rectangle that fits `size`; returns that rectangle
    /// (which the view covers wholly, so nothing need be painted beneath it).
    pub fn show(&mut self, ui: &mut Ui, world: &World, size: Vec2) -> egui::Rect {
        let aspect = WINDOW_W as f32 / WINDOW_H as f32;
        let size = if size.x / size.y > aspect { Vec2::new(size.y * aspect, size.y) } else { Vec2::new(size.x, size.x / aspect) };
        let (rect, response) = ui.allocate_exact_size(size, Sense::click_and_drag());
        self.last_rect = rect;
        let px = f64::from(rect.width()) / WINDOW_W as f64;
        let hull = world.car.hull_pose();
        if self.camera != CameraMode::Free {
            self.center = [hull.x, hull.y];
        }
        if self.camera != CameraMode::Reference {
            if response.hovered() {
                let scroll = ui.input(|i| i.smooth_scroll_delta.y);
                self.zoom = (self.zoom * f64::from(scroll * 0.003).exp()).clamp(0.5, 40.0);
            }
            if response.dragged() {
                if self.camera == CameraMode::Follow {
                    self.camera = CameraMode::Free;
                }
                let d = response.drag_delta();
                self.center[0] -= f64::from(d.x) / (px * self.zoom);
                self.center[1] += f64::from(d.y) / (px * self.zoom);
            }
        }
        let camera = match self.camera {
            CameraMode::Reference => Camera::reference(world),
            CameraMode::Follow | CameraMode::Free => Camera::overhead(self.center, self.zoom),
        };
        let painter = ui.painter_at(rect);
        let h = WINDOW_H as f64;
        // The ground: the cached mesh, rebuilt for a new track or scale (the reference camera
        // zooms in over an episode's first second).
        let scale = camera.zoom * px;
        if self.ground.as_ref().is_none_or(|g| g.track != TrackId::of(world) || (g.scale - scale).abs() > 1e-9 * scale) {
            self.ground = Some(Ground::build(ui.ctx(), world, scale, &mut self.scene));
        }
        if let Some(ground) = &mut self.ground {
            // A point of the tessellation frame is the world point (x, -y)·scale; through the
            // camera (affine: origin and axes) onto the surface, then flipped onto the screen.
            let o = camera.project([0.0, 0.0]);
            let axis = |p: [f64; 2]| {
                let q = camera.project(p);
                [(q[0] - o[0]) / scale, (q[1] - o[1]) / scale]
            };
            let (ex, ey) = (axis([1.0, 0.0]), axis([0.0, 1.0]));
            let (x0, y0) = (f64::from(rect.min.x) + o[0] * px, f64::from(rect.min.y) + (h - o[1]) * px);
            let (a, b, c, d) = ((ex[0] * px) as f32, (-ey[0] * px) as f32, (-ex[1] * px) as f32, (ey[1] * px) as f32);
            let (x0, y0) = (x0 as f32, y0 as f32);
            painter.add(ground.place(world, |q| Pos2::new(x0 + a * q.x + b * q.y, y0 + c * q.x + d * q.y)));
        }
        scene::build_car(world, &self.shapes, &camera, &mut self.scene);
        // The car is drawn before the reference's vertical flip, the indicator bar after.
        let world_point = |p: &[f64; 2]| Pos2::new(rect.min.x + (p[0] * px) as f32, rect.min.y + ((h - p[1]) * px) as f32);
        let hud_point = |p: &[f64; 2]| Pos2::new(rect.min.x + (p[0] * px) as f32, rect.min.y + (p[1] * px) as f32);
        let mut shapes = Vec::with_capacity(self.scene.world.len() + self.scene.hud.len());
        for (shapes_of, point) in [(&self.scene.world, &world_point as &dyn Fn(&[f64; 2]) -> Pos2), (&self.scene.hud, &hud_point)] {
            for shape in shapes_of {
                let points: Vec<Pos2> = self.scene.shape_points(shape).iter().map(point).collect();
                let fill = color(shape.color);
                let stroke = match shape.fill {
                    Fill::AntiAliased => Stroke::new(1.0, fill),
                    Fill::Solid => Stroke::NONE,
                };
                shapes.push(Shape::convex_polygon(points, fill, stroke));
            }
        }
        painter.extend(shapes);
        // The running reward where the reference writes it, bottom left of the panel.
        let text_at = hud_point(&[20.0, h - h * 2.5 / 40.0]);
        painter.text(text_at, egui::Align2::LEFT_CENTER, &self.scene.reward_text, egui::FontId::monospace((30.0 * px) as f32), Color32::WHITE);
        rect
    }
}

/// The whole track in `size`: tiles (visited ones green), the trail, and the car.
pub fn minimap(ui: &mut Ui, world: &World, trail: &[[f32; 2]], size: f32) {
    let (rect, _) = ui.allocate_exact_size(Vec2::splat(size), Sense::hover());
    let painter = ui.painter_at(rect);
    painter.rect_filled(rect, 4.0, Color32::from_rgb(30, 60, 30));
    let polys = &world.track.road_polys;
    let (mut lo, mut hi) = ([f64::MAX; 2], [f64::MIN; 2]);
    for p in polys.iter().flat_map(|poly| poly.quad.iter()) {
        for k in 0..2 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    if lo[0] > hi[0] {
        return;
    }
    let span = (hi[0] - lo[0]).max(hi[1] - lo[1]).max(1.0);
    let inner = rect.shrink(6.0);
    let k = f64::from(inner.width()) / span;
    let mid = [(lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0];
    let at = |x: f64, y: f64| inner.center() + Vec2::new(((x - mid[0]) * k) as f32, (-(y - mid[1]) * k) as f32);
    let mut shapes = Vec::with_capacity(polys.len() + 2);
    for poly in polys {
        let Some(tile) = poly.tile else { continue };
        let visited = world.tiles.get(tile).is_some_and(|t| t.visited);
        let fill = if visited { Color32::from_rgb(90, 190, 90) } else { Color32::from_gray(120) };
        shapes.push(Shape::convex_polygon(poly.quad.iter().map(|p| at(p[0], p[1])).collect(), fill, Stroke::new(0.5, fill)));
    }
    if trail.len() > 1 {
        let line: Vec<Pos2> = trail.iter().map(|p| at(f64::from(p[0]), f64::from(p[1]))).collect();
        shapes.push(Shape::line(line, Stroke::new(1.5, Color32::from_rgb(250, 210, 60))));
    }
    let hull = world.car.hull_pose();
    let car = at(hull.x, hull.y);
    // The hull's forward axis is its local +y.
    let heading = Vec2::new(-(hull.angle.sin() as f32), -(hull.angle.cos() as f32)) * 9.0;
    shapes.push(Shape::line_segment([car, car + heading], Stroke::new(2.0, Color32::from_rgb(230, 40, 40))));
    shapes.push(Shape::circle_filled(car, 4.0, Color32::from_rgb(230, 40, 40)));
    painter.extend(shapes);
}
